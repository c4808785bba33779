"""`host doctor --port` and `host ports --probe` against the real firmware, free-running in simavr
behind socket://127.0.0.1:PORT (as an ESP-Link bridge presents it): the doctor reports the
firmware's own version, protocol and battery reading, and leaves it DISARMED with the motors off.
"""

from __future__ import annotations

import json
import re
import socket
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from host.interfaces import FirmwareState
from host.link import protocol as P

REPO = Path(__file__).resolve().parents[2]


def _doctor(port_url: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "host.cli", "doctor", "--port", port_url], capture_output=True,
                          text=True, timeout=60, cwd=REPO)


def _line(r: subprocess.CompletedProcess, check: str) -> str:
    found = [line for line in r.stdout.splitlines() if line[6:].startswith(f"{check}: ")]
    assert len(found) == 1, r.stdout
    return found[0]


def _firmware_stopped(fw) -> tuple[FirmwareState, float, float]:
    """Ask the firmware itself, through a link of its own: state and applied duties."""
    from host.clock import WallClock
    from host.link import LinkConfig, ProtocolLink, open_serial

    # no handshake (it would send STOP itself): only GET_TELEMETRY, then close the transport
    transport = open_serial(fw.port_url, LinkConfig())
    link = ProtocolLink(transport, LinkConfig(), WallClock(), threaded=False, port_name="check")
    try:
        tel = None
        for _ in range(20):
            tel = link.request_telemetry()
            if tel is not None:
                break
        assert tel is not None
        return tel.state, tel.duty.right, tel.duty.left
    finally:
        transport.close()


def _arm_and_drive_then_vanish(fw) -> None:
    """Another host arms the robot, drives it, and disappears without STOP."""
    host, port = fw.port_url.removeprefix("socket://").split(":")
    with socket.create_connection((host, int(port)), timeout=2) as s:
        s.sendall(P.arm(1) + P.set_pwm(2, 120, 120))
        deadline = time.monotonic() + 2
        got = b""
        while P.Message(P.MsgType.ACK, 1, bytes([P.MsgType.ARM])).wire() not in got and time.monotonic() < deadline:
            got += s.recv(256)
        assert P.Message(P.MsgType.ACK, 1, bytes([P.MsgType.ARM])).wire() in got


@pytest.mark.avr
def test_doctor_reports_the_real_firmware_and_leaves_it_disarmed(built_firmware):
    from sim.avr import AvrFirmware

    fw = AvrFirmware(clock=None, realtime=True, battery_v=6.3)
    try:
        r = _doctor(fw.port_url)
        assert r.returncode == 0, r.stdout + r.stderr
        assert r.stderr == "" and "FAIL" not in r.stdout
        port = _line(r, f"port {fw.port_url}")
        assert port.startswith(f"ok    port {fw.port_url}: tde-robot firmware 1.1.0 on uno (L298N driver), protocol v1")
        assert _line(r, "firmware state").startswith("ok    firmware state: DISARMED when the host connected; "
                                                      "DISARMED after STOP")
        volts = float(re.search(r"battery: (\d+\.\d+) V", _line(r, "battery")).group(1))
        assert abs(volts - 6.3) < 0.1  # the firmware's ADC reading, not a constant
        assert _firmware_stopped(fw) == (FirmwareState.DISARMED, 0.0, 0.0)
    finally:
        fw.close()


@pytest.mark.avr
def test_doctor_on_a_robot_left_armed_says_so_and_stops_it(built_firmware):
    from sim.avr import AvrFirmware

    fw = AvrFirmware(clock=None, realtime=True)
    try:
        _arm_and_drive_then_vanish(fw)
        r = _doctor(fw.port_url)
        state = _line(r, "firmware state")
        # ARMED if the doctor got there within the failsafe time, FAILSAFE after it: never ok
        assert state.startswith(("FAIL  firmware state: ARMED", "warn  firmware state: FAILSAFE")), state
        assert "DISARMED after STOP" in state
        assert _firmware_stopped(fw) == (FirmwareState.DISARMED, 0.0, 0.0)
    finally:
        fw.close()


@pytest.mark.avr
def test_ports_probe_reads_the_real_firmware_banner(built_firmware, monkeypatch, capsys):
    from serial.tools import list_ports

    from host.cli import main
    from sim.avr import AvrFirmware

    fw = AvrFirmware(clock=None, realtime=True)
    try:
        entry = SimpleNamespace(device=fw.port_url, vid=0x2341, pid=0x0043, description="Arduino Uno",
                                hwid="USB VID:PID=2341:0043", manufacturer="Arduino", serial_number=None)
        monkeypatch.setattr(list_ports, "comports", lambda *a, **k: [entry])
        assert main(["ports", "--probe", "--json"]) == 0
        (row,) = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert row["firmware"] == "tde-robot firmware 1.1.0, protocol v1, board uno"
        assert row["banner"]["state"] == "DISARMED" and "Uno" in row["board_guess"]
        assert _firmware_stopped(fw) == (FirmwareState.DISARMED, 0.0, 0.0)
    finally:
        fw.close()
