"""The colour-marker tracker: patch pixels, sub-pixel centroids, confidence, per robot.

Per frame and robot:

* **Tracking** (the fast path): predict each patch from the last accepted measurements
  (constant velocity in the image), convert only a small window around the prediction to
  HSV and threshold each patch's box in it. One disc-sized blob is the common case; only
  otherwise (a look-alike in the box, occlusion) are blobs separated and the nearest
  plausible one (size, roundness) chosen.
* **Acquisition** (only when lost): blobs of both colours on a nearest-neighbour
  subsampled full frame, every front-colour blob paired with every rear-colour blob at the
  expected spacing; the best few pairs are measured at full resolution like a tracked
  marker and the most confident wins.
* **Sub-pixel centroid**: the thresholded blob only says *where* to look. The centroid is a
  weighted mean where each pixel's weight is its fraction of patch colour, from projecting
  its BGR value on the line between the local background colour and the patch colour. An
  anti-aliased edge pixel half covered by the patch gets weight ≈ ½, which is what makes the
  centroid sub-pixel accurate (a binary mask is only good to a few tenths of a pixel).
* **Confidence**: from the patch areas, shapes and spacing against what the geometry
  predicts at that spot, and from the track state: a marker just (re-)acquired away from
  where it was is reported with confidence below 0.5 (``TENTATIVE``) until it has been
  seen consistently, so a look-alike object or a glitch never makes the pose jump.
  Measurements with confidence below ``accept_confidence`` never update the track.
"""

from __future__ import annotations

import enum
import logging
import math
from dataclasses import dataclass

import cv2
import numpy as np

from host.vision.geometry import CameraModel
from host.vision.marker import HsvBounds, RobotMarker
from host.vision.native_window import (RES_FRONT, RES_NONE, RES_PYTHON, RES_REAR, WIN_EMPTY, WIN_ERROR, WIN_GENERAL,
                                       WIN_MEASURED, WIN_NO_WEIGHT, NativeWindow, load_window)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrackerConfig:
    window_margin_px: float = 6.0  # window = predicted patches ± (radius + margin + motion)
    coast_frames: int = 6  # frames a track survives without a measurement before LOST
    coast_growth_px: float = 6.0  # window growth per missed frame
    confirm_frames: int = 2  # consistent frames before a (re-)acquired track is trusted
    tentative_confidence: float = 0.4  # cap while TENTATIVE (below the 0.5 "trust" line)
    accept_confidence: float = 0.3  # below this a measurement does not update the track
    area_tolerance: tuple[float, float] = (0.75, 1.35)  # area / expected: full confidence inside
    area_limits: tuple[float, float] = (0.5, 1.8)  # zero confidence outside
    spacing_tolerance: float = 0.08  # |spacing / expected - 1|: full confidence inside
    spacing_limit: float = 0.3  # zero confidence beyond
    subsample: int | None = None  # acquisition subsample factor; None: from the patch size
    max_jump_px: float = 60.0  # a window search result this far from the prediction is suspect
    velocity_smoothing: float = 0.6  # weight of the newest velocity sample
    acquire_candidates: int = 4  # coarse candidates measured at full resolution when acquiring
    # -- what was learned of the target (kept while tracking; a candidate must match it) --
    learned_area_limits: tuple[float, float] = (0.55, 1.8)  # area / learned area
    learned_chroma_limit: float = 0.07  # max |b,g,r share - learned share| (white balance drifts slowly)
    learned_brightness_limits: tuple[float, float] = (0.55, 1.8)  # mean brightness / learned
    learned_spacing_limit: float = 0.3  # |spacing / learned - 1| (marker without geometry)
    learn_rate: float = 0.15  # EMA weight of a new measurement in the learned model
    colour_refresh_frames: int = 4  # re-measure patch/background colours this often while tracking
    reacquire_distance_px: float = 400.0  # re-acquisition prefers the last position on this scale
    # one disc hidden: the other one's box grows this much a frame (the plate turns about the
    # seen disc, so the hidden one may be anywhere on a circle around it), up to that circle
    one_disc_growth_px: float = 3.0
    seed_px: tuple[float, float] | None = None  # first lock only on a target within seed_radius_px
    seed_radius_px: float = 25.0
    roi_px: tuple[int, int, int, int] | None = None  # x, y, w, h: search only inside


class TrackStatus(enum.Enum):
    LOST = "lost"
    TENTATIVE = "tentative"
    TRACKING = "tracking"


@dataclass(slots=True)
class PatchObservation:
    uv_px: tuple[float, float]
    area_px: float  # sum of patch-colour weights (≈ area in pixels)
    expected_area_px: float | None
    shape_quality: float = 1.0  # 1 for a round, disc-filled blob; lower for strips and fragments
    bgr: tuple[float, float, float] | None = None  # mean colour of the blob, when it was measured


@dataclass(slots=True)
class TrackResult:
    """What the tracker found for one robot in one frame (pixels)."""

    robot: str
    found: bool
    confidence: float
    status: TrackStatus
    centre_px: tuple[float, float] | None = None  # patch midpoint (two-patch) or patch centre
    front: PatchObservation | None = None
    rear: PatchObservation | None = None
    acquired: bool = False  # this frame used the full-frame acquisition
    one_disc: str | None = None  # two-patch marker seen by one disc only: "front" or "rear"

    @property
    def state(self) -> str:
        """``tracking``, ``reacquired`` (found by a whole-frame search) or ``lost``, for logs."""
        if not self.found:
            return "lost"
        return "reacquired" if self.acquired else "tracking"

    @property
    def area_px(self) -> float | None:
        obs = [o.area_px for o in (self.front, self.rear) if o is not None]
        return sum(obs) / len(obs) if obs else None


@dataclass(slots=True)
class _PatchModel:
    """What was learned of one patch: its size, colour and the colours around it."""

    area_ratio: float  # area / expected area (geometry known) or area in px
    bgr: tuple[float, float, float]  # mean blob colour
    k: np.ndarray | None = None  # the soft-centroid colour projection (1x4 float32)
    age: int = 0  # frames since the colours were measured


@dataclass
class _Track:
    status: TrackStatus = TrackStatus.LOST
    uv: list[tuple[float, float]] | None = None  # last accepted patch centres (front, rear)
    vel: list[tuple[float, float]] | None = None  # px/s per patch
    t_s: float | None = None
    missed: int = 0
    confirmed: int = 0
    models: list[_PatchModel | None] | None = None  # learned per patch (kept when LOST)
    spacing_px: float | None = None  # learned disc spacing (two-patch, no geometry)
    learned: int = 0  # bumped whenever models / spacing_px change (the compiled window's copy follows)
    learned_colour: int = 0  # ... and whenever a model is made or its colour changes
    hidden_frames: int = 0  # frames in a row with one disc hidden (which: ``hidden``)
    hidden: int = 0
    last_uv: tuple[float, float] | None = None  # where it was last seen (kept when LOST)


