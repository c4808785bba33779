"""Reference trajectories for the reference point C.

Each trajectory gives p_d(t) = [x, y], its first and second derivatives, and a
reference heading θ_d(t) for the controllers that track heading (``literal``,
the 3-D law). For the feasible trajectories θ_d is the path's tangent direction,
which satisfies the no-side-slip constraint exactly for d = 0 (DESIGN.md §2).
The paper's circle prints θ_d = t, which violates the constraint unless d = 2 m:
:attr:`Trajectory.feasible` is False for it and the run log says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(slots=True)
class ReferenceSample:
    """The reference at one instant; plain tuples of floats (it is made every control step)."""

    position_m: tuple[float, float]  # p_d = [x, y]
    velocity_m_s: tuple[float, float]  # ṗ_d
    acceleration_m_s2: tuple[float, float]  # p̈_d
    heading_rad: float  # θ_d
    heading_rate_rad_s: float  # θ̇_d
    heading_accel_rad_s2: float  # θ̈_d


@dataclass(frozen=True)
class TrajectoryConfig:
    kind: str  # "paper_circle" | "circle" | "figure_eight"
    radius_m: float = 2.0  # circle radius, or the figure-eight's half-width
    speed_m_s: float = 2.0  # path speed (circle exactly; figure-eight at its centre)
    centre_m: tuple[float, ...] = (0.0, 0.0)
    clockwise: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown trajectory kind '{self.kind}' (one of {', '.join(KINDS)})")
        if self.radius_m <= 0 or self.speed_m_s <= 0:
            raise ValueError("radius_m and speed_m_s must be positive")


KINDS = ("paper_circle", "circle", "figure_eight")


class Trajectory:
    """p_d(t) for one of :data:`KINDS`, centred on ``centre_m``."""

    def __init__(self, config: TrajectoryConfig) -> None:
        self.config = config
        self.centre = np.asarray(config.centre_m, dtype=float)
        self._centre = (float(self.centre[0]), float(self.centre[1]))
        self.rate_rad_s = config.speed_m_s / config.radius_m  # angular rate of the phase
        self.feasible = config.kind != "paper_circle"

    def sample(self, t_s: float) -> ReferenceSample:
        """p_d, ṗ_d, p̈_d and θ_d at ``t_s``. Scalar arithmetic (math, not numpy on 2-vectors):
        this runs every control step (tests/test_trajectory.py checks it against the same
        formulas on numpy arrays)."""
        cfg = self.config
        R, w = cfg.radius_m, self.rate_rad_s * (-1.0 if cfg.clockwise else 1.0)
        ph = w * t_s
        if cfg.kind in ("paper_circle", "circle"):
            # x = R cos(wt), y = R sin(wt): the paper's reference with R = 2, w = 1
            c, s = math.cos(ph), math.sin(ph)
            rw, rww = R * w, -R * w * w
            p = (R * c, R * s)
            dp = (rw * -s, rw * c)
            ddp = (rww * c, rww * s)
        else:
            # Gerono lemniscate: x = R sin(wt), y = R sin(wt) cos(wt) = (R/2) sin(2wt)
            s1, s2 = math.sin(ph), math.sin(2 * ph)
            rw, rww = R * w, -R * w * w
            p = (R * s1, R * (0.5 * s2))
            dp = (rw * math.cos(ph), rw * math.cos(2 * ph))
            ddp = (rww * s1, rww * (2.0 * s2))
        if cfg.kind == "paper_circle":
            heading, rate, accel = ph, w, 0.0  # θ_d = t as printed (infeasible for d ≠ 2 m)
        else:
            heading = math.atan2(dp[1], dp[0])
            rate = (dp[0] * ddp[1] - dp[1] * ddp[0]) / (dp[0] * dp[0] + dp[1] * dp[1])
            accel = self._heading_accel(t_s, rate)
        cx, cy = self._centre
        return ReferenceSample((cx + p[0], cy + p[1]), dp, ddp, heading, rate, accel)

    def _heading_accel(self, t_s: float, rate: float, h: float = 1e-4) -> float:
        if self.config.kind == "circle":
            return 0.0
        # θ̈_d by central difference of the analytic θ̇_d (only the literal law uses it)
        ahead = self._rate_at(t_s + h)
        behind = self._rate_at(t_s - h)
        return (ahead - behind) / (2 * h)

    def _rate_at(self, t_s: float) -> float:
        R, w = self.config.radius_m, self.rate_rad_s * (-1.0 if self.config.clockwise else 1.0)
        ph = w * t_s
        rw, rww = R * w, -R * w * w
        dx, dy = rw * math.cos(ph), rw * math.cos(2 * ph)
        ddx, ddy = rww * math.sin(ph), rww * (2.0 * math.sin(2 * ph))
        return (dx * ddy - dy * ddx) / (dx * dx + dy * dy)

    def fits_in(self, half_width_m: float, half_height_m: float) -> bool:
        """True when the whole path lies inside a centred rectangle of the given half sizes."""
        t = np.linspace(0.0, 2 * np.pi / self.rate_rad_s, 721)
        pts = np.array([self.sample(ti).position_m for ti in t]) - self.centre
        return bool(np.all(np.abs(pts[:, 0]) <= half_width_m) and np.all(np.abs(pts[:, 1]) <= half_height_m))


def scaled_to_arena(config: TrajectoryConfig, width_m: float, height_m: float,
                    margin_m: float) -> TrajectoryConfig:
    """The same shape and speed, shrunk (never grown) to fit the arena less a margin."""
    half_w, half_h = width_m / 2 - margin_m, height_m / 2 - margin_m
    if half_w <= 0 or half_h <= 0:
        raise ValueError("the arena is smaller than its safety margin")
    y_extent = 1.0 if config.kind != "figure_eight" else 0.5
    radius = min(config.radius_m, half_w, half_h / y_extent)
    return TrajectoryConfig(config.kind, radius, config.speed_m_s, config.centre_m, config.clockwise)
