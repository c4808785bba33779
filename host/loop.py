"""The control loop: estimator → controller → actuation → link, once per period.

The same loop runs on the bench (wall clock, camera, serial link) and in the sim
(virtual clock, software camera or true state, simulated firmware). It owns the
run-time safety rules: nothing moves until armed; stop when the pose is unknown for
longer than ``tracking_loss_timeout_s``; stop before leaving the arena; stop on exit.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from host.actuation import Actuation
from host.control.base import ControlInput, Controller
from host.estimator import StateEstimate
from host.interfaces import Clock, FirmwareState, Link, Pose2D, WheelDuty
from host.metrics import summarise
from host.model import RobotGeometry, wheel_speeds
from host.runlog import STEP_COLUMNS, RunLog
from host.scenario import Arena
from host.trajectory import Trajectory

log = logging.getLogger(__name__)
_NAN2 = (math.nan, math.nan)


class Estimator(Protocol):
    def estimate(self, t_s: float) -> StateEstimate: ...


@dataclass(frozen=True)
class LoopConfig:
    period_s: float
    duration_s: float
    settle_s: float
    arena: Arena | None = None
    tracking_loss_timeout_s: float = 0.3  # pose unknown this long → stop the motors


class ControlLoop:
    def __init__(self, config: LoopConfig, clock: Clock, estimator: Estimator, controller: Controller,
                 actuation: Actuation, link: Link, trajectory: Trajectory, geometry: RobotGeometry,
                 run_log: RunLog, truth_fn: Callable[[float], Pose2D] | None = None) -> None:
        self.config = config
        self.clock = clock
        self.estimator = estimator
        self.controller = controller
        self.actuation = actuation
        self.link = link
        self.trajectory = trajectory
        self.geometry = geometry
        self.run_log = run_log
        self.truth_fn = truth_fn
        self.rows: list[list[float]] = []
        self.stop_reason = "completed"

    def run(self) -> dict:
        cfg = self.config
        t0 = self.clock.now_s()
        wall0 = time.perf_counter()
        n_steps = int(round(cfg.duration_s / cfg.period_s))
        last_valid_s = t0
        try:
            for k in range(n_steps):
                t_tick = t0 + k * cfg.period_s
                self.clock.sleep_until(t_tick)
                t = self.clock.now_s() - t0
                if not self._step(t, last_valid_s - t0):
                    break
                if self._last_valid:
                    last_valid_s = t + t0
        except KeyboardInterrupt:
            self.stop_reason = "interrupted"
            self.run_log.event(self.clock.now_s() - t0, "interrupted: motors stopped")
        finally:
            self.link.stop()
        wall = time.perf_counter() - wall0
        cols = {name: np.array([r[i] for r in self.rows], dtype=float) for i, name in enumerate(STEP_COLUMNS)}
        summary = summarise(cols, cfg.settle_s)
        summary["duration_s"] = float(cols["t_s"][-1] + cfg.period_s) if len(self.rows) else 0.0
        summary["realtime_factor"] = float(summary["duration_s"] / wall) if wall > 0 else float("inf")
        summary["stop_reason"] = self.stop_reason
        return summary

    _last_valid = True

    def _step(self, t: float, last_valid_t: float) -> bool:
        """One control instant; False ends the run."""
        cfg = self.config
        est = self.estimator.estimate(t)
        ref = self.trajectory.sample(t)
        self._last_valid = est.valid
        duty = WheelDuty.zero()
        torque = np.zeros(2)
        requested = _NAN2
        s, k_hat = [math.nan] * 3, [math.nan] * 3
        saturated = False
        tracking = est.valid
        if est.valid:
            if cfg.arena is not None and self._outside_arena(est.q):
                self.stop_reason = "arena edge"
                self.run_log.event(t, f"robot at ({est.q[0]:.3f}, {est.q[1]:.3f}) m reached the arena margin: stopped")
                return False
            out = self.controller.step(ControlInput(t, est.q, est.nu, est.q_dot, est.q_ddot_prev, ref))
            act = self.actuation.command(out, wheel_speeds(est.nu, self.geometry))
            self.controller.applied(act.torque_nm, act.saturated)
            duty, torque, saturated = act.duty, act.torque_nm, act.saturated
            if out.torque_nm is not None:
                requested = out.torque_nm
            s[: len(out.sliding_variable)] = out.sliding_variable.tolist()
            k_hat[: len(out.switching_gain)] = out.switching_gain.tolist()
        elif t - last_valid_t > cfg.tracking_loss_timeout_s:
            tracking = False  # duty stays zero: the robot stops until the marker is back
        self.link.send_duty(duty)
        telemetry = self.link.latest_telemetry()
        if telemetry is not None:
            self.actuation.set_supply_voltage(telemetry.battery_v)
        armed = telemetry is None or telemetry.state == FirmwareState.ARMED
        truth = self.truth_fn(t) if self.truth_fn is not None else None
        e = [ref.position_m[0] - est.q[0], ref.position_m[1] - est.q[1],
             math.remainder(ref.heading_rad - est.q[2], 2 * math.pi)]
        row = [t, *est.q, *est.q,
               *((truth.x_m, truth.y_m, truth.theta_rad) if truth else (np.nan,) * 3),
               *ref.position_m, ref.heading_rad, *e, *s, *k_hat, *torque, *requested,
               duty.right, duty.left, float(saturated), float(tracking), float(armed), np.nan]
        row = [float(v) for v in row]  # numpy scalars are slow to format
        self.rows.append(row)
        self.run_log.step(row)
        return True

    def _outside_arena(self, q: np.ndarray) -> bool:
        a = self.config.arena
        assert a is not None
        return bool(abs(q[0]) > a.width_m / 2 - a.margin_m or abs(q[1]) > a.height_m / 2 - a.margin_m)
