"""ProtocolLink details on in-process transports (no threads, virtual clock): reconnect with a
reopened transport, auto re-arm, telemetry loss counting, quantisation."""

from __future__ import annotations

import pytest

from host.clock import VirtualClock
from host.interfaces import FirmwareState, Link, WheelDuty
from host.link import LinkConfig, ProtocolLink
from sim.firmware_model import FirmwareModel


class Flaky:
    """Wraps a transport and fails every write after `ok_writes` writes."""

    def __init__(self, inner, ok_writes: int) -> None:
        self.inner, self.left = inner, ok_writes

    def write(self, data):
        if self.left <= 0:
            raise OSError("device disconnected")
        self.left -= 1
        return self.inner.write(data)

    def read(self, n=1):
        return self.inner.read(n)

    @property
    def in_waiting(self):
        return self.inner.in_waiting

    def reset_input_buffer(self):
        self.inner.reset_input_buffer()

    def close(self):
        self.inner.close()


def test_is_a_link():
    clock = VirtualClock()
    assert isinstance(ProtocolLink(FirmwareModel(clock).transport, LinkConfig(), clock), Link)


def test_reconnects_through_reopen_and_stays_disarmed():
    clock = VirtualClock()
    model = FirmwareModel(clock)
    reopened = []

    def reopen():
        reopened.append(1)
        return model.transport  # the old one was closed: a fresh connection

    link = ProtocolLink(Flaky(model.transport, ok_writes=8), LinkConfig(backoff_initial_s=0.0), clock,
                        reopen=reopen)
    link.connect()
    link.arm()
    for _ in range(10):
        link.send_duty(WheelDuty(0.5, 0.5))
        clock.sleep_until(clock.now_s() + 0.02)
    s = link.stats()
    assert reopened and s["reconnects"] == 1
    assert link.request_telemetry().state == FirmwareState.DISARMED  # the handshake sent STOP
    assert model.motor_duty() == (0.0, 0.0)
    link.arm()
    link.send_duty(WheelDuty(0.5, 0.5))
    clock.sleep_until(clock.now_s() + 0.01)
    assert model.motor_duty()[0] == pytest.approx(128 / 255)


def test_auto_rearm_after_failsafe_only_when_enabled():
    for auto in (False, True):
        clock = VirtualClock()
        model = FirmwareModel(clock)
        link = ProtocolLink(model.transport, LinkConfig(auto_rearm=auto), clock)
        link.connect()
        link.arm()
        link.send_duty(WheelDuty(0.3, 0.3))
        clock.sleep_until(clock.now_s() + 0.4)  # failsafe
        for _ in range(5):
            link.send_duty(WheelDuty(0.3, 0.3))
            clock.sleep_until(clock.now_s() + 0.02)
        moving = model.motor_duty() != (0.0, 0.0)
        assert moving == auto and (link.stats()["rearms"] > 0) == auto


def test_telemetry_loss_is_counted():
    clock = VirtualClock()
    model = FirmwareModel(clock)
    link = ProtocolLink(model.transport, LinkConfig(telemetry_period_ms=10), clock)
    link.connect()
    clock.sleep_until(clock.now_s() + 0.1)
    link.latest_telemetry()
    model.transport.reset_input_buffer()  # bytes lost on the way (never reach the link)
    clock.sleep_until(clock.now_s() + 0.05)
    model.lose_bytes_to_host()
    clock.sleep_until(clock.now_s() + 0.1)
    link.latest_telemetry()
    assert link.stats()["telemetry_lost"] >= 4
    assert link.stats()["telemetry_received"] >= 15


def test_duty_quantisation_and_clamp():
    clock = VirtualClock()
    model = FirmwareModel(clock)
    link = ProtocolLink(model.transport, LinkConfig(), clock)
    link.connect()
    link.arm()
    link.send_duty(WheelDuty(1.7, -0.001))
    clock.sleep_until(clock.now_s() + 0.01)
    assert model.motor_duty() == (1.0, 0.0)
    with pytest.raises(ValueError):
        link.send_duty(WheelDuty(float("nan"), 0.0))
