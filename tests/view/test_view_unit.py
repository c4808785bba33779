"""The live view's parts in-process: the publisher's ring, the bind spec, the renderers, slow clients."""

from __future__ import annotations

import math
import socket
import threading
import time
import urllib.request

import cv2
import numpy as np
import pytest

from host.runlog import STEP_COLUMNS
from host.trajectory import Trajectory, TrajectoryConfig
from host.view import (PublisherConfig, TopDownConfig, TopDownRenderer, ViewConfig, ViewPublisher, ViewServer,
                       parse_bind, reference_path, row_status)
from host.view.publisher import COL


def _row(t: float, **values: float) -> list[float]:
    row = [0.0] * len(STEP_COLUMNS)
    row[COL["t_s"]] = t
    row[COL["x_true_m"]] = row[COL["y_true_m"]] = math.nan
    row[COL["k_hat_3"]] = math.nan
    for name, v in values.items():
        row[COL[name]] = v
    return row


@pytest.mark.parametrize("spec, expected", [
    ("8765", ("127.0.0.1", 8765)), ("0", ("127.0.0.1", 0)), ("0.0.0.0:80", ("0.0.0.0", 80)),
    (":9000", ("127.0.0.1", 9000)), ("[::1]:8765", ("::1", 8765)), ("localhost:8000", ("localhost", 8000))])
def test_parse_bind(spec, expected):
    assert parse_bind(spec) == expected


@pytest.mark.parametrize("spec", ["", "http", "host:", "70000", "1.2.3.4:-1", "[::1]"])
def test_parse_bind_rejects(spec):
    with pytest.raises(ValueError):
        parse_bind(spec)


def test_trace_is_decimated_and_bounded():
    pub = ViewPublisher(PublisherConfig(trace_rate_hz=50.0, trace_capacity=100))
    for k in range(10_000):  # 10 s of a 1 kHz loop
        pub.on_step(_row(k * 1e-3, e_x_m=0.003, e_y_m=0.004, duty_r=0.5, duty_l=-0.25, moving=1.0))
    assert pub.steps_seen == 10_000
    assert pub.last_seq == 500  # 50 Hz over 10 s, not 1 kHz
    kept = pub.trace_since(0)
    assert len(kept) == 100  # the ring keeps the newest only
    assert [s.seq for s in kept] == list(range(401, 501))
    assert kept[-1].error_mm == pytest.approx(5.0) and kept[-1].duty_l == -0.25
    assert np.allclose(np.diff([s.t_s for s in kept]), 0.02)
    assert [s.seq for s in pub.trace_since(495)] == [496, 497, 498, 499, 500]
    assert pub.trace_since(500) == [] and pub.trace_since(10**6) == []
    assert pub.latest_row[COL["t_s"]] == pytest.approx(9.999)


def test_a_slow_loop_gets_every_step_in_the_trace():
    pub = ViewPublisher(PublisherConfig(trace_rate_hz=50.0))
    for k in range(30):  # a 30 Hz loop: slower than the trace rate, so no step is skipped
        pub.on_step(_row(k / 30))
    assert len(pub.trace_since(0)) == 30


def test_row_status_is_json_safe():
    st = row_status(_row(1.5, e_x_m=math.nan, moving=0.0, tracking=1.0))
    assert st["error_mm"] is None and st["e_x_mm"] is None and st["k_hat"][2] is None
    assert st["t_s"] == 1.5 and st["moving"] is False and st["tracking"] is True
    assert row_status(None) == {}


def _top_down() -> TopDownRenderer:
    path = reference_path(Trajectory(TrajectoryConfig("circle", 0.4, 0.2)))
    return TopDownRenderer(path, TopDownConfig(arena_m=(2.0, 1.5), margin_m=0.08))


def test_reference_path_is_one_closed_lap():
    path = reference_path(Trajectory(TrajectoryConfig("figure_eight", 0.5, 0.3)))
    assert np.allclose(path[0], path[-1], atol=1e-9)
    assert path[:, 0].max() == pytest.approx(0.5, abs=1e-3)


