"""An ideal in-process drive: the duty sent is the duty applied, at once, as a float.

The paper's simulation has ideal torque actuators and no firmware; this link gives the
``paper`` scenario exactly that. Runs that model the bench use the simulated firmware
(same protocol bytes, failsafe, 8-bit PWM) instead.
"""

from __future__ import annotations

from host.interfaces import FirmwareState, LinkInfo, Telemetry, WheelDuty


class DirectDrive:
    """Implements :class:`host.interfaces.Link`; also the motor output the plant reads."""

    def __init__(self) -> None:
        self._duty = (0.0, 0.0)  # (right, left), clamped: what the plant reads every step
        self._armed = False
        self._seq = 0

    def connect(self) -> LinkInfo:
        return LinkInfo(protocol_version=0, firmware_version="ideal-drive", board="sim",
                        pwm_max=0, failsafe_timeout_ms=0)

    def arm(self) -> None:
        self._armed = True

    def send_duty(self, duty: WheelDuty) -> int:
        self._seq += 1
        if self._armed:
            r, left = duty.right, duty.left
            self._duty = (1.0 if r > 1.0 else (-1.0 if r < -1.0 else r),
                          1.0 if left > 1.0 else (-1.0 if left < -1.0 else left))
        return self._seq

    def stop(self) -> None:
        self._duty = (0.0, 0.0)
        self._armed = False

    def latest_telemetry(self) -> Telemetry | None:
        return None

    def close(self) -> None:
        self.stop()

    def motor_duty(self) -> tuple[float, float]:
        return self._duty

    @property
    def state(self) -> FirmwareState:
        return FirmwareState.ARMED if self._armed else FirmwareState.DISARMED
