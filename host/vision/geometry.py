"""Camera geometry: intrinsics + distortion, the floor's pose, and the marker plane.

Frames (see host/interfaces.py): the floor frame has x to the right of the table, y away
from the camera's bottom edge, z up, in metres. The camera frame is OpenCV's (x right in
the image, y down, z along the optical axis). A floor pose is the rigid transform
floor → camera, ``X_cam = R @ X_floor + t`` (what ``cv2.solvePnP`` returns).

Only marker points are undistorted (never whole frames): undistorting a handful of points
costs microseconds, remapping a frame costs milliseconds.

Files:

* intrinsics: ROS ``camera_info`` YAML (``image_width``, ``image_height``, ``camera_name``,
  ``camera_matrix``, ``distortion_model: plumb_bob``, ``distortion_coefficients``,
  ``rectification_matrix``, ``projection_matrix``), readable by ROS camera_calibration_parsers;
* floor pose: a small YAML (``format: floor_pose``, ``version: 1``, ``rvec``, ``tvec``, plus
  informative fields such as the camera's position on the floor frame).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from host.config import ConfigError, load_yaml

log = logging.getLogger(__name__)

FLOOR_FORMAT = "floor_pose"
FLOOR_VERSION = 1

# Iterative undistortion: OpenCV's default (5 iterations) leaves ~0.1 px at the corners of a
# wide webcam; 40 iterations to 1e-12 is exact for the mild distortion of real webcams.
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12)


class CalibrationFileError(ConfigError):
    """A calibration file is missing, malformed or inconsistent (one-line message)."""


# ------------------------------------------------------------------------- helpers
def _read_yaml(path: Path, what: str, fix: str) -> dict[str, Any]:
    return load_yaml(Path(path), what, fix, error=CalibrationFileError)


def read_versioned(path: Path, what: str, fix: str, file_format: str, max_version: int) -> dict[str, Any]:
    """A project file with ``format:`` and ``version:`` keys; one-line errors for the wrong kind
    of file or a version newer than this host reads."""
    data = _read_yaml(path, what, fix)
    if data.get("format") != file_format:
        raise CalibrationFileError(f"'{path}' is not a {what} file (format: {file_format} missing): {fix}")
    version = data.get("version", 0)
    if isinstance(version, bool) or not isinstance(version, int):
        raise CalibrationFileError(f"'{path}': version = {version!r}: must be an integer (this host reads up to "
                                   f"{max_version}): {fix}")
    if version > max_version:
        raise CalibrationFileError(
            f"{what} file '{path}' is version {data.get('version')}, this host reads up to {max_version}: update the host")
    return data


def write_commented_yaml(path: Path, header: str, data: dict[str, Any]) -> None:
    """``data`` as YAML under ``# header`` lines: the writing side of :func:`read_versioned`."""
    comment = "".join(f"# {line}\n" for line in header.splitlines())
    Path(path).write_text(comment + yaml.safe_dump(data, sort_keys=False, default_flow_style=None))


def _matrix(data: dict[str, Any], key: str, rows: int, cols: int, path: Path) -> np.ndarray:
    """A ROS-style matrix entry ``{rows, cols, data}`` (or a plain nested/flat list)."""
    entry = data.get(key)
    if entry is None:
        raise CalibrationFileError(f"camera file '{path}' has no '{key}': recalibrate with 'host calibrate intrinsics'")
    values = entry.get("data") if isinstance(entry, dict) else entry
    try:
        arr = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise CalibrationFileError(f"camera file '{path}': '{key}' is not a list of numbers") from None
    if cols < 0:  # variable length (distortion)
        return arr
    if arr.size != rows * cols:
        raise CalibrationFileError(
            f"camera file '{path}': '{key}' has {arr.size} numbers, expected {rows * cols}"
        )
    return arr.reshape(rows, cols)