def colour_mask(hsv: np.ndarray, bounds: HsvBounds) -> np.ndarray:
    """Binary mask (uint8 0/255) of the pixels inside the box (HSV image; BGR image for BGR bounds)."""
    lo, hi = bounds.low, bounds.high
    if not bounds.wraps:
        return cv2.inRange(hsv, lo, hi)
    a = cv2.inRange(hsv, (lo[0], lo[1], lo[2]), (179, hi[1], hi[2]))
    b = cv2.inRange(hsv, (0, lo[1], lo[2]), (hi[0], hi[1], hi[2]))
    return cv2.bitwise_or(a, b)


def _blobs(mask: np.ndarray) -> list[tuple[int, int, int, int, int]]:
    """Blobs of a binary mask as (x, y, w, h, area_px) tuples.

    findContours is ~4x cheaper than connectedComponentsWithStats on small windows in
    OpenCV 5 (whose labelling has a fixed ~18 µs cost), and this runs twice per frame.
    """
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    out = []
    for c in contours:
        x, y, w, h = cv2.boundingRect(c)
        if w * h >= 2:  # skip single-pixel noise
            out.append((x, y, w, h, cv2.countNonZero(mask[y : y + h, x : x + w])))
    return out


SupportCache = dict  # (crop h, w, blob box) -> (support, ring) masks


def _support_masks(h: int, w: int, bbox: tuple[int, int, int, int], cache: SupportCache | None) -> tuple[np.ndarray, np.ndarray]:
    """The blob's bounding ellipse grown by 2 px, and its complement, in an h x w crop.

    An ellipse, unlike a dilation with a square kernel, stays off the plate's edge beside the
    disc. It is analytic (pixel centres inside ((x - cx) / ax)^2 + ((y - cy) / ay)^2 <= 1, in
    doubles), so the compiled window (host/native/window.c) draws exactly the same one. While
    tracking, a patch's box barely changes from frame to frame, so the masks come from a small
    cache most of the time.
    """
    key = (h, w) + tuple(bbox)
    if cache is not None:
        hit = cache.get(key)
        if hit is not None:
            return hit
    bx, by, bw, bh = bbox
    xs = (np.arange(w) - (bx + (bw - 1) * 0.5)) / ((bw + 4.0) * 0.5)
    ys = (np.arange(h) - (by + (bh - 1) * 0.5)) / ((bh + 4.0) * 0.5)
    inside = ys[:, None] * ys[:, None] + xs[None, :] * xs[None, :] <= 1.0
    support = np.where(inside, np.uint8(255), np.uint8(0))
    masks = (support, cv2.bitwise_not(support))
    if cache is not None:
        if len(cache) > 256:
            cache.clear()
        cache[key] = masks
    return masks


def _fraction_transform(background: tuple[float, ...], patch: tuple[float, ...]) -> np.ndarray | None:
    """The 1×4 cv2.transform kernel that maps a BGR pixel to 255 × its fraction of patch colour
    over the background, (I − b)·d / |d|² with d = patch − background; None when the two are
    less than 10 DN apart, or there is no background ring (no usable contrast). The 8-bit output
    saturates to 0..255, which is exactly the clip of the fraction to [0, 1]."""
    bm, pm = background, patch
    d0, d1, d2 = pm[0] - bm[0], pm[1] - bm[1], pm[2] - bm[2]
    dd = d0 * d0 + d1 * d1 + d2 * d2
    if dd < 100.0 or tuple(bm) == (0.0, 0.0, 0.0, 0.0):
        return None
    s = 255.0 / dd
    return np.array([[d0 * s, d1 * s, d2 * s, -(bm[0] * d0 + bm[1] * d1 + bm[2] * d2) * s]], np.float32)


def soft_centroid(
    bgr: np.ndarray,
    blob: np.ndarray,
    x0: int,
    y0: int,
    bbox: tuple[int, int, int, int] | None = None,
    cache: SupportCache | None = None,
) -> tuple[float, float, float] | None:
    """Sub-pixel centroid of a blob from each pixel's fraction of patch colour.

    ``bgr`` is a small BGR crop around the blob (at least 4 px of margin), ``blob`` the
    blob's binary mask in that crop, ``(x0, y0)`` the crop's origin in the frame, ``bbox``
    the blob's bounding box in the crop if the caller knows it.
    Returns (u, v, area) or None if the colours do not separate.
    """
    h, w = blob.shape
    support, ring = _support_masks(h, w, bbox if bbox is not None else cv2.boundingRect(blob), cache)
    # Mean, not median: a few floor pixels in the ring shift every weight by the same
    # affine amount, which moves the centroid of a symmetric support by almost nothing,
    # and cv2.mean is 10x cheaper than np.median here.
    k = _fraction_transform(cv2.mean(bgr, mask=ring), cv2.mean(bgr, mask=blob))
    if k is None:
        return None
    frac = cv2.bitwise_and(cv2.transform(bgr, k), support)
    m = cv2.moments(frac)
    if m["m00"] <= 0.0:
        return None
    return x0 + m["m10"] / m["m00"], y0 + m["m01"] / m["m00"], m["m00"] / 255.0


def _ramp_confidence(x: float, good: tuple[float, float], limit: tuple[float, float]) -> float:
    """1 inside ``good``, falling linearly to 0 at ``limit`` (plain floats: this runs per blob)."""
    if good[0] <= x <= good[1]:
        return 1.0
    if x < good[0]:
        q = (x - limit[0]) / (good[0] - limit[0])
    else:
        q = (limit[1] - x) / (limit[1] - good[1])
    return 0.0 if q < 0.0 else (1.0 if q > 1.0 else q)


class ScaleMap:
    """Metres per pixel on a plane at height z, on a coarse grid (for expected sizes)."""

    def __init__(self, model: CameraModel | None, z_m: float, step_px: int = 32) -> None:
        self.step = step_px
        if model is None:
            self.grid = None
            return
        w, h = model.width_px, model.height_px
        us = np.arange(0, w + step_px, step_px, dtype=float)
        vs = np.arange(0, h + step_px, step_px, dtype=float)
        uu, vv = np.meshgrid(us, vs)
        base = np.column_stack([uu.ravel(), vv.ravel()])
        p0 = model.pixel_to_floor(base, z_m)
        pu = model.pixel_to_floor(base + [1.0, 0.0], z_m)
        pv = model.pixel_to_floor(base + [0.0, 1.0], z_m)
        ju, jv = pu - p0, pv - p0
        det = np.abs(ju[:, 0] * jv[:, 1] - ju[:, 1] * jv[:, 0])
        self.grid = np.sqrt(det).reshape(uu.shape)
        # nested lists: a Python-level lookup per blob must not pay numpy's scalar overhead
        self._rows = [[(float(x) if math.isfinite(x) and x > 0 else None) for x in row] for row in self.grid]

    def m_per_px(self, u: float, v: float) -> float | None:
        if self.grid is None:
            return None
        rows = self._rows
        i = min(max(int(v / self.step + 0.5), 0), len(rows) - 1)
        j = min(max(int(u / self.step + 0.5), 0), len(rows[0]) - 1)
        return rows[i][j]

    @property
    def coarsest_m_per_px(self) -> float | None:
        """The largest metres-per-pixel anywhere in the image: where patches look smallest."""
        if self.grid is None:
            return None
        g = self.grid[np.isfinite(self.grid)]
        return float(g.max()) if g.size else None


