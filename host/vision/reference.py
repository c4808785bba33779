"""The common tutorial colour tracker, kept as the benchmark's reference.

This is the pipeline most OpenCV "ball tracking" tutorials teach (e.g. PyImageSearch's
``ball_tracking.py``): HSV of the full frame, ``inRange``, erode ×2 and dilate ×2, the
largest external contour, ``minEnclosingCircle`` for the radius and the contour's
moments for the centre. It is deliberately not optimised — it is what we measure against —
but it is a fair competitor: same HSV bounds, and the best of its two centre estimates
(contour moments, more accurate than the circle's centre).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from host.vision.marker import HsvBounds, RobotMarker
from host.vision.tracker import colour_mask


@dataclass(frozen=True)
class ReferenceBlob:
    uv_px: tuple[float, float]
    radius_px: float


def reference_find(hsv: np.ndarray, bounds: HsvBounds) -> ReferenceBlob | None:
    mask = colour_mask(hsv, bounds)
    mask = cv2.erode(mask, None, iterations=2)
    mask = cv2.dilate(mask, None, iterations=2)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    c = max(contours, key=cv2.contourArea)
    (_x, _y), radius = cv2.minEnclosingCircle(c)
    m = cv2.moments(c)
    if m["m00"] <= 0:
        return None
    return ReferenceBlob((m["m10"] / m["m00"], m["m01"] / m["m00"]), float(radius))


def reference_track(image: np.ndarray, marker: RobotMarker) -> list[ReferenceBlob | None]:
    """One blob per patch of the marker (front, rear), each the largest of its colour."""
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    return [reference_find(hsv, p.hsv) for p in marker.patches]
