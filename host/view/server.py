"""The live view's HTTP server: one page, an MJPEG stream, a snapshot and the traces as JSON.

Endpoints (``docs/view.md``)::

    /               the page (self-contained: inline CSS and JS, works offline)
    /stream.mjpg    multipart/x-mixed-replace JPEG stream of the annotated camera (or the map)
    /snapshot.jpg   one annotated picture, rendered on request
    /state.json     the newest numbers and the trace samples after ``?since=SEQ``

Threads: ``ThreadingHTTPServer`` gives each connection its own daemon thread, and one
encoder thread draws and JPEG-encodes the newest state at most ``max_fps`` times a second —
only while a stream client is connected, and only when something new arrived. Each stream
client sends the newest JPEG when its previous write has finished, so a slow browser skips
frames and only its own thread waits; the control loop never waits for any of this.
"""

from __future__ import annotations

import ipaddress
import json
import logging
import math
import socket
import threading
import time
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any, Mapping
from urllib.parse import parse_qs, urlsplit

from host.view.publisher import ViewPublisher, row_status
from host.view.render import Renderer, encode_jpeg

log = logging.getLogger(__name__)
BOUNDARY = "frame"


@dataclass(frozen=True)
class ViewConfig:
    host: str = "127.0.0.1"  # localhost only: the view has no authentication
    port: int = 8765  # 0: any free port (see ViewServer.url)
    max_fps: float = 15.0  # encoded pictures per second, shared by all stream clients
    jpeg_quality: int = 80
    poll_ms: int = 250  # how often the page asks for /state.json
    send_timeout_s: float = 10.0  # a client that accepts no bytes for this long is dropped

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ValueError(f"port {self.port} is not in 0..65535")
        if self.max_fps <= 0 or not 1 <= self.jpeg_quality <= 100:
            raise ValueError("max_fps must be positive and jpeg_quality in 1..100")


