"""Actuation: a controller's torque or wheel-speed request → a duty per wheel.

The controller asks; this stage knows what the drive can do. It returns the duty to
send and the torque that duty will really produce (after saturation), which the TDE
laws use as U(t − L) (eq. (11)) and for anti-windup.

* ``torque`` drive (the paper's plant): τ = duty · τ_max.
* ``dc_motor`` (the bench robot): the motor model inverted — V = R τ/(η k_e) + k_e ω̂
  (back-EMF from the estimated wheel speed), plus the H-bridge drop (the dead band),
  over the battery voltage from telemetry; the duty is then limited to [−1, 1].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from host.control.base import ControlOutput
from host.interfaces import WheelDuty
from host.model import Actuator, DcMotor


def saturate_wheels(values: np.ndarray, limit: float) -> tuple[np.ndarray, bool]:
    """Scale both wheels together so the larger is at the limit (keeps the curvature)."""
    a, b = float(values[0]), float(values[1])
    peak = max(abs(a), abs(b))
    if peak <= limit:
        return values, False
    k = limit / peak
    return np.array([a * k, b * k]), True


@dataclass(slots=True)
class ActuationResult:
    duty: WheelDuty
    torque_nm: np.ndarray  # what the duty will produce (the model's best estimate)
    saturated: bool


@dataclass(frozen=True)
class ActuationLimits:
    duty_limit: float = 1.0  # |duty| ≤ this (the firmware also enforces its own PWM limit)
    speed_loop_gain_nm_s: float = 0.5  # torque drive only: τ = K (ω_cmd − ω̂) for speed requests


class Actuation:
    def __init__(self, actuator: Actuator, limits: ActuationLimits = ActuationLimits()) -> None:
        self.actuator = actuator
        self.limits = limits
        self.supply_v = actuator.motor.supply_v if actuator.motor else 0.0

    def set_supply_voltage(self, volts: float) -> None:
        """Battery voltage from telemetry (ignored when implausible)."""
        if self.actuator.motor is not None and volts > self.actuator.motor.driver_drop_v + 0.5:
            self.supply_v = volts

    def command(self, out: ControlOutput, wheel_speed_rad_s: np.ndarray) -> ActuationResult:
        if self.actuator.kind == "torque":
            return self._torque_drive(out, wheel_speed_rad_s)
        return self._dc_motor(out, wheel_speed_rad_s)

    def _torque_drive(self, out: ControlOutput, wheel_speed: np.ndarray) -> ActuationResult:
        limit = self.actuator.torque_limit_nm * self.limits.duty_limit
        if out.torque_nm is not None:
            torque = out.torque_nm
        else:
            torque = self.limits.speed_loop_gain_nm_s * (np.asarray(out.wheel_speed_rad_s) - wheel_speed)
        torque, saturated = saturate_wheels(torque, limit)
        full_scale = self.actuator.torque_limit_nm
        return ActuationResult(WheelDuty(float(torque[0]) / full_scale, float(torque[1]) / full_scale),
                               torque, saturated)

    def _dc_motor(self, out: ControlOutput, wheel_speed: np.ndarray) -> ActuationResult:
        motor = self.actuator.motor
        assert motor is not None
        emf = motor.back_emf_v_s_per_rad * wheel_speed
        if out.torque_nm is not None:
            current = np.asarray(out.torque_nm, float) / (motor.gear_efficiency * motor.back_emf_v_s_per_rad)
            volts = motor.resistance_ohm * current + emf
        else:
            # steady-state speed → voltage (what common diff-drive stacks do with PWM)
            volts = motor.back_emf_v_s_per_rad * np.asarray(out.wheel_speed_rad_s, float)
        duty = self._volts_to_duty(motor, volts)
        duty, saturated = saturate_wheels(duty, self.limits.duty_limit)
        torque = motor.wheel_torque_nm(duty, wheel_speed, self.supply_v)
        return ActuationResult(WheelDuty(float(duty[0]), float(duty[1])), torque, saturated)

    def _volts_to_duty(self, motor: DcMotor, volts: np.ndarray) -> np.ndarray:
        # add the bridge drop so the motor sees `volts` (dead-band compensation)
        magnitude = np.where(np.abs(volts) > 1e-6, np.abs(volts) + motor.driver_drop_v, 0.0)
        return np.sign(volts) * magnitude / self.supply_v
