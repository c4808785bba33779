"""The fuzzer's time and freshness oracles (firmware/test/fuzz_decoder.c) catch planted bugs.

The fuzz target is compiled with gcc and a plain main() (test/fuzz_replay.c) and run over the
seed corpus (tools/fuzz_seeds.py: sessions that start just before the 2^32 ms wrap and cross the
failsafe). On the real core it finds nothing; on a copy of fwcore.c with one planted bug it must
abort. (`make -C firmware fuzz` runs the same target under libFuzzer, tests/firmware/test_c_units.py.)"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

FW = Path(__file__).resolve().parents[2] / "firmware"
CORE = FW / "lib/fwcore/fwcore.c"

MUTATIONS = {
    # the failsafe compares raw clocks: never fires once millis() wrapped past the last command
    "failsafe_wrap": ("if ((uint32_t)(now_ms - c->last_cmd_ms) > c->cfg.failsafe_ms) {",
                      "if (now_ms > c->last_cmd_ms && now_ms - c->last_cmd_ms > c->cfg.failsafe_ms) {"),
    # the failsafe one tick late: > replaced by > failsafe_ms + 1
    "failsafe_late": ("if ((uint32_t)(now_ms - c->last_cmd_ms) > c->cfg.failsafe_ms) {",
                      "if ((uint32_t)(now_ms - c->last_cmd_ms) > (uint32_t)c->cfg.failsafe_ms + 2u) {"),
    # freshness: the last applied command may be replayed
    "replay_of_last": ("if (!proto_seq_newer(seq, c->seq_fresh)) {",
                       "if ((int16_t)(uint16_t)(seq - c->seq_fresh) < 0) {"),
    # freshness: ARM does not open a new window (a restarted host could never drive)
    "no_window_on_arm": ("c->seq_fresh = seq; /* a new window", "/* a new window"),
}


def _build(tmp: Path, core_src: Path, name: str) -> Path:
    exe = tmp / name
    cmd = ["gcc", "-std=gnu99", "-O1", "-g", f"-I{FW}/lib/protocol", f"-I{FW}/lib/fwcore", f"-I{FW}/include",
           f"-I{FW}/test", str(FW / "test/fuzz_decoder.c"), str(FW / "lib/protocol/protocol.c"), str(core_src),
           str(FW / "test/host_port.c"), str(FW / "test/fuzz_replay.c"), "-o", str(exe)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    return exe


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> list[str]:
    if shutil.which("gcc") is None:
        pytest.skip("gcc missing")
    d = tmp_path_factory.mktemp("seeds")
    subprocess.run([sys.executable, str(FW / "tools/fuzz_seeds.py"), str(FW / "lib/protocol/test_vectors.json"),
                    str(d)], check=True)
    return sorted(str(p) for p in d.iterdir())


def test_the_real_core_passes_every_oracle(tmp_path, seeds):
    r = subprocess.run([str(_build(tmp_path, CORE, "real")), *seeds], capture_output=True, text=True)
    assert r.returncode == 0 and "no finding" in r.stdout, r.stderr[-1000:]


@pytest.mark.parametrize("name", sorted(MUTATIONS))
def test_a_planted_bug_is_found(tmp_path, seeds, name):
    old, new = MUTATIONS[name]
    src = CORE.read_text()
    assert src.count(old) == 1, f"mutation {name} no longer applies to fwcore.c"
    mutant = tmp_path / "fwcore.c"
    mutant.write_text(src.replace(old, new))
    r = subprocess.run([str(_build(tmp_path, mutant, name)), *seeds], capture_output=True, text=True)
    assert r.returncode != 0, f"the fuzz oracles missed the planted bug {name}"
