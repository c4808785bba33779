"""Fault injection for the sim: what goes wrong on a real bench, on a schedule.

``--fault KIND@T0-T1`` (repeatable) or ``sim.faults`` in a scenario file:

* ``camera_dropout``: no frames arrive (USB hiccup, unplugged camera);
* ``occlusion``: a hand-sized patch covers the marker in the image (someone reaches in);
* ``link_cut``: no bytes cross the link either way (cable pulled, WiFi lost);
* ``board_reset@T``: the firmware reboots (brown-out, DTR): it comes back disarmed;
* ``motor_stuck``: the motors run at full forward duty whatever the firmware outputs (a shorted
  H-bridge, a stuck PWM pin): a runaway the host can only see and report.

The link faults act on the simulated firmware's transport, the motor fault on what reaches the
plant; the camera faults wrap the software camera, so the real tracker sees the real effect in
the pixels.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import cv2

from host.config import ConfigError
from host.interfaces import Camera, Frame

KINDS = ("camera_dropout", "occlusion", "link_cut", "board_reset", "motor_stuck")
_SPEC = re.compile(r"^(?P<kind>[a-z_]+)@(?P<t0>[0-9.]+)(-(?P<t1>[0-9.]+))?$")


@dataclass(frozen=True)
class FaultSchedule:
    windows: dict[str, tuple[tuple[float, float], ...]] = field(default_factory=dict)

    @staticmethod
    def parse(specs: list[str]) -> "FaultSchedule":
        windows: dict[str, list[tuple[float, float]]] = {}
        for spec in specs:
            m = _SPEC.match(spec.strip())
            if not m or m["kind"] not in KINDS:
                raise ConfigError(f"bad fault '{spec}': use KIND@T0-T1 (or board_reset@T), KIND one of {', '.join(KINDS)}")
            t0 = float(m["t0"])
            t1 = float(m["t1"]) if m["t1"] else t0
            if t1 < t0:
                raise ConfigError(f"bad fault '{spec}': the window ends before it starts")
            windows.setdefault(m["kind"], []).append((t0, t1))
        return FaultSchedule({k: tuple(v) for k, v in windows.items()})

    def active(self, kind: str, t_s: float) -> bool:
        return any(t0 <= t_s <= t1 for t0, t1 in self.windows.get(kind, ()))

    def __bool__(self) -> bool:
        return bool(self.windows)


class FaultyCamera:
    """Wraps a camera: drops frames and paints an occluder over the marker on schedule."""

    def __init__(self, camera: Camera, schedule: FaultSchedule, occluder_radius_px: float = 40.0) -> None:
        self.camera = camera
        self.schedule = schedule
        self.radius = occluder_radius_px
        self.frames_withheld = 0

    def read(self, timeout_s: float = 1.0) -> Frame | None:
        frame = self.camera.read(timeout_s)
        if frame is None:
            return None
        t = frame.capture_time_s
        if self.schedule.active("camera_dropout", t):
            self.frames_withheld += 1
            return None
        if self.schedule.active("occlusion", t) and frame.truth:
            image = frame.image.copy()
            for u, v in frame.truth.get("marker_px", {}).values():
                # a skin-toned hand over the marker, with a soft edge
                cv2.circle(image, (int(round(u)), int(round(v))), int(self.radius), (120, 150, 200), -1,
                           lineType=cv2.LINE_AA)
            frame = Frame(image, frame.capture_time_s, frame.index, frame.arrival_time_s, frame.truth)
        return frame

    def close(self) -> None:
        self.camera.close()


class StuckMotors:
    """Wraps the plant's motor output (sim.world.MotorOutput): full forward duty on both wheels
    during ``motor_stuck``, whatever the firmware commands."""

    def __init__(self, inner, schedule: FaultSchedule, clock, duty: tuple[float, float] = (1.0, 1.0)) -> None:
        self.inner, self.schedule, self.clock, self.duty = inner, schedule, clock, duty

    def motor_duty(self) -> tuple[float, float]:
        commanded = self.inner.motor_duty()  # (the firmware's own state goes on as it would)
        return self.duty if self.schedule.active("motor_stuck", self.clock.now_s()) else commanded


__all__ = ["FaultSchedule", "FaultyCamera", "KINDS", "StuckMotors"]


class CuttableTransport:
    """Wraps the simulated firmware's transport: silent in both directions during ``link_cut``."""

    def __init__(self, inner, schedule: FaultSchedule, clock) -> None:
        self.inner, self.schedule, self.clock = inner, schedule, clock
        self.bytes_lost = 0

    def _cut(self) -> bool:
        return self.schedule.active("link_cut", self.clock.now_s())

    def write(self, data: bytes) -> int:
        if self._cut():
            self.bytes_lost += len(data)
            return len(data)
        return self.inner.write(data)

    def read(self, size: int = 1) -> bytes:
        data = self.inner.read(size)
        if self._cut():
            self.bytes_lost += len(data)
            return b""
        return data

    @property
    def in_waiting(self) -> int:
        return self.inner.in_waiting

    def reset_input_buffer(self) -> None:
        self.inner.reset_input_buffer()

    def close(self) -> None:
        self.inner.close()
