"""The live view under bad and hostile requests (issue 11 item 7): a 4xx or 503 with one log
line each, never a traceback; limits on the head's size, count and time; a bounded pool of
connections; a listen backlog of 64; the Host header checked (DNS rebinding)."""

from __future__ import annotations

import logging
import socket
import time

import pytest

from host.view import ViewConfig, ViewPublisher, ViewServer, host_allowed, parse_since
from test_view_unit import _top_down


@pytest.fixture
def view():
    server = ViewServer(ViewPublisher(), _top_down(), ViewConfig(port=0, request_timeout_s=1.0, max_connections=4),
                        {"scenario": "unit"})
    server.start()
    yield server
    server.close()


def _raw(server: ViewServer, data: bytes, timeout_s: float = 10.0) -> bytes:
    """Send ``data`` on a fresh connection and read the whole answer (the server closes it)."""
    with socket.create_connection(("127.0.0.1", server.port), timeout=timeout_s) as s:
        s.sendall(data)
        chunks = []
        while chunk := s.recv(65536):
            chunks.append(chunk)
    return b"".join(chunks)


def _status(answer: bytes) -> int:
    line = answer.split(b"\r\n", 1)[0]
    assert line.startswith(b"HTTP/1."), answer[:200]
    return int(line.split()[1])


def _get(path: str, host: str = "127.0.0.1", extra: bytes = b"") -> bytes:
    return f"GET {path} HTTP/1.1\r\nHost: {host}\r\n".encode() + extra + b"\r\n"


@pytest.mark.parametrize("since", ["--5", "%C2%B2", "5" * 5000, "-1", "1.5", "0x10", "", "1e3", "9" * 19])
def test_malformed_since_is_400_with_a_log_line_and_no_traceback(view, since, caplog):
    caplog.set_level(logging.DEBUG, logger="host.view")
    answer = _raw(view, _get(f"/state.json?since={since}"))
    assert _status(answer) == 400
    assert b"since must be one whole number" in answer
    lines = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(lines) == 1 and "400" in lines[0].getMessage(), [r.getMessage() for r in lines]
    assert not any(r.exc_info for r in caplog.records)
    # the server is still fine
    assert _status(_raw(view, _get("/state.json?since=12"))) == 200


def test_parse_since():
    assert parse_since(None) == parse_since([]) == 0
    assert parse_since(["0"]) == 0 and parse_since(["123"]) == 123 and parse_since(["9" * 18]) == 10**18 - 1
    for bad in (["²"], ["--5"], ["-3"], [" 5"], ["5" * 19], ["1", "2"], ["٣"]):  # (an Arabic-Indic 3)
        with pytest.raises(ValueError):
            parse_since(bad)


@pytest.mark.parametrize("request_bytes, status", [
    (b"GARBAGE\r\n\r\n", 400),
    (b"GET /state.json HTTP/9.9\r\nHost: 127.0.0.1\r\n\r\n", 505),  # (http.server's own answer)
    (b"DELETE / HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", 405),
    (b"HEAD / HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", 405),
    (b"POST /state.json HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 0\r\n\r\n", 405),
    (b"GET /nope HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", 404),
    (b"GET / HTTP/1.1\r\n\r\n", 403),  # no Host at all
    (b"GET / HTTP/1.1\r\nHost: evil.example:8765\r\n\r\n", 403),  # DNS rebinding
    (b"GET /state.json?since=1&since=2 HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", 400),
])
def test_bad_requests_get_4xx_and_one_log_line(view, request_bytes, status, caplog):
    caplog.set_level(logging.DEBUG, logger="host.view")
    answer = _raw(view, request_bytes)
    assert _status(answer) == status, answer[:300]
    warned = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warned) == 1 and str(status) in warned[0].getMessage(), [r.getMessage() for r in warned]
    assert not any(r.exc_info for r in caplog.records)
    assert b"<html" not in answer.lower()  # one line of text, not http.server's HTML page


def test_header_size_and_count_limits(view):
    cfg = view.config
    big = b"X-Filler: " + b"a" * (cfg.max_header_bytes + 10) + b"\r\n"
    answer = _raw(view, _get("/state.json", extra=big))
    assert _status(answer) == 431 and b"bytes" in answer
    many = b"".join(b"X-H%d: 1\r\n" % i for i in range(cfg.max_headers + 1))
    assert len(many) < cfg.max_header_bytes  # the count is what trips, not the size
    answer = _raw(view, _get("/state.json", extra=many))
    assert _status(answer) == 431 and b"headers" in answer
    just_enough = b"".join(b"X-H%d: 1\r\n" % i for i in range(cfg.max_headers - 1))  # + Host = the limit
    assert _status(_raw(view, _get("/state.json", extra=just_enough))) == 200


