"""The calibration page: a live camera in the browser for ``host calibrate ... --view PORT``.

One small HTTP server (loopback by default, the live view's conventions) serves:

    /            the page (inline JS): the camera picture, click a patch or drag a box
    /frame.jpg   the newest camera frame, annotated by the tool (masks, corners, coverage)
    /state.json  the tool's numbers (bounds so far, reprojection, RMS, coverage)
    POST /sample {"patch": "front"|"rear", "x":, "y":, "w":, "h":}   colour: learn that patch
    POST /save   colour: write the marker file        POST /quit   end the tool

The tools (:class:`ColourPicker`, :class:`FloorPreview`, :class:`IntrinsicsPreview`) own
the content; the server only moves frames and JSON. A camera thread keeps the newest frame
(a recording is looped on its last frame), and the picture is drawn on request, so an idle
page costs nothing.
"""

from __future__ import annotations

import json
import logging
import threading
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler
from pathlib import Path
from typing import Any, Callable
from urllib.parse import urlsplit

import cv2
import numpy as np

from calibration.colour import ColourResult, Region, learn_bounds
from calibration.intrinsics import CalibrationError
from host.interfaces import EndOfStream
from host.view.render import encode_jpeg
from host.view.server import _QuietServer
from host.vision.marker import MarkerSet, RobotMarker, replace_bounds
from host.vision.tracker import colour_mask

log = logging.getLogger(__name__)

MAX_BODY_BYTES = 4096  # a sample request is a few dozen bytes
CLICK_BOX_PX = 7  # a click samples this box around the pixel (inside a disc of >= 4 px radius)

PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>host calibrate: %(title)s</title>
<style>
 body { font: 14px sans-serif; margin: 12px; background: #202124; color: #e8eaed; }
 #wrap { position: relative; display: inline-block; cursor: crosshair; }
 #cam { display: block; }
 #box { position: absolute; border: 2px dashed #fbbc04; display: none; pointer-events: none; }
 button, label { margin-right: 10px; } pre { background: #303134; padding: 8px; }
</style></head>
<body>
<h3>%(title)s</h3>
<div id="controls">%(controls)s</div>
<div id="wrap"><img id="cam" src="/frame.jpg" alt="camera"><div id="box"></div></div>
<p id="msg">%(help)s</p>
<pre id="state"></pre>
<script>
const cam = document.getElementById('cam'), box = document.getElementById('box');
const msg = document.getElementById('msg'), st = document.getElementById('state');
let n = 0, down = null;
function refresh() {  // the next picture once this one has loaded: never more than one in flight
  const next = new Image();
  next.onload = () => { cam.src = next.src; setTimeout(refresh, 100); };
  next.onerror = () => setTimeout(refresh, 500);
  next.src = '/frame.jpg?n=' + (++n);
}
async function poll() {
  try { const s = await (await fetch('/state.json')).json(); st.textContent = JSON.stringify(s, null, 1);
        document.body.dataset.state = JSON.stringify(s); } catch (e) {}
  setTimeout(poll, 300);
}
function pix(ev) { const r = cam.getBoundingClientRect();
  return [(ev.clientX - r.left) * cam.naturalWidth / r.width, (ev.clientY - r.top) * cam.naturalHeight / r.height]; }
async function post(path, body) {
  const r = await fetch(path, {method: 'POST', headers: {'Content-Type': 'application/json'}, body: JSON.stringify(body || {})});
  let j; try { j = await r.json(); } catch (e) { j = {ok: false, message: 'HTTP ' + r.status}; }
  msg.textContent = j.message || ''; document.body.dataset.last = JSON.stringify(j); return j;
}
function patch() { const c = document.querySelector('input[name=patch]:checked'); return c ? c.value : null; }
document.getElementById('wrap').addEventListener('mousedown', ev => { down = pix(ev); ev.preventDefault(); });
window.addEventListener('mousemove', ev => { if (!down) return; const p = pix(ev), r = cam.getBoundingClientRect();
  const k = r.width / cam.naturalWidth; box.style.display = 'block';
  box.style.left = Math.min(p[0], down[0]) * k + 'px'; box.style.top = Math.min(p[1], down[1]) * k + 'px';
  box.style.width = Math.abs(p[0] - down[0]) * k + 'px'; box.style.height = Math.abs(p[1] - down[1]) * k + 'px'; });
window.addEventListener('mouseup', async ev => {
  if (!down) return; const p = pix(ev), a = down; down = null; box.style.display = 'none';
  if (!patch()) return;
  let x = Math.min(a[0], p[0]), y = Math.min(a[1], p[1]), w = Math.abs(p[0] - a[0]), h = Math.abs(p[1] - a[1]);
  if (w < 3 && h < 3) { x = p[0]; y = p[1]; w = 0; h = 0; }  // a click, not a box
  await post('/sample', {patch: patch(), x: x, y: y, w: w, h: h});
});
for (const b of document.querySelectorAll('button[data-post]'))
  b.addEventListener('click', () => post(b.dataset.post));
refresh(); poll(); document.body.dataset.ready = '1';
</script></body></html>
"""


class CalibrationTool:
    """What a page shows: an annotated frame, numbers, and actions (POST paths)."""

    title = "calibration"
    controls = ""
    help = ""

    def annotate(self, image: np.ndarray) -> np.ndarray:
        return image

    def state(self) -> dict[str, Any]:
        return {}

    def action(self, path: str, body: dict[str, Any], image: np.ndarray | None) -> dict[str, Any]:
        raise CalibrationError(f"unknown action {path}")


# ------------------------------------------------------------------------- colour
@dataclass
class ColourPicker(CalibrationTool):
    """Click (or drag a box over) each patch; the bounds are learned from the live frame
    and shown as a mask over it; ``Save`` writes the marker file."""

    markers: MarkerSet
    robot: RobotMarker
    output: Path
    save: Callable[[MarkerSet, Path], None] = field(default=lambda m, p: m.save(p))
    results: dict[str, ColourResult] = field(default_factory=dict)
    saved: str | None = None

    title = "marker colours"
    help = ("Choose a patch, then click on it in the picture (or drag a box inside it); "
            "the mask of the learned bounds is drawn over the image. Save writes the marker file.")

    def __post_init__(self) -> None:
        names = ["front"] + (["rear"] if self.robot.rear is not None else [])
        radios = "".join(
            f'<label><input type="radio" name="patch" value="{n}" id="patch-{n}"{" checked" if i == 0 else ""}> {n}</label>'
            for i, n in enumerate(names))
        self.controls = radios + '<button id="save" data-post="/save">Save</button><button id="quit" data-post="/quit">Quit</button>'
        self._names = names

    def sample(self, image: np.ndarray, name: str, x: float, y: float, w: float, h: float) -> ColourResult:
        if name not in self._names:
            raise CalibrationError(f"patch '{name}' is not one of {', '.join(self._names)}")
        ih, iw = image.shape[:2]
        if w < 3 or h < 3:  # a click: a small box around the pixel
            half = CLICK_BOX_PX // 2
            x, y, w, h = x - half, y - half, CLICK_BOX_PX, CLICK_BOX_PX
        x0, y0 = max(0, int(round(x))), max(0, int(round(y)))
        x1, y1 = min(iw, int(round(x + w))), min(ih, int(round(y + h)))
        if x1 - x0 < 1 or y1 - y0 < 1:
            raise CalibrationError(f"the box {x:.0f},{y:.0f},{w:.0f},{h:.0f} is outside the {iw}x{ih} image")
        mask = Region(x0, y0, x1 - x0, y1 - y0).mask((ih, iw))
        res = learn_bounds(image, mask)
        self.results[name] = res
        return res

    def annotate(self, image: np.ndarray) -> np.ndarray:
        if not self.results:
            return image
        out = image.copy()
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
        # the mask of each patch's bounds in a strong colour over the picture (magenta / yellow)
        for name, tint in (("front", (255, 0, 255)), ("rear", (0, 255, 255))):
            res = self.results.get(name)
            if res is None:
                continue
            m = colour_mask(hsv, res.bounds) > 0
            out[m] = (0.35 * out[m] + 0.65 * np.array(tint)).astype(np.uint8)
        return out

    def state(self) -> dict[str, Any]:
        return {"tool": "colour", "robot": self.robot.name, "patches": self._names,
                "bounds": {k: v.summary() for k, v in self.results.items()}, "saved": self.saved,
                "output": str(self.output)}

    def action(self, path: str, body: dict[str, Any], image: np.ndarray | None) -> dict[str, Any]:
        if path == "/sample":
            if image is None:
                raise CalibrationError("no camera frame yet: wait for the picture")
            try:
                name = str(body["patch"])
                x, y, w, h = (float(body[k]) for k in ("x", "y", "w", "h"))
            except (KeyError, TypeError, ValueError):
                raise CalibrationError('a sample needs {"patch", "x", "y", "w", "h"}') from None
            res = self.sample(image, name, x, y, w, h)
            s = res.summary()
            return {"ok": True, "patch": name, **s,
                    "message": f"{name}: HSV {s['hsv_low']}..{s['hsv_high']}, {res.patch_inside:.0%} of the sample inside, "
                               f"{res.background_inside:.2%} of the rest of the frame"}
        if path == "/save":
            missing = [n for n in self._names if n not in self.results]
            if missing:
                raise CalibrationError(f"sample {' and '.join(missing)} first (choose it, then click on it)")
            front = self.results["front"].bounds
            rear = self.results["rear"].bounds if "rear" in self.results else None
            robot = replace_bounds(self.robot, front, rear)
            self.save(self.markers.with_robot(robot), self.output)
            self.saved = str(self.output)
            return {"ok": True, "wrote": self.saved, "message": f"wrote {self.saved}"}
        raise CalibrationError(f"unknown action {path}")


# -------------------------------------------------------------------------- floor
@dataclass
class FloorPreview(CalibrationTool):
    """The board's detected corners and, once found, the floor fit's reprojection."""

    fit: Callable[[np.ndarray], Any]  # image -> FloorResult (raises CalibrationError without a board)
    last: dict[str, Any] = field(default_factory=dict)

    title = "floor pose preview"
    help = "Lay the board flat on the table. Green: detected corners; red crosses: the floor fit reprojected."
    controls = '<button id="quit" data-post="/quit">Done</button>'

    def annotate(self, image: np.ndarray) -> np.ndarray:
        out = image.copy()
        try:
            res = self.fit(image)
        except CalibrationError as exc:
            self.last = {"tool": "floor", "board_found": False, "problem": str(exc)}
            return out
        for (u, v) in np.asarray(res.corners_px).reshape(-1, 2):
            cv2.circle(out, (int(round(u)), int(round(v))), 3, (0, 255, 0), 1, cv2.LINE_AA)
        for (u, v) in np.asarray(res.reprojected_px).reshape(-1, 2):
            cv2.drawMarker(out, (int(round(u)), int(round(v))), (0, 0, 255), cv2.MARKER_CROSS, 6, 1)
        self.last = {"tool": "floor", "board_found": True, **res.summary()}
        return out

    def state(self) -> dict[str, Any]:
        return dict(self.last) or {"tool": "floor", "board_found": None}

    def action(self, path: str, body: dict[str, Any], image: np.ndarray | None) -> dict[str, Any]:
        raise CalibrationError(f"unknown action {path}")


# --------------------------------------------------------------------- intrinsics
@dataclass
class IntrinsicsPreview(CalibrationTool):
    """Views collected so far: where their corners fall (coverage) and the RMS so far."""

    shape: tuple[int, int] | None = None
    corners: list[np.ndarray] = field(default_factory=list)  # per accepted view, N x 2 px
    rms_px: float | None = None
    views_wanted: int = 0
    done: bool = False  # all views collected: the page waits for Done

    title = "camera intrinsics: views so far"
    help = "Move the board through the picture: the shaded cells are covered by the views so far."
    controls = '<button id="quit" data-post="/quit">Done</button>'


    def add_view(self, corners_px: np.ndarray, rms_px: float | None, shape: tuple[int, int]) -> None:
        self.corners.append(np.asarray(corners_px, float).reshape(-1, 2))
        self.rms_px = rms_px
        self.shape = shape

    def coverage(self, cells: int = 8) -> float:
        if not self.corners or self.shape is None:
            return 0.0
        h, w = self.shape
        grid = np.zeros((cells, cells), bool)
        for c in self.corners:
            ix = np.clip((c[:, 0] / w * cells).astype(int), 0, cells - 1)
            iy = np.clip((c[:, 1] / h * cells).astype(int), 0, cells - 1)
            grid[iy, ix] = True
        return float(grid.mean())

    def annotate(self, image: np.ndarray) -> np.ndarray:
        out = image.copy()
        h, w = image.shape[:2]
        cells = 8
        shade = np.zeros_like(out)
        for c in self.corners:
            for u, v in c:
                i, j = min(cells - 1, int(v / h * cells)), min(cells - 1, int(u / w * cells))
                shade[i * h // cells:(i + 1) * h // cells, j * w // cells:(j + 1) * w // cells] = (0, 160, 0)
            cv2.polylines(out, [np.round(c).astype(np.int32).reshape(-1, 1, 2)], False, (0, 255, 255), 1)
        out = cv2.addWeighted(out, 1.0, shade, 0.35, 0)
        text = f"views {len(self.corners)}/{self.views_wanted}  coverage {self.coverage():.0%}"
        if self.rms_px is not None:
            text += f"  RMS so far {self.rms_px:.3f} px"
        cv2.putText(out, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA)
        return out

    def state(self) -> dict[str, Any]:
        return {"tool": "intrinsics", "views": len(self.corners), "views_wanted": self.views_wanted,
                "coverage": round(self.coverage(), 4), "rms_px": self.rms_px, "done": self.done}


# ------------------------------------------------------------------------- server
class CalibrationPage:
    """Serves one tool's page over a camera; ``run_until_quit()`` blocks until /quit."""

    def __init__(self, tool: CalibrationTool, host: str = "127.0.0.1", port: int = 0, jpeg_quality: int = 85) -> None:
        self.tool = tool
        self.host, self.port_wanted, self.jpeg_quality = host, port, jpeg_quality
        self._lock = threading.Lock()  # guards the frame and the tool (HTTP threads, camera thread)
        self._frame: np.ndarray | None = None
        self.frames_seen = 0
        self.quit = threading.Event()
        self._httpd: _QuietServer | None = None
        self._threads: list[threading.Thread] = []
        page = PAGE % {"title": tool.title, "controls": tool.controls, "help": tool.help}
        self._page = page.encode()

    # frames ---------------------------------------------------------------------
    def put_frame(self, image: np.ndarray) -> None:
        with self._lock:
            self._frame = image
            self.frames_seen += 1

    def latest(self) -> np.ndarray | None:
        with self._lock:
            return self._frame

    def follow(self, camera: Any) -> None:
        """Keep the newest frame of ``camera`` in a daemon thread (a recording stays on its last frame)."""

        def loop() -> None:
            while not self.quit.is_set():
                try:
                    frame = camera.read(timeout_s=0.5)
                except EndOfStream:
                    self.quit.wait(0.2)  # a recording ended: keep showing its last frame
                    continue
                except Exception:  # a camera that fails: the page says so through missing frames
                    log.exception("calibration page: camera read failed")
                    self.quit.wait(0.5)
                    continue
                if frame is not None:
                    self.put_frame(frame.image)

        t = threading.Thread(target=loop, name="calib-camera", daemon=True)
        t.start()
        self._threads.append(t)

    # serving --------------------------------------------------------------------
    def start(self) -> str:
        import socket

        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        server_class = type("_CalibHTTPServer", (_QuietServer,), {"address_family": family})
        handler = type("_CalibHandler", (_Handler,), {"page": self})
        self._httpd = server_class((self.host, self.port_wanted), handler)
        t = threading.Thread(target=self._httpd.serve_forever, kwargs={"poll_interval": 0.2}, name="calib-http", daemon=True)
        t.start()
        self._threads.append(t)
        return self.url

    @property
    def url(self) -> str:
        assert self._httpd is not None, "not started"
        host = "127.0.0.1" if self.host in ("", "0.0.0.0") else self.host
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{self._httpd.server_address[1]}/"

    def close(self) -> None:
        self.quit.set()
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
        for t in self._threads:
            t.join(timeout=2.0)

    def jpeg(self) -> bytes | None:
        image = self.latest()
        if image is None:
            return None
        with self._lock:
            drawn = self.tool.annotate(image)
        return encode_jpeg(drawn, self.jpeg_quality)

    def state(self) -> dict[str, Any]:
        with self._lock:
            s = self.tool.state()
        return {"frames": self.frames_seen, **s}

    def act(self, path: str, body: dict[str, Any]) -> dict[str, Any]:
        if path == "/quit":  # the handler sets self.quit once this answer is sent
            return {"ok": True, "message": "done: you can close this page"}
        image = self.latest()
        with self._lock:
            return self.tool.action(path, body, image)


class _Handler(BaseHTTPRequestHandler):
    page: CalibrationPage
    server_version = "tde-robot-calibrate/1"

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 (the base class's name)
        log.debug("%s %s", self.address_string(), format % args)

    def _send(self, status: int, content_type: str, body: bytes) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def _json(self, status: int, obj: dict[str, Any]) -> None:
        self._send(status, "application/json", json.dumps(obj).encode())

    def do_GET(self) -> None:  # noqa: N802 (http.server's name)
        path = urlsplit(self.path).path
        try:
            if path in ("/", "/index.html"):
                self._send(200, "text/html; charset=utf-8", self.page._page)
            elif path == "/frame.jpg":
                jpeg = self.page.jpeg()
                if jpeg is None:
                    self._send(503, "text/plain; charset=utf-8", b"no camera frame yet\n")
                else:
                    self._send(200, "image/jpeg", jpeg)
            elif path == "/state.json":
                self._json(200, self.page.state())
            elif path == "/favicon.ico":
                self._send(204, "image/x-icon", b"")
            else:
                self._send(404, "text/plain; charset=utf-8", b"not found: try / , /frame.jpg, /state.json\n")
        except (BrokenPipeError, ConnectionResetError, TimeoutError) as exc:
            log.debug("calibration page client went away: %s", exc)

    def do_POST(self) -> None:  # noqa: N802
        path = urlsplit(self.path).path
        try:
            length = int(self.headers.get("Content-Length") or 0)
        except ValueError:
            length = -1
        if not 0 <= length <= MAX_BODY_BYTES:
            self._json(413 if length > MAX_BODY_BYTES else 400, {"ok": False, "message": "bad Content-Length"})
            return
        try:
            body = json.loads(self.rfile.read(length) or b"{}") if length else {}
            if not isinstance(body, dict):
                raise ValueError("not an object")
        except ValueError:
            self._json(400, {"ok": False, "message": "the body must be a JSON object"})
            return
        try:
            self._json(200, self.page.act(path, body))
            if path == "/quit":  # after the answer is written: the tool shuts the server down then
                self.wfile.flush()
                self.page.quit.set()
        except CalibrationError as exc:
            self._json(400 if "unknown action" not in str(exc) else 404, {"ok": False, "message": str(exc)})
        except (BrokenPipeError, ConnectionResetError, TimeoutError) as exc:
            log.debug("calibration page client went away: %s", exc)
