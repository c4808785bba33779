"""The C unit tests (protocol vectors, state machine), host-compiled by the project's Makefile
with ASan + UBSan, and the libFuzzer run of the frame decoder (bounded time)."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from pathlib import Path

FW = Path(__file__).resolve().parents[2] / "firmware"


def test_c_unit_tests_pass(host_tools):
    r = subprocess.run(["make", "-s", "-C", str(FW), "test"], capture_output=True, text=True)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-3000:]
    counts = re.findall(r"(test_\w+): (\d+) checks, (\d+) failures", out)
    assert {name for name, _, _ in counts} == {"test_protocol", "test_fwcore"}, out
    for name, checks, failures in counts:
        assert int(checks) > 30 and int(failures) == 0, (name, checks, failures)


def test_c_tests_can_fail(host_tools, tmp_path):
    """The C vector test really reads the vectors file: a corrupted vector makes it fail."""
    vectors = (FW / "lib/protocol/test_vectors.json").read_text()
    bad = vectors.replace('"crc": "29b1"', '"crc": "29b2"')
    assert bad != vectors
    path = tmp_path / "vectors.json"
    path.write_text(bad)
    r = subprocess.run([str(host_tools / "test_protocol"), str(path)], capture_output=True, text=True)
    assert r.returncode == 1 and "1 failures" in r.stdout


@pytest.mark.skipif(shutil.which("clang") is None, reason="clang (libFuzzer) not installed")
def test_fuzz_frame_decoder_bounded_run():
    r = subprocess.run(["make", "-s", "-C", str(FW), "fuzz", "FUZZ_SECONDS=20"], capture_output=True, text=True,
                       timeout=300)
    out = r.stdout + r.stderr
    if "-fsanitize=fuzzer" in out and "cannot find" in out:
        pytest.skip("libFuzzer runtime missing (libclang-rt-14-dev)")
    assert r.returncode == 0, out[-3000:]
    runs = re.search(r"stat::number_of_executed_units:\s+(\d+)", out)
    assert runs and int(runs.group(1)) > 10000, out[-1500:]
    assert "ERROR: AddressSanitizer" not in out and "runtime error" not in out
