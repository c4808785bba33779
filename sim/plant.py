"""The paper's robot dynamics, eqs. (1)–(4), integrated in the reduced coordinates ν.

Integrating ν = [v, ω] with q̇ = S(q) ν keeps the constraint A(q) q̇ = 0 exact by
construction (to rounding). Reduced model (DESIGN.md §2; Sᵀ(M Ṡ + C S) ν = 0 here):

    diag(m, I − m d²) ν̇ = SᵀB (τ − τ_friction) − Sᵀ τ_d

The actuator turns duty into wheel torque: an ideal torque drive with saturation
(the paper) or a DC gear motor with back-EMF, driver dead band and 8-bit PWM.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from host.interfaces import Pose2D
from host.model import RobotProfile, reduced_inertia, reduced_input_matrix, velocity_map

Disturbance = Callable[[float, tuple[float, float, float]], tuple[float, float, float]]  # (t, q) -> τ_d [N, N, N·m]


def no_disturbance(t_s: float, q) -> tuple[float, float, float]:
    return (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PaperDisturbance:
    """Section 4's τ_d = [6 sin t, 6 sin t]ᵀ, read as a generalised force on x and y [N].

    The paper's 2-vector sits in a 3-vector slot; we put it on x and y (no moment),
    the same for every controller compared (docs/controller.md).
    """

    amplitude_n: float = 6.0
    rate_rad_s: float = 1.0

    def __call__(self, t_s: float, q) -> tuple[float, float, float]:
        f = self.amplitude_n * math.sin(self.rate_rad_s * t_s)
        return (f, f, 0.0)


# RK4 on ν̇ = −λ ν is accurate to 0.05 % per step at hλ = 0.5 (and unstable beyond 2.8)
STIFFNESS_STEP = 0.5


def stable_step_s(profile: RobotProfile) -> float:
    """The longest RK4 step that resolves the drive's fastest mode, h λ_max ≤ 0.5.

    Near standstill the smoothed Coulomb term is a viscous one of slope 20 c (plus the viscous
    friction and, for a DC motor, the back-EMF damping η k_e²/R), per wheel. In ν that gives
    λ_v = 2 slope / (r² m) and λ_ω = 2 slope L² / (r² (I − m d²)). A longer step than this
    leaves ω at a false equilibrium (RK4's amplification factor reaches −1) instead of at rest.
    """
    g, f = profile.geometry, profile.friction
    slope = f.viscous_nm_s_per_rad + 20.0 * f.coulomb_nm
    m = profile.actuator.motor if profile.actuator.kind == "dc_motor" else None
    if m is not None:
        slope += m.gear_efficiency * m.back_emf_v_s_per_rad ** 2 / m.resistance_ohm
    r2 = g.wheel_radius_m ** 2
    lam = max(2 * slope / (r2 * g.mass_kg),
              2 * slope * g.half_track_m ** 2 / (r2 * (g.inertia_kg_m2 - g.mass_kg * g.com_offset_m ** 2)))
    return STIFFNESS_STEP / lam if lam > 0 else math.inf


@dataclass(frozen=True)
class ShapedDisturbance:
    """A test disturbance on x and y (and a moment), for robustness sweeps: ``square`` (±A,
    period 2π/rate), ``step`` (A from ``start_s`` on) or ``pulse`` (A for ``width_s`` every 2π/rate)."""

    kind: str
    amplitude_n: float = 6.0
    rate_rad_s: float = 1.0
    start_s: float = 0.0
    width_s: float = 0.2
    moment_nm: float = 0.0

    def __call__(self, t_s: float, q: np.ndarray) -> tuple[float, float, float]:
        a, period = self.amplitude_n, 2 * math.pi / self.rate_rad_s
        if t_s < self.start_s:
            return (0.0, 0.0, 0.0)
        if self.kind == "square":
            f = a if math.sin(self.rate_rad_s * t_s) >= 0 else -a
        elif self.kind == "step":
            f = a
        else:  # pulse
            f = a if (t_s - self.start_s) % period < self.width_s else 0.0
        return (f, f, self.moment_nm * (f / a if a else 1.0))


_POSES_PER_CALL = 64  # integration steps a plant_advance call reports at most


class Plant:
    """Ground truth of the simulated robot."""

    def __init__(self, profile: RobotProfile, q0: np.ndarray, nu0: np.ndarray | None = None,
                 disturbance: Disturbance = no_disturbance, max_step_s: float = 1e-3,
                 history_s: float = 2.0, native: bool | None = None) -> None:
        """``native``: the compiled RK4 step (sim/native) when True, the Python one when False;
        None takes the compiled one when it is built and can model ``disturbance``."""
        g = profile.geometry
        self.profile = profile
        q = [float(v) for v in np.asarray(q0, float)]
        nu = [0.0, 0.0] if nu0 is None else [float(v) for v in np.asarray(nu0, float)]
        self._x = (q[0], q[1], q[2], nu[0], nu[1])  # [x, y, θ, v, ω]: plain floats, the step's state
        self.t_s = 0.0
        self.disturbance = disturbance
        self.max_step_s = max_step_s
        self._m_nu_inv = np.linalg.inv(reduced_inertia(g.mass_kg, g.inertia_kg_m2, g.com_offset_m))
        self._b_nu = reduced_input_matrix(g)
        f = profile.friction
        m = profile.actuator.motor if profile.actuator.kind == "dc_motor" else None
        self._motor = None if m is None else (
            (1 << m.pwm_bits) - 1, m.supply_v, m.driver_drop_v, m.back_emf_v_s_per_rad,
            m.gear_efficiency * m.back_emf_v_s_per_rad / m.resistance_ohm, g.wheel_radius_m, g.half_track_m)
        self._consts = (g.wheel_radius_m, g.half_track_m, g.com_offset_m, f.viscous_nm_s_per_rad,
                        f.coulomb_nm, float(self._m_nu_inv[0, 0]), float(self._m_nu_inv[1, 1]))
        self._history: deque[tuple[float, tuple[float, float, float]]] = deque(
            maxlen=max(16, int(history_s / max_step_s) + 2))
        self._history.append((0.0, self._x[:3]))
        self._last_torque = (0.0, 0.0)
        self.stable_step_s = stable_step_s(profile)
        self._native = self._compiled_step() if native is not False else None
        if native and self._native is None:
            raise RuntimeError("the compiled plant step is not available (build it with 'make setup') "
                               "or cannot model this disturbance")
        self.native = self._native is not None

    def _compiled_step(self):
        """(plant_advance, params, state, torque, time, poses, unpack) of the compiled step, or
        None (not built, or a disturbance the C step does not know: those run in Python). The
        C state buffer always holds ``_x`` (:meth:`_set_state`)."""
        from sim import native

        mod = native.load()
        dist = self.disturbance
        if mod is None or not (dist is no_disturbance or type(dist) is PaperDisturbance):
            return None
        ffi = mod.ffi
        p = ffi.new("plant_params_t *")
        (p.wheel_radius_m, p.half_track_m, p.com_offset_m, p.viscous, p.coulomb, p.inv_m,
         p.inv_j) = self._consts
        if self._motor is None:
            p.dc_motor, p.torque_limit_nm = 0, self.profile.actuator.torque_limit_nm
        else:
            p.dc_motor = 1
            (p.pwm_levels, p.supply_v, p.driver_drop_v, p.k_e, p.gain, p.motor_wheel_radius_m,
             p.motor_half_track_m) = self._motor
        if type(dist) is PaperDisturbance:
            p.paper_disturbance, p.dist_amplitude_n, p.dist_rate_rad_s = 1, dist.amplitude_n, dist.rate_rad_s
        state = ffi.new("double[5]", self._x)
        return (mod.lib.plant_advance, p, state, ffi.new("double[2]"), ffi.new("double[1]"),
                ffi.new(f"double[{4 * _POSES_PER_CALL}]"), ffi.unpack)

    # ------------------------------------------------------------------ state
    @property
    def q(self) -> np.ndarray:
        """[x, y, θ] of point C (a fresh array)."""
        return np.array(self._x[:3])

    @q.setter
    def q(self, value: np.ndarray) -> None:
        x, y, th = (float(v) for v in value)
        self._set_state((x, y, th, self._x[3], self._x[4]))

    @property
    def nu(self) -> np.ndarray:
        """[v, ω] (a fresh array)."""
        return np.array(self._x[3:])

    @nu.setter
    def nu(self, value: np.ndarray) -> None:
        v, w = (float(u) for u in value)
        self._set_state((*self._x[:3], v, w))

    def _set_state(self, x: tuple[float, float, float, float, float]) -> None:
        self._x = x
        if self._native is not None:
            self._native[2][0:5] = x

    def state(self) -> tuple[float, float, float, float, float]:
        """(x, y, θ, v, ω) as floats: what the loop's state feedback reads each step."""
        return self._x

    # ---------------------------------------------------------------- physics
    # Scalar arithmetic on purpose: these run four times per step, and numpy's per-call
    # overhead on 2-vectors would dominate (host bench control measures the plant step).
    def wheel_torque_nm(self, duty: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """Torque the actuator delivers at each wheel for this duty (before friction)."""
        return np.array(self._wheel_torque(float(duty[0]), float(duty[1]), float(nu[0]), float(nu[1])))

    def _wheel_torque(self, duty_r: float, duty_l: float, v: float, w: float) -> tuple[float, float]:
        duty_r, duty_l = max(-1.0, min(1.0, duty_r)), max(-1.0, min(1.0, duty_l))
        if self._motor is None:
            limit = self.profile.actuator.torque_limit_nm
            return duty_r * limit, duty_l * limit
        levels, supply, drop, k_e, gain, r, half_track = self._motor
        speed_r, speed_l = (v + half_track * w) / r, (v - half_track * w) / r
        duty_r, duty_l = round(duty_r * levels) / levels, round(duty_l * levels) / levels  # 8-bit PWM
        # the bridge drops a fixed voltage while conducting: a dead band in duty
        volts_r = math.copysign(max(0.0, abs(duty_r) * supply - drop), duty_r)
        volts_l = math.copysign(max(0.0, abs(duty_l) * supply - drop), duty_l)
        # i = (V − k_e ω)/R, τ = η k_e i  (gain = η k_e / R)
        return gain * (volts_r - k_e * speed_r), gain * (volts_l - k_e * speed_l)

    def _rates(self, theta: float, v: float, w: float, tau_r: float, tau_l: float,
               dist: tuple[float, float, float]) -> tuple[float, float, float, float, float]:
        """(ẋ, ẏ, θ̇, v̇, ω̇) at one instant, for wheel torques τ and the disturbance τ_d."""
        r, half_track, d, visc, coul, inv_m, inv_j = self._consts
        wr = (v + half_track * w) / r
        wl = (v - half_track * w) / r
        # Coulomb friction smoothed over 0.05 rad/s so the integrator stays non-stiff
        net_r = tau_r - visc * wr - coul * math.tanh(wr * 20.0)
        net_l = tau_l - visc * wl - coul * math.tanh(wl * 20.0)
        c, s = math.cos(theta), math.sin(theta)
        fx, fy, mz = dist
        # diag(m, I − m d²) ν̇ = SᵀB τ_net − Sᵀ τ_d
        force = (net_r + net_l) / r - (c * fx + s * fy)
        moment = half_track * (net_r - net_l) / r - (d * (c * fy - s * fx) + mz)
        return (v * c - d * s * w, v * s + d * c * w, w, force * inv_m, moment * inv_j)

    def derivatives(self, t_s: float, q: np.ndarray, nu: np.ndarray, duty: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q̇, ν̇, τ) at one instant."""
        v, w = float(nu[0]), float(nu[1])
        tau = self._wheel_torque(float(duty[0]), float(duty[1]), v, w)
        r = self._rates(float(q[2]), v, w, *tau, self.disturbance(t_s, q))
        return np.array(r[:3]), np.array(r[3:5]), np.array(tau)

    def advance(self, t_to_s: float, duty) -> None:
        """Integrate to ``t_to_s`` with the duty held (zero-order hold): steps of at most
        ``max_step_s``, each cut into as many RK4 sub-steps as the friction's stiffness needs
        (``stable_step_s``); every sub-step is one call of :meth:`rk4_step`, compiled when built."""
        dr, dl = float(duty[0]), float(duty[1])
        t = self.t_s
        if not t < t_to_s - 1e-12:
            self._last_torque = self._wheel_torque(dr, dl, self._x[3], self._x[4])
            return
        hist, max_step, stable = self._history, self.max_step_s, self.stable_step_s
        if self._native is not None:  # the same loop in C (plant_advance), one call
            advance, params, state, torque, t_io, poses, unpack = self._native
            t_io[0] = t
            while t < t_to_s - 1e-12:
                k = advance(params, state, t_io, t_to_s, max_step, stable, dr, dl, torque, poses, _POSES_PER_CALL)
                p = unpack(poses, 4 * k)
                for i in range(0, 4 * k, 4):
                    hist.append((p[i], (p[i + 1], p[i + 2], p[i + 3])))
                t = t_io[0]
            self._x = tuple(unpack(state, 5))
            self._last_torque = (torque[0], torque[1])
        else:
            x = self._x
            while t < t_to_s - 1e-12:
                h = min(max_step, t_to_s - t)
                n = max(1, math.ceil(h / stable - 1e-9))
                hs = h / n
                x, tau = self.rk4_step(x, t, hs, dr, dl)
                for i in range(1, n):
                    x, _ = self.rk4_step(x, t + i * hs, hs, dr, dl)
                t += h
                hist.append((t, x[:3]))
            self._x = x
            self._last_torque = tau
        self.t_s = t

    def rk4_step(self, x: tuple[float, float, float, float, float], t: float, h: float, duty_r: float,
                 duty_l: float) -> tuple[tuple[float, float, float, float, float], tuple[float, float]]:
        """One classic RK4 step of (x, y, θ, v, ω) over ``h`` from ``t``, the duty held; returns
        the new state and the wheel torques at the step's start. The reference for the compiled
        step (sim/native/plant_step.c: the same operations in the same order)."""
        x0, y0, th, v, w = x
        rates, torque, dist = self._rates, self._wheel_torque, self.disturbance
        q = x[:3]
        d0, d_mid, d1 = dist(t, q), dist(t + h / 2, q), dist(t + h, q)
        tau1 = torque(duty_r, duty_l, v, w)
        k1 = rates(th, v, w, *tau1, d0)
        v2, w2 = v + h / 2 * k1[3], w + h / 2 * k1[4]
        k2 = rates(th + h / 2 * k1[2], v2, w2, *torque(duty_r, duty_l, v2, w2), d_mid)
        v3, w3 = v + h / 2 * k2[3], w + h / 2 * k2[4]
        k3 = rates(th + h / 2 * k2[2], v3, w3, *torque(duty_r, duty_l, v3, w3), d_mid)
        v4, w4 = v + h * k3[3], w + h * k3[4]
        k4 = rates(th + h * k3[2], v4, w4, *torque(duty_r, duty_l, v4, w4), d1)
        return ((x0 + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
                 y0 + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
                 th + h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]),
                 v + h / 6 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3]),
                 w + h / 6 * (k1[4] + 2 * k2[4] + 2 * k3[4] + k4[4])), tau1)

    @property
    def last_torque_nm(self) -> np.ndarray:
        """Wheel torques at the start of the last integration step."""
        return np.array(self._last_torque)

    # ------------------------------------------------------------- observers
    @property
    def q_dot(self) -> np.ndarray:
        return velocity_map(self._x[2], self.profile.geometry.com_offset_m) @ self.nu

    def pose(self) -> Pose2D:
        return Pose2D(*self._x[:3])

    def pose_at(self, t_s: float) -> Pose2D:
        """True pose at a recent time (linear interpolation of the integrator's steps)."""
        hist = self._history
        if t_s >= hist[-1][0]:
            q = hist[-1][1]
        elif t_s <= hist[0][0]:
            q = hist[0][1]
        else:
            i = len(hist) - 1
            while hist[i - 1][0] > t_s:  # recent times are asked for: search from the end
                i -= 1
            (t0, q0), (t1, q1) = hist[i - 1], hist[i]
            w = (t_s - t0) / (t1 - t0)
            # θ is unwrapped in the integrator: safe to interpolate
            q = tuple(a + w * (b - a) for a, b in zip(q0, q1))
        return Pose2D(q[0], q[1], q[2])
