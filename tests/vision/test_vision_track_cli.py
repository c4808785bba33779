"""``host track``, ``host bench vision`` and the camera sources, through the real CLI."""

from __future__ import annotations

import csv
import json
import math

import cv2
import pytest

from host.interfaces import EndOfStream, Pose2D
from host.vision import BENCH_CAMERA_YAML, BENCH_FLOOR_YAML
from host.vision.sources import CameraSourceError, ImageSequenceCamera, VideoFileCamera, open_camera
from vision_helpers import assert_one_line_error, run_host


@pytest.fixture(scope="module")
def clip(tmp_path_factory, sw_config):
    """40 frames of the robot driving right, as an MJPG .avi and as a PNG sequence."""
    from sim.camera import MarkerRenderer

    d = tmp_path_factory.mktemp("clip")
    r = MarkerRenderer(sw_config.with_(distractors=()), seed=9)
    writer = cv2.VideoWriter(str(d / "clip.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 30, (640, 480))
    (d / "seq").mkdir()
    truths = []
    for k in range(40):
        pose = Pose2D(-0.4 + 0.008 * k, 0.1, 0.25)
        f = r.render(k / 30, {"robot": pose}, k, {"robot": (0.24, 0.0, 0.0)})
        writer.write(f.image)
        cv2.imwrite(str(d / "seq" / f"f{k:03d}.png"), f.image)
        truths.append((pose, f.truth["marker_px"]["robot"], f.truth["patch_px"]["robot"]["front"]))
    writer.release()
    return d, truths


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_track_video_with_calibration(clip, tmp_path):
    d, truths = clip
    out = tmp_path / "out.csv"
    r = run_host("track", str(d / "clip.avi"), "--csv", str(out), "--calibration", str(BENCH_CAMERA_YAML),
                 "--floor", str(BENCH_FLOOR_YAML), "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    # the first frame is the tentative lock (confirmed on the next): no position written
    assert s["frames"] == 40 and s["found"] == 39
    assert s["ms_per_frame"] > 0 and s["ms_per_frame_total"] >= s["ms_per_frame"]
    rows = read_csv(out)
    assert list(rows[0]) == ["frame", "t_s", "u_px", "v_px", "found", "confidence", "area_px", "state", "discs",
                             "x_m", "y_m", "theta_rad"]
    assert rows[0]["state"] == "lost" and rows[0]["x_m"] == ""
    assert {r["state"] for r in rows[1:]} == {"tracking"} and {r["discs"] for r in rows[1:]} == {"2"}
    # a 1.8 cm disc 1.43 m below the bench lens (fx 458 px): pi (0.018 * 458 / 1.43)^2 ~ 104 px
    areas = [float(r["area_px"]) for r in rows[1:]]
    assert 90 < min(areas) and max(areas) < 125 and max(areas) / min(areas) < 1.15
    assert len(rows) == 40
    for row, (pose, _uv, _f) in zip(rows[2:], truths[2:]):  # the decoder adds its own JPEG pass
        assert float(row["confidence"]) == 1.0
        assert math.hypot(float(row["x_m"]) - pose.x_m, float(row["y_m"]) - pose.y_m) < 0.003
        assert abs(float(row["theta_rad"]) - pose.theta_rad) < math.radians(1.5)
    assert float(rows[1]["t_s"]) == pytest.approx(1 / 30, abs=1e-4)


def test_track_single_colour_in_pixels(clip, tmp_path):
    d, truths = clip
    out = tmp_path / "out.csv"
    r = run_host("track", str(d / "seq" / "*.png"), "--csv", str(out), "--hsv", "45,100,50", "75,255,255", "--json")
    assert r.returncode == 0, r.stderr
    rows = read_csv(out)
    assert list(rows[0]) == ["frame", "t_s", "u_px", "v_px", "found", "confidence", "area_px", "state"]
    for row, (_p, _uv, front) in zip(rows[1:], truths[1:]):
        assert row["found"] == "1"
        assert math.hypot(float(row["u_px"]) - front[0], float(row["v_px"]) - front[1]) < 0.5


def test_track_bgr_bounds_and_a_directory(clip, tmp_path):
    d, _ = clip
    out = tmp_path / "out.csv"
    r = run_host("track", str(d / "seq"), "--csv", str(out), "--bgr", "0,90,0", "110,255,120", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1])["found"] == 39


def test_track_bad_input_is_one_line(clip, tmp_path):
    d, _ = clip
    assert_one_line_error(run_host("track", str(tmp_path / "none.avi"), "--csv", str(tmp_path / "o.csv")), "not found")
    assert_one_line_error(run_host("track", str(tmp_path / "*.png"), "--csv", str(tmp_path / "o.csv")), "no images match")
    bad = tmp_path / "bad.avi"
    bad.write_bytes(b"\x00" * 1000)
    assert_one_line_error(run_host("track", str(bad), "--csv", str(tmp_path / "o.csv")), "bad.avi")
    assert_one_line_error(
        run_host("track", str(d / "clip.avi"), "--csv", str(tmp_path / "o.csv"), "--calibration", str(tmp_path / "c.yaml"),
                 "--floor", str(BENCH_FLOOR_YAML)),
        "c.yaml", "not found",
    )
    assert_one_line_error(run_host("track", str(d / "seq"), "--csv", str(tmp_path / "o.csv"), "--hsv", "1,2", "3,4,5"), "three")


def test_calibration_for_another_resolution_is_rejected(clip, tmp_path):
    from host.vision import BENCH_CAMERA_720P_YAML

    d, _ = clip
    r = run_host("track", str(d / "clip.avi"), "--csv", str(tmp_path / "o.csv"), "--calibration", str(BENCH_CAMERA_720P_YAML),
                 "--floor", str(BENCH_FLOOR_YAML))
    assert_one_line_error(r, "640x480", "1280x720")


def test_sources_finite_files(clip):
    d, _ = clip
    cam = open_camera(str(d / "seq"))
    assert isinstance(cam, ImageSequenceCamera)
    frames = []
    with pytest.raises(EndOfStream):
        while True:
            frames.append(cam.read())
    assert [f.index for f in frames] == list(range(40))
    vid = open_camera(str(d / "clip.avi"))
    assert isinstance(vid, VideoFileCamera)
    f0 = vid.read()
    assert f0.image.shape == (480, 640, 3) and f0.capture_time_s == 0.0
    vid.close()
    with pytest.raises(CameraSourceError, match="cannot be opened"):
        open_camera("99")  # no such device


def test_live_reader_keeps_only_the_newest_frame(clip):
    """A live source fed from a file through the reader thread never hands out stale frames."""
    import time

    from host.clock import WallClock
    from host.vision.sources import CameraSourceConfig, LiveCamera

    d, _ = clip
    cam = LiveCamera(cv2.VideoCapture(str(d / "clip.avi")), "test", WallClock(), CameraSourceConfig())
    try:
        first = cam.read(timeout_s=2.0)
        assert first is not None
        deadline = time.monotonic() + 5.0
        while cam.frames_grabbed < 40 and time.monotonic() < deadline:
            time.sleep(0.01)
        newest = cam.read(timeout_s=0.5)
        # the thread grabbed everything; read() skips straight to the newest frame
        assert newest is not None and newest.index == cam.frames_grabbed - 1
        assert newest.capture_time_s >= first.capture_time_s
        # nothing newer: the clip has ended, which a live source reports as a one-line error
        with pytest.raises(CameraSourceError, match="stopped delivering"):
            cam.read(timeout_s=2.0)
    finally:
        cam.close()


def test_bench_vision_reports_every_key_and_its_accuracy():
    r = run_host("bench", "vision", "--json", "--frames", "60", "--no-720p", "--runs", "1")
    s = json.loads(r.stdout.strip().splitlines()[-1])
    # timing goals may miss on a loaded machine: then the status says so (4), never a crash
    assert r.returncode == (0 if s["goals_met"] else 4), r.stderr
    assert s["goals_met"] == (not s["misses"]) and s["runs"] == 1
    for key in ("acquire_ms", "track_ms", "reference_ms", "acquire_speedup", "track_speedup", "rms_px",
                "reference_rms_px", "heading_rms_deg", "render_fps", "track_speedup_warm", "acquire_speedup_warm",
                "track_ms_warm", "track_speedup_min", "track_speedup_max", "load_average"):
        assert key in s and isinstance(s[key], (int, float)), key
    assert s["track_speedup"] == pytest.approx(s["reference_ms"] / s["track_ms"], rel=0.01)
    # accuracy only: timing goals are checked by running the benchmark, never by a test
    assert s["rms_px"] <= 0.25 and s["heading_rms_deg"] <= 0.5
    assert s["rms_px"] <= s["reference_rms_px"]
