"""The tracker's compiled pixel work (host/native/window.c), or None when it is not built.

:func:`load_window` returns a :class:`NativeWindow` per tracker (its own buffers), or None:
``HOST_NATIVE=0`` (every compiled helper off) or ``HOST_NATIVE_VISION=0`` (this one only), or
the extension not built (``make setup`` builds it; one warning per process). The tracker then
makes the same measurements with OpenCV calls from Python (the reference path):
tests/vision/test_vision_native.py holds the two to the same results.
"""

from __future__ import annotations

import functools
import logging
import os
from typing import Any

import cv2
import numpy as np

from host.native import DISABLE_ENV, load_compiled
from host.vision.marker import HsvBounds

VISION_DISABLE_ENV = "HOST_NATIVE_VISION"  # HOST_NATIVE_VISION=0: the tracker's OpenCV path only

# window_patch_t.status and track_ctx_t.result (window.h)
WIN_ERROR, WIN_EMPTY, WIN_MEASURED, WIN_GENERAL, WIN_NO_CONTRAST, WIN_NO_WEIGHT = -1, 0, 1, 2, 3, 4
RES_NONE, RES_TWO, RES_FRONT, RES_REAR, RES_PYTHON = 0, 1, 2, 3, 4
MAX_BLOBS = 256  # more blobs in a mask than this: OpenCV separates them

log = logging.getLogger(__name__)


class NativeWindow:
    """One tracker's buffers for the compiled window measurement and acquisition masks."""

    def __init__(self, mod: Any, bounds: list[HsvBounds]) -> None:
        self.ffi, self.lib = mod.ffi, mod.lib
        self.n = len(bounds)
        self.patches = self.ffi.new("window_patch_t[]", self.n)
        self.colours = self.ffi.new("colour_box_t[]", self.n)
        for i, b in enumerate(bounds):
            c = self.colours[i]
            c.lo, c.hi = list(b.low), list(b.high)
            c.hsv, c.wraps = int(b.space == "hsv"), int(b.wraps)
            self.lib.colour_prepare(self.ffi.addressof(c))
            self.patches[i].colour = i
        # which 8x8x8 cells of BGR space are inside which box, filled in as colours are seen
        self.lut = self.ffi.new("uint8_t[]", 32768)
        self.ctx = ctx = self.ffi.new("track_ctx_t *")
        ctx.colours, ctx.ncolours, ctx.lut, ctx.patches = self.colours, self.n, self.lut, self.patches
        self.window = ctx.window  # x0, y0, x1, y1 of the last window
        self._grid: Any = None  # keeps ctx.grid's memory
        self.mask_cap = 0
        self.masks = np.zeros(0, np.uint8)
        self._masks_c: Any = None
        self._ensure(64 * 64)
        self.small: np.ndarray | None = None  # acquisition masks (n, h, w)
        self._small_c: Any = None
        self._blobs_out = self.ffi.new("int32_t[]", 5 * MAX_BLOBS)

    def _ensure(self, cap: int) -> None:
        """Mask buffers of at least ``cap`` bytes per patch."""
        if cap > self.mask_cap:
            self.mask_cap = max(cap, 2 * self.mask_cap)
            self.masks = np.zeros(self.n * self.mask_cap, np.uint8)
            self._masks_c = self.ffi.from_buffer("uint8_t[]", self.masks)
            self.ctx.masks, self.ctx.mask_cap = self._masks_c, self.mask_cap

    def frame(self, image: np.ndarray, ox: int, oy: int) -> tuple[Any, Any] | None:
        """(buffer, pointer to pixel (ox, oy)) of a C-contiguous BGR frame, or None (another layout).

        The pointer is valid while the buffer object is referenced."""
        try:
            buf = self.ffi.from_buffer("uint8_t[]", image)
        except (ValueError, BufferError, TypeError):  # "ndarray is not C-contiguous"
            return None
        return buf, (buf + (oy * image.strides[0] + 3 * ox) if ox or oy else buf)

    def set_grid(self, rows: list[list[float | None]] | None, step_px: float) -> None:
        """The scale map (metres per pixel, None: unknown) the window sizes come from."""
        if rows is None:
            self._grid, self.ctx.grid = None, self.ffi.NULL
            return
        flat = [(v if v is not None else 0.0) for row in rows for v in row]
        self._grid = self.ffi.new("double[]", flat)
        self.ctx.grid, self.ctx.grid_rows, self.ctx.grid_cols = self._grid, len(rows), len(rows[0])
        self.ctx.grid_step_px = step_px

    def track(self, ptr: Any, width: int, height: int, stride: int, count: int, margin_px: float) -> int:
        """The tracking window of ``patches[:count]`` (predictions etc. filled in by the caller) in
        the frame at ``ptr``: window_track()'s return value; the window is in :attr:`window`.
        The caller keeps the mask buffers big enough (:meth:`_ensure`)."""
        return self.lib.window_track(ptr, width, height, stride, self.ctx, count, margin_px)

    def mask(self, i: int, w: int, h: int) -> np.ndarray:
        """Patch ``i``'s mask from the last :meth:`track` (a view: valid until the next call)."""
        return self.masks[i * self.mask_cap : i * self.mask_cap + w * h].reshape(h, w)

    def subsample_masks(self, ptr: Any, stride: int, sw: int, sh: int, dw: int, dh: int) -> np.ndarray | None:
        """Nearest-neighbour subsample of the sw x sh region at ``ptr`` to dw x dh, one colour mask
        per bound (as cv2.resize + cvtColor + inRange), or None when the C side declines."""
        if self.small is None or self.small.shape != (self.n, dh, dw):
            self.small = np.zeros((self.n, dh, dw), np.uint8)
            self._small_c = self.ffi.from_buffer("uint8_t[]", self.small)
        if self.lib.subsample_masks(ptr, stride, 0, 0, sw, sh, dw, dh, self.colours, self.n, self.lut,
                                    self._small_c) < 0:
            return None
        return self.small

    def blobs(self, i: int) -> list[tuple[int, int, int, int, int]] | None:
        """The blobs of acquisition mask ``i`` as tracker._blobs gives them, or None (OpenCV must
        decide: a blob maybe in another's hole, or too many)."""
        _, dh, dw = self.small.shape
        out = self._blobs_out
        k = self.lib.mask_blobs(self._small_c + i * dw * dh, dw, dh, out, MAX_BLOBS)
        if k < 0:
            return None
        flat = self.ffi.unpack(out, 5 * k)
        return [tuple(flat[j : j + 5]) for j in range(0, 5 * k, 5)]


