"""The seams that the bench and the simulator plug into.

Conventions used everywhere in the project (docs/conventions.md):

* World frame: x to the right of the table, y away from the camera's bottom edge,
  z up; metres, radians, seconds. Heading θ is counter-clockwise from +x.
* Wheel order is always ``(right, left)``, as the paper's τ = [τ_r, τ_l].
  A positive wheel value drives that wheel forward. Positive right-wheel
  torque turns the robot counter-clockwise (θ̇ > 0) — see docs/controller.md for
  how this relates to the paper's B(q).
* Duty is normalised to [-1, 1]; the link quantises it to the firmware's PWM range.
* Times are on the loop's :class:`Clock` (wall or virtual), in seconds.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any, Mapping, Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True, slots=True)
class Pose2D:
    """Planar pose of the robot's reference point C."""

    x_m: float
    y_m: float
    theta_rad: float

    def as_array(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.theta_rad])


# --------------------------------------------------------------------------- clock
@runtime_checkable
class Clock(Protocol):
    """Time source of the loop: the wall clock on the bench, a virtual one in the sim."""

    def now_s(self) -> float:
        """Current time in seconds (monotonic)."""

    def sleep_until(self, t_s: float) -> None:
        """Block until ``now_s() >= t_s`` (a virtual clock advances the world instead)."""


# -------------------------------------------------------------------------- camera
@dataclass(frozen=True)
class Frame:
    """One camera image with the time it was captured (not the time it arrived)."""

    image: np.ndarray  # H×W×3 uint8, BGR (OpenCV order); may be read-only (the software camera reuses its buffers): copy to draw
    capture_time_s: float  # loop clock, middle of the exposure
    index: int  # frame counter of the source (gaps = dropped frames)
    arrival_time_s: float | None = None  # loop clock when the host received it
    truth: Mapping[str, Any] | None = None  # sim only: exact ground truth of this frame


@runtime_checkable
class Camera(Protocol):
    """A source of frames. Live sources return only the newest frame (no stale buffer)."""

    def read(self, timeout_s: float = 1.0) -> Frame | None:
        """The newest frame not yet returned, or ``None`` if none arrived within the timeout.

        Raises :class:`EndOfStream` when a finite source (file, image sequence) is exhausted.
        """

    def close(self) -> None:
        ...


class EndOfStream(Exception):
    """A finite camera source has no more frames."""


@dataclass(frozen=True)
class PoseMeasurement:
    """What the vision pipeline says about one robot in one frame (floor frame, metres)."""

    capture_time_s: float  # the frame's capture time (not when it was processed)
    pose: Pose2D | None  # reference point C on the floor; None when the marker is not found
    confidence: float  # 0 (lost / unsure) .. 1; the loop treats low confidence as lost
    robot: str = "robot"
    pixel_uv: tuple[float, float] | None = None  # marker centre in the image, for logs
    # σ of x, y when it is not the estimator's default: a one-disc measurement (theta NaN,
    # position from the visible disc and a predicted heading) is less certain
    position_noise_m: float | None = None


# ---------------------------------------------------------------------------- link
class FirmwareState(enum.IntEnum):
    """Firmware safety state machine (docs/protocol.md)."""

    DISARMED = 0  # boot state: motors off, commands rejected until armed
    ARMED = 1  # wheel commands are applied
    FAILSAFE = 2  # no valid command within the failsafe timeout: motors off, re-arm needed
    FAULT = 3  # internal fault (e.g. low battery, watchdog reset): motors off


@dataclass(frozen=True, slots=True)
class WheelDuty:
    """Normalised motor duty per wheel, in [-1, 1] (sign = direction)."""

    right: float
    left: float

    @staticmethod
    def zero() -> "WheelDuty":
        return WheelDuty(0.0, 0.0)


@dataclass(frozen=True)
class LinkInfo:
    """What the firmware reports in its hello/info message."""

    protocol_version: int
    firmware_version: str
    board: str
    pwm_max: int  # largest PWM magnitude the firmware accepts (255 for 8-bit)
    failsafe_timeout_ms: int


@dataclass(frozen=True, slots=True)
class Telemetry:
    """One telemetry report from the firmware."""

    receive_time_s: float  # loop clock when it arrived
    firmware_time_ms: int
    seq_applied: int  # sequence number of the last wheel command applied
    duty: WheelDuty  # duties actually applied (after limits and slew)
    battery_v: float
    state: FirmwareState
    error_counters: Mapping[str, int] = field(default_factory=dict)


class LinkError(Exception):
    """The link to the firmware failed; the message is one line naming the problem and fix."""


@runtime_checkable
class Link(Protocol):
    """Connection to the firmware (serial, socket://, or the simulated firmware)."""

    def connect(self) -> LinkInfo:
        """Open, wait for the banner, check the protocol version, push configuration."""

    def arm(self) -> None:
        """Leave DISARMED/FAILSAFE; wheel commands are applied from now on."""

    def send_duty(self, duty: WheelDuty) -> int:
        """Send both wheel duties; returns the command's sequence number."""

    def stop(self) -> None:
        """Stop both motors and disarm (sent on exit, Ctrl-C, SIGTERM and faults)."""

    def latest_telemetry(self) -> Telemetry | None:
        """The newest telemetry received, or ``None`` before the first."""

    def close(self) -> None:
        """Send stop, then release the port."""
