"""The compiled helpers (sim/native, host/native) against their pure-Python references, on the
same commit: the plant's RK4 step, the firmware model (the board's C state machine behind the
simulated wire) and the run log's CSV formatter. ``make setup`` builds them; a missing build
fails here rather than silently testing Python against itself."""

from __future__ import annotations

import array
import math
import random
from pathlib import Path

import numpy as np
import pytest

from host.model import load_profile
from sim.plant import PaperDisturbance, Plant, no_disturbance


def test_the_compiled_helpers_are_built():
    from host import native as host_native
    from sim import native as sim_native

    assert sim_native.load() is not None, "sim/native is not built: run 'make setup'"
    assert host_native.load() is not None, "host/native is not built: run 'make setup'"


@pytest.mark.parametrize("profile, disturbance, step_s", [("paper", PaperDisturbance(), 1e-3),
                                                          ("bench", no_disturbance, 0.01)])
def test_compiled_plant_step_equals_the_python_step(profile, disturbance, step_s):
    """Torque drive with the paper's disturbance, and the DC motor (8-bit PWM rounding, dead band,
    back-EMF) with friction: random duties (beyond ±1, to exercise the clamp), random advance
    lengths (several sub-steps and partial ones, and a few longer than one plant_advance call
    reports)."""
    prof = load_profile(profile)
    fast = Plant(prof, np.array([1.0, 0.0, 0.3]), np.array([0.2, -0.5]), disturbance, step_s, native=True)
    ref = Plant(prof, np.array([1.0, 0.0, 0.3]), np.array([0.2, -0.5]), disturbance, step_s, native=False)
    assert fast.native and not ref.native
    rng = random.Random(3)
    t = 0.0
    for i in range(1500):
        duty = (rng.uniform(-1.3, 1.3), rng.uniform(-1.3, 1.3))
        t += rng.choice((step_s, step_s / 3, 2.5 * step_s)) if i % 300 else 70.5 * step_s
        fast.advance(t, duty)
        ref.advance(t, duty)
        assert fast.state() == pytest.approx(ref.state(), abs=1e-12, rel=0)
        assert tuple(fast.last_torque_nm) == pytest.approx(tuple(ref.last_torque_nm), abs=1e-12, rel=0)
    assert fast.t_s == ref.t_s
    assert fast.pose_at(t - 0.5 * step_s) == ref.pose_at(t - 0.5 * step_s)
    assert abs(ref.state()[3]) > 0.05  # it moved: the comparison is not of two resting robots


def test_a_disturbance_the_compiled_step_does_not_know_runs_in_python():
    plant = Plant(load_profile("paper"), np.zeros(3), disturbance=lambda t, q: (1.0, 0.0, 0.0))
    assert not plant.native
    plant.advance(0.1, (0.0, 0.0))
    assert plant.state()[3] < 0  # pushed backwards along x (θ = 0) by the 1 N force


SPECIAL = [0.0, -0.0, 1.0, -1.0, math.nan, -math.nan, math.inf, -math.inf, 1e-300, 5e-324, 1.7976931348623157e308,
           123456789.0, 1234567890.5, 0.1, 2.5e-5, 99999999.95, 0.000123456789012]


def test_compiled_row_formatter_writes_what_python_writes():
    from host.runlog import STEP_COLUMNS, RowFormatter

    formatter = RowFormatter(len(STEP_COLUMNS))
    assert formatter._mod is not None
    rng = random.Random(5)
    values = SPECIAL + [rng.uniform(-1e3, 1e3) for _ in range(500)] + \
        [math.ldexp(rng.random(), rng.randint(-1070, 1020)) * rng.choice((1, -1)) for _ in range(2000)] + \
        [rng.gauss(0, 1) * 10.0 ** rng.randint(-20, 30) for _ in range(2000)] + \
        [float(rng.randint(-10**10, 10**10)) for _ in range(500)] + [k * 0.001 for k in range(2000)]
    # near-ties of the 9-digit rounding: 10 significant digits ending in 5 (the fast path hands
    # these to snprintf; a wrong tie rule shows here)
    values += [float(f"{rng.randint(10**8, 10**9 - 1) * 10 + 5}e{rng.randint(-25, 25)}") for _ in range(3000)]
    while len(values) % len(STEP_COLUMNS):
        values.append(rng.gauss(0, 1))
    batch = array.array("d", values)
    compiled = formatter.format(batch)
    formatter._mod = None
    assert compiled == formatter.format(batch)
    assert compiled.count(b"\n") == len(values) // len(STEP_COLUMNS)


