"""Time-delay-estimation sliding-mode control, eqs. (8)–(17) of the paper.

One law, :class:`TdeSlidingLaw`, works on an n-dimensional output y with
ÿ = Ḡ(q) u + h (h unknown), in acceleration units:

    s     = ė + K_D e + K_P ∫e                              eq. (8)
    ĥ(t)  = ÿ(t−L) − Ḡ(t−L) u(t−L)                          eq. (11)
    a     = ÿ_d + K_D ė + K_P e + K̂ sgn(s) + Λ s − ĥ         eqs. (12), (15)
    u     = Ḡ(q)⁻¹ a

Λ s is our one addition to the law (``reaching_rate_per_s``; Λ = 0 is the paper's):
with exact TDE the closed loop is ṡ = −K̂ sgn(s) − Λ s − ε, so without it the reaching
phase runs at the switching gain alone, which the discrete-time ceiling K̂ ≤ δ/(2 T_s)
keeps small (s(0) ≈ 100 would take 13 s at 7.5 m/s²). It adds −Λ sᵀs to V̇ of eq. (22),
so the proof of Theorem 1 still holds. Multiplying by M̄ gives the paper's U(t) = U(t−L) − M̄ q̈(t−L) + M̄[…] + M̄ K̂ sgn(s).
Two ways of applying it to a robot with two inputs (docs/controller.md):

* :class:`TdeOutputController` (``tde-asmc``, ``tde-smc``): y = p = (x, y) of point C,
  Ḡ = J(θ) M̄_ν⁻¹, τ = (SᵀB)⁻¹ u. Square and invertible (det J = d ≠ 0): the paper's
  proof carries over to 2-D. Heading is the stable internal dynamics in forward motion.
* :class:`LiteralController` (``literal``): y = q (3-D) as printed, τ = B⁺ U (least
  squares), which discards the part of U outside the range of B: an ablation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from host.control.adaptive_gain import AdaptiveGainConfig, AdaptiveSwitchingGain
from host.control.base import ControlInput, ControlOutput, Vec2
from host.model import RobotGeometry, input_matrix, reduced_input_matrix, wrap_angle


@dataclass(frozen=True)
class TdeGains:
    """Gains of eqs. (8), (15), (16); triples are the paper's (x, y, θ) diagonals."""

    nominal_inertia: tuple[float, ...]  # M̄ = diag(·) [kg, kg, kg·m²]
    k_p: tuple[float, ...]  # K_P [1/s²]
    k_d: tuple[float, ...]  # K_D [1/s]
    adapt_rate: tuple[float, ...]  # a
    adapt_offset: tuple[float, ...]  # b
    band: float  # δ [m/s]
    switching_gain: tuple[float, ...]  # constant K for tde-smc [m/s²]
    initial_gain: tuple[float, ...] = (0.0, 0.0, 0.0)  # K̂(0), clipped to the floor
    gain_min: float = 0.05  # floor of K̂ [m/s²]
    gain_max: float | None = None  # ceiling of K̂; None = 0.5 δ / T_s (band argument)
    boundary_layer: float = 0.0  # φ > 0 replaces sgn(s) by sat(s/φ); 0 = the paper's sgn
    integral_limit: float = 1.0  # |∫e| clamp [m·s]
    reaching_rate_per_s: float = 0.0  # Λ: proportional reaching term (0 = the paper's law)
    noise_band_factor: float = 0.0  # κ > 0: the band is max(δ, κ σ̂_s), σ̂_s the measured noise of s (0 = the paper's δ)
    noise_window_s: float = 0.5  # time constant of the σ̂_s estimate
    tde_filter_s: float = 0.0  # τ_f > 0: ĥ of eq. (11) through a first-order low-pass (0 = the paper's raw ĥ)

    def ceiling(self, period_s: float) -> float:
        return self.gain_max if self.gain_max is not None else 0.5 * self.band / period_s


class ConstantSwitchingGain:
    """K̂ ≡ K: the SMC+TDE comparison of the paper (its reference [21])."""

    def __init__(self, gain) -> None:
        self._k = [float(v) for v in gain]

    @property
    def gain(self) -> np.ndarray:
        return np.array(self._k)

    def update(self, sliding_variable, dt_s: float, hold_growth: bool = False, band: float | None = None) -> list[float]:
        return self._k


