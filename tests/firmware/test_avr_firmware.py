"""The real firmware in simavr: pins per motor driver, command-to-PWM latency, a threaded link on
the free-running simulator (socket://), reconnection with backoff after the connection drops."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import pytest

from host.clock import VirtualClock, WallClock
from host.interfaces import FirmwareState, WheelDuty
from host.link import LinkConfig, ProtocolLink, open_link

pytestmark = pytest.mark.avr
BUILD = Path(__file__).resolve().parents[2] / "firmware/build"
Q = 1.0 / 128


def _lockstep(env: str):
    from sim.avr import AvrFirmware

    clock = VirtualClock()
    fw = AvrFirmware(BUILD / env / "firmware.elf", clock)
    link = ProtocolLink(fw.transport, LinkConfig(), clock)
    return clock, fw, link


@pytest.mark.parametrize("env", ["uno", "uno_tb6612", "uno_dualpwm", "nanoatmega328", "nanoatmega328old"])
def test_pwm_command_changes_the_pins(built_firmware, env):
    """Every env's build in simavr, at the default link rate: it boots, arms, and drives its pins."""
    clock, fw, link = _lockstep(env)
    try:
        link.connect()
        regs0 = fw.regs()
        assert fw.motor_duty() == (0.0, 0.0)
        link.arm()
        link.send_duty(WheelDuty(0.6, -0.3))
        clock.sleep_until(clock.now_s() + 0.01)
        r, l = fw.motor_duty()
        assert abs(r - 0.6) <= Q and abs(l + 0.3) <= Q, (env, r, l)
        regs = fw.regs()
        if env in ("uno", "nanoatmega328", "nanoatmega328old"):  # L298N: ENA = OC0B (D5), IN1 = D7, IN2 = D8 (PB0); ENB = OC0A, IN3 = D9, IN4 = D10
            assert regs["OCR0B"] == 153 and regs["OCR0A"] == 76
            assert regs["TCCR0A"] & 0xA0 == 0xA0 and not regs0["TCCR0A"] & 0xA0
            assert regs["PORTD"] >> 7 & 1 == 1 and regs["PORTB"] & 1 == 0  # right forward
            assert regs["PORTB"] >> 1 & 1 == 0 and regs["PORTB"] >> 2 & 1 == 1  # left reverse
        if env == "uno_tb6612":
            assert regs["PORTD"] >> 4 & 1 == 1  # STBY high when armed
            link.stop()
            clock.sleep_until(clock.now_s() + 0.01)
            assert fw.regs()["PORTD"] >> 4 & 1 == 0 and fw.motor_duty() == (0.0, 0.0)
        if env == "uno_dualpwm":  # right fwd OC0B, left rev OC1B
            assert regs["OCR0B"] == 153 and regs["OCR1B"] == 76 and regs["TCCR1A"] & 0x20
    finally:
        link.close()
        fw.close()


def test_command_to_pwm_latency_in_cycles(built_firmware):
    clock, fw, link = _lockstep("uno")
    try:
        link.connect()
        link.arm()
        fw.reset_latency()
        for i in range(60):
            link.send_duty(WheelDuty(0.2 + 0.01 * (i % 7), -0.2))
            clock.sleep_until(clock.now_s() + 0.004)
        n, med, mx = fw.latency_cycles()
        assert n >= 50
        assert med <= 2000, (n, med, mx)  # goal: <= 2000 cycles (125 us at 16 MHz)
    finally:
        link.close()
        fw.close()


def test_threaded_link_on_free_running_sim_and_reconnect(built_firmware):
    from sim.avr import AvrFirmware

    fw = AvrFirmware(BUILD / "uno/firmware.elf", None, realtime=True)
    link = None
    try:
        link = open_link(fw.port_url, LinkConfig(reply_timeout_s=0.5), WallClock())
        link.arm()
        for _ in range(20):
            link.send_duty(WheelDuty(0.5, 0.5))
            time.sleep(0.01)
        assert abs(fw.motor_duty()[0] - 0.5) <= Q
        assert link.ping() > 0
        tel = link.latest_telemetry()
        assert tel is not None and tel.state == FirmwareState.ARMED
        # another client takes the UART (the harness keeps the newest): our connection drops
        thief = socket.create_connection(("127.0.0.1", fw.port))
        time.sleep(0.3)
        thief.close()
        deadline = time.monotonic() + 5
        while link.stats()["reconnects"] == 0 and time.monotonic() < deadline:
            link.send_duty(WheelDuty(0.5, 0.5))
            time.sleep(0.05)
        assert link.stats()["reconnects"] >= 1
        link.arm()  # after a reconnect the robot is disarmed until the host arms it again
        for _ in range(10):
            link.send_duty(WheelDuty(-0.5, 0.5))
            time.sleep(0.01)
        r, l = fw.motor_duty()
        assert abs(r + 0.5) <= Q and abs(l - 0.5) <= Q
        assert fw.stat()["resets"] == 0
    finally:
        if link is not None:
            link.close()
        time.sleep(0.05)
        assert fw.motor_duty() == (0.0, 0.0)  # close() sent STOP
        fw.close()