Point = tuple[float, float]
_MIN_SIMD_WIDTH_PX = 64
_NO_EXTRA = (0.0, 0.0)
# A candidate blob: (x, y, w, h, area_px, u_px, v_px, quality); x, y, w, h in mask pixels.
Blob = tuple


def _disc_likeness(b: Blob) -> float:
    """1 for a blob that fills its bounding box like a disc (pi/4) and is round, less otherwise."""
    w, h, area = b[2], b[3], b[4]
    if w <= 0 or h <= 0:
        return 0.0
    fill = area / (w * h) if area <= w * h else 1.0
    aspect = min(w, h) / max(w, h)
    return max(0.0, 1.0 - abs(fill - 0.785) * 3.0) * aspect


def _shape_quality(w_px: int, h_px: int, count_px: int | None) -> float:
    """Confidence that a blob with this bounding box (and pixel count) is a disc.

    Aspect ratio tolerates the smear of fast motion (~0.6 at 1 m/s); the fill ratio of a
    disc or ellipse is pi/4 of its box, a strip or a fragment fills much less.
    """
    if w_px <= 0 or h_px <= 0:
        return 0.0
    q = _ramp_confidence(min(w_px, h_px) / max(w_px, h_px), (0.6, 1.0), (0.3, 1.0))
    if count_px is not None and w_px * h_px >= 16:  # fill is meaningless for tiny blobs
        q = min(q, _ramp_confidence(min(1.0, count_px / (w_px * h_px)), (0.6, 1.0), (0.4, 1.0)))
    return q


