"""The adaptive switching gain of eq. (16), read as the gain's rate (as the proof, eq. (22), uses it).

    dk̂_i/dt = a_i (b_i + |s_i|)^γ γ,   γ = sgn(‖s‖∞ − δ)

Outside the band (γ = +1) the gain grows as a_i (b_i + |s_i|); inside it (γ = −1) it
falls as a_i / (b_i + |s_i|). Baek, Jin & Han (IEEE TIE 2016) is the origin of this law.
Discrete-time additions (docs/controller.md): a floor k_min > 0 (a negative gain is
positive feedback), a ceiling k_max that keeps the chattering band K̂·T_s below δ, and no
growth while the actuator saturates (more gain cannot help then: anti-windup).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class AdaptiveGainConfig:
    adapt_rate: np.ndarray  # a_i
    adapt_offset: np.ndarray  # b_i
    band: float  # δ
    gain_min: float  # k_min > 0
    gain_max: float  # k_max
    initial: np.ndarray  # K̂(0)


class AdaptiveSwitchingGain:
    """K̂ per axis. Scalar arithmetic on purpose: two or three axes at 1 kHz, where numpy's
    per-call overhead would dominate (``host bench control`` measures the step)."""

    def __init__(self, config: AdaptiveGainConfig) -> None:
        if config.gain_min <= 0 or config.gain_max <= config.gain_min:
            raise ValueError("need 0 < gain_min < gain_max")
        self.config = config
        self._a = [float(v) for v in config.adapt_rate]
        self._b = [float(v) for v in config.adapt_offset]
        self._k = [min(max(float(v), config.gain_min), config.gain_max) for v in config.initial]

    @property
    def gain(self) -> np.ndarray:
        return np.array(self._k)

    def rate(self, sliding_variable) -> np.ndarray:
        """dk̂/dt of eq. (16)."""
        return np.array(self._rates([float(v) for v in sliding_variable]))

    def _rates(self, s: list[float], band: float | None = None) -> list[float]:
        if max(abs(v) for v in s) >= (self.config.band if band is None else band):  # γ = +1: grow as a (b + |s|)
            return [a * (b + abs(v)) for a, b, v in zip(self._a, self._b, s)]
        return [-a / (b + abs(v)) for a, b, v in zip(self._a, self._b, s)]  # γ = −1: fall as a/(b + |s|)

    def update(self, sliding_variable, dt_s: float, hold_growth: bool = False,
               band: float | None = None) -> list[float]:
        """Advance the gain by one period (explicit Euler) and return it; ``band`` replaces δ.
        Two axes take an unrolled path, the same arithmetic in the same order."""
        if len(self._k) == 2:
            s0, s1 = float(sliding_variable[0]), float(sliding_variable[1])
            (a0, a1), (b0, b1) = self._a, self._b
            if max(abs(s0), abs(s1)) >= (self.config.band if band is None else band):  # γ = +1
                r0, r1 = a0 * (b0 + abs(s0)), a1 * (b1 + abs(s1))
            else:  # γ = −1
                r0, r1 = -a0 / (b0 + abs(s0)), -a1 / (b1 + abs(s1))
            if hold_growth:
                r0, r1 = min(r0, 0.0), min(r1, 0.0)
            lo, hi = self.config.gain_min, self.config.gain_max
            k0, k1 = self._k
            self._k = [min(max(k0 + dt_s * r0, lo), hi), min(max(k1 + dt_s * r1, lo), hi)]
            return self._k
        return self.update_n(sliding_variable, dt_s, hold_growth, band)

    def update_n(self, sliding_variable, dt_s: float, hold_growth: bool = False,
                 band: float | None = None) -> list[float]:
        """:meth:`update` for any number of axes (the reference of the unrolled one)."""
        rates = self._rates([float(v) for v in sliding_variable], band)
        if hold_growth:
            rates = [min(r, 0.0) for r in rates]
        lo, hi = self.config.gain_min, self.config.gain_max
        self._k = [min(max(k + dt_s * r, lo), hi) for k, r in zip(self._k, rates)]
        return self._k
