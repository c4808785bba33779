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
def slow_build(built_firmware) -> Path:
    """The non-default rate: every build at FW_BAUD=115200 (the default is 250000)."""
    r = subprocess.run(["make", "-s", "-C", str(ROOT / "firmware"), "firmware", "FW_BAUD=115200"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    return BUILD / "baud-115200/uno/firmware.elf"


def test_the_default_rate_is_the_same_everywhere():
    """firmware config.h, the host's default, the firmware model and PlatformIO's monitor agree."""
    import configparser
    import re

    from host.link.baud import CANDIDATE_BAUDS, DEFAULT_BAUD
    from sim.firmware_model import FirmwareModelConfig

    config_h = (ROOT / "firmware/include/config.h").read_text()
    assert int(re.search(r"#define FW_BAUD (\d+)UL", config_h).group(1)) == DEFAULT_BAUD == 250000
    assert FirmwareModelConfig().baud == DEFAULT_BAUD and FirmwareModelConfig().wire_baud == 250000.0  # exact
    assert CANDIDATE_BAUDS[0] == DEFAULT_BAUD  # the default is probed first
    ini = configparser.ConfigParser()
    ini.read(ROOT / "firmware/platformio.ini")
    assert ini["env"]["monitor_speed"] == str(DEFAULT_BAUD)


@pytest.mark.avr
@pytest.mark.parametrize("fw_baud", [250000, 115200])
def test_doctor_names_the_rate_that_answers(built_firmware, slow_build, fw_baud):
    from sim.avr import AvrFirmware
    from sim.serial_line import PtyLine

    elf = BUILD / "uno/firmware.elf" if fw_baud == 250000 else slow_build
    wrong = 115200 if fw_baud == 250000 else 250000
    with AvrFirmware(elf, None, realtime=True) as fw, PtyLine(fw.port, fw_baud) as line:
        ok = _host("doctor", "--port", line.device, "--baud", str(fw_baud))
        assert ok.returncode == 0 and "tde-robot firmware" in ok.stdout, ok.stdout + ok.stderr
        bad = _host("doctor", "--port", line.device, "--baud", str(wrong))
        assert bad.returncode == 1, bad.stdout + bad.stderr
        assert "baud rate mismatch" in bad.stdout and f"answers at {fw_baud} baud: use --baud {fw_baud}" in bad.stdout
        assert f"fix: host doctor --port {line.device} --baud {fw_baud}" in bad.stdout
        assert "Traceback" not in bad.stderr


@pytest.mark.avr
def test_ports_probe_tells_the_mismatch(slow_build):
    from host.cli.serial_ports import probe_port
    from sim.avr import AvrFirmware
    from sim.serial_line import PtyLine

    with AvrFirmware(slow_build, None, realtime=True) as fw, PtyLine(fw.port, 115200) as line:
        banner, hint = probe_port(line.device, 2.5, 115200)
        assert banner is not None and banner.board == "uno" and hint == ""
        banner, hint = probe_port(line.device)  # the default rate, 250000
        assert banner is None
        assert "no valid frame at 250000 baud" in hint and "use --baud 115200" in hint