class TdeSlidingLaw:
    """Eqs. (8), (11), (15) on an n-D output, with conditional integration (anti-windup).

    Vectors are lists of floats, one entry per axis: scalar arithmetic keeps the step in
    microseconds (``host bench control``), and each line below is one equation per axis.
    """

    def __init__(self, gains: TdeGains, axes: list[int], period_s: float, adaptive: bool) -> None:
        pick = lambda v: [float(v[i]) for i in axes]  # noqa: E731
        self.k_p, self.k_d = pick(gains.k_p), pick(gains.k_d)
        self.period_s = period_s
        self.boundary_layer = gains.boundary_layer
        self.integral_limit = gains.integral_limit
        self.reaching_rate = gains.reaching_rate_per_s
        if adaptive:
            self.gain: AdaptiveSwitchingGain | ConstantSwitchingGain = AdaptiveSwitchingGain(
                AdaptiveGainConfig(np.array(pick(gains.adapt_rate)), np.array(pick(gains.adapt_offset)),
                                   gains.band, gains.gain_min, gains.ceiling(period_s),
                                   np.array(pick(gains.initial_gain))))
        else:
            self.gain = ConstantSwitchingGain(pick(gains.switching_gain))
        self.error_integral = [0.0] * len(axes)
        self.saturated = False
        self.band = gains.band
        self.noise_band_factor = gains.noise_band_factor
        # σ̂_s² as an exponential average of (Δs)²/2: white noise of σ on s gives E[(Δs)²] = 2σ²,
        # while the smooth part of s changes by O(T_s) per step and adds next to nothing
        self._noise_alpha = min(1.0, period_s / max(gains.noise_window_s, period_s))
        self._noise_var = 0.0
        self._s_prev: list[float] | None = None
        self.effective_band = gains.band

    def switching(self, s: list[float]) -> list[float]:
        if self.boundary_layer > 0:
            return [min(max(v / self.boundary_layer, -1.0), 1.0) for v in s]
        return [1.0 if v >= 0.0 else -1.0 for v in s]  # eq. (17): sgn(0) = +1

    def acceleration_command(self, e: list[float], e_dot: list[float], accel_ref: list[float],
                             tde_estimate: list[float]) -> tuple[list[float], list[float], list[float]]:
        """Returns (a, s, K̂) for this instant; ``tde_estimate`` is ĥ of eq. (11). Two axes (the
        output form, every step at 1 kHz) take an unrolled path with the same arithmetic in the
        same order (tests/test_control.py holds it equal to the n-axis one)."""
        if len(self.k_p) == 2:
            return self._acceleration_command_2(e, e_dot, accel_ref, tde_estimate)
        return self.acceleration_command_n(e, e_dot, accel_ref, tde_estimate)

    def _band(self, s: list[float]) -> float:
        band = self.band
        if self.noise_band_factor > 0:
            if self._s_prev is not None:
                jump = max(abs(a - b) for a, b in zip(s, self._s_prev))
                self._noise_var += self._noise_alpha * (0.5 * jump * jump - self._noise_var)
            self._s_prev = s
            band = max(band, self.noise_band_factor * math.sqrt(self._noise_var))
        self.effective_band = band
        return band

    def _acceleration_command_2(self, e: list[float], e_dot: list[float], accel_ref: list[float],
                                tde_estimate: list[float]) -> tuple[list[float], list[float], list[float]]:
        e0, e1 = e
        if not self.saturated:
            lim, T = self.integral_limit, self.period_s
            i0, i1 = self.error_integral
            self.error_integral = [min(max(i0 + e0 * T, -lim), lim), min(max(i1 + e1 * T, -lim), lim)]
        i0, i1 = self.error_integral
        (kd0, kd1), (kp0, kp1), (ed0, ed1) = self.k_d, self.k_p, e_dot
        # s = ė + K_D e + K_P ∫e                                                   eq. (8)
        s = [ed0 + kd0 * e0 + kp0 * i0, ed1 + kd1 * e1 + kp1 * i1]
        band = self._band(s)
        k_hat = list(self.gain.update(s, self.period_s, hold_growth=self.saturated, band=band))  # eq. (16)
        lam = self.reaching_rate
        sw0, sw1 = self.switching(s)
        # a = ÿ_d + K_D ė + K_P e + K̂ sgn(s) + Λ s − ĥ                           eq. (15) / M̄
        a = [accel_ref[0] + kd0 * ed0 + kp0 * e0 + k_hat[0] * sw0 + lam * s[0] - tde_estimate[0],
             accel_ref[1] + kd1 * ed1 + kp1 * e1 + k_hat[1] * sw1 + lam * s[1] - tde_estimate[1]]
        return a, s, k_hat

    def acceleration_command_n(self, e: list[float], e_dot: list[float], accel_ref: list[float],
                               tde_estimate: list[float]) -> tuple[list[float], list[float], list[float]]:
        """:meth:`acceleration_command` for any number of axes (the literal 3-D law; the reference)."""
        if not self.saturated:
            lim, T = self.integral_limit, self.period_s
            self.error_integral = [min(max(i + x * T, -lim), lim) for i, x in zip(self.error_integral, e)]
        # s = ė + K_D e + K_P ∫e                                                   eq. (8)
        s = [ed + kd * x + kp * i for ed, x, kd, kp, i in zip(e_dot, e, self.k_d, self.k_p, self.error_integral)]
        band = self._band(s)
        k_hat = list(self.gain.update(s, self.period_s, hold_growth=self.saturated, band=band))  # eq. (16)
        lam = self.reaching_rate
        # a = ÿ_d + K_D ė + K_P e + K̂ sgn(s) + Λ s − ĥ                           eq. (15) / M̄
        a = [ar + kd * ed + kp * x + k * sw + lam * si - h
             for ar, kd, ed, kp, x, k, sw, si, h in zip(accel_ref, self.k_d, e_dot, self.k_p, e, k_hat,
                                                        self.switching(s), s, tde_estimate)]
        return a, s, k_hat


