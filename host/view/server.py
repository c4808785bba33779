"""The live view's HTTP server: one page, an MJPEG stream, a snapshot and the traces as JSON.

Endpoints (``docs/view.md``)::

    /               the page (self-contained: inline CSS and JS, works offline)
    /stream.mjpg    multipart/x-mixed-replace JPEG stream of the annotated camera (or the map)
    /snapshot.jpg   one annotated picture, rendered on request
    /state.json     the newest numbers and the trace samples after ``?since=SEQ``
    POST /control/stop | arm | teleop | release
                    with ``--view-control`` only: the operator's commands (host.operator),
                    each with the run's token in ``X-Control-Token``, from this origin only

Threads: each connection gets its own daemon thread, at most ``max_connections`` at a time
(one more is answered 503 at once, from the accepting thread), and one encoder thread draws
and JPEG-encodes the newest state at most ``max_fps`` times a second — only while a stream
client is connected, and only when something new arrived. Each stream client sends the
newest JPEG when its previous write has finished, so a slow browser skips frames and only
its own thread waits; the control loop never waits for any of this.

Hardening (every refusal is a 4xx or 503 with a one-line reason, and one log line — never a
traceback): the request line and headers must arrive within ``request_timeout_s`` in total
(slowloris) and fit ``max_header_bytes`` and ``max_headers``; the Host header must name this
machine (an IP literal, ``localhost``, the bound name or the host name), so a DNS-rebinding
page cannot read the view; only GET (and POST for the control endpoints) is served.
"""

from __future__ import annotations

import hmac
import io
import ipaddress
import json
import re
import logging
import math
import secrets
import socket
import threading
import time
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any, Mapping
from urllib.parse import parse_qs, urlsplit

from host.operator import OperatorCommands, Refused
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
    request_timeout_s: float = 5.0  # the whole request head (line + headers) within this (slowloris)
    max_header_bytes: int = 16 * 1024  # request line + headers; browsers send well under 2 KiB
    max_headers: int = 48
    max_connections: int = 32  # open connections at once (each stream client holds one); 503 beyond
    listen_backlog: int = 64

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ValueError(f"port {self.port} is not in 0..65535")
        if self.max_fps <= 0 or not 1 <= self.jpeg_quality <= 100:
            raise ValueError("max_fps must be positive and jpeg_quality in 1..100")
        if min(self.request_timeout_s, self.send_timeout_s) <= 0 or min(
                self.max_header_bytes, self.max_headers, self.max_connections, self.listen_backlog) < 1:
            raise ValueError("the view's timeouts and limits must be positive")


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


def host_allowed(header: str | None, bound_host: str) -> bool:
    """Whether a request's Host header names this machine (the DNS-rebinding check).

    A rebinding page reaches the view under the attacker's own domain name, so a name is
    accepted only when it is ``localhost``, the name the view was bound to, or this machine's
    host name; an IP literal is always fine (no DNS involved). The port is not compared: an
    SSH tunnel (``ssh -L 9000:127.0.0.1:8765``) legitimately changes it.
    """
    if not header:
        return False
    name = header.strip()
    if name.startswith("["):
        name, sep, _ = name[1:].partition("]")
        if not sep:
            return False
    elif name.count(":") == 1:
        name = name.split(":", 1)[0]
    name = name.rstrip(".").lower()
    if not name:
        return False
    if name in ("localhost", bound_host.strip("[]").lower(), socket.gethostname().lower()):
        return True
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


_SINCE = re.compile(r"[0-9]{1,18}")  # ASCII digits only ('²'.isdigit() is True), and bounded


