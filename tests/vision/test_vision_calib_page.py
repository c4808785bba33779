"""Calibration in the browser: ``host calibrate colour|floor|intrinsics --camera SPEC --view PORT``.

The colour page is driven in headless Chromium over the DevTools pipe (tests/view/view_cdp.py),
the way a user does it: click on the front patch, drag a box over the rear one, see the mask,
press Save, then Quit. The marker file it writes must let the tracker find the marker at the
sim's truth. The floor and intrinsics previews are checked over HTTP (their numbers), on a
board drawn through the bench camera and on OpenCV's own sample views.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import cv2
import numpy as np
import pytest

from host.interfaces import Pose2D
from host.vision import BENCH_CAMERA_YAML, BENCH_FLOOR_YAML, BENCH_MARKER_YAML
from host.vision.localiser import Localiser
from host.vision.marker import MarkerSet
from vision_helpers import _MAIN, OPENCV_CALIBRATION, REPO, render_floor_board

sys.path.insert(0, str(REPO / "tests" / "view"))
from view_cdp import CHROMIUM, Chromium  # noqa: E402

if CHROMIUM is None and os.environ.get("REQUIRE_CHROMIUM") == "1":
    raise RuntimeError("chromium is required (REQUIRE_CHROMIUM=1) but not installed: tools/install-system-deps.sh")
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (tools/install-system-deps.sh)")


def start(*argv: str) -> tuple[subprocess.Popen, str]:
    """Run ``host ARGV`` and return it with the page's URL (its first stdout line)."""
    proc = subprocess.Popen([sys.executable, "-c", _MAIN, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=str(REPO), env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})
    line = proc.stdout.readline()
    if "http://" not in line:
        proc.kill()
        raise AssertionError(f"no URL: {line!r} {proc.stderr.read()}")
    return proc, line.split("at ", 1)[1].split()[0]


def get_json(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=10) as r:
        return json.loads(r.read())


def post(url: str, body: dict | None = None) -> tuple[int, dict]:
    req = urllib.request.Request(url, data=json.dumps(body or {}).encode(), method="POST",
                                 headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


def finish(proc: subprocess.Popen) -> tuple[str, str]:
    try:
        out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return out, err


@pytest.fixture(scope="module")
def marker_frames(tmp_path_factory, sw_config):
    from sim.camera import MarkerRenderer

    d = tmp_path_factory.mktemp("colour_cam")
    r = MarkerRenderer(sw_config.with_(drop_probability=0.0), seed=12)
    truth = Pose2D(0.15, 0.05, 0.4)
    f = r.render(0.0, {"robot": truth}, 0)
    for k in range(3):
        cv2.imwrite(str(d / f"f{k}.png"), f.image)
    return d, truth, f.truth["patch_px"]["robot"], f.image


def _mouse(cdp: Chromium, kind: str, x: float, y: float) -> None:
    cdp.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left", clickCount=1,
             buttons=1 if kind != "mouseReleased" else 0)


