"""Pictures for the live view: the annotated camera frame, or a top-down map without a camera.

Both renderers are stateless after construction (the static parts — the projected reference
path, the map background — are computed once), so any server thread may call ``render`` at
the same time as another. They run only on server threads, never on the loop's.

Colours (BGR) match the page's legend: the marker as the tracker saw it in cyan, the
estimator's pose in yellow, the reference path and point in magenta.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, Sequence

import cv2
import numpy as np

from host.trajectory import Trajectory
from host.view.publisher import COL, LatestFrame, row_status

CYAN = (255, 230, 40)
YELLOW = (40, 215, 255)
MAGENTA = (235, 60, 235)
WHITE = (255, 255, 255)
GREEN = (90, 210, 90)
ORANGE = (40, 150, 255)
RED = (70, 70, 240)
FONT = cv2.FONT_HERSHEY_SIMPLEX
_SUB = 4  # sub-pixel bits for cv2 drawing: smooth anti-aliased lines at fractional positions
_ONE = 1 << _SUB


class Renderer(Protocol):
    has_camera: bool
    size_px: tuple[int, int]  # (width, height) of the pictures

    def render(self, latest: LatestFrame | None, row: Sequence[float] | None) -> np.ndarray:
        """A BGR uint8 picture of the newest state."""


def reference_path(trajectory: Trajectory, points: int = 361) -> np.ndarray:
    """One lap of the reference path (N×2, metres): every kind repeats after 2π / rate."""
    period = 2 * math.pi / trajectory.rate_rad_s
    return np.array([trajectory.sample(t).position_m for t in np.linspace(0.0, period, points)])


def encode_jpeg(image: np.ndarray, quality: int = 80) -> bytes:
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()


def _fixed(uv: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(uv, dtype=float) * _ONE).astype(np.int32)


def _pt(uv: Sequence[float]) -> tuple[int, int]:
    return int(round(uv[0] * _ONE)), int(round(uv[1] * _ONE))


def _finite(*values: float) -> bool:
    return all(v is not None and math.isfinite(v) for v in values)


def _row_get(row: Sequence[float], name: str) -> float:
    return float(row[COL[name]])


def _draw_hud(img: np.ndarray, row: Sequence[float] | None, note: str = "", note_colour=WHITE) -> None:
    """A translucent strip along the top: time, error, K̂, moving/held (readable on any background)."""
    h = 24
    strip = img[:h]
    strip[:] = (strip.astype(np.uint16) * 2 // 7).astype(np.uint8)  # darken to ~30 %
    x = 8

    def put(text: str, colour=WHITE) -> None:
        nonlocal x
        cv2.putText(img, text, (x, 17), FONT, 0.48, colour, 1, cv2.LINE_AA)
        x += cv2.getTextSize(text, FONT, 0.48, 1)[0][0] + 16

    if row is None:
        put("waiting for the first control step", ORANGE)
    else:
        st = row_status(row)
        put(f"t {st['t_s']:.2f} s")
        err = st["error_mm"]
        put(f"err {err:.1f} mm" if err is not None else "err --", YELLOW)
        k = [v for v in st["k_hat"][:2] if v is not None]
        # K̂: Hershey fonts have no combining hat, so draw one over the K
        cv2.line(img, (x + 2, 6), (x + 5, 3), WHITE, 1, cv2.LINE_AA)
        cv2.line(img, (x + 5, 3), (x + 8, 6), WHITE, 1, cv2.LINE_AA)
        put("K " + " ".join(f"{v:.3g}" for v in k) if k else "K --")
        put("MOVING" if st["moving"] else "HELD", GREEN if st["moving"] else ORANGE)
    if note:
        w = cv2.getTextSize(note, FONT, 0.48, 1)[0][0]
        cv2.putText(img, note, (img.shape[1] - w - 8, 17), FONT, 0.48, note_colour, 1, cv2.LINE_AA)


def _draw_reference_point(img: np.ndarray, uv: Sequence[float]) -> None:
    cv2.circle(img, _pt(uv), 6 * _ONE, WHITE, 1, cv2.LINE_AA, _SUB)
    cv2.circle(img, _pt(uv), 4 * _ONE, MAGENTA, -1, cv2.LINE_AA, _SUB)


def _draw_pose(img: np.ndarray, uv: Sequence[float], tip_uv: Sequence[float] | None, colour,
               radius: int = 7, thickness: int = 2) -> None:
    cv2.circle(img, _pt(uv), radius * _ONE, colour, thickness, cv2.LINE_AA, _SUB)
    if tip_uv is not None:
        cv2.line(img, _pt(uv), _pt(tip_uv), colour, thickness, cv2.LINE_AA, _SUB)


@dataclass(frozen=True)
class CameraAnnotatorConfig:
    marker_height_m: float  # the path and poses are drawn at the marker's height, where the camera sees it
    arrow_m: float = 0.12  # the marker's heading arrow, on the floor
    estimate_arrow_m: float = 0.07  # the estimate's heading tick (shorter: both are visible)
    inset_px: int = 150  # magnified corner view around the robot (0: none)
    inset_zoom: float = 3.0


class CameraAnnotator:
    """The camera frame with the marker, the estimate and the reference drawn on it."""

    has_camera = True

    def __init__(self, model, path_m: np.ndarray, config: CameraAnnotatorConfig) -> None:  # noqa: ANN001
        self.model = model  # host.vision.geometry.CameraModel: floor_to_pixel
        self.config = config
        self.size_px = (int(model.width_px), int(model.height_px))
        # projected once: the path never changes during a run
        self._path_px = _fixed(self._project(np.asarray(path_m, dtype=float)))

    def _project(self, xy_m: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
        pts = np.column_stack([xy, np.full(len(xy), self.config.marker_height_m)])
        return self.model.floor_to_pixel(pts)

    def _pose_px(self, x: float, y: float, theta: float, a: float) -> tuple[np.ndarray, np.ndarray | None]:
        if not math.isfinite(theta):
            return self._project(np.array([x, y]))[0], None
        uv = self._project(np.array([[x, y], [x + a * math.cos(theta), y + a * math.sin(theta)]]))
        return uv[0], uv[1]

    def render(self, latest: LatestFrame | None, row: Sequence[float] | None) -> np.ndarray:
        w, h = self.size_px
        if latest is None:
            img = np.full((h, w, 3), 40, np.uint8)
            cv2.putText(img, "waiting for the camera", (w // 2 - 110, h // 2), FONT, 0.7, WHITE, 1, cv2.LINE_AA)
            _draw_hud(img, row)
            return img
        img = latest.frame.image.copy()  # the loop's frame is shared: never draw on it
        cv2.polylines(img, [self._path_px], True, MAGENTA, 1, cv2.LINE_AA, _SUB)
        if row is not None:
            xr, yr = _row_get(row, "x_ref_m"), _row_get(row, "y_ref_m")
            xe, ye, te = _row_get(row, "x_est_m"), _row_get(row, "y_est_m"), _row_get(row, "theta_est_rad")
            ref_uv = self._project(np.array([xr, yr]))[0] if _finite(xr, yr) else None
            if _finite(xe, ye):
                est_uv, est_tip = self._pose_px(xe, ye, te, self.config.estimate_arrow_m)
                if ref_uv is not None:  # the error, drawn as the segment estimate → reference
                    cv2.line(img, _pt(est_uv), _pt(ref_uv), WHITE, 1, cv2.LINE_AA, _SUB)
                _draw_pose(img, est_uv, est_tip, YELLOW, radius=9, thickness=1)
            if ref_uv is not None:
                _draw_reference_point(img, ref_uv)
        m = latest.measurement
        note, colour = f"frame {latest.frame.index}", WHITE
        if m.pixel_uv is not None and m.pose is not None:
            uv = np.asarray(m.pixel_uv, dtype=float)
            cv2.drawMarker(img, (int(round(uv[0])), int(round(uv[1]))), CYAN, cv2.MARKER_CROSS, 14, 1, cv2.LINE_AA)
            if math.isfinite(m.pose.theta_rad):
                base, tip = self._pose_px(m.pose.x_m, m.pose.y_m, m.pose.theta_rad, self.config.arrow_m)
                if tip is not None:  # the heading's direction in the image, drawn from the marker centre
                    cv2.arrowedLine(img, _pt(uv), _pt(uv + (tip - base)), CYAN, 2, cv2.LINE_AA, _SUB, 0.25)
            self._inset(img, uv)
        else:
            note, colour = "marker lost", RED
        _draw_hud(img, row, note, colour)
        return img

    def _inset(self, img: np.ndarray, centre_uv: np.ndarray) -> None:
        """A magnified view around the robot, in the bottom corner away from it: the marker is
        only ~25 px wide in a 640 px frame, too small to judge the overlay."""
        n, zoom = self.config.inset_px, self.config.inset_zoom
        h, w = img.shape[:2]
        half = int(n / zoom / 2)
        if n <= 0 or 2 * half + 1 > min(w, h) or n + 16 > min(w, h) // 2:
            return
        cu = int(np.clip(round(centre_uv[0]), half, w - half - 1))
        cv = int(np.clip(round(centre_uv[1]), half, h - half - 1))
        crop = img[cv - half:cv + half + 1, cu - half:cu + half + 1]
        big = cv2.resize(crop, (n, n), interpolation=cv2.INTER_LINEAR)
        x0 = 8 if cu > w / 2 else w - n - 8
        y0 = h - n - 8
        img[y0:y0 + n, x0:x0 + n] = big
        cv2.rectangle(img, (x0 - 1, y0 - 1), (x0 + n, y0 + n), WHITE, 1)
        cv2.putText(img, f"x{zoom:g}", (x0 + 4, y0 + 14), FONT, 0.4, WHITE, 1, cv2.LINE_AA)


@dataclass(frozen=True)
class TopDownConfig:
    size_px: tuple[int, int] = (640, 480)
    arena_m: tuple[float, float] | None = None  # table width, height (centred on the origin)
    margin_m: float = 0.0  # where the loop stops the robot, drawn dashed
    robot_length_m: float = 0.16


class TopDownRenderer:
    """A map seen from above (x right, y up) for runs without a camera: arena, path, robot."""

    has_camera = False

    def __init__(self, path_m: np.ndarray, config: TopDownConfig | None = None) -> None:
        self.config = cfg = config or TopDownConfig()
        self.size_px = cfg.size_px
        path = np.asarray(path_m, dtype=float).reshape(-1, 2)
        lo, hi = path.min(axis=0), path.max(axis=0)
        if cfg.arena_m is not None:
            half = np.asarray(cfg.arena_m, dtype=float) / 2
            lo, hi = np.minimum(lo, -half), np.maximum(hi, half)
        span = np.maximum(hi - lo, 1e-3)
        lo, hi = lo - 0.08 * span, hi + 0.08 * span  # room for the robot near the edge
        w, h = cfg.size_px
        top = 28  # below the HUD strip
        self._scale = min(w / (hi[0] - lo[0]), (h - top) / (hi[1] - lo[1]))  # px per metre
        self._centre_m = (lo + hi) / 2
        self._centre_px = np.array([w / 2, top + (h - top) / 2])
        self._background = self._draw_background(path)

    def to_px(self, xy_m: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy_m, dtype=float).reshape(-1, 2) - self._centre_m
        return self._centre_px + np.column_stack([xy[:, 0], -xy[:, 1]]) * self._scale  # image v grows downwards

    def _draw_background(self, path: np.ndarray) -> np.ndarray:
        cfg = self.config
        w, h = cfg.size_px
        img = np.full((h, w, 3), (38, 34, 32), np.uint8)
        if cfg.arena_m is not None:
            aw, ah = cfg.arena_m
            corners = self.to_px(np.array([[-aw / 2, -ah / 2], [aw / 2, ah / 2]]))
            p0, p1 = corners.min(axis=0), corners.max(axis=0)
            cv2.rectangle(img, _pt(p0), _pt(p1), (70, 92, 112), -1, cv2.LINE_AA, _SUB)
            cv2.rectangle(img, _pt(p0), _pt(p1), (150, 170, 185), 1, cv2.LINE_AA, _SUB)
        # a grid at a round step: 0.1 m on a table, 0.5 m or 1 m on the paper's 4 m circle
        extent = max(w, h) / self._scale
        step = next(s for s in (0.1, 0.2, 0.5, 1.0, 2.0, 5.0) if extent / s <= 24)
        lo = self._centre_m - np.array([w, h]) / 2 / self._scale
        hi = self._centre_m + np.array([w, h]) / 2 / self._scale
        grid = img.copy()
        for x in np.arange(math.floor(lo[0] / step) * step, hi[0], step):
            u = self.to_px(np.array([x, 0.0]))[0][0]
            cv2.line(grid, (int(u), 0), (int(u), h), (90, 90, 90) if abs(x) > 1e-9 else (130, 130, 130), 1)
        for y in np.arange(math.floor(lo[1] / step) * step, hi[1], step):
            v = self.to_px(np.array([0.0, y]))[0][1]
            cv2.line(grid, (0, int(v)), (w, int(v)), (90, 90, 90) if abs(y) > 1e-9 else (130, 130, 130), 1)
        img = cv2.addWeighted(grid, 0.35, img, 0.65, 0)
        if cfg.arena_m is not None and cfg.margin_m > 0:
            aw, ah = cfg.arena_m[0] / 2 - cfg.margin_m, cfg.arena_m[1] / 2 - cfg.margin_m
            ring = np.array([[-aw, -ah], [aw, -ah], [aw, ah], [-aw, ah], [-aw, -ah]])
            px = self.to_px(ring)
            for a, b in zip(px[:-1], px[1:]):  # dashed: the stop margin is a limit, not a wall
                n = max(1, int(np.linalg.norm(b - a) / 8))
                for i in range(0, n, 2):
                    cv2.line(img, _pt(a + (b - a) * i / n), _pt(a + (b - a) * min(i + 1, n) / n), ORANGE, 1,
                             cv2.LINE_AA, _SUB)
        cv2.polylines(img, [_fixed(self.to_px(path))], True, MAGENTA, 1, cv2.LINE_AA, _SUB)
        label = f"top-down view (no camera), grid {step:g} m"
        cv2.putText(img, label, (8, h - 10), FONT, 0.45, (170, 170, 170), 1, cv2.LINE_AA)
        return img

    def _robot(self, img: np.ndarray, x: float, y: float, theta: float, colour, thickness: int) -> None:
        length = max(self.config.robot_length_m * self._scale, 22.0) / self._scale  # visible on a 4 m map too
        th = theta if math.isfinite(theta) else 0.0
        c, s = math.cos(th), math.sin(th)
        body = np.array([[0.6, 0.0], [-0.4, 0.35], [-0.4, -0.35]]) * length  # a triangle pointing ahead
        pts = np.array([[x + c * bx - s * by, y + s * bx + c * by] for bx, by in body])
        cv2.polylines(img, [_fixed(self.to_px(pts))], True, colour, thickness, cv2.LINE_AA, _SUB)

    def render(self, latest: LatestFrame | None, row: Sequence[float] | None) -> np.ndarray:
        img = self._background.copy()
        if row is not None:
            xt, yt, tt = _row_get(row, "x_true_m"), _row_get(row, "y_true_m"), _row_get(row, "theta_true_rad")
            xe, ye, te = _row_get(row, "x_est_m"), _row_get(row, "y_est_m"), _row_get(row, "theta_est_rad")
            xr, yr = _row_get(row, "x_ref_m"), _row_get(row, "y_ref_m")
            if _finite(xt, yt) and not (xt == xe and yt == ye):
                self._robot(img, xt, yt, tt, (150, 150, 150), 1)  # the truth, when it differs
            if _finite(xe, ye):
                self._robot(img, xe, ye, te, YELLOW, 2)
                if _finite(xr, yr):
                    a, b = self.to_px(np.array([[xe, ye], [xr, yr]]))
                    cv2.line(img, _pt(a), _pt(b), WHITE, 1, cv2.LINE_AA, _SUB)
            if _finite(xr, yr):
                _draw_reference_point(img, self.to_px(np.array([xr, yr]))[0])
        _draw_hud(img, row, "state feedback")
        return img
