"""The run's channels in Foxglove's standard message types, shared by the live server
(``host run --foxglove``) and the MCAP export (``host export RUN --mcap``): both build every
message here, so a live session and a file show the same topics, frames and fields.

Topics (docs/foxglove.md):

======================  ==========================  ===============================================
``/step``               JSON (schema tde_robot.Step) every column of steps.csv (NaN → null): plot
                                                    errors, s, K̂, duties, torques, flags
``/pose/measured``      foxglove.PoseInFrame        the tracker's pose (absent while the marker is lost)
``/pose/estimated``     foxglove.PoseInFrame        the estimator's pose
``/pose/reference``     foxglove.PoseInFrame        the reference (heading θ_d)
``/pose/true``          foxglove.PoseInFrame        the sim's ground truth (sim only)
``/tf``                 foxglove.FrameTransforms    floor → robot (estimate) every step; floor →
                                                    camera with the scene
``/scene``              foxglove.SceneUpdate        the reference path, the arena and its margin,
                                                    the robot's body (locked to frame ``robot``)
``/camera/image``       foxglove.CompressedImage    the camera frame (JPEG), frame ``camera``
``/camera/annotations`` foxglove.ImageAnnotations   the marker as detected, its heading, the
                                                    estimate and the reference path, in pixels
``/camera/calibration`` foxglove.CameraCalibration  intrinsics, with the scene
``/events``             foxglove.Log                events.log lines (export) / host warnings (live)
======================  ==========================  ===============================================

Frames: ``floor`` (the arena's, metres, z up), ``robot`` (the estimate's reference point C),
``camera`` (the optical frame of the calibration: x right, y down, z forward). Times are the
run's: ``log_time`` of a step is its ``t_s`` in nanoseconds, exactly as steps.csv has it; a
frame is logged at the time the loop took it, stamped with its capture time.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

import foxglove
from foxglove.channels import (CameraCalibrationChannel, CompressedImageChannel, FrameTransformsChannel,
                               ImageAnnotationsChannel, LogChannel, PoseInFrameChannel, SceneUpdateChannel)
from foxglove.messages import (CameraCalibration, CircleAnnotation, Color, CompressedImage, CubePrimitive,
                               FrameTransform, FrameTransforms, ImageAnnotations, LinePrimitive, LinePrimitiveLineType,
                               Log, LogLevel, Point2, Point3, PointsAnnotation, PointsAnnotationType, Pose,
                               PoseInFrame, Quaternion, SceneEntity, SceneUpdate, TextAnnotation, Timestamp, Vector3)
from host.runlog import STEP_COLUMNS

COL = {name: i for i, name in enumerate(STEP_COLUMNS)}
FLOOR, ROBOT, CAMERA = "floor", "robot", "camera"
POSE_TOPICS = {  # topic → the step row's (x, y, θ) columns
    "/pose/measured": ("x_m", "y_m", "theta_rad"),
    "/pose/estimated": ("x_est_m", "y_est_m", "theta_est_rad"),
    "/pose/reference": ("x_ref_m", "y_ref_m", "theta_ref_rad"),
    "/pose/true": ("x_true_m", "y_true_m", "theta_true_rad"),
}
STEP_SCHEMA = {
    "title": "tde_robot.Step", "type": "object",
    "description": "one control step: the columns of steps.csv (host/runlog.py), null where not applicable",
    "properties": {name: {"type": ["number", "null"]} for name in STEP_COLUMNS},
}
# the live view's colours (host/view/render.py), as RGBA 0..1
CYAN, YELLOW, MAGENTA = Color(r=0.16, g=0.9, b=1.0, a=1.0), Color(r=1.0, g=0.84, b=0.16, a=1.0), \
    Color(r=0.92, g=0.24, b=0.92, a=1.0)
GREY, WHITE, RED = Color(r=0.6, g=0.6, b=0.6, a=1.0), Color(r=1.0, g=1.0, b=1.0, a=1.0), \
    Color(r=0.94, g=0.27, b=0.27, a=1.0)
SHADE = Color(r=0.0, g=0.0, b=0.0, a=0.6)


def ns(t_s: float) -> int:
    """Run seconds → the nanoseconds Foxglove and MCAP use (clamped at 0: they are unsigned)."""
    return max(0, int(round(t_s * 1e9)))


def stamp(t_ns: int) -> Timestamp:
    return Timestamp(t_ns // 1_000_000_000, t_ns % 1_000_000_000)


def yaw_quaternion(theta_rad: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(theta_rad / 2), w=math.cos(theta_rad / 2))


def matrix_quaternion(r: np.ndarray) -> Quaternion:
    """A rotation matrix as a unit quaternion (Shepperd's method: stable for every rotation)."""
    m = np.asarray(r, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = 0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, x, y, z = (m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        w, x, y, z = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        w, x, y, z = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s
    return Quaternion(x=x, y=y, z=z, w=w)


def _pose(x: float, y: float, theta: float, z: float = 0.0) -> Pose:
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=yaw_quaternion(theta if math.isfinite(theta) else 0.0))


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


@dataclass(frozen=True)
class SceneGeometry:
    """What the scene draws, fixed for a run: the reference path (N×2, m), the arena (width,
    height, margin in m, or None), the robot's footprint (m) and, with a camera, its model."""

    path_m: np.ndarray
    arena_m: tuple[float, float, float] | None = None
    robot_size_m: tuple[float, float, float] = (0.12, 0.10, 0.05)
    camera_model: object | None = None  # host.vision.geometry.CameraModel
    marker_height_m: float = 0.0  # where the camera sees the path and poses drawn over the image


class RunChannels:
    """The channels of one run on a Foxglove context (a live server, an MCAP file, or both)."""

    def __init__(self, context: foxglove.Context, geometry: SceneGeometry) -> None:
        self.geometry = geometry
        self.step = foxglove.Channel("/step", schema=foxglove.Schema(
            name="tde_robot.Step", encoding="jsonschema", data=json.dumps(STEP_SCHEMA).encode()),
            message_encoding="json", context=context)
        self.poses = {topic: PoseInFrameChannel(topic, context=context) for topic in POSE_TOPICS}
        self._pose_cols = {topic: tuple(COL[c] for c in cols) for topic, cols in POSE_TOPICS.items()}
        self.tf = FrameTransformsChannel("/tf", context=context)
        self.scene = SceneUpdateChannel("/scene", context=context)
        self.events = LogChannel("/events", context=context)
        self.image = self.annotations = self.calibration = None
        model = geometry.camera_model
        self._path_px: list[Point2] = []
        if model is not None:
            self.image = CompressedImageChannel("/camera/image", context=context)
            self.annotations = ImageAnnotationsChannel("/camera/annotations", context=context)
            self.calibration = CameraCalibrationChannel("/camera/calibration", context=context)
            self._path_px = [Point2(x=float(u), y=float(v)) for u, v in self._project(geometry.path_m)]

    # ------------------------------------------------------------------ steps
    def log_step(self, row: Sequence[float]) -> None:
        """One step row (STEP_COLUMNS): /step, the poses, floor → robot."""
        t_ns = ns(row[0])
        ts = stamp(t_ns)
        self.step.log(json.dumps({name: (v if math.isfinite(v) else None) for name, v in zip(STEP_COLUMNS, row)}),
                      log_time=t_ns)
        for topic, (ix, iy, ith) in self._pose_cols.items():
            x, y, th = row[ix], row[iy], row[ith]
            if _finite(x, y):
                self.poses[topic].log(PoseInFrame(timestamp=ts, frame_id=FLOOR, pose=_pose(x, y, th)), log_time=t_ns)
        x, y, th = row[COL["x_est_m"]], row[COL["y_est_m"]], row[COL["theta_est_rad"]]
        if _finite(x, y, th):
            self.tf.log(FrameTransforms(transforms=[FrameTransform(
                timestamp=ts, parent_frame_id=FLOOR, child_frame_id=ROBOT, translation=Vector3(x=x, y=y, z=0.0),
                rotation=yaw_quaternion(th))]), log_time=t_ns)

    # ------------------------------------------------------------------ scene
    def log_scene(self, t_ns: int) -> None:
        """The fixed parts: path, arena, robot body, and the camera's pose and intrinsics."""
        g, ts = self.geometry, stamp(t_ns)
        entities = [SceneEntity(timestamp=ts, frame_id=FLOOR, id="reference_path", lines=[LinePrimitive(
            type=LinePrimitiveLineType.LineLoop, thickness=2.0, scale_invariant=True, color=MAGENTA,
            points=[Point3(x=float(x), y=float(y), z=0.001) for x, y in g.path_m])])]
        if g.arena_m is not None:
            w, h, margin = g.arena_m
            entities.append(SceneEntity(timestamp=ts, frame_id=FLOOR, id="arena", lines=[
                _rectangle(w / 2, h / 2, WHITE, 3.0), _rectangle(w / 2 - margin, h / 2 - margin, RED, 1.0)]))
        lx, ly, lz = g.robot_size_m
        entities.append(SceneEntity(timestamp=ts, frame_id=ROBOT, id="robot", frame_locked=True, cubes=[CubePrimitive(
            pose=_pose(0.0, 0.0, 0.0, lz / 2), size=Vector3(x=lx, y=ly, z=lz), color=Color(r=1.0, g=0.84, b=0.16, a=0.6))]))
        self.scene.log(SceneUpdate(entities=entities), log_time=t_ns)
        model = g.camera_model
        if model is not None:
            floor = model.floor  # X_cam = R X_floor + t: the camera's pose in the floor is (Rᵀ, −Rᵀ t)
            c = floor.camera_position_m
            self.tf.log(FrameTransforms(transforms=[FrameTransform(
                timestamp=ts, parent_frame_id=FLOOR, child_frame_id=CAMERA,
                translation=Vector3(x=float(c[0]), y=float(c[1]), z=float(c[2])),
                rotation=matrix_quaternion(floor.rotation.T))]), log_time=t_ns)
            intr = model.intrinsics
            k = np.asarray(intr.camera_matrix, dtype=float)
            p = np.hstack([k, np.zeros((3, 1))])
            self.calibration.log(CameraCalibration(  # type: ignore[union-attr]
                timestamp=ts, frame_id=CAMERA, width=int(intr.width_px), height=int(intr.height_px),
                distortion_model="plumb_bob", D=[float(v) for v in np.ravel(intr.distortion)],
                K=[float(v) for v in k.ravel()], R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                P=[float(v) for v in p.ravel()]), log_time=t_ns)

    # ----------------------------------------------------------------- camera
    def log_frame(self, jpeg: bytes, log_ns: int, capture_ns: int, pixel_uv: tuple[float, float] | None,
                  pose: tuple[float, float, float] | None, confidence: float, frame_index: int,
                  row: Sequence[float] | None) -> None:
        """A camera frame (JPEG) with its annotations: ``pose`` is the tracker's (None: lost),
        ``row`` the newest step's (for the estimate and the reference drawn over the image)."""
        if self.image is None:
            return
        ts = stamp(capture_ns)  # annotations carry the image's stamp: that is how the panel pairs them
        self.image.log(CompressedImage(timestamp=ts, frame_id=CAMERA, data=jpeg, format="jpeg"), log_time=log_ns)
        circles, points, texts = [], [], []
        if self._path_px:
            points.append(PointsAnnotation(timestamp=ts, type=PointsAnnotationType.LineLoop, points=self._path_px,
                                           outline_color=MAGENTA, thickness=1.0))
        found = pixel_uv is not None and pose is not None and _finite(*pixel_uv)
        if found:
            u, v = pixel_uv  # type: ignore[misc]
            circles.append(CircleAnnotation(timestamp=ts, position=Point2(x=u, y=v), diameter=16.0, thickness=2.0,
                                            outline_color=CYAN))
            if _finite(*pose):  # type: ignore[misc]
                base, tip = self._project(np.array([pose[:2], [pose[0] + 0.12 * math.cos(pose[2]),  # type: ignore[index]
                                                               pose[1] + 0.12 * math.sin(pose[2])]]))  # type: ignore[index]
                points.append(PointsAnnotation(timestamp=ts, type=PointsAnnotationType.LineList, outline_color=CYAN,
                                               thickness=2.0, points=[Point2(x=u, y=v),
                                                                      Point2(x=u + tip[0] - base[0], y=v + tip[1] - base[1])]))
        if row is not None:
            for cols, colour, d in ((("x_est_m", "y_est_m"), YELLOW, 18.0), (("x_ref_m", "y_ref_m"), MAGENTA, 10.0)):
                x, y = row[COL[cols[0]]], row[COL[cols[1]]]
                if _finite(x, y):
                    (pu, pv), = self._project(np.array([[x, y]]))
                    circles.append(CircleAnnotation(timestamp=ts, position=Point2(x=float(pu), y=float(pv)),
                                                    diameter=d, thickness=1.5, outline_color=colour))
        label = f"frame {frame_index}  " + (f"marker {confidence:.2f}" if found else "marker lost")
        texts.append(TextAnnotation(timestamp=ts, position=Point2(x=8.0, y=20.0), text=label, font_size=14.0,
                                    text_color=CYAN if found else RED, background_color=SHADE))
        self.annotations.log(ImageAnnotations(  # type: ignore[union-attr]
            timestamp=ts, circles=circles, points=points, texts=texts), log_time=log_ns)

    # ----------------------------------------------------------------- events
    def log_event(self, t_ns: int, message: str, level: LogLevel = LogLevel.Info, name: str = "run") -> None:
        self.events.log(Log(timestamp=stamp(t_ns), level=level, message=message, name=name), log_time=t_ns)

    def _project(self, xy_m: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
        pts = np.column_stack([xy, np.full(len(xy), self.geometry.marker_height_m)])
        return self.geometry.camera_model.floor_to_pixel(pts)  # type: ignore[union-attr]


def _rectangle(hx: float, hy: float, colour: Color, thickness: float) -> LinePrimitive:
    return LinePrimitive(type=LinePrimitiveLineType.LineLoop, thickness=thickness, scale_invariant=True, color=colour,
                         points=[Point3(x=sx * hx, y=sy * hy, z=0.0) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def event_level(message: str) -> LogLevel:
    """events.log has no levels: its words carry them."""
    low = message.lower()
    if low.startswith("error") or "stopped" in low or "arena margin" in low:
        return LogLevel.Error
    if low.startswith("warning") or "held" in low or "lost" in low:
        return LogLevel.Warning
    return LogLevel.Info
