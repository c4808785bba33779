"""Fixtures of the firmware tests: the firmware, harness and host tools are built once per
session with the project's Makefile; tests that need the AVR toolchain skip (with the reason)
only when it is missing (CI installs it: tools/install-system-deps.sh)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
FW = REPO / "firmware"
BUILD = FW / "build"


def _missing() -> str | None:
    from sim.avr import toolchain_missing

    return toolchain_missing()


@pytest.fixture(scope="session")
def built_firmware() -> Path:
    """firmware/build with every firmware build, the simavr harness and the host tools."""
    missing = _missing()
    if missing:
        pytest.skip(f"AVR toolchain missing: {missing}")
    r = subprocess.run(["make", "-s", "-C", str(FW), "all"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    return BUILD


@pytest.fixture(scope="session")
def host_tools() -> Path:
    """Host-compiled C tools only (gcc): tests, the fwcore driver."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc missing")
    r = subprocess.run(["make", "-s", "-C", str(FW), "host-tools"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    return BUILD