def test_compiled_painting_paints_the_same_pixels_as_numpy():
    """The software camera's plate and discs (sim/native/paint.c) against the numpy painting:
    the float32 ROI bit for bit, at random poses, with and without motion smear, the robot
    partly out of the frame too (clipped ROIs and disc boxes)."""
    from host.interfaces import Pose2D
    from sim.camera import MarkerRenderer, load_software_camera_config

    cfg = load_software_camera_config()
    renderer = MarkerRenderer(cfg, seed=4)
    painter = renderer._painter
    assert painter is not None
    robot = cfg.markers.robots[0]
    rng = random.Random(7)
    painted = 0
    for k in range(120):
        x, y, th = rng.uniform(-0.9, 0.9), rng.uniform(-0.6, 0.6), rng.uniform(-4.0, 4.0)
        vx, vy, w = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-6, 6)) if k % 2 else (0.0, 0.0, 0.0)
        poses = [Pose2D(x + vx * t, y + vy * t, th + w * t) for t in (-0.005, 0.0, 0.005)]
        roi = renderer._roi(robot, poses)
        if roi is None:
            continue
        u0, v0, u1, v1 = roi
        out = []
        for p in (painter, None):
            renderer._painter = p
            patch = renderer._clean_bg[v0:v1, u0:u1].copy()
            renderer._paint_robot(patch, roi, robot, poses)
            out.append(patch)
        renderer._painter = painter
        assert out[0].tobytes() == out[1].tobytes(), f"pose {k}: {np.count_nonzero(out[0] != out[1])} values differ"
        painted += not np.array_equal(out[0], renderer._clean_bg[v0:v1, u0:u1])
    assert painted > 60  # the robot was really drawn, not two copies of the background


def _random_session(seed: int):
    """Host-side bytes and clock steps of a session: good frames of every type, bad lengths and
    ranges, corrupted CRCs, stray zeros, long silences (failsafe), battery changes, resets."""
    import struct

    from host.link import protocol as P

    rng = random.Random(seed)
    seq = 0

    def payload() -> bytes:
        nonlocal seq
        seq = (seq + 1) & 0xFFFF
        kind = rng.choice(["pwm"] * 6 + ["arm", "stop", "config", "telemetry", "ping", "hello", "badlen", "badtype"])
        if kind == "pwm":
            return struct.pack("<BHhh", P.MsgType.SET_PWM, seq, rng.randint(-300, 300), rng.randint(-300, 300))
        if kind == "config":
            cfg = P.Config(rng.choice([15, 50, 250]), rng.randint(0, 255), rng.choice([0, 0, 300, 5000]),
                           rng.choice([0, 10, 20, 50]), rng.choice([0, 0, 6000, 8000]))
            return struct.pack("<BH", P.MsgType.CONFIG, seq) + cfg.pack()
        if kind == "ping":
            return struct.pack("<BHI", P.MsgType.PING, seq, rng.getrandbits(32))
        if kind == "badlen":
            return struct.pack("<BHh", P.MsgType.SET_PWM, seq, 5)
        if kind == "badtype":
            return struct.pack("<BH", 0x55, seq)
        code = {"arm": P.MsgType.ARM, "stop": P.MsgType.STOP, "telemetry": P.MsgType.GET_TELEMETRY,
                "hello": P.MsgType.HELLO}[kind]
        return struct.pack("<BH", code, seq)

    for _ in range(700):
        action = rng.random()
        if action < 0.7:
            wire = bytearray(P.frame(payload()))
            if rng.random() < 0.05:
                wire[rng.randrange(len(wire) - 1)] ^= 1 << rng.randrange(8)  # a flipped bit
            if rng.random() < 0.05:
                wire = b"\x00" + wire  # a resynchronising zero
            yield "write", bytes(wire)
        elif action < 0.75:
            yield "battery", rng.choice([5.5, 7.4, 8.0])
        elif action < 0.76:
            yield "reset", rng.choice([0x01, 0x08])
        yield "advance", rng.choice([0.0005, 0.001, 0.003, 0.01, 0.02, 0.3 if rng.random() < 0.05 else 0.002])
        if rng.random() < 0.8:
            yield "read", rng.choice([1, 7, 64, 4096])


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_compiled_firmware_model_speaks_the_same_bytes_as_the_python_port(seed):
    """The board's C core behind the compiled wire against the Python port on the same session:
    identical bytes to the host at identical times, identical motor duty and state throughout."""
    from host.clock import VirtualClock
    from sim.firmware_model import FirmwareModel

    models = {}
    for native in (True, False):
        clock = VirtualClock(max_step_s=1e-3)
        models[native] = (clock, FirmwareModel(clock, native=native))
    assert models[True][1].native and not models[False][1].native
    received = {True: bytearray(), False: bytearray()}
    duties = set()
    for op, arg in _random_session(seed):
        seen = {}
        for native, (clock, fw) in models.items():
            if op == "write":
                fw.transport.write(arg)
            elif op == "battery":
                fw.set_battery_v(arg)
            elif op == "reset":
                fw.reset(arg)
            elif op == "advance":
                clock.sleep_until(clock.now_s() + arg)
            else:
                received[native] += fw.transport.read(arg)
            seen[native] = (fw.motor_duty(), fw.state, bytes(received[native]))
        assert seen[True] == seen[False], f"after {op} {arg!r}"
        duties.add(seen[True][0])
    assert models[True][1].lost_bytes == 0
    assert len(received[True]) > 2000 and len(duties) > 20  # the session drove the motors and talked


