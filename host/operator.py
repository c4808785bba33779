"""Operator commands — STOP, ARM and teleop — from the live view or the terminal.

One seam for every way a person can intervene: :class:`OperatorCommands` is a thread-safe
mailbox and state machine that the browser's handler threads and the terminal's key reader
write into, and that the control loop reads once per step (:meth:`OperatorCommands.take`),
before actuation, so an operator's command passes the same rules as the controller's: the
safety holds (link, tracking, speed limit) and the arena margin come first, and teleop goes
through the same :class:`host.actuation.Actuation` (duty limit, saturation, motor model).

Modes::

    auto     the controller drives (the start, and after ARM)
    stopped  zero duty. After STOP it is latched: only ARM leaves it (teleop is refused);
             after a teleop ends (key released, page blurred, heartbeat missing) it is not,
             so the next key press drives again, and ARM hands back to the controller
    teleop   the operator drives, at most ``speed_m_s`` and ``turn_rad_s``, for as long as
             commands keep coming: each one holds for ``hold_s`` (the dead-man), then the
             robot stops by itself

Times are the wall clock (``time.monotonic``): a dead-man is about a person's hand, whatever
speed the simulation runs at.
"""

from __future__ import annotations

import enum
import math
import threading
import time
from dataclasses import dataclass
from typing import Callable


class OperatorMode(enum.Enum):
    AUTO = "auto"
    STOPPED = "stopped"
    TELEOP = "teleop"


# who drove a step, in steps.csv's `driver` column
DRIVER_CONTROLLER, DRIVER_BROWSER, DRIVER_TERMINAL = 0, 1, 2
DRIVER_CODES = {"browser": DRIVER_BROWSER, "terminal": DRIVER_TERMINAL}


@dataclass(frozen=True)
class TeleopLimits:
    speed_m_s: float = 0.15  # forward/backward at full stick
    turn_rad_s: float = 1.5  # turning at full stick
    deadman_s: float = 0.25  # a browser command holds this long: its heartbeat must come sooner

    def __post_init__(self) -> None:
        if not (self.speed_m_s > 0 and self.turn_rad_s > 0 and self.deadman_s > 0) or not all(
                map(math.isfinite, (self.speed_m_s, self.turn_rad_s, self.deadman_s))):
            raise ValueError("teleop limits must be positive and finite")

    def within(self, max_speed_m_s: float) -> "TeleopLimits":
        """These limits, with the speed kept below the loop's own speed stop (``max_speed_m_s``)."""
        if self.speed_m_s < 0.8 * max_speed_m_s:
            return self
        return TeleopLimits(0.8 * max_speed_m_s, self.turn_rad_s, self.deadman_s)


@dataclass(frozen=True, slots=True)
class OperatorDecision:
    """What the loop applies this step."""

    mode: OperatorMode
    source: str  # "browser" / "terminal" (who set the mode); "" at the start
    v_m_s: float = 0.0  # teleop only: body velocity ν = [v, ω]
    w_rad_s: float = 0.0
    events: tuple[str, ...] = ()  # what happened since the previous step, for events.log

    @property
    def driver(self) -> int:
        return DRIVER_CODES.get(self.source, DRIVER_CONTROLLER) if self.mode is OperatorMode.TELEOP else 0


class Refused(Exception):
    """A command that the current mode does not allow (teleop after STOP: press ARM first)."""


