"""`host run --view` over plain HTTP: the page, the MJPEG stream, the snapshot, the traces."""

from __future__ import annotations

import json
import re
import socket
import subprocess
import sys
import time
import urllib.request

import cv2
import numpy as np

from view_helpers import start_view_run

CAMERA_SIZE = (640, 480)  # the bench scenario's software camera (host/data/camera/bench_640x480.yaml)


def _get(url: str, timeout_s: float = 30.0) -> bytes:
    with urllib.request.urlopen(url, timeout=timeout_s) as r:
        return r.read()


def _state(base: str, since: int = 0) -> dict:
    return json.loads(_get(f"{base}state.json?since={since}"))


def _wait(predicate, timeout_s: float = 60.0, poll_s: float = 0.2):
    """Poll until true; the cap only keeps a broken build from hanging (no timing is asserted)."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value or time.monotonic() > deadline:
            return value
        time.sleep(poll_s)


def _state_when(base: str, condition, since: int = 0) -> dict | None:
    """The first /state.json for which ``condition(state)`` holds (None if it never does)."""
    found: list[dict] = []

    def check() -> bool:
        s = _state(base, since)
        if condition(s):
            found.append(s)
            return True
        return False

    _wait(check)
    return found[0] if found else None


def read_mjpeg_frames(url: str, count: int, timeout_s: float = 60.0) -> list[bytes]:
    """The first ``count`` JPEG parts of a multipart/x-mixed-replace stream."""
    frames: list[bytes] = []
    with urllib.request.urlopen(url, timeout=timeout_s) as r:
        ctype = r.headers["Content-Type"]
        assert ctype.startswith("multipart/x-mixed-replace"), ctype
        boundary = re.search(r"boundary=(\S+)", ctype).group(1).encode()
        while len(frames) < count:
            line = r.readline()
            assert line, "the stream ended"
            if line.strip() != b"--" + boundary:
                continue
            headers = {}
            while (h := r.readline().strip()):
                k, _, v = h.decode().partition(":")
                headers[k.strip().lower()] = v.strip()
            if not headers:
                continue  # the boundary written ahead of the next part: its headers follow with the frame
            assert headers["content-type"] == "image/jpeg"
            frames.append(r.read(int(headers["content-length"])))
    return frames


def test_page_is_self_contained(vision_view):
    page = _get(vision_view.url).decode()
    assert "<canvas" in page and "stream.mjpg" in page and "state.json" in page
    # offline machine: nothing may come from elsewhere (no CDN scripts, fonts or styles)
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", page), "the page loads something remote"
    assert "@import" not in page


def test_mjpeg_stream_yields_camera_sized_annotated_frames(vision_view):
    frames = read_mjpeg_frames(vision_view.url + "stream.mjpg", 3)
    images = [cv2.imdecode(np.frombuffer(f, np.uint8), cv2.IMREAD_COLOR) for f in frames]
    for img in images:
        assert img is not None, "a part is not a decodable JPEG"
        assert (img.shape[1], img.shape[0]) == CAMERA_SIZE
    # the newest picture each time: consecutive parts differ (the robot moves, the clock runs)
    assert any(np.abs(a.astype(int) - b.astype(int)).mean() > 0.5 for a, b in zip(images, images[1:]))
    # the overlay is drawn: the reference path's magenta is nowhere in the software camera's scene
    hsv = cv2.cvtColor(images[-1], cv2.COLOR_BGR2HSV)
    magenta = cv2.inRange(hsv, (140, 120, 120), (165, 255, 255))
    assert np.count_nonzero(magenta) > 200


def test_snapshot_is_one_annotated_frame(vision_view):
    img = cv2.imdecode(np.frombuffer(_get(vision_view.url + "snapshot.jpg"), np.uint8), cv2.IMREAD_COLOR)
    assert img is not None and (img.shape[1], img.shape[0]) == CAMERA_SIZE
    assert img.std() > 10  # a scene, not a blank placeholder


def test_state_traces_grow_with_time(vision_view):
    base = vision_view.url
    first = _state_when(base, lambda s: len(s["trace"]["t_s"]) >= 5)
    assert first, "no trace samples arrived"
    assert first["camera"] is True and first["size_px"] == list(CAMERA_SIZE)
    assert first["run"]["feedback"] == "vision" and first["run"]["scenario"] == "bench"
    tr = first["trace"]
    assert len(tr["t_s"]) == len(tr["error_mm"]) == len(tr["duty_r"]) == len(tr["duty_l"])
    assert all(b > a for a, b in zip(tr["t_s"], tr["t_s"][1:]))
    seq, t_last = tr["last_seq"], tr["t_s"][-1]
    later = _state_when(base, lambda s: len(s["trace"]["t_s"]) > 0, since=seq)
    assert later, "the traces stopped growing"
    assert later["trace"]["t_s"][0] > t_last and later["trace"]["last_seq"] > seq
    assert later["now"]["t_s"] >= later["trace"]["t_s"][-1] >= first["now"]["t_s"]
    assert later["frames"] > first["frames"]
    # decimated: at most ~50 samples per simulated second, whatever the loop rate (30 Hz here)
    everything = _state(base)["trace"]["t_s"]
    assert len(everything) <= 52 * (everything[-1] + 1)
    assert isinstance(later["now"]["error_mm"], float) and later["now"]["k_hat"][0] is not None


def test_unknown_path_is_404(vision_view):
    try:
        _get(vision_view.url + "nope")
    except urllib.error.HTTPError as exc:
        assert exc.code == 404
    else:
        raise AssertionError("expected 404")


def test_state_feedback_run_draws_a_map_and_ends_cleanly(tmp_path):
    run = start_view_run("--feedback", "state", "--duration", "600", log_dir=tmp_path / "run")
    try:
        state = _state_when(run.url, lambda s: s["steps"] > 0)
        assert state and state["camera"] is False and state["frames"] == 0
        img = cv2.imdecode(np.frombuffer(_get(run.url + "snapshot.jpg"), np.uint8), cv2.IMREAD_COLOR)
        assert img is not None and img.shape[:2] == (480, 640)
        hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
        assert np.count_nonzero(cv2.inRange(hsv, (140, 120, 120), (165, 255, 255))) > 200  # the path
        assert np.count_nonzero(cv2.inRange(hsv, (20, 150, 150), (35, 255, 255))) > 20  # the robot (yellow)
        frames = read_mjpeg_frames(run.url + "stream.mjpg", 2)
        assert all(cv2.imdecode(np.frombuffer(f, np.uint8), cv2.IMREAD_COLOR) is not None for f in frames)
    finally:
        status, out = run.stop()
    assert status == 0, "".join(run.stderr_lines)
    summary = json.loads(out.strip().splitlines()[-1])  # --json: stdout stays the summary's
    assert summary["stop_reason"] == "interrupted"
    assert "live view" not in out
    # stopped with the run: nothing listens on the port any more
    port = int(run.url.rsplit(":", 1)[1].strip("/"))
    with socket.socket() as s:
        assert s.connect_ex(("127.0.0.1", port)) != 0


def test_port_in_use_is_a_one_line_error(host_cli):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        r = host_cli("run", "--sim", "--feedback", "state", "--duration", "1", "--view", f"127.0.0.1:{port}")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert f"port {port}" in lines[0] and "in use" in lines[0] and "--view" in lines[0]


def test_bad_view_spec_is_a_one_line_error(host_cli):
    r = host_cli("run", "--sim", "--feedback", "state", "--duration", "1", "--view", "localhost:http")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "[HOST:]PORT" in lines[0], r.stderr


def test_a_replay_can_be_watched(tmp_path):
    """host replay --control --view: the recorded frames, annotated, at real time."""
    from view_helpers import start_with_view

    run = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "host.cli", "run", "--sim", "--duration", "3", "--record",
                        "--log", str(run), "-q"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    view = start_with_view(["replay", str(run), "--control", "-q", "-o", str(tmp_path / "replay")])
    try:
        state = _state_when(view.url, lambda s: s.get("frames", 0) >= 10)
        assert state is not None, "the replay's view never showed 10 frames"
        assert state["camera"] and "replay of run" in state["run"]["scenario"]
        frame = cv2.imdecode(np.frombuffer(_get(view.url + "snapshot.jpg"), np.uint8), cv2.IMREAD_COLOR)
        assert frame is not None and frame.shape == (480, 640, 3)
    finally:
        status, out = view.stop()
    assert status == 0
    assert json.loads(out.strip().splitlines()[-1])["frames_replayed"] > 80


def test_view_on_a_replay_needs_control(host_cli, tmp_path):
    r = host_cli("replay", str(tmp_path), "--view", "0")
    assert r.returncode == 2 and "add --control" in r.stderr and len(r.stderr.strip().splitlines()) == 1
