"""The simulated world on a virtual clock: the plant driven by what the firmware outputs."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Protocol

import numpy as np

from host.clock import VirtualClock
from host.config import ConfigError
from host.model import RobotProfile
from sim.plant import Disturbance, PaperDisturbance, Plant, no_disturbance


class MotorOutput(Protocol):
    def motor_duty(self) -> tuple[float, float]: ...


@dataclass(frozen=True)
class WorldConfig:
    start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)  # q(0) [m, m, rad]
    disturbance: str = "none"  # "none" | "paper" (section 4: 6 sin t N on x and y)
    plant_step_s: float = 1e-3  # RK4 step of the plant
    seed: int = 0

    @staticmethod
    def from_scenario(sim: Mapping[str, Any]) -> "WorldConfig":
        known = {"start_pose", "disturbance", "plant_step_s", "seed"}
        kwargs = {k: v for k, v in sim.items() if k in known}
        if "start_pose" in kwargs:
            kwargs["start_pose"] = tuple(float(v) for v in kwargs["start_pose"])
        return WorldConfig(**kwargs)


def make_disturbance(name: str) -> Disturbance:
    if name == "none":
        return no_disturbance
    if name == "paper":
        return PaperDisturbance()
    raise ConfigError(f"unknown disturbance '{name}' (choose none or paper)")


class SimWorld:
    """Advances the plant whenever the virtual clock moves, holding the firmware's output."""

    def __init__(self, profile: RobotProfile, config: WorldConfig, clock: VirtualClock,
                 motor_output: MotorOutput) -> None:
        self.config = config
        self.clock = clock
        self.motor_output = motor_output
        self.plant = Plant(profile, np.array(config.start_pose), disturbance=make_disturbance(config.disturbance),
                           max_step_s=config.plant_step_s)
        clock.on_advance(self._advance)

    def _advance(self, t_from: float, t_to: float) -> None:
        self.plant.advance(t_to, self.motor_output.motor_duty())

    def true_state(self) -> tuple[float, float, float, float, float]:
        """(x, y, θ, v, ω) now: the state feedback's source."""
        return self.plant.state()
