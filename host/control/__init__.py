"""Controllers behind one interface (:class:`host.control.base.Controller`)."""

from __future__ import annotations

from dataclasses import dataclass

from host.config import ConfigError, from_mapping, load_yaml, resolve
from host.control.base import ControlInput, ControlOutput, Controller
from host.control.joining import JoiningController
from host.control.kinematic import KinematicController, KinematicGains
from host.control.tde import LiteralController, TdeGains, TdeOutputController
from host.model import RobotGeometry

CONTROLLERS = ("tde-asmc", "tde-smc", "literal", "kinematic")


@dataclass(frozen=True)
class GainSet:
    """One gains file: the TDE laws' gains and the kinematic baseline's."""

    tde: TdeGains
    kinematic: KinematicGains = KinematicGains()
    source: str = ""
    join_s: float = 0.0  # > 0: every controller's reference joins the path from the robot (host.control.joining)


def load_gains(name_or_path: str) -> GainSet:
    path = resolve("gains", name_or_path)
    return from_mapping(GainSet, load_yaml(path), str(path))


def make_controller(name: str, geometry: RobotGeometry, gains: GainSet, period_s: float) -> Controller:
    """The controller called ``name`` (one of :data:`CONTROLLERS`)."""
    inner = _make(name, geometry, gains, period_s)
    return JoiningController(inner, gains.join_s) if gains.join_s > 0 else inner


def _make(name: str, geometry: RobotGeometry, gains: GainSet, period_s: float) -> Controller:
    if name == "tde-asmc":
        return TdeOutputController(geometry, gains.tde, period_s, adaptive=True)
    if name == "tde-smc":
        return TdeOutputController(geometry, gains.tde, period_s, adaptive=False)
    if name == "literal":
        return LiteralController(geometry, gains.tde, period_s)
    if name == "kinematic":
        return KinematicController(geometry, gains.kinematic)
    raise ConfigError(f"unknown controller '{name}' (choose one of: {', '.join(CONTROLLERS)})")


__all__ = ["CONTROLLERS", "ControlInput", "ControlOutput", "Controller", "GainSet",
           "load_gains", "make_controller"]
