"""The software camera: renders each robot's marker through the real camera model.

It implements :class:`host.interfaces.Camera` on a :class:`host.clock.VirtualClock`:
frames are captured at ``t0 + k / fps`` as the clock advances (``truth_fn(t)`` gives each
robot's true pose at capture time ``t``), become readable ``latency_s`` later, and
:meth:`SoftwareCamera.read` returns the newest readable frame not yet returned.

The image is formed the way a webcam forms it: the background (table with a wood-like
texture, the floor around it, distractor objects) and the marker plate with its colour
discs are painted through the same intrinsics, distortion, floor pose and marker height
the tracker uses; edges are anti-aliased by the pixel's footprint (sub-pixel exact), the
exposure smears the moving discs (motion blur; the plate is painted at mid-exposure), the
lens adds a Gaussian blur, a lighting gradient and an optional shadow band darken parts of
the table, then sensor noise, 8-bit quantisation and JPEG compression follow.

Speed (≥ 500 frames/s at 640×480; ~1000 measured): the static background is rendered
once, with a small pool of independently noised + JPEG-compressed copies (so the noise
away from the markers repeats every few frames); per frame only the region around each
marker is rendered, noised with fresh noise and JPEG-compressed on the 8×8 block grid,
and pasted into a pool background (a reused buffer: :meth:`MarkerRenderer._canvas`). Per-frame
randomness comes from ``(seed, frame index)`` (:class:`FrameRandom`) so a frame's pixels do not
depend on which other frames were read.

A real webcam's faults (:class:`WebcamFaults`, scenario keys ``sim.webcam``; each off by
default, ``bench_realistic`` turns on all): auto-exposure hunting and white-balance drift
(per-frame channel gains), mains flicker integrated over the exposure time (a 10 ms
exposure under 50 Hz light sees none; 16 ms sees ±20 % of the light's modulation),
motion blur from the exposure time (``exposure_s``), the calibration's lens distortion
(``distortion``: rendered through it, and the tracker is given the same calibration),
dropped and duplicated frames (the driver repeating the last buffer with a new
timestamp), same-colour clutter scattered on the table, and rolling-shutter timing (a row
is exposed ``row / height × rolling_shutter_s`` after the timestamp).

Ground truth in ``Frame.truth``: ``poses`` (name → Pose2D of the reference point C),
``marker_pose`` (name → Pose2D of the patch midpoint), ``patch_px`` (name → {"front": (u, v),
"rear": (u, v)}: the projections of the disc centres), ``marker_px`` (name → (u, v) of
the projected patch midpoint), ``visible`` (name → whole plate inside the image).
"""

from __future__ import annotations

import bisect
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import cv2
import numpy as np

from host.clock import VirtualClock
from host.interfaces import Frame, Pose2D
from host.vision.geometry import CalibrationFileError, CameraModel, _read_yaml, load_camera_model
from host.vision.marker import MarkerSet, RobotMarker

DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "host" / "data" / "camera" / "software_camera.yaml"


@dataclass(frozen=True)
class Distractor:
    """A static object: a disc (``size_m = (radius,)``) or a rectangle (length, width).

    At ``height_m = 0`` it lies on the floor and the robot drives over it; above the
    markers' height (a cable, a lamp arm, a bridge) it hides whatever passes below it.
    """

    shape: str  # "disc" or "rect"
    x_m: float
    y_m: float
    size_m: tuple[float, ...]  # (radius,) or (length, width)
    bgr: tuple[int, int, int]
    angle_rad: float = 0.0
    height_m: float = 0.0


@dataclass(frozen=True)
class Lighting:
    """Multiplicative gain: a linear gradient across the image plus an optional shadow band."""

    min_gain: float = 0.7  # gain at the dark end of the gradient (1.0 at the bright end)
    direction_rad: float = 0.5  # gradient direction on the floor (bright toward this direction)
    shadow_gain: float = 1.0  # < 1: a soft shadow band across the table
    shadow_x_m: float = 0.0  # band centre line x = shadow_x_m (floor frame)
    shadow_width_m: float = 0.15
    shadow_edge_m: float = 0.04  # soft edge (penumbra) width


@dataclass(frozen=True)
class WebcamFaults:
    """What a real webcam does to the picture; every field off (0 / None) by default."""

    auto_exposure: float = 0.0  # gain hunting amplitude (0.2: ±20 %)
    auto_exposure_period_s: float = 5.0
    white_balance: float = 0.0  # per-channel gain drift amplitude (channels out of phase)
    white_balance_period_s: float = 13.0
    flicker: float = 0.0  # modulation depth of the light at twice the mains frequency
    mains_hz: float = 50.0
    duplicate_probability: float = 0.0  # a frame repeats the previous one's pixels, new timestamp
    rolling_shutter_s: float = 0.0  # readout time from the top row to the bottom row
    clutter: int = 0  # same-colour look-alikes scattered over the table
    clutter_seed: int = 0
    distortion: tuple[float, ...] | None = None  # the lens's (k1, k2, p1, p2, k3), e.g. a calibration's

    @property
    def any_gain(self) -> bool:
        return self.auto_exposure > 0 or self.white_balance > 0 or self.flicker > 0

    def channel_gains(self, t_s: float, exposure_s: float) -> tuple[float, float, float]:
        """B, G, R gains of the frame exposed around ``t_s``."""
        g = 1.0 + self.auto_exposure * math.sin(2 * math.pi * t_s / self.auto_exposure_period_s)
        if self.flicker > 0:
            # light 1 + F cos(w t), w = 2 pi 2 f_mains, averaged over the exposure
            w = 2 * math.pi * 2 * self.mains_hz
            x = 0.5 * w * exposure_s
            sinc = math.sin(x) / x if x > 1e-9 else 1.0
            g *= 1.0 + self.flicker * sinc * math.cos(w * t_s)
        ph = 2 * math.pi * t_s / self.white_balance_period_s
        wb = [1.0 + self.white_balance * math.sin(ph + off) for off in (0.0, 2.1, 4.2)]
        return (g * wb[0], g * wb[1], g * wb[2])


