"""A scenario file: robot, gains, reference, timing, and (for the simulator) the world.

The runtime reads the robot, gains, trajectory, period and limits; the ``sim``
section (start pose, disturbance, camera) is passed through to :mod:`sim` by the CLI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from host.config import from_mapping, load_yaml, resolve
from host.trajectory import TrajectoryConfig


@dataclass(frozen=True)
class Arena:
    """The calibrated table (centred on the floor origin): the robot stops before its edge."""

    width_m: float
    height_m: float
    margin_m: float = 0.08  # stop this far inside the edge


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    robot: str  # robot profile (host/data/robots)
    gains: str  # gains file (host/data/gains)
    controller: str  # default controller
    feedback: str  # "state" or "vision"
    control_period_s: float  # T_s = the paper's L
    duration_s: float
    settle_s: float  # the *_after_settle metrics are taken after this time (the transient is excluded)
    trajectory: TrajectoryConfig
    arena: Arena | None = None
    estimator: dict[str, Any] = field(default_factory=dict)  # EstimatorConfig overrides (vision feedback)
    latency_budget_ms: float | None = None  # warn when capture→command p99 exceeds it
    max_speed_m_s: float | None = None  # estimated speed above this → motors stopped
    link_lost_grace_s: float = 10.0  # the link lost this long (reconnecting meanwhile) → the run ends
    sim: dict[str, Any] = field(default_factory=dict)
    settling_band_m: float = 0.02  # settling_time_s: the error stays within this from then on (host.metrics)

    def __post_init__(self) -> None:
        if self.control_period_s <= 0 or self.duration_s <= 0:
            raise ValueError("control_period_s and duration_s must be positive")
        if self.feedback not in ("state", "vision"):
            raise ValueError("feedback must be 'state' or 'vision'")
        if not (isinstance(self.link_lost_grace_s, (int, float)) and math.isfinite(self.link_lost_grace_s)
                and self.link_lost_grace_s > 0):
            raise ValueError(f"link_lost_grace_s must be a finite number of seconds above 0 "
                             f"(got {self.link_lost_grace_s!r})")


def load_scenario(name_or_path: str) -> Scenario:
    path = resolve("scenarios", name_or_path)
    return from_mapping(Scenario, load_yaml(path), str(path))