class OperatorCommands:
    """The mailbox between the people (browser, terminal) and the loop; every method is thread-safe."""

    def __init__(self, limits: TeleopLimits | None = None, now: Callable[[], float] = time.monotonic) -> None:
        self.limits = limits or TeleopLimits()
        self._now = now
        self._lock = threading.Lock()
        self._mode = OperatorMode.AUTO
        self._latched = False  # stopped by STOP (not by a teleop ending): teleop refused until ARM
        self._source = ""
        self._v = self._w = 0.0
        self._expires_at = -math.inf
        self._events: list[str] = []
        self._arm_consent_at = -math.inf
        self.counts = {"stop": 0, "arm": 0, "teleop": 0, "deadman": 0, "refused": 0}

    # ------------------------------------------------------------- writers
    def stop(self, source: str) -> None:
        """The big red button: zero duty from the next step on, until ARM."""
        with self._lock:
            self.counts["stop"] += 1
            self._arm_consent_at = -math.inf
            if not (self._mode is OperatorMode.STOPPED and self._latched):
                self._events.append(f"operator STOP ({source})")
            self._set(OperatorMode.STOPPED, source)
            self._latched = True

    def arm(self, source: str) -> None:
        """Hand the robot (back) to the controller; also consent to re-arm a firmware that stopped."""
        with self._lock:
            self.counts["arm"] += 1
            self._arm_consent_at = self._now()
            if self._mode is not OperatorMode.AUTO:
                self._events.append(f"operator ARM ({source}): the controller drives")
            self._set(OperatorMode.AUTO, source)
            self._latched = False

    def teleop(self, forward: float, turn: float, source: str, hold_s: float | None = None) -> None:
        """Drive: ``forward`` and ``turn`` in [-1, 1] of the limits (positive: forward, counter-clockwise),
        for ``hold_s`` (default: the dead-man) unless renewed. Raises :class:`Refused` after STOP."""
        if not (math.isfinite(forward) and math.isfinite(turn)):
            raise ValueError("forward and turn must be finite numbers in [-1, 1]")
        lim = self.limits
        hold = lim.deadman_s if hold_s is None else min(max(hold_s, 0.0), 1.0)
        with self._lock:
            if self._mode is OperatorMode.STOPPED and self._latched:
                self.counts["refused"] += 1
                raise Refused("stopped: press ARM before driving again")
            self.counts["teleop"] += 1
            if self._mode is not OperatorMode.TELEOP or self._source != source:
                self._events.append(f"teleop ({source}): the operator drives")
            self._set(OperatorMode.TELEOP, source)
            self._v = max(-1.0, min(1.0, forward)) * lim.speed_m_s
            self._w = max(-1.0, min(1.0, turn)) * lim.turn_rad_s
            self._expires_at = self._now() + hold

    def release(self, source: str, why: str = "released") -> None:
        """The key is up, the stick let go, or the page lost focus: stop now (not latched)."""
        with self._lock:
            if self._mode is OperatorMode.TELEOP and self._source == source:
                self._events.append(f"teleop ({source}) {why}: stopped")
                self._set(OperatorMode.STOPPED, source)

    def consume_arm_consent(self, within_s: float = 2.0) -> bool:
        """True once after an ARM in the last ``within_s``: the bench's re-arm question is answered."""
        with self._lock:
            fresh = self._now() - self._arm_consent_at <= within_s
            self._arm_consent_at = -math.inf
            return fresh

    # --------------------------------------------------------------- reader
    def take(self) -> OperatorDecision:
        """The loop's read, once per step: the mode now (a stale teleop has become a stop)."""
        with self._lock:
            if self._mode is OperatorMode.TELEOP and self._now() > self._expires_at:
                self.counts["deadman"] += 1
                self._events.append(f"teleop ({self._source}): no command for {self.limits.deadman_s * 1e3:.0f} ms "
                                    "(dead-man): stopped")
                self._set(OperatorMode.STOPPED, self._source)
            events, self._events = tuple(self._events), []
            return OperatorDecision(self._mode, self._source, self._v, self._w, events)

    def snapshot(self) -> dict:
        """For /state.json."""
        with self._lock:
            return {"mode": self._mode.value, "by": self._source, "latched": self._latched,
                    "limits": {"speed_m_s": self.limits.speed_m_s, "turn_rad_s": self.limits.turn_rad_s,
                               "deadman_ms": round(self.limits.deadman_s * 1e3)},
                    "counts": dict(self.counts)}

    def _set(self, mode: OperatorMode, source: str) -> None:
        self._mode, self._source = mode, source
        if mode is not OperatorMode.TELEOP:
            self._v = self._w = 0.0
            self._expires_at = -math.inf
