"""The robot model of the paper's section 2, in the project's wheel convention.

Generalised coordinates q = [x, y, θ] of the reference point C, a distance d ahead of
the wheel axle; ν = [v, ω] (forward speed, yaw rate) with q̇ = S(q) ν, which makes
the no-side-slip constraint A(q) q̇ = 0 hold by construction (DESIGN.md §2).

Wheel convention: τ = [τ_r, τ_l]; the right wheel sits at body −y, so positive right
torque turns the robot counter-clockwise. The paper's B(q) has −L/r on τ_r in its θ
row (right torque turns clockwise): ours is the paper's with the labels r/l swapped,
which changes no result (docs/controller.md).

Used by the controllers (nominal values) and by :mod:`sim.plant` (true values).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from host.config import ConfigError, from_mapping, load_checked


@dataclass(frozen=True)
class RobotGeometry:
    mass_kg: float  # m
    inertia_kg_m2: float  # I of the paper's M(q) (so I − m d² is the yaw inertia in ν)
    wheel_radius_m: float  # r
    half_track_m: float  # L: half the distance between the wheels
    com_offset_m: float  # d: point C ahead of the axle

    def __post_init__(self) -> None:
        for name in ("mass_kg", "inertia_kg_m2", "wheel_radius_m", "half_track_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive")
        if self.inertia_kg_m2 - self.mass_kg * self.com_offset_m**2 <= 0:
            raise ValueError("inertia_kg_m2 must exceed mass_kg * com_offset_m**2")


@dataclass(frozen=True)
class WheelFriction:
    """Friction at each wheel (the paper's F(q̇)), unknown to the controllers."""

    viscous_nm_s_per_rad: float = 0.0
    coulomb_nm: float = 0.0


@dataclass(frozen=True)
class DcMotor:
    """A brushed DC gear motor behind an H-bridge (figures at the wheel shaft).

    Electrical time constant (~1 ms) is far below the mechanical one, so the current is
    algebraic: i = (V − k_e ω)/R, wheel torque = η k_e i (k_t = k_e in SI units, times the
    gear ratio, both referred to the wheel shaft).
    """

    supply_v: float  # nominal battery voltage
    driver_drop_v: float  # H-bridge saturation drop (L298N ≈ 1.8 V; TB6612 ≈ 0.2 V)
    resistance_ohm: float  # winding resistance R
    back_emf_v_s_per_rad: float  # k_e at the wheel shaft (motor constant × gear ratio)
    gear_efficiency: float  # η in (0, 1]
    pwm_bits: int = 8  # firmware PWM resolution (quantisation of the duty)

    def wheel_torque_nm(self, duty: float, wheel_speed_rad_s: float, supply_v: float | None = None) -> float:
        """Torque at one wheel for a duty in [-1, 1] (the duty is applied as given)."""
        v_supply = self.supply_v if supply_v is None else supply_v
        duty = min(max(duty, -1.0), 1.0)
        # the bridge drops a fixed voltage while conducting: a dead band in duty
        magnitude = max(0.0, abs(duty) * v_supply - self.driver_drop_v)
        volts = magnitude if duty > 0.0 else (-magnitude if duty < 0.0 else 0.0 * magnitude)
        current = (volts - self.back_emf_v_s_per_rad * wheel_speed_rad_s) / self.resistance_ohm
        return self.gear_efficiency * self.back_emf_v_s_per_rad * current


@dataclass(frozen=True)
class Actuator:
    """How a duty becomes wheel torque: an ideal torque drive or a DC motor."""

    kind: str  # "torque" (the paper: τ = duty · torque_limit_nm) or "dc_motor"
    torque_limit_nm: float  # |τ| per wheel the drive can deliver (saturation)
    motor: DcMotor | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("torque", "dc_motor"):
            raise ValueError("kind must be 'torque' or 'dc_motor'")
        if self.kind == "dc_motor" and self.motor is None:
            raise ValueError("a dc_motor actuator needs a 'motor' section")
        if self.torque_limit_nm <= 0:
            raise ValueError("torque_limit_nm must be positive")


@dataclass(frozen=True)
class RobotProfile:
    name: str
    geometry: RobotGeometry
    actuator: Actuator
    friction: WheelFriction = WheelFriction()
    marker: str = "default"  # marker spec for the vision pipeline (host/data/markers)
    source: str = ""  # where the figures come from


def load_profile(name_or_path: str) -> RobotProfile:
    path, data = load_checked("robot", name_or_path)
    return from_mapping(RobotProfile, data, str(path))


def load_motor_fit(path: str, actuator: Actuator) -> Actuator:
    """``actuator`` with its motor replaced by a fitted one (``host calibrate motor -o FILE``)."""
    import dataclasses

    from host.config import load_yaml

    data = load_yaml(path, "motor", "make one with 'host calibrate motor'")
    if data.get("kind") != "motor_fit" or data.get("format_version") != 1:
        raise ConfigError(f"'{path}' is not a motor file (kind motor_fit, format_version 1): "
                          "make one with 'host calibrate motor'")
    _, data = load_checked("motor", path)
    if actuator.kind != "dc_motor":
        raise ConfigError(f"'{path}' is for a DC-motor robot, but this robot's actuator is '{actuator.kind}'")
    return dataclasses.replace(actuator, motor=from_mapping(DcMotor, data["motor"], f"{path}: motor"))


# ---------------------------------------------------------------- kinematics
def velocity_map(theta_rad: float, d_m: float) -> np.ndarray:
    """S(q): q̇ = S ν. A(q) S(q) = 0 (the constraint)."""
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.array([[c, -d_m * s], [s, d_m * c], [0.0, 1.0]])


def point_jacobian(theta_rad: float, d_m: float) -> np.ndarray:
    """J(θ): velocity of point C, ṗ = J ν; det J = d."""
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.array([[c, -d_m * s], [s, d_m * c]])


def constraint_row(theta_rad: float, d_m: float) -> np.ndarray:
    """A(q) = [−sin θ, cos θ, −d]: A q̇ = 0 is no side slip at the axle."""
    return np.array([-np.sin(theta_rad), np.cos(theta_rad), -d_m])


def reduced_input_matrix(g: RobotGeometry) -> np.ndarray:
    """SᵀB (constant): u = [force along heading N, yaw moment N·m] = SᵀB τ."""
    r, L = g.wheel_radius_m, g.half_track_m
    return np.array([[1.0, 1.0], [L, -L]]) / r


def input_matrix(theta_rad: float, g: RobotGeometry) -> np.ndarray:
    """B(q) of eq. (4) in our wheel convention (columns: right, left)."""
    r, L = g.wheel_radius_m, g.half_track_m
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.array([[c, c], [s, s], [L, -L]]) / r


def reduced_inertia(mass_kg: float, inertia_kg_m2: float, d_m: float) -> np.ndarray:
    """SᵀMS = diag(m, I − m d²) (DESIGN.md §2)."""
    return np.diag([mass_kg, inertia_kg_m2 - mass_kg * d_m**2])


def inertia_matrix(q: np.ndarray, g: RobotGeometry) -> np.ndarray:
    """M(q) of eq. (4)."""
    m, md = g.mass_kg, g.mass_kg * g.com_offset_m
    s, c = np.sin(q[2]), np.cos(q[2])
    return np.array([[m, 0.0, md * s], [0.0, m, -md * c], [md * s, -md * c, g.inertia_kg_m2]])


def coriolis_matrix(q: np.ndarray, qdot: np.ndarray, g: RobotGeometry) -> np.ndarray:
    """C(q, q̇) of eq. (4)."""
    md = g.mass_kg * g.com_offset_m
    return np.array([[0.0, 0.0, md * qdot[2] * np.cos(q[2])],
                     [0.0, 0.0, md * qdot[2] * np.sin(q[2])],
                     [0.0, 0.0, 0.0]])


def wheel_speeds(nu: np.ndarray, g: RobotGeometry) -> np.ndarray:
    """[ω_r, ω_l] in rad/s from ν = [v, ω]."""
    v, w = nu[0], nu[1]
    return np.array([v + g.half_track_m * w, v - g.half_track_m * w]) / g.wheel_radius_m


def body_velocity(wheel_rad_s: np.ndarray, g: RobotGeometry) -> np.ndarray:
    """ν = [v, ω] from [ω_r, ω_l]."""
    r, L = g.wheel_radius_m, g.half_track_m
    return np.array([r * (wheel_rad_s[0] + wheel_rad_s[1]) / 2.0,
                     r * (wheel_rad_s[0] - wheel_rad_s[1]) / (2.0 * L)])


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


