"""Calibration: OpenCV's real sample images, floor pose against a known camera, colours."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from calibration.colour import learn_bounds, patch_mask_at
from calibration.floor import floor_from_board, floor_from_points
from calibration.intrinsics import BoardSpec, CalibrationError, calibrate, calibrate_files
from host.interfaces import Pose2D
from host.vision.geometry import CameraIntrinsics
from host.vision.localiser import Localiser
from host.vision.marker import MarkerSet, replace_bounds

from vision_helpers import OPENCV_CALIBRATION, assert_one_line_error, render_floor_board, run_host

EXPECTED_RMS = 0.196334638034
EXPECTED_K = np.array([[532.80992189, 0, 342.4952186], [0, 532.93346422, 233.8879292], [0, 0, 1]])



def test_opencv_sample_images_reproduce_opencv_results(tmp_path):
    images = sorted(OPENCV_CALIBRATION.glob("left*.jpg"))
    out = tmp_path / "camera.yaml"
    r = run_host("calibrate", "intrinsics", *map(str, images), "--board", "9x6", "--square", "1.0", "-o", str(out), "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert abs(summary["rms"] - EXPECTED_RMS) < 0.01
    assert summary["views_used"] == 13
    assert np.abs(np.array(summary["camera_matrix"]) - EXPECTED_K).sum() < 10
    # the YAML round-trips to the same numbers
    intr = CameraIntrinsics.load(out)
    assert np.allclose(intr.camera_matrix, summary["camera_matrix"], atol=1e-5)
    assert np.allclose(intr.distortion, summary["distortion"], atol=1e-7)
    assert (intr.width_px, intr.height_px) == (640, 480)


def test_too_few_views_warns(tmp_path):
    images = sorted(OPENCV_CALIBRATION.glob("left*.jpg"))[:4]
    res = calibrate_files(images, BoardSpec(9, 6, 0.025))
    assert any("views" in w for w in res.warnings)


def test_board_never_found_is_one_line(tmp_path, renderer):
    import cv2

    for k in range(3):
        cv2.imwrite(str(tmp_path / f"v{k}.png"), renderer.render(0.0, {"robot": Pose2D(0.1 * k, 0, 0)}, k).image)
    r = run_host("calibrate", "intrinsics", str(tmp_path / "v*.png"), "--board", "9x6", "--square", "0.025", "-o", str(tmp_path / "c.yaml"))
    assert_one_line_error(r, "9x6 board was found in 0 of 3 images", "inner corners")
    assert not (tmp_path / "c.yaml").exists()


def test_unreadable_and_missing_images_are_one_line(tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png")
    assert_one_line_error(run_host("calibrate", "intrinsics", str(bad), "--board", "9x6", "--square", "0.02"), "cannot be read")
    assert_one_line_error(run_host("calibrate", "intrinsics", str(tmp_path / "nope.png"), "--board", "9x6", "--square", "0.02"), "not found")
    assert_one_line_error(run_host("calibrate", "intrinsics", str(bad), "--board", "nine", "--square", "0.02"), "COLSxROWS")


def test_missing_calibration_file_is_one_line(tmp_path):
    r = run_host("calibrate", "floor", "x.png", "--calibration", str(tmp_path / "camera.yaml"), "--board", "9x6", "--square", "0.03")
    assert_one_line_error(r, "camera.yaml", "not found", "host calibrate intrinsics")


def test_mixed_image_sizes_are_rejected():
    a = np.zeros((480, 640), np.uint8)
    b = np.zeros((720, 1280), np.uint8)
    with pytest.raises(CalibrationError, match="1280x720"):
        calibrate([("a", a), ("b", b)], BoardSpec(9, 6, 0.02))


def test_floor_from_a_board_recovers_the_camera(bench_model, tmp_path):
    img = render_floor_board(bench_model, 9, 6, 0.06, origin_m=(-0.3, 0.2))
    res = floor_from_board(bench_model.intrinsics, img, BoardSpec(9, 6, 0.06), origin_m=(-0.3, 0.2))
    assert res.error_rms_mm < 1.0
    assert np.linalg.norm(res.pose.camera_position_m - bench_model.floor.camera_position_m) < 0.01
    # the recovered floor frame agrees with the true one over the whole table
    from host.vision.geometry import CameraModel

    est = CameraModel(bench_model.intrinsics, res.pose)
    pts = np.array([[-0.9, -0.7, 0.09], [0.9, 0.7, 0.09], [0.0, 0.0, 0.09], [0.9, -0.7, 0.0]])
    uv = bench_model.floor_to_pixel(pts)
    for p, q in zip(pts, uv):
        assert np.hypot(*(est.pixel_to_floor(q[None], p[2])[0] - p[:2])) < 0.004


def test_floor_cli_writes_a_loadable_file(bench_model, tmp_path):
    import cv2

    cam = tmp_path / "camera.yaml"
    bench_model.intrinsics.save(cam)
    cv2.imwrite(str(tmp_path / "board.png"), render_floor_board(bench_model, 9, 6, 0.06))
    out = tmp_path / "floor.yaml"
    r = run_host("calibrate", "floor", str(tmp_path / "board.png"), "--calibration", str(cam), "--board", "9x6",
                 "--square", "0.06", "-o", str(out), "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["error_rms_mm"] < 1.0
    from host.vision.geometry import FloorPose

    assert abs(FloorPose.load(out).camera_position_m[2] - 1.52) < 0.01


def test_floor_from_measured_points(bench_model, tmp_path):
    rng = np.random.default_rng(3)
    pts = np.array([[-0.9, -0.7], [0.9, -0.7], [0.9, 0.7], [-0.9, 0.7], [0.0, 0.0], [0.4, -0.2]])
    uv = bench_model.floor_to_pixel(np.column_stack([pts, np.zeros(len(pts))])) + rng.normal(0, 0.3, (len(pts), 2))
    csv = tmp_path / "points.csv"
    csv.write_text("u_px,v_px,x_m,y_m\n" + "".join(f"{u},{v},{x},{y}\n" for (u, v), (x, y) in zip(uv, pts)))
    res = floor_from_points(bench_model.intrinsics, csv)
    assert res.error_rms_mm < 3.0
    assert np.linalg.norm(res.pose.camera_position_m - bench_model.floor.camera_position_m) < 0.03
    csv.write_text("1,2,0,0\n3,4,1,0\n")
    with pytest.raises(CalibrationError, match="at least 4"):
        floor_from_points(bench_model.intrinsics, csv)


def test_colour_bounds_learned_at_a_known_spot_track_the_marker(renderer, sw_config):
    truth = Pose2D(0.25, -0.15, 0.8)
    frame = renderer.render(0.0, {"robot": truth}, index=9)
    robot = sw_config.markers.robots[0]
    shape = frame.image.shape[:2]
    masks = [patch_mask_at(sw_config.camera, robot, i, truth.x_m, truth.y_m, truth.theta_rad, shape) for i in range(2)]
    res = [learn_bounds(frame.image, m) for m in masks]
    for r in res:
        assert r.patch_inside > 0.95
        assert r.background_inside < 0.01
    learned = MarkerSet((replace_bounds(robot, res[0].bounds, res[1].bounds),))
    other = renderer.render(0.0, {"robot": Pose2D(-0.4, 0.3, -1.0)}, index=10)
    loc = Localiser(sw_config.camera, learned)
    for _ in range(2):
        (m,) = loc.measure(other)
    assert m.confidence == 1.0 and math.hypot(m.pose.x_m + 0.4, m.pose.y_m - 0.3) < 0.003


def test_colour_cli_from_regions(renderer, sw_config, tmp_path):
    import cv2

    from host.vision import BENCH_MARKER_YAML

    truth = Pose2D(0.0, 0.0, 0.0)
    frame = renderer.render(0.0, {"robot": truth}, index=11)
    cv2.imwrite(str(tmp_path / "frame.png"), frame.image)
    (fu, fv), (ru, rv) = frame.truth["patch_px"]["robot"]["front"], frame.truth["patch_px"]["robot"]["rear"]
    out = tmp_path / "markers.yaml"
    r = run_host("calibrate", "colour", str(tmp_path / "frame.png"), "--markers", str(BENCH_MARKER_YAML),
                 "--front", f"{fu - 3:.0f},{fv - 3:.0f},7,7", "--rear", f"{ru - 3:.0f},{rv - 3:.0f},7,7",
                 "-o", str(out), "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["front"]["patch_inside"] > 0.9 and s["rear"]["patch_inside"] > 0.9
    assert MarkerSet.load(out).robots[0].front.hsv.low[0] < 70


def test_collecting_views_from_a_camera_source(tmp_path):
    """The live path: views are collected from a Camera (here the sample images as a sequence)."""
    r = run_host("calibrate", "intrinsics", "--camera", str(OPENCV_CALIBRATION / "left*.jpg"), "--views", "20",
                 "--board", "9x6", "--square", "1.0", "-o", str(tmp_path / "c.yaml"), "--save-views", str(tmp_path / "views"),
                 "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["views_used"] >= 10 and abs(s["rms"] - EXPECTED_RMS) < 0.05
    assert len(list((tmp_path / "views").glob("*.png"))) == s["views_used"]


def test_colour_bounds_of_a_red_patch_wrap_through_hue_zero():
    import cv2

    rng = np.random.default_rng(0)
    img = np.full((60, 60, 3), 200, np.uint8)
    cv2.circle(img, (30, 30), 10, (40, 30, 210), -1)  # red, hue ~ 177..2 with noise
    img = np.clip(img + rng.normal(0, 6, img.shape), 0, 255).astype(np.uint8)
    mask = np.zeros((60, 60), np.uint8)
    cv2.circle(mask, (30, 30), 7, 255, -1)
    res = learn_bounds(img, mask)
    assert res.bounds.wraps
    assert res.patch_inside > 0.98 and res.background_inside < 0.01
