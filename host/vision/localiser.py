"""Frame → one :class:`PoseMeasurement` per robot, in floor metres.

The tracker finds the patches in pixels; only those two points are undistorted and cast
onto the plane at the marker's height (not the floor: a marker 9 cm up seen from 1.5 m
would otherwise be placed up to ~6 cm too far out near the image edges). The pose is the
reference point C = patch midpoint + ``reference_offset_m`` along the heading, the heading
the rear → front vector. A single-colour target gives a position with ``theta_rad = nan``.

One-disc fallback: when one disc of a two-disc marker is hidden (a hand, a cable, the
image border), the position comes from the visible disc and its known offset along a
predicted heading (``heading_fn`` if the caller has an estimator, else the last measured
heading extrapolated at the last turn rate), ``theta_rad`` is NaN (heading not measured:
the estimator keeps its own) and ``position_noise_m`` is raised by the lever arm times
the heading's uncertainty. With no recent heading there is no pose.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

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


HeadingFn = Callable[[str, float], float | None]  # (robot, capture time) -> heading (rad) or None


@dataclass(frozen=True)
class OneDiscConfig:
    base_noise_m: float = 0.003  # σ of a one-disc position before the heading's share
    heading_sigma_rad: float = 0.03  # σ of the predicted heading right after a two-disc frame
    heading_growth_rad_s: float = 0.5  # … growing with the time since (turn rate uncertainty)
    max_age_s: float = 1.0  # no two-disc heading for this long: no one-disc pose
    confidence: float = 0.75  # cap: usable, but below a two-disc measurement


class Localiser:
    """Tracks every configured robot and converts the result to floor coordinates."""

    def __init__(self, model: CameraModel | None, markers: MarkerSet, config: TrackerConfig | None = None,
                 heading_fn: HeadingFn | None = None, one_disc: OneDiscConfig | None = None) -> None:
        self.model = model
        self.markers = markers
        self.trackers = [MarkerTracker(r, model, config) for r in markers.robots]
        self.heading_fn = heading_fn
        self.one_disc = one_disc or OneDiscConfig()
        self._size_checked = False
        self._headings: dict[str, tuple[float, float, float]] = {}  # robot -> (t_s, theta, omega)

    def reset(self) -> None:
        for t in self.trackers:
            t.reset()
        self._headings.clear()

    def _heading_at(self, robot: str, t_s: float) -> tuple[float, float] | None:
        """Predicted heading and its σ at ``t_s`` (estimator's if wired, else the last measured)."""
        cfg = self.one_disc
        last = self._headings.get(robot)
        age = t_s - last[0] if last is not None else None
        if self.heading_fn is not None:
            th = self.heading_fn(robot, t_s)
            if th is not None and math.isfinite(th):
                return th, cfg.heading_sigma_rad
        if last is None or age is None or not 0.0 <= age <= cfg.max_age_s:
            return None
        return last[1] + last[2] * age, cfg.heading_sigma_rad + cfg.heading_growth_rad_s * age

    def _remember_heading(self, robot: str, t_s: float, theta: float) -> None:
        last = self._headings.get(robot)
        omega = 0.0
        if last is not None and 0.0 < t_s - last[0] <= 0.2:
            omega = math.remainder(theta - last[1], 2 * math.pi) / (t_s - last[0])
            omega = 0.5 * omega + 0.5 * last[2]
        self._headings[robot] = (t_s, theta, omega)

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
        if res.one_disc is not None and robot.rear is not None:
            return self._one_disc(robot, res, t_s)
        if res.rear is None:
            point, = self.model.points_to_plane([res.front.uv_px], robot.height_m)
            if point is None:
                return Localisation(res, PoseMeasurement(t_s, None, 0.0, robot.name, res.centre_px))
            x, y = point
            pose = Pose2D(x, y, float("nan"))
            return Localisation(res, PoseMeasurement(t_s, pose, res.confidence, robot.name, res.centre_px), (x, y))
        front_m, rear_m = self.model.points_to_plane([res.front.uv_px, res.rear.uv_px], robot.height_m)
        if front_m is None or rear_m is None:
            return Localisation(res, PoseMeasurement(t_s, None, 0.0, robot.name, res.centre_px))
        (fx, fy), (rx, ry) = front_m, rear_m
        # The patch midpoint is the marker's centre only if the patches sit symmetrically
        # about it; use the configured offsets so asymmetric layouts stay exact.
        f_off, r_off = robot.front.offset_m, robot.rear.offset_m
        theta = math.atan2(fy - ry, fx - rx)
        c, s = math.cos(theta), math.sin(theta)
        w = -r_off / (f_off - r_off) if f_off != r_off else 0.5  # marker centre between the patches
        mx, my = rx + w * (fx - rx), ry + w * (fy - ry)
        cx, cy = mx + robot.reference_offset_m * c, my + robot.reference_offset_m * s
        pose = Pose2D(cx, cy, theta)
        meas = PoseMeasurement(t_s, pose, res.confidence, robot.name, res.centre_px)
        if res.confidence >= 0.5:
            self._remember_heading(robot.name, t_s, theta)
        return Localisation(res, meas, front_m, rear_m)

    def _one_disc(self, robot: RobotMarker, res: TrackResult, t_s: float) -> Localisation:
        """Position from the one visible disc, its offset and a predicted heading (theta NaN)."""
        front = res.one_disc == "front"
        obs, patch = (res.front, robot.front) if front else (res.rear, robot.rear)
        heading = self._heading_at(robot.name, t_s)
        disc_m, = self.model.points_to_plane([obs.uv_px], robot.height_m)
        if heading is None or disc_m is None:
            return Localisation(res, PoseMeasurement(t_s, None, 0.0, robot.name, res.centre_px))
        dx, dy = disc_m
        theta, sigma_th = heading
        c, s = math.cos(theta), math.sin(theta)
        f_off, r_off = robot.front.offset_m, robot.rear.offset_m
        w = -r_off / (f_off - r_off) if f_off != r_off else 0.5
        mid_off = r_off + w * (f_off - r_off)  # marker centre's offset along the heading
        lever = mid_off - patch.offset_m + robot.reference_offset_m  # disc → C along the heading
        cx, cy = dx + lever * c, dy + lever * s
        cfg = self.one_disc
        sigma = math.hypot(cfg.base_noise_m, abs(lever) * sigma_th)
        pose = Pose2D(cx, cy, float("nan"))
        conf = min(res.confidence, cfg.confidence)
        meas = PoseMeasurement(t_s, pose, conf, robot.name, res.centre_px, position_noise_m=sigma)
        return Localisation(res, meas, disc_m if front else None, None if front else disc_m)


def load_localiser(
    camera_yaml: str | Path,
    floor_yaml: str | Path,
    marker_yaml: str | Path,
    config: TrackerConfig | None = None,
) -> Localiser:
    """Build a :class:`Localiser` from the calibration files (one-line errors on bad files)."""
    model = load_camera_model(Path(camera_yaml), Path(floor_yaml))
    return Localiser(model, MarkerSet.load(Path(marker_yaml)), config)
