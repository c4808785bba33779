"""The upload, end to end, in simavr: the board's bootloader (Optiboot on the Uno and new Nano,
ATmegaBOOT at 57600 baud on the old Nano) runs from its boot section with its UART on TCP;
avrdude writes and verifies the firmware through it; then `host doctor` finds the firmware that
the bootloader started (make -C firmware sim-upload). The PlatformIO upload: test_platformio.py."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.avr
FW = Path(__file__).resolve().parents[2] / "firmware"


def _hex_bytes(path: Path) -> int:
    return sum(int(line[1:3], 16) for line in path.read_text().split() if line[7:9] == "00")


@pytest.fixture(scope="module")
def avrdude(built_firmware):
    if shutil.which("avrdude") is None:
        pytest.skip("avrdude not installed (bash tools/install-system-deps.sh)")
    r = subprocess.run(["make", "-s", "-C", str(FW), "optiboot"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    return shutil.which("avrdude")


@pytest.mark.parametrize("env", ["uno", "nanoatmega328old"])
def test_sim_upload_through_the_bootloader_then_doctor(avrdude, env):
    r = subprocess.run(["make", "-s", "-C", str(FW), "sim-upload", f"ENV={env}"], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    result = json.loads(r.stdout.strip().splitlines()[-1])
    assert result["uploaded_bytes"] == _hex_bytes(FW / "build" / env / "firmware.hex")
    assert result["verify_ok"] and result["handshake_ok"]
    assert result["firmware"].endswith(f"on {env}")
    assert result["bootloader"] == ("optiboot_atmega328.hex" if env == "uno" else "ATmegaBOOT_168_atmega328.hex")


def _stk500_sync(dtr_reset: bool) -> bytes:
    """STK500 GET_SYNC ('0 ') to Optiboot in the harness; returns what came back within 1.5 s."""
    args = [str(FW / "build/simavr-harness"), "--boot", str(FW / "build/optiboot/optiboot_atmega328.hex"), "--free",
            "--realtime"] + (["--dtr-reset"] if dtr_reset else [])
    h = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        port = int(h.stdout.readline().split()[1])
        with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
            got = b""
            deadline = time.monotonic() + 1.5
            while time.monotonic() < deadline and b"\x14\x10" not in got:
                try:
                    s.sendall(b"0 ")
                    s.settimeout(0.2)
                    got += s.recv(64)
                except socket.timeout:
                    pass
                except OSError:  # the simulated board went away (ran off the empty flash)
                    break
        return got
    finally:
        try:
            h.stdin.close()
        except OSError:
            pass
        h.wait(timeout=5)


def test_the_bootloader_is_what_takes_the_upload(avrdude):
    """With the reset that opening the port causes, Optiboot answers STK500 (INSYNC, OK); without
    it, Optiboot hands over to the (empty) application at once and nothing answers."""
    assert b"\x14\x10" in _stk500_sync(dtr_reset=True)
    assert b"\x14\x10" not in _stk500_sync(dtr_reset=False)


def test_the_optiboot_that_debian_ships_does_not_fit_its_boot_section():
    """Why build/optiboot is built from source (firmware/Makefile, optiboot): Debian's hex runs
    past the 32 KB flash (and its version word lands on code)."""
    hexfile = Path("/usr/share/arduino/hardware/arduino/avr/bootloaders/optiboot/optiboot_atmega328.hex")
    if not hexfile.exists():
        pytest.skip("arduino-core-avr not installed")
    ends = [int(line[3:7], 16) + int(line[1:3], 16) for line in hexfile.read_text().split() if line[7:9] == "00"]
    assert max(ends) > 0x8000
    built = FW / "build/optiboot/optiboot_atmega328.hex"
    if built.exists():
        ends = [int(line[3:7], 16) + int(line[1:3], 16) for line in built.read_text().split() if line[7:9] == "00"]
        assert max(ends) <= 0x8000
