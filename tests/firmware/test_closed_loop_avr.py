"""`host run --sim --firmware avr`: the closed loop through the real firmware in simavr."""

import json

import pytest


@pytest.mark.avr
def test_the_loop_closes_through_the_real_firmware_in_simavr(host_cli, tmp_path, built_firmware):
    r = host_cli("run", "--sim", "--scenario", "bench", "--duration", "12", "--json", "--firmware", "avr",
                 "--log", str(tmp_path / "run"))
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["stop_reason"] == "completed"
    assert s["rms_position_error_m"] <= 0.02
    assert sum(s["safety_events"].values()) == 0