def parse_since(values: list[str] | None) -> int:
    """``?since=SEQ`` → SEQ (0 when absent); ValueError names what is allowed."""
    if not values:
        return 0
    if len(values) > 1 or not _SINCE.fullmatch(values[0]):
        raise ValueError("since must be one whole number from 0 to 10^18 (the trace's last_seq)")
    return int(values[0])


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
                 info: Mapping[str, Any] | None = None, control: OperatorCommands | None = None) -> None:
        self.publisher = publisher
        self.control = control  # None: read-only (no POST endpoint exists)
        # the controls' secret: in the URL's fragment (#token=), which a browser never sends
        # (no server log, no Referer); the page sends it back in a header that a cross-site
        # form cannot set
        self.token = secrets.token_urlsafe(18) if control is not None else ""
        self.renderer = renderer
        self.config = config or ViewConfig()
        self.info = dict(info or {})  # run description shown on the page (scenario, controller, ...)
        self._cond = threading.Condition()  # guards everything below; the loop never touches it
        self._jpeg: bytes | None = None
        self._jpeg_seq = 0
        self._stream_clients = 0
        self._connections: set[socket.socket] = set()
        self._open = 0  # connections being served (the bounded pool)
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._httpd: ThreadingHTTPServer | None = None
        self._page = _page()
        self.stats = {"frames_encoded": 0, "frames_sent": 0, "stream_clients_served": 0, "encode_ms_total": 0.0,
                      "refused_busy": 0}

    # ------------------------------------------------------------ life cycle
    def start(self) -> str:
        """Bind and serve in daemon threads; returns the URL. OSError if the address is taken."""
        host = self.config.host
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        server_class = type("_ViewHTTPServer", (_QuietServer,), {"address_family": family, "view": self})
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

    @property
    def control_url(self) -> str:
        """The URL to open: with the controls' token when they are on."""
        return f"{self.url}#token={self.token}" if self.control is not None else self.url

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
            "control": self.control.snapshot() if self.control is not None else None,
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

    def _admit(self) -> bool:
        with self._cond:
            if self._open >= self.config.max_connections:
                self.stats["refused_busy"] += 1
                return False
            self._open += 1
            return True

    def _release(self) -> None:
        with self._cond:
            self._open -= 1

    def _track(self, conn: socket.socket, add: bool) -> None:
        with self._cond:
            (self._connections.add if add else self._connections.discard)(conn)

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()


class _Refused(Exception):
    """A request answered with an error status; ``reason`` is the one line it gets."""

    def __init__(self, status: int, reason: str) -> None:
        super().__init__(reason)
        self.status, self.reason = status, reason


class _ClientGone(Exception):
    pass


_BUSY = (b"HTTP/1.0 503 Service Unavailable\r\nContent-Type: text/plain; charset=utf-8\r\n"
         b"Retry-After: 2\r\nConnection: close\r\nContent-Length: 57\r\n\r\n"
         b"too many connections to the live view: close a tab first\n")


class _QuietServer(ThreadingHTTPServer):
    """Also the calibration page's server (calibration/calib_view.py), which has no ``view``:
    then only the backlog and the quiet errors apply."""

    daemon_threads = True  # a client thread never keeps the process alive
    allow_reuse_address = True
    request_queue_size = 64  # the listen backlog (socketserver's default is 5)
    view: ViewServer | None = None  # set on the subclass made by ViewServer.start

    def server_activate(self) -> None:
        self.socket.listen(self.view.config.listen_backlog if self.view is not None else self.request_queue_size)

    def process_request(self, request: Any, client_address: Any) -> None:
        if self.view is None:
            super().process_request(request, client_address)
            return
        # a bounded pool: one thread per connection up to max_connections, then 503 at once
        # from this (the accepting) thread, without blocking: the answer fits the send buffer
        if not self.view._admit():
            try:
                request.setblocking(False)
                request.send(_BUSY)
            except OSError:
                pass
            log.warning("live view: %s refused (503): %d connections open", client_address[0],
                        self.view.config.max_connections)
            self.shutdown_request(request)
            return
        try:
            super().process_request(request, client_address)
        except BaseException:
            self.view._release()
            raise

    def process_request_thread(self, request: Any, client_address: Any) -> None:
        try:
            super().process_request_thread(request, client_address)
        finally:
            if self.view is not None:
                self.view._release()

    def handle_error(self, request: Any, client_address: Any) -> None:
        # socketserver prints tracebacks on stderr; a view bug is one log line (the traceback at -v)
        log.error("live view: a request from %s failed (a bug in the view: run with -v for the traceback)",
                  client_address[0])
        log.debug("live view: request failure", exc_info=True)