WEBCAM_KEYS = tuple(WebcamFaults.__dataclass_fields__)


def webcam_faults(data: Mapping[str, Any] | None, where: str = "sim.webcam") -> WebcamFaults:
    """:class:`WebcamFaults` from a scenario's ``sim.webcam`` mapping (unknown keys named)."""
    if not data:
        return WebcamFaults()
    if not isinstance(data, Mapping):
        raise ValueError(f"{where} must be a mapping of fault keys ({', '.join(WEBCAM_KEYS)})")
    unknown = sorted(set(data) - set(WEBCAM_KEYS) - {"exposure_s", "drop_probability"})
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(WEBCAM_KEYS)}, exposure_s, drop_probability")
    kw: dict[str, Any] = {}
    for k, v in data.items():
        if k in ("exposure_s", "drop_probability"):
            continue
        if k == "distortion":
            kw[k] = None if v is None else tuple(float(x) for x in v)
        elif k in ("clutter", "clutter_seed"):
            kw[k] = int(v)
        else:
            kw[k] = float(v)
    return WebcamFaults(**kw)


def _clutter(markers: MarkerSet, table_m: tuple[float, float], n: int, seed: int) -> tuple[Distractor, ...]:
    """``n`` look-alikes of the patch colours on the table: discs of the patch size (slightly
    other shades), discs twice that, and strips."""
    rng = np.random.default_rng([seed, 0xC1A7])
    patches = [p for r in markers.robots for p in r.patches]
    out = []
    for i in range(n):
        p = patches[i % len(patches)]
        x = float(rng.uniform(-0.45, 0.45) * table_m[0])
        y = float(rng.uniform(-0.45, 0.45) * table_m[1])
        shade = tuple(int(np.clip(c * rng.uniform(0.85, 1.1), 0, 255)) for c in p.bgr)
        kind = i % 3
        if kind == 0:
            out.append(Distractor("disc", x, y, (p.radius_m,), shade))
        elif kind == 1:
            out.append(Distractor("disc", x, y, (2.0 * p.radius_m,), p.bgr))
        else:
            out.append(Distractor("rect", x, y, (0.12, 0.012), shade, float(rng.uniform(0, math.pi))))
    return tuple(out)


@dataclass(frozen=True)
class SoftwareCameraConfig:
    camera: CameraModel
    markers: MarkerSet
    fps: float = 30.0
    latency_s: float = 0.060  # capture → readable
    exposure_s: float = 0.010  # motion blur length
    noise_sigma_dn: float = 2.5  # sensor noise, 8-bit digital numbers
    blur_sigma_px: float = 0.5  # lens / demosaicing blur
    jpeg_quality: int = 80  # 0 = no compression
    drop_probability: float = 0.0  # a captured frame is lost with this probability
    lighting: Lighting = field(default_factory=Lighting)
    distractors: tuple[Distractor, ...] = ()
    table_size_m: tuple[float, float] = (2.0, 1.5)  # centred on the floor origin
    table_bgr: tuple[int, int, int] = (95, 130, 165)
    floor_bgr: tuple[int, int, int] = (70, 70, 75)
    background_pool: int = 6  # independently noised background copies
    motion_samples: int = 3  # sub-exposure samples for motion blur
    webcam: WebcamFaults = field(default_factory=WebcamFaults)

    def with_(self, **changes: Any) -> "SoftwareCameraConfig":
        from dataclasses import replace

        return replace(self, **changes)


def load_software_camera_config(path: Path | None = None, **overrides: Any) -> SoftwareCameraConfig:
    """Read a software camera YAML (default: ``host/data/camera/software_camera.yaml``).

    ``camera``, ``floor`` and ``markers`` are paths relative to the YAML file.
    """
    path = Path(path) if path is not None else DEFAULT_CONFIG
    data = _read_yaml(path, "software camera config", "see host/data/camera/software_camera.yaml for the format")
    base = path.parent
    try:
        model = load_camera_model(base / data["camera"], base / data["floor"])
        markers = MarkerSet.load(base / data["markers"])
        light = Lighting(**data.get("lighting", {}))
        distractors = tuple(
            Distractor(
                shape=str(d["shape"]),
                x_m=float(d["x_m"]),
                y_m=float(d["y_m"]),
                size_m=tuple(float(v) for v in d["size_m"]),
                bgr=tuple(int(v) for v in d["bgr"]),
                angle_rad=float(d.get("angle_rad", 0.0)),
                height_m=float(d.get("height_m", 0.0)),
            )
            for d in data.get("distractors", [])
        )
        simple = {
            k: data[k]
            for k in (
                "fps", "latency_s", "exposure_s", "noise_sigma_dn", "blur_sigma_px", "jpeg_quality",
                "drop_probability", "background_pool", "motion_samples",
            )
            if k in data
        }
        for k in ("table_size_m", "table_bgr", "floor_bgr"):
            if k in data:
                simple[k] = tuple(data[k])
    except (KeyError, TypeError) as exc:
        raise CalibrationFileError(f"software camera config '{path}' is malformed (missing or bad {exc})") from None
    cfg = SoftwareCameraConfig(camera=model, markers=markers, lighting=light, distractors=distractors, **simple)
    cfg = cfg.with_(**overrides) if overrides else cfg
    return with_webcam_faults(cfg, cfg.webcam)


