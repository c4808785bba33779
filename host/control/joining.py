"""A reference that joins the path from where the robot is (a documented deviation from the paper).

The paper starts the robot 1 m off a reference moving at 2 m/s: the first instants ask for
accelerations no actuator has, the loop saturates, and the integral and the adaptive gain
wind up against the limit. Here the controller tracks, instead of the path p_d(t),

    p_j(t) = p_d(t) + (1 − σ(t/T_j)) (a + b t),   a = p(0) − p_d(0),  b = ṗ(0) − ṗ_d(0)

with σ the quintic smoothstep (σ = σ' = σ'' = 0 at 0, σ = 1 and σ' = σ'' = 0 at 1): it starts
at the robot's position and velocity, and is the path itself from T_j on. The error the
metrics measure stays the one against p_d. ``join_s: 0`` is the paper's start.
A fresh controller (after a hold) joins again from where the robot then is.
"""

from __future__ import annotations

from host.control.base import ControlInput, ControlOutput, Controller, Vec2
from host.trajectory import ReferenceSample


def smoothstep5(u: float) -> tuple[float, float, float]:
    """σ(u), σ'(u), σ''(u) of the quintic 10u³ − 15u⁴ + 6u⁵ (clamped to [0, 1])."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    u2 = u * u
    return (u2 * u * (10.0 - 15.0 * u + 6.0 * u2), 30.0 * u2 * (1.0 - u) ** 2, 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u))


class JoiningController:
    """Wraps a controller: the reference it sees joins the path over ``join_s`` seconds."""

    def __init__(self, inner: Controller, join_s: float) -> None:
        if join_s <= 0:
            raise ValueError("join_s must be positive")
        self.inner = inner
        self.name = inner.name
        self.join_s = join_s
        self._t0: float | None = None
        self._a = (0.0, 0.0)
        self._b = (0.0, 0.0)

    def __getattr__(self, item: str):  # the inner controller's state (law, tde_estimate) for tests and logs
        return getattr(self.inner, item)

    def step(self, x: ControlInput) -> ControlOutput:
        ref = x.reference
        px, py = ref.position_m
        vx, vy = ref.velocity_m_s
        if self._t0 is None:
            self._t0 = x.t_s
            self._a = (x.q[0] - px, x.q[1] - py)
            self._b = (x.q_dot[0] - vx, x.q_dot[1] - vy)
        tau = x.t_s - self._t0
        if tau < self.join_s:
            T = self.join_s
            sg, dsg, ddsg = smoothstep5(tau / T)
            w, dw, ddw = 1.0 - sg, -dsg / T, -ddsg / (T * T)
            (ax, ay), (bx, by) = self._a, self._b
            ox, oy = ax + bx * tau, ay + by * tau  # the offset's line, a + b t
            ref = ReferenceSample(
                (px + w * ox, py + w * oy),
                (vx + dw * ox + w * bx, vy + dw * oy + w * by),
                (ref.acceleration_m_s2[0] + ddw * ox + 2 * dw * bx, ref.acceleration_m_s2[1] + ddw * oy + 2 * dw * by),
                ref.heading_rad, ref.heading_rate_rad_s, ref.heading_accel_rad_s2)
            x = ControlInput(x.t_s, x.q, x.nu, x.q_dot, x.q_ddot_prev, ref)
        return self.inner.step(x)

    def applied(self, torque_nm: Vec2, saturated: bool) -> None:
        self.inner.applied(torque_nm, saturated)
