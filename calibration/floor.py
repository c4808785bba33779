"""The floor's pose in the camera (``host calibrate floor``).

Two ways:

* **A checkerboard lying flat on the table**, its edges roughly along the table's. The
  floor frame's origin is the board's inner corner nearest the image's bottom-left (or
  at ``--origin X,Y``: the floor coordinates of that corner), x along the board toward
  image-right, y toward image-top (away from the camera), z up. ``--board-thickness``
  lifts the corners off the floor.
* **Four or more measured floor points**: a CSV with ``u_px, v_px, x_m, y_m`` per line
  (tape marks at measured positions, clicked in a saved frame).

Both report the reprojection error *on the floor*, in millimetres: each image point is cast
back onto the floor through the estimated pose and compared with where it really is.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from calibration.intrinsics import BoardSpec, CalibrationError, find_corners
from host.vision.geometry import CameraIntrinsics, CameraModel, FloorPose


@dataclass
class FloorResult:
    pose: FloorPose
    error_rms_mm: float
    error_max_mm: float
    points: int
    reprojection_rms_px: float
    corners_px: np.ndarray | None = None  # the image points used (N x 2), for previews
    reprojected_px: np.ndarray | None = None  # the floor points projected through the fit

    def summary(self) -> dict:
        return {
            "error_rms_mm": round(self.error_rms_mm, 3),
            "error_max_mm": round(self.error_max_mm, 3),
            "reprojection_rms_px": round(self.reprojection_rms_px, 4),
            "points": self.points,
            "camera_position_m": [round(float(v), 4) for v in self.pose.camera_position_m],
            "rvec": [float(v) for v in self.pose.rvec],
            "tvec_m": [float(v) for v in self.pose.tvec_m],
        }


def _solve(intr: CameraIntrinsics, obj: np.ndarray, img: np.ndarray, source: str) -> FloorResult:
    obj = np.asarray(obj, np.float64).reshape(-1, 3)
    img = np.asarray(img, np.float64).reshape(-1, 1, 2)
    k, d = intr.camera_matrix, intr.distortion
    planar = np.allclose(obj[:, 2], obj[0, 2])
    method = cv2.SOLVEPNP_IPPE if planar and len(obj) >= 4 else cv2.SOLVEPNP_ITERATIVE
    ok, rvec, tvec = cv2.solvePnP(obj, img, k, d, flags=method)
    if not ok:
        raise CalibrationError(f"could not solve the floor pose from {source}: check that the points are measured correctly")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, k, d, rvec, tvec)
    pose = FloorPose(rvec.reshape(3), tvec.reshape(3), source=source)
    if pose.camera_position_m[2] <= 0:
        raise CalibrationError(
            f"the floor pose from {source} puts the camera below the floor: x and y of the points are probably swapped or mirrored"
        )
    proj, _ = cv2.projectPoints(obj, rvec, tvec, k, d)
    rms_px = float(np.sqrt(np.mean(np.sum((proj - img) ** 2, axis=2))))
    model = CameraModel(intr, pose)
    back = model.pixel_to_floor(img.reshape(-1, 2), float(obj[0, 2]) if planar else 0.0)
    err_mm = 1000 * np.hypot(*(back - obj[:, :2]).T)
    pose = FloorPose(pose.rvec, pose.tvec_m, float(np.sqrt(np.mean(err_mm**2))), source)
    return FloorResult(pose, float(np.sqrt(np.mean(err_mm**2))), float(err_mm.max()), len(obj), rms_px,
                       img.reshape(-1, 2), proj.reshape(-1, 2))


def _orient(grid: np.ndarray) -> np.ndarray:
    """Re-order a rows x cols x 2 corner grid so index (0, 0) is the inner corner nearest the
    image's bottom-left, columns run toward image-right and rows toward image-up.

    OpenCV may report a board's corners starting from either end; this fixes the floor
    frame to what the user sees: x to the right, y away from the camera, z up.
    """
    best, best_score = grid, -np.inf
    options = [grid, grid[::-1], grid[:, ::-1], grid[::-1, ::-1]]
    if grid.shape[0] == grid.shape[1]:
        options += [np.transpose(o, (1, 0, 2)) for o in options]
    for g in options:
        along_row = g[0, -1] - g[0, 0]  # +x should point image-right (+u)
        along_col = g[-1, 0] - g[0, 0]  # +y should point image-up (-v)
        score = along_row[0] / (np.linalg.norm(along_row) + 1e-9) - along_col[1] / (np.linalg.norm(along_col) + 1e-9)
        if score > best_score:
            best, best_score = g, score
    return best


def floor_from_board(
    intr: CameraIntrinsics,
    image: np.ndarray,
    board: BoardSpec,
    origin_m: tuple[float, float] = (0.0, 0.0),
    board_thickness_m: float = 0.0,
    name: str = "image",
) -> FloorResult:
    h, w = image.shape[:2]
    intr.check_image_size(w, h, f"'{name}'")
    corners = find_corners(image, board)
    if corners is None:
        raise CalibrationError(
            f"the {board.cols}x{board.rows} board was not found in '{name}': check --board (inner corners) "
            "and that the whole board is visible"
        )
    grid = _orient(corners.reshape(board.rows, board.cols, 2))
    r_idx, c_idx = np.indices(grid.shape[:2])
    obj = np.column_stack(
        [
            origin_m[0] + c_idx.ravel() * board.square_m,
            origin_m[1] + r_idx.ravel() * board.square_m,
            np.full(r_idx.size, board_thickness_m),
        ]
    )
    corners = grid.reshape(-1, 1, 2).astype(np.float32)
    return _solve(intr, obj, corners, f"board {board.cols}x{board.rows} in {Path(name).name}")


def read_points_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"points file '{path}' not found: a CSV with u_px,v_px,x_m,y_m per line")
    img, obj = [], []
    with path.open(newline="") as fh:
        for i, row in enumerate(csv.reader(fh), start=1):
            if not row or row[0].strip().startswith("#"):
                continue
            try:
                u, v, x, y = (float(c) for c in row[:4])
            except ValueError:
                if i == 1:
                    continue  # header
                raise CalibrationError(f"{path}:{i}: expected u_px,v_px,x_m,y_m numbers, got {','.join(row)}") from None
            img.append((u, v))
            obj.append((x, y, 0.0))
    if len(obj) < 4:
        raise CalibrationError(f"points file '{path}' has {len(obj)} points: measure at least 4 floor points, not all on a line")
    obj_a = np.array(obj)
    spread = np.linalg.svd(obj_a[:, :2] - obj_a[:, :2].mean(axis=0), compute_uv=False)
    if spread[-1] < 1e-3 * max(spread[0], 1e-9):
        raise CalibrationError(f"the points in '{path}' lie on a line: measure points spread over the table")
    return np.array(img), obj_a


def floor_from_points(intr: CameraIntrinsics, points_csv: Path) -> FloorResult:
    img, obj = read_points_csv(points_csv)
    for u, v in img:
        if not (0 <= u < intr.width_px and 0 <= v < intr.height_px):
            raise CalibrationError(
                f"point ({u:.0f}, {v:.0f}) lies outside the {intr.width_px}x{intr.height_px} image of the camera calibration"
            )
    return _solve(intr, obj, img, f"{len(obj)} points in {Path(points_csv).name}")

