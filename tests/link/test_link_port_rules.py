"""The port rules of the link: opened exclusively (a second program is told who holds it), every
frame behind a 0x00 delimiter, and errors that point to `host ports`."""

from __future__ import annotations

import os

import pytest

from host.clock import VirtualClock, WallClock
from host.interfaces import LinkError, WheelDuty
from host.link import LinkConfig, ProtocolLink, open_link, open_serial
from sim.firmware_model import FirmwareModel


def test_a_port_is_opened_exclusively_and_the_second_opener_is_told_why():
    master, slave = os.openpty()  # a real tty, as a USB serial adapter presents itself
    try:
        path = os.ttyname(slave)
        first = open_serial(path, LinkConfig())
        try:
            with pytest.raises(LinkError) as e:
                open_serial(path, LinkConfig())
            text = str(e.value)
            assert "\n" not in text and "held by another program" in text and "host ports" in text
        finally:
            first.close()
        open_serial(path, LinkConfig()).close()  # released: free to open again
    finally:
        os.close(master)
        os.close(slave)


def test_a_missing_port_points_to_host_ports():
    with pytest.raises(LinkError) as e:
        open_link("/dev/ttyDOESNOTEXIST0", LinkConfig(), WallClock())
    assert "not found" in str(e.value) and "host ports" in str(e.value)


class _Tap:
    """Keeps every write the link makes to the firmware model."""

    def __init__(self, inner) -> None:
        self.inner, self.writes = inner, []

    def write(self, data):
        self.writes.append(bytes(data))
        return self.inner.write(data)

    def __getattr__(self, name):
        return getattr(self.inner, name)


def test_every_frame_the_link_sends_starts_with_the_delimiter():
    clock = VirtualClock()
    model = FirmwareModel(clock)
    tap = _Tap(model.transport)
    link = ProtocolLink(tap, LinkConfig(telemetry_period_ms=0), clock)  # telemetry on request only
    link.connect()
    link.arm()
    for _ in range(5):
        link.send_duty(WheelDuty(0.3, -0.3))
        clock.sleep_until(clock.now_s() + 0.01)
    link.ping()
    tel = link.request_telemetry()
    sent = len(tap.writes)
    link.close()
    assert sent >= 10  # hello, config, stop, arm, 5 SET_PWM, ping, get telemetry
    assert all(w[:1] == b"\x00" and w[-1:] == b"\x00" and b"\x00" not in w[1:-1] for w in tap.writes)
    # ... and the firmware took every one of them, with no error (an empty frame is nothing)
    assert tel.error_counters["rx_ok"] == sent
    assert tel.error_counters["frame"] == tel.error_counters["crc"] == 0
