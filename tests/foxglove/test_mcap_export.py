"""`host export RUN --mcap`: a recorded sim run as run.mcap, read back with the `mcap` reader."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fox_helpers import fields, pose_in_frame, stamp_ns
from mcap.reader import make_reader

from host.recording import open_recording
from host.runlog import read_steps

REPO = Path(__file__).resolve().parents[2]
PROTOBUF = {"/pose/measured": "foxglove.PoseInFrame", "/pose/estimated": "foxglove.PoseInFrame",
            "/pose/reference": "foxglove.PoseInFrame", "/pose/true": "foxglove.PoseInFrame",
            "/tf": "foxglove.FrameTransforms", "/scene": "foxglove.SceneUpdate", "/events": "foxglove.Log",
            "/camera/image": "foxglove.CompressedImage", "/camera/annotations": "foxglove.ImageAnnotations",
            "/camera/calibration": "foxglove.CameraCalibration"}


def _host(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "host.cli", *argv], capture_output=True, text=True, cwd=REPO,
                          timeout=600)


def _export(*argv: str) -> subprocess.CompletedProcess:
    """``host export`` in this process (no interpreter start-up)."""
    import contextlib
    import io

    from host.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(["export", *argv])
    return subprocess.CompletedProcess(list(argv), status, out.getvalue(), err.getvalue())


def _read(path: Path) -> tuple[dict, dict[str, list]]:
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        channels = {c.topic: (summary.schemas[c.schema_id], c) for c in summary.channels.values()}
        messages: dict[str, list] = {}
        for _, channel, message in reader.iter_messages(log_time_order=False):
            messages.setdefault(channel.topic, []).append(message)
    return channels, messages


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    run = tmp_path_factory.mktemp("mcap") / "run"
    r = _host("run", "--sim", "--feedback", "vision", "--duration", "3", "--record", "--log", str(run),
              "--fault", "occlusion@1.0-1.4", "-q")
    assert r.returncode == 0, r.stderr
    r = _export(str(run), "--mcap", "--json")
    assert r.returncode == 0, r.stderr
    return run, json.loads(r.stdout.strip().splitlines()[-1]), *_read(run / "run.mcap")


def test_channels_and_schemas_are_foxglove_standard(recorded):
    run, summary, channels, _ = recorded
    assert summary["mcap"] == str(run / "run.mcap")
    assert set(channels) == set(PROTOBUF) | {"/step"}
    for topic, name in PROTOBUF.items():
        schema, channel = channels[topic]
        assert (schema.name, schema.encoding, channel.message_encoding) == (name, "protobuf", "protobuf")
        assert len(schema.data) > 100  # a FileDescriptorSet a reader can decode with
    schema, channel = channels["/step"]
    assert (schema.name, schema.encoding, channel.message_encoding) == ("tde_robot.Step", "jsonschema", "json")
    from host.runlog import STEP_COLUMNS

    assert list(json.loads(schema.data)["properties"]) == list(STEP_COLUMNS)


def test_one_step_message_per_row_at_the_rows_times(recorded):
    run, summary, _, messages = recorded
    steps = read_steps(run)
    step_msgs = messages["/step"]
    assert len(step_msgs) == len(steps["t_s"]) == summary["steps"]
    times = np.array([m.log_time for m in step_msgs])
    assert np.all(np.diff(times) > 0)
    assert np.array_equal(times, np.round(steps["t_s"] * 1e9).astype(np.int64))
    for m, k in zip(step_msgs[::17], range(0, len(step_msgs), 17)):
        row = json.loads(m.data)
        for name in ("e_x_m", "s_2", "k_hat_1", "duty_l", "x_m"):
            assert (row[name] is None and math.isnan(steps[name][k])) or row[name] == steps[name][k]


def test_poses_one_per_finite_row_and_equal_to_the_log(recorded):
    run, _, _, messages = recorded
    steps = read_steps(run)
    by_time = {round(t * 1e9): k for k, t in enumerate(steps["t_s"])}
    for topic, cols in (("/pose/estimated", ("x_est_m", "y_est_m", "theta_est_rad")),
                        ("/pose/measured", ("x_m", "y_m", "theta_rad")), ("/pose/true", ("x_true_m", "y_true_m", "theta_true_rad"))):
        finite = np.isfinite(steps[cols[0]])
        assert len(messages[topic]) == int(finite.sum()), topic
        for m in messages[topic]:
            k = by_time[m.log_time]
            frame, x, y, yaw = pose_in_frame(m.data)
            assert frame == "floor" and (x, y) == (steps[cols[0]][k], steps[cols[1]][k])
            assert math.remainder(yaw - steps[cols[2]][k], 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
            assert stamp_ns(m.data) == m.log_time
    # the occlusion shows: measured poses are missing while the estimate goes on
    assert len(messages["/pose/measured"]) < len(messages["/pose/estimated"]) - 5


def test_one_image_and_annotation_per_recorded_frame_at_the_times_the_loop_took_them(recorded):
    import cv2

    run, summary, _, messages = recorded
    rec = open_recording(run)
    t0 = rec.meta["loop_t0_s"]
    images, notes = messages["/camera/image"], messages["/camera/annotations"]
    assert len(images) == len(notes) == rec.frames_listed == summary["frames"] > 60
    handed = np.round((rec.columns["handed_time_s"] - t0) * 1e9).astype(np.int64)
    capture = np.round((rec.columns["capture_time_s"] - t0) * 1e9).astype(np.int64)
    assert np.array_equal([m.log_time for m in images], handed) and np.all(np.diff(handed) >= 0)
    assert [stamp_ns(m.data) for m in images] == list(capture)
    assert [m.log_time for m in notes] == list(handed)
    first = fields(images[0].data)
    img = cv2.imdecode(np.frombuffer(first[2][0], np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (rec.meta["height_px"], rec.meta["width_px"], 3)
    # the marker's circle (16 px) sits on the pixel the tracker found, in those frames and only there
    from fox_helpers import xyz

    found = np.isfinite(rec.columns["x_m"])
    assert 0 < found.sum() < len(found)  # the occlusion hid the marker for a while
    for k, n in enumerate(notes):
        markers = [fields(c) for c in fields(n.data).get(1, []) if fields(c)[3][0] == 16.0]
        assert len(markers) == int(found[k])
        if found[k]:
            u, v, _ = xyz(markers[0][2][0])
            assert (u, v) == (rec.columns["u_px"][k], rec.columns["v_px"][k])


def test_events_and_scene(recorded):
    run, summary, _, messages = recorded
    lines = [l for l in (run / "events.log").read_text().splitlines() if l.strip()]
    assert len(messages["/events"]) == len(lines) == summary["events"]
    assert fields(messages["/events"][0].data)[3][0].decode() == lines[0].split(" ", 1)[1]
    scene = fields(messages["/scene"][0].data)
    assert sorted(fields(e)[3][0].decode() for e in scene[2]) == ["arena", "reference_path", "robot"]


def test_a_state_feedback_run_exports_without_camera_and_nothing_is_overwritten(tmp_path):
    run = tmp_path / "run"
    assert _host("run", "--sim", "--feedback", "state", "--duration", "1", "--log", str(run), "-q").returncode == 0
    assert _export(str(run), "--mcap").returncode == 0
    channels, messages = _read(run / "run.mcap")
    assert not any(t.startswith("/camera") for t in channels)
    assert len(messages["/step"]) == len(read_steps(run)["t_s"])
    before = (run / "run.mcap").read_bytes()
    r = _export(str(run), "--mcap")
    assert r.returncode == 2 and "--force" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert (run / "run.mcap").read_bytes() == before
    assert _export(str(run), "--mcap", "--force").returncode == 0


def test_not_a_run_folder_is_one_line(tmp_path):
    r = _export(str(tmp_path), "--mcap")
    assert r.returncode == 2 and "not a run folder" in r.stderr and len(r.stderr.strip().splitlines()) == 1