class TdeOutputController:
    """TDE-(A)SMC on the point C (2-D output form): ``tde-asmc`` or ``tde-smc``."""

    def __init__(self, geometry: RobotGeometry, gains: TdeGains, period_s: float,
                 adaptive: bool = True) -> None:
        self.name = "tde-asmc" if adaptive else "tde-smc"
        self.geometry = geometry
        self.d_m = geometry.com_offset_m
        if abs(self.d_m) < 1e-3:
            raise ValueError("the output form needs the control point ahead of the axle (d ≠ 0)")
        m_bar = np.asarray(gains.nominal_inertia, float)
        # M̄_ν = Sᵀ M̄ S for M̄ = diag(m̄, m̄, Ī): diag(m̄, Ī + m̄ d²)
        self.m_bar_nu = np.diag([m_bar[0], m_bar[2] + m_bar[0] * self.d_m**2])
        self._m_v, self._m_w = float(self.m_bar_nu[0, 0]), float(self.m_bar_nu[1, 1])
        self.b_nu = reduced_input_matrix(geometry)  # SᵀB = (1/r)[[1, 1], [L, −L]]
        self.law = TdeSlidingLaw(gains, [0, 1], period_s, adaptive)
        self._model_accel_prev = [0.0, 0.0]  # Ḡ(t−L) u(t−L): the nominal model's ÿ
        self.tde_estimate = [0.0, 0.0]  # ĥ of the last step (for tests and logs)
        self._h_alpha = period_s / (gains.tde_filter_s + period_s) if gains.tde_filter_s > 0 else 1.0
        self._h_filtered = [0.0, 0.0]
        self._cos_sin = (1.0, 0.0)  # cos θ, sin θ of the last step

    def step(self, x: ControlInput) -> ControlOutput:
        ref = x.reference
        px, py, theta = x.q
        vx, vy, _ = x.q_dot
        ax, ay, _ = x.q_ddot_prev
        (rx, ry), (rvx, rvy) = ref.position_m, ref.velocity_m_s
        e, e_dot = [rx - px, ry - py], [rvx - vx, rvy - vy]
        h_hat = [ax - self._model_accel_prev[0], ay - self._model_accel_prev[1]]  # eq. (11)
        if self._h_alpha < 1.0:  # low-passed ĥ: the measured ÿ is a difference of noisy velocities
            hf, k = self._h_filtered, self._h_alpha
            h_hat = self._h_filtered = [hf[0] + k * (h_hat[0] - hf[0]), hf[1] + k * (h_hat[1] - hf[1])]
        self.tde_estimate = h_hat
        a, s, k_hat = self.law.acceleration_command(e, e_dot, ref.acceleration_m_s2, h_hat)
        # u = Ḡ⁻¹ a = M̄_ν J(θ)⁻¹ a, with J⁻¹ a = [c a₀ + s a₁, (c a₁ − s a₀)/d]
        c, sn = self._cos_sin = math.cos(theta), math.sin(theta)  # applied() uses them too
        force = self._m_v * (c * a[0] + sn * a[1])
        moment = self._m_w * (c * a[1] - sn * a[0]) / self.d_m
        # τ = (SᵀB)⁻¹ u = (r/2) [F + M/L, F − M/L]
        r, half_track = self.geometry.wheel_radius_m, self.geometry.half_track_m
        torque = (0.5 * r * (force + moment / half_track), 0.5 * r * (force - moment / half_track))
        return ControlOutput(torque, None, tuple(s), tuple(k_hat))

    def applied(self, torque_nm: Vec2, saturated: bool) -> None:
        tau_r, tau_l = torque_nm
        r, half_track, d = self.geometry.wheel_radius_m, self.geometry.half_track_m, self.d_m
        # ÿ the nominal model expects from u = SᵀB τ: J(θ) M̄_ν⁻¹ u
        v_dot = (tau_r + tau_l) / r / self._m_v
        w_dot = half_track * (tau_r - tau_l) / r / self._m_w
        c, sn = self._cos_sin  # of θ at this command's step
        self._model_accel_prev = [c * v_dot - d * sn * w_dot, sn * v_dot + d * c * w_dot]
        self.law.saturated = saturated


