"""Clutter clips that know their truth: a small target among same-colour look-alikes.

What went wrong on real footage (a ~10 px LED filmed from above, a white rim and a bowl
edge entering the same colour range as the light changed) made into a generator: one
small disc of the target colour moves over a textured table while

* same-colour distractors appear mid-clip: a rim (a thick arc), a bowl edge (a strip), a
  disc twice the target's size, and a disc of the target's size in a different shade that
  still falls inside the tracker's colour bounds;
* gain (auto-exposure) and white balance drift over the clip;
* the target is smeared by the exposure (motion blur) and noised, then JPEG-compressed;
* the target leaves the view and comes back elsewhere, later.

:func:`clutter_clip` yields ``(image, truth)`` per frame, ``truth`` = ``{"uv": (u, v) or
None, "visible": bool}`` (visible: the whole disc inside the image). The bounds that
take in the target and every look-alike through the drift are :data:`CLUTTER_BGR_BOUNDS`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator

import cv2
import numpy as np

# BGR bounds (low, high) that hold the target and all the look-alikes through the drift
CLUTTER_BGR_BOUNDS = ((0, 70, 150), (110, 210, 255))


@dataclass(frozen=True)
class ClutterClipConfig:
    width_px: int = 640
    height_px: int = 480
    frames: int = 300
    fps: float = 30.0
    target_radius_px: float = 5.0  # ~10 px across, like the LED of the real clip
    target_bgr: tuple[int, int, int] = (40, 140, 245)
    shade_bgr: tuple[int, int, int] = (95, 120, 215)  # same size, other shade, inside the bounds
    exposure_frames: float = 0.5  # motion blur: the exposure as a fraction of the frame time
    gain_drift: float = 0.15  # auto-exposure: gain 1 ± this over the clip
    white_balance_drift: float = 0.06  # per-channel gain ± this, out of phase
    noise_sigma_dn: float = 2.0
    jpeg_quality: int = 85
    leave_frames: tuple[int, int] = (165, 250)  # the target is out of view in between


def _target_uv(cfg: ClutterClipConfig, k: int) -> tuple[float, float]:
    """The target's path: a slow loop, off the right edge, back in from the top-left."""
    w, h = cfg.width_px, cfg.height_px
    t = k / cfg.fps
    leave, back = cfg.leave_frames
    if k < leave - 25:
        return 0.45 * w + 0.22 * w * math.sin(0.9 * t), 0.5 * h + 0.25 * h * math.sin(1.8 * t)
    if k < back:
        # drive out through the right edge at ~9 px per frame
        u0, v0 = _target_uv(cfg, leave - 26)
        return u0 + 9.0 * (k - leave + 26), v0
    # back in through the left edge, slowly
    s = k - back
    return -10.0 + 4.0 * s, 0.22 * h + 1.5 * s


def _distractors(cfg: ClutterClipConfig, k: int) -> list[tuple[str, tuple, tuple[int, int, int]]]:
    """Look-alikes present in frame ``k``: (shape, geometry, colour); they appear mid-clip."""
    w, h = cfg.width_px, cfg.height_px
    r = cfg.target_radius_px
    out = []
    if k >= 40:  # a white rim catching the light: a thick arc of the target's colour
        out.append(("arc", (int(0.82 * w), int(0.22 * h), 55, 200, 320, 3), cfg.target_bgr))
    if k >= 70:  # a disc twice the target's size
        out.append(("disc", (0.16 * w, 0.78 * h, 2.0 * r), cfg.target_bgr))
    if k >= 100:  # same size, another shade
        out.append(("disc", (0.30 * w, 0.30 * h, r), cfg.shade_bgr))
    if k >= 130:  # a bowl edge: a long strip
        out.append(("strip", (int(0.55 * w), int(0.88 * h), int(0.85 * w), int(0.90 * h)), cfg.target_bgr))
    return out