class _Handler(BaseHTTPRequestHandler):
    view: ViewServer  # set on the subclass made by ViewServer.start
    server_version = "tde-robot-view/1"
    default_request_version = "HTTP/1.0"  # every answer has a status line, even to a bare "GARBAGE"
    _body_start = b""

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

    def log_error(self, format: str, *args: Any) -> None:  # noqa: A002
        log.warning("live view: %s: %s", self.address_string(), format % args)

    # ------------------------------------------------------------- one request
    def handle_one_request(self) -> None:
        """Read the head within the limits, check it, then dispatch (one request per connection)."""
        self.close_connection = True
        self.raw_requestline, self.requestline, self.request_version, self.command = b"", "", "", ""
        try:
            head = self._read_head()
        except _ClientGone:
            return
        except _Refused as r:
            self._refuse(r)
            return
        real_rfile, self.rfile = self.rfile, io.BytesIO(head)
        try:
            self.raw_requestline = self.rfile.readline(65537)
            if not self.parse_request():  # a malformed line: it has answered 400 (and logged)
                return
        finally:
            self.rfile = real_rfile
        self.connection.settimeout(self.view.config.send_timeout_s)
        try:
            self._dispatch()
            self.wfile.flush()
        except _Refused as r:
            self._refuse(r)
        except _ClientGone:
            pass
        except (BrokenPipeError, ConnectionResetError, TimeoutError, OSError) as exc:
            log.debug("live view client %s went away: %s", self.address_string(), exc)

    def _read_head(self) -> bytes:
        """The request line and headers, from the socket, under a total deadline and a size cap."""
        cfg = self.view.config
        deadline = time.monotonic() + cfg.request_timeout_s
        buf = bytearray()
        while True:
            end = _head_end(buf)
            if end >= 0:
                break
            if len(buf) > cfg.max_header_bytes:
                raise _Refused(431, f"request headers over {cfg.max_header_bytes} bytes")
            left = deadline - time.monotonic()
            if left <= 0:
                raise _Refused(408, f"request not complete within {cfg.request_timeout_s:g} s")
            self.connection.settimeout(left)
            try:
                chunk = self.connection.recv(4096)
            except TimeoutError:
                raise _Refused(408, f"request not complete within {cfg.request_timeout_s:g} s") from None
            except OSError:
                raise _ClientGone from None
            if not chunk:
                if buf.strip():
                    log.debug("live view: %s closed mid-request", self.address_string())
                raise _ClientGone
            buf += chunk
        if end > cfg.max_header_bytes:
            raise _Refused(431, f"request headers over {cfg.max_header_bytes} bytes")
        head = bytes(buf[:end])
        if head.count(b"\n") - 2 > cfg.max_headers:
            raise _Refused(431, f"more than {cfg.max_headers} request headers")
        self._body_start = bytes(buf[end:])
        return head

    def _refuse(self, r: _Refused) -> None:
        what = self.requestline[:120] if self.requestline else "(request)"
        log.warning("live view: %s %s: %d %s", self.address_string(), what, r.status, r.reason)
        try:
            self._send(r.status, "text/plain; charset=utf-8", (r.reason + "\n").encode(),
                       {"Allow": "GET, POST"} if r.status == 405 else None)
        except OSError:
            pass

    def send_error(self, code: int, message: str | None = None, explain: str | None = None) -> None:
        # the base class's HTML page says the same; keep it, but as one line of plain text
        log.warning("live view: %s %s: %d %s", self.address_string(), self.requestline[:120] or "(request)",
                    code, message or "")
        self.close_connection = True
        try:
            self._send(code, "text/plain; charset=utf-8", f"{message or code}\n".encode())
        except OSError:
            pass

    def _dispatch(self) -> None:
        if not host_allowed(self.headers.get("Host"), self.view.config.host):
            raise _Refused(403, f"Host '{(self.headers.get('Host') or '')[:80]}' is not this machine "
                                "(open the URL the run printed)")
        if self.command == "GET":
            self._get()
        elif self.command == "POST":
            self._post()
        else:
            raise _Refused(405, f"{self.command[:20]} is not served: only GET (and POST for the controls)")

    def _get(self) -> None:
        url = urlsplit(self.path)
        if url.path in ("/", "/index.html"):
            self._send(200, "text/html; charset=utf-8", self.view._page)
        elif url.path == "/state.json":
            try:
                since = parse_since(parse_qs(url.query, keep_blank_values=True, max_num_fields=16).get("since"))
            except ValueError as exc:
                raise _Refused(400, str(exc)) from None
            body = json.dumps(self.view.state(since), allow_nan=False, separators=(",", ":"))
            self._send(200, "application/json", body.encode())
        elif url.path == "/snapshot.jpg":
            self._send(200, "image/jpeg", self.view.render_jpeg())
        elif url.path == "/stream.mjpg":
            self._stream()
        elif url.path == "/favicon.ico":
            self._send(204, "image/x-icon", b"")
        elif url.path.startswith("/control/"):
            raise _Refused(405, "the controls take POST only (the page's buttons send it)")
        else:
            raise _Refused(404, "not found: try / , /stream.mjpg, /snapshot.jpg, /state.json")

    def _post(self) -> None:
        view = self.view
        path = urlsplit(self.path).path
        if not path.startswith("/control/"):
            raise _Refused(405, "the view is read-only: POST is for /control/... (host run --view-control)")
        ops = view.control
        if ops is None:
            raise _Refused(404, "the controls are off: start the run with --view-control")
        action = path[len("/control/"):]
        if action not in ("stop", "arm", "teleop", "release"):
            raise _Refused(404, "no such control: stop, arm, teleop, release")
        origin = self.headers.get("Origin")
        if origin is not None and not _same_origin(origin, self.headers.get("Host", "")):
            raise _Refused(403, f"Origin '{origin[:80]}' is not this page: the controls answer their own page only")
        given = (self.headers.get("X-Control-Token") or "").encode("latin-1", "replace")
        if not hmac.compare_digest(given, view.token.encode()):
            raise _Refused(403, "no or wrong control token: open the URL the run printed (it ends in #token=...)")
        body = self._json_body()
        if action == "stop":
            ops.stop("browser")
        elif action == "arm":
            ops.arm("browser")
        elif action == "release":
            why = body.get("why")
            ops.release("browser", {"blur": "page lost focus", "hidden": "page hidden"}.get(why, "released"))
        else:
            try:
                forward, turn = float(body.get("forward", 0.0)), float(body.get("turn", 0.0))
                ops.teleop(forward, turn, "browser")
            except (TypeError, ValueError):
                raise _Refused(400, 'teleop takes {"forward": F, "turn": T}, numbers in [-1, 1]') from None
            except Refused as exc:
                raise _Refused(409, str(exc)) from None
        # the steps the loop had logged when this arrived: the command applies from the next one
        answer = {"ok": True, "steps": view.publisher.steps_seen, **ops.snapshot()}
        self._send(200, "application/json", json.dumps(answer, separators=(",", ":")).encode())

    def _json_body(self, limit: int = 1024) -> dict:
        """A small JSON object (or nothing): read under the same deadline as the head."""
        try:
            length = int(self.headers.get("Content-Length") or 0)
        except ValueError:
            raise _Refused(400, "Content-Length is not a number") from None
        if not 0 <= length <= limit:
            raise _Refused(413, f"a control request's body is at most {limit} bytes")
        data = bytearray(self._body_start[:length])
        deadline = time.monotonic() + self.view.config.request_timeout_s
        while len(data) < length:
            left = deadline - time.monotonic()
            if left <= 0:
                raise _Refused(408, "request body not complete in time")
            self.connection.settimeout(left)
            try:
                chunk = self.connection.recv(length - len(data))
            except TimeoutError:
                raise _Refused(408, "request body not complete in time") from None
            if not chunk:
                raise _ClientGone
            data += chunk
        self.connection.settimeout(self.view.config.send_timeout_s)
        if not data.strip():
            return {}
        try:
            value = json.loads(data)
        except (ValueError, UnicodeDecodeError):
            raise _Refused(400, "the body is not JSON") from None
        if not isinstance(value, dict):
            raise _Refused(400, "the body is not a JSON object")
        return value

    def _send(self, status: int, content_type: str, body: bytes, headers: Mapping[str, str] | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        for k, v in (headers or {}).items():
            self.send_header(k, v)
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


def _same_origin(origin: str, host_header: str) -> bool:
    """A browser's Origin names the page that sent the request: it must be this server."""
    url = urlsplit(origin.strip())
    return url.scheme == "http" and bool(url.netloc) and url.netloc.lower() == host_header.strip().lower()


def _head_end(buf: bytearray) -> int:
    """Index just past the blank line that ends a request head (CRLF or bare LF), or -1."""
    ends = [i + n for i, n in ((buf.find(b"\r\n\r\n"), 4), (buf.find(b"\n\n"), 2)) if i >= 0]
    return min(ends) if ends else -1
