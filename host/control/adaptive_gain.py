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
    def __init__(self, config: AdaptiveGainConfig) -> None:
        if config.gain_min <= 0 or config.gain_max <= config.gain_min:
            raise ValueError("need 0 < gain_min < gain_max")
        self.config = config
        self.gain = np.clip(np.asarray(config.initial, float), config.gain_min, config.gain_max)

    def rate(self, sliding_variable: np.ndarray) -> np.ndarray:
        """dk̂/dt of eq. (16)."""
        c = self.config
        gamma = 1.0 if float(np.abs(sliding_variable).max()) >= c.band else -1.0
        return c.adapt_rate * (c.adapt_offset + np.abs(sliding_variable)) ** gamma * gamma

    def update(self, sliding_variable: np.ndarray, dt_s: float, hold_growth: bool = False) -> np.ndarray:
        """Advance the gain by one period (explicit Euler) and return it."""
        rate = self.rate(sliding_variable)
        if hold_growth:
            rate = np.minimum(rate, 0.0)
        c = self.config
        self.gain = np.minimum(np.maximum(self.gain + dt_s * rate, c.gain_min), c.gain_max)
        return self.gain
