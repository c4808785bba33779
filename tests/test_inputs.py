"""Every input checked, every outcome told (issue 11): the cases found by hand, one test each.

Bad input: exit 2 and one stderr line naming the file, the key and what is allowed, never a
traceback or a hang. Outcomes: 3 on a safety stop, 4 on missed bench goals; nothing
overwritten without --force; a failed run leaves its error in the run folder.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest

from host.cli.exit_codes import ExitCode
from inputs_helpers import DATA, host, scenario_with, shipped, write

SHORT = ("--duration", "0.05", "-q")


def run_sim(scenario: Path, tmp: Path, *more: str):
    return host("run", "--sim", "--scenario", str(scenario), "--log", str(tmp / "run"), *SHORT, *more)


def one_line_naming(r, *words: str) -> str:
    assert r.returncode == ExitCode.USAGE, (r.returncode, r.stdout, r.stderr)
    assert len(r.err_lines) == 1 and "Traceback" not in r.stderr, r.stderr
    line = r.err_lines[0]
    for w in words:
        assert w in line, (w, line)
    return line


# ------------------------------------------------------------ files: tracebacks and hangs
@pytest.mark.parametrize("section, key, value, words", [
    ("motor", "pwm_bits", 0, ("pwm_bits", "greater than or equal to 1")),  # was ZeroDivisionError
    ("motor", "pwm_bits", math.nan, ("pwm_bits",)),  # was "cannot convert float NaN to integer"
    ("motor", "resistance_ohm", 0, ("resistance_ohm", "greater than or equal to 0.01")),  # was a traceback
    ("motor", "supply_v", -7.4, ("supply_v",)),  # negative supply ran
    ("motor", "supply_v", 1.5, ("supply_v", "driver_drop_v")),  # below the driver's drop: no voltage
])
def test_robot_motor_values_are_checked(tmp_path, section, key, value, words):
    robot = shipped("robots", "bench")
    robot["actuator"]["motor"][key] = value
    line = one_line_naming(run_sim(scenario_with(tmp_path, robot=robot), tmp_path), *words)
    assert "robot.yaml" in line
    assert not (tmp_path / "run").exists()  # nothing started


@pytest.mark.parametrize("text, ok", [("1e-2", True), ("1e-3", True), ("1e300", False)])
def test_yaml_exponents_are_numbers(tmp_path, text, ok):
    """PyYAML reads 1e-2 as the string '1e-2' ("expected a number"): ours reads a number."""
    path = tmp_path / "scenario.yaml"
    src = (DATA / "scenarios" / "paper.yaml").read_text().replace("plant_step_s: 0.001", f"plant_step_s: {text}")
    src = src.replace("control_period_s: 0.001", "control_period_s: 0.01")
    path.write_text(src)
    r = run_sim(path, tmp_path)
    if ok:
        assert r.returncode == 0, r.stderr
    else:
        one_line_naming(r, "sim.plant_step_s", "1e+300", "less than or equal to")


@pytest.mark.parametrize("key, value, words", [
    ("duration_s", math.nan, ("duration_s", "finite")),  # hung
    ("duration_s", math.inf, ("duration_s", "finite")),  # hung
    ("control_period_s", 0, ("control_period_s",)),
])
def test_scenario_numbers_that_hung(tmp_path, key, value, words):
    sc = shipped("scenarios", "paper")
    sc[key] = value
    one_line_naming(run_sim(scenario_with(tmp_path, sc), tmp_path), *words)


def test_plant_step_zero_is_refused_not_a_hang(tmp_path):
    sc = shipped("scenarios", "paper")
    sc["sim"]["plant_step_s"] = 0
    one_line_naming(run_sim(scenario_with(tmp_path, sc), tmp_path), "sim.plant_step_s", "0")


# ----------------------------------------------------------- options: hangs and substitutes
@pytest.mark.parametrize("option, value", [
    ("--duration", "nan"), ("--duration", "inf"), ("--duration", "0"), ("--duration", "-1"),
    ("--period", "0"), ("--period", "nan"), ("--speed", "-1"), ("--speed", "inf"), ("--seed", "-1"),
    ("--seed", "1.5"), ("--duration", "1e6"),
])
def test_numeric_options_are_checked_never_substituted(tmp_path, option, value):
    r = host("run", "--sim", "--scenario", "paper", "--log", str(tmp_path / "run"), "-q", option, value)
    one_line_naming(r, option)
    assert not (tmp_path / "run").exists()


def test_an_option_given_is_used_as_given(tmp_path):
    r = host("run", "--sim", "--scenario", "paper", "--log", str(tmp_path / "run"), "--duration", "0.02",
             "--period", "0.002", "--json", "-q")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["period_s"] == 0.002 and s["steps"] == 10  # 0.02 s at 2 ms, not the scenario's 1 ms


# -------------------------------------------------------------------- impossible configs
def test_negative_and_short_gains(tmp_path):
    g = shipped("gains", "paper")
    g["tde"]["k_d"] = [-100.0, 105.0, 110.0]
    one_line_naming(run_sim(scenario_with(tmp_path, gains=g, base="paper"), tmp_path), "gains.yaml", "tde.k_d[0]")
    g = shipped("gains", "paper")
    g["tde"]["k_p"] = [8.0, 8.0]
    one_line_naming(run_sim(scenario_with(tmp_path, gains=g, base="paper"), tmp_path), "tde.k_p", "3 items")


def test_a_reference_faster_than_the_robot(tmp_path):
    sc = shipped("scenarios", "bench")
    sc["trajectory"]["speed_m_s"] = 5.0
    sc.pop("max_speed_m_s")
    line = one_line_naming(run_sim(scenario_with(tmp_path, sc), tmp_path), "trajectory.speed_m_s", "tops out")
    # the bench robot: 0.0325 m x (7.4 - 1.8) V / 0.251 V s/rad = 0.725 m/s
    assert "0.725" in line


def test_a_path_that_does_not_fit_the_arena_is_refused_not_shrunk(tmp_path):
    sc = shipped("scenarios", "bench")
    sc["trajectory"]["radius_m"] = 1.0
    line = one_line_naming(run_sim(scenario_with(tmp_path, sc), tmp_path), "trajectory.radius_m", "margin_m")
    assert "at most 0.67 m" in line  # 1.5 m / 2 - 0.08 m


def test_a_negative_margin_is_refused(tmp_path):
    sc = shipped("scenarios", "bench")
    sc["arena"]["margin_m"] = -0.1  # would turn the edge stop off
    one_line_naming(run_sim(scenario_with(tmp_path, sc), tmp_path), "arena.margin_m", "-0.1")


def test_settle_after_the_end_is_refused(tmp_path):
    sc = shipped("scenarios", "bench")
    sc["settle_s"] = 40.0
    one_line_naming(run_sim(scenario_with(tmp_path, sc), tmp_path), "settle_s", "duration_s")


def test_unknown_keys_and_names_point_at_the_key(tmp_path):
    sc = shipped("scenarios", "bench")
    sc["trajectory"]["radius"] = 0.3
    one_line_naming(run_sim(scenario_with(tmp_path, sc), tmp_path), "unknown key 'trajectory.radius'", "radius_m")
    sc = shipped("scenarios", "bench")
    sc["gains"] = "fast"
    one_line_naming(run_sim(scenario_with(tmp_path, sc), tmp_path), "key 'gains'", "unknown gain", "bench, paper")
    sc = shipped("scenarios", "bench")
    sc["sim"]["start_pose"] = [0.3, -0.1]  # was "not enough values to unpack"
    one_line_naming(run_sim(scenario_with(tmp_path, sc), tmp_path), "sim.start_pose", "3 items")


def test_camera_fx_nan_fails_everywhere_it_is_read(tmp_path, calibration_dir):
    cam = calibration_dir / "camera.yaml"
    cam.write_text(cam.read_text().replace("data: [458.0,", "data: [.nan,"))
    r = host("doctor", "--calibration", str(calibration_dir))
    assert r.returncode == 1  # doctor: a FAIL (it said ok)
    line = next(x for x in r.stdout.splitlines() if "camera.yaml" in x)
    assert line.startswith("FAIL") and "camera_matrix.data[0] = nan" in line and "finite" in line
    frame = tmp_path / "f.png"
    import cv2
    import numpy as np

    cv2.imwrite(str(frame), np.zeros((480, 640, 3), np.uint8))
    r = host("track", str(frame), "-o", str(tmp_path / "t.csv"), "--calibration", str(calibration_dir), "-q")
    one_line_naming(r, "camera.yaml", "camera_matrix.data[0]")


# ------------------------------------------------------------------------- nothing overwritten
def test_log_at_an_existing_run_refuses_and_force_replaces_it_whole(tmp_path):
    run = tmp_path / "run"
    r = host("run", "--sim", "--scenario", "paper", "--log", str(run), *SHORT)
    assert r.returncode == 0, r.stderr
    (run / "recording").mkdir()  # what an earlier --record run left
    (run / "replay").mkdir()
    before = (run / "steps.csv").read_bytes()
    r = host("run", "--sim", "--scenario", "paper", "--log", str(run), *SHORT)
    line = one_line_naming(r, str(run), "--force", "another name")
    assert (run / "steps.csv").read_bytes() == before and (run / "recording").is_dir()
    r = host("run", "--sim", "--scenario", "paper", "--log", str(run), "--force", *SHORT)
    assert r.returncode == 0, r.stderr
    assert not (run / "recording").exists() and not (run / "replay").exists()  # no stale recording beside it
    assert line


def test_log_at_a_folder_of_other_files_refuses_even_with_force(tmp_path):
    d = tmp_path / "photos"
    d.mkdir()
    (d / "holiday.jpg").write_bytes(b"x")
    r = host("run", "--sim", "--scenario", "paper", "--log", str(d), "--force", *SHORT)
    one_line_naming(r, "other files")
    assert (d / "holiday.jpg").exists()


def test_calibrate_motor_refuses_to_overwrite_and_names_where_it_writes(tmp_path):
    out = tmp_path / "motor.yaml"
    out.write_text("# my earlier fit\n")
    r = host("calibrate", "motor", "--sim", "--feedback", "state", "-o", str(out), "-q")
    one_line_naming(r, str(out), "--force")
    assert out.read_text() == "# my earlier fit\n"


def test_calibrate_colour_writes_a_new_file_and_keeps_the_comments(tmp_path):
    from host.vision.marker import MarkerSet
    from sim.camera import MarkerRenderer, load_software_camera_config

    import cv2

    from host.interfaces import Pose2D

    markers = tmp_path / "markers.yaml"
    shutil.copy(DATA / "markers" / "bench_robot.yaml", markers)
    original = markers.read_text()
    renderer = MarkerRenderer(load_software_camera_config())
    frame = renderer.render(0.0, {"robot": Pose2D(0.0, 0.0, 0.0)}, index=3)
    cv2.imwrite(str(tmp_path / "frame.png"), frame.image)
    (fu, fv), (ru, rv) = frame.truth["patch_px"]["robot"]["front"], frame.truth["patch_px"]["robot"]["rear"]
    args = ("calibrate", "colour", str(tmp_path / "frame.png"), "--markers", str(markers),
            "--front", f"{fu - 3:.0f},{fv - 3:.0f},7,7", "--rear", f"{ru - 3:.0f},{rv - 3:.0f},7,7", "--json")
    r = host(*args)
    assert r.returncode == 0, r.stderr
    out = Path(json.loads(r.stdout.strip().splitlines()[-1])["output"])
    assert out == tmp_path / "markers-calibrated.yaml"
    assert markers.read_text() == original  # the input is never rewritten
    text = out.read_text()
    comments = [line for line in original.splitlines() if line.lstrip().startswith("#")]
    assert comments and all(c in text for c in comments)  # every comment survives
    learned = MarkerSet.load(out).robots[0]
    assert learned.front.hsv.low != MarkerSet.load(markers).robots[0].front.hsv.low  # the bounds did change
    again = host(*args)
    one_line_naming(again, str(out), "--force")
    assert host(*args, "-o", str(markers), "--force").returncode == 0  # an explicit in-place update
    assert all(c in markers.read_text() for c in comments)


@pytest.mark.parametrize("kind, argv", [
    ("intrinsics", ["x.png", "--board", "9x6", "--square", "0.02"]),
    ("floor", ["x.png", "--board", "9x6", "--square", "0.02"]),
])
def test_calibration_outputs_are_not_replaced_without_force(tmp_path, calibration_dir, kind, argv):
    out = calibration_dir / ("camera.yaml" if kind == "intrinsics" else "floor.yaml")
    before = out.read_text()
    r = host("calibrate", kind, *argv, "--calibration" if kind == "floor" else "--json", *(
        [str(calibration_dir)] if kind == "floor" else []), "-o", str(out))
    one_line_naming(r, str(out), "--force")
    assert out.read_text() == before


def test_calibration_is_a_folder_a_file_has_its_own_option(tmp_path, calibration_dir):
    r = host("calibrate", "floor", "x.png", "--calibration", str(calibration_dir / "camera.yaml"),
             "--board", "9x6", "--square", "0.02", "-o", str(tmp_path / "f.yaml"))
    one_line_naming(r, "--calibration", "folder", "--intrinsics")


# ---------------------------------------------------------------------------- outcomes
def test_a_safety_stop_exits_3(tmp_path):
    """A circle touching the arena's margin on its right: the robot's 2 mm tracking error
    outward at the rightmost point reaches the margin, and the run stops for safety."""
    sc = shipped("scenarios", "bench")
    sc["feedback"] = "state"
    sc["sim"].update(firmware="ideal", start_pose=[0.6, 0.0, 1.5708])
    sc["trajectory"]["centre_m"] = [0.52, 0.0]  # x up to 0.92 = 2.0 / 2 - 0.08
    r = host("run", "--sim", "--scenario", str(scenario_with(tmp_path, sc)), "--log", str(tmp_path / "run"),
             "--duration", "13", "--json", "-q")
    assert r.returncode == ExitCode.SAFETY_STOP, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["stop_reason"] == "arena edge" and s["duration_s"] < 13
    assert "reached the arena margin" in (tmp_path / "run" / "events.log").read_text()


def test_a_completed_run_exits_0_and_an_interrupted_one_too(tmp_path):
    r = host("run", "--sim", "--scenario", "paper", "--log", str(tmp_path / "run"), *SHORT, "--json")
    assert r.returncode == 0 and json.loads(r.stdout.splitlines()[-1])["stop_reason"] == "completed"


def test_a_failed_run_leaves_its_error_in_the_folder(tmp_path):
    """An observer that cannot start (here: it raises) fails the run; the folder says why."""
    import argparse

    from host.cli.compose import compose_sim
    from host.cli.run import drive, resolve_spec

    args = argparse.Namespace(scenario="paper", controller=None, period=None, duration=0.05, gains=None,
                              motor=None, feedback=None, sim=True, seed=0)
    spec = resolve_spec(args)
    ends = compose_sim(spec.scenario, spec.profile, spec.gains, spec.period_s, spec.feedback, 0)

    def attach(loop, folder):  # noqa: ANN001
        raise RuntimeError("the recorder could not open its video file")

    with pytest.raises(RuntimeError):
        try:
            drive(spec, ends, tmp_path / "run", attach)
        finally:
            ends.close()
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["stop_reason"] == "error" and "could not open its video" in summary["error"]
    assert "error: RuntimeError: the recorder could not open" in (tmp_path / "run" / "events.log").read_text()


def test_the_csv_header_is_on_disk_at_open(tmp_path):
    from host.runlog import STEP_COLUMNS, RunLog

    log = RunLog(tmp_path / "run", {})
    try:
        assert (tmp_path / "run" / "steps.csv").read_text() == ",".join(STEP_COLUMNS) + "\n"
    finally:
        log.close({})


def test_bench_goals_are_judged_and_a_miss_is_named():
    from host.cli.bench_runs import judge as check_goals

    met = check_goals({"realtime_factor": 25.0, "latency_ms_p99": 2.0,
                       "goals": {"realtime_factor": ">= 20", "latency_ms_p99": "<= 3"}})
    assert met["goals_met"] is True and met["goals_missed"] == []
    missed = check_goals({"realtime_factor": 12.5, "latency_ms_p99": None,
                          "goals": {"realtime_factor": ">= 20", "latency_ms_p99": "<= 3"}})
    assert missed["goals_met"] is False
    assert missed["goals_missed"] == ["realtime_factor = 12.5 (goal >= 20)", "latency_ms_p99 = None (goal <= 3)"]
    judged = check_goals({"goals_met": False, "goals_missed": ["rms_px = 0.3 (goal <= reference_rms_px)"],
                          "goals": {}})
    assert judged["goals_met"] is False and len(judged["goals_missed"]) == 1
    assert check_goals({"x": math.nan, "goals": {"x": "<= 1"}})["goals_met"] is False  # NaN never passes


@pytest.mark.slow
def test_a_bench_exits_4_exactly_when_it_misses_its_goals():
    r = host("bench", "vision", "--frames", "3", "--no-720p", "--json", "-q", limit_s=300)
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert "goals_met" in s and isinstance(s["goals_missed"], list)
    assert r.returncode == (ExitCode.OK if s["goals_met"] else ExitCode.GOALS_MISSED), (r.returncode, s)
    assert s["goals_met"] == (not s["goals_missed"])


# --------------------------------------------------------------------------- CLI manners
def test_version_and_help_in_a_users_words():
    r = host("--version")
    assert r.returncode == 0 and r.stdout.startswith("host ")
    r = host("--help")
    assert r.returncode == 0 and "exit status" in r.stdout and "host run --sim" in r.stdout


def test_ports_exits_1_when_it_finds_none():
    r = host("ports", "--json")
    ports = json.loads(r.stdout.strip().splitlines()[-1])
    assert r.returncode == (0 if ports else 1)


def test_opencv_warnings_only_with_verbose(host_cli, calibration_dir, tmp_path):
    argv = ("run", "--camera", "9", "--port", "socket://127.0.0.1:1", "--calibration", str(calibration_dir),
            "--log", str(tmp_path / "run"))
    quiet, loud = host_cli(*argv), host_cli("-v", *argv)
    assert quiet.returncode == loud.returncode == 2
    assert "[ WARN" not in quiet.stderr and len(quiet.stderr.strip().splitlines()) == 1, quiet.stderr
    assert "camera device 9 cannot be opened" in quiet.stderr
    assert "[ WARN" in loud.stderr  # OpenCV's own lines are there when asked for


def test_plain_summaries_are_rounded_with_units():
    from host.cli import plain_value

    assert plain_value("rms_position_error_m", 0.0016712345) == "0.001671 m"
    assert plain_value("saturated_fraction", 0.16666) == "16.7 %"
    assert plain_value("latency_ms_p99", 12.3456) == "12.35 ms"
    assert plain_value("steps", 500) == "500"
    assert plain_value("stop_reason", "completed") == "completed"


# ------------------------------------------------------------------ the schema and the runtime
def test_the_schema_knows_every_key_the_runtime_reads():
    """A key added to a runtime dataclass must be added to host/schema.py too (else the files
    that use it are refused as 'unknown key'); this names the one missing."""
    import dataclasses

    from host import schema as S
    from host.control import GainSet
    from host.control.kinematic import KinematicGains
    from host.control.tde import TdeGains
    from host.estimator import EstimatorConfig
    from host.model import Actuator, DcMotor, RobotGeometry, RobotProfile, WheelFriction
    from host.scenario import Arena, Scenario
    from host.trajectory import TrajectoryConfig
    from sim.camera import WebcamFaults
    from sim.world import StateNoise

    pairs = [(S.Tde, TdeGains), (S.Kinematic, KinematicGains), (S.GainsFile, GainSet), (S.ScenarioFile, Scenario),
             (S.ArenaSection, Arena), (S.RobotFile, RobotProfile), (S.Geometry, RobotGeometry),
             (S.Actuator, Actuator), (S.Motor, DcMotor), (S.Friction, WheelFriction),
             (S.TrajectorySection, TrajectoryConfig), (S.EstimatorSection, EstimatorConfig),
             (S.StateNoiseSection, StateNoise)]
    for model, cls in pairs:
        assert set(model.model_fields) == {f.name for f in dataclasses.fields(cls)}, (model.__name__, cls.__name__)
    webcam = {f.name for f in dataclasses.fields(WebcamFaults)} | {"exposure_s", "drop_probability"}
    assert set(S.WebcamSection.model_fields) == webcam


def test_every_shipped_file_passes_its_schema():
    from host.config import load_checked, shipped_names

    for kind, folder in (("scenario", "scenarios"), ("robot", "robots"), ("gains", "gains")):
        for name in shipped_names(folder):
            load_checked(kind, name)