@pytest.mark.parametrize("env,enabled", [("uno", True), ("nanoatmega328old", False)])
def test_watchdog_configuration(built_firmware, env, enabled):
    """The watchdog runs (120 ms) except on the old-Nano build, where it would loop the bootloader."""
    clock, fw, link = _lockstep(env)
    try:
        link.connect()
        wdtcsr = fw.regs()["WDTCSR"]
        if enabled:
            assert wdtcsr & 0x08 and wdtcsr & 0x27 == 0x03, hex(wdtcsr)  # WDE, WDP = 011 (128 ms nominal)
            assert wdtcsr & 0x40, hex(wdtcsr)  # WDIE: the interrupt first (motors off, marker), then the reset
        else:
            assert not wdtcsr & 0x48, hex(wdtcsr)
        assert link.info.board == (1 if env == "uno" else 3)
    finally:
        link.close()
        fw.close()


SIGTERM_CHILD = r"""
import sys, time
sys.path.insert(0, sys.argv[2])
from host.clock import WallClock
from host.interfaces import WheelDuty
from host.link import LinkConfig, open_link, stop_on_sigterm
link = open_link(sys.argv[1], LinkConfig(failsafe_timeout_ms=5000), WallClock())
stop_on_sigterm(link)
try:
    link.arm()
    print("driving", flush=True)
    while True:
        link.send_duty(WheelDuty(0.4, 0.4))
        time.sleep(0.02)
except KeyboardInterrupt:
    pass
finally:
    link.close()
"""


def test_sigterm_sends_stop(built_firmware):
    """A host killed with SIGTERM stops the robot itself (STOP, not the firmware's failsafe)."""
    import signal
    import subprocess
    import sys

    from sim.avr import AvrFirmware

    fw = AvrFirmware(BUILD / "uno/firmware.elf", None, realtime=True)
    try:
        child = subprocess.Popen([sys.executable, "-c", SIGTERM_CHILD, fw.port_url, str(BUILD.parents[1])],
                                 stdout=subprocess.PIPE, text=True)
        assert child.stdout.readline().strip() == "driving"
        deadline = time.monotonic() + 10
        while fw.motor_duty()[0] < 0.3 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert fw.motor_duty()[0] > 0.3
        child.send_signal(signal.SIGTERM)
        assert child.wait(timeout=10) == 0
        link = open_link(fw.port_url, LinkConfig(), WallClock(), connect=False)
        try:
            # the failsafe is 5 s: DISARMED (not FAILSAFE) proves the host sent STOP
            tel = None
            for _ in range(50):
                tel = link.request_telemetry()
                if tel is not None:
                    break
            assert tel is not None and tel.state == FirmwareState.DISARMED and tel.error_counters["failsafe"] == 0
        finally:
            link.close()
        assert fw.motor_duty() == (0.0, 0.0)
    finally:
        fw.close()


def test_watchdog_resets_a_hung_firmware(built_firmware):
    """Test build with a hang hook: the watchdog resets the board, which boots into FAULT."""
    from host.interfaces import LinkError
    from host.link import protocol as P

    clock, fw, link = _lockstep("uno_testhooks")
    try:
        link.connect()
        link.arm()
        for _ in range(5):
            link.send_duty(WheelDuty(0.5, 0.5))
            clock.sleep_until(clock.now_s() + 0.02)
        assert fw.motor_duty()[0] > 0.4
        t_hang = clock.now_s()
        link._send(P.Message(0x7E, 1).wire())  # the main loop stops here
        t_off = None
        while clock.now_s() - t_hang < 0.4:
            clock.sleep_until(clock.now_s() + 0.002)
            if t_off is None and fw.motor_duty() == (0.0, 0.0):
                t_off = clock.now_s() - t_hang
        assert t_off is not None and t_off < 0.2, t_off  # 120 ms watchdog (+ its clock tolerance)
        print(f"outputs off {t_off * 1000:.0f} ms after the hang")
        assert fw.stat()["resets"] == 1 and fw.stat()["crashed"] == 0
        tel = link.request_telemetry()
        assert tel.state == FirmwareState.FAULT and tel.error_counters["reset_cause"] & 0x08
        assert link.stats()["firmware_resets"] == 1
        with pytest.raises(LinkError, match="refused to arm"):
            link.arm()
        link.stop()  # clears a watchdog fault
        link.arm()
        link.send_duty(WheelDuty(0.3, 0.3))
        clock.sleep_until(clock.now_s() + 0.01)
        assert fw.motor_duty()[0] > 0.25
    finally:
        link.close()
        fw.close()


def test_lockstep_is_deterministic(built_firmware):
    """The same session twice in lockstep: byte-identical output from the firmware."""
    traces = []
    for _ in range(2):
        clock, fw, link = _lockstep("uno")
        try:
            link.connect()
            link.arm()
            for i in range(50):
                link.send_duty(WheelDuty(0.01 * i, -0.01 * i))
                clock.sleep_until(clock.now_s() + 0.013)
                link.latest_telemetry()
            traces.append(([(t.firmware_time_ms, t.seq_applied, t.duty, t.state) for t in link.telemetry_log],
                           link.stats()["rx_bytes"], fw.regs()))
        finally:
            link.close()
            fw.close()
    assert traces[0] == traces[1]
    assert len(traces[0][0]) > 10
