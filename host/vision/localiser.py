"""Frame → one :class:`PoseMeasurement` per robot, in floor metres.

The tracker finds the patches in pixels; only those two points are undistorted and cast
onto the plane at the marker's height (not the floor: a marker 9 cm up seen from 1.5 m
would otherwise be placed up to ~6 cm too far out near the image edges). The pose is the
reference point C = patch midpoint + ``reference_offset_m`` along the heading, the heading
the rear → front vector. A single-colour target gives a position with ``theta_rad = nan``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from host.interfaces import Frame, Pose2D, PoseMeasurement
from host.vision.geometry import CameraModel, load_camera_model
from host.vision.marker import MarkerSet, RobotMarker
from host.vision.tracker import MarkerTracker, TrackerConfig, TrackResult

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Localisation:
    """Both views of one robot in one frame: the pixel result and the floor pose."""

    track: TrackResult
    measurement: PoseMeasurement
    front_m: tuple[float, float] | None = None  # patch centres on the marker plane
    rear_m: tuple[float, float] | None = None


class Localiser:
    """Tracks every configured robot and converts the result to floor coordinates."""

    def __init__(self, model: CameraModel | None, markers: MarkerSet, config: TrackerConfig | None = None) -> None:
        self.model = model
        self.markers = markers
        self.trackers = [MarkerTracker(r, model, config) for r in markers.robots]
        self._size_checked = False

    def reset(self) -> None:
        for t in self.trackers:
            t.reset()

    def measure(self, frame: Frame) -> list[PoseMeasurement]:
        """One measurement per robot (marker-file order); pose None / low confidence when unsure."""
        return [loc.measurement for loc in self.localise(frame.image, frame.capture_time_s)]

    def localise(self, image: np.ndarray, capture_time_s: float) -> list[Localisation]:
        if image is None or image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError("the tracker needs 8-bit BGR frames (H x W x 3 uint8)")
        if not self._size_checked and self.model is not None:
            self.model.intrinsics.check_image_size(image.shape[1], image.shape[0])
            self._size_checked = True
        return [self.to_floor(t.marker, t.update(image, capture_time_s), capture_time_s) for t in self.trackers]

    def to_floor(self, robot: RobotMarker, res: TrackResult, t_s: float) -> Localisation:
        """Floor pose of one robot from its pixel result (undistorts only the patch centres)."""
        if not res.found or res.centre_px is None:
            return Localisation(res, PoseMeasurement(t_s, None, 0.0, robot.name, None))
        if self.model is None:  # pixels only (host track without a calibration)
            return Localisation(res, PoseMeasurement(t_s, None, res.confidence, robot.name, res.centre_px))
        if res.rear is None:
            (x, y), = self.model.pixel_to_floor(np.array([res.front.uv_px]), robot.height_m)
            if not (math.isfinite(x) and math.isfinite(y)):
                return Localisation(res, PoseMeasurement(t_s, None, 0.0, robot.name, res.centre_px))
            pose = Pose2D(float(x), float(y), float("nan"))
            return Localisation(res, PoseMeasurement(t_s, pose, res.confidence, robot.name, res.centre_px), (x, y))
        pts = self.model.pixel_to_floor(np.array([res.front.uv_px, res.rear.uv_px]), robot.height_m)
        (fx, fy), (rx, ry) = pts
        if not np.all(np.isfinite(pts)):
            return Localisation(res, PoseMeasurement(t_s, None, 0.0, robot.name, res.centre_px))
        # The patch midpoint is the marker's centre only if the patches sit symmetrically
        # about it; use the configured offsets so asymmetric layouts stay exact.
        f_off, r_off = robot.front.offset_m, robot.rear.offset_m
        theta = math.atan2(fy - ry, fx - rx)
        c, s = math.cos(theta), math.sin(theta)
        w = -r_off / (f_off - r_off) if f_off != r_off else 0.5  # marker centre between the patches
        mx, my = rx + w * (fx - rx), ry + w * (fy - ry)
        cx, cy = mx + robot.reference_offset_m * c, my + robot.reference_offset_m * s
        pose = Pose2D(float(cx), float(cy), float(theta))
        meas = PoseMeasurement(t_s, pose, res.confidence, robot.name, res.centre_px)
        return Localisation(res, meas, (float(fx), float(fy)), (float(rx), float(ry)))


def load_localiser(
    camera_yaml: str | Path,
    floor_yaml: str | Path,
    marker_yaml: str | Path,
    config: TrackerConfig | None = None,
) -> Localiser:
    """Build a :class:`Localiser` from the calibration files (one-line errors on bad files)."""
    model = load_camera_model(Path(camera_yaml), Path(floor_yaml))
    return Localiser(model, MarkerSet.load(Path(marker_yaml)), config)
