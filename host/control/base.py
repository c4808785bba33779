"""What every controller takes and gives (one interface, selected with ``--controller``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from host.trajectory import ReferenceSample


@dataclass(frozen=True)
class ControlInput:
    """The estimator's view of the robot at one control instant."""

    t_s: float
    q: np.ndarray  # [x, y, θ] of point C
    nu: np.ndarray  # [v, ω]
    q_dot: np.ndarray  # q̇ = S(q) ν
    q_ddot_prev: np.ndarray  # q̈ over the last control period (for TDE, eq. (11))
    reference: ReferenceSample


@dataclass(frozen=True)
class ControlOutput:
    """A torque request (TDE laws) or a wheel-speed request (kinematic law)."""

    torque_nm: np.ndarray | None  # [τ_r, τ_l] before the actuator's limits
    wheel_speed_rad_s: np.ndarray | None = None  # [ω_r, ω_l]
    sliding_variable: np.ndarray = field(default_factory=lambda: np.zeros(2))  # s, eq. (8)
    switching_gain: np.ndarray = field(default_factory=lambda: np.zeros(2))  # K̂, eq. (16)


class Controller(Protocol):
    name: str

    def step(self, x: ControlInput) -> ControlOutput:
        """The command for this instant."""

    def applied(self, torque_nm: np.ndarray, saturated: bool) -> None:
        """The torque the actuator really applies for this command (after limits).

        TDE uses it as U(t − L) (using the request instead would wind the estimate up
        under saturation); the integral and the gain freeze while ``saturated``.
        """