class LiteralController:
    """The paper's 3-D law (15) as printed, τ = B⁺ U: kept as a measured ablation."""

    name = "literal"

    def __init__(self, geometry: RobotGeometry, gains: TdeGains, period_s: float) -> None:
        self.geometry = geometry
        self.m_bar = np.diag(np.asarray(gains.nominal_inertia, float))
        self.law = TdeSlidingLaw(gains, [0, 1, 2], period_s, adaptive=True)
        self._u_prev = np.zeros(3)  # U(t−L) = B(q(t−L)) τ(t−L)

    def step(self, x: ControlInput) -> ControlOutput:
        ref = x.reference
        q_d = np.array([*ref.position_m, ref.heading_rad])
        e = q_d - np.asarray(x.q)
        e[2] = float(wrap_angle(e[2]))
        e_dot = np.array([*ref.velocity_m_s, ref.heading_rate_rad_s]) - np.asarray(x.q_dot)
        accel_ref = np.array([*ref.acceleration_m_s2, ref.heading_accel_rad_s2])
        h_hat = np.asarray(x.q_ddot_prev) - np.linalg.solve(self.m_bar, self._u_prev)  # eq. (11)
        a, s, k_hat = self.law.acceleration_command(e.tolist(), e_dot.tolist(), accel_ref.tolist(), h_hat.tolist())
        big_u = self.m_bar @ np.array(a)  # eq. (15)
        b = input_matrix(float(x.q[2]), self.geometry)
        tau_r, tau_l = np.linalg.lstsq(b, big_u, rcond=None)[0].tolist()  # B⁺ U
        self._theta = float(x.q[2])
        return ControlOutput((tau_r, tau_l), None, tuple(s), tuple(k_hat))

    def applied(self, torque_nm: Vec2, saturated: bool) -> None:
        self._u_prev = input_matrix(self._theta, self.geometry) @ np.asarray(torque_nm, float)
        self.law.saturated = saturated