def transform(mod: Any, bgr: np.ndarray, k: np.ndarray, fused: bool) -> np.ndarray:
    """window.c's cv2.transform (1x4 float matrix ``k``, BGR uint8 pixels → uint8), fused or plain."""
    px = np.ascontiguousarray(bgr, np.uint8).reshape(-1, 3)
    out = np.empty(len(px), np.uint8)
    ffi = mod.ffi
    mod.lib.window_transform(ffi.from_buffer("uint8_t[]", px), len(px),
                             ffi.new("float[4]", [float(v) for v in np.asarray(k, np.float32).ravel()]), int(fused),
                             ffi.from_buffer("uint8_t[]", out))
    return out


# (soft-centroid-like 1x4 matrix, BGR pixel) pairs whose 8-bit weight the plain and the fused
# rounding give differently (one pixel in ~10^6 is such a tie; found with window_transform by
# random search over 2.4 x 10^7 pixels; tests/vision/test_vision_native.py checks they still part)
TRANSFORM_TIES = (
    ((1.2123743295669556, -1.5707776546478271, 2.0506491661071777, -7.214479923248291), (137, 255, 181)),
    ((1.2123743295669556, -1.5707776546478271, 2.0506491661071777, -7.214479923248291), (4, 30, 59)),
    ((2.3441689014434814, -0.7580525279045105, -2.6615822315216064, -271.2728576660156), (148, 6, 10)),
    ((2.3441689014434814, -0.7580525279045105, -2.6615822315216064, -271.2728576660156), (193, 34, 24)),
    ((2.0872511863708496, -0.09842544794082642, -1.691849946975708, 262.979736328125), (85, 78, 194)),
    ((2.0872511863708496, -0.09842544794082642, -1.691849946975708, 262.979736328125), (18, 213, 149)),
    ((-2.3284499645233154, 2.172477960586548, -0.8360105156898499, 4.743795871734619), (147, 251, 157)),
    ((-2.3284499645233154, 2.172477960586548, -0.8360105156898499, 4.743795871734619), (56, 163, 49)),
    ((2.5600669384002686, 1.785521388053894, -0.02759951911866665, -428.4989318847656), (246, 15, 129)),
    ((2.5600669384002686, 1.785521388053894, -0.02759951911866665, -428.4989318847656), (127, 107, 79)),
    ((0.8802168965339661, 1.2869306802749634, 1.894188642501831, -561.8598022460938), (42, 115, 242)),
    ((0.8802168965339661, 1.2869306802749634, 1.894188642501831, -561.8598022460938), (158, 229, 193)),
)


@functools.lru_cache(maxsize=None)
def opencv_transform_fused(mod: Any) -> bool | None:
    """Whether this process's cv2.transform rounds with fused multiply-adds (OpenCV's AVX2 build
    on a CPU that has them: True) or plainly (False); None if it does neither (the window then
    stays off and the tracker measures with OpenCV calls). Asked once per process, of the ties."""
    fits = {True: True, False: True}
    for k, bgr in TRANSFORM_TIES:
        kernel, pixel = np.array([k], np.float32), np.array([[bgr]], np.uint8)
        want = cv2.transform(pixel, kernel).ravel()
        for fused in fits:
            fits[fused] = fits[fused] and np.array_equal(transform(mod, pixel, kernel, fused), want)
    if fits[True] != fits[False]:
        return fits[True]
    log.warning("OpenCV's cv2.transform rounds neither as window.c's plain nor as its fused form: "
                "the tracker measures with OpenCV calls")
    return None


def load_window(bounds: list[HsvBounds]) -> NativeWindow | None:
    """A :class:`NativeWindow` for these colour bounds, or None (see the module docstring)."""
    if os.environ.get(VISION_DISABLE_ENV, "1") == "0":
        return None
    mod = load_compiled("host.native._host_native", DISABLE_ENV, "the tracker measures with OpenCV calls")
    if mod is None or not hasattr(mod.lib, "window_track") or not 1 <= len(bounds) <= 4:
        return None
    fused = opencv_transform_fused(mod)
    if fused is None:
        return None
    window = NativeWindow(mod, bounds)
    window.ctx.transform_fma = int(fused)
    return window
