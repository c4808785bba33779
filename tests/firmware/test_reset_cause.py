"""The reset cause behind a bootloader, in simavr: Optiboot 4.4 (the Uno's) clears MCUSR, passes
nothing on and leaves its upload window through a watchdog reset, so the firmware must neither
trust r2 (it holds whatever the firmware had in it) nor take a watchdog reset for its own fault
unless its watchdog interrupt saw the hang. One board, three boots: DTR reset, DTR reset with a
stale r2 = WDRF, and a real hang (the uno_testhooks build behind the real Optiboot)."""

from __future__ import annotations

import socket
import subprocess
import time
from pathlib import Path

import pytest

from host.link import RESYNC
from host.interfaces import FirmwareState
from host.link import protocol as P

pytestmark = pytest.mark.avr
FW = Path(__file__).resolve().parents[2] / "firmware"
BUILD = FW / "build"
WDRF = 0x08


@pytest.fixture(scope="module")
def optiboot(built_firmware) -> Path:
    r = subprocess.run(["make", "-s", "-C", str(FW), "optiboot", "test-elf"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    return BUILD / "optiboot/optiboot_atmega328.hex"


def _banner(s: socket.socket, timeout_s: float = 5.0) -> P.Info:
    """The next INFO with seq 0 (the boot banner) on the connection."""
    decoder = P.FrameDecoder()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            data = s.recv(4096)
        except socket.timeout:
            continue
        if not data:
            break
        for item in decoder.feed(data):
            if isinstance(item, bytes):
                msg = P.Message.parse(item)
                if msg.type == P.MsgType.INFO and msg.seq == 0:
                    return P.Info.unpack(msg.body)
    raise AssertionError("no boot banner")


def test_behind_optiboot_a_dtr_reset_is_no_fault_and_a_hang_is(optiboot):
    h = subprocess.Popen([str(BUILD / "simavr-harness"), "--boot", str(optiboot), str(BUILD / "uno_testhooks/firmware.elf"),
                          "--dtr-reset", "--free", "--realtime"],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        port = int(h.stdout.readline().split()[1])
        # 1. opening the port resets the board (DTR): Optiboot's window, its watchdog exit, the firmware
        with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
            s.settimeout(0.2)
            info = _banner(s)
            assert info.state == FirmwareState.DISARMED and not info.reset_cause & WDRF, ("DTR reset", info)
            s.sendall(RESYNC + P.Message(0x7D, 1).wire())  # test hook: r2 = WDRF, then wait for a reset
            time.sleep(0.1)
        # 2. the next DTR reset hands the firmware MCUSR 0 and that stale r2 (Optiboot 4.4 never sets r2)
        with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
            s.settimeout(0.2)
            info = _banner(s)
            assert info.state == FirmwareState.DISARMED and not info.reset_cause & WDRF, ("stale r2 = WDRF", info)
            # 3. a real hang: the firmware's watchdog (interrupt, then reset), Optiboot, the firmware again
            s.sendall(RESYNC + P.Message(0x7E, 2).wire())
            info = _banner(s, 2.0)
            assert info.state == FirmwareState.FAULT and info.reset_cause == WDRF, ("the firmware hung", info)
    finally:
        h.stdin.write("quit\n")
        h.stdin.flush()
        h.wait(timeout=5)
