"""The conventional baseline: a kinematic tracking law with wheel-speed output.

Input-output linearisation of the unicycle at the point C (Siciliano et al.,
*Robotics*, §11.6.3): ṗ = J(θ) ν with det J = d, so ν = J⁻¹ (ṗ_d + K e) makes
ė = −K e exactly in the kinematics. The wheel speeds go to the actuation stage,
which turns them into PWM with the motor's steady-state model — what a user of a
common differential-drive stack would run. It knows nothing of the dynamics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from host.control.base import ControlInput, ControlOutput, Vec2
from host.model import RobotGeometry, point_jacobian, wheel_speeds


@dataclass(frozen=True)
class KinematicGains:
    k_position: tuple[float, ...] = (2.0, 2.0)  # K [1/s] on the x, y errors
    max_speed_m_s: float = 0.5  # |v| limit
    max_yaw_rate_rad_s: float = 4.0  # |ω| limit
    # > 0: the law runs its own PI wheel-speed loop and asks for torque, τ = K_s e_ω + K_I ∫e_ω
    # (tuned like the other controllers, docs/controller.md); 0: it asks for wheel speeds
    speed_loop_gain_nm_s: float = 0.0
    speed_loop_integral_nm_per_rad: float = 0.0


class KinematicController:
    name = "kinematic"

    def __init__(self, geometry: RobotGeometry, gains: KinematicGains) -> None:
        if abs(geometry.com_offset_m) < 1e-3:
            raise ValueError("the kinematic law controls a point ahead of the axle (d ≠ 0)")
        self.geometry = geometry
        self.gains = gains
        self._speed_integral = [0.0, 0.0]  # ∫(ω_cmd − ω̂) per wheel [rad]
        self._saturated = False
        self._period_s = 0.0
        self._t_prev: float | None = None

    def step(self, x: ControlInput) -> ControlOutput:
        ref = x.reference
        e = np.asarray(ref.position_m) - np.asarray(x.q[:2])
        p_dot_cmd = np.asarray(ref.velocity_m_s) + np.asarray(self.gains.k_position) * e
        nu = np.linalg.solve(point_jacobian(float(x.q[2]), self.geometry.com_offset_m), p_dot_cmd)
        nu = np.array([np.clip(nu[0], -self.gains.max_speed_m_s, self.gains.max_speed_m_s),
                       np.clip(nu[1], -self.gains.max_yaw_rate_rad_s, self.gains.max_yaw_rate_rad_s)])
        w_cmd = wheel_speeds(nu, self.geometry)
        g = self.gains
        if g.speed_loop_gain_nm_s <= 0:
            return ControlOutput(None, (float(w_cmd[0]), float(w_cmd[1])))
        w_hat = wheel_speeds(x.nu, self.geometry)
        dt = 0.0 if self._t_prev is None else x.t_s - self._t_prev
        self._t_prev = x.t_s
        err = [float(w_cmd[0] - w_hat[0]), float(w_cmd[1] - w_hat[1])]
        if not self._saturated:  # conditional integration: no wind-up against the limit
            self._speed_integral = [i + e * dt for i, e in zip(self._speed_integral, err)]
        tau_r, tau_l = [g.speed_loop_gain_nm_s * e + g.speed_loop_integral_nm_per_rad * i
                        for e, i in zip(err, self._speed_integral)]
        return ControlOutput((tau_r, tau_l))

    def applied(self, torque_nm: Vec2, saturated: bool) -> None:
        self._saturated = saturated
