"""HSV bounds of the marker patches (``host calibrate colour``).

Give the patch pixels either as regions of a saved frame (``--region X,Y,W,H`` per patch,
read off any image viewer) or by placing the robot at a known spot (``--at X,Y,THETA``)
so the camera model says where the patches are. The bounds are taken from robust
percentiles of the patch pixels, widened for the lighting across the table (V and S
lower bounds drop to half: a patch in the shade keeps its hue but loses brightness), and
then checked against the rest of the frame: how many background pixels and patch-sized
blobs would also pass. Do it with exposure and white balance locked (a live ``--camera``
source is locked by this tool), or the colours drift while you tune them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from calibration.intrinsics import CalibrationError
from host.vision.geometry import CameraModel
from host.vision.marker import HsvBounds, RobotMarker
from host.vision.tracker import colour_mask

HUE_MARGIN = 6  # OpenCV hue units (2 degrees each)


@dataclass(frozen=True)
class Region:
    x: int
    y: int
    w: int
    h: int

    @staticmethod
    def parse(text: str) -> "Region":
        try:
            x, y, w, h = (int(round(float(v))) for v in text.split(","))
        except ValueError:
            raise CalibrationError(f"region '{text}' is not X,Y,W,H in pixels (e.g. --region 310,220,14,14)") from None
        if w <= 0 or h <= 0:
            raise CalibrationError(f"region '{text}' has no area: W and H must be positive")
        return Region(x, y, w, h)

    def mask(self, shape: tuple[int, int]) -> np.ndarray:
        h, w = shape
        if self.x < 0 or self.y < 0 or self.x + self.w > w or self.y + self.h > h:
            raise CalibrationError(f"region {self.x},{self.y},{self.w},{self.h} does not fit in the {w}x{h} image")
        m = np.zeros(shape, np.uint8)
        m[self.y : self.y + self.h, self.x : self.x + self.w] = 255
        return m


@dataclass
class ColourResult:
    bounds: HsvBounds
    patch_pixels: int
    patch_inside: float  # fraction of the patch's pixels inside the bounds
    background_inside: float  # fraction of the other pixels inside the bounds
    background_blobs: int  # background blobs of at least half the patch's size

    def summary(self) -> dict:
        return {
            "hsv_low": list(self.bounds.low),
            "hsv_high": list(self.bounds.high),
            "patch_pixels": self.patch_pixels,
            "patch_inside": round(self.patch_inside, 4),
            "background_inside": round(self.background_inside, 6),
            "background_blobs": self.background_blobs,
        }


def patch_mask_at(model: CameraModel, robot: RobotMarker, which: int, x_m: float, y_m: float, theta_rad: float, shape: tuple[int, int]) -> np.ndarray:
    """Pixels of one patch (shrunk to 70 % of its radius: edges are mixed colours) with the marker at a known pose."""
    patch = robot.patches[which]
    cx = x_m + patch.offset_m * math.cos(theta_rad)
    cy = y_m + patch.offset_m * math.sin(theta_rad)
    ang = np.linspace(0, 2 * math.pi, 24, endpoint=False)
    r = 0.7 * patch.radius_m
    pts = np.column_stack([cx + r * np.cos(ang), cy + r * np.sin(ang), np.full(ang.size, robot.height_m)])
    uv = model.floor_to_pixel(pts)
    m = np.zeros(shape, np.uint8)
    cv2.fillPoly(m, [np.round(uv).astype(np.int32)], 255)
    if not m.any():
        raise CalibrationError(f"the {('front', 'rear')[which]} patch at ({x_m}, {y_m}) is outside the image: check --at")
    return m


def learn_bounds(image_bgr: np.ndarray, patch_mask: np.ndarray, exclude_mask: np.ndarray | None = None) -> ColourResult:
    """HSV bounds for the pixels under ``patch_mask``, and how well they separate."""
    hsv = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV)
    sel = patch_mask > 0
    if sel.sum() >= 10:
        # a rectangle drawn around a disc also holds grey background: keep the coloured pixels
        sat = hsv[..., 1][sel]
        sel &= hsv[..., 1] >= 0.5 * np.percentile(sat, 90)
    n = int(sel.sum())
    if n < 10:
        raise CalibrationError(f"only {n} patch pixels selected: give a larger region inside the patch")
    h = hsv[..., 0][sel].astype(int)
    s = hsv[..., 1][sel].astype(int)
    v = hsv[..., 2][sel].astype(int)
    if np.percentile(s, 50) < 60:
        raise CalibrationError(
            "the selected pixels are almost grey (median saturation < 60): select the coloured patch, "
            "or use more saturated patch colours"
        )
    # hue is circular: centre it on the circular mean so reds near 0/179 do not split
    ang = h * (2 * math.pi / 180)
    mean = math.atan2(np.sin(ang).mean(), np.cos(ang).mean())
    centre = int(round(mean * 180 / (2 * math.pi))) % 180
    offs = ((h - centre + 90) % 180) - 90
    lo_off = int(np.percentile(offs, 1)) - HUE_MARGIN
    hi_off = int(np.percentile(offs, 99)) + HUE_MARGIN
    h_lo, h_hi = (centre + lo_off) % 180, (centre + hi_off) % 180
    s_lo = int(max(40, 0.5 * np.percentile(s, 2)))
    v_lo = int(max(30, 0.5 * np.percentile(v, 2)))
    bounds = HsvBounds((h_lo, s_lo, v_lo), (h_hi, 255, 255))
    inside = colour_mask(hsv, bounds) > 0
    patch_inside = float(inside[sel].mean())
    # the patch's mixed-colour rim is neither patch nor background
    rim = cv2.dilate(sel.astype(np.uint8), np.ones((9, 9), np.uint8)) > 0
    bg = ~rim if exclude_mask is None else ~(rim | (exclude_mask > 0))
    background_inside = float(inside[bg].mean())
    bg_mask = (inside & bg).astype(np.uint8) * 255
    count, _, stats, _ = cv2.connectedComponentsWithStats(bg_mask, connectivity=8)
    blobs = int(np.sum(stats[1:, cv2.CC_STAT_AREA] >= max(4, n // 2)))
    return ColourResult(bounds, n, patch_inside, background_inside, blobs)
