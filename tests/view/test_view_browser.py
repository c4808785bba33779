"""The live view in headless Chromium: the page shows the camera, the traces and the numbers.

Drives Chromium over the DevTools protocol (view_cdp.py): the page's MJPEG <img> never
finishes loading, so ``chromium --screenshot`` would either wait for ever or shoot too early.
The screenshot is kept at tests/output/live_view.png for a human to look at.
"""

from __future__ import annotations

import os
import re

import cv2
import numpy as np
import pytest
from view_cdp import CHROMIUM, Chromium
from view_helpers import OUTPUT

# CI (.ci/run) sets REQUIRE_CHROMIUM=1: there a missing browser is a failure, not a skip
if CHROMIUM is None and os.environ.get("REQUIRE_CHROMIUM") == "1":
    raise RuntimeError("chromium is required (REQUIRE_CHROMIUM=1) but not installed: tools/install-system-deps.sh")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium; "
                                "tools/install-system-deps.sh does it)")

READY = """(() => {
  const img = document.getElementById('cam');  // null until the page replaced about:blank
  return img && img.naturalWidth > 0 && +(document.body.dataset.samples || 0) >= 100
         && /^[0-9]/.test(document.getElementById('err').textContent)
         ? {w: img.naturalWidth, h: img.naturalHeight, samples: +document.body.dataset.samples,
            err: document.getElementById('err').textContent, conn: document.getElementById('conn').textContent}
         : null;
})()"""

RECTS = """(() => Object.fromEntries(['cam', 'chart-err', 'chart-duty'].map(id => {
  const r = document.getElementById(id).getBoundingClientRect();
  return [id, [r.left, r.top, r.width, r.height].map(v => Math.round(v * devicePixelRatio))];
})))()"""


def _crop(img: np.ndarray, rect: list[int]) -> np.ndarray:
    x, y, w, h = rect
    assert w > 50 and h > 50, f"element too small: {rect}"
    return img[y:y + h, x:x + w]


def _near(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 40) -> int:
    bgr = np.array(rgb[::-1], dtype=int)
    return int(np.count_nonzero(np.abs(img.astype(int) - bgr).max(axis=2) <= tol))


def test_page_shows_camera_traces_and_error(vision_view):
    browser = Chromium(width=1280, height=960)
    try:
        browser.navigate(vision_view.url)
        ready = browser.wait_for(READY, timeout_s=90)
        rects = browser.evaluate(RECTS)
        png = browser.screenshot_png()
    finally:
        browser.close()
    OUTPUT.mkdir(parents=True, exist_ok=True)
    shot = OUTPUT / "live_view.png"
    shot.write_bytes(png)
    print(f"\nlive view screenshot: {shot}")
    assert ready, "the page never showed a frame, 100 trace samples and an error number"
    assert (ready["w"], ready["h"]) == (640, 480)
    assert re.fullmatch(r"\d+\.\d", ready["err"]), ready["err"]  # the position error, in mm
    assert ready["conn"] == "live"

    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    cam = _crop(img, rects["cam"])
    assert cam.std() > 15, "the camera area is blank"
    hsv = cv2.cvtColor(cam, cv2.COLOR_BGR2HSV)
    # the marker's own colours (host/data/markers/bench_robot.yaml): green front, blue rear
    assert np.count_nonzero(cv2.inRange(hsv, (45, 100, 50), (75, 255, 255))) > 30, "no green of the marker"
    assert np.count_nonzero(cv2.inRange(hsv, (98, 120, 50), (120, 255, 255))) > 30, "no blue of the marker"
    # and the overlay on top: the magenta reference path
    assert np.count_nonzero(cv2.inRange(hsv, (140, 120, 120), (165, 255, 255))) > 200, "no reference path drawn"

    err_chart = _crop(img, rects["chart-err"])
    assert _near(err_chart, (255, 215, 40)) > 60, "the error trace has no line"
    duty_chart = _crop(img, rects["chart-duty"])
    assert _near(duty_chart, (77, 163, 255)) > 60, "no right-wheel duty line"
    assert _near(duty_chart, (255, 122, 89)) > 60, "no left-wheel duty line"
