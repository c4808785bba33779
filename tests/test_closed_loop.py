"""The closed loop as a user runs it: vision in the loop on the bench profile (30 Hz camera,
60 ms latency, pixel noise, JPEG, distractors, 8-bit PWM through the firmware model), the
controller comparison under the same conditions, and the real firmware in simavr."""

import json

import pytest


def _run(host_cli, tmp_path, *extra, duration="30"):
    r = host_cli("run", "--sim", "--scenario", "bench", "--duration", duration, "--json",
                 "--log", str(tmp_path / "_".join(extra or ("default",)).replace("-", "")), *extra)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def bench_runs(tmp_path_factory):
    import subprocess
    import sys

    out = {}
    tmp = tmp_path_factory.mktemp("bench")
    for controller in ("tde-asmc", "tde-smc", "kinematic"):
        r = subprocess.run([sys.executable, "-m", "host.cli", "run", "--sim", "--scenario", "bench", "--json",
                            "--controller", controller, "--log", str(tmp / controller)],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        out[controller] = json.loads(r.stdout.strip().splitlines()[-1])
    return out


@pytest.mark.slow
def test_vision_in_the_loop_tracks_the_bench_circle_within_2_cm(bench_runs):
    s = bench_runs["tde-asmc"]
    assert s["feedback"] == "vision" and s["frames"] > 800
    assert s["rms_position_error_m"] <= 0.02
    assert s["k_hat_max"] <= 0.3 + 1e-12  # bounded by its ceiling
    assert s["estimator_rms_m"] < 0.005
    assert s["latency_ms_p50"] > 60  # the camera's latency is really in the loop


@pytest.mark.slow
def test_no_sustained_chattering_and_the_comparison_holds(bench_runs):
    asmc, smc, kin = bench_runs["tde-asmc"], bench_runs["tde-smc"], bench_runs["kinematic"]
    # the adaptive gain sits at its floor most of the time: far less PWM activity than a constant gain
    assert asmc["chattering_duty_per_s"] < 0.25 * smc["chattering_duty_per_s"]
    assert asmc["chattering_duty_per_s"] < 1.0  # less than one full-scale PWM swing per second
    # both TDE laws beat the kinematic baseline on the same run conditions
    assert asmc["rms_position_error_m"] < 0.5 * kin["rms_position_error_m"]
    assert smc["rms_position_error_m"] < 0.5 * kin["rms_position_error_m"]