def parse_bind(spec: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """``PORT``, ``HOST:PORT`` or ``[IPv6]:PORT`` → (host, port); ValueError names the form."""
    text = spec.strip()
    if text.startswith("["):
        host, sep, port = text[1:].partition("]:")
        if not sep:
            port = ""
    elif ":" in text:
        host, port = text.rsplit(":", 1)
    else:
        host, port = default_host, text
    try:
        number = int(port)
    except ValueError:
        raise ValueError(f"'{spec}' is not [HOST:]PORT (e.g. 8765, 127.0.0.1:8765, or 0 for a free port)") from None
    if not 0 <= number <= 65535:
        raise ValueError(f"port {number} is not in 0..65535")
    return host or default_host, number


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _page() -> bytes:
    return resources.files("host.view").joinpath("page.html").read_bytes()


def _clean(value: Any) -> Any:
    """JSON has no NaN or infinity: they become null."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return value


class ViewServer:
    """Serves a :class:`ViewPublisher`'s newest state, drawn by a :class:`Renderer`."""

    def __init__(self, publisher: ViewPublisher, renderer: Renderer, config: ViewConfig | None = None,
                 info: Mapping[str, Any] | None = None) -> None:
        self.publisher = publisher
        self.renderer = renderer
        self.config = config or ViewConfig()
        self.info = dict(info or {})  # run description shown on the page (scenario, controller, ...)
        self._cond = threading.Condition()  # guards everything below; the loop never touches it
        self._jpeg: bytes | None = None
        self._jpeg_seq = 0
        self._stream_clients = 0
        self._connections: set[socket.socket] = set()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._httpd: ThreadingHTTPServer | None = None
        self._page = _page()
        self.stats = {"frames_encoded": 0, "frames_sent": 0, "stream_clients_served": 0, "encode_ms_total": 0.0}

    # ------------------------------------------------------------ life cycle
    def start(self) -> str:
        """Bind and serve in daemon threads; returns the URL. OSError if the address is taken."""
        host = self.config.host
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        server_class = type("_ViewHTTPServer", (_QuietServer,), {"address_family": family})
        handler = type("_BoundHandler", (_Handler,), {"view": self})
        self._httpd = server_class((host, self.config.port), handler)
        for name, target in (("view-http", self._serve), ("view-encoder", self._encode_loop)):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)
        log.info("live view at %s", self.url)
        return self.url

    def _serve(self) -> None:
        assert self._httpd is not None
        self._httpd.serve_forever(poll_interval=0.2)

    @property
    def port(self) -> int:
        assert self._httpd is not None, "not started"
        return int(self._httpd.server_address[1])

    @property
    def url(self) -> str:
        host = self.config.host
        if host in ("0.0.0.0", ""):
            host = "127.0.0.1"  # reachable on every address; this one works on this machine
        elif host == "::":
            host = "::1"
        if ":" in host:
            host = f"[{host}]"
        return f"http://{host}:{self.port}/"

    def close(self) -> None:
        """Stop serving: the encoder and every client thread end; idempotent."""
        if self._stop.is_set():
            return
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
            connections = list(self._connections)
        if self._httpd is not None:
            self._httpd.shutdown()
        for conn in connections:  # unblock threads stuck writing to a stalled browser
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        if self._httpd is not None:
            self._httpd.server_close()
        for t in self._threads:
            t.join(timeout=2.0)
        with self._cond:  # the stream threads leave once their (now failing) write returns
            self._cond.wait_for(lambda: self._stream_clients == 0, timeout=2.0)

    # ---------------------------------------------------------------- content
    def render_jpeg(self) -> bytes:
        pub = self.publisher
        t0 = time.perf_counter()
        jpeg = encode_jpeg(self.renderer.render(pub.latest_frame, pub.latest_row), self.config.jpeg_quality)
        with self._cond:
            self.stats["encode_ms_total"] += (time.perf_counter() - t0) * 1e3
        return jpeg

    def state(self, since: int = 0) -> dict[str, Any]:
        pub = self.publisher
        samples = pub.trace_since(since)
        latest = pub.latest_frame
        with self._cond:
            stream = dict(self.stats, clients=self._stream_clients)
        return {
            "run": self.info,
            "camera": self.renderer.has_camera,
            "size_px": list(self.renderer.size_px),
            "frames": pub.frames_seen,
            "steps": pub.steps_seen,
            "marker_found": (latest.measurement.pose is not None) if latest is not None else None,
            "now": row_status(pub.latest_row),
            "trace": {
                "last_seq": samples[-1].seq if samples else max(since, 0),
                "t_s": [round(s.t_s, 4) for s in samples],
                "error_mm": [_clean(round(s.error_mm, 3)) for s in samples],
                "duty_r": [_clean(round(s.duty_r, 4)) for s in samples],
                "duty_l": [_clean(round(s.duty_l, 4)) for s in samples],
                "moving": [int(s.moving > 0.5) for s in samples],
            },
            "stream": stream,
            "poll_ms": self.config.poll_ms,
        }

    # ----------------------------------------------------------------- encoder
    def _version(self) -> tuple[int, int]:
        pub = self.publisher
        # with a camera, a new picture needs a new frame; the map changes with every step
        return (pub.frames_seen, 0) if self.renderer.has_camera and pub.frames_seen else (pub.frames_seen, pub.steps_seen)

    def _encode_loop(self) -> None:
        period = 1.0 / self.config.max_fps
        last_version: tuple[int, int] | None = None
        next_at = 0.0
        failed = False
        while not self._stop.is_set():
            with self._cond:
                while self._stream_clients == 0 and not self._stop.is_set():
                    self._cond.wait(0.5)  # nobody watching: draw nothing
            wait = next_at - time.monotonic()
            if wait > 0 and self._stop.wait(wait):
                break
            version = self._version()
            if version == last_version:
                self._stop.wait(period / 2)  # nothing new (the run is held or ended)
                continue
            next_at = time.monotonic() + period
            try:
                jpeg = self.render_jpeg()
            except Exception:  # a drawing bug must not kill the view silently, nor the run
                if not failed:
                    log.exception("live view: drawing failed")
                failed = True
                continue
            last_version = version
            with self._cond:
                self._jpeg, self._jpeg_seq = jpeg, self._jpeg_seq + 1
                self.stats["frames_encoded"] += 1
                self._cond.notify_all()

    # ---------------------------------------------------------------- clients
    def _next_jpeg(self, after_seq: int, timeout_s: float) -> tuple[int, bytes | None]:
        with self._cond:
            self._cond.wait_for(lambda: self._jpeg_seq > after_seq or self._stop.is_set(), timeout_s)
            if self._stop.is_set() or self._jpeg_seq <= after_seq:
                return after_seq, None
            return self._jpeg_seq, self._jpeg

    def _stream_started(self) -> None:
        with self._cond:
            self._stream_clients += 1
            self.stats["stream_clients_served"] += 1
            self._cond.notify_all()

    def _stream_ended(self) -> None:
        with self._cond:
            self._stream_clients -= 1
            self._cond.notify_all()

    def _frame_sent(self) -> None:
        with self._cond:
            self.stats["frames_sent"] += 1

    def _track(self, conn: socket.socket, add: bool) -> None:
        with self._cond:
            (self._connections.add if add else self._connections.discard)(conn)

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()


