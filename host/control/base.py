"""What every controller takes and gives (one interface, selected with ``--controller``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from host.trajectory import ReferenceSample

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


# Plain tuples of floats, not numpy arrays: these are made every control step, where numpy's
# per-call cost on 2- and 3-vectors would be most of the step (``host bench control``). A law
# that wants matrices makes them (``np.asarray``).
@dataclass(slots=True)
class ControlInput:
    """The estimator's view of the robot at one control instant."""

    t_s: float
    q: Vec3  # [x, y, θ] of point C
    nu: Vec2  # [v, ω]
    q_dot: Vec3  # q̇ = S(q) ν
    q_ddot_prev: Vec3  # q̈ over the last control period (for TDE, eq. (11))
    reference: ReferenceSample


@dataclass(slots=True)
class ControlOutput:
    """A torque request (TDE laws) or a wheel-speed request (kinematic law); (right, left)."""

    torque_nm: Vec2 | None  # [τ_r, τ_l] before the actuator's limits
    wheel_speed_rad_s: Vec2 | None = None  # [ω_r, ω_l]
    sliding_variable: tuple[float, ...] = (0.0, 0.0)  # s, eq. (8): one per controlled axis
    switching_gain: tuple[float, ...] = (0.0, 0.0)  # K̂, eq. (16)


class Controller(Protocol):
    name: str

    def step(self, x: ControlInput) -> ControlOutput:
        """The command for this instant."""

    def applied(self, torque_nm: Vec2, saturated: bool) -> None:
        """The torque the actuator really applies for this command (after limits).

        TDE uses it as U(t − L) (using the request instead would wind the estimate up
        under saturation); the integral and the gain freeze while ``saturated``.
        """
