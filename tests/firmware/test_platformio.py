"""PlatformIO, run for real: every env of firmware/platformio.ini built by `pio run` (offline
through ../shared/tools/pio-offline-core when it sits beside the clone, as in CI), with the same
section sizes as the Makefile's builds; and `pio run -t upload --upload-port net:...` writing the
firmware through Optiboot in simavr (make -C firmware pio-build / sim-upload METHOD=pio).

A clone without ../shared and without REQUIRE_PLATFORMIO=1 skips these (plain PlatformIO would
download its platform and toolchain); CI sets REQUIRE_PLATFORMIO=1 (.ci/run)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

pytestmark = [pytest.mark.avr, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[2]
FW = ROOT / "firmware"
ENVS = ["uno", "uno_tb6612", "uno_dualpwm", "nanoatmega328", "nanoatmega328old"]


@pytest.fixture(scope="module")
def pio_builds(built_firmware):
    offline = Path(os.environ.get("PIO_OFFLINE_CORE", ROOT.parent / "shared/tools/pio-offline-core"))
    if not offline.exists() and not os.environ.get("REQUIRE_PLATFORMIO"):
        pytest.skip(f"PlatformIO builds skipped: {offline} not found (REQUIRE_PLATFORMIO=1 runs plain pio)")
    r = subprocess.run(["make", "-s", "-C", str(FW), "pio-build"], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_every_env_builds_with_platformio_and_matches_the_makefile(pio_builds):
    assert pio_builds["builds_agree"] is True
    assert sorted(pio_builds["envs"]) == sorted(ENVS)
    for env in ENVS:
        row = pio_builds["envs"][env]
        assert row["same"] and row["make"] == row["pio"], (env, row)
        assert (FW / ".pio/build" / env / "firmware.hex").exists()
    assert pio_builds["envs"]["uno"]["flash_bytes"] <= 6144 and pio_builds["envs"]["uno"]["ram_bytes"] <= 400


def test_pio_upload_through_optiboot_in_simavr(pio_builds):
    if shutil.which("avrdude") is None:
        pytest.skip("avrdude not installed (bash tools/install-system-deps.sh)")
    r = subprocess.run(["make", "-s", "-C", str(FW), "sim-upload", "METHOD=pio", "ENV=uno"], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    result = json.loads(r.stdout.strip().splitlines()[-1])
    assert result["method"] == "pio" and result["verify_ok"] and result["handshake_ok"]
    assert result["uploaded_bytes"] == pio_builds["envs"]["uno"]["flash_bytes"]
