"""platformio.ini and the Makefile must build the same sources with the same project flags and
pin configurations (checked here from the two files; test_platformio.py also runs `pio run`)."""

from __future__ import annotations

import configparser
import re

from pathlib import Path

FW = Path(__file__).resolve().parents[2] / "firmware"


def _makefile_vars() -> dict[str, str]:
    text = (FW / "Makefile").read_text().replace("\\\n", " ")
    out = {}
    for m in re.finditer(r"^([A-Za-z_][A-Za-z0-9_]*)\s*:?=\s*(.*)$", text, re.M):
        out[m.group(1)] = " ".join(m.group(2).split())
    return out


def _pio() -> configparser.ConfigParser:
    cp = configparser.ConfigParser(interpolation=None, inline_comment_prefixes=(";",))
    cp.read(FW / "platformio.ini")
    return cp


def _pio_flags(cp: configparser.ConfigParser, env: str) -> list[str]:
    raw = cp[f"env:{env}"].get("build_flags", "")
    base = cp["env"].get("build_flags", "")
    return " ".join(raw.replace("${env.build_flags}", base).split()).split()


def test_same_environments():
    mk = _makefile_vars()
    pio_envs = {s.split(":", 1)[1] for s in _pio().sections() if s.startswith("env:")}
    assert set(mk["ENVS"].split()) == pio_envs
    assert {"uno", "nanoatmega328", "nanoatmega328old"} <= pio_envs


def test_same_flags_and_pin_configuration_per_environment():
    mk = _makefile_vars()
    cp = _pio()
    for env in mk["ENVS"].split():
        make_flags = mk["FW_FLAGS"].split() + mk[f"ENV_FLAGS_{env}"].split()
        assert _pio_flags(cp, env) == make_flags, env


def test_same_sources():
    mk = _makefile_vars()
    srcs = mk["FW_SRCS"].split()
    cp = _pio()
    assert cp["platformio"]["src_dir"] == "src" and cp["platformio"]["lib_dir"] == "lib"
    src_in_pio = {"src/" + m for m in re.findall(r"\+<([^>]+)>", cp["env"]["build_src_filter"])}
    libs = sorted(str(p.relative_to(FW)) for p in (FW / "lib").glob("*/*.c"))
    srcs_pio = sorted(src_in_pio) + libs  # PlatformIO compiles every library under lib/
    assert sorted(srcs) == sorted(srcs_pio)
    for s in srcs:
        assert (FW / s).exists(), s


def test_boards_match_bootloaders():
    cp = _pio()
    assert cp["env:uno"]["board"] == "uno"
    assert cp["env:nanoatmega328"]["board"] == "nanoatmega328new"  # Optiboot, 115200 upload
    assert cp["env:nanoatmega328old"]["board"] == "nanoatmega328"  # old bootloader, 57600 upload
    mk = _makefile_vars()
    assert mk["UPLOAD_BAUD_nanoatmega328old"] == cp["env:nanoatmega328old"]["upload_speed"] == "57600"
    assert "-DFW_WATCHDOG=0" in mk["ENV_FLAGS_nanoatmega328old"]


def test_flash_target_explains_what_is_missing(built_firmware):
    import subprocess

    r = subprocess.run(["make", "-s", "-C", str(FW), "flash"], capture_output=True, text=True)
    out = r.stdout + r.stderr
    assert r.returncode != 0
    assert "PORT=/dev/ttyUSB0" in out, out
