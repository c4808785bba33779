"""The loop's safety rules, end to end in the sim (ground truth from the plant)."""

import json
from pathlib import Path

import numpy as np

from host.runlog import read_steps

BENCH = (Path(__file__).parents[1] / "host/data/scenarios/bench.yaml").read_text()


def _scenario(tmp_path, text):
    p = tmp_path / "scenario.yaml"
    p.write_text(text)
    return str(p)


def test_robot_outside_the_arena_margin_is_stopped_and_the_run_ends(host_cli, tmp_path):
    scen = _scenario(tmp_path, BENCH.replace("start_pose: [0.3, -0.1, 1.5708]", "start_pose: [0.95, 0.0, 0.0]"))
    run = tmp_path / "run"
    r = host_cli("run", "--sim", "--scenario", scen, "--duration", "5", "--json", "--log", str(run))
    assert r.returncode == 3, r.stderr  # a safety stop
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["stop_reason"] == "arena edge"
    assert "arena margin" in (run / "events.log").read_text()
    cols = read_steps(run)
    assert np.all(cols["duty_r"] == 0) and np.all(cols["duty_l"] == 0)  # never drove towards the edge


def test_speed_limit_holds_the_motors(host_cli, tmp_path):
    scen = _scenario(tmp_path, BENCH.replace("max_speed_m_s: 0.5", "max_speed_m_s: 0.15"))
    run = tmp_path / "run"
    r = host_cli("run", "--sim", "--scenario", scen, "--duration", "6", "--json", "--log", str(run))
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["safety_events"]["speed_limit"] > 0
    cols = read_steps(run)
    fast = np.hypot(np.diff(cols["x_est_m"]), np.diff(cols["y_est_m"])) / np.diff(cols["t_s"]) > 0.15
    held_after = cols["moving"][1:][fast]
    assert np.mean(held_after == 0) > 0.5  # mostly held while over the limit


def test_nothing_moves_before_the_first_pose(host_cli, tmp_path):
    run = tmp_path / "run"
    r = host_cli("run", "--sim", "--duration", "2", "--log", str(run))
    assert r.returncode == 0, r.stderr
    cols = read_steps(run)
    early = cols["t_s"] < 0.06  # the first frame arrives after the camera's 60 ms latency
    assert np.all(cols["moving"][early] == 0) and np.all(cols["duty_r"][early] == 0)
    assert "waiting for the first pose" in (run / "events.log").read_text()


def test_timing_warnings_name_what_to_do():
    from host.metrics import timing_warnings

    w = timing_warnings({"frames": 300, "frames_dropped": 100, "steps": 400, "deadlines_missed": 40,
                         "host_ms_p99": 45.0, "duration_s": 20.0}, 1 / 30)
    assert any("dropped" in m and "resolution" in m for m in w)
    assert any("longer than the 33 ms period" in m for m in w)
    assert any("15.0 frames/s" in m for m in w)
    assert timing_warnings({"frames": 600, "frames_dropped": 3, "steps": 600, "deadlines_missed": 0,
                            "duration_s": 20.0}, 1 / 30) == []


def test_a_runaway_ends_the_run_as_a_safety_stop(host_cli, tmp_path):
    """Motors that ignore zero duty (a shorted driver: --fault motor_stuck) run the robot over the
    speed limit however long the host holds: the run ends as a runaway, a safety stop. The same
    limit without the fault only holds (test_speed_limit_holds_the_motors)."""
    # an arena it cannot leave in the time: the runaway, not the arena's edge, must stop it
    scen = _scenario(tmp_path, BENCH.replace("width_m: 2.0", "width_m: 20.0").replace("height_m: 1.5", "height_m: 20.0"))
    run = tmp_path / "run"
    r = host_cli("run", "--sim", "--scenario", scen, "--duration", "12", "--fault", "motor_stuck@4-12", "--json",
                 "--log", str(run))
    assert r.returncode == 3, r.stderr  # a safety stop
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["stop_reason"] == "runaway"
    events = (run / "events.log").read_text()
    assert "motion held: speed" in events and "runaway" in events
    held_at = float(next(line.split()[0] for line in events.splitlines() if "motion held: speed" in line))
    assert held_at > 4.0  # the fault made it fast
    cols = read_steps(run)
    t, after = cols["t_s"], cols["t_s"] >= held_at
    # zero duty from the hold on, all the way to the end, which came the runaway time (0.5 s) later
    assert np.all(cols["duty_r"][after] == 0) and np.all(cols["duty_l"][after] == 0)
    assert np.all(cols["moving"][after] == 0)
    assert held_at + 0.5 - 1e-9 <= t[-1] < held_at + 0.6
    speed = np.hypot(np.diff(cols["x_true_m"]), np.diff(cols["y_true_m"])) / np.diff(t)
    assert np.all(speed[after[1:]] > 0.5)  # the plant never slowed: the motors did not obey
    assert events.count("motion held: speed") == 1  # one event for the whole hold
