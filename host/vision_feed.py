"""Frames → pose measurements, with the frame statistics the loop reports.

Joins a :class:`host.interfaces.Camera` to a localiser (``measure(frame)`` → poses) and
counts what a user needs to know: frames seen, dropped (gaps in the source's frame
index: lost in the camera or its driver, or superseded before the loop read them), lost
(marker not found), and the host's processing time per frame.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from host.interfaces import Camera, EndOfStream, Frame, PoseMeasurement
from host.loopstats import LogHistogram
from host.observers import notify

MeasureFn = Callable[[Frame], list[PoseMeasurement]]
# sees every frame with the robot's measurement when it is handed to the estimator (recorder,
# live view): on the loop thread, so it must return quickly; one that raises is switched off
FrameObserver = Callable[[Frame, PoseMeasurement], None]


@dataclass
class FeedStats:
    frames: int = 0
    dropped: int = 0  # source frames we never saw (index gaps)
    not_found: int = 0  # frames where the robot's marker was not found
    # tracking + localisation per frame, in fixed memory (an hour at 30 fps is 10^5 frames)
    processing_ms: LogHistogram = field(default_factory=LogHistogram)
    last_capture_time_s: float | None = None
    last_arrival_wall_s: float | None = None  # perf_counter when the newest frame was taken


class VisionFeed:
    def __init__(self, camera: Camera, measure: MeasureFn, robot: str = "robot") -> None:
        self.camera = camera
        self.measure = measure
        self.robot = robot
        self.stats = FeedStats()
        self._last_index: int | None = None
        self._pending: list[tuple[Frame, list[PoseMeasurement]]] = []
        self.last_measurement: PoseMeasurement | None = None  # the newest, for the run log
        self.ended = False
        self.frame_observers: list[FrameObserver] = []

    def _take(self, frame: Frame) -> None:
        st = self.stats
        st.last_arrival_wall_s = time.perf_counter()
        if self._last_index is not None and frame.index > self._last_index + 1:
            st.dropped += frame.index - self._last_index - 1
        self._last_index = frame.index
        st.frames += 1
        t0 = time.perf_counter()
        found = [m for m in self.measure(frame) if m.robot == self.robot]
        st.processing_ms.add((time.perf_counter() - t0) * 1e3)
        st.last_capture_time_s = frame.capture_time_s
        if not found or found[0].pose is None:
            st.not_found += 1
            found = found or [PoseMeasurement(frame.capture_time_s, None, 0.0, self.robot)]
        self.last_measurement = found[0]
        self._pending.append((frame, found))

    def poll(self) -> list[PoseMeasurement]:
        """Measurements of the frames that arrived since the last call (non-blocking)."""
        try:
            while (frame := self.camera.read(timeout_s=0.0)) is not None:
                self._take(frame)
        except EndOfStream:
            self.ended = True
        pending, self._pending = self._pending, []
        out: list[PoseMeasurement] = []
        for frame, found in pending:
            # observed at the hand-over, not on arrival: a replay then knows which step used it
            if self.frame_observers:
                notify(self.frame_observers, frame, found[0])
            out.extend(found)
        return out

    def wait_frame(self, timeout_s: float) -> bool:
        """Block until a frame arrives (the bench loop is paced by the camera)."""
        try:
            frame = self.camera.read(timeout_s=timeout_s)
        except EndOfStream:
            self.ended = True
            return False
        if frame is None:
            return False
        self._take(frame)
        return True
