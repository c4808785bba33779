"""`host run --foxglove`: a real run served over the Foxglove WebSocket protocol, watched by a
client speaking it (websockets), checked against the run's own log and the sim's truth."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from fox_helpers import fields, pose_in_frame, stamp_ns, watch, xyz

from host.runlog import read_steps

REPO = Path(__file__).resolve().parents[2]
URL_LINE = re.compile(r"foxglove: (ws://\S+)")
SCHEMAS = {"/step": "tde_robot.Step", "/pose/measured": "foxglove.PoseInFrame",
           "/pose/estimated": "foxglove.PoseInFrame", "/pose/reference": "foxglove.PoseInFrame",
           "/pose/true": "foxglove.PoseInFrame", "/tf": "foxglove.FrameTransforms", "/scene": "foxglove.SceneUpdate",
           "/camera/image": "foxglove.CompressedImage", "/camera/annotations": "foxglove.ImageAnnotations",
           "/camera/calibration": "foxglove.CameraCalibration", "/events": "foxglove.Log"}


def _start(tmp_path: Path, *argv: str) -> tuple[subprocess.Popen, str, list[str]]:
    cmd = [sys.executable, "-m", "host.cli", "run", "--sim", "--log", str(tmp_path / "run"), "--json",
           "--foxglove", "127.0.0.1:0", *argv]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    found = threading.Event()

    def drain() -> None:
        for line in proc.stderr:  # type: ignore[union-attr]
            lines.append(line)
            if URL_LINE.search(line):
                found.set()
        found.set()

    threading.Thread(target=drain, daemon=True).start()
    found.wait(120)
    m = next((URL_LINE.search(line) for line in lines if URL_LINE.search(line)), None)
    if m is None:
        proc.kill()
        raise AssertionError("no 'foxglove: ws://…' line: " + "".join(lines)[-2000:])
    return proc, m.group(1), lines


@pytest.fixture(scope="module")
def vision_run(tmp_path_factory):
    """4 s of the bench scenario with the software camera, in real time, watched from the start;
    the marker hidden for a while (the warnings go to /events)."""
    tmp = tmp_path_factory.mktemp("fox")
    proc, url, lines = _start(tmp, "--feedback", "vision", "--duration", "4", "--fault", "occlusion@2.0-2.4")
    got = watch(url, 60.0)
    proc.wait(timeout=120)
    assert proc.returncode == 0, "".join(lines)[-2000:]
    return got, read_steps(tmp / "run"), json.loads(proc.stdout.read().strip().splitlines()[-1])  # type: ignore[union-attr]


def test_every_channel_is_advertised_in_foxglove_schemas_and_delivered(vision_run):
    got, steps, _ = vision_run
    assert got.subprotocol in ("foxglove.sdk.v1", "foxglove.websocket.v1")
    assert {t: c["schemaName"] for t, c in got.channels.items()} == SCHEMAS
    assert got.channels["/step"]["encoding"] == "json"
    assert all(got.channels[t]["encoding"] == "protobuf" for t in SCHEMAS if t != "/step")
    for topic in SCHEMAS:
        assert got.messages.get(topic), f"nothing received on {topic}"
    assert got.closed_by_server  # the server stops with the run
    # a new subscriber gets the fixed parts at once, not at the next periodic resend (2 s)
    first_step, first_scene = got.messages["/step"][0][0], got.messages["/scene"][0][0]
    assert first_scene - first_step < 1.0e9


def test_step_messages_are_the_logged_rows_with_their_times_and_none_dropped(vision_run):
    got, steps, _ = vision_run
    t_csv = steps["t_s"]
    received = got.messages["/step"]
    times = [ts for ts, _ in received]
    assert times == sorted(times)
    k0 = int(np.argmin(np.abs(t_csv - times[0] / 1e9)))
    # in real time the publisher keeps up: every row from the first one the client saw to the end
    assert len(received) == len(t_csv) - k0 > 0.5 * len(t_csv)
    for k, (ts, payload) in enumerate(received):
        row = json.loads(payload)
        assert abs(ts / 1e9 - t_csv[k0 + k]) <= 5e-9 * max(1.0, t_csv[k0 + k])  # (the CSV has 9 digits)
        for name in ("e_x_m", "k_hat_1", "duty_r", "x_true_m", "s_1"):
            logged = steps[name][k0 + k]
            assert (row[name] is None and math.isnan(logged)) or row[name] == pytest.approx(logged, rel=1e-8, abs=1e-12)


def test_poses_agree_with_the_log_and_the_estimate_with_the_truth(vision_run):
    got, steps, _ = vision_run
    t_csv = steps["t_s"]
    true = {ts: pose_in_frame(p) for ts, p in got.messages["/pose/true"]}
    est = {ts: pose_in_frame(p) for ts, p in got.messages["/pose/estimated"]}
    assert len(est) > 30
    errors = []
    for ts, (frame, x, y, yaw) in est.items():
        k = int(np.argmin(np.abs(t_csv - ts / 1e9)))
        assert frame == "floor" and x == pytest.approx(steps["x_est_m"][k], abs=1e-8)
        assert math.remainder(yaw - steps["theta_est_rad"][k], 2 * math.pi) == pytest.approx(0.0, abs=1e-7)
        _, xt, yt, _ = true[ts]
        errors.append(math.hypot(x - xt, y - yt))
    assert np.median(errors) < 0.01  # the EKF on the software camera: millimetres, not centimetres


def test_camera_frames_are_jpeg_and_the_marker_is_annotated_where_the_robot_truly_is(vision_run):
    from host.scenario import load_scenario
    from sim.camera import load_software_camera_config

    got, steps, _ = vision_run
    cam = load_software_camera_config(None if not load_scenario("bench").sim.get("camera")
                                      else Path(load_scenario("bench").sim["camera"]))
    images = got.messages["/camera/image"]
    annotations = dict(got.messages["/camera/annotations"])
    ts, payload = images[len(images) // 2]
    f = fields(payload)
    assert f[3][0] == b"jpeg" and f[4][0] == b"camera"  # CompressedImage: 2 data, 3 format, 4 frame_id
    img = cv2.imdecode(np.frombuffer(f[2][0], np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (cam.camera.height_px, cam.camera.width_px, 3)
    capture = stamp_ns(payload)
    checked = 0
    for ts, payload in images:
        note = annotations[ts]
        f = fields(note)  # ImageAnnotations: 1 circles, 2 points, 3 texts; each has its stamp (field 1)
        assert stamp_ns(f[3][0]) == stamp_ns(payload)  # the panel pairs them with the image by stamp
        markers = [fields(c) for c in f.get(1, []) if fields(c)[3][0] == 16.0]  # the marker's (16 px)
        if not markers:
            continue
        u, v, _ = xyz(markers[0][2][0])
        # the truth at the capture time, projected where the camera sees the marker
        k = int(np.argmin(np.abs(steps["t_s"] - stamp_ns(payload) / 1e9)))
        p = np.array([[steps["x_true_m"][k], steps["y_true_m"][k], cam.markers.robots[0].height_m]])
        (tu, tv), = cam.camera.floor_to_pixel(p)
        assert math.hypot(u - tu, v - tv) < 6.0  # px: the robot moves ≲ 2 px between a step and a capture
        checked += 1
    assert 0.6 * len(images) < checked < len(images) and capture > 0  # (hidden for 0.4 s of 4)


def test_the_hosts_warnings_are_forwarded_as_log_messages(vision_run):
    got, _, summary = vision_run
    assert summary["safety_events"]["tracking_lost"] >= 1
    logs = [fields(p) for _, p in got.messages["/events"]]
    # foxglove.Log: 2 level (WARNING = 3), 3 message, 4 name
    held = [f for f in logs if b"tracking lost" in f[3][0]]
    assert held and held[0][2][0] == 3 and held[0][4][0] == b"host.loop"


def test_state_feedback_run_has_no_camera_channels(tmp_path):
    proc, url, lines = _start(tmp_path, "--feedback", "state", "--duration", "2")
    got = watch(url, 60.0, topics={"/scene", "/step"})
    proc.wait(timeout=120)
    assert proc.returncode == 0, "".join(lines)[-2000:]
    assert not any(t.startswith("/camera") for t in got.channels)
    assert got.messages["/step"] and got.messages.get("/scene")
    scene = fields(got.messages["/scene"][0][1])
    ids = sorted(fields(e)[3][0].decode() for e in scene[2])
    assert ids == ["arena", "reference_path", "robot"]


def test_publishing_never_waits_for_a_stalled_publisher():
    """The loop's side drops, it does not wait: a publisher stuck in the SDK leaves on_step a
    bounded append (the oldest rows fall out), and the loop goes on."""
    from host.foxglove_bridge.channels import SceneGeometry
    from host.foxglove_bridge.live import FoxgloveLive, LiveConfig
    from host.runlog import STEP_COLUMNS

    stuck, release = threading.Event(), threading.Event()
    live = FoxgloveLive(LiveConfig(port=0, queue_rows=64, period_s=0.001),
                        SceneGeometry(np.zeros((3, 2))), time.monotonic, lambda: 0.0)
    real = live.channels.log_step

    def blocked(row):  # the SDK's side never returns (a dead socket, a stuck encoder)
        stuck.set()
        release.wait(30)
        real(row)

    live.channels.log_step = blocked
    try:
        row = [0.0] * len(STEP_COLUMNS)
        live.on_step(row)
        assert stuck.wait(10)
        done = threading.Event()

        def loop() -> None:
            for k in range(10_000):
                live.on_step([k * 1e-3] + row[1:])
            done.set()

        threading.Thread(target=loop, daemon=True).start()
        assert done.wait(30), "on_step waited for the publisher"
        assert live.rows_seen == 10_001 and len(live._rows) == 64  # bounded: the oldest dropped
        assert live._rows[-1][0] == pytest.approx(9.999)  # and the newest kept
    finally:
        release.set()
        live.close()