def with_webcam_faults(cfg: SoftwareCameraConfig, faults: WebcamFaults,
                       exposure_s: float | None = None, drop_probability: float | None = None) -> SoftwareCameraConfig:
    """The config with a webcam's faults: the lens's distortion in the camera model (the
    tracker is given the same model), the clutter added to the distractors."""
    changes: dict[str, Any] = {"webcam": faults}
    if exposure_s is not None:
        changes["exposure_s"] = float(exposure_s)
        changes["motion_samples"] = max(cfg.motion_samples, 5)
    if drop_probability is not None:
        changes["drop_probability"] = float(drop_probability)
    if faults.distortion is not None:
        from dataclasses import replace

        intr = replace(cfg.camera.intrinsics, distortion=np.asarray(faults.distortion, float))
        changes["camera"] = CameraModel(intr, cfg.camera.floor)
    if faults.clutter > 0 and cfg.webcam.clutter == 0:
        changes["distractors"] = cfg.distractors + _clutter(cfg.markers, cfg.table_size_m, faults.clutter, faults.clutter_seed)
    return cfg.with_(**changes)


# ------------------------------------------------------------------ per-frame random
_U64 = (1 << 64) - 1


def _splitmix64(x: int) -> int:
    """SplitMix64's output function (Steele, Lea & Flood 2014): a 64-bit mix that passes BigCrush."""
    x = (x + 0x9E3779B97F4A7C15) & _U64
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _U64
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _U64
    return x ^ (x >> 31)


class FrameRandom:
    """Counter-based random numbers for one frame, keyed by (seed, frame index, ...): a frame's
    randomness does not depend on which other frames were made or read. A numpy Generator
    seeded per frame would do the same at ten times the cost (its seed hashing is ~8 µs)."""

    __slots__ = ("_key", "_counter")

    def __init__(self, *key: int) -> None:
        k = 0
        for part in key:
            k = _splitmix64(k ^ (int(part) & _U64))
        self._key, self._counter = k, 0

    def random(self) -> float:
        """A uniform float in [0, 1) (53 random bits)."""
        self._counter += 1
        return (_splitmix64(self._key ^ (self._counter * 0xD1B54A32D192ED03 & _U64)) >> 11) * (1.0 / (1 << 53))

    def integers(self, low: int, high: int) -> int:
        """A uniform integer in [low, high) (numpy Generator's signature, for the set-up's shared code)."""
        return low + min(int(self.random() * (high - low)), high - low - 1)


# --------------------------------------------------------------------------- renderer
def _ramp(signed_distance_m: np.ndarray, footprint_m: float) -> np.ndarray:
    """Area coverage of a pixel whose centre is ``signed_distance`` inside an edge."""
    out = signed_distance_m * (1.0 / footprint_m)
    out += 0.5
    # in place, and minimum/maximum rather than np.clip: this runs a dozen times per frame
    return np.minimum(np.maximum(out, 0.0, out=out), 1.0, out=out)


