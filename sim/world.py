"""The simulated world on a virtual clock: the plant driven by what the firmware outputs."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Protocol

import numpy as np

from host.clock import VirtualClock
from host.config import ConfigError
from host.model import RobotProfile
from sim.plant import Disturbance, PaperDisturbance, Plant, ShapedDisturbance, no_disturbance


class MotorOutput(Protocol):
    def motor_duty(self) -> tuple[float, float]: ...


@dataclass(frozen=True)
class StateNoise:
    """σ of the white noise on a state-feedback measurement, drawn anew at every control step:
    on x, y of the point C, on θ, and on C's velocity (ẋ, ẏ) (so ν̂ = J⁻¹(θ)(J ν + n))."""

    position_m: float = 0.0
    heading_rad: float = 0.0
    velocity_m_s: float = 0.0


@dataclass(frozen=True)
class WorldConfig:
    start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)  # q(0) [m, m, rad]
    # "none" | "paper" (section 4: 6 sin t N on x and y) | a mapping {kind: sine|square|step|pulse,
    # amplitude_n, rate_rad_s, start_s, width_s, moment_nm} (sim.plant.ShapedDisturbance)
    disturbance: Any = "none"
    plant_step_s: float = 1e-3  # RK4 step of the plant
    seed: int = 0
    state_noise: StateNoise | None = None  # state feedback measured with noise (None: exact)

    @staticmethod
    def from_scenario(sim: Mapping[str, Any]) -> "WorldConfig":
        known = {"start_pose", "disturbance", "plant_step_s", "seed", "state_noise"}
        kwargs = {k: v for k, v in sim.items() if k in known}
        if "start_pose" in kwargs:
            kwargs["start_pose"] = tuple(float(v) for v in kwargs["start_pose"])
        if kwargs.get("state_noise") is not None:
            noise = kwargs["state_noise"]
            if not isinstance(noise, Mapping) or set(noise) - {"position_m", "heading_rad", "velocity_m_s"}:
                raise ConfigError("sim.state_noise: a mapping of position_m, heading_rad, velocity_m_s (σ of each)")
            kwargs["state_noise"] = StateNoise(**{k: float(v) for k, v in noise.items()})
        return WorldConfig(**kwargs)


def make_disturbance(spec: Any) -> Disturbance:
    if spec == "none":
        return no_disturbance
    if spec == "paper":
        return PaperDisturbance()
    if isinstance(spec, Mapping):
        keys = {"kind", "amplitude_n", "rate_rad_s", "start_s", "width_s", "moment_nm"}
        kind = spec.get("kind")
        if set(spec) - keys or kind not in ("sine", "square", "step", "pulse"):
            raise ConfigError(f"sim.disturbance {dict(spec)}: kind is sine, square, step or pulse; "
                              f"other keys: {', '.join(sorted(keys - {'kind'}))}")
        nums = {k: float(v) for k, v in spec.items() if k != "kind"}
        if kind == "sine":
            if set(nums) - {"amplitude_n", "rate_rad_s"}:
                raise ConfigError("sim.disturbance: a sine takes amplitude_n and rate_rad_s")
            return PaperDisturbance(**nums)
        return ShapedDisturbance(kind, **nums)
    raise ConfigError(f"unknown disturbance '{spec}' (choose none, paper, or a mapping with a kind)")


class SimWorld:
    """Advances the plant whenever the virtual clock moves, holding the firmware's output."""

    def __init__(self, profile: RobotProfile, config: WorldConfig, clock: VirtualClock,
                 motor_output: MotorOutput) -> None:
        self.config = config
        self.clock = clock
        self.motor_output = motor_output
        self.plant = Plant(profile, np.array(config.start_pose), disturbance=make_disturbance(config.disturbance),
                           max_step_s=config.plant_step_s)
        self._rng = np.random.default_rng([config.seed, 0x5EED])  # its own stream: the camera's is apart
        clock.on_advance(self._advance)

    def _advance(self, t_from: float, t_to: float) -> None:
        self.plant.advance(t_to, self.motor_output.motor_duty())

    def true_state(self) -> tuple[float, float, float, float, float]:
        """(x, y, θ, v, ω) now: the state feedback's source."""
        return self.plant.state()

    def measured_state(self) -> tuple[float, float, float, float, float]:
        """(x, y, θ, v, ω) as a noisy sensor reports them (``state_noise``; the true state without)."""
        noise = self.config.state_noise
        x, y, th, v, w = self.plant.state()
        if noise is None:
            return x, y, th, v, w
        n = self._rng.standard_normal(5).tolist()
        th_m = th + noise.heading_rad * n[2]
        d = self.plant.profile.geometry.com_offset_m
        c, s = math.cos(th), math.sin(th)
        xd = v * c - d * s * w + noise.velocity_m_s * n[3]  # C's velocity, measured
        yd = v * s + d * c * w + noise.velocity_m_s * n[4]
        c, s = math.cos(th_m), math.sin(th_m)  # ν̂ = J⁻¹(θ̂) ṗ̂
        return (x + noise.position_m * n[0], y + noise.position_m * n[1], th_m,
                c * xd + s * yd, (c * yd - s * xd) / d)
