"""Wall and virtual clocks (see :class:`host.interfaces.Clock`)."""

from __future__ import annotations

import time
from typing import Callable


class WallClock:
    """Monotonic wall clock, for the bench."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now_s(self) -> float:
        return time.monotonic() - self._t0

    def sleep_until(self, t_s: float) -> None:
        dt = t_s - self.now_s()
        if dt > 0:
            time.sleep(dt)


AdvanceHook = Callable[[float, float], None]


class VirtualClock:
    """Deterministic clock for the simulator: ``sleep_until`` advances the world.

    Hooks registered with :meth:`on_advance` are called as ``hook(t_from, t_to)``
    in registration order every time the clock moves, so the plant integrates,
    the software camera renders and the simulated firmware runs its timers.
    """

    def __init__(self, start_s: float = 0.0) -> None:
        self._t = float(start_s)
        self._hooks: list[AdvanceHook] = []

    def on_advance(self, hook: AdvanceHook) -> None:
        self._hooks.append(hook)

    def now_s(self) -> float:
        return self._t

    def sleep_until(self, t_s: float) -> None:
        if t_s <= self._t:
            return
        t_from, self._t = self._t, float(t_s)
        for hook in self._hooks:
            hook(t_from, self._t)
