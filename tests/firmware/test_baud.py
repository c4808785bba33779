"""Baud rates: FW_BAUD builds, --baud on the host, and a mismatch told as one (garbage, not
silence) with the rate that answers. The wrong rate is physical here: sim/serial_line.PtyLine puts
a pty in front of the simavr board and re-times every bit between the rate the host set on the
pty (pyserial, --baud) and the firmware's UART rate."""

from __future__ import annotations

import random
import subprocess
import sys
from pathlib import Path

import pytest

from host.link import protocol as P
from sim.serial_line import avr_actual_baud, uart_resample

ROOT = Path(__file__).resolve().parents[2]
BUILD = ROOT / "firmware/build"


def test_resampling_keeps_bytes_at_matching_rates_and_garbles_them_across():
    rng = random.Random(3)
    stream = b"".join(P.set_pwm(k + 1, rng.randint(-255, 255), rng.randint(-255, 255)) for k in range(200))
    # 115200 on the host, 117647 on the AVR: 2.1 % apart, inside a UART's tolerance
    assert uart_resample(stream, 115200, avr_actual_baud(115200)) == stream
    assert uart_resample(stream, avr_actual_baud(250000), 250000) == stream
    for tx, rx in ((250000, avr_actual_baud(115200)), (avr_actual_baud(115200), 250000), (115200, 57600)):
        got = uart_resample(stream, tx, rx)
        assert got and got != stream
        assert not any(isinstance(i, bytes) for i in P.FrameDecoder().feed(got)), (tx, rx)


def _host(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "host.cli", *args], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def fast_build(built_firmware) -> Path:
    r = subprocess.run(["make", "-s", "-C", str(ROOT / "firmware"), "firmware", "FW_BAUD=250000"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    return BUILD / "baud-250000/uno/firmware.elf"


@pytest.mark.avr
@pytest.mark.parametrize("fw_baud", [115200, 250000])
def test_doctor_names_the_rate_that_answers(built_firmware, fast_build, fw_baud):
    from sim.avr import AvrFirmware
    from sim.serial_line import PtyLine

    elf = BUILD / "uno/firmware.elf" if fw_baud == 115200 else fast_build
    wrong = 250000 if fw_baud == 115200 else 115200
    with AvrFirmware(elf, None, realtime=True) as fw, PtyLine(fw.port, fw_baud) as line:
        ok = _host("doctor", "--port", line.device, "--baud", str(fw_baud))
        assert ok.returncode == 0 and "tde-robot firmware" in ok.stdout, ok.stdout + ok.stderr
        bad = _host("doctor", "--port", line.device, "--baud", str(wrong))
        assert bad.returncode == 1, bad.stdout + bad.stderr
        assert "baud rate mismatch" in bad.stdout and f"answers at {fw_baud} baud: use --baud {fw_baud}" in bad.stdout
        assert f"fix: host doctor --port {line.device} --baud {fw_baud}" in bad.stdout
        assert "Traceback" not in bad.stderr


@pytest.mark.avr
def test_ports_probe_tells_the_mismatch(fast_build):
    from host.cli.serial_ports import probe_port
    from sim.avr import AvrFirmware
    from sim.serial_line import PtyLine

    with AvrFirmware(fast_build, None, realtime=True) as fw, PtyLine(fw.port, 250000) as line:
        banner, hint = probe_port(line.device, 2.5, 250000)
        assert banner is not None and banner.board == "uno" and hint == ""
        banner, hint = probe_port(line.device, 2.5, 115200)
        assert banner is None
        assert "no valid frame at 115200 baud" in hint and "use --baud 250000" in hint
