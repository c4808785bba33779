"""Estimators: q, q̇ and q̈ at each control instant.

:class:`StateFeedbackEstimator` is ``--feedback state``: the plant's true q and ν,
and q̈(t − L) as the backward difference of q̇ over the last period — exactly the
average acceleration that the input held over that period produced, as TDE wants
(eq. (11)).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from host.model import velocity_map


@dataclass(frozen=True)
class StateEstimate:
    t_s: float
    q: np.ndarray
    nu: np.ndarray
    q_dot: np.ndarray
    q_ddot_prev: np.ndarray
    valid: bool = True  # False while the pose is unknown (marker lost)


StateFn = Callable[[], tuple[np.ndarray, np.ndarray]]  # () -> (q, ν), true state now


class StateFeedbackEstimator:
    def __init__(self, state_fn: StateFn, com_offset_m: float) -> None:
        self.state_fn = state_fn
        self.d_m = com_offset_m
        self._prev: tuple[float, np.ndarray] | None = None

    def estimate(self, t_s: float) -> StateEstimate:
        q, nu = self.state_fn()
        q_dot = velocity_map(q[2], self.d_m) @ nu
        if self._prev is None or t_s <= self._prev[0]:
            q_ddot = np.zeros(3)
        else:
            q_ddot = (q_dot - self._prev[1]) / (t_s - self._prev[0])
        self._prev = (t_s, q_dot)
        return StateEstimate(t_s, q.copy(), nu.copy(), q_dot, q_ddot)
