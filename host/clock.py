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

    def __init__(self, start_s: float = 0.0, max_step_s: float | None = None,
                 wall_speed: float | None = None) -> None:
        self._t = float(start_s)
        # ``wall_speed``: never run ahead of the wall clock × this factor (1 = real time, for a
        # user watching the live view); None runs as fast as the host can
        self.wall_speed = wall_speed
        self._wall0 = time.monotonic()
        self._t_wall0 = self._t
        self._hooks: list[AdvanceHook] = []
        # long sleeps are cut into steps, so that (say) a firmware registered before the plant
        # switches its outputs within one step of a command, not one control period later
        self.max_step_s = max_step_s

    def on_advance(self, hook: AdvanceHook) -> None:
        self._hooks.append(hook)

    def now_s(self) -> float:
        return self._t

    def sleep_until(self, t_s: float) -> None:
        target = float(t_s)
        while self._t < target:
            step_end = target
            if self.max_step_s is not None and target - self._t > self.max_step_s * (1 + 1e-9):
                step_end = self._t + self.max_step_s  # (a rounding-sized remainder is not a step)
            t_from, self._t = self._t, step_end
            for hook in self._hooks:
                hook(t_from, self._t)
        if self.wall_speed:
            ahead = self._wall0 + (self._t - self._t_wall0) / self.wall_speed - time.monotonic()
            if ahead > 0:
                time.sleep(ahead)
