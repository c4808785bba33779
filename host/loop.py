"""The control loop: estimator → controller → actuation → link, once per tick.

The same loop runs on the bench (wall clock, paced by camera frames, serial link) and
in the sim (virtual clock, fixed rate, simulated firmware). It owns the run-time safety
rules (docs/bench.md):

* nothing moves until armed (the CLI asks, or ``--yes``);
* pose unknown for longer than the estimator's ``max_age_s`` → zero duty; motion resumes
  only after ``resume_after_frames`` good measurements in a row, with a fresh controller;
* link lost (the port failed, or no telemetry for ``telemetry_timeout_s``) → zero duty and
  "link lost" in the log at the step that sees it; the link reconnects in the background (the
  loop keeps its period) and the run ends with ``link_lost`` after ``link_lost_grace_s``;
* firmware not ARMED (failsafe after a link loss, a reset) → zero duty, report, wait for
  the link to be re-armed (``rearm``: the CLI's prompt or ``--yes``);
* estimated speed above ``max_speed_m_s`` → zero duty; still above it ``runaway_after_s`` later
  (the motors do not obey zero duty, or the pose is not the robot's) → stop, the run ends
  with ``runaway``;
* the robot at the arena margin → stop and end the run;
* an operator's STOP → zero duty until ARM; teleop drives only where the controller could
  (the holds above and the arena margin apply) and through the same actuation
  (:mod:`host.operator`, read once per step);
* exit, Ctrl-C, SIGTERM → stop sent, run log flushed.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Callable, Protocol, Sequence

from host.actuation import Actuation
from host.control.base import ControlInput, ControlOutput, Controller
from host.estimator import StateEstimate
from host.interfaces import Clock, FirmwareState, Link, Pose2D, WheelDuty
from host.loopstats import TimingStats
from host.metrics import RunMetrics
from host.observers import notify
from host.operator import OperatorCommands, OperatorDecision, OperatorMode
from host.model import RobotGeometry
from host.runlog import RunLog
from host.scenario import Arena
from host.trajectory import Trajectory

log = logging.getLogger(__name__)
_NAN3 = (math.nan, math.nan, math.nan)
_TWO_PI = 2 * math.pi
_ZERO_DUTY = WheelDuty.zero()


# sees every step's row (STEP_COLUMNS) after it is logged: progress, live view; must return
# quickly, and one that raises is switched off (host.observers)
StepObserver = Callable[[Sequence[float]], None]


class Estimator(Protocol):
    def estimate(self, t_s: float) -> StateEstimate: ...

    def command_sent(self, t_s: float, duty: tuple[float, float]) -> None: ...


class Pacer(Protocol):
    def wait(self) -> bool:
        """Block until the next control instant; False when the source has ended."""


class FixedRatePacer:
    """Ticks every ``period_s`` on the clock (the sim, and state feedback)."""

    def __init__(self, clock: Clock, period_s: float) -> None:
        self.clock, self.period_s = clock, period_s
        self._t0 = clock.now_s()
        self._k = 0

    def wait(self) -> bool:
        self.clock.sleep_until(self._t0 + self._k * self.period_s)
        self._k += 1
        return True


class FramePacer:
    """Ticks when the camera delivers a frame (the bench): the control rate is the frame rate."""

    def __init__(self, wait_frame: Callable[[float], bool], timeout_s: float = 0.5) -> None:
        self.wait_frame, self.timeout_s = wait_frame, timeout_s

    def wait(self) -> bool:
        self.wait_frame(self.timeout_s)  # a timeout still ticks: the estimate then ages out
        return True


@dataclass(frozen=True)
class LoopConfig:
    period_s: float  # nominal control period (the controller's T_s)
    duration_s: float
    settle_s: float
    arena: Arena | None = None
    max_speed_m_s: float = 1e9  # |v̂| above this → zero duty
    # |v̂| above max_speed_m_s this long → the run ends ("runaway"): held at zero duty, a robot
    # slows below it within ~0.2 s (the drive's ~75 ms time constant)
    runaway_after_s: float = 0.5
    resume_after_frames: int = 5  # good measurements in a row before moving again
    latency_budget_ms: float | None = None  # warn when capture→command p99 exceeds it
    telemetry_timeout_s: float = 0.2  # no telemetry this long → the link is lost (hold, report)
    link_lost_grace_s: float = 10.0  # the link lost this long → the run ends (stop_reason link_lost)
    settling_band_m: float = 0.02  # host.metrics: settling time and the transient/steady split


class ControlLoop:
    def __init__(self, config: LoopConfig, clock: Clock, pacer: Pacer, estimator: Estimator,
                 controller_factory: Callable[[], Controller], actuation: Actuation, link: Link,
                 trajectory: Trajectory, geometry: RobotGeometry, run_log: RunLog,
                 truth_fn: Callable[[float], Pose2D] | None = None,
                 capture_time_fn: Callable[[], float | None] | None = None,
                 rearm: Callable[[], bool] | None = None,
                 accepted_in_a_row: Callable[[], int] | None = None,
                 arrival_wall_fn: Callable[[], float | None] | None = None,
                 measured_fn: Callable[[], Pose2D | None] | None = None,
                 operator: OperatorCommands | None = None) -> None:
        self.config = config
        self.clock = clock
        self.pacer = pacer
        self.estimator = estimator
        self.controller_factory = controller_factory
        self.controller = controller_factory()
        self.actuation = actuation
        self.link = link
        self.trajectory = trajectory
        self.geometry = geometry
        self.run_log = run_log
        self.truth_fn = truth_fn
        self.capture_time_fn = capture_time_fn
        self.rearm = rearm
        self.accepted_in_a_row = accepted_in_a_row
        self.arrival_wall_fn = arrival_wall_fn  # perf_counter when the newest frame arrived
        self.measured_fn = measured_fn  # the newest raw measurement (None: the estimate is the state)
        self._seen_valid = False
        self._rearmed_at = -math.inf
        self._ref_t = 0.0  # reference time: advances only while the robot is driven
        self._last_t: float | None = None
        # no per-step history: the summary's metrics stream (fixed memory, host.metrics), so do
        # the timing statistics; the run log writes the rows as it goes
        self.metrics = RunMetrics(config.settle_s, config.settling_band_m, ground_truth=truth_fn is not None)
        self._last_row_t: float | None = None
        # host_ms (wall time from the tick or frame to the command written), latency, period: fixed memory
        self.timing = TimingStats(config.period_s)
        self._wheel = (geometry.half_track_m, geometry.wheel_radius_m)
        self.stop_reason = "completed"
        self.stop_requested = False
        self.events: dict[str, int] = {"tracking_lost": 0, "link_lost": 0, "link_not_armed": 0,
                                       "speed_limit": 0, "rearmed": 0}
        self._holding = False  # motion held (tracking lost / link not armed / speed)
        self._over_speed_since: float | None = None  # the speed over the limit since (runaway)
        self._hold_reason = ""
        # a link that knows when its port failed says so (ProtocolLink); others are judged by
        # the age of their telemetry alone
        self._link_lost_since: Callable[[], float | None] | None = getattr(link, "lost_since_s", None)
        self._link_lost_at: float | None = None  # loop time the link was first seen lost
        self.step_observers: list[StepObserver] = []
        self.t0_s: float | None = None  # clock time of the first step (set by run)
        self.operator = operator  # STOP / ARM / teleop from the live view or the terminal
        self._op: OperatorDecision | None = None  # this step's
        self._teleop_cleared = False  # this step: teleop passed every safety rule

    # ------------------------------------------------------------------ run
    def request_stop(self) -> None:
        """Ask the loop to stop after the current step (safe from a signal handler)."""
        self.stop_requested = True

    def run(self) -> dict:
        cfg = self.config
        t0 = self.t0_s = self.clock.now_s()  # step times in the log are relative to this
        wall0 = time.perf_counter()
        cpu0 = time.thread_time()  # the loop thread's own CPU time: what a step costs, whatever the load
        try:
            while True:
                if self.stop_requested:  # Ctrl-C or SIGTERM, handled between steps: a step is whole
                    self.stop_reason = "interrupted"
                    self.run_log.event(self.clock.now_s() - t0, "interrupted: motors stopped")
                    break
                if not self.pacer.wait():
                    self.stop_reason = "camera ended"
                    break
                t = self.clock.now_s() - t0
                if t >= cfg.duration_s - 1e-9:
                    break
                if not self._step(t, t0):
                    break
        except KeyboardInterrupt:
            self.stop_reason = "interrupted"
            self.run_log.event(self.clock.now_s() - t0, "interrupted: motors stopped")
        finally:
            self.link.stop()
            self.run_log.flush()
        wall = time.perf_counter() - wall0
        cpu = time.thread_time() - cpu0
        summary = self.metrics.summary()
        summary.update(self.timing.summary())
        summary["duration_s"] = self._last_row_t + cfg.period_s if self._last_row_t is not None else 0.0
        summary["realtime_factor"] = float(summary["duration_s"] / wall) if wall > 0 else float("inf")
        summary["loop_cpu_s"] = cpu  # CPU time of the loop's thread (the run log's writer has its own)
        summary["stop_reason"] = self.stop_reason
        summary["safety_events"] = dict(self.events)
        budget = cfg.latency_budget_ms
        if budget is not None and summary.get("latency_ms_p99", 0.0) > budget:
            msg = (f"capture-to-command latency p99 {summary['latency_ms_p99']:.0f} ms exceeds the "
                   f"{budget:.0f} ms the controller was tuned for")
            log.warning(msg)
            self.run_log.event(summary["duration_s"], "warning: " + msg)
        return summary

    # ----------------------------------------------------------------- step
    def _hold(self, t: float, reason: str, detail: str = "") -> None:
        if not self._holding or reason != self._hold_reason:
            self.run_log.event(t, f"motion held: {reason}{f' ({detail})' if detail else ''}")
            level = logging.INFO if reason == "waiting for the first pose" else logging.WARNING
            log.log(level, "motion held at t=%.2f s: %s", t, reason)
        self._holding, self._hold_reason = True, reason

    def _link_lost(self, telemetry) -> str | None:
        """Why the link counts as lost now (None: it is up)."""
        if self._link_lost_since is not None and self._link_lost_since() is not None:
            return getattr(self.link, "lost_reason", "") or "the port failed"
        if telemetry is not None and self.clock.now_s() - telemetry.receive_time_s > self.config.telemetry_timeout_s:
            return f"no telemetry for {(self.clock.now_s() - telemetry.receive_time_s) * 1e3:.0f} ms"
        return None

    def _may_move(self, t: float, est: StateEstimate, telemetry, link_lost: str | None) -> bool:
        cfg = self.config
        if link_lost is not None:
            if self._hold_reason != "link lost":
                self.events["link_lost"] += 1
            self._hold(t, "link lost", link_lost)  # the firmware's failsafe stops the motors by itself
            return False
        if telemetry is not None and telemetry.state != FirmwareState.ARMED:
            if self._hold_reason != "firmware not armed":
                self.events["link_not_armed"] += 1
            self._hold(t, "firmware not armed")
            # re-arm once per fresh telemetry: the report after an ARM tells whether it took
            if self.rearm is not None and telemetry.receive_time_s > self._rearmed_at and self.rearm():
                self._rearmed_at = self.clock.now_s()
                self.events["rearmed"] += 1
                self.run_log.event(t, "re-armed")
            return False
        if not est.valid:
            reason = "tracking lost" if self._seen_valid else "waiting for the first pose"
            if self._hold_reason != reason and self._seen_valid:
                self.events["tracking_lost"] += 1
            self._hold(t, reason)
            return False
        self._seen_valid = True
        if abs(est.nu[0]) > cfg.max_speed_m_s:
            self.events["speed_limit"] += 1
            # (the reason stays the same while it lasts: one event, not one per step)
            self._hold(t, f"speed over the {cfg.max_speed_m_s:.2f} m/s limit", f"{est.nu[0]:.2f} m/s")
            return False
        op = self._op
        if op is not None and op.mode is not OperatorMode.AUTO:
            teleop = op.mode is OperatorMode.TELEOP
            self._hold(t, f"teleop ({op.source})" if teleop else f"operator stop ({op.source})")
            self._teleop_cleared = teleop  # the controller waits; the operator drives (in _step)
            return False
        if self._holding:
            good = self.accepted_in_a_row() if self.accepted_in_a_row else cfg.resume_after_frames
            if good < cfg.resume_after_frames:
                return False
            self.run_log.event(t, f"motion resumed ({self._hold_reason} cleared)")
            self._holding, self._hold_reason = False, ""
            self.controller = self.controller_factory()  # integrals and TDE memory are stale
        return True

    def _step(self, t: float, t0: float) -> bool:
        """One control instant; False ends the run. Scalar work on plain floats where it can
        (``host bench control`` measures the step); the row is handed to the run log, which
        buffers it and formats and writes a batch at least every 0.25 s."""
        wall_start = time.perf_counter()
        cfg = self.config
        est = self.estimator.estimate(t + t0)  # the estimator works in clock time, like the frames
        telemetry = self.link.latest_telemetry()
        if telemetry is not None:
            self.actuation.set_supply_voltage(telemetry.battery_v)
        q = est.q
        if est.valid and cfg.arena is not None and self._outside_arena(q):
            self.stop_reason = "arena edge"
            self.run_log.event(t, f"robot at ({q[0]:.3f}, {q[1]:.3f}) m reached the arena margin: stopped")
            return False
        if self._runaway(t, est):
            return False
        link_lost = self._link_lost(telemetry)
        if link_lost is None:
            self._link_lost_at = None
        elif self._link_lost_at is None:
            self._link_lost_at = t
        elif t - self._link_lost_at >= cfg.link_lost_grace_s:
            self.stop_reason = "link_lost"
            self.run_log.event(t, f"link lost for {t - self._link_lost_at:.2f} s, beyond the "
                                  f"{cfg.link_lost_grace_s:g} s grace ({link_lost}): run ended")
            log.error("the link stayed lost for %.1f s (%s): run ended", t - self._link_lost_at, link_lost)
            return False
        duty = _ZERO_DUTY
        tau_r = tau_l = 0.0
        req_r = req_l = math.nan
        s = k_hat = _NAN3
        saturated = False
        self._op = op = self.operator.take() if self.operator is not None else None
        for msg in op.events if op is not None else ():
            self.run_log.event(t, msg)
            log.info("t=%.2f s: %s", t, msg)
        self._teleop_cleared = False
        moving = self._may_move(t, est, telemetry, link_lost)
        # the reference waits while motion is held, so the robot resumes where it stopped
        if moving and self._last_t is not None:
            self._ref_t += t - self._last_t
        self._last_t = t
        ref = self.trajectory.sample(self._ref_t)
        if moving:
            out = self.controller.step(ControlInput(t, q, est.nu, est.q_dot, est.q_ddot_prev, ref))
            v, w = est.nu
            half_track, r = self._wheel
            act = self.actuation.command(out, ((v + half_track * w) / r, (v - half_track * w) / r))
            self.controller.applied(act.torque_nm, act.saturated)
            duty, saturated = act.duty, act.saturated
            tau_r, tau_l = act.torque_nm
            if out.torque_nm is not None:
                req_r, req_l = out.torque_nm
            s = (*out.sliding_variable, math.nan, math.nan, math.nan)[:3]
            k_hat = (*out.switching_gain, math.nan, math.nan, math.nan)[:3]
        elif self._teleop_cleared and op is not None:
            # the operator's ν = [v, ω] as a wheel-speed request: the same actuation as a controller's
            v, w = est.nu
            half_track, r = self._wheel
            request = ((op.v_m_s + half_track * op.w_rad_s) / r, (op.v_m_s - half_track * op.w_rad_s) / r)
            act = self.actuation.command(ControlOutput(None, request),
                                         ((v + half_track * w) / r, (v - half_track * w) / r))
            duty, saturated = act.duty, act.saturated
            tau_r, tau_l = act.torque_nm
        self.link.send_duty(duty)
        self.estimator.command_sent(t + t0, (duty.right, duty.left))
        # host latency: from the frame's arrival (or the tick) to the command written
        arrival = self.arrival_wall_fn() if self.arrival_wall_fn else None
        start = arrival if arrival is not None and arrival >= wall_start - 1.0 else wall_start
        host_ms = (time.perf_counter() - start) * 1e3
        capture = self.capture_time_fn() if self.capture_time_fn else None
        latency_ms = (t - (capture - t0)) * 1e3 if capture is not None else math.nan
        self.timing.add(t, host_ms, latency_ms)
        truth = self.truth_fn(t + t0) if self.truth_fn is not None else None
        measured = self.measured_fn() if self.measured_fn else None
        q_meas = (measured.x_m, measured.y_m, measured.theta_rad) if measured else (q if not self.measured_fn else _NAN3)
        x_ref, y_ref = ref.position_m
        e_theta = math.remainder(ref.heading_rad - q[2], _TWO_PI)
        row = [t, *q_meas, *q,
               *((truth.x_m, truth.y_m, truth.theta_rad) if truth else _NAN3),
               x_ref, y_ref, ref.heading_rad, x_ref - q[0], y_ref - q[1], e_theta, *s, *k_hat,
               tau_r, tau_l, req_r, req_l, duty.right, duty.left, float(saturated), float(est.valid),
               float(telemetry is None or telemetry.state == FirmwareState.ARMED), latency_ms, float(moving),
               telemetry.battery_v if telemetry is not None else math.nan, host_ms,
               (self.clock.now_s() - telemetry.receive_time_s) * 1e3 if telemetry is not None else math.nan,
               float(op.driver) if self._teleop_cleared and op is not None else 0.0]
        if truth is not None:
            self.metrics.add(t, x_ref, y_ref, ref.heading_rad, truth.x_m, truth.y_m, truth.theta_rad,
                             tau_r, tau_l, duty.right, duty.left, k_hat, saturated)
            if est.valid:
                self.metrics.add_estimate(q[0], q[1], q[2], truth.x_m, truth.y_m, truth.theta_rad)
        else:
            self.metrics.add(t, x_ref, y_ref, ref.heading_rad, q[0], q[1], q[2], tau_r, tau_l,
                             duty.right, duty.left, k_hat, saturated)
        self._last_row_t = t
        self.run_log.step(row)
        if self.step_observers:
            notify(self.step_observers, row)
        return True

    def _runaway(self, t: float, est: StateEstimate) -> bool:
        """True (the run ends) when the speed has stayed over the limit for ``runaway_after_s``:
        the speed hold (``_may_move``) has been sending zero duty all that time."""
        cfg = self.config
        if not (est.valid and abs(est.nu[0]) > cfg.max_speed_m_s):
            self._over_speed_since = None
            return False
        if self._over_speed_since is None:
            self._over_speed_since = t
        over_s = t - self._over_speed_since
        if over_s < cfg.runaway_after_s:
            return False
        self.stop_reason = "runaway"
        msg = (f"speed {est.nu[0]:.2f} m/s over the {cfg.max_speed_m_s:.2f} m/s limit for {over_s:.2f} s with "
               "zero duty sent: runaway (the motors do not obey, or the pose is not the robot's): stopped")
        self.run_log.event(t, msg)
        log.warning("t=%.2f s: %s", t, msg)
        return True

    def _outside_arena(self, q: Sequence[float]) -> bool:
        a = self.config.arena
        assert a is not None
        return abs(q[0]) > a.width_m / 2 - a.margin_m or abs(q[1]) > a.height_m / 2 - a.margin_m
