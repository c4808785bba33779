"""The loop's side of the live view: two observers that only store references.

The control loop calls :meth:`ViewPublisher.on_frame` (every camera frame) and
:meth:`ViewPublisher.on_step` (every control step) on its own thread. They never take a
lock, never allocate more than one small tuple and never wait for the server: the newest
frame is kept in a single slot (overwritten), and the traces go to a bounded ring buffer,
decimated to a rate a chart can use. Everything slow — drawing, JPEG, JSON — happens on
the server's threads, which read these slots when a client asks.

Thread safety rests on CPython's GIL: assigning an attribute, ``deque.append`` and
``deque.copy`` are each one bytecode / one C call, so a reader sees either the old or the
new value, never a torn one, and the loop never waits for the reader.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple, Sequence

from host.interfaces import Frame, PoseMeasurement
from host.runlog import STEP_COLUMNS

COL = {name: i for i, name in enumerate(STEP_COLUMNS)}  # column name -> index in a step row
T, E_X, E_Y = COL["t_s"], COL["e_x_m"], COL["e_y_m"]
DUTY_R, DUTY_L = COL["duty_r"], COL["duty_l"]
K1, K2 = COL["k_hat_1"], COL["k_hat_2"]
MOVING = COL["moving"]


@dataclass(frozen=True)
class PublisherConfig:
    trace_rate_hz: float = 50.0  # a 1 kHz loop gives 20x more points than a chart can show
    trace_capacity: int = 30_000  # ring buffer: 10 minutes at 50 Hz (a few MB at most)

    def __post_init__(self) -> None:
        if self.trace_rate_hz <= 0 or self.trace_capacity < 1:
            raise ValueError("trace_rate_hz must be positive and trace_capacity at least 1")


class TraceSample(NamedTuple):
    seq: int  # 1, 2, ...: clients ask for the samples after the last one they have
    t_s: float
    error_mm: float  # |reference − estimate|
    duty_r: float
    duty_l: float
    k_hat_1: float
    k_hat_2: float
    moving: float


class LatestFrame(NamedTuple):
    frame: Frame
    measurement: PoseMeasurement
    count: int  # frames seen when this one arrived: tells a reader it is new


class ViewPublisher:
    """Receives frames and step rows from the loop; readers take copies on their own threads."""

    def __init__(self, config: PublisherConfig | None = None) -> None:
        self.config = config or PublisherConfig()
        self._trace: deque[TraceSample] = deque(maxlen=self.config.trace_capacity)
        self._trace_dt = 1.0 / self.config.trace_rate_hz
        self._next_trace_t = -math.inf
        self._seq = 0
        self.latest_frame: LatestFrame | None = None
        self.latest_row: Sequence[float] | None = None
        self.frames_seen = 0
        self.steps_seen = 0

    # ------------------------------------------------------------ loop thread
    def on_frame(self, frame: Frame, measurement: PoseMeasurement) -> None:
        """A :data:`host.vision_feed.FrameObserver`: keeps a reference, nothing else."""
        self.frames_seen += 1
        self.latest_frame = LatestFrame(frame, measurement, self.frames_seen)

    def on_step(self, row: Sequence[float]) -> None:
        """A :data:`host.loop.StepObserver`: the newest row, and a trace point every 1/rate s."""
        self.steps_seen += 1
        self.latest_row = row
        t = row[T]
        if t >= self._next_trace_t:
            # step forward from the previous slot (not from t) so a jittery loop keeps the rate
            self._next_trace_t += self._trace_dt
            if self._next_trace_t <= t:  # the first sample, or after a gap
                self._next_trace_t = t + self._trace_dt
            self._seq += 1
            self._trace.append(TraceSample(self._seq, t, math.hypot(row[E_X], row[E_Y]) * 1e3,
                                           row[DUTY_R], row[DUTY_L], row[K1], row[K2], row[MOVING]))

    # ---------------------------------------------------------- reader threads
    def trace_since(self, seq: int) -> list[TraceSample]:
        """The trace samples newer than ``seq`` (all that the ring still holds if ``seq`` is old)."""
        snapshot = self._trace.copy()  # one C call: atomic against the loop's append
        if not snapshot or snapshot[-1].seq <= seq:
            return []
        first = snapshot[0].seq
        start = max(0, seq - first + 1)  # seq numbers are consecutive inside the ring
        return list(itertools.islice(snapshot, start, None))

    @property
    def last_seq(self) -> int:
        return self._seq


def _num(value: float, digits: int = 4) -> float | None:
    """JSON has no NaN: unknown values are null."""
    return round(float(value), digits) if math.isfinite(value) else None


def row_status(row: Sequence[float] | None) -> dict:
    """The numbers the page and the image overlay show, from one step row (JSON-ready)."""
    if row is None:
        return {}
    c = COL
    return {
        "t_s": _num(row[T], 4),  # as the trace's
        "error_mm": _num(math.hypot(row[E_X], row[E_Y]) * 1e3, 2),
        "e_x_mm": _num(row[E_X] * 1e3, 2),
        "e_y_mm": _num(row[E_Y] * 1e3, 2),
        "k_hat": [_num(row[c[f"k_hat_{i}"]]) for i in (1, 2, 3)],
        "duty": [_num(row[DUTY_R], 3), _num(row[DUTY_L], 3)],
        "pose_est": [_num(row[c["x_est_m"]]), _num(row[c["y_est_m"]]), _num(row[c["theta_est_rad"]])],
        "pose_measured": [_num(row[c["x_m"]]), _num(row[c["y_m"]]), _num(row[c["theta_rad"]])],
        "reference": [_num(row[c["x_ref_m"]]), _num(row[c["y_ref_m"]])],
        "latency_ms": _num(row[c["latency_ms"]], 1),
        "moving": bool(row[MOVING] > 0.5),
        "tracking": bool(row[c["tracking"]] > 0.5),
        "armed": bool(row[c["armed"]] > 0.5),
        "saturated": bool(row[c["saturated"]] > 0.5),
    }