# ---------------------------------------------------------------------- intrinsics
@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics with plumb_bob (k1, k2, p1, p2, k3) distortion, for one resolution."""

    width_px: int
    height_px: int
    camera_matrix: np.ndarray  # 3×3 K
    distortion: np.ndarray  # (k1, k2, p1, p2, k3) — OpenCV order
    camera_name: str = "camera"

    def __post_init__(self) -> None:
        k = np.asarray(self.camera_matrix, dtype=float).reshape(3, 3)
        d = np.zeros(5)
        dist = np.asarray(self.distortion, dtype=float).reshape(-1)
        d[: min(5, dist.size)] = dist[:5]
        if dist.size > 5 and np.any(dist[5:] != 0):
            d = dist.copy()  # rational model: keep all coefficients
        object.__setattr__(self, "camera_matrix", k)
        object.__setattr__(self, "distortion", d)

    @property
    def fx_px(self) -> float:
        return float(self.camera_matrix[0, 0])

    @property
    def fy_px(self) -> float:
        return float(self.camera_matrix[1, 1])

    def check_image_size(self, width_px: int, height_px: int, source: str = "the camera") -> None:
        if (width_px, height_px) != (self.width_px, self.height_px):
            raise CalibrationFileError(
                f"frames from {source} are {width_px}x{height_px} but the camera calibration is for "
                f"{self.width_px}x{self.height_px}: set the camera to {self.width_px}x{self.height_px} "
                "or recalibrate at this resolution"
            )

    # -- ROS camera_info YAML --------------------------------------------------------
    def to_ros_dict(self) -> dict[str, Any]:
        k = self.camera_matrix
        p = np.zeros((3, 4))
        p[:3, :3] = k  # monocular: P = [K | 0] for the (unrectified) image
        return {
            "image_width": int(self.width_px),
            "image_height": int(self.height_px),
            "camera_name": self.camera_name,
            "camera_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in k.reshape(-1)]},
            "distortion_model": "plumb_bob" if self.distortion.size == 5 else "rational_polynomial",
            "distortion_coefficients": {
                "rows": 1,
                "cols": int(self.distortion.size),
                "data": [float(v) for v in self.distortion],
            },
            "rectification_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in np.eye(3).reshape(-1)]},
            "projection_matrix": {"rows": 3, "cols": 4, "data": [float(v) for v in p.reshape(-1)]},
        }

    def save(self, path: Path, comment: str | None = None) -> None:
        header = "ROS camera_info (camera_calibration_parsers format), written by 'host calibrate intrinsics'"
        write_commented_yaml(path, header + (f"\n{comment}" if comment else ""), self.to_ros_dict())

    @staticmethod
    def load(path: Path) -> "CameraIntrinsics":
        path = Path(path)
        fix = "run 'host calibrate intrinsics' (docs/calibration.md) or pass the right --calibration"
        data = _read_yaml(path, "camera calibration", fix)
        from host.schema import validate

        validate("camera", data, str(path), CalibrationFileError)  # types, ranges, finite numbers
        try:
            width, height = int(data["image_width"]), int(data["image_height"])
        except (KeyError, TypeError, ValueError):
            raise CalibrationFileError(
                f"camera file '{path}' has no valid image_width/image_height: it must be a ROS camera_info YAML ({fix})"
            ) from None
        model = str(data.get("distortion_model", "plumb_bob"))
        if model not in ("plumb_bob", "rational_polynomial"):
            raise CalibrationFileError(
                f"camera file '{path}': distortion_model '{model}' is not supported (use plumb_bob)"
            )
        k = _matrix(data, "camera_matrix", 3, 3, path)
        d = _matrix(data, "distortion_coefficients", 1, -1, path)
        if width <= 0 or height <= 0 or k[0, 0] <= 0 or k[1, 1] <= 0 or k[2, 2] != 1.0:
            raise CalibrationFileError(f"camera file '{path}' has an invalid size or camera matrix: {fix}")
        if not (0 <= k[0, 2] <= width and 0 <= k[1, 2] <= height):
            raise CalibrationFileError(
                f"camera file '{path}': principal point ({k[0, 2]:.0f}, {k[1, 2]:.0f}) lies outside the "
                f"{width}x{height} image: the file is inconsistent, recalibrate"
            )
        return CameraIntrinsics(width, height, k, d, str(data.get("camera_name", "camera")))


# ---------------------------------------------------------------------- floor pose
@dataclass(frozen=True)
class FloorPose:
    """Rigid transform floor → camera: ``X_cam = R X_floor + t`` (metres)."""

    rvec: np.ndarray  # Rodrigues vector (3,)
    tvec_m: np.ndarray  # (3,)
    reprojection_error_mm: float | None = None
    source: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "rvec", np.asarray(self.rvec, dtype=float).reshape(3))
        object.__setattr__(self, "tvec_m", np.asarray(self.tvec_m, dtype=float).reshape(3))

    @property
    def rotation(self) -> np.ndarray:
        return cv2.Rodrigues(self.rvec)[0]

    @property
    def camera_position_m(self) -> np.ndarray:
        """The camera's optical centre in the floor frame."""
        return -self.rotation.T @ self.tvec_m

    @staticmethod
    def looking_down(
        camera_position_m: tuple[float, float, float],
        tilt_toward_y_rad: float = 0.0,
        roll_rad: float = 0.0,
    ) -> "FloorPose":
        """A camera above the floor looking down, image top toward +y (far side of the table).

        ``tilt_toward_y_rad`` pitches the optical axis toward +y (a camera mounted at the near
        edge looking across); ``roll_rad`` turns the image about the optical axis.
        """
        # Straight down: camera x = floor x, camera y = -floor y, camera z = -floor z.
        r_down = np.diag([1.0, -1.0, -1.0])
        c, s = math.cos(tilt_toward_y_rad), math.sin(tilt_toward_y_rad)
        # pitch about the camera x axis so the optical axis leans toward +y on the floor
        r_tilt = np.array([[1, 0, 0], [0, c, s], [0, -s, c]], dtype=float)
        cr, sr = math.cos(roll_rad), math.sin(roll_rad)
        r_roll = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]], dtype=float)
        r = r_roll @ r_tilt @ r_down
        t = -r @ np.asarray(camera_position_m, dtype=float)
        return FloorPose(cv2.Rodrigues(r)[0].reshape(3), t)

    def to_dict(self) -> dict[str, Any]:
        pos = self.camera_position_m
        out: dict[str, Any] = {
            "format": FLOOR_FORMAT,
            "version": FLOOR_VERSION,
            "frame": "floor: x right, y away from the camera's bottom edge, z up; X_cam = R(rvec) X_floor + tvec",
            "rvec": [float(v) for v in self.rvec],
            "tvec_m": [float(v) for v in self.tvec_m],
            "camera_position_m": [round(float(v), 6) for v in pos],
        }
        if self.reprojection_error_mm is not None:
            out["reprojection_error_mm"] = round(float(self.reprojection_error_mm), 4)
        if self.source:
            out["source"] = self.source
        return out

    def save(self, path: Path) -> None:
        write_commented_yaml(path, "Floor pose, written by 'host calibrate floor' (docs/calibration.md)", self.to_dict())

    @staticmethod
    def load(path: Path) -> "FloorPose":
        path = Path(path)
        fix = "run 'host calibrate floor' (docs/calibration.md)"
        data = read_versioned(path, "floor pose", fix, FLOOR_FORMAT, FLOOR_VERSION)
        from host.schema import validate

        validate("floor", data, str(path), CalibrationFileError)
        try:
            rvec = np.asarray(data["rvec"], dtype=float).reshape(3)
            tvec = np.asarray(data["tvec_m"], dtype=float).reshape(3)
        except (KeyError, TypeError, ValueError):
            raise CalibrationFileError(f"floor pose file '{path}' needs 'rvec' and 'tvec_m' (3 numbers each): {fix}") from None
        pose = FloorPose(rvec, tvec, data.get("reprojection_error_mm"), str(data.get("source", "")))
        if pose.camera_position_m[2] <= 0:
            raise CalibrationFileError(f"floor pose file '{path}' puts the camera below the floor (rvec and tvec_m "
                                       f"place it at z = {pose.camera_position_m[2]:.3f} m): {fix}")
        return pose