def _loop_rows(tmp_path, argv, native: bool, monkeypatch) -> tuple[np.ndarray, dict]:
    """Every step's row (full doubles, as the observers see them) of ``host run --sim ARGV``,
    composed as the CLI composes it, on the compiled or on the pure-Python paths."""
    from host.cli import parse_args
    from host.cli.compose import compose_sim
    from host.cli.run import drive, resolve_spec
    from host.runlog import STEP_COLUMNS

    for env in ("SIM_NATIVE", "HOST_NATIVE"):
        monkeypatch.setenv(env, "1" if native else "0")
    args = parse_args(["run", "--sim", *argv])
    spec = resolve_spec(args)
    ends = compose_sim(spec.scenario, spec.profile, spec.gains, spec.period_s, spec.feedback, args.seed,
                       args.fault, spec.host_actuator, args.firmware)
    assert ends.world.plant.native is native
    rows: list[list[float]] = []

    def attach(loop, folder):  # noqa: ANN001
        loop.step_observers.append(lambda row: rows.append(list(row)))
        return []

    try:
        summary, _ = drive(spec, ends, tmp_path / ("compiled" if native else "python"), attach)
    finally:
        ends.close()
    table = np.array(rows)
    table[:, STEP_COLUMNS.index("host_ms")] = 0.0  # the one wall-clock column
    return table, summary


GOLDEN = Path(__file__).parent / "data" / "golden" / "paper_2s_every_10th_step.csv"


@pytest.mark.parametrize("native", [True, False], ids=["compiled", "python"])
def test_the_paper_run_gives_the_results_it_gave_before_the_speed_work(tmp_path, monkeypatch, native):
    """Speed work must not change a result: the paper scenario's truth, s, K̂ and torques, every
    10th step of 2 s, against values logged at main@4bbc038 (the same to the last bit then), within
    1e-12, on the compiled and on the pure-Python paths."""
    from host.runlog import STEP_COLUMNS

    lines = [line for line in GOLDEN.read_text().splitlines() if not line.startswith("#")]
    columns = lines[0].split(",")
    golden = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    table, _ = _loop_rows(tmp_path, ["--scenario", "paper", "--duration", "2"], native, monkeypatch)
    got = table[::10][:, [STEP_COLUMNS.index(c) for c in columns]]
    assert got.shape == golden.shape
    worst = np.abs(got - golden).max(axis=0)
    assert np.all(worst <= 1e-12), dict(zip(columns, worst))


@pytest.mark.parametrize("argv", [
    ["--scenario", "paper", "--duration", "1.5"],
    ["--scenario", "paper", "--duration", "1.0", "--firmware", "model"],
    pytest.param(["--scenario", "bench", "--duration", "4"], id="bench-vision-firmware-model"),
], ids=["paper", "paper-firmware-model", "bench-vision-firmware-model"])
def test_compiled_run_equals_the_pure_python_run(tmp_path, monkeypatch, argv):
    """The whole loop on the compiled paths (plant step, C firmware core, CSV formatter) against
    the pure-Python reference on this commit: every logged value of every step within 1e-12,
    and the same CSV."""
    from host.runlog import read_steps

    fast, s_fast = _loop_rows(tmp_path, argv, True, monkeypatch)
    ref, s_ref = _loop_rows(tmp_path, argv, False, monkeypatch)
    assert fast.shape == ref.shape and len(fast) > 100
    assert np.isfinite(fast[:, 1:4]).any() and np.nanmax(np.abs(fast[:, 22:24])) > 0  # it drove
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-12, equal_nan=True)
    assert s_fast["rms_position_error_m"] == pytest.approx(s_ref["rms_position_error_m"], abs=1e-12, rel=0)
    csv_fast, csv_ref = read_steps(tmp_path / "compiled"), read_steps(tmp_path / "python")
    for key in csv_fast:
        if key != "host_ms":
            np.testing.assert_array_equal(csv_fast[key], csv_ref[key], err_msg=key)


def test_the_streamed_summary_equals_the_summary_of_the_logged_rows(tmp_path, monkeypatch):
    """The loop keeps no rows: its summary (metrics fed step by step) equals host.metrics.summarise
    of every row it logged (full doubles), so nothing was lost by not keeping them."""
    from host.metrics import summarise
    from host.runlog import STEP_COLUMNS

    for argv in (["--scenario", "paper", "--duration", "6"], ["--scenario", "bench", "--duration", "12"]):
        rows, summary = _loop_rows(tmp_path / argv[1], argv, True, monkeypatch)
        cols = {name: rows[:, i] for i, name in enumerate(STEP_COLUMNS)}
        offline = summarise(cols, summary["settle_s"], summary["settling_band_m"])
        assert summary["steps"] == len(rows) > 300
        for key, value in offline.items():
            assert summary[key] == (pytest.approx(value, rel=1e-12, abs=1e-15, nan_ok=True)
                                    if isinstance(value, float) else value), key
        assert "estimator_rms_m" in summary or argv[1] == "paper"