@needs_chromium
def test_colour_picking_in_chromium(marker_frames, tmp_path):
    d, truth, patch_px, image = marker_frames
    # start from bounds that match nothing, so the result can only come from the clicks
    markers = MarkerSet.load(BENCH_MARKER_YAML).to_dict()
    for r in markers["robots"]:
        for p in ("front", "rear"):
            r[p]["hsv_low"], r[p]["hsv_high"] = [0, 250, 250], [1, 255, 255]
    src = tmp_path / "markers.yaml"
    MarkerSet.from_dict(markers).save(src)
    out = tmp_path / "picked.yaml"
    proc, url = start("calibrate", "colour", "--camera", str(d), "--view", "0", "--markers", str(src), "-o", str(out),
                      "--json")
    cdp = Chromium(width=900, height=800)
    try:
        cdp.navigate(url)
        rect = cdp.wait_for("""(() => { const c = document.getElementById('cam');
            if (!c || !c.naturalWidth || document.body.dataset.ready !== '1') return null;
            const r = c.getBoundingClientRect();
            return [r.left, r.top, r.width / c.naturalWidth]; })()""", 30)
        assert rect, "the camera picture never showed"
        left, top, k = rect
        page = lambda u, v: (left + u * k, top + v * k)  # noqa: E731
        # front: a click on the disc
        x, y = page(*patch_px["front"])
        got = None
        for _attempt in range(3):  # a loaded machine may drop an input event: click again
            _mouse(cdp, "mousePressed", x, y)
            _mouse(cdp, "mouseReleased", x, y)
            got = cdp.wait_for("document.body.dataset.last && JSON.parse(document.body.dataset.last).patch === 'front'", 10)
            if got:
                break
        assert got, (cdp.evaluate("document.body.dataset.last || null"), cdp.evaluate("document.getElementById('msg').textContent"),
                     rect, patch_px["front"])
        # rear: choose it, then drag a box inside the disc
        cdp.evaluate("document.getElementById('patch-rear').click()")
        u, v = patch_px["rear"]
        x0, y0 = page(u - 3, v - 3)
        x1, y1 = page(u + 3, v + 3)
        _mouse(cdp, "mousePressed", x0, y0)
        cdp.call("Input.dispatchMouseEvent", type="mouseMoved", x=x1, y=y1, button="left", buttons=1)
        _mouse(cdp, "mouseReleased", x1, y1)
        assert cdp.wait_for("document.body.dataset.last && JSON.parse(document.body.dataset.last).patch === 'rear'", 20)
        # the mask is drawn over the live picture: magenta on the front disc, yellow on the rear
        state = cdp.wait_for("""(() => { const s = document.body.dataset.state && JSON.parse(document.body.dataset.state);
            return s && s.bounds && s.bounds.front && s.bounds.rear ? s : null; })()""", 20)
        assert state and state["bounds"]["front"]["patch_inside"] > 0.9
        time.sleep(1.0)  # the picture refreshes every ~100 ms: let the masked one arrive
        shot = cv2.imdecode(np.frombuffer(cdp.screenshot_png(), np.uint8), cv2.IMREAD_COLOR)
        for name, tint in (("front", (255, 0, 255)), ("rear", (0, 255, 255))):
            px, py = (int(round(c)) for c in page(*patch_px[name]))
            b, g, r = shot[py - 1:py + 2, px - 1:px + 2].reshape(-1, 3).mean(axis=0)
            assert np.abs(np.array([b, g, r]) - (0.35 * image[int(round(patch_px[name][1])), int(round(patch_px[name][0]))]
                                                  + 0.65 * np.array(tint))).max() < 45, (name, (b, g, r))
        cdp.evaluate("document.getElementById('save').click()")
        assert cdp.wait_for("document.body.dataset.last && JSON.parse(document.body.dataset.last).wrote", 20)
        cdp.evaluate("document.getElementById('quit').click()")
        stdout, stderr = finish(proc)
    finally:
        cdp.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert summary["saved"] and summary["output"] == str(out)
    picked = MarkerSet.load(out)
    # the picked bounds find the marker where the sim put it
    from host.vision import SOFTWARE_CAMERA_YAML  # noqa: F401  (same camera as the frames)
    from host.vision.geometry import load_camera_model

    loc = Localiser(load_camera_model(BENCH_CAMERA_YAML, BENCH_FLOOR_YAML), picked)
    for t in (0.0, 1 / 30):
        (m,) = loc.measure(type("F", (), {"image": image, "capture_time_s": t})())
    assert m.pose is not None and m.confidence == 1.0
    assert math.hypot(m.pose.x_m - truth.x_m, m.pose.y_m - truth.y_m) < 0.002


