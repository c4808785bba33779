"""Camera intrinsics from checkerboard views (``host calibrate intrinsics``).

The board is described by its *inner* corner count (a board of 10x7 squares has 9x6 inner
corners) and its square size in metres. Corners are refined to sub-pixel accuracy with
the settings of OpenCV's own calibration test (5x5 window, 30 iterations or 0.1 px), so
OpenCV's sample images reproduce its published RMS.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import cv2
import numpy as np

from host.vision.geometry import CameraIntrinsics

log = logging.getLogger(__name__)

SUBPIX_WINDOW = (5, 5)
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.1)
MIN_VIEWS = 3  # calibrateCamera needs at least this many to be meaningful at all
RECOMMENDED_VIEWS = 10
COVERAGE_GRID = (4, 3)  # image cells (cols, rows) that corners should reach
MIN_COVERAGE = 0.75


class CalibrationError(ValueError):
    """A calibration input problem, with one line naming it and the fix."""


@dataclass(frozen=True)
class BoardSpec:
    cols: int  # inner corners per row
    rows: int  # inner corners per column
    square_m: float

    @staticmethod
    def parse(text: str, square_m: float) -> "BoardSpec":
        try:
            cols, rows = (int(v) for v in text.lower().split("x"))
        except ValueError:
            raise CalibrationError(
                f"board '{text}' is not COLSxROWS: give the inner-corner count, e.g. --board 9x6 for a 10x7-square board"
            ) from None
        if cols < 2 or rows < 2:
            raise CalibrationError(f"board {cols}x{rows} needs at least 2x2 inner corners")
        if not (square_m > 0 and math.isfinite(square_m)):
            raise CalibrationError(f"--square must be the square size in metres (> 0), got {square_m}")
        return BoardSpec(cols, rows, float(square_m))

    @property
    def pattern_size(self) -> tuple[int, int]:
        return (self.cols, self.rows)

    def object_points(self) -> np.ndarray:
        """Board-frame corner coordinates (z = 0), in OpenCV's row-major corner order."""
        grid = np.zeros((self.rows * self.cols, 3), np.float32)
        grid[:, :2] = np.indices((self.cols, self.rows)).T.reshape(-1, 2) * self.square_m
        return grid


@dataclass
class IntrinsicsResult:
    intrinsics: CameraIntrinsics
    rms_px: float
    per_view_rms_px: dict[str, float]
    views_used: list[str]
    views_without_board: list[str]
    coverage: float  # fraction of COVERAGE_GRID cells reached by corners
    warnings: list[str] = field(default_factory=list)

    def summary(self) -> dict:
        k = self.intrinsics.camera_matrix
        return {
            "rms": round(self.rms_px, 6),
            "views_used": len(self.views_used),
            "views_without_board": len(self.views_without_board),
            "image_size": [self.intrinsics.width_px, self.intrinsics.height_px],
            "camera_matrix": [[round(float(v), 6) for v in row] for row in k],
            "distortion": [round(float(v), 8) for v in self.intrinsics.distortion],
            "per_view_rms": {n: round(e, 4) for n, e in self.per_view_rms_px.items()},
            "coverage": round(self.coverage, 3),
            "warnings": self.warnings,
        }


def read_gray(path: Path) -> np.ndarray:
    from host.vision.sources import read_image

    return read_image(path, grey=True)


def find_corners(gray: np.ndarray, board: BoardSpec) -> np.ndarray | None:
    """Sub-pixel inner corners (N×1×2 float32) or None when the board is not found."""
    if gray.ndim == 3:
        gray = cv2.cvtColor(gray, cv2.COLOR_BGR2GRAY)
    found, corners = cv2.findChessboardCorners(gray, board.pattern_size)
    if not found:
        return None
    cv2.cornerSubPix(gray, corners, SUBPIX_WINDOW, (-1, -1), SUBPIX_CRITERIA)
    return corners


def coverage(corner_sets: Iterable[np.ndarray], size: tuple[int, int]) -> float:
    w, h = size
    gx, gy = COVERAGE_GRID
    hit = np.zeros((gy, gx), bool)
    for c in corner_sets:
        pts = c.reshape(-1, 2)
        ix = np.clip((pts[:, 0] / w * gx).astype(int), 0, gx - 1)
        iy = np.clip((pts[:, 1] / h * gy).astype(int), 0, gy - 1)
        hit[iy, ix] = True
    return float(hit.mean())


