"""Camera geometry and calibration file formats."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from host.vision.geometry import CalibrationFileError, CameraIntrinsics, CameraModel, FloorPose


def test_pixel_floor_round_trip_through_distortion_at_marker_height(bench_model):
    rng = np.random.default_rng(1)
    for z in (0.0, 0.09):
        pts = np.column_stack([rng.uniform(-1, 1, 200), rng.uniform(-0.75, 0.75, 200), np.full(200, z)])
        uv = bench_model.floor_to_pixel(pts)
        back = bench_model.pixel_to_floor(uv, z)
        assert np.max(np.abs(back - pts[:, :2])) < 1e-9


def test_distortion_matters_at_the_table_corner(bench_model):
    """A pinhole-only back-projection of a corner pixel is off by centimetres: the model must undistort."""
    corner = np.array([[0.95, 0.7, 0.0]])
    uv = bench_model.floor_to_pixel(corner)
    k = bench_model.intrinsics.camera_matrix
    pinhole = CameraModel(CameraIntrinsics(640, 480, k, np.zeros(5)), bench_model.floor)
    err = np.hypot(*(pinhole.pixel_to_floor(uv, 0.0)[0] - corner[0, :2]))
    assert err > 0.02


def test_marker_height_parallax_is_corrected(bench_model):
    """A marker 9 cm up cast onto the floor plane lands centimetres off near the edge."""
    p = np.array([[0.9, 0.6, 0.09]])
    uv = bench_model.floor_to_pixel(p)
    at_floor = bench_model.pixel_to_floor(uv, 0.0)[0]
    at_height = bench_model.pixel_to_floor(uv, 0.09)[0]
    assert np.hypot(*(at_height - p[0, :2])) < 1e-9
    assert np.hypot(*(at_floor - p[0, :2])) > 0.05


def test_ros_camera_info_round_trip(tmp_path, bench_model):
    path = tmp_path / "camera.yaml"
    bench_model.intrinsics.save(path)
    data = yaml.safe_load(path.read_text())
    for key in ("image_width", "image_height", "camera_matrix", "distortion_model", "distortion_coefficients",
                "rectification_matrix", "projection_matrix"):
        assert key in data
    assert data["distortion_model"] == "plumb_bob"
    assert data["camera_matrix"]["rows"] == 3 and len(data["camera_matrix"]["data"]) == 9
    back = CameraIntrinsics.load(path)
    assert np.allclose(back.camera_matrix, bench_model.intrinsics.camera_matrix)
    assert np.allclose(back.distortion, bench_model.intrinsics.distortion)
    assert (back.width_px, back.height_px) == (640, 480)


def test_floor_pose_round_trip_and_camera_position(tmp_path):
    pose = FloorPose.looking_down((0.1, -0.2, 1.4), tilt_toward_y_rad=0.1)
    assert np.allclose(pose.camera_position_m, [0.1, -0.2, 1.4])
    path = tmp_path / "floor.yaml"
    pose.save(path)
    back = FloorPose.load(path)
    assert np.allclose(back.rvec, pose.rvec) and np.allclose(back.tvec_m, pose.tvec_m)


def test_looking_down_keeps_image_axes_on_table_axes(bench_model):
    """Floor +x goes right in the image, floor +y goes up (toward the image top)."""
    o, px, py = bench_model.floor_to_pixel(np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], float))
    assert px[0] > o[0] + 20 and abs(px[1] - o[1]) < 5
    assert py[1] < o[1] - 20 and abs(py[0] - o[0]) < 5


@pytest.mark.parametrize(
    "content, expected",
    [
        (None, "not found"),
        ("image_width: [unclosed", "not valid YAML"),
        ("- just\n- a list\n", "not a YAML mapping"),
        ("image_width: 640\n", "missing key 'image_height'"),
        ("image_width: 640\nimage_height: 480\ncamera_matrix: {data: [1, 2, 3]}\n", "camera_matrix"),
    ],
)
def test_bad_camera_files_give_one_clear_line(tmp_path, content, expected):
    path = tmp_path / "camera.yaml"
    if content is not None:
        path.write_text(content)
    with pytest.raises(CalibrationFileError) as err:
        CameraIntrinsics.load(path)
    msg = str(err.value)
    assert expected in msg and "\n" not in msg


def test_frame_size_mismatch_names_both_sizes(bench_model):
    with pytest.raises(CalibrationFileError) as err:
        bench_model.intrinsics.check_image_size(1280, 720)
    assert "1280x720" in str(err.value) and "640x480" in str(err.value)


def test_bad_floor_file(tmp_path):
    path = tmp_path / "floor.yaml"
    path.write_text("format: floor_pose\nversion: 1\nrvec: [1, 2]\n")
    with pytest.raises(CalibrationFileError, match="rvec"):
        FloorPose.load(path)
    path.write_text("format: something_else\n")
    with pytest.raises(CalibrationFileError, match="not a floor pose file"):
        FloorPose.load(path)


def test_metres_per_pixel_matches_the_bench_geometry(bench_model):
    mpp = bench_model.metres_per_pixel((320, 240), 0.09)
    # f ≈ 458 px, camera ≈ 1.43 m above the marker plane: ≈ 3.1 mm per pixel
    assert math.isclose(mpp, 1.43 / 458, rel_tol=0.03)


from hypothesis import example, given, settings
from hypothesis import strategies as st


@settings(max_examples=60, deadline=None)
@given(
    cam_x=st.floats(-0.3, 0.3),
    cam_y=st.floats(-0.3, 0.3),
    cam_z=st.floats(0.8, 2.5),
    tilt=st.floats(-0.25, 0.25),
    roll=st.floats(-0.3, 0.3),
    u=st.floats(40, 600),
    v=st.floats(40, 440),
    z=st.floats(0.0, 0.15),
)
def test_pixel_to_floor_inverts_projection_for_any_mounting(bench_model, cam_x, cam_y, cam_z, tilt, roll, u, v, z):
    """Any plausible camera mounting: a pixel cast onto a plane and projected back lands on itself."""
    model = CameraModel(bench_model.intrinsics, FloorPose.looking_down((cam_x, cam_y, cam_z), tilt, roll))
    xy = model.pixel_to_floor(np.array([[u, v]]), z)
    back = model.floor_to_pixel(np.array([[xy[0, 0], xy[0, 1], z]]))
    assert np.allclose(back, [[u, v]], atol=1e-6)


@settings(max_examples=60, deadline=None)
@example(cam_z=1.0, tilt=1.4, roll=0.0, u=320.0, v=0.0, z=0.0)  # the top row looks above the horizon
@given(
    cam_z=st.floats(0.8, 2.5),
    tilt=st.floats(-1.4, 1.4),  # far enough that some rays pass above the horizon
    roll=st.floats(-0.3, 0.3),
    u=st.floats(0, 639),
    v=st.floats(0, 479),
    z=st.floats(0.0, 0.15),
)
def test_the_localisers_plain_float_path_is_the_array_path(bench_model, cam_z, tilt, roll, u, v, z):
    """points_to_plane (the per-frame path) gives pixel_to_floor's points, and None where a ray
    never reaches the plane in front of the camera."""
    model = CameraModel(bench_model.intrinsics, FloorPose.looking_down((0.1, -0.2, cam_z), tilt, roll))
    uv = [(u, v), (639.0 - u, 479.0 - v)]
    arrays = model.pixel_to_floor(np.array(uv), z)
    for point, row in zip(model.points_to_plane(uv, z), arrays):
        if not np.all(np.isfinite(row)):
            assert point is None
        else:
            assert point is not None and max(abs(point[0] - row[0]), abs(point[1] - row[1])) <= 1e-12 * (1 + abs(row).max())
