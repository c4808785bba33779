"""Estimators: q, q̇ and q̈ at each control instant.

:class:`StateFeedbackEstimator` is ``--feedback state``: the plant's true q and ν,
and q̈(t − L) as the backward difference of q̇ over the last period — exactly the
average acceleration that the input held over that period produced, as TDE wants
(eq. (11)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np


if TYPE_CHECKING:
    from host.model import Actuator, RobotGeometry


Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]
_NAN3: Vec3 = (math.nan, math.nan, math.nan)


@dataclass(slots=True)
class StateEstimate:
    """The state at one control instant, as plain tuples of floats (made every step; numpy's
    per-call cost on 2- and 3-vectors would dominate the step)."""

    t_s: float
    q: Vec3  # [x, y, θ] of point C
    nu: Vec2  # [v, ω]
    q_dot: Vec3  # q̇ = S(q) ν
    q_ddot_prev: Vec3  # q̈ over the last control period
    valid: bool = True  # False while the pose is unknown (marker lost)


StateFn = Callable[[], tuple[float, float, float, float, float]]  # () -> (x, y, θ, v, ω), the true state now


class BackwardDifference:
    """q̈ over the last control period from successive q̇ (what TDE's eq. (11) needs)."""

    def __init__(self) -> None:
        self._prev: tuple[float, tuple[float, float, float]] | None = None

    def __call__(self, t_s: float, q_dot) -> np.ndarray:  # noqa: ANN001 (3 floats or an array)
        return np.array(self.floats(t_s, tuple(float(v) for v in q_dot)))

    def floats(self, t_s: float, q_dot: tuple[float, float, float]) -> tuple[float, float, float]:
        prev, self._prev = self._prev, (t_s, q_dot)
        if prev is None or t_s <= prev[0]:
            return (0.0, 0.0, 0.0)
        dt, (a, b, c) = t_s - prev[0], prev[1]
        return ((q_dot[0] - a) / dt, (q_dot[1] - b) / dt, (q_dot[2] - c) / dt)


class StateFeedbackEstimator:
    """The true state; scalar arithmetic, as it runs every step (q̇ = S(q) ν, eq. (3))."""

    def __init__(self, state_fn: StateFn, com_offset_m: float) -> None:
        self.state_fn = state_fn
        self.d_m = com_offset_m
        self._accel = BackwardDifference()

    def estimate(self, t_s: float) -> StateEstimate:
        x, y, th, v, w = self.state_fn()
        c, s, d = math.cos(th), math.sin(th), self.d_m
        q_dot = (c * v - d * s * w, s * v + d * c * w, w)
        return StateEstimate(t_s, (x, y, th), (v, w), q_dot, self._accel.floats(t_s, q_dot))

    def command_sent(self, t_s: float, duty) -> None:  # noqa: ANN001
        """True state needs no input history."""


# ------------------------------------------------------------------ vision feedback
@dataclass(frozen=True)
class EstimatorConfig:
    """Noise levels and timing of :class:`VisionEstimator` (units in the names)."""

    position_noise_m: float = 0.002  # σ of a measured x, y
    heading_noise_rad: float = 0.02  # σ of a measured θ
    accel_noise_m_s2: float = 0.2  # process noise on v̇ (what the model misses between frames)
    yaw_accel_noise_rad_s2: float = 2.0  # process noise on ω̇
    bias_walk_m_s3: float = 0.5  # random walk of the lumped acceleration (disturbance) on v
    bias_walk_rad_s3: float = 2.0  # … on ω
    command_delay_s: float = 0.004  # command written → motors respond (host + link + firmware)
    max_step_s: float = 0.02  # Heun step of the prediction (the drive settles in ~75 ms: 0.3 % error)
    gate_sigma: float = 6.0  # reject a measurement further than this from the prediction
    reacquire_after_rejects: int = 5  # that many rejects in a row → restart from the measurement
    max_age_s: float = 0.25  # no accepted measurement for this long → the estimate is invalid
    min_confidence: float = 0.3  # measurements below this confidence are ignored


class LinearInputModel:
    """ν̇ = A ν + b(duty): the nominal robot and drive, linear in ν (+ the filter's bias states).

    Torque drive: τ = duty · τ_max, A = 0. DC motor: τ = (η k_e / R)(V(duty) − k_e ω_wheel),
    so the back-EMF makes A a damping matrix. M̄_ν is the controller's nominal inertia, not
    the truth; what it gets wrong is left to the bias states.
    """

    def __init__(self, actuator: "Actuator", geometry: "RobotGeometry", m_bar_nu: np.ndarray) -> None:
        from host.model import reduced_input_matrix

        self.actuator = actuator
        r, L = geometry.wheel_radius_m, geometry.half_track_m
        self._input = np.linalg.solve(m_bar_nu, reduced_input_matrix(geometry))  # M̄_ν⁻¹ SᵀB
        self._input_rows = tuple(tuple(row) for row in self._input.tolist())
        wheel = np.array([[1.0, L], [1.0, -L]]) / r  # ω_wheel = W ν
        if actuator.kind == "dc_motor":
            m = actuator.motor
            assert m is not None
            self._volts_gain = m.gear_efficiency * m.back_emf_v_s_per_rad / m.resistance_ohm
            self.a_matrix = -self._input @ (self._volts_gain * m.back_emf_v_s_per_rad * wheel)
        else:
            self.a_matrix = np.zeros((2, 2))
        self.supply_v = actuator.motor.supply_v if actuator.motor else 0.0

    def b_floats(self, duty_r: float, duty_l: float) -> tuple[float, float]:
        """:meth:`b_vector` on plain floats (the prediction calls it once per input segment)."""
        (i00, i01), (i10, i11) = self._input_rows
        act = self.actuator
        dr = 1.0 if duty_r > 1.0 else (-1.0 if duty_r < -1.0 else duty_r)
        dl = 1.0 if duty_l > 1.0 else (-1.0 if duty_l < -1.0 else duty_l)
        if act.kind == "torque":
            ur, ul = dr * act.torque_limit_nm, dl * act.torque_limit_nm
        else:
            drop, gain = act.motor.driver_drop_v, self._volts_gain  # type: ignore[union-attr]
            vr, vl = abs(dr) * self.supply_v - drop, abs(dl) * self.supply_v - drop
            ur = gain * (math.copysign(vr, dr) if vr > 0.0 and dr != 0.0 else 0.0)
            ul = gain * (math.copysign(vl, dl) if vl > 0.0 and dl != 0.0 else 0.0)
        return (i00 * ur + i01 * ul, i10 * ur + i11 * ul)

    def b_vector(self, duty: np.ndarray) -> np.ndarray:
        act = self.actuator
        if act.kind == "torque":
            return self._input @ (np.clip(duty, -1, 1) * act.torque_limit_nm)
        m = act.motor
        assert m is not None
        volts = np.sign(duty) * np.maximum(0.0, np.abs(np.clip(duty, -1, 1)) * self.supply_v - m.driver_drop_v)
        return self._input @ (self._volts_gain * volts)


_EYE7 = np.eye(7)
MeasurementFn = Callable[[], list]  # () -> new PoseMeasurement objects, oldest first


class VisionEstimator:
    """EKF on the unicycle with the commanded input and a lumped-disturbance state.

    State X = [x, y, θ, v, ω, b_v, b_ω] at the point C. Each measurement is fused at its
    **capture** time, propagated with the duties that were really applied then (the
    input history), and the output is predicted to the time the next command takes effect
    (now + ``command_delay_s``): camera latency is compensated, not ignored.
    """

    def __init__(self, model: LinearInputModel, com_offset_m: float, config: EstimatorConfig,
                 measurements: MeasurementFn) -> None:
        self.model = model
        self.d_m = com_offset_m
        self.config = config
        self.measurements = measurements
        self._inputs: list[tuple[float, tuple[float, float]]] = [(-1e9, (0.0, 0.0))]  # (t takes effect, duty)
        self._anchor: tuple[float, tuple, np.ndarray] | None = None  # (t, X as 7 floats, P) at last fusion
        self._last_accept_s = -1e9
        self._rejects = 0
        self.accepted_in_a_row = 0
        self.stats = {"accepted": 0, "rejected": 0, "ignored": 0, "reacquired": 0}
        self._accel = BackwardDifference()
        c = config
        self._q_diag = np.array([1e-8, 1e-8, 1e-8, c.accel_noise_m_s2**2, c.yaw_accel_noise_rad_s2**2,
                                 c.bias_walk_m_s3**2, c.bias_walk_rad_s3**2])
        self._r_diag = (c.position_noise_m**2, c.position_noise_m**2, c.heading_noise_rad**2)
        self._a = model.a_matrix.tolist()
        self._q_mat = np.diag(self._q_diag)
        # the state-independent part of F = I + h ∂f/∂X, linear in h: F_const(h) = I + h A
        self._f_slope = np.zeros((7, 7))
        self._f_slope[2, 4] = 1.0
        self._f_slope[3:5, 3:5] = model.a_matrix
        self._f_slope[3:5, 5:7] = np.eye(2)
        self._f_full_step = np.eye(7) + config.max_step_s * self._f_slope  # the common h, made once

    # -------------------------------------------------------------- inputs
    def command_sent(self, t_s: float, duty: tuple[float, float]) -> None:
        """Record a duty (right, left) sent at ``t_s``; it acts from ``t_s + command_delay_s``."""
        self._inputs.append((t_s + self.config.command_delay_s, (float(duty[0]), float(duty[1]))))
        anchor_t = self._anchor[0] if self._anchor else t_s
        # keep what is needed to replay from the anchor (and a margin for late frames)
        while len(self._inputs) > 2 and self._inputs[1][0] <= anchor_t - 1.0:
            self._inputs.pop(0)

    def set_supply_voltage(self, volts: float) -> None:
        self.model.supply_v = volts

    # ----------------------------------------------------------- the filter
    def _f(self, X: tuple, b_input: list[float]) -> tuple:
        """Ẋ for the input term b(duty) (computed once per input segment); scalar arithmetic on
        the state's 7 floats, as this runs twice per prediction step."""
        _, _, th, v, w, b_v, b_w = X
        c, s = math.cos(th), math.sin(th)
        (a00, a01), (a10, a11) = self._a
        d = self.d_m
        return (v * c - d * s * w, v * s + d * c * w, w,
                a00 * v + a01 * w + b_input[0] + b_v, a10 * v + a11 * w + b_input[1] + b_w, 0.0, 0.0)

    def _transition(self, X: tuple, h: float) -> np.ndarray:
        """F = I + h ∂f/∂X (first order): only the kinematic rows depend on the state."""
        _, _, th, v, w, _, _ = X
        d = self.d_m
        c, s = math.cos(th), math.sin(th)
        # (not a cache keyed by h: the steps that end at a frame or a command take ever-new h)
        F = self._f_full_step.copy() if h == self.config.max_step_s else _EYE7 + h * self._f_slope
        F[0, 2], F[0, 3], F[0, 4] = h * (-v * s - d * c * w), h * c, -h * d * s
        F[1, 2], F[1, 3], F[1, 4] = h * (v * c - d * s * w), h * s, h * d * c
        return F

    def _propagate(self, t0: float, X: tuple, P: np.ndarray | None, t1: float
                   ) -> tuple[tuple, np.ndarray | None]:
        """Integrate the state (7 floats) from t0 to t1 through the input history (Heun steps;
        P by F P Fᵀ + Q h, in numpy: a 7×7 product is where numpy pays off)."""
        t = t0
        inputs = self._inputs
        i = max(0, _last_index_at_or_before(inputs, t0))
        f = self._f
        while t < t1 - 1e-12:
            b_input = self.model.b_floats(*inputs[i][1])
            seg_end = inputs[i + 1][0] if i + 1 < len(inputs) else math.inf
            t_stop = min(t1, seg_end)
            while t < t_stop - 1e-12:
                h = min(self.config.max_step_s, t_stop - t)
                k1 = f(X, b_input)
                k2 = f(tuple([x + h * k for x, k in zip(X, k1)]), b_input)
                if P is not None:
                    F = self._transition(X, h)
                    P = F @ P @ F.T + self._q_mat * h
                hh = 0.5 * h
                X = tuple([x + hh * (a + b) for x, a, b in zip(X, k1, k2)])
                t += h
            if t_stop == seg_end:
                i += 1
        return X, P

    def _fuse(self, m) -> None:
        c = self.config
        if m.pose is None or m.confidence < c.min_confidence:
            self.stats["ignored"] += 1
            self.accepted_in_a_row = 0
            return
        z_x, z_y, z_theta = m.pose.x_m, m.pose.y_m, m.pose.theta_rad
        t_m = m.capture_time_s
        # a position-only measurement (one-disc fallback: theta NaN) updates x, y with its own σ
        rows = 3 if math.isfinite(m.pose.theta_rad) else 2
        if rows == 2 and (self._anchor is None or self._rejects >= c.reacquire_after_rejects):
            self.stats["ignored"] += 1  # cannot (re)start the heading from a position
            return
        if self._anchor is None or self._rejects >= c.reacquire_after_rejects:
            if self._anchor is not None:
                self.stats["reacquired"] += 1
            X = (float(z_x), float(z_y), float(z_theta), 0.0, 0.0, 0.0, 0.0)
            P = np.diag([c.position_noise_m**2, c.position_noise_m**2, c.heading_noise_rad**2,
                         0.3**2, 2.0**2, 1.0**2, 10.0**2])
            self._anchor, self._rejects = (t_m, X, P), 0
            self._last_accept_s, self.accepted_in_a_row = t_m, 1
            self.stats["accepted"] += 1
            return
        t_a, X, P = self._anchor
        if t_m < t_a:  # out of order: older than what we have fused
            self.stats["ignored"] += 1
            return
        X, P = self._propagate(t_a, X, P, t_m)
        assert P is not None
        if rows == 3:
            innovation = [z_x - X[0], z_y - X[1], math.remainder(z_theta - X[2], 2 * math.pi)]
            r_diag = self._r_diag
        else:
            sigma = m.position_noise_m if m.position_noise_m is not None else c.position_noise_m
            innovation, r_diag = [z_x - X[0], z_y - X[1]], (sigma**2, sigma**2)
        fused = self._correct(X, P, innovation, r_diag, c.gate_sigma**2)
        if fused is None:
            self._rejects += 1
            self.stats["rejected"] += 1
            self.accepted_in_a_row = 0
            self._anchor = (t_m, X, P)  # keep predicting, unfused
            return
        self._anchor = (t_m, *fused)
        self._rejects = 0
        self._last_accept_s = t_m
        self.accepted_in_a_row += 1
        self.stats["accepted"] += 1

    @staticmethod
    def _correct(X: tuple, P: np.ndarray, innovation: list[float], r_diag: tuple[float, ...], gate_d2: float
                 ) -> tuple[tuple, np.ndarray] | None:
        """The Kalman update of the first ``len(innovation)`` states, or None when the innovation's
        squared Mahalanobis distance is beyond ``gate_d2`` (an outlier).

        H picks the first rows of the state (x, y(, θ)). The innovation, S and S⁻¹ are 2- and
        3-vectors and matrices, on plain floats (np.linalg.inv's own overhead is ten times its
        arithmetic here); the gain and P's update are 7-row products, in numpy."""
        rows = len(innovation)
        S = P[:rows, :rows].tolist()
        for i in range(rows):
            S[i][i] += r_diag[i]
        S_inv = _inverse(S)  # once: the gate's distance and the gain both use it
        d2 = sum(innovation[i] * sum(S_inv[i][j] * innovation[j] for j in range(rows)) for i in range(rows))
        if d2 > gate_d2:
            return None
        K = P[:, :rows] @ np.array(S_inv)
        X = tuple([x + dx for x, dx in zip(X, (K @ np.array(innovation)).tolist())])
        return X, P - K @ P[:rows]  # (I - K H) P

    # -------------------------------------------------------------- output
    def estimate(self, t_s: float) -> StateEstimate:
        for m in self.measurements():
            self._fuse(m)
        if self._anchor is None:  # nothing seen yet: no pose at all
            return StateEstimate(t_s, _NAN3, (math.nan, math.nan), _NAN3, (0.0, 0.0, 0.0), valid=False)
        t_a, X, _ = self._anchor
        # never extrapolate further than max_age past the last fusion: beyond it the pose is unknown
        horizon = min(t_s + self.config.command_delay_s, t_a + self.config.max_age_s)
        X, _ = self._propagate(t_a, X, None, horizon)
        x, y, th, v, w = X[:5]
        c, s, d = math.cos(th), math.sin(th), self.d_m
        q_dot = (c * v - d * s * w, s * v + d * c * w, w)  # S(q) ν, eq. (3)
        q_ddot = self._accel.floats(t_s, q_dot)
        valid = (t_s - self._last_accept_s) <= self.config.max_age_s
        return StateEstimate(t_s, (x, y, th), (v, w), q_dot, q_ddot, valid=valid)

    @property
    def lumped_acceleration(self) -> np.ndarray:
        """The filter's estimate of what the nominal model misses, [b_v, b_ω]."""
        return np.array(self._anchor[1][5:7]) if self._anchor else np.zeros(2)

    def heading_at(self, t_s: float) -> float | None:
        """The filter's heading (rad) at ``t_s``, propagated from its last fusion through the
        applied inputs; None before the first fusion, while it is rejecting (about to restart)
        or beyond ``max_age_s`` past the last fusion. The one-disc fallback's heading
        (host/vision/localiser.py ``heading_fn``): it runs inside this filter's measurement
        poll, so it reads the fused state and fuses nothing."""
        if self._anchor is None or self._rejects >= self.config.reacquire_after_rejects:
            return None
        t_a, X, _ = self._anchor
        if t_s > t_a + self.config.max_age_s:
            return None
        if t_s <= t_a:  # older than the last fusion (a late frame): back along the turn rate
            return X[2] - X[4] * (t_a - t_s)
        X, _ = self._propagate(t_a, X, None, t_s)
        return X[2]


def _inverse(m: list[list[float]]) -> list[list[float]]:
    """The inverse of a 2×2 or 3×3 matrix (the innovation covariance: symmetric positive definite,
    so never singular), by its adjugate over the determinant."""
    if len(m) == 2:
        (a, b), (c, d) = m
        det = a * d - b * c
        return [[d / det, -b / det], [-c / det, a / det]]
    (a, b, c), (d, e, f), (g, h, i) = m
    co = [[e * i - f * h, c * h - b * i, b * f - c * e],
          [f * g - d * i, a * i - c * g, c * d - a * f],
          [d * h - e * g, b * g - a * h, a * e - b * d]]
    det = a * co[0][0] + b * co[1][0] + c * co[2][0]
    return [[x / det for x in row] for row in co]


def _last_index_at_or_before(inputs: list[tuple[float, np.ndarray]], t: float) -> int:
    i = len(inputs) - 1
    while i > 0 and inputs[i][0] > t:
        i -= 1
    return i