def calibrate(
    views: Sequence[tuple[str, np.ndarray]],
    board: BoardSpec,
    flags: int = 0,
    camera_name: str = "camera",
) -> IntrinsicsResult:
    """Calibrate from named grayscale (or BGR) views of the board."""
    if not views:
        raise CalibrationError("no images given: pass IMAGES... (e.g. 'calib/*.png') or --camera to collect views")
    size = None
    obj, img, used, missing = [], [], [], []
    template = board.object_points()
    for name, image in views:
        h, w = image.shape[:2]
        if size is None:
            size = (w, h)
        elif (w, h) != size:
            raise CalibrationError(
                f"image '{name}' is {w}x{h} but the first image is {size[0]}x{size[1]}: "
                "calibrate one resolution at a time"
            )
        corners = find_corners(image, board)
        if corners is None:
            missing.append(name)
            log.info("board not found in %s", name)
            continue
        obj.append(template)
        img.append(corners)
        used.append(name)
    assert size is not None
    if len(used) < MIN_VIEWS:
        raise CalibrationError(
            f"the {board.cols}x{board.rows} board was found in {len(used)} of {len(views)} images "
            f"(need at least {MIN_VIEWS}): check --board counts inner corners (squares minus one) "
            "and that the whole board is visible and in focus"
        )
    rms, k, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, size, None, None, flags=flags)
    per_view = {}
    for name, o, c, r, t in zip(used, obj, img, rvecs, tvecs):
        proj, _ = cv2.projectPoints(o, r, t, k, dist)
        per_view[name] = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - c.reshape(-1, 2)) ** 2, axis=1))))
    cov = coverage(img, size)
    warnings = []
    if len(used) < RECOMMENDED_VIEWS:
        warnings.append(
            f"only {len(used)} views with the board: use {RECOMMENDED_VIEWS}-20 views for a stable calibration"
        )
    if cov < MIN_COVERAGE:
        warnings.append(
            f"corners reach only {cov:.0%} of the image: add views with the board near the edges and corners"
        )
    worst = max(per_view, key=per_view.get)
    if per_view[worst] > 3 * max(rms, 0.1):
        warnings.append(f"view '{worst}' fits badly ({per_view[worst]:.2f} px): consider removing it (motion blur?)")
    if missing:
        warnings.append(f"board not found in {len(missing)} image(s): {', '.join(Path(m).name for m in missing[:5])}")
    intr = CameraIntrinsics(size[0], size[1], k, dist.reshape(-1), camera_name)
    return IntrinsicsResult(intr, float(rms), per_view, used, missing, cov, warnings)


def calibrate_files(paths: Sequence[Path], board: BoardSpec, flags: int = 0) -> IntrinsicsResult:
    return calibrate([(str(p), read_gray(Path(p))) for p in paths], board, flags)


def collect_views(camera, board: BoardSpec, n_views: int, min_shift_px: float = 40.0, timeout_s: float = 120.0,
                  on_frame=None, on_view=None, stop=None) -> list[tuple[str, np.ndarray]]:
    """Collect views of the board from a live camera: a frame is kept when the board is found
    and has moved at least ``min_shift_px`` (mean corner shift) since the last kept view.

    ``on_frame(image)`` sees every frame, ``on_view(corners, views)`` every kept view (the
    browser preview); ``stop()`` returning True ends the collection early."""
    import time

    views: list[tuple[str, np.ndarray]] = []
    last: np.ndarray | None = None
    t_end = time.monotonic() + timeout_s
    from host.interfaces import EndOfStream

    while len(views) < n_views and time.monotonic() < t_end:
        try:
            frame = camera.read(timeout_s=1.0)
        except EndOfStream:  # a recorded clip or an image folder given as the camera
            break
        if stop is not None and stop():
            break
        if frame is None:
            continue
        if on_frame is not None:
            on_frame(frame.image)
        gray = cv2.cvtColor(frame.image, cv2.COLOR_BGR2GRAY)
        corners = find_corners(gray, board)
        if corners is None:
            continue
        if last is not None and float(np.mean(np.linalg.norm((corners - last).reshape(-1, 2), axis=1))) < min_shift_px:
            continue
        last = corners
        views.append((f"frame{frame.index}", gray))
        if on_view is not None:
            on_view(corners, views)
        log.info("view %d/%d collected (frame %d)", len(views), n_views, frame.index)
    if len(views) < n_views:
        log.warning("collected %d of %d views before the timeout", len(views), n_views)
    return views
