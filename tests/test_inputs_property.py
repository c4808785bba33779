"""Property test (Hypothesis): a mutated shipped file, or any value of a numeric option, ends
in exit 0 with a short valid run (or 3: a safety stop), or exit 2 with one stderr line that
names the key — never a traceback (exit 1), never a hang, never a run past its bound.

The mutations: drop a key, change its type, NaN, ±inf, 0, negative, huge, a list one item too
long or too short, broken YAML. The files: scenario, robot, gains (bench and paper), a motor
fit, the camera, floor and marker files (through ``host track``) and a recording's
description (through ``host replay``). Runs last 0.02-0.1 simulated seconds, in this process.

Examples per test: ``HYPOTHESIS_PROFILE=deep`` runs ten times more, unseeded.
"""

from __future__ import annotations

import copy
import json
import math
import os
import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from inputs_helpers import DATA, host, shipped, write  # noqa: E402

settings.register_profile("ci", derandomize=True, deadline=None, database=None,
                          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
settings.register_profile("deep", deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                        HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
SCALE = 10 if os.environ.get("HYPOTHESIS_PROFILE") == "deep" else 1


# ----------------------------------------------------------------------------- mutations
def leaf_paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path (mapping keys and list indices), inner nodes included."""
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += leaf_paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += leaf_paths(v, prefix + (i,))
    return out


def get(node: Any, path: tuple) -> Any:
    for p in path:
        node = node[p]
    return node


MUTATIONS = ("drop", "text", "bool", "null", "list", "mapping", "nan", "inf", "-inf", "zero", "negative",
             "huge", "huge_int", "longer", "shorter", "tiny")


def mutate(data: dict, path: tuple, how: str) -> dict | None:
    """``data`` with the node at ``path`` mutated ``how``; None when it does not apply."""
    data = copy.deepcopy(data)
    parent, key = get(data, path[:-1]), path[-1]
    value = parent[key]
    if how == "drop":
        if not isinstance(parent, dict):
            return None
        del parent[key]
        return data
    if how in ("longer", "shorter"):
        if not isinstance(value, list) or not value:
            return None
        parent[key] = value + [value[-1]] if how == "longer" else value[:-1]
        return data
    if how == "negative":
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value == 0:
            return None
        parent[key] = -value
        return data
    parent[key] = {"text": "abc", "bool": True, "null": None, "list": [1, 2], "mapping": {"a": 1},
                   "nan": math.nan, "inf": math.inf, "-inf": -math.inf, "zero": 0, "huge": 1e300,
                   "huge_int": 10**12, "tiny": 1e-300}[how]
    return data


def broken_yaml(text: str, line_no: int, kind: int) -> str:
    lines = text.splitlines()
    i = line_no % len(lines)
    lines[i] = [lines[i] + " [unclosed", "\t" + lines[i], lines[i] + ": : :", "{" + lines[i]][kind % 4]
    return "\n".join(lines) + "\n"


def key_named(line: str, path: tuple) -> bool:
    names = [str(p) for p in path if isinstance(p, str)]
    return bool(names) and names[-1] in line


def assert_outcome(r, path: tuple | None, file: Path, bound_s: float, run_dir: Path | None) -> None:
    """The contract: 0/3 with a run that kept its bound, or 2 with one line naming the key."""
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode in (0, 2, 3), (r.returncode, r.stderr)  # 1 would be a bug
    if r.returncode == 2:
        errors = [line for line in r.err_lines if ": error: " in line]
        assert len(r.err_lines) == 1 and len(errors) == 1, r.stderr
        line = errors[0]
        if path is None:  # broken YAML: the file is named
            assert str(file) in line, line
        else:
            assert key_named(line, path) or (len(path) > 1 and key_named(line, path[:-1])), (path, line)
        return
    if run_dir is not None:  # a run: it kept its bound and said how it ended
        summary = json.loads((run_dir / "summary.json").read_text())
        assert summary["duration_s"] <= bound_s + summary["period_s"] + 1e-9, summary["duration_s"]
        assert summary["stop_reason"] in ("completed", "arena edge"), summary["stop_reason"]
        assert (r.returncode == 3) == (summary["stop_reason"] == "arena edge")


# -------------------------------------------------------------------- run files (sim runs)
BASES = {"bench": "0.1", "paper": "0.02"}  # --duration per base scenario: 3 and 20 control steps


def _run_files(kind: str, base: str) -> dict:
    if kind == "scenario":
        return shipped("scenarios", base)
    if kind == "robot":
        return shipped("robots", base)
    if kind == "gains":
        return shipped("gains", base)
    motor = shipped("robots", "bench")["actuator"]["motor"]
    return {"format_version": 1, "kind": "motor_fit", "robot": "bench", "motor": motor}


RUN_CASES = [(k, b) for k in ("scenario", "robot", "gains") for b in BASES] + [("motor", "bench")]


def _sim_argv(kind: str, base: str, mutated_path: Path, tmp: Path) -> list[str]:
    sc = shipped("scenarios", base)
    if kind == "robot":
        sc["robot"] = str(mutated_path)
    elif kind == "gains":
        sc["gains"] = str(mutated_path)
    scenario = mutated_path if kind == "scenario" else write(tmp / "scenario.yaml", sc)
    argv = ["run", "--sim", "--scenario", str(scenario), "--feedback", "state", "--duration", BASES[base],
            "--log", str(tmp / "run"), "-q"]
    if kind == "motor":
        argv += ["--motor", str(mutated_path)]
    return argv


@st.composite
def run_file_mutation(draw):
    kind, base = draw(st.sampled_from(RUN_CASES))
    data = _run_files(kind, base)
    if draw(st.integers(0, 9)) == 0:
        text = yaml.safe_dump(data, sort_keys=False)
        return kind, base, None, broken_yaml(text, draw(st.integers(0, 200)), draw(st.integers(0, 3)))
    paths = leaf_paths(data)
    while True:
        path = draw(st.sampled_from(paths))
        mutated = mutate(data, path, draw(st.sampled_from(MUTATIONS)))
        if mutated is not None:
            return kind, base, path, yaml.safe_dump(mutated, sort_keys=False, allow_unicode=True)


@given(case=run_file_mutation())
@settings(max_examples=300 * SCALE)
def test_mutated_run_files_end_in_a_short_run_or_one_line(tmp_path_factory, case):
    kind, base, path, text = case
    tmp = tmp_path_factory.mktemp("m")
    mutated_path = tmp / f"{kind}.yaml"
    mutated_path.write_text(text)
    r = host(*_sim_argv(kind, base, mutated_path, tmp), limit_s=60)
    event(f"exit {r.returncode}")
    assert_outcome(r, path, mutated_path, float(BASES[base]), tmp / "run" if r.returncode != 2 else None)


# -------------------------------------------------------------------------- numeric options
OPTION_VALUES = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "0", "-1", "1e300", "-0", "1e-300", "abc", "", "1,5", "0x10"]),
    st.floats(min_value=-1e3, max_value=0.05, allow_nan=False).map(repr),  # small: a run stays short
    st.integers(-10, 10**12).map(str),
)
OPTIONS = ("--duration", "--period", "--speed", "--seed")


@given(option=st.sampled_from(OPTIONS), value=OPTION_VALUES)
@settings(max_examples=100 * SCALE)
def test_numeric_options_end_in_a_short_run_or_one_line(tmp_path_factory, option, value):
    tmp = tmp_path_factory.mktemp("o")
    if option == "--duration":
        try:  # a long valid duration is a long run, as asked: keep the examples short
            if 0.2 < float(value) < math.inf:
                return
        except ValueError:
            pass
    duration = [] if option == "--duration" else ["--duration", "0.02"]
    r = host("run", "--sim", "--scenario", "paper", "--feedback", "state", *duration, f"{option}={value}",
             "--log", str(tmp / "run"), "-q", limit_s=60)
    event(f"exit {r.returncode}")
    assert "Traceback" not in r.stderr and r.returncode in (0, 2), (r.returncode, r.stderr)
    if r.returncode == 2:
        assert len(r.err_lines) == 1 and option in r.err_lines[0], r.stderr
    else:
        s = json.loads((tmp / "run" / "summary.json").read_text())
        asked = float(value) if option == "--duration" else 0.02
        assert s["stop_reason"] == "completed" and s["duration_s"] <= asked + s["period_s"] + 1e-9


# ------------------------------------------------------------- calibration files (host track)
@pytest.fixture(scope="module")
def frame_png(tmp_path_factory) -> Path:
    import cv2

    from host.interfaces import Pose2D
    from sim.camera import MarkerRenderer, load_software_camera_config

    path = tmp_path_factory.mktemp("frame") / "frame.png"
    frame = MarkerRenderer(load_software_camera_config()).render(0.0, {"robot": Pose2D(0.1, 0.0, 0.3)}, index=1)
    cv2.imwrite(str(path), frame.image)
    return path


CAL_FILES = {"camera.yaml": DATA / "camera" / "bench_640x480.yaml", "floor.yaml": DATA / "camera" / "bench_floor.yaml",
             "markers.yaml": DATA / "markers" / "bench_robot.yaml"}


@st.composite
def calibration_mutation(draw):
    name = draw(st.sampled_from(sorted(CAL_FILES)))
    data = yaml.safe_load(CAL_FILES[name].read_text())
    if draw(st.integers(0, 9)) == 0:
        return name, None, broken_yaml(CAL_FILES[name].read_text(), draw(st.integers(0, 200)), draw(st.integers(0, 3)))
    paths = leaf_paths(data)
    while True:
        path = draw(st.sampled_from(paths))
        mutated = mutate(data, path, draw(st.sampled_from(MUTATIONS)))
        if mutated is not None:
            return name, path, yaml.safe_dump(mutated, sort_keys=False)


@given(case=calibration_mutation())
@settings(max_examples=150 * SCALE)
def test_mutated_calibration_files_end_in_a_track_or_one_line(tmp_path_factory, frame_png, case):
    name, path, text = case
    d = tmp_path_factory.mktemp("cal")
    for n, src in CAL_FILES.items():
        shutil.copy(src, d / n)
    (d / name).write_text(text)
    r = host("track", str(frame_png), "-o", str(d / "track.csv"), "--calibration", str(d), "-q", limit_s=60)
    event(f"exit {r.returncode}")
    assert_outcome(r, path, d / name, 0.0, None)
    if r.returncode == 0:
        assert (d / "track.csv").read_text().count("\n") == 2  # the header and the one frame


# ------------------------------------------------------------ a recording (host replay)
@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("rec") / "run"
    r = host("run", "--sim", "--duration", "0.2", "--record", "--log", str(run), "-q")
    assert r.returncode == 0, r.stderr
    return run


@given(data=st.data())
@settings(max_examples=40 * SCALE)
def test_mutated_recording_description_ends_in_a_replay_or_one_line(tmp_path_factory, recorded, data):
    run = tmp_path_factory.mktemp("r") / "run"
    shutil.copytree(recorded, run)
    meta_path = run / "recording" / "recording.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    path = data.draw(st.sampled_from(leaf_paths(meta)))
    mutated = mutate(meta, path, data.draw(st.sampled_from(MUTATIONS)))
    if mutated is None:
        return
    meta_path.write_text(yaml.safe_dump(mutated, sort_keys=False))
    r = host("replay", str(run), "-o", str(run.parent / "replay"), "-q", limit_s=60)
    event(f"exit {r.returncode}")
    assert "Traceback" not in r.stderr and r.returncode in (0, 2), (r.returncode, r.stderr)
    errors = [line for line in r.err_lines if ": error: " in line]
    if errors:
        assert len(errors) == 1 and len(r.err_lines) == 1 and key_named(errors[0], path) or \
            "recording.yaml" in errors[0] or "video" in errors[0], (path, r.stderr)
