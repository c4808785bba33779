"""``host run --foxglove``: the run served live over the Foxglove WebSocket protocol.

The loop's side is two observers that never wait (as the live view's, host/view/publisher.py):
:meth:`FoxgloveLive.on_step` appends the row to a bounded deque (one C call; when the
publisher falls behind, the oldest rows fall out), :meth:`FoxgloveLive.on_frame` overwrites
a one-frame slot. Everything slow — building the messages, JPEG, the SDK's encoding and the
network — happens on the publisher thread, which wakes every ``period_s`` of wall time,
takes what arrived and logs it, at most ``max_rows_per_s`` rows and ``max_fps`` frames per
wall second (a sim that runs 20× real time would otherwise hand it 20× the data). The SDK
itself queues per client and drops the oldest message for a slow one, so a stalled client
never reaches the loop either.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, NamedTuple, Sequence

import cv2

import foxglove
from foxglove.messages import LogLevel
from host.foxglove_bridge.channels import RunChannels, SceneGeometry, ns
from host.interfaces import Frame, PoseMeasurement

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LiveConfig:
    host: str = "127.0.0.1"
    port: int = 8766
    period_s: float = 0.02  # the publisher wakes 50 times a (wall) second
    max_rows_per_s: float = 1000.0  # a real-time loop is 30 (bench) to 1000 (paper) Hz: all of it
    max_fps: float = 30.0
    jpeg_quality: int = 80
    scene_every_s: float = 2.0  # the fixed parts again, for a client that connects later
    queue_rows: int = 4096
    name: str = "tde-robot"


class _HandedFrame(NamedTuple):
    frame: Frame
    measurement: PoseMeasurement
    handed_s: float  # loop clock when the loop took it
    count: int


class FoxgloveLive:
    """The server, the channels and the publisher thread of one run."""

    def __init__(self, config: LiveConfig, geometry: SceneGeometry, clock_now_s: Callable[[], float],
                 t0_s: Callable[[], float | None]) -> None:
        self.config = config
        self._now, self._t0 = clock_now_s, t0_s
        self.context = foxglove.Context()
        self.channels = RunChannels(self.context, geometry)
        self._rows: deque[Sequence[float]] = deque(maxlen=config.queue_rows)
        self._frame: _HandedFrame | None = None
        self.rows_seen = self.rows_published = 0
        self.frames_seen = self.frames_published = 0
        self._stop = threading.Event()
        self._scene_wanted = threading.Event()  # a client subscribed to a fixed part: send them again
        self.server = foxglove.start_server(name=config.name, host=config.host, port=config.port,
                                            context=self.context, server_listener=_Subscriptions(self._scene_wanted))
        self._log_handler = _ForwardWarnings(self)
        logging.getLogger("host").addHandler(self._log_handler)
        self._thread = threading.Thread(target=self._publish_loop, name="foxglove", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def url(self) -> str:
        return f"ws://{self.config.host}:{self.port}"

    # ------------------------------------------------------------ loop thread
    def on_step(self, row: Sequence[float]) -> None:
        """A :data:`host.loop.StepObserver`: one append, never a wait."""
        self.rows_seen += 1
        self._rows.append(row)

    def on_frame(self, frame: Frame, measurement: PoseMeasurement) -> None:
        """A :data:`host.vision_feed.FrameObserver`: the newest frame, in one slot."""
        self.frames_seen += 1
        self._frame = _HandedFrame(frame, measurement, self._now(), self.frames_seen)

    # ------------------------------------------------------- publisher thread
    def _publish_loop(self) -> None:
        cfg = self.config
        row_budget = max(1, int(cfg.max_rows_per_s * cfg.period_s))
        frame_dt = 1.0 / cfg.max_fps
        next_frame = next_scene = 0.0
        last_frame = 0
        newest_row: Sequence[float] | None = None
        while not self._stop.wait(cfg.period_s):
            try:
                now = time.monotonic()
                if (now >= next_scene or self._scene_wanted.is_set()) and self._t0() is not None:
                    self._scene_wanted.clear()
                    self.channels.log_scene(ns(self._now() - self._t0()))  # type: ignore[operator]
                    next_scene = now + cfg.scene_every_s
                rows = [self._rows.popleft() for _ in range(len(self._rows))]
                if len(rows) > row_budget:  # falling behind: keep an even spread, and the newest
                    step = len(rows) / row_budget
                    rows = [rows[min(len(rows) - 1, int(math.ceil((k + 1) * step)) - 1)] for k in range(row_budget)]
                for row in rows:
                    self.channels.log_step(row)
                self.rows_published += len(rows)
                newest_row = rows[-1] if rows else newest_row
                handed = self._frame
                if handed is not None and handed.count != last_frame and now >= next_frame:
                    last_frame = handed.count
                    next_frame = max(next_frame + frame_dt, now - frame_dt)  # max_fps on average
                    self._log_frame(handed, newest_row)
            except Exception as exc:  # noqa: BLE001 (the live feed is never worth a run)
                log.error("the Foxglove publisher failed and is switched off: %s", exc)
                return

    def _log_frame(self, handed: _HandedFrame, row: Sequence[float] | None) -> None:
        t0 = self._t0()
        if t0 is None:
            return
        ok, buf = cv2.imencode(".jpg", handed.frame.image, [cv2.IMWRITE_JPEG_QUALITY, self.config.jpeg_quality])
        if not ok:
            return
        m = handed.measurement
        pose = (m.pose.x_m, m.pose.y_m, m.pose.theta_rad) if m.pose is not None else None
        self.channels.log_frame(buf.tobytes(), ns(handed.handed_s - t0), ns(handed.frame.capture_time_s - t0),
                                m.pixel_uv, pose, m.confidence, handed.frame.index, row)
        self.frames_published += 1

    def close(self) -> None:
        logging.getLogger("host").removeHandler(self._log_handler)
        self._stop.set()
        self._thread.join(timeout=5.0)
        # what is still queued goes out before the server stops (a short run ends within a wake)
        try:
            for row in [self._rows.popleft() for _ in range(len(self._rows))]:
                self.channels.log_step(row)
                self.rows_published += 1
        except Exception as exc:  # noqa: BLE001
            log.error("the last Foxglove messages were not sent: %s", exc)
        self.server.stop()
        if self.rows_seen > self.rows_published:
            log.info("foxglove: published %d of %d steps (the rest dropped to keep up)",
                     self.rows_published, self.rows_seen)


class _Subscriptions:
    """A foxglove ServerListener: a new subscriber to the scene, the camera's pose or its
    calibration gets them on the next wake, not up to ``scene_every_s`` later."""

    FIXED = ("/scene", "/tf", "/camera/calibration")

    def __init__(self, wanted: threading.Event) -> None:
        self.wanted = wanted

    def on_subscribe(self, client, channel) -> None:  # noqa: ANN001 (called on the SDK's thread)
        if channel.topic in self.FIXED:
            self.wanted.set()


class _ForwardWarnings(logging.Handler):
    """The host's warnings and errors (motion held, tracking lost, …) as /events messages."""

    def __init__(self, live: FoxgloveLive) -> None:
        super().__init__(level=logging.WARNING)
        self.live = live

    def emit(self, record: logging.LogRecord) -> None:
        t0 = self.live._t0()
        if t0 is None or record.name.startswith("host.foxglove_bridge"):
            return
        try:
            level = LogLevel.Error if record.levelno >= logging.ERROR else LogLevel.Warning
            self.live.channels.log_event(ns(self.live._now() - t0), record.getMessage(), level, record.name)
        except Exception:  # noqa: BLE001 (a log handler never raises)
            pass