def test_colour_page_rejects_bad_requests(marker_frames, tmp_path):
    d, _truth, patch_px, _image = marker_frames
    out = tmp_path / "m.yaml"
    proc, url = start("calibrate", "colour", "--camera", str(d), "--view", "0", "--markers", str(BENCH_MARKER_YAML),
                      "-o", str(out))
    try:
        deadline = time.monotonic() + 20
        while get_json(url + "state.json")["frames"] == 0 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert post(url + "save")[0] == 400  # nothing sampled yet: nothing written
        assert not out.exists()
        code, body = post(url + "sample", {"patch": "side", "x": 1, "y": 1, "w": 0, "h": 0})
        assert code == 400 and "side" in body["message"]
        assert post(url + "sample", {"patch": "front"})[0] == 400
        code, body = post(url + "sample", {"patch": "front", "x": 5000, "y": 5000, "w": 4, "h": 4})
        assert code == 400 and "outside" in body["message"]
        assert post(url + "nope")[0] == 404
        # a click on grey table: refused with the reason, no bounds kept
        code, body = post(url + "sample", {"patch": "front", "x": 20, "y": 20, "w": 0, "h": 0})
        assert code == 400 and "grey" in body["message"]
        assert get_json(url + "state.json")["bounds"] == {}
        post(url + "quit")
        stdout, stderr = finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    assert "nothing saved" in stdout and not out.exists()


def test_floor_preview_shows_corners_and_fit(bench_model, tmp_path):
    d = tmp_path / "cam"
    d.mkdir()
    img = render_floor_board(bench_model, 9, 6, 0.05, origin_m=(-0.2, -0.15))
    for k in range(2):
        cv2.imwrite(str(d / f"f{k}.png"), img)
    out = tmp_path / "floor.yaml"
    proc, url = start("calibrate", "floor", "--camera", str(d), "--view", "0", "--calibration", str(BENCH_CAMERA_YAML),
                      "--board", "9x6", "--square", "0.05", "--origin=-0.2,-0.15", "-o", str(out), "--json")
    try:
        deadline = time.monotonic() + 30
        state: dict = {}
        while time.monotonic() < deadline:
            try:
                urllib.request.urlopen(url + "frame.jpg", timeout=10).read()  # drawing the frame runs the fit
            except urllib.error.HTTPError as e:
                assert e.code == 503  # no camera frame yet
            state = get_json(url + "state.json")
            if state.get("board_found"):
                break
            time.sleep(0.2)
        assert state.get("board_found"), state
        assert state["points"] == 54 and state["reprojection_rms_px"] < 0.3 and state["error_rms_mm"] < 1.0
        post(url + "quit")
        stdout, stderr = finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    s = json.loads(stdout.strip().splitlines()[-1])
    # the pose written is the bench floor the board was drawn through
    cam_true = bench_model.floor.camera_position_m
    assert np.allclose(s["camera_position_m"], cam_true, atol=0.01)
    assert out.exists()


def test_intrinsics_preview_coverage_and_rms(tmp_path):
    out = tmp_path / "camera.yaml"
    proc, url = start("calibrate", "intrinsics", "--camera", str(OPENCV_CALIBRATION / "left*.jpg"), "--views", "20",
                      "--board", "9x6", "--square", "1.0", "--view", "0", "-o", str(out), "--json")
    try:
        deadline = time.monotonic() + 60
        state: dict = {}
        while time.monotonic() < deadline:
            state = get_json(url + "state.json")
            if state.get("done"):
                break
            time.sleep(0.2)
        assert state.get("done"), state
        # OpenCV's sample views (the recording ends before 20): RMS near OpenCV's own 0.196
        assert state["views"] >= 10 and abs(state["rms_px"] - 0.196) < 0.05
        assert 0.3 < state["coverage"] <= 1.0
        frame = urllib.request.urlopen(url + "frame.jpg", timeout=10).read()
        assert cv2.imdecode(np.frombuffer(frame, np.uint8), cv2.IMREAD_COLOR).shape == (480, 640, 3)
        post(url + "quit")
        stdout, stderr = finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    s = json.loads(stdout.strip().splitlines()[-1])
    assert s["views_used"] == state["views"] and s["rms"] == pytest.approx(state["rms_px"], abs=1e-4) and out.exists()
