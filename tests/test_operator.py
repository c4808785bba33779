"""Operator commands (host/operator.py): the mailbox's rules on a fake clock, and the loop applying
them in the sim — STOP within one step, teleop through the same actuation and safety rules,
the dead-man, who drove in steps.csv and events.log. Ground truth comes from the plant."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pytest

from host.operator import DRIVER_BROWSER, DRIVER_TERMINAL, OperatorCommands, OperatorMode, Refused, TeleopLimits
from host.runlog import read_steps


class FakeTime:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_deadman_stops_a_teleop_that_is_not_renewed():
    now = FakeTime()
    ops = OperatorCommands(TeleopLimits(speed_m_s=0.2, turn_rad_s=1.0, deadman_s=0.25), now=now)
    assert ops.take().mode is OperatorMode.AUTO
    ops.teleop(0.5, -2.0, "browser")
    d = ops.take()
    assert d.mode is OperatorMode.TELEOP and d.driver == DRIVER_BROWSER
    assert d.v_m_s == pytest.approx(0.1) and d.w_rad_s == pytest.approx(-1.0)  # clamped to the limit
    assert d.events == ("teleop (browser): the operator drives",)
    now.t += 0.249
    assert ops.take().mode is OperatorMode.TELEOP and ops.take().events == ()
    ops.teleop(0.5, 0.0, "browser")  # the heartbeat renews it
    now.t += 0.249
    assert ops.take().mode is OperatorMode.TELEOP
    now.t += 0.002  # 251 ms after the last command
    d = ops.take()
    assert d.mode is OperatorMode.STOPPED and d.v_m_s == 0.0 and d.driver == 0
    assert "dead-man" in d.events[0] and ops.counts["deadman"] == 1
    ops.teleop(0.0, 1.0, "browser")  # a stop by the dead-man is not latched: the next press drives
    assert ops.take().mode is OperatorMode.TELEOP


def test_stop_latches_until_arm_and_release_does_not():
    now = FakeTime()
    ops = OperatorCommands(now=now)
    ops.teleop(1.0, 0.0, "terminal", hold_s=0.5)
    assert ops.take().driver == DRIVER_TERMINAL
    ops.release("browser")  # someone else's release does not stop the terminal's teleop
    assert ops.take().mode is OperatorMode.TELEOP
    ops.release("terminal")
    assert ops.take().mode is OperatorMode.STOPPED
    ops.teleop(1.0, 0.0, "terminal")
    ops.stop("browser")
    d = ops.take()
    assert d.mode is OperatorMode.STOPPED and d.events[-1] == "operator STOP (browser)"
    with pytest.raises(Refused):
        ops.teleop(1.0, 0.0, "terminal")
    assert ops.take().mode is OperatorMode.STOPPED
    assert not ops.consume_arm_consent()
    ops.arm("terminal")
    assert ops.take().mode is OperatorMode.AUTO
    assert ops.consume_arm_consent() and not ops.consume_arm_consent()  # once
    ops.arm("browser")
    now.t += 5.0
    assert not ops.consume_arm_consent()  # an old ARM does not answer a later re-arm question
    with pytest.raises(ValueError):
        ops.teleop(math.nan, 0.0, "browser")


def test_limits_stay_below_the_loops_speed_stop():
    assert TeleopLimits(speed_m_s=0.15).within(0.5).speed_m_s == 0.15
    assert TeleopLimits(speed_m_s=0.15).within(0.1).speed_m_s == pytest.approx(0.08)
    with pytest.raises(ValueError):
        TeleopLimits(speed_m_s=0.0)


def _run(tmp_path, duration_s: float, script, start_pose: str | None = None):
    """A state-feedback sim run (bench scenario, as fast as it goes) with ``script(step, ops, clock)``
    called after every step on the loop's thread; the mailbox runs on the sim's clock, so the
    dead-man is exact here. Returns (summary, steps, events.log)."""
    from host.cli.compose import compose_sim
    from host.cli.run import drive, resolve_spec

    scenario = "bench"
    if start_pose:
        src = Path(__file__).parents[1] / "host/data/scenarios/bench.yaml"
        scenario = str(tmp_path / "scenario.yaml")
        (tmp_path / "scenario.yaml").write_text(src.read_text().replace("start_pose: [0.3, -0.1, 1.5708]", start_pose))
    args = argparse.Namespace(scenario=scenario, controller=None, period=None, duration=duration_s, gains=None,
                              motor=None, sim=True, feedback="state", seed=0)
    spec = resolve_spec(args)
    ends = compose_sim(spec.scenario, spec.profile, spec.gains, spec.period_s, spec.feedback, 0, [],
                       spec.host_actuator, None)
    ops = OperatorCommands(TeleopLimits().within(spec.scenario.max_speed_m_s), now=ends.clock.now_s)
    steps = [0]

    def attach(loop, folder):
        def observe(row):
            steps[0] += 1
            script(steps[0], ops, ends.clock)
        loop.step_observers.append(observe)
        return []

    try:
        summary, folder = drive(spec, ends, tmp_path / "run", attach, operator=ops)
    finally:
        ends.close()
    return summary, read_steps(folder), (folder / "events.log").read_text()


def test_stop_applies_at_the_next_step_and_the_robot_comes_to_rest(tmp_path):
    def script(step, ops, clock):
        if step == 150:  # 5 s in (30 Hz): driving its path
            ops.stop("browser")

    summary, cols, events = _run(tmp_path, 8.0, script)
    duty = np.abs(cols["duty_r"]) + np.abs(cols["duty_l"])
    assert np.all(cols["moving"][100:150] == 1) and duty[149] > 0.01
    # rows 0..149 were logged when STOP came: row 150 is the next step, and from there on nothing drives
    assert np.all(duty[150:] == 0) and np.all(cols["moving"][150:] == 0) and np.all(cols["driver"] == 0)
    x, y = cols["x_true_m"], cols["y_true_m"]
    assert math.hypot(x[-1] - x[-30], y[-1] - y[-30]) < 1e-3, "the robot still moves 7 s after STOP"
    assert f"{cols['t_s'][150]:.3f} operator STOP (browser)" in events
    assert "motion held: operator stop (browser)" in events
    assert summary["operator"]["stop"] == 1


def test_teleop_drives_through_actuation_then_the_deadman_stops_it_and_arm_resumes(tmp_path):
    lim = TeleopLimits().within(0.5)

    def script(step, ops, clock):
        if step == 60:
            ops.stop("browser")
        if 90 <= step < 210:
            with pytest.raises(Refused):
                ops.teleop(3.0, 0.0, "browser")
        if step == 300:
            ops.arm("browser")

    summary, cols, events = _run(tmp_path, 12.0, script)
    # STOP latched: the presses between it and ARM are refused, so nobody drove
    assert not (cols["driver"] != 0).any() and summary["operator"]["refused"] == 120
    assert np.all(cols["moving"][61:300] == 0) and np.all(cols["moving"][301:] == 1)

    def script2(step, ops, clock):
        if 90 <= step < 210:  # 4 s of "forward, full stick" renewed every step (a held key)
            ops.teleop(3.0, 0.0, "browser")  # 3 → clamped to 1 × the limit
        if step == 300:
            ops.arm("browser")

    summary, cols, events = _run(tmp_path / "b", 12.0, script2)
    drove = np.flatnonzero(cols["driver"] == DRIVER_BROWSER)
    assert drove[0] == 90 and drove[-1] >= 209  # from the step after the first press
    assert np.all(cols["moving"][drove] == 0)  # the controller waited (and its reference with it)
    # moved by the operator: the true speed along the heading, in the second half of the press
    t, x, y, th = cols["t_s"], cols["x_true_m"], cols["y_true_m"], cols["theta_true_rad"]
    k = np.arange(150, 209)
    v = (np.cos(th[k]) * np.diff(x)[k] + np.sin(th[k]) * np.diff(y)[k]) / np.diff(t)[k]
    # the request goes through the motor model open loop, as a kinematic controller's does:
    # friction makes the robot slower than asked (0.067 of 0.15 m/s measured), never faster
    assert 0.3 * lim.speed_m_s < np.median(v) and v.max() <= lim.speed_m_s, (np.median(v), v.max())
    # released (no more commands): the dead-man stops it 0.25 s of the mailbox's clock later
    last = drove[-1]
    assert t[last] - t[209] <= 0.25 + 1e-9 and t[last + 1] - t[209] > 0.25 - 1 / 30
    assert np.all(cols["duty_r"][last + 1:300] == 0)
    assert "dead-man" in events and "teleop (browser): the operator drives" in events
    # ARM hands back to the controller with a fresh one
    assert np.all(cols["moving"][301:] == 1)
    assert "operator ARM (browser)" in events and "motion resumed" in events


def test_teleop_into_the_arena_margin_ends_the_run_like_the_controller(tmp_path):
    def script(step, ops, clock):
        ops.teleop(1.0, 0.0, "terminal", hold_s=0.5)

    summary, cols, events = _run(tmp_path, 30.0, script, start_pose="start_pose: [0.5, 0.0, 0.0]")
    assert summary["stop_reason"] == "arena edge"
    assert "reached the arena margin" in events
    assert np.all(cols["driver"][1:] == DRIVER_TERMINAL)
    assert cols["t_s"][-1] < 29.0
