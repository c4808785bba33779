"""The paper's robot dynamics, eqs. (1)–(4), integrated in the reduced coordinates ν.

Integrating ν = [v, ω] with q̇ = S(q) ν keeps the constraint A(q) q̇ = 0 exact by
construction (to rounding). Reduced model (DESIGN.md §2; Sᵀ(M Ṡ + C S) ν = 0 here):

    diag(m, I − m d²) ν̇ = SᵀB (τ − τ_friction) − Sᵀ τ_d

The actuator turns duty into wheel torque: an ideal torque drive with saturation
(the paper) or a DC gear motor with back-EMF, driver dead band and 8-bit PWM.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from host.interfaces import Pose2D
from host.model import (RobotProfile, reduced_inertia, reduced_input_matrix, velocity_map,
                        wheel_speeds)

Disturbance = Callable[[float, np.ndarray], np.ndarray]  # (t, q) -> generalised force τ_d (3)


def no_disturbance(t_s: float, q: np.ndarray) -> np.ndarray:
    return np.zeros(3)


@dataclass(frozen=True)
class PaperDisturbance:
    """Section 4's τ_d = [6 sin t, 6 sin t]ᵀ, read as a generalised force on x and y [N].

    The paper's 2-vector sits in a 3-vector slot; we put it on x and y (no moment),
    the same for every controller compared (docs/controller.md).
    """

    amplitude_n: float = 6.0
    rate_rad_s: float = 1.0

    def __call__(self, t_s: float, q: np.ndarray) -> np.ndarray:
        f = self.amplitude_n * np.sin(self.rate_rad_s * t_s)
        return np.array([f, f, 0.0])


class Plant:
    """Ground truth of the simulated robot."""

    def __init__(self, profile: RobotProfile, q0: np.ndarray, nu0: np.ndarray | None = None,
                 disturbance: Disturbance = no_disturbance, max_step_s: float = 1e-3,
                 history_s: float = 2.0) -> None:
        g = profile.geometry
        self.profile = profile
        self.q = np.asarray(q0, float).copy()
        self.nu = np.zeros(2) if nu0 is None else np.asarray(nu0, float).copy()
        self.t_s = 0.0
        self.disturbance = disturbance
        self.max_step_s = max_step_s
        self._m_nu_inv = np.linalg.inv(reduced_inertia(g.mass_kg, g.inertia_kg_m2, g.com_offset_m))
        self._b_nu = reduced_input_matrix(g)
        self._history: deque[tuple[float, np.ndarray]] = deque(maxlen=max(16, int(history_s / max_step_s) + 2))
        self._history.append((0.0, self.q.copy()))
        self.last_torque_nm = np.zeros(2)

    # ---------------------------------------------------------------- physics
    def wheel_torque_nm(self, duty: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """Torque the actuator delivers at each wheel for this duty (before friction)."""
        act = self.profile.actuator
        duty = np.clip(np.asarray(duty, float), -1.0, 1.0)
        if act.kind == "torque":
            return duty * act.torque_limit_nm
        motor = act.motor
        assert motor is not None
        levels = (1 << motor.pwm_bits) - 1
        duty = np.round(duty * levels) / levels  # the firmware's 8-bit compare register
        return motor.wheel_torque_nm(duty, wheel_speeds(nu, self.profile.geometry))

    def _friction_nm(self, nu: np.ndarray) -> np.ndarray:
        f = self.profile.friction
        w = wheel_speeds(nu, self.profile.geometry)
        # Coulomb friction smoothed over 0.05 rad/s so the integrator stays non-stiff
        return f.viscous_nm_s_per_rad * w + f.coulomb_nm * np.tanh(w / 0.05)

    def derivatives(self, t_s: float, q: np.ndarray, nu: np.ndarray, duty: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q̇, ν̇, τ) at one instant."""
        torque = self.wheel_torque_nm(duty, nu)
        s_map = velocity_map(q[2], self.profile.geometry.com_offset_m)
        generalised = self._b_nu @ (torque - self._friction_nm(nu)) - s_map.T @ self.disturbance(t_s, q)
        return s_map @ nu, self._m_nu_inv @ generalised, torque

    def advance(self, t_to_s: float, duty: np.ndarray) -> None:
        """Integrate to ``t_to_s`` with the duty held (zero-order hold), classic RK4."""
        duty = np.asarray(duty, float)
        while self.t_s < t_to_s - 1e-12:
            h = min(self.max_step_s, t_to_s - self.t_s)
            t, q, nu = self.t_s, self.q, self.nu
            k1q, k1n, tau = self.derivatives(t, q, nu, duty)
            k2q, k2n, _ = self.derivatives(t + h / 2, q + h / 2 * k1q, nu + h / 2 * k1n, duty)
            k3q, k3n, _ = self.derivatives(t + h / 2, q + h / 2 * k2q, nu + h / 2 * k2n, duty)
            k4q, k4n, _ = self.derivatives(t + h, q + h * k3q, nu + h * k3n, duty)
            self.q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            self.nu = nu + h / 6 * (k1n + 2 * k2n + 2 * k3n + k4n)
            self.t_s = t + h
            self.last_torque_nm = tau
            self._history.append((self.t_s, self.q.copy()))

    # ------------------------------------------------------------- observers
    @property
    def q_dot(self) -> np.ndarray:
        return velocity_map(self.q[2], self.profile.geometry.com_offset_m) @ self.nu

    def pose(self) -> Pose2D:
        return Pose2D(float(self.q[0]), float(self.q[1]), float(self.q[2]))

    def pose_at(self, t_s: float) -> Pose2D:
        """True pose at a recent time (linear interpolation of the integrator's steps)."""
        hist = self._history
        if t_s >= hist[-1][0]:
            q = hist[-1][1]
        elif t_s <= hist[0][0]:
            q = hist[0][1]
        else:
            times = [h[0] for h in hist]
            i = int(np.searchsorted(times, t_s))
            (t0, q0), (t1, q1) = hist[i - 1], hist[i]
            w = (t_s - t0) / (t1 - t0)
            q = q0 + w * (q1 - q0)  # θ is unwrapped in the integrator: safe to interpolate
        return Pose2D(float(q[0]), float(q[1]), float(q[2]))