class MarkerRenderer:
    """Stateless-per-frame renderer; the software camera adds timing on top."""

    def __init__(self, config: SoftwareCameraConfig, seed: int = 0) -> None:
        self.config = config
        self.seed = int(seed)
        cam = config.camera
        self.width_px, self.height_px = cam.width_px, cam.height_px
        h, w = self.height_px, self.width_px
        # Ray of every pixel centre in the floor frame (undistorted once, exactly).
        uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        xy_n = cam.undistort_normalised(np.column_stack([uu.ravel(), vv.ravel()]))
        rays_cam = np.column_stack([xy_n, np.ones(len(xy_n))])
        rays = rays_cam @ cam._r
        self._dx = rays[:, 0].reshape(h, w)
        self._dy = rays[:, 1].reshape(h, w)
        self._dz = rays[:, 2].reshape(h, w)
        self._dx32, self._dy32, self._dz32 = (a.astype(np.float32) for a in (self._dx, self._dy, self._dz))
        self._c = cam._c.copy()
        self._plane_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._gain = self._lighting_gain()
        self._clean_bg = self._render_background()  # float32 H×W×3, lit, no noise
        rng = np.random.default_rng([self.seed, 0x5EED])
        # one pool of Gaussian noise, sliced at random offsets: drawing fresh normals per
        # frame would cost more than the whole rest of the render
        pool = max(1 << 21, 2 * h * w * 3)
        self._noise_pool = rng.standard_normal(pool).astype(np.float32) * np.float32(config.noise_sigma_dn)
        self._bg_pool = [self._finish(self._clean_bg, rng) for _ in range(max(1, config.background_pool))]
        # per pool background: a frame buffer painted in place and the ROIs painted on it
        self._canvases: list[tuple[np.ndarray, list[tuple[int, int, int, int]]] | None] = [None] * len(self._bg_pool)
        self._rect_cache: dict[float, float] = {}
        self._foot_cache: dict[tuple[int, int, float], float] = {}
        self._painter = _CompiledPainter.load(self)  # None: the numpy painting below

    # -- static parts ----------------------------------------------------------------
    def _plane(self, z_m: float, sl: tuple[slice, slice] = (slice(None), slice(None))) -> tuple[np.ndarray, np.ndarray]:
        if sl == (slice(None), slice(None)):  # the whole frame (set-up): full precision
            s = (z_m - self._c[2]) / self._dz
            return self._c[0] + s * self._dx, self._c[1] + s * self._dy
        x, y = self._plane_f32(z_m)
        return x[sl], y[sl]

    def _plane_f32(self, z_m: float) -> tuple[np.ndarray, np.ndarray]:
        """The floor-frame point of every pixel on the plane z, in float32 (half the memory traffic
        of float64; 1e-7 m is far below a pixel), computed once per height: per-frame ROIs slice it."""
        plane = self._plane_cache.get(z_m)
        if plane is None:
            s = np.float32(z_m - self._c[2]) / self._dz32
            plane = self._plane_cache[z_m] = (np.float32(self._c[0]) + s * self._dx32,
                                               np.float32(self._c[1]) + s * self._dy32)
        return plane

    def _lighting_gain(self) -> np.ndarray:
        li = self.config.lighting
        x, y = self._plane(0.0)
        proj = x * math.cos(li.direction_rad) + y * math.sin(li.direction_rad)
        lo, hi = float(proj.min()), float(proj.max())
        g = li.min_gain + (1.0 - li.min_gain) * (proj - lo) / max(hi - lo, 1e-9)
        if li.shadow_gain < 1.0:
            inside = np.clip((li.shadow_width_m / 2 - np.abs(x - li.shadow_x_m)) / li.shadow_edge_m + 0.5, 0.0, 1.0)
            g = g * (1.0 - (1.0 - li.shadow_gain) * inside)
        return g.astype(np.float32)

    def _render_background(self) -> np.ndarray:
        cfg = self.config
        x, y = self._plane(0.0)
        foot = self.config.camera.metres_per_pixel((self.width_px / 2, self.height_px / 2), 0.0)
        lt, wt = cfg.table_size_m
        table = _ramp(lt / 2 - np.abs(x), foot) * _ramp(wt / 2 - np.abs(y), foot)
        # wood-like texture: grain along x with slow variation, ±6 %
        grain = 1.0 + 0.04 * np.sin(2 * math.pi * (y * 9.0 + 0.3 * np.sin(x * 3.0))) + 0.02 * np.sin(
            2 * math.pi * (y * 31.0 + x * 0.7)
        )
        img = np.empty((self.height_px, self.width_px, 3), np.float32)
        for ch in range(3):
            img[..., ch] = (table * grain * cfg.table_bgr[ch] + (1 - table) * cfg.floor_bgr[ch]).astype(np.float32)
        occ = np.zeros(img.shape[:2], np.float32)
        occ_bgr = np.zeros(img.shape, np.float32)
        for d in cfg.distractors:
            if d.height_m > 0:
                xo, yo = self._plane(d.height_m)
                cov = self._shape_coverage(d.shape, xo - d.x_m, yo - d.y_m, d.angle_rad, d.size_m, foot)
                occ_bgr = occ_bgr * (1 - cov[..., None]) + cov[..., None] * np.asarray(d.bgr, np.float32)
                occ = occ + cov * (1 - occ)
            else:
                cov = self._shape_coverage(d.shape, x - d.x_m, y - d.y_m, d.angle_rad, d.size_m, foot)
                img = img * (1 - cov[..., None]) + cov[..., None] * np.asarray(d.bgr, np.float32)
        # Occluders above the robots: kept as a layer to paint over the robots per frame.
        self._occluder = None
        if occ.any():
            lit = occ_bgr * self._gain[..., None]
            self._occluder = (occ[..., None], lit.astype(np.float32))
        img *= self._gain[..., None]
        if self._occluder is not None:
            img = img * (1 - self._occluder[0]) + self._occluder[0] * self._occluder[1]
        if cfg.blur_sigma_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), cfg.blur_sigma_px)
        return img.astype(np.float32)

    @staticmethod
    def _shape_coverage(
        shape: str, dx: np.ndarray, dy: np.ndarray, angle: float, size: Sequence[float], foot: float
    ) -> np.ndarray:
        c, s = math.cos(angle), math.sin(angle)
        lx = c * dx + s * dy
        ly = -s * dx + c * dy
        if shape == "disc":
            return _ramp(size[0] - np.hypot(lx, ly), foot).astype(np.float32)
        if shape == "rect":
            return (_ramp(size[0] / 2 - np.abs(lx), foot) * _ramp(size[1] / 2 - np.abs(ly), foot)).astype(np.float32)
        raise ValueError(f"distractor shape must be 'disc' or 'rect', got '{shape}'")

    def _noise(self, shape: tuple[int, ...], rng: "np.random.Generator | FrameRandom") -> np.ndarray:
        n = math.prod(shape)
        start = int(rng.integers(0, self._noise_pool.size - n))
        return self._noise_pool[start : start + n].reshape(shape)

    def _finish(self, img_f: np.ndarray, rng: "np.random.Generator | FrameRandom") -> np.ndarray:
        """Noise, quantisation and JPEG of a float image (a whole frame or a block-aligned ROI)."""
        out = img_f + self._noise(img_f.shape, rng) if self.config.noise_sigma_dn > 0 else img_f.copy()
        out += 0.5  # in place: the same operations as clip(out + 0.5, 0, 255), one array fewer each
        out = np.clip(out, 0, 255, out=out).astype(np.uint8)
        q = self.config.jpeg_quality
        if q > 0:
            ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(q)])
            out = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        return out

    # -- per frame -------------------------------------------------------------------
    def marker_points_px(self, robot: RobotMarker, marker_pose: Pose2D) -> dict[str, tuple[float, float]]:
        """Projections of the disc centres and of the patch midpoint."""
        c, s = math.cos(marker_pose.theta_rad), math.sin(marker_pose.theta_rad)
        pts = [[marker_pose.x_m + p.offset_m * c, marker_pose.y_m + p.offset_m * s, robot.height_m] for p in robot.patches]
        pts.append([marker_pose.x_m, marker_pose.y_m, robot.height_m])
        uv = self.config.camera.floor_to_pixel(np.asarray(pts))
        names = ["front", "rear"][: len(robot.patches)] + ["centre"]
        return {n: (float(u), float(v)) for n, (u, v) in zip(names, uv)}

    _ROI_DIRS = tuple((math.cos(a), math.sin(a)) for a in np.linspace(0, 2 * math.pi, 8, endpoint=False).tolist())

    def _project(self, robot: RobotMarker, pose: Pose2D, poses: Sequence[Pose2D]) -> tuple[dict[str, tuple[float, float]], np.ndarray, np.ndarray]:
        """A frame's projections of one robot, in one call: the patch points of ``pose``
        (:meth:`marker_points_px`), the ROI's ring around each sub-pose (:meth:`_roi`) and the
        disc centres of each sub-pose (:meth:`_paint_robot`)."""
        z, pts = robot.height_m, self._patch_points(robot, pose)
        ring = self._ring_points(robot, poses)
        discs = self._disc_points(robot, poses)
        uv = self.config.camera.floor_to_pixel(np.asarray(pts + ring + discs))
        names = ["front", "rear"][: len(robot.patches)] + ["centre"]
        named = {n: (float(u), float(v)) for n, (u, v) in zip(names, uv[: len(pts)].tolist())}
        return named, uv[len(pts): len(pts) + len(ring)], uv[len(pts) + len(ring):].reshape(len(robot.patches), len(poses), 2)

    @staticmethod
    def _patch_points(robot: RobotMarker, pose: Pose2D) -> list[list[float]]:
        c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
        pts = [[pose.x_m + p.offset_m * c, pose.y_m + p.offset_m * s, robot.height_m] for p in robot.patches]
        return pts + [[pose.x_m, pose.y_m, robot.height_m]]

    def _ring_points(self, robot: RobotMarker, poses: Sequence[Pose2D]) -> list[list[float]]:
        """Eight points on a circle around each sub-pose that the whole robot lies within."""
        plate = robot.plate
        half = 0.5 * math.hypot(plate.length_m, plate.width_m) if plate else max(
            abs(p.offset_m) + p.radius_m for p in robot.patches
        )
        return [[p.x_m + half * dx, p.y_m + half * dy, robot.height_m] for p in poses for dx, dy in self._ROI_DIRS]

    @staticmethod
    def _disc_points(robot: RobotMarker, poses: Sequence[Pose2D]) -> list[list[float]]:
        """Each disc's centre at each sub-pose (disc-major)."""
        return [[p.x_m + patch.offset_m * math.cos(p.theta_rad), p.y_m + patch.offset_m * math.sin(p.theta_rad), robot.height_m]
                for patch in robot.patches for p in poses]

    def marker_points_px(self, robot: RobotMarker, marker_pose: Pose2D) -> dict[str, tuple[float, float]]:
        """Projections of the disc centres and of the patch midpoint."""
        uv = self.config.camera.floor_to_pixel(np.asarray(self._patch_points(robot, marker_pose)))
        names = ["front", "rear"][: len(robot.patches)] + ["centre"]
        return {n: (float(u), float(v)) for n, (u, v) in zip(names, uv.tolist())}

    def _roi(self, robot: RobotMarker, poses: Sequence[Pose2D], ring_uv: np.ndarray | None = None
             ) -> tuple[int, int, int, int] | None:
        """The block-aligned pixel box that holds the robot at every sub-pose (None: out of view)."""
        if ring_uv is None:
            ring_uv = self.config.camera.floor_to_pixel(np.asarray(self._ring_points(robot, poses)))
        pad = 3 + 3 * self.config.blur_sigma_px
        us, vs = ring_uv[:, 0].tolist(), ring_uv[:, 1].tolist()
        u0, v0 = math.floor(min(us) - pad), math.floor(min(vs) - pad)
        u1, v1 = math.ceil(max(us) + pad), math.ceil(max(vs) + pad)
        # JPEG works on 8×8 blocks of the full frame: keep the ROI on that grid.
        u0, v0 = max(0, (u0 // 8) * 8), max(0, (v0 // 8) * 8)
        u1, v1 = min(self.width_px, -(-u1 // 8) * 8), min(self.height_px, -(-v1 // 8) * 8)
        if u1 <= u0 or v1 <= v0:
            return None
        return u0, v0, u1, v1

    def _paint_robot(self, img: np.ndarray, roi: tuple[int, int, int, int], robot: RobotMarker, poses: Sequence[Pose2D],
                     disc_uv: np.ndarray | None = None) -> None:
        """Paint the plate and discs into ``img``, a float array covering exactly ``roi``.

        The plate is painted at the middle of the exposure (its edges are not measured);
        each disc is smeared over the exposure's sub-poses, computed only in a small box
        around the disc: the per-pixel work is what bounds the frame rate.
        """
        u0, v0, u1, v1 = roi
        foot = self._footprint_m((u0 + u1) / 2, (v0 + v1) / 2, robot.height_m)
        mid = poses[len(poses) // 2]
        # disc centres for every sub-pose (disc-major), projected in one call unless given
        pts = self._disc_points(robot, poses)
        centres = [[(x, y) for x, y, _ in pts[i * len(poses):(i + 1) * len(poses)]] for i in range(len(robot.patches))]
        uv = disc_uv if disc_uv is not None else \
            self.config.camera.floor_to_pixel(np.asarray(pts)).reshape(len(robot.patches), len(poses), 2)
        h, w = v1 - v0, u1 - u0
        boxes = []
        for i, patch in enumerate(robot.patches):
            r_px = patch.radius_m / foot + 3.0
            us, vs = uv[i, :, 0].tolist(), uv[i, :, 1].tolist()  # a few points: plain min/max
            bu0 = max(0, math.floor(min(us) - r_px) - u0)
            bv0 = max(0, math.floor(min(vs) - r_px) - v0)
            bu1 = min(w, math.ceil(max(us) + r_px) + 1 - u0)
            bv1 = min(h, math.ceil(max(vs) + r_px) + 1 - v0)
            boxes.append((bu0, bv0, bu1, bv1) if bu1 > bu0 and bv1 > bv0 else None)
        if self._painter is not None:
            self._painter.paint(img, roi, robot, mid, foot, centres, boxes)
            return
        sl = (slice(v0, v1), slice(u0, u1))
        x, y = self._plane(robot.height_m, sl)
        gain = self._gain[sl]
        if robot.plate is not None:
            c, s = math.cos(mid.theta_rad), math.sin(mid.theta_rad)
            dx, dy = x - mid.x_m, y - mid.y_m
            cov = _ramp(robot.plate.length_m / 2 - np.abs(c * dx + s * dy), foot) * _ramp(
                robot.plate.width_m / 2 - np.abs(-s * dx + c * dy), foot
            )
            self._composite(img, gain, cov, robot.plate.bgr)
        for patch, disc, box in zip(robot.patches, centres, boxes):
            if box is None:
                continue
            bu0, bv0, bu1, bv1 = box
            bs = (slice(bv0, bv1), slice(bu0, bu1))
            xb, yb = x[bs], y[bs]
            cov = None
            for cx, cy in disc:
                k = _ramp(patch.radius_m - np.hypot(xb - cx, yb - cy), foot)
                cov = k if cov is None else cov + k
            # Averaging coverage over the exposure is exact for a layer over a static
            # background; over the moving plate it is a close approximation.
            self._composite(img[bs], gain[bs], cov / len(poses), patch.bgr)

    def _footprint_m(self, u: float, v: float, z_m: float) -> float:
        """Pixel size on the plane z (m/px), cached on a 16-px grid: it varies by < 1 % there."""
        key = (int(u) // 16, int(v) // 16, z_m)
        foot = self._foot_cache.get(key)
        if foot is None:
            foot = self._foot_cache[key] = self.config.camera.metres_per_pixel(
                (key[0] * 16 + 8.0, key[1] * 16 + 8.0), z_m)
        return foot

    @staticmethod
    def _composite(img: np.ndarray, gain: np.ndarray, cov: np.ndarray, bgr: tuple[int, int, int]) -> None:
        cov = cov.astype(np.float32)[..., None]
        img *= 1 - cov
        img += cov * (np.asarray(bgr, np.float32) * gain[..., None])

    def render(
        self,
        capture_time_s: float,
        marker_poses: Mapping[str, Pose2D],
        index: int,
        velocities: Mapping[str, tuple[float, float, float]] | None = None,
        reference_poses: Mapping[str, Pose2D] | None = None,
    ) -> Frame:
        """Render one frame with the markers at ``marker_poses`` (patch midpoints).

        ``velocities`` (name → (ẋ, ẏ, θ̇)) smear the marker over the exposure.
        """
        cfg = self.config
        rng = FrameRandom(self.seed, int(index) + 1)
        img, painted = self._canvas(rng.integers(0, len(self._bg_pool)))
        truth: dict[str, Any] = {
            "capture_time_s": capture_time_s,
            "index": index,
            "poses": dict(reference_poses or {}),
            "marker_pose": dict(marker_poses),
            "patch_px": {},
            "marker_px": {},
            "visible": {},
        }
        rs = cfg.webcam.rolling_shutter_s
        for name, pose in marker_poses.items():
            robot = cfg.markers.by_name(name)
            vel = (velocities or {}).get(name)
            if rs > 0 and vel is not None:
                # rolling shutter: the marker's rows are exposed later than the timestamp
                _u, v_px = self.marker_points_px(robot, pose)["centre"]
                dt = rs * min(max(v_px / self.height_px, 0.0), 1.0)
                pose = Pose2D(pose.x_m + vel[0] * dt, pose.y_m + vel[1] * dt, pose.theta_rad + vel[2] * dt)
            if vel is not None and cfg.exposure_s > 0 and cfg.motion_samples > 1 and any(vel):
                n = cfg.motion_samples
                ts = [(k / (n - 1) - 0.5) * cfg.exposure_s for k in range(n)]
                poses = [Pose2D(pose.x_m + vel[0] * t, pose.y_m + vel[1] * t, pose.theta_rad + vel[2] * t) for t in ts]
            else:
                poses = [pose]
            pts, ring_uv, disc_uv = self._project(robot, pose, poses)
            truth["patch_px"][name] = {k: v for k, v in pts.items() if k != "centre"}
            truth["marker_px"][name] = pts["centre"]
            roi = self._roi(robot, poses, ring_uv)
            truth["visible"][name] = bool(
                roi is not None
                and all(0 <= u < self.width_px and 0 <= v < self.height_px for u, v in pts.values())
            )
            if roi is None:
                continue
            u0, v0, u1, v1 = roi
            patch = self._clean_bg[v0:v1, u0:u1].copy()
            self._paint_robot_roi(patch, roi, robot, poses, disc_uv)
            img[v0:v1, u0:u1] = self._finish(patch, rng)
            painted.append(roi)
        if cfg.webcam.any_gain:
            gains = cfg.webcam.channel_gains(capture_time_s, cfg.exposure_s)
            truth["channel_gains"] = gains
            levels = np.arange(256, dtype=np.float32)
            lut = np.clip(np.stack([levels * g for g in gains], axis=-1) + 0.5, 0, 255).astype(np.uint8)
            img = cv2.LUT(img, lut.reshape(1, 256, 3))
        image = img.view()
        image.flags.writeable = False  # the canvas is painted again once nobody holds this frame
        return Frame(image=image, capture_time_s=capture_time_s, index=index, truth=truth)

    def _canvas(self, pool_index: int) -> tuple[np.ndarray, list[tuple[int, int, int, int]]]:
        """A frame buffer holding background ``pool_index``, and the list to note painted ROIs in.

        Copying the whole background for every frame (0.9 MB read and written) would evict
        the loop's working set from the core's cache each frame, and make every other stage
        slower too: a buffer nobody holds any more (no frame, view or queued recording refers to
        it) is reused, with only the ROIs painted on it last time restored. Frames are handed
        out read-only, so no consumer can draw on a buffer that comes back."""
        held = self._canvases[pool_index]
        bg = self._bg_pool[pool_index]
        # references: the list's tuple, and getrefcount's argument; any more is a frame or a view
        if held is None or sys.getrefcount(held[0]) > 2:
            held = self._canvases[pool_index] = (bg.copy(), [])
        else:
            img, painted = held
            for u0, v0, u1, v1 in painted:
                img[v0:v1, u0:u1] = bg[v0:v1, u0:u1]
            painted.clear()
        return held

    def _paint_robot_roi(self, patch: np.ndarray, roi: tuple[int, int, int, int], robot: RobotMarker, poses: Sequence[Pose2D],
                         disc_uv: np.ndarray | None = None) -> None:
        """Paint into a ROI-sized float image (the clean background of that ROI), then blur."""
        self._paint_robot(patch, roi, robot, poses, disc_uv)
        if self._occluder is not None:
            u0, v0, u1, v1 = roi
            occ, lit = self._occluder[0][v0:v1, u0:u1], self._occluder[1][v0:v1, u0:u1]
            patch *= 1 - occ
            patch += occ * lit
        if self.config.blur_sigma_px > 0:
            cv2.GaussianBlur(patch, (0, 0), self.config.blur_sigma_px, dst=patch)


class _CompiledPainter:
    """MarkerRenderer's plate and disc painting through sim/native/paint.c: the same float32
    operations in the same order as the numpy code (the same pixels, tests/test_native.py),
    one pass per layer instead of a dozen numpy calls per disc and sub-pose."""

    def __init__(self, renderer: "MarkerRenderer", mod) -> None:  # noqa: ANN001 (the cffi module)
        self._ffi, self._lib = mod.ffi, mod.lib
        ffi = self._ffi
        self._renderer = renderer
        self._view = ffi.new("paint_view_t *")
        self._view.frame_w = renderer.width_px
        self._view.gain = self._pointer(renderer._gain)
        self._planes: dict[float, tuple] = {}  # height → (plane_x, plane_y) pointers
        self._plate = ffi.new("paint_plate_t *")
        self._disc = ffi.new("paint_disc_t *")

    def _pointer(self, a: np.ndarray):  # noqa: ANN202 (a cffi pointer into the array's memory)
        assert a.dtype == np.float32 and a.flags.c_contiguous
        return self._ffi.cast("const float *", self._ffi.from_buffer(a))

    @staticmethod
    def load(renderer: "MarkerRenderer") -> "_CompiledPainter | None":
        from sim import native

        mod = native.load()
        return None if mod is None else _CompiledPainter(renderer, mod)

    def paint(self, img: np.ndarray, roi: tuple[int, int, int, int], robot: RobotMarker, mid: Pose2D,
              foot: float, centres: list[list[tuple[float, float]]], boxes: list) -> None:  # noqa: ANN001
        assert img.dtype == np.float32 and img.flags.c_contiguous
        ffi, lib, v = self._ffi, self._lib, self._view
        u0, v0, u1, v1 = roi
        v.h, v.w, v.u0, v.v0 = v1 - v0, u1 - u0, u0, v0
        plane = self._planes.get(robot.height_m)
        if plane is None:  # the renderer's cached arrays stay alive as long as it does
            plane = self._planes[robot.height_m] = tuple(self._pointer(a) for a in self._renderer._plane_f32(robot.height_m))
        v.plane_x, v.plane_y = plane
        v.inv_foot = 1.0 / foot  # cffi rounds each double to the field's float, as numpy does
        out = ffi.cast("float *", ffi.from_buffer(img))
        plate = robot.plate
        if plate is not None:
            p = self._plate
            c, s = math.cos(mid.theta_rad), math.sin(mid.theta_rad)
            p.mid_x, p.mid_y, p.cos_t, p.sin_t, p.minus_sin_t = mid.x_m, mid.y_m, c, s, -s
            p.half_length, p.half_width = plate.length_m / 2, plate.width_m / 2
            p.bgr = plate.bgr
            lib.paint_plate(v, out, p)
        d = self._disc
        for patch, disc, box in zip(robot.patches, centres, boxes):
            if box is None:
                continue
            d.bu0, d.bv0, d.bu1, d.bv1 = box
            d.radius, d.bgr = patch.radius_m, patch.bgr
            xs = ffi.new("float[]", [cx for cx, _ in disc])
            ys = ffi.new("float[]", [cy for _, cy in disc])
            lib.paint_disc(v, out, d, xs, ys, len(disc))


# ------------------------------------------------------------------------ the camera
TruthFn = Callable[[float], Mapping[str, Pose2D]]


@dataclass
class _Pending:
    index: int
    capture_time_s: float
    poses: dict[str, Pose2D]  # reference point C (the truth the loop compares against)
    marker_poses: dict[str, Pose2D]  # patch midpoints (what is painted)
    velocities: dict[str, tuple[float, float, float]]
    render_index: int | None = None  # a duplicated frame repeats this frame's pixels
    render_time_s: float | None = None


class SoftwareCamera:
    """A :class:`host.interfaces.Camera` that renders the simulated robots on a virtual clock.

    ``truth_fn(t)`` returns the true pose of each robot's reference point C at time ``t``
    (name → Pose2D, names as in the marker file). It is called once per captured frame with
    capture times in ``(t_from, t_to]`` while the clock advances, so register the camera
    after the plant and let ``truth_fn`` interpolate the plant's recent history if the plant
    has already stepped past ``t``.
    """

    def __init__(
        self,
        config: SoftwareCameraConfig,
        clock: VirtualClock,
        truth_fn: TruthFn,
        seed: int = 0,
        start_s: float | None = None,
        render_process: bool = False,
    ) -> None:
        """``render_process``: paint the frames in a second process (sim/render_worker.py), as a
        webcam does on its own hardware; the same pixels, the loop's core freed of the painting."""
        self.config = config
        self.clock = clock
        self.truth_fn = truth_fn
        self.seed = int(seed)
        self.renderer = MarkerRenderer(config, seed)
        self._worker = None
        if render_process:
            from sim.render_worker import RenderWorker

            self._worker = RenderWorker(self.renderer)
        self._t0 = clock.now_s() if start_s is None else float(start_s)
        self._next_index = 0
        self._pending: list[_Pending] = []
        self._last_returned = -1
        self._last_pose: dict[str, tuple[float, Pose2D]] = {}
        self.frames_captured = 0
        self.frames_dropped = 0  # lost in the "camera" (drop_probability)
        self.frames_skipped = 0  # captured but superseded before the reader asked
        self.frames_duplicated = 0  # repeated the previous frame's pixels (webcam fault)
        self._last_captured: _Pending | None = None
        self._closed = False
        clock.on_advance(self._on_advance)

    # -- clock hook ------------------------------------------------------------------
    def capture_time(self, index: int) -> float:
        return self._t0 + index / self.config.fps

    def _on_advance(self, t_from: float, t_to: float) -> None:
        if self._closed:
            return
        while self.capture_time(self._next_index) <= t_to + 1e-12:
            k = self._next_index
            self._next_index += 1
            t = self.capture_time(k)
            self.frames_captured += 1
            truth = dict(self.truth_fn(t))
            marker_poses, vels = {}, {}
            for name, pose in truth.items():
                robot = self.config.markers.by_name(name)
                mp = _reference_to_marker(robot, pose)
                marker_poses[name] = mp
                prev = self._last_pose.get(name)
                if prev is not None and t > prev[0]:
                    dt = t - prev[0]
                    dth = math.atan2(math.sin(mp.theta_rad - prev[1].theta_rad), math.cos(mp.theta_rad - prev[1].theta_rad))
                    vels[name] = ((mp.x_m - prev[1].x_m) / dt, (mp.y_m - prev[1].y_m) / dt, dth / dt)
                self._last_pose[name] = (t, mp)
            rng = FrameRandom(self.seed, k, 0xD40)
            if self.config.drop_probability > 0 and rng.random() < self.config.drop_probability:
                self.frames_dropped += 1
                continue
            p = self.config.webcam.duplicate_probability
            prev = self._last_captured
            if p > 0 and prev is not None and rng.random() < p:
                # the driver hands out the last buffer again, stamped now
                self.frames_duplicated += 1
                item = _Pending(k, t, truth, prev.marker_poses, prev.velocities,
                                prev.render_index if prev.render_index is not None else prev.index,
                                prev.render_time_s if prev.render_time_s is not None else prev.capture_time_s)
            else:
                item = _Pending(k, t, truth, marker_poses, vels)
            self._last_captured = item
            self._pending.append(item)
            if self._worker is not None:  # painted meanwhile, in the render process
                self._worker.submit(item.index, *self._render_args(item), reference_poses=item.poses)
            # Keep the queue short: only frames not yet readable plus the newest readable one matter.
            if len(self._pending) > 64:
                self._pending = self._pending[-64:]

    # -- Camera protocol -------------------------------------------------------------
    def read(self, timeout_s: float = 1.0) -> Frame | None:
        """The newest readable frame not yet returned, or None (a virtual clock cannot wait)."""
        now = self.clock.now_s()
        ready = [p for p in self._pending if p.capture_time_s + self.config.latency_s <= now + 1e-12]
        if not ready:
            return None
        newest = ready[-1]
        self.frames_skipped += len(ready) - 1
        self._pending = [p for p in self._pending if p.index > newest.index]
        self._last_returned = newest.index
        if self._worker is not None:
            image, truth = self._worker.take(newest.index)
            frame = Frame(image=image, capture_time_s=newest.capture_time_s, index=self._render_args(newest)[2],
                          truth=dict(truth))
        else:
            frame = self.renderer.render(*self._render_args(newest), reference_poses=newest.poses)
        if newest.render_index is not None:
            frame.truth["duplicate_of"] = newest.render_index
        return Frame(
            image=frame.image,
            capture_time_s=newest.capture_time_s,
            index=frame.index,
            arrival_time_s=newest.capture_time_s + self.config.latency_s,
            truth=frame.truth,
        )

    @staticmethod
    def _render_args(item: "_Pending") -> tuple:
        """MarkerRenderer.render's arguments for a captured frame (a duplicate repeats the
        pixels of the frame it duplicates: its time and index)."""
        return (item.capture_time_s if item.render_time_s is None else item.render_time_s, item.marker_poses,
                item.index if item.render_index is None else item.render_index, item.velocities)

    def close(self) -> None:
        self._closed = True
        self._pending.clear()
        if self._worker is not None:
            self._worker.close()


class PoseHistory:
    """Recent true poses of the simulated robots, interpolated at any past time.

    The plant advances before the camera on each clock step, so when the camera asks for
    the pose at a capture time inside the step just taken the plant is already past it.
    Record the plant's poses each step (``record(t, poses)``) and pass the history itself
    as ``truth_fn``: it interpolates linearly (headings along the shorter arc) and holds
    the newest pose for later times.
    """

    def __init__(self, horizon_s: float = 1.0) -> None:
        self.horizon_s = float(horizon_s)
        self._t: list[float] = []
        self._poses: list[Mapping[str, Pose2D]] = []

    def record(self, t_s: float, poses: Mapping[str, Pose2D]) -> None:
        if self._t and t_s <= self._t[-1]:
            self._t[-1], self._poses[-1] = t_s, dict(poses)  # same instant: replace
            return
        self._t.append(float(t_s))
        self._poses.append(dict(poses))
        while len(self._t) > 2 and self._t[1] < t_s - self.horizon_s:
            del self._t[0], self._poses[0]

    def __call__(self, t_s: float) -> dict[str, Pose2D]:
        if not self._t:
            raise ValueError("no poses recorded yet: record the plant's pose before the clock advances")
        if t_s <= self._t[0]:
            return dict(self._poses[0])
        if t_s >= self._t[-1]:
            return dict(self._poses[-1])
        i = bisect.bisect_right(self._t, t_s)
        t0, t1 = self._t[i - 1], self._t[i]
        a = (t_s - t0) / (t1 - t0)
        out = {}
        for name, p0 in self._poses[i - 1].items():
            p1 = self._poses[i].get(name, p0)
            dth = math.atan2(math.sin(p1.theta_rad - p0.theta_rad), math.cos(p1.theta_rad - p0.theta_rad))
            out[name] = Pose2D(
                p0.x_m + a * (p1.x_m - p0.x_m), p0.y_m + a * (p1.y_m - p0.y_m), p0.theta_rad + a * dth
            )
        return out


def _reference_to_marker(robot: RobotMarker, pose: Pose2D) -> Pose2D:
    """Reference point C → patch midpoint (C = midpoint + offset along the heading)."""
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    return Pose2D(pose.x_m - robot.reference_offset_m * c, pose.y_m - robot.reference_offset_m * s, pose.theta_rad)
