"""Fault injection in the vision-in-the-loop sim: each fault ends in a safe stop and a recovery,
with nothing lost from the run log (ground truth from the plant)."""

import json

import numpy as np
import pytest

from host.runlog import read_steps


def _run(host_cli, tmp_path, *faults, duration="20"):
    run = tmp_path / "run"
    argv = ["run", "--sim", "--scenario", "bench", "--duration", duration, "--json", "--log", str(run)]
    for f in faults:
        argv += ["--fault", f]
    r = host_cli(*argv)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    return summary, read_steps(run), (run / "events.log").read_text()


def _check_held_then_recovered(summary, cols, events, t0, t1):
    t = cols["t_s"]
    assert summary["steps"] == len(t)  # every step is in the log
    assert summary["safety_events"]["tracking_lost"] == 1
    assert "motion held: tracking lost" in events and "motion resumed" in events
    held = (cols["moving"] == 0) & (t > t0) & (t < t1 + 0.5)
    assert held.sum() >= 15  # about t1 - t0 seconds at 30 Hz
    assert np.all(cols["duty_r"][held] == 0) and np.all(cols["duty_l"][held] == 0)  # motors stopped
    # stopped within the estimator's max age (0.25 s) + a frame of latency after the last good frame
    first_held = t[held][0]
    assert first_held < t0 + 0.35
    # recovery: tracking again within ~0.5 s of the fault's end, then back on the reference
    resumed = t[(cols["moving"] == 1) & (t > t1)]
    assert resumed[0] < t1 + 0.6
    late = t > t1 + 4.0
    err = np.hypot(cols["x_ref_m"] - cols["x_true_m"], cols["y_ref_m"] - cols["y_true_m"])
    assert np.sqrt(np.mean(err[late] ** 2)) < 0.01


@pytest.mark.slow
def test_camera_dropout_stops_then_recovers(host_cli, tmp_path):
    summary, cols, events = _run(host_cli, tmp_path, "camera_dropout@8-9")
    _check_held_then_recovered(summary, cols, events, 8.0, 9.0)
    # the second of dropout withholds 30 frames, the camera loses ~1 % more: each counted once
    assert 30 <= summary["frames_lost_in_camera"] <= 45
    assert summary["frames_lost_in_camera"] <= summary["frames_dropped"] <= summary["frames_lost_in_camera"] + 5
    # every frame the camera made in the 20 s (but the last 60 ms, still in flight) was seen or dropped
    assert abs(summary["frames"] + summary["frames_dropped"] - 20.0 * 30) <= 3


@pytest.mark.slow
def test_marker_occlusion_stops_without_jumping_then_recovers(host_cli, tmp_path):
    summary, cols, events = _run(host_cli, tmp_path, "occlusion@8-9")
    _check_held_then_recovered(summary, cols, events, 8.0, 9.0)
    assert summary["frames_not_found"] >= 20
    # around the occlusion, a valid estimate never jumps away from the truth
    t = cols["t_s"]
    window = (t > 7.5) & (t < 10.0) & (cols["tracking"] == 1)
    jump = np.hypot(cols["x_est_m"] - cols["x_true_m"], cols["y_est_m"] - cols["y_true_m"])[window]
    assert np.nanmax(jump) < 0.03


def test_bad_fault_spec_is_one_line(host_cli):
    r = host_cli("run", "--sim", "--fault", "meteor@3-4")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "bad fault" in r.stderr


def _true_speed(cols):
    return np.hypot(np.diff(cols["x_true_m"]), np.diff(cols["y_true_m"])) / np.diff(cols["t_s"])


@pytest.mark.slow
def test_link_cut_failsafe_stops_the_robot_then_rearms(host_cli, tmp_path):
    summary, cols, events = _run(host_cli, tmp_path, "link_cut@8-9")
    t = cols["t_s"][1:]
    speed = _true_speed(cols)
    assert np.median(speed[(t > 7) & (t < 8)]) > 0.15  # driving before the cut
    # the firmware's own failsafe (250 ms) stops the motors while the host still sends
    assert np.max(speed[(t > 8.45) & (t < 9.0)]) < 0.02
    assert summary["safety_events"]["link_lost"] == 1
    assert summary["safety_events"]["rearmed"] == 1
    assert "motion held: link lost" in events and "re-armed" in events
    late = cols["t_s"] > 13
    err = np.hypot(cols["x_ref_m"] - cols["x_true_m"], cols["y_ref_m"] - cols["y_true_m"])
    assert np.sqrt(np.mean(err[late] ** 2)) < 0.01
    assert summary["steps"] == len(cols["t_s"])


@pytest.mark.slow
def test_board_reset_mid_run_comes_back_disarmed_then_rearms(host_cli, tmp_path):
    summary, cols, events = _run(host_cli, tmp_path, "board_reset@8")
    assert summary["safety_events"]["link_not_armed"] == 1 and summary["safety_events"]["rearmed"] == 1
    t = cols["t_s"]
    after = (t > 8.0) & (t < 8.2)
    assert np.any(cols["armed"][after] == 0)  # telemetry said DISARMED after the reset
    late = t > 12
    err = np.hypot(cols["x_ref_m"] - cols["x_true_m"], cols["y_ref_m"] - cols["y_true_m"])
    assert np.sqrt(np.mean(err[late] ** 2)) < 0.01


def test_link_faults_need_a_firmware(host_cli):
    r = host_cli("run", "--sim", "--firmware", "ideal", "--fault", "link_cut@1-2", "--duration", "3")
    assert r.returncode == 2 and "need a firmware" in r.stderr