# ---------------------------------------------------------------------- the model
@dataclass(frozen=True)
class CameraModel:
    """Intrinsics + floor pose: pixel ↔ floor coordinates on a plane at height ``z_m``."""

    intrinsics: CameraIntrinsics
    floor: FloorPose
    _r: np.ndarray = field(init=False, repr=False, compare=False)
    _c: np.ndarray = field(init=False, repr=False, compare=False)
    _plane_floats: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_r", self.floor.rotation)
        object.__setattr__(self, "_c", self.floor.camera_position_m)
        # R's nine entries row by row, then the camera centre: points_to_plane's plain floats
        object.__setattr__(self, "_plane_floats", tuple(self._r.ravel().tolist()) + tuple(self._c.tolist()))

    @property
    def width_px(self) -> int:
        return self.intrinsics.width_px

    @property
    def height_px(self) -> int:
        return self.intrinsics.height_px

    def floor_to_pixel(self, points_m: np.ndarray) -> np.ndarray:
        """Project N×3 floor-frame points (z = height) to distorted pixels (N×2)."""
        pts = np.asarray(points_m, dtype=float).reshape(-1, 3)
        uv, _ = cv2.projectPoints(
            pts, self.floor.rvec, self.floor.tvec_m, self.intrinsics.camera_matrix, self.intrinsics.distortion
        )
        return uv.reshape(-1, 2)

    def undistort_normalised(self, uv_px: np.ndarray) -> np.ndarray:
        """Distorted pixels (N×2) → ideal normalised image coordinates (N×2)."""
        pts = np.asarray(uv_px, dtype=float).reshape(-1, 1, 2)
        n = cv2.undistortPoints(
            pts, self.intrinsics.camera_matrix, self.intrinsics.distortion, criteria=_UNDISTORT_CRITERIA
        )
        return n.reshape(-1, 2)

    def normalised_to_plane(self, xy_n: np.ndarray, z_m: float) -> np.ndarray:
        """Normalised camera rays (N×2) → their intersection with the plane z = z_m (N×2 floor x, y)."""
        xy_n = np.asarray(xy_n, dtype=float).reshape(-1, 2)
        rays_cam = np.column_stack([xy_n, np.ones(len(xy_n))])
        rays = rays_cam @ self._r  # = (R^T d)^T for each row: direction in the floor frame
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (z_m - self._c[2]) / rays[:, 2]
        out = self._c[:2] + s[:, None] * rays[:, :2]
        out[~(s > 0)] = np.nan  # the ray never reaches the plane in front of the camera
        return out

    def pixel_to_floor(self, uv_px: np.ndarray, z_m: float = 0.0) -> np.ndarray:
        """Distorted pixels (N×2) → floor x, y (N×2) of the points on the plane at height z_m."""
        return self.normalised_to_plane(self.undistort_normalised(uv_px), z_m)

    def points_to_plane(self, uv_px: list[tuple[float, float]], z_m: float) -> list[tuple[float, float] | None]:
        """:meth:`pixel_to_floor` for a few points on plain floats (None: the ray misses the plane).

        The localiser's per-frame path: on two points, the dozen numpy calls of the array
        version cost ten times the arithmetic, more still with the caches cold from a frame.
        The same rays and the same intersection, to the last bits of a different summation order.
        """
        r00, r01, r02, r10, r11, r12, r20, r21, r22, cx, cy, cz = self._plane_floats
        out: list[tuple[float, float] | None] = []
        for xn, yn in self.undistort_normalised(np.asarray(uv_px, dtype=float)).tolist():
            # the ray (xn, yn, 1) in the floor frame: R^T d
            dx, dy, dz = xn * r00 + yn * r10 + r20, xn * r01 + yn * r11 + r21, xn * r02 + yn * r12 + r22
            s = (z_m - cz) / dz if dz != 0.0 else math.nan
            out.append((cx + s * dx, cy + s * dy) if s > 0.0 and math.isfinite(s) else None)
        return out

    def metres_per_pixel(self, uv_px: tuple[float, float], z_m: float) -> float:
        """Local isotropic scale (√|det J|) of the pixel → plane map at a pixel, in m/px."""
        u, v = uv_px
        pts = np.array([[u, v], [u + 1.0, v], [u, v + 1.0]])
        xy = self.pixel_to_floor(pts, z_m)
        j = np.column_stack([xy[1] - xy[0], xy[2] - xy[0]])
        return float(math.sqrt(abs(np.linalg.det(j))))

    def save(self, camera_yaml: Path, floor_yaml: Path) -> None:
        self.intrinsics.save(camera_yaml)
        self.floor.save(floor_yaml)


def load_camera_model(camera_yaml: Path, floor_yaml: Path) -> CameraModel:
    """Load intrinsics (ROS camera_info YAML) and the floor pose; one-line errors on bad files."""
    return CameraModel(CameraIntrinsics.load(Path(camera_yaml)), FloorPose.load(Path(floor_yaml)))