def test_top_down_draws_path_and_robot():
    r = _top_down()
    empty = r.render(None, None)
    img = r.render(None, _row(1.0, x_est_m=0.4, y_est_m=0.0, theta_est_rad=math.pi / 2, x_ref_m=0.4, y_ref_m=0.02))
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    assert np.count_nonzero(cv2.inRange(hsv, (140, 120, 120), (165, 255, 255))) > 200  # the path
    u, v = r.to_px(np.array([0.4, 0.0]))[0].astype(int)
    around = cv2.inRange(hsv, (20, 150, 150), (35, 255, 255))[v - 20:v + 20, u - 20:u + 20]
    assert np.count_nonzero(around) > 20, "the robot is not drawn where it is"
    assert np.abs(img.astype(int) - empty.astype(int)).sum() > 0


def _serve(renderer=None, **cfg) -> tuple[ViewPublisher, ViewServer]:
    pub = ViewPublisher()
    server = ViewServer(pub, renderer or _top_down(), ViewConfig(port=0, **cfg), {"scenario": "unit"})
    server.start()
    return pub, server


def test_server_picks_a_free_port_and_closes():
    pub, server = _serve()
    try:
        assert server.port > 0 and server.url == f"http://127.0.0.1:{server.port}/"
        with urllib.request.urlopen(server.url + "state.json", timeout=10) as r:
            assert r.headers["Content-Type"] == "application/json"
    finally:
        server.close()
    server.close()  # idempotent
    with socket.socket() as s:
        assert s.connect_ex(("127.0.0.1", server.port)) != 0


def test_nothing_is_drawn_without_a_stream_client():
    pub, server = _serve()
    try:
        for k in range(200):
            pub.on_step(_row(k * 0.01))
        time.sleep(0.3)  # (not a timing assertion: gives a wrongly eager encoder the chance to run)
        assert server.stats["frames_encoded"] == 0
    finally:
        server.close()


def test_a_stalled_client_neither_blocks_the_publisher_nor_other_clients():
    pub, server = _serve(max_fps=120.0)
    stop = threading.Event()
    steps = [0]

    def loop() -> None:  # stands in for the control loop: calls the observer as fast as it can
        while not stop.is_set():
            pub.on_step(_row(steps[0] * 1e-3, x_est_m=0.3 * math.cos(steps[0] * 1e-3),
                             y_est_m=0.3 * math.sin(steps[0] * 1e-3)))
            steps[0] += 1
            if steps[0] % 100 == 0:
                time.sleep(0.001)

    feeder = threading.Thread(target=loop, daemon=True)
    feeder.start()
    stalled = socket.socket()
    stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # fills after a frame or two
    try:
        stalled.connect(("127.0.0.1", server.port))
        stalled.sendall(b"GET /stream.mjpg HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")  # ... and never reads
        before = steps[0]
        frames, to_stalled_at = 0, {}
        with urllib.request.urlopen(server.url + "stream.mjpg", timeout=30) as r:
            while frames < 300:
                line = r.readline()
                assert line
                if line.startswith(b"Content-Length:"):
                    frames += 1
                    if frames in (200, 300):  # what the other client got so far (sent counts both)
                        to_stalled_at[frames] = server.stats["frames_sent"] - frames
        assert steps[0] > before  # the publisher kept going the whole time
        assert server.stats["stream_clients_served"] == 2
        # the stalled client got the parts the socket buffers hold (~2 MB), then nothing while
        # the other received its last 100 (± the one part in flight when counted)
        assert to_stalled_at[300] - to_stalled_at[200] <= 2, to_stalled_at
    finally:
        stop.set()
        feeder.join()
        server.close()  # must not hang on the stalled client's blocked write
        stalled.close()
    with server._cond:
        assert server._stream_clients == 0