def _background(cfg: ClutterClipConfig, rng: np.random.Generator) -> np.ndarray:
    h, w = cfg.height_px, cfg.width_px
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    grain = 1.0 + 0.05 * np.sin(2 * math.pi * (yy / 23.0 + 0.2 * np.sin(xx / 90.0)))
    base = np.empty((h, w, 3), np.float32)
    for c, v in enumerate((110.0, 120.0, 125.0)):  # grey-brown table
        base[..., c] = v * grain * (0.85 + 0.15 * xx / w)
    return base + rng.normal(0.0, 1.0, base.shape).astype(np.float32)


def _paint_disc(img: np.ndarray, u: float, v: float, r: float, bgr: tuple[int, int, int], weight: float = 1.0) -> None:
    """Anti-aliased disc (coverage from the distance to the edge), added with ``weight``."""
    h, w = img.shape[:2]
    x0, x1 = max(0, int(u - r - 2)), min(w, int(u + r + 3))
    y0, y1 = max(0, int(v - r - 2)), min(h, int(v + r + 3))
    if x1 <= x0 or y1 <= y0:
        return
    yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float32)
    cov = np.clip(r + 0.5 - np.hypot(xx - u, yy - v), 0.0, 1.0)[..., None] * weight
    sub = img[y0:y1, x0:x1]
    sub *= 1.0 - cov
    sub += cov * np.asarray(bgr, np.float32)


def clutter_clip(cfg: ClutterClipConfig | None = None, seed: int = 0) -> Iterator[tuple[np.ndarray, dict]]:
    """Frames (8-bit BGR) and their truth; see the module docstring."""
    cfg = cfg or ClutterClipConfig()
    rng = np.random.default_rng(seed)
    bg = _background(cfg, rng)
    # one pool of sensor noise sliced at random offsets: fresh normals per frame cost more
    # than everything else in a frame
    n_px = bg.size
    pool = rng.normal(0.0, cfg.noise_sigma_dn, 2 * n_px).astype(np.float32)
    r = cfg.target_radius_px
    for k in range(cfg.frames):
        img = bg.copy()
        for shape, geo, bgr in _distractors(cfg, k):
            if shape == "disc":
                _paint_disc(img, *geo, bgr)
            elif shape == "arc":
                cx, cy, rad, a0, a1, thick = geo
                cv2.ellipse(img, (cx, cy), (rad, rad), 0, a0, a1, tuple(float(c) for c in bgr), thick, cv2.LINE_AA)
            else:
                cv2.rectangle(img, geo[:2], geo[2:], tuple(float(c) for c in bgr), -1, cv2.LINE_AA)
        u, v = _target_uv(cfg, k)
        # motion blur: the disc smeared over the exposure (sub-frame positions)
        n = 5
        for j in range(n):
            t = k + (j / (n - 1) - 0.5) * cfg.exposure_frames
            kk0 = int(math.floor(t))
            a = t - kk0
            p0, p1 = _target_uv(cfg, kk0), _target_uv(cfg, kk0 + 1)
            # weight 1/(j+1) over what is there: a running mean, each sub-position counts 1/n
            _paint_disc(img, p0[0] + a * (p1[0] - p0[0]), p0[1] + a * (p1[1] - p0[1]), r, cfg.target_bgr, 1.0 / (j + 1))
        # auto-exposure and white balance drift over the clip
        ph = 2 * math.pi * k / cfg.frames
        gain = 1.0 + cfg.gain_drift * math.sin(ph)
        wb = [1.0 + cfg.white_balance_drift * math.sin(ph + off) for off in (0.0, 2.1, 4.2)]
        img *= np.asarray([gain * g for g in wb], np.float32)
        start = int(rng.integers(0, n_px))
        img += pool[start : start + n_px].reshape(img.shape)
        out = np.clip(img + 0.5, 0, 255).astype(np.uint8)
        if cfg.jpeg_quality > 0:
            ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, cfg.jpeg_quality])
            out = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        visible = r <= u < cfg.width_px - r and r <= v < cfg.height_px - r
        yield out, {"uv": (u, v), "visible": bool(visible), "index": k}