class _QuietServer(ThreadingHTTPServer):
    daemon_threads = True  # a client thread never keeps the process alive
    allow_reuse_address = True

    def handle_error(self, request: Any, client_address: Any) -> None:
        # socketserver prints tracebacks on stderr; a view bug goes to the log instead, once per request
        log.exception("live view: request from %s failed", client_address[0])


class _Handler(BaseHTTPRequestHandler):
    view: ViewServer  # set on the subclass made by ViewServer.start
    server_version = "tde-robot-view/1"

    def setup(self) -> None:
        super().setup()
        self.connection.settimeout(self.view.config.send_timeout_s)
        self.view._track(self.connection, True)

    def finish(self) -> None:
        try:
            super().finish()
        finally:
            self.view._track(self.connection, False)

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 (the base class's name)
        log.debug("%s %s", self.address_string(), format % args)

    def do_GET(self) -> None:  # noqa: N802 (http.server's name)
        url = urlsplit(self.path)
        try:
            if url.path in ("/", "/index.html"):
                self._send(200, "text/html; charset=utf-8", self.view._page)
            elif url.path == "/state.json":
                since = parse_qs(url.query).get("since", ["0"])[0]
                body = json.dumps(self.view.state(int(since) if since.lstrip("-").isdigit() else 0),
                                  allow_nan=False, separators=(",", ":"))
                self._send(200, "application/json", body.encode())
            elif url.path == "/snapshot.jpg":
                self._send(200, "image/jpeg", self.view.render_jpeg())
            elif url.path == "/stream.mjpg":
                self._stream()
            elif url.path == "/favicon.ico":
                self._send(204, "image/x-icon", b"")
            else:
                self._send(404, "text/plain; charset=utf-8", b"not found: try / , /stream.mjpg, /snapshot.jpg, /state.json\n")
        except (BrokenPipeError, ConnectionResetError, TimeoutError, OSError) as exc:
            log.debug("live view client %s went away: %s", self.address_string(), exc)

    def _send(self, status: int, content_type: str, body: bytes) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def _stream(self) -> None:
        view = self.view
        self.send_response(200)
        self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "close")
        self.end_headers()
        self.wfile.write(f"--{BOUNDARY}\r\n".encode())
        view._stream_started()
        try:
            seq = 0
            while not view.stopping:
                seq, jpeg = view._next_jpeg(seq, timeout_s=1.0)
                if jpeg is None:
                    continue
                # the boundary goes right after the picture: a browser shows a part once the
                # next boundary arrives, and this one should not wait for the next frame
                head = f"Content-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n".encode()
                self.wfile.write(head + jpeg + f"\r\n--{BOUNDARY}\r\n".encode())
                view._frame_sent()
        finally:
            view._stream_ended()