def test_6_mb_of_headers_is_refused_without_reading_them_all(view):
    """Header lines of 60 kB each, sent until an answer comes: it comes after the first, not the 100th."""
    sent, answer = 0, b""
    with socket.create_connection(("127.0.0.1", view.port), timeout=10) as s:
        s.sendall(_get("/state.json")[:-2])
        try:
            while sent < 6_000_000 and not answer:
                s.sendall(b"X-Big: " + b"b" * 60_000 + b"\r\n")
                sent += 60_009
                s.settimeout(0.05)
                try:
                    answer = s.recv(65536)
                except TimeoutError:
                    pass
                s.settimeout(10)
        except (BrokenPipeError, ConnectionResetError):
            pass
        try:  # the rest of the answer (its body may come in a second segment)
            while answer and (chunk := s.recv(65536)):
                answer += chunk
        except (OSError, TimeoutError):
            pass
    assert answer, f"no answer after {sent} bytes of headers"
    assert _status(answer) == 431 and b"bytes" in answer, answer[:200]
    assert sent < 1_000_000


def test_slowloris_is_cut_at_the_request_time_limit(view):
    """One byte every 0.2 s never trips a per-recv timeout; the total limit (1 s here) cuts it."""
    request = _get("/state.json")
    with socket.create_connection(("127.0.0.1", view.port), timeout=10) as s:
        answer = b""
        for k in range(len(request)):
            try:
                s.sendall(request[k:k + 1])
            except (BrokenPipeError, ConnectionResetError):
                break
            s.settimeout(0.2)
            try:
                answer += s.recv(65536)
            except TimeoutError:
                continue
            except ConnectionResetError:
                break
            if answer:
                break
    assert _status(answer) == 408, answer
    assert k < len(request) - 1, "the whole request was accepted byte by byte"


def test_connections_beyond_the_pool_get_503_and_the_pool_recovers(view, caplog):
    caplog.set_level(logging.DEBUG, logger="host.view")
    idle = [socket.create_connection(("127.0.0.1", view.port), timeout=10) for _ in range(view.config.max_connections)]
    try:
        deadline = time.monotonic() + 10
        while view._open < view.config.max_connections and time.monotonic() < deadline:
            time.sleep(0.01)  # (the accepting thread admits them one by one)
        answer = _raw(view, _get("/state.json"))
        assert _status(answer) == 503 and b"too many connections" in answer
        assert view.stats["refused_busy"] == 1
        assert any("503" in r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING)
    finally:
        for s in idle:
            s.close()
    deadline = time.monotonic() + 10
    while view._open and time.monotonic() < deadline:
        time.sleep(0.01)
    assert view._open == 0
    assert _status(_raw(view, _get("/state.json"))) == 200


def test_listen_backlog_is_at_least_64(monkeypatch):
    given = []
    real_listen = socket.socket.listen
    monkeypatch.setattr(socket.socket, "listen", lambda self, n=128: (given.append(n), real_listen(self, n))[1])
    server = ViewServer(ViewPublisher(), _top_down(), ViewConfig(port=0))
    server.start()
    server.close()
    assert given and given[0] >= 64, given


@pytest.mark.parametrize("header, bound, ok", [
    ("127.0.0.1:8765", "127.0.0.1", True), ("localhost:8765", "127.0.0.1", True), ("[::1]:8765", "::1", True),
    ("LOCALHOST", "127.0.0.1", True), ("192.168.1.20:8765", "0.0.0.0", True), ("robot-pc:8765", "robot-pc", True),
    (socket.gethostname() + ":1", "0.0.0.0", True),
    ("evil.example:8765", "127.0.0.1", False), ("127.0.0.1.evil.example", "127.0.0.1", False),
    ("", "127.0.0.1", False), (None, "127.0.0.1", False), ("[::1", "::1", False), ("a:b:c", "127.0.0.1", False),
])
def test_host_allowed(header, bound, ok):
    assert host_allowed(header, bound) is ok
