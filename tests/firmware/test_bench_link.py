"""`host bench link` against the firmware in simavr (short run): keys, no loss, latency goal."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from host.cli import bench_link

ELF = Path(__file__).resolve().parents[2] / "firmware/build/uno/firmware.elf"
KEYS = {"commands_per_s", "wire_limit_per_s", "lost", "rtt_ms_p50", "rtt_ms_p99", "cmd_to_pwm_cycles"}


def _args(**kw) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    bench_link.add_arguments(p)
    ns = p.parse_args([])
    for k, v in kw.items():
        setattr(ns, k, v)
    return ns


@pytest.mark.avr
def test_bench_link_against_simavr(built_firmware):
    r = bench_link.run(_args(elf=str(ELF), seconds=0.5, pings=20))
    assert KEYS <= set(r)
    assert r["lost"] == 0 and r["commands_sent"] > 0 and r["commands_per_s"] > 0
    # a SET_PWM is 12 bytes on the wire: the leading 0x00 and the 11-byte frame
    # the default rate, 250000: exact on the AVR (U2X, UBRR 7)
    assert r["baud_actual"] == 250000 and r["wire_limit_per_s"] == pytest.approx(250000 / 10 / 12, rel=1e-3)
    assert r["sim_wire_limit_per_s"] == pytest.approx(16e6 / 704 / 12, rel=1e-3)  # simavr: 11 bit times a byte
    assert r["cmd_to_pwm_cycles"] is not None and r["cmd_to_pwm_cycles"] <= 2000  # cycles: deterministic
    assert r["rtt_ms_p99"] >= r["rtt_ms_p50"] > 0


def test_bench_link_missing_firmware_is_one_line(tmp_path):
    with pytest.raises(OSError, match="not found: run 'make firmware'"):
        bench_link.run(_args(elf=str(tmp_path / "none.elf")))


def test_bench_link_missing_port_is_one_line():
    with pytest.raises(OSError) as e:
        bench_link.run(_args(port="/dev/ttyDOESNOTEXIST0"))
    assert "not found" in str(e.value) and "\n" not in str(e.value)