def _window_box(w: int, h: int, pred: list[Point], rs: list[float], margin_px: float,
                extra: tuple[float, float]) -> tuple[int, int, int, int] | None:
    """The window [x0, x1) x [y0, y1) around the predicted patches, each patch's box grown by
    its ``extra`` (window.c lays it out alike)."""
    rmax = max(rs)
    half = rmax + margin_px + 4.0 if rmax > 0 else 12.0 + margin_px
    if len(pred) == 2:
        (u_a, v_a), (u_b, v_b) = pred
        e_a, e_b = extra
        x0 = max(0, min(int(u_a - half - e_a), int(u_b - half - e_b)))
        y0 = max(0, min(int(v_a - half - e_a), int(v_b - half - e_b)))
        x1 = min(w, max(int(u_a + half + e_a), int(u_b + half + e_b)) + 2)
        y1 = min(h, max(int(v_a + half + e_a), int(v_b + half + e_b)) + 2)
    else:
        (u_a, v_a), = pred
        x0, y0 = max(0, int(u_a - half)), max(0, int(v_a - half))
        x1, y1 = min(w, int(u_a + half) + 2), min(h, int(v_a + half) + 2)
    if x1 - x0 < 3 or y1 - y0 < 3:
        return None
    if x1 - x0 < _MIN_SIMD_WIDTH_PX and w >= _MIN_SIMD_WIDTH_PX:
        # OpenCV's BGR->HSV takes a scalar path below 64 columns (3-4x slower than
        # converting 64 columns with SIMD): widen narrow windows.
        x0 = max(0, min(x0 - (_MIN_SIMD_WIDTH_PX - (x1 - x0)) // 2, w - _MIN_SIMD_WIDTH_PX))
        x1 = x0 + _MIN_SIMD_WIDTH_PX
    return x0, y0, x1, y1


def _patch_box(x0: int, y0: int, x1: int, y1: int, pu: float, pv: float, r: float, margin_px: float,
               extra: float) -> tuple[int, int, int, int] | None:
    """A patch's own box inside the window [x0, x1) x [y0, y1), in window pixels (keeps
    look-alikes near the other patch out), grown by ``extra``; None when it is too small."""
    hb = (r if r > 0 else 8.0) + margin_px + 4.0 + extra
    bx0, by0 = max(0, int(pu - hb) - x0), max(0, int(pv - hb) - y0)
    bx1, by1 = min(x1 - x0, int(pu + hb) + 2 - x0), min(y1 - y0, int(pv + hb) + 2 - y0)
    if bx1 - bx0 < 3 or by1 - by0 < 3:
        return None
    return bx0, by0, bx1, by1


def _observation(image: np.ndarray, u: float, v: float, area: float, bx: int, by: int, bw: int, bh: int,
                 exp: float | None, colour: tuple[float, float, float] | None) -> PatchObservation:
    """A patch observation with its shape quality (blob box ``bx, by, bw, bh`` in image pixels)."""
    q = _shape_quality(bw, bh, area)
    h, w = image.shape[:2]
    if bx <= 0 or by <= 0 or bx + bw >= w or by + bh >= h:
        q = min(q, 0.3)  # cut by the image border: the centroid is pulled inward
    return PatchObservation((u, v), area, exp, q, colour)


def _predict(uv: list[Point], vel: list[Point] | None, dt_s: float) -> list[Point]:
    if vel is None or dt_s <= 0.0:
        return list(uv)
    return [(u + vu * dt_s, v + vv * dt_s) for (u, v), (vu, vv) in zip(uv, vel)]


def _colour_match(bgr: tuple[float, float, float], learned: tuple[float, float, float], cfg: TrackerConfig) -> float:
    """1 when a blob's mean colour matches the learned one (chroma and brightness), 0 when not.

    Chroma (each channel's share of the sum) moves little under a gain change and slowly
    under white-balance drift; brightness may follow auto-exposure within the limits.
    """
    s, sl = bgr[0] + bgr[1] + bgr[2], learned[0] + learned[1] + learned[2]
    if s <= 1.0 or sl <= 1.0:
        return 0.0
    chroma = max(abs(bgr[0] / s - learned[0] / sl), abs(bgr[1] / s - learned[1] / sl), abs(bgr[2] / s - learned[2] / sl))
    lim = cfg.learned_chroma_limit
    q = 1.0 if chroma <= 0.5 * lim else max(0.0, 1.0 - (chroma - 0.5 * lim) / (0.5 * lim))
    lo, hi = cfg.learned_brightness_limits
    b = s / sl
    if not lo <= b <= hi:
        return 0.0
    return q


class MarkerTracker:
    """Tracks one robot's marker (two patches, or one for a position-only target).

    Once the target has been found, what it looks like is learned (per patch: area, mean
    colour; for the marker the disc spacing) and every later candidate must match it: the
    window around the prediction accepts only a consistent blob, a track that finds none
    coasts and then is LOST — it never moves onto another object. A LOST track searches
    the whole frame (or ``roi_px``) again, for a blob consistent with what was learned,
    preferring the last position.

    The per-frame work is one call into the compiled window (host/native/window.c, when
    built): in the loop this code runs cold (between frames the rest of the loop runs), where
    each small OpenCV call from Python costs 5-15 µs whatever its size. The same measurement
    with OpenCV calls from Python (one HSV conversion per window; per patch inRange,
    boundingRect, transform, and, moments) is the reference and the fallback
    (``native=False``, ``HOST_NATIVE_VISION=0``); tests/vision/test_vision_native.py holds the
    two equal. The patch and background colours behind the soft centroid are re-measured
    every few frames only.
    """

    def __init__(self, marker: RobotMarker, model: CameraModel | None, config: TrackerConfig | None = None,
                 native: bool | None = None) -> None:
        """``native``: measure windows with the compiled helper (True: required, False: the
        OpenCV calls from Python, None: the helper when it is built and not switched off)."""
        self.marker = marker
        self.config = config or TrackerConfig()
        self.scale = ScaleMap(model, marker.height_m)
        self.track = _Track()
        self.bounds = [p.hsv for p in marker.patches]
        self._needs_hsv = any(b.space == "hsv" for b in self.bounds)
        # per patch: (low, high, simple box?, bgr space?) so the hot path calls inRange directly
        self._lohi = [(b.low, b.high, not b.wraps, b.space == "bgr") for b in self.bounds]
        self._support_cache: SupportCache = {}
        self._two = marker.rear is not None
        self._radii_m = [p.radius_m for p in marker.patches]
        self._spacing_m = marker.spacing_m
        # colour projection of the soft centroid per patch: (k as 4 floats, frames since
        # measured, k as the 1x4 float32 matrix cv2.transform takes or None until needed)
        self._kcache: list[tuple[tuple[float, ...], int, np.ndarray | None] | None] = [None] * len(self.bounds)
        roi = self.config.roi_px
        if roi is not None:
            x, y, w, h = (int(v) for v in roi)
            if w < 8 or h < 8 or x < 0 or y < 0:
                raise ValueError(f"search region {roi} must be at least 8x8 pixels, inside the image")
        self._ox, self._oy = (int(roi[0]), int(roi[1])) if roi is not None else (0, 0)
        coarse = self.scale.coarsest_m_per_px
        r_px = marker.front.radius_m / coarse if coarse and marker.front.radius_m > 0 else None
        if self.config.subsample is not None:
            self.subsample = max(1, int(self.config.subsample))
        elif r_px is None:
            self.subsample = 2
        else:
            # Keep the smallest patch >= ~1.2 px in radius after subsampling so it still shows.
            self.subsample = int(min(max(math.floor(r_px / 1.2), 1), 4))
        self._native: NativeWindow | None = None if native is False else load_window(self.bounds)
        if native and self._native is None:
            raise RuntimeError("the compiled tracker window is not available (build it with 'make setup')")
        if self._native is not None:
            self._setup_native(self._native)
        self._synced: tuple[object, int, int] | None = None  # (track, learned, learned_colour) copied
        self._frame_c: tuple | None = None  # (buffer, pointer at the search region's origin) during a call

    def _setup_native(self, nat: NativeWindow) -> None:
        """What the compiled window needs to know once: geometry and configuration."""
        cfg = self.config
        for i in range(len(self.bounds)):
            p = nat.patches[i]
            p.colour = i
            p.area_lo, p.area_hi = cfg.area_tolerance
            p.limit_lo, p.limit_hi = cfg.area_limits
        ctx = nat.ctx
        nat.set_grid(self.scale._rows if self.scale.grid is not None else None, self.scale.step)
        ctx.ox_px, ctx.oy_px = self._ox, self._oy
        ctx.radius_m = (self._radii_m + [0.0, 0.0])[:2]
        ctx.spacing_m = self._spacing_m
        ctx.two = int(self._two)
        ctx.accept_confidence, ctx.tentative_confidence = cfg.accept_confidence, cfg.tentative_confidence
        ctx.max_jump_px = cfg.max_jump_px
        ctx.spacing_tolerance = cfg.spacing_tolerance
        ctx.spacing_limit = cfg.spacing_limit if self.scale.grid is not None else cfg.learned_spacing_limit
        ctx.learned_area_lo, ctx.learned_area_hi = cfg.learned_area_limits
        ctx.chroma_limit = cfg.learned_chroma_limit
        ctx.brightness_lo, ctx.brightness_hi = cfg.learned_brightness_limits
        # the largest disc radius the scale map gives (the mask buffer is sized for it)
        g = self.scale.grid
        finest = float(np.nanmin(np.where(g > 0, g, np.nan))) if g is not None and np.any(g > 0) else None
        self._geo_rmax = max(max(self._radii_m) / finest if finest else 0.0, 8.0)  # (8: the box of an unknown size)
        self._native_rmax = self._geo_rmax

    def _sync_native(self) -> None:
        """Copy what was learned of the target to the compiled window (what changed: the areas
        every frame, the colours every few)."""
        tr = self.track
        ctx = self._native.ctx
        models = tr.models
        full = self._synced is None or self._synced[0] is not tr or self._synced[2] != tr.learned_colour
        if full:
            ctx.models_known = int(models is not None)
        for i, m in enumerate(models or ()):
            if full:
                ctx.has_model[i] = int(m is not None)
                if m is not None:
                    ctx.model_bgr[i] = m.bgr
            if m is not None:
                ctx.model_area_ratio[i] = m.area_ratio
        if self.scale.grid is None:  # without geometry: the learned spacing and sizes
            ctx.spacing_px = tr.spacing_px or 0.0
            learned_r = [math.sqrt(m.area_ratio / math.pi) for m in (models or []) if m is not None and m.area_ratio > 0]
            self._native_rmax = max([self._geo_rmax, *learned_r])
        self._synced = (tr, tr.learned, tr.learned_colour)

    # -- expected sizes (positions in search-region pixels) ---------------------------
    def _mpp(self, u: float, v: float) -> float | None:
        return self.scale.m_per_px(u + self._ox, v + self._oy)

    def _expected_area(self, u: float, v: float, which: int) -> float | None:
        mpp = self._mpp(u, v)
        r = self._radii_m[which]
        if mpp is None or r <= 0:
            return None
        return math.pi * (r / mpp) ** 2

    def _expected_spacing(self, u: float, v: float) -> float | None:
        mpp = self._mpp(u, v)
        if mpp is None or not self._two:
            return None
        return self._spacing_m / mpp

    # -- public ------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the track and what was learned of the target."""
        self.track = _Track()
        self._kcache = [None] * len(self.bounds)

    def _view(self, image: np.ndarray) -> np.ndarray:
        roi = self.config.roi_px
        if roi is None:
            return image
        x, y, w, h = (int(v) for v in roi)
        if x + w > image.shape[1] or y + h > image.shape[0]:
            raise ValueError(f"search region {x},{y},{w},{h} does not fit in the {image.shape[1]}x{image.shape[0]} image")
        return image[y : y + h, x : x + w]

    def _to_frame(self, res: TrackResult | None) -> TrackResult | None:
        """Search-region pixels → frame pixels (in place)."""
        if res is None or (self._ox == 0 and self._oy == 0):
            return res
        ox, oy = self._ox, self._oy
        if res.centre_px is not None:
            res.centre_px = (res.centre_px[0] + ox, res.centre_px[1] + oy)
        for o in (res.front, res.rear):
            if o is not None:
                o.uv_px = (o.uv_px[0] + ox, o.uv_px[1] + oy)
        return res

    @property
    def native(self) -> bool:
        """Whether windows are measured by the compiled helper."""
        return self._native is not None

    def _bind(self, image: np.ndarray) -> np.ndarray:
        """The search region's view; the compiled helper gets a pointer to it."""
        view = self._view(image)
        if self._native is not None:
            self._frame_c = self._native.frame(image, self._ox, self._oy)
        return view

    def acquire(self, image: np.ndarray) -> TrackResult | None:
        """Whole-frame search without touching the track state (what a lost frame costs)."""
        try:
            return self._to_frame(self._acquire(self._bind(image)))
        finally:
            self._frame_c = None

    def update(self, image: np.ndarray, t_s: float) -> TrackResult:
        try:
            return self._update(self._bind(image), t_s)
        finally:
            self._frame_c = None

    def _update(self, img: np.ndarray, t_s: float) -> TrackResult:
        tr = self.track
        cfg = self.config
        result: TrackResult | None = None
        if tr.status is not TrackStatus.LOST and tr.uv is not None:
            dt = t_s - tr.t_s if tr.t_s is not None else 0.0
            pred = _predict(tr.uv, tr.vel, dt)
            speed_px = 0.0
            if tr.vel is not None and dt > 0:
                speed_px = max(max(abs(a), abs(b)) for a, b in tr.vel) * dt
            margin = cfg.window_margin_px + 0.5 * speed_px + tr.missed * cfg.coast_growth_px
            extra = _NO_EXTRA
            if tr.hidden_frames and len(pred) == 2:
                (ua, va), (ub, vb) = tr.uv
                grow = min(2.0 * math.hypot(ua - ub, va - vb), cfg.one_disc_growth_px * tr.hidden_frames)
                extra = (grow, 0.0) if tr.hidden == 0 else (0.0, grow)
            result = self._measure_window(img, pred, margin, tr.status is TrackStatus.TRACKING and tr.missed == 0,
                                          extra)
            if result is not None and result.one_disc is not None and tr.status is not TrackStatus.TRACKING:
                result = None  # one disc is not enough to confirm a new track
        acquired = False
        if tr.status is TrackStatus.LOST:
            # Only a lost track searches the whole frame: a coasting one keeps to its
            # (growing) window, so a look-alike elsewhere can never take over the track.
            result = self._acquire(img)
            acquired = result is not None
        if result is None:
            result = TrackResult(self.marker.name, False, 0.0, tr.status)
        result.acquired = acquired and result.found
        self._update_state(result, t_s, acquired)
        result.status = self.track.status
        return self._to_frame(result)

    # -- state -------------------------------------------------------------------------
    def _update_state(self, res: TrackResult, t_s: float, acquired: bool) -> None:
        tr, cfg = self.track, self.config
        if not res.found or res.confidence < cfg.accept_confidence:
            res.found = res.found and res.confidence >= cfg.accept_confidence
            tr.missed += 1
            if tr.status is not TrackStatus.LOST and tr.missed > cfg.coast_frames:
                tr.status, tr.vel, tr.confirmed, tr.hidden_frames = TrackStatus.LOST, None, 0, 0
            if tr.status is TrackStatus.TENTATIVE and tr.missed > 1:
                tr.status, tr.confirmed = TrackStatus.LOST, 0
            return
        uv = [o.uv_px for o in (res.front, res.rear) if o is not None]
        if res.one_disc is not None and tr.uv is not None and len(tr.uv) == 2:
            # the hidden disc moves with the visible one (rigid plate; rotation is small per frame)
            seen, hidden = (0, 1) if res.one_disc == "front" else (1, 0)
            d = (tr.uv[hidden][0] - tr.uv[seen][0], tr.uv[hidden][1] - tr.uv[seen][1])
            fill = (uv[0][0] + d[0], uv[0][1] + d[1])
            uv = [uv[0], fill] if seen == 0 else [fill, uv[0]]
            tr.hidden_frames, tr.hidden = tr.hidden_frames + 1, hidden
        else:
            tr.hidden_frames = 0
        dt = t_s - tr.t_s if tr.t_s is not None else 0.0
        consistent = tr.uv is not None and tr.status is not TrackStatus.LOST and not acquired
        if consistent and dt > 0 and len(tr.uv) == len(uv):
            v_new = [((a[0] - b[0]) / dt, (a[1] - b[1]) / dt) for a, b in zip(uv, tr.uv)]
            k = cfg.velocity_smoothing if tr.missed == 0 else 0.3
            tr.vel = (
                v_new
                if tr.vel is None
                else [(k * a[0] + (1 - k) * b[0], k * a[1] + (1 - k) * b[1]) for a, b in zip(v_new, tr.vel)]
            )
        elif not consistent:
            tr.vel = None
        tr.uv, tr.t_s, tr.missed = uv, t_s, 0
        tr.last_uv = res.centre_px
        if consistent:
            tr.confirmed += 1
            if tr.status is TrackStatus.TENTATIVE and tr.confirmed >= cfg.confirm_frames:
                tr.status = TrackStatus.TRACKING
        else:
            tr.status, tr.confirmed = TrackStatus.TENTATIVE, 1
            if cfg.confirm_frames <= 1:
                tr.status = TrackStatus.TRACKING
        if tr.status is TrackStatus.TENTATIVE:
            res.confidence = min(res.confidence, cfg.tentative_confidence)
        self._learn(res)

    def _learn(self, res: TrackResult) -> None:
        """Fold a good measurement into what is known of the target (first one: take it)."""
        tr, cfg = self.track, self.config
        if res.confidence < 0.5 and tr.models is not None:
            return
        if tr.models is None:
            tr.models = [None] * len(self.bounds)
        tr.learned += 1
        a = cfg.learn_rate
        for i, o in enumerate((res.front, res.rear)[: len(self.bounds)]):
            if o is None:
                continue
            ratio = o.area_px / o.expected_area_px if o.expected_area_px else o.area_px
            m = tr.models[i]
            if m is None:
                if o.bgr is not None:
                    tr.models[i] = _PatchModel(ratio, o.bgr)
                    tr.learned_colour += 1
                continue
            m.area_ratio += a * (ratio - m.area_ratio)
            if o.bgr is not None:
                m.bgr = tuple(b + a * (c - b) for b, c in zip(m.bgr, o.bgr))
                tr.learned_colour += 1
        if self._two and res.front is not None and res.rear is not None and self.scale.grid is None:
            (fu, fv), (ru, rv) = res.front.uv_px, res.rear.uv_px
            sp = math.hypot(fu - ru, fv - rv)
            tr.spacing_px = sp if tr.spacing_px is None else tr.spacing_px + a * (sp - tr.spacing_px)

    # -- measurement -------------------------------------------------------------------
    def _model_match(self, i: int, area_px: float, exp: float | None, bgr: tuple[float, float, float] | None) -> float:
        """How well a candidate patch matches what was learned of patch ``i`` (1 when nothing is)."""
        models = self.track.models
        m = models[i] if models is not None else None
        if m is None:
            return 1.0
        cfg = self.config
        ratio = (area_px / exp if exp else area_px) / m.area_ratio if m.area_ratio > 0 else 1.0
        lo, hi = cfg.learned_area_limits
        q = _ramp_confidence(ratio, (lo + 0.5 * (1 - lo), 1 + 0.5 * (hi - 1)), (lo, hi))
        if bgr is not None and q > 0.0:
            q = min(q, _colour_match(bgr, m.bgr, cfg))
        return q

    def _measure_window(self, image: np.ndarray, pred: list[Point], margin_px: float, fast: bool = False,
                        extra: tuple[float, float] = (0.0, 0.0)) -> TrackResult | None:
        """Measure the patches in one small window around their predicted positions.

        ``fast``: the track is established, so the soft centroid may reuse the colours
        measured a few frames ago. ``extra`` grows each patch's box (a hidden disc). A patch that is missing or matches neither the
        geometry nor what was learned is left out: with one of two patches left the
        result is a one-disc measurement, with none it is None.
        """
        if self._frame_c is not None:
            res = self._measure_window_native(image, pred, margin_px, fast, extra)
            if res is not NotImplemented:
                return res
        h, w = image.shape[:2]
        rs = []
        for i, (pu, pv) in enumerate(pred):
            mpp = self._mpp(pu, pv)
            rs.append(self._radii_m[i] / mpp if mpp and self._radii_m[i] > 0 else 0.0)
        exps = [math.pi * r * r if r > 0 else None for r in rs]
        models = self.track.models
        if max(rs) <= 0 and models is not None:
            # no geometry: the learned area gives the radius (sizes only; nothing is "expected")
            rs = [math.sqrt(m.area_ratio / math.pi) if m is not None and m.area_ratio > 0 else 0.0 for m in models]
        lo_g, hi_g = self.config.area_tolerance
        win_box = _window_box(w, h, pred, rs, margin_px, extra)
        if win_box is None:
            return None
        x0, y0, x1, y1 = win_box
        win = image[y0:y1, x0:x1]
        hsv = cv2.cvtColor(win, cv2.COLOR_BGR2HSV) if self._needs_hsv else win
        obs = [self._measure_patch(image, win, hsv, x0, y0, x1, y1, i, pu, pv, rs[i], exps[i], margin_px, fast,
                                   lo_g, hi_g, extra[i]) for i, (pu, pv) in enumerate(pred)]
        confs = [0.0 if o is None else self._patch_confidence(o, i) for i, o in enumerate(obs)]
        return self._choose(obs, confs, pred)

    def _choose(self, obs: list[PatchObservation | None], confs: list[float], pred: list[Point]) -> TrackResult | None:
        """Both discs, one of them (one-disc) or nothing, from the patch confidences."""
        if len(obs) == 1:
            if obs[0] is None:
                return None
            return self._result([obs[0]], pred, None, confs)
        good = [c >= self.config.accept_confidence for c in confs]
        if good[0] and good[1]:
            return self._result([obs[0], obs[1]], pred, None, confs)
        if good[0] != good[1]:
            j = 0 if good[0] else 1
            return self._result([obs[j]], [pred[j]], ("front", "rear")[j], [confs[j]])
        # neither is good on its own: the pair decides (both present), else nothing
        if obs[0] is not None and obs[1] is not None:
            return self._result([obs[0], obs[1]], pred, None, confs)
        return None

    def _patch_confidence(self, o: PatchObservation, i: int) -> float:
        cfg = self.config
        conf = o.shape_quality
        if o.expected_area_px:
            conf = min(conf, _ramp_confidence(o.area_px / o.expected_area_px, cfg.area_tolerance, cfg.area_limits))
        return min(conf, self._model_match(i, o.area_px, o.expected_area_px, o.bgr))

    def _measure_window_native(self, image: np.ndarray, pred: list[Point], margin_px: float, fast: bool,
                               extra: tuple[float, float]) -> TrackResult | None:
        """:meth:`_measure_window` in one compiled call (host/native/window.c), or NotImplemented
        when the call cannot (then the OpenCV path measures).

        The common case (one disc-sized blob per patch box) is measured, scored and chosen there
        exactly as the Python path does; a box it leaves to Python (several blobs; too big) goes
        on here with its mask (or the OpenCV calls), and the choice is made in Python."""
        nat = self._native
        jobs = nat.patches
        refresh = self.config.colour_refresh_frames
        kcache = self._kcache
        tr = self.track
        if self._synced is None or self._synced[0] is not tr or self._synced[1] != tr.learned:
            self._sync_native()
        n = len(pred)
        for i in range(n):
            p = jobs[i]
            p.pred_u_px, p.pred_v_px = pred[i]
            p.extra_px = extra[i]
            cached = kcache[i] if fast else None
            if cached is not None and cached[1] < refresh:
                p.measure_colour = 0
                p.k = cached[0]
            else:
                p.measure_colour = 1
        h, w = image.shape[:2]
        side = 2.0 * (self._native_rmax + margin_px + max(extra) + 4.0) + 4.0  # > a patch box's side
        if side * side > nat.mask_cap:
            if side > 1024.0:
                return NotImplemented
            nat._ensure(int(side * side) + 1)
        ret = nat.track(self._frame_c[1], w, h, image.strides[0], n, margin_px)
        if ret == -1:
            return None  # the window is too small
        if ret < 0:
            return NotImplemented
        ctx = nat.ctx
        code = ctx.result
        obs: list[PatchObservation | None] = []
        confs: list[float] = []
        win = hsv = None
        for i in range(n):
            p = jobs[i]
            status = p.status
            if status == WIN_MEASURED:
                if p.measure_colour:
                    k = p.k
                    kcache[i] = ((k[0], k[1], k[2], k[3]), 0, None)
                    c = p.patch_bgr
                    colour = (c[0], c[1], c[2])
                else:
                    c = kcache[i]
                    kcache[i] = (c[0], c[1] + 1, c[2])
                    colour = None
                obs.append(PatchObservation((p.u_px, p.v_px), p.area_px, p.exp_area_px or None, p.quality, colour))
                confs.append(p.confidence)
                continue
            o = None
            if status == WIN_GENERAL:
                mask = nat.mask(i, p.x1 - p.x0, p.y1 - p.y0)
                o = self._patch_from_mask(image, mask, (p.bx, p.by, p.bw, p.bh), p.x0, p.y0, i, pred[i][0],
                                          pred[i][1], p.r_px, p.exp_area_px or None, fast, *self.config.area_tolerance)
            elif status == WIN_ERROR:
                x0, y0, x1, y1 = nat.window[0], nat.window[1], nat.window[2], nat.window[3]
                if win is None:
                    win = image[y0:y1, x0:x1]
                    hsv = cv2.cvtColor(win, cv2.COLOR_BGR2HSV) if self._needs_hsv else win
                o = self._measure_patch(image, win, hsv, x0, y0, x1, y1, i, pred[i][0], pred[i][1], p.r_px,
                                        p.exp_area_px or None, margin_px, fast, *self.config.area_tolerance, extra[i])
            elif status != WIN_EMPTY:  # no contrast / no weight: the colour cache moves as in Python
                if p.measure_colour:
                    if status == WIN_NO_WEIGHT:
                        k = p.k
                        kcache[i] = ((k[0], k[1], k[2], k[3]), 0, None)
                else:
                    c = kcache[i]
                    kcache[i] = (c[0], c[1] + 1, c[2])
            obs.append(o)
            confs.append(0.0 if o is None else self._patch_confidence(o, i))
        if code == RES_PYTHON:
            return self._choose(obs, confs, pred)
        if code == RES_NONE:
            return None
        one_disc = None
        if code == RES_FRONT:
            one_disc, front, rear = "front", obs[0], None
        elif code == RES_REAR:
            one_disc, front, rear = "rear", None, obs[1]
        else:
            front, rear = obs[0], (obs[1] if n == 2 else None)
        return TrackResult(self.marker.name, True, ctx.confidence, tr.status, (ctx.centre_u_px, ctx.centre_v_px),
                           front, rear, one_disc=one_disc)

    def _measure_patch(self, image, win, hsv, x0, y0, x1, y1, i, pu, pv, r, exp, margin_px, fast, lo_g, hi_g,
                       extra=0.0):
        """One patch in its own box inside the window: blob, soft centroid, observation.

        ``r`` sizes the box (from the geometry, or learned), ``exp`` is the area the
        geometry expects (None without one).
        """
        box = _patch_box(x0, y0, x1, y1, pu, pv, r, margin_px, extra)
        if box is None:
            return None
        bx0, by0, bx1, by1 = box
        lo, hi, simple, bgr_space = self._lohi[i]
        src = (win if bgr_space else hsv)[by0:by1, bx0:bx1]
        mask = cv2.inRange(src, lo, hi) if simple else colour_mask(src, self.bounds[i])
        bb = cv2.boundingRect(mask)
        if bb[2] == 0:
            return None
        return self._patch_from_mask(image, mask, bb, x0 + bx0, y0 + by0, i, pu, pv, r, exp, fast, lo_g, hi_g)

    def _patch_from_mask(self, image, mask, bb, ox, oy, i, pu, pv, r, exp, fast, lo_g, hi_g):
        """The patch from its box's colour mask (``bb`` its bounding box, ``ox, oy`` the box's origin)."""
        bx, by, bw, bh = bb
        box_area = 0.785 * bw * bh  # a disc fills pi/4 of its box
        size = math.pi * r * r
        if r > 0 and lo_g <= box_area / size <= hi_g and max(bw, bh) <= 2.0 * r + 4.0:
            candidates = None  # the common case: one disc-sized blob in the box
        else:
            candidates = self._plausible(_blobs(mask), ox, oy, 1, i)
            if not candidates:
                return None
            rr = r if r > 0 else 8.0
            # nearest to the prediction, with a bonus for a plausible size (quality 0..1)
            candidates.sort(key=lambda b: math.hypot(b[5] - pu, b[6] - pv) - rr * (b[7] + _disc_likeness(b)))
            fast = False
        tries = candidates[:3] if candidates else [None]
        for cand in tries:
            if cand is not None:
                bx, by, bw, bh = cand[0], cand[1], cand[2], cand[3]
            o = self._soft_observation(image, mask, ox, oy, bx, by, bw, bh, exp, i, fast)
            if o is None:
                continue
            if cand is None or self._model_match(i, o.area_px, exp, o.bgr) > 0.0:
                return o
        return None

    def _soft_observation(self, image, mask, ox, oy, bx, by, bw, bh, exp, i, fast) -> PatchObservation | None:
        """Sub-pixel centroid in the blob's box + a 4 px ring (clipped to the patch box).

        The weight of a pixel is its fraction of patch colour: its BGR value projected on
        the line from the background colour (mean over the ring) to the patch colour (mean
        over the blob). An anti-aliased edge pixel half covered by the patch gets ≈ ½.
        """
        mh, mw = mask.shape
        cy0, cy1 = max(0, by - 4), min(mh, by + bh + 4)
        cx0, cx1 = max(0, bx - 4), min(mw, bx + bw + 4)
        crop = image[oy + cy0 : oy + cy1, ox + cx0 : ox + cx1]
        support, ring = _support_masks(cy1 - cy0, cx1 - cx0, (bx - cx0, by - cy0, bw, bh), self._support_cache)
        cached = self._kcache[i] if fast else None
        colour = None
        if cached is not None and cached[1] < self.config.colour_refresh_frames:
            kt, age, k = cached
            if k is None:
                k = np.array([kt], np.float32)
            self._kcache[i] = (kt, age + 1, k)
        else:
            # Mean, not median: a few floor pixels in the ring shift every weight by the same
            # affine amount, which moves the centroid of a symmetric support by almost nothing.
            pm = cv2.mean(crop, mask=mask[cy0:cy1, cx0:cx1])
            k = _fraction_transform(cv2.mean(crop, mask=ring), pm)
            if k is None:
                return None
            self._kcache[i] = (tuple(k[0].tolist()), 0, k)
            colour = (pm[0], pm[1], pm[2])
        frac = cv2.transform(crop, k)
        cv2.bitwise_and(frac, support, dst=frac)
        m = cv2.moments(frac)
        m00 = m["m00"]
        if m00 <= 0.0:
            return None
        u, v, area = ox + cx0 + m["m10"] / m00, oy + cy0 + m["m01"] / m00, m00 / 255.0
        return _observation(image, u, v, area, ox + bx, oy + by, bw, bh, exp, colour)

    def _result(self, obs: list[PatchObservation], pred: list[Point] | None, one_disc: str | None,
                confs: list[float]) -> TrackResult:
        """Confidence from the patch confidences, the spacing and the jump from the prediction."""
        cfg = self.config
        conf = min(1.0, *confs)
        if len(obs) == 2:
            (fu, fv), (ru, rv) = obs[0].uv_px, obs[1].uv_px
            centre = (0.5 * (fu + ru), 0.5 * (fv + rv))
            sp_exp = self._expected_spacing(*centre) or self.track.spacing_px
            if sp_exp:
                t = cfg.spacing_tolerance
                lim = cfg.spacing_limit if self.scale.grid is not None else cfg.learned_spacing_limit
                ratio = math.hypot(fu - ru, fv - rv) / sp_exp
                conf = min(conf, _ramp_confidence(ratio, (1 - t, 1 + t), (1 - lim, 1 + lim)))
        else:
            centre = obs[0].uv_px
        if pred is not None:
            pu = sum(p[0] for p in pred) / len(pred)
            pv = sum(p[1] for p in pred) / len(pred)
            if math.hypot(centre[0] - pu, centre[1] - pv) > cfg.max_jump_px:
                conf = min(conf, cfg.tentative_confidence)
        if one_disc is None:
            front, rear = obs[0], (obs[1] if len(obs) == 2 else None)
        else:
            front, rear = (obs[0], None) if one_disc == "front" else (None, obs[0])
        return TrackResult(self.marker.name, True, conf, self.track.status, centre, front, rear, one_disc=one_disc)

    def _acquire(self, image: np.ndarray) -> TrackResult | None:
        """Whole-frame (search-region) search for the target: both discs, consistent with
        what was learned, nearest the last position (or the seed) among equals."""
        cfg = self.config
        f = self.subsample
        h, w = image.shape[:2]
        masks = None
        if self._frame_c is not None:  # subsample, HSV and every colour box in one compiled pass
            masks = self._native.subsample_masks(self._frame_c[1], image.strides[0], w, h, w // f, h // f)
        if masks is None:
            # nearest-neighbour resize: 4x cheaper than a strided numpy copy, no colour mixing
            small = image if f == 1 else cv2.resize(image, (w // f, h // f), interpolation=cv2.INTER_NEAREST)
            hsv = cv2.cvtColor(small, cv2.COLOR_BGR2HSV) if self._needs_hsv else small
            masks = [colour_mask(small if b.space == "bgr" else hsv, b) for b in self.bounds]
            raw = [_blobs(m) for m in masks]
        else:  # the blobs too, unless OpenCV must separate them
            raw = [self._native.blobs(i) for i in range(len(self.bounds))]
            raw = [_blobs(masks[i]) if r is None else r for i, r in enumerate(raw)]
        blobs = [self._plausible(raw[i], 0, 0, f, i) for i in range(len(self.bounds))]
        tr = self.track
        seed = None
        if cfg.seed_px is not None and tr.models is None:
            seed = (cfg.seed_px[0] - self._ox, cfg.seed_px[1] - self._oy)
        last = tr.last_uv
        best: TrackResult | None = None
        best_score = -1e9
        # Coarse positions cannot tell a patch from a look-alike next to it: measure the
        # few best coarse candidates at full resolution and keep the best consistent one.
        coarse = self._choose_coarse(blobs)
        if seed is not None:
            coarse = [c for c in coarse if math.hypot(c[0][0] - seed[0], c[0][1] - seed[1]) <= cfg.seed_radius_px + 2 * f]
        ref = seed if seed is not None else last
        if ref is not None and len(coarse) > 1:
            # nearest the seed or the last position first: the first fully confident
            # candidate is then also the best scored one, and the search can stop there
            coarse.sort(key=lambda c: math.hypot(sum(p[0] for p in c) / len(c) - ref[0], sum(p[1] for p in c) / len(c) - ref[1]))
        for cand in coarse[: cfg.acquire_candidates]:
            res = self._measure_window(image, cand, cfg.window_margin_px)
            if res is None or not res.found or res.one_disc is not None or res.confidence < cfg.accept_confidence:
                continue
            score = res.confidence
            if ref is not None:
                score -= 0.5 * math.hypot(res.centre_px[0] - ref[0], res.centre_px[1] - ref[1]) / cfg.reacquire_distance_px
            if seed is not None and math.hypot(res.centre_px[0] - seed[0], res.centre_px[1] - seed[1]) > cfg.seed_radius_px:
                continue
            if score > best_score:
                best, best_score = res, score
                if best.confidence >= 1.0:
                    break
        return best

    def _plausible(self, raw: list[tuple], x0: int, y0: int, f: int, which: int) -> list[Blob]:
        """Blobs whose size fits the patch at their position (and what was learned of it),
        in full-resolution pixels."""
        out: list[Blob] = []
        lo_l, hi_l = self.config.area_limits
        lo_g, hi_g = self.config.area_tolerance
        # subsampled areas are coarse: widen the limits there
        lo, hi = (lo_l * 0.5, hi_l * 1.6) if f > 1 else (lo_l, hi_l)
        models = self.track.models
        m = models[which] if models is not None else None
        llo, lhi = self.config.learned_area_limits
        if f > 1:
            llo, lhi = llo * 0.5, lhi * 1.6
        if len(raw) > 200:  # a noisy mask: keep the biggest blobs only
            raw = sorted(raw, key=lambda b: b[4])[-200:]
        a_scale = f * f
        for x, y, bw, bh, area in raw:
            area_px = area * a_scale
            # small pixel i samples full-resolution pixel ~i*f: map box centres back
            u = (x + (bw - 1) * 0.5) * f + x0
            v = (y + (bh - 1) * 0.5) * f + y0
            exp = self._expected_area(u, v, which)
            if m is not None and m.area_ratio > 0:
                lr = (area_px / exp if exp else area_px) / m.area_ratio
                if not llo <= lr <= lhi:
                    continue
            if exp is None:
                if area_px >= 2 * a_scale:
                    out.append((x, y, bw, bh, area_px, u, v, 1.0))
                continue
            ratio = area_px / exp
            if lo <= ratio <= hi:
                out.append((x, y, bw, bh, area_px, u, v, _ramp_confidence(ratio, (lo_g, hi_g), (lo, hi))))
        return out

    def _choose_coarse(self, blobs: list[list[Blob]]) -> list[list[Point]]:
        """Candidate blobs (single colour) or front/rear pairs on the subsampled frame, best first."""
        cfg = self.config
        fronts = blobs[0]
        if not fronts:
            return []
        if not self._two:
            # plausible size first, then disc-like (a strip of shade is not a target), then largest
            ranked = sorted(fronts, key=lambda b: -(b[7] * 1e6 + round(_disc_likeness(b), 1) * 1e5 + b[4]))
            return [[(b[5], b[6])] for b in ranked]
        rears = blobs[1]
        tol = cfg.spacing_limit + 0.25  # subsampled positions are coarse
        st = cfg.spacing_tolerance
        scored = []
        for fb in fronts:
            for rb in rears:
                sp_exp = self._expected_spacing(0.5 * (fb[5] + rb[5]), 0.5 * (fb[6] + rb[6])) or self.track.spacing_px
                q = 0.25 * (fb[7] + rb[7])
                if sp_exp:
                    ratio = math.hypot(fb[5] - rb[5], fb[6] - rb[6]) / sp_exp
                    if abs(ratio - 1.0) > tol:
                        continue
                    q += 0.5 * _ramp_confidence(ratio, (1 - st, 1 + st), (1 - tol, 1 + tol))
                scored.append((q, [(fb[5], fb[6]), (rb[5], rb[6])]))
        scored.sort(key=lambda p: -p[0])
        return [p for _, p in scored]
