"""The simavr harness itself: lockstep back-pressure (a host far ahead of the simulated UART)."""

from __future__ import annotations

from pathlib import Path

import pytest

from host.clock import VirtualClock
from host.interfaces import FirmwareState
from host.link import LinkConfig, ProtocolLink
from host.link import protocol as P

pytestmark = pytest.mark.avr
ELF = Path(__file__).resolve().parents[2] / "firmware/build/uno/firmware.elf"


def test_a_host_far_ahead_of_the_uart_gets_back_pressure_not_a_stall(built_firmware):
    """2000 SET_PWM frames (22 KB, 2.7x the harness's 8 KiB buffer) written at once, then ONE
    lockstep step of 2.5 s simulated time (the wire carries them in 1.9 s): every frame reaches
    the firmware inside that step, in order, as it would on a real line at FW_BAUD. Before the
    back-pressure fix the step waited 10 s for bytes that did not fit, then ran with only the
    first 8 KiB: 745 frames arrived in the step and the rest a step later."""
    from sim.avr import AvrFirmware

    clock = VirtualClock()
    with AvrFirmware(ELF, clock) as fw:
        link = ProtocolLink(fw.transport, LinkConfig(telemetry_period_ms=0, failsafe_timeout_ms=5000), clock)
        link.connect()
        link.arm()
        tel0 = link.request_telemetry()
        first = link._next_seq()
        frames = [P.set_pwm(first + k, 50 + k % 100, -50) for k in range(2000)]
        burst = b"".join(frames)
        assert len(burst) > 2.5 * 8192
        fw.transport.write(burst)
        clock.sleep_until(clock.now_s() + 2.5)  # one step
        st = fw.stat()
        assert st["rx"] == fw.transport.written and st["pending"] == 0
        link._seq = first + 2000  # the link numbers on after the burst
        tel = link.request_telemetry()
        assert tel is not None and tel.state == FirmwareState.ARMED
        accepted = (tel.error_counters["rx_ok"] - tel0.error_counters["rx_ok"]) & 0xFFFF
        assert accepted == 2000 + 1  # every frame, plus the GET_TELEMETRY
        assert tel.seq_applied == first + 1999 and tel.error_counters["overflow"] == 0
        assert link.stats()["naks"] == {}
        link.close()
