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

from host.control.base import ControlOutput, Vec2
from host.interfaces import WheelDuty
from host.model import Actuator, DcMotor

# (right, left) pairs of plain floats: this runs every control step (no numpy on 2-vectors)


def saturate_wheels(values: Vec2, limit: float) -> tuple[Vec2, bool]:
    """Scale both wheels together so the larger is at the limit (keeps the curvature)."""
    a, b = values
    peak = max(abs(a), abs(b))
    if peak <= limit:
        return values, False
    k = limit / peak
    return (a * k, b * k), True


@dataclass(slots=True)
class ActuationResult:
    duty: WheelDuty
    torque_nm: Vec2  # what the duty will produce (the model's best estimate)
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

    def command(self, out: ControlOutput, wheel_speed_rad_s: Vec2) -> ActuationResult:
        """The duty for a request, given the estimated wheel speeds [ω_r, ω_l] (rad/s)."""
        if self.actuator.kind == "torque":
            return self._torque_drive(out, wheel_speed_rad_s)
        return self._dc_motor(out, wheel_speed_rad_s)

    def _torque_drive(self, out: ControlOutput, wheel_speed: Vec2) -> ActuationResult:
        limit = self.actuator.torque_limit_nm * self.limits.duty_limit
        if out.torque_nm is not None:
            torque = out.torque_nm
        else:
            assert out.wheel_speed_rad_s is not None
            k, (req_r, req_l) = self.limits.speed_loop_gain_nm_s, out.wheel_speed_rad_s
            torque = (k * (req_r - wheel_speed[0]), k * (req_l - wheel_speed[1]))
        torque, saturated = saturate_wheels(torque, limit)
        full_scale = self.actuator.torque_limit_nm
        return ActuationResult(WheelDuty(torque[0] / full_scale, torque[1] / full_scale), torque, saturated)

    def _dc_motor(self, out: ControlOutput, wheel_speed: Vec2) -> ActuationResult:
        motor = self.actuator.motor
        assert motor is not None
        k_e = motor.back_emf_v_s_per_rad
        if out.torque_nm is not None:
            amps_per_nm = motor.gear_efficiency * k_e
            volts = tuple(motor.resistance_ohm * (tau / amps_per_nm) + k_e * w
                          for tau, w in zip(out.torque_nm, wheel_speed))
        else:
            # steady-state speed → voltage (what common diff-drive stacks do with PWM)
            assert out.wheel_speed_rad_s is not None
            volts = tuple(k_e * w for w in out.wheel_speed_rad_s)
        duty, saturated = saturate_wheels((self._volts_to_duty(motor, volts[0]), self._volts_to_duty(motor, volts[1])),
                                          self.limits.duty_limit)
        torque = (motor.wheel_torque_nm(duty[0], wheel_speed[0], self.supply_v),
                  motor.wheel_torque_nm(duty[1], wheel_speed[1], self.supply_v))
        return ActuationResult(WheelDuty(duty[0], duty[1]), torque, saturated)

    def _volts_to_duty(self, motor: DcMotor, volts: float) -> float:
        # add the bridge drop so the motor sees `volts` (dead-band compensation)
        magnitude = abs(volts) + motor.driver_drop_v if abs(volts) > 1e-6 else 0.0
        return (magnitude if volts > 0.0 else (-magnitude if volts < 0.0 else 0.0)) / self.supply_v
