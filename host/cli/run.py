"""``host run``: one closed-loop run, on the bench or in the simulator.

    host run --sim [--scenario bench] [--controller tde-asmc] [--feedback state|vision]
    host run --camera 0 --port /dev/ttyUSB0

The CLI composes the parts: the runtime (:mod:`host`) never imports :mod:`sim`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from host.cli import CliError, count, number, positive, speed_factor
from host.cli.exit_codes import ExitCode, for_stop_reason
from host.schema import MAX_DURATION_S, MAX_PERIOD_S, MIN_PERIOD_S

log = logging.getLogger(__name__)


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from host.cli.serial_ports import add_baud_argument

    p = sub.add_parser("run", help="drive the robot along a path: the real one (--camera, --port) or --sim")
    where = p.add_argument_group("where")
    where.add_argument("--sim", action="store_true", help="software camera and simulated robot")
    where.add_argument("--camera", help="bench camera: device index, video file, image folder or URL")
    where.add_argument("--port", help="bench link: serial device or pyserial URL (socket://HOST:PORT)")
    add_baud_argument(p)
    from host.cli.bench_options import add_bench_option

    add_bench_option(where)
    p.add_argument("--scenario", help="scenario name or .yaml path (default: bench)")
    p.add_argument("--controller", help="tde-asmc | tde-smc | literal | kinematic (default: the scenario's)")
    p.add_argument("--feedback", choices=("state", "vision"), help="sim only: true state or camera+tracker")
    p.add_argument("--gains", help="gains name or .yaml path (default: the scenario's)")
    p.add_argument("--motor", help="fitted motor file for torque→PWM (host calibrate motor); default: the profile's")
    p.add_argument("--duration", type=positive(MAX_DURATION_S, "s"), metavar="S",
                   help="seconds to run (default: the scenario's)")
    p.add_argument("--period", type=number(MIN_PERIOD_S, MAX_PERIOD_S, unit="s"), metavar="S",
                   help="control period in seconds (default: the scenario's)")
    p.add_argument("--link-grace", type=positive(MAX_DURATION_S, "s"), metavar="SECONDS",
                   help="end the run (exit 3) when the link stays lost this long while it reconnects "
                        "(default: the scenario's link_lost_grace_s, 10 s)")
    p.add_argument("--seed", type=count(0, 2**32 - 1), default=0, help="sim random seed (default 0)")
    p.add_argument("--log", metavar="DIR", help="run folder to create (default: runs/<time>-<scenario>-<controller>)")
    p.add_argument("--force", action="store_true", help="replace the run already in --log DIR")
    p.add_argument("--json", action="store_true", help="print the summary as the last stdout line")
    p.add_argument("--yes", action="store_true", help="arm (and re-arm) without asking (bench)")
    p.add_argument("--calibration", metavar="DIR",
                   help="bench: folder with camera.yaml, floor.yaml, markers.yaml [, motor.yaml, capture.yaml] "
                        "(default: .)")
    p.add_argument("--firmware", help="sim only: ideal | model | avr (default: the scenario's)")
    p.add_argument("--fault", action="append", default=[], metavar="KIND@T0-T1",
                   help="sim only: inject camera_dropout, occlusion, link_cut, motor_stuck (windows) or board_reset@T")
    p.add_argument("--record", action="store_true",
                   help="save the camera frames (lossless video + timestamps) in the run folder, for 'host replay'")
    p.add_argument("--view", metavar="[HOST:]PORT",
                   help="serve the live view (annotated camera, traces) on HOST (default 127.0.0.1), PORT")
    p.add_argument("--view-control", action="store_true",
                   help="with --view: the page gets ARM, STOP (also Space) and teleop (arrows/WASD, a joystick); "
                        "the URL printed carries the token it needs")
    p.add_argument("--allow-remote-control", action="store_true",
                   help="let --view-control listen beyond localhost (anyone with the URL can drive)")
    p.add_argument("--no-keys", action="store_true",
                   help="do not read the terminal's keys (on a tty: Space = STOP, a = ARM, arrows = drive)")
    p.add_argument("--foxglove", metavar="[HOST:]PORT",
                   help="serve the run to Foxglove over its WebSocket protocol on HOST (default 127.0.0.1), PORT "
                        "(docs/foxglove.md)")
    p.add_argument("--speed", type=speed_factor, metavar="FACTOR",
                   help="sim only: times real time (1 = real time, the default with --view; 0 = as fast as it goes)")
    return p


def _sigterm_as_interrupt() -> None:
    """SIGTERM ends a run like Ctrl-C: stop sent, log flushed, summary written, exit 0."""
    import signal

    def handler(signum, frame):  # noqa: ANN001
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def _confirm_with(args: argparse.Namespace, operator=None, keys=None):  # noqa: ANN001
    """Ask on the terminal, or answer yes for ``--yes``; without a terminal, no. With an operator
    (``--view-control`` or the terminal's keys), a fresh ARM answers yes; while the keys are read
    the terminal cannot be asked, so it says which key to press instead."""
    import signal
    import sys

    def confirm(question: str) -> bool:
        if args.yes:
            return True
        if operator is not None and operator.consume_arm_consent():
            return True
        if keys is not None and keys.active:
            keys.hint(f"{question} press a (or ARM in the live view)")
            return False
        if not sys.stdin.isatty():
            print(f"{question} [no terminal to ask: pass --yes to arm]", file=sys.stderr)
            return False
        # Ctrl-C at the prompt ends the run at once (the loop's handler would only set a flag)
        previous = signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            return input(f"{question} [y/N] ").strip().lower() in ("y", "yes")
        finally:
            signal.signal(signal.SIGINT, previous)

    return confirm


class _StopOnSignals:
    """While the loop runs, Ctrl-C and SIGTERM ask it to stop between two steps (so the log and
    the summary agree to the row); a second signal stops at once."""

    def __init__(self, loop) -> None:
        self.loop = loop
        self.closing = False  # after the loop: the recorder and the view are being closed

    def _handler(self, signum, frame) -> None:  # noqa: ANN001
        if self.closing:
            log.warning("finishing the recording and the run log: a moment")
            return
        if self.loop.stop_requested:
            raise KeyboardInterrupt
        self.loop.request_stop()

    def __enter__(self) -> "_StopOnSignals":
        import signal

        self._previous = {s: signal.signal(s, self._handler) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc: object) -> None:
        import signal

        for s, handler in self._previous.items():
            signal.signal(s, handler)


# bench.yaml key → host run option (host/bench_profile.py)
BENCH_OPTIONS = {"camera": "camera", "port": "port", "baud": "baud", "calibration": "calibration",
                 "motor": "motor", "scenario": "scenario", "controller": "controller", "view": "view",
                 "foxglove": "foxglove"}


def run(args: argparse.Namespace) -> int:
    from host.cli.bench_options import apply_bench

    _sigterm_as_interrupt()
    if getattr(args, "bench", None) and args.sim:
        raise CliError("--bench is the bench's profile: drop --sim (or --bench)")
    apply_bench(args, BENCH_OPTIONS, {"scenario": "bench", "calibration": "."})
    if args.sim:
        if args.camera or args.port:
            raise CliError("--sim replaces --camera and --port: give one or the other")
        return _run(args)
    if not args.camera or not args.port:
        raise CliError("the bench needs --camera and --port (or use --sim)")
    for opt in ("fault", "firmware", "speed"):
        if getattr(args, opt):
            raise CliError(f"--{opt} is a sim option")
    if args.feedback == "state":
        raise CliError("--feedback state needs the simulator's true state: the bench uses the camera")
    return _run(args)


@dataclass(frozen=True)
class RunSpec:
    """What a run is made of, resolved from the options and the scenario; config.yaml holds it,
    so a replay (``host replay --control``) rebuilds the same run from the folder alone."""

    scenario: Any  # host.scenario.Scenario
    profile: Any  # host.model.RobotProfile (the plant's truth in the sim)
    gains: Any  # host.control.GainSet
    controller: str
    feedback: str
    period_s: float
    duration_s: float
    trajectory: Any  # host.trajectory.TrajectoryConfig, scaled to the arena
    host_actuator: Any  # host.model.Actuator: the host's drive model (a fitted motor file, or the profile's)
    seed: int = 0
    host_motor: str = "profile"

    def config(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "controller": self.controller, "feedback": self.feedback,
                "period_s": self.period_s, "duration_s": self.duration_s, "seed": self.seed,
                "robot": self.profile, "gains": self.gains, "trajectory": self.trajectory,
                "host_motor": self.host_motor, "host_actuator": self.host_actuator}

    @staticmethod
    def from_config(data: dict[str, Any], where: str) -> "RunSpec":
        """From a run's config.yaml (as :meth:`config` wrote it)."""
        from host.config import ConfigError, from_mapping
        from host.control import GainSet
        from host.model import Actuator, RobotProfile
        from host.scenario import Scenario
        from host.trajectory import TrajectoryConfig

        try:
            profile = from_mapping(RobotProfile, data["robot"], f"{where}: robot")
            return RunSpec(from_mapping(Scenario, data["scenario"], f"{where}: scenario"), profile,
                           from_mapping(GainSet, data["gains"], f"{where}: gains"), str(data["controller"]),
                           str(data["feedback"]), float(data["period_s"]), float(data["duration_s"]),
                           from_mapping(TrajectoryConfig, data["trajectory"], f"{where}: trajectory"),
                           from_mapping(Actuator, data["host_actuator"], f"{where}: host_actuator")
                           if "host_actuator" in data else profile.actuator,
                           int(data.get("seed", 0)), str(data.get("host_motor", "profile")))
        except (KeyError, TypeError) as exc:
            raise ConfigError(f"'{where}' is not a run's config.yaml (missing or bad {exc})") from None


def _named(load, name: str, scenario: str, key: str):  # noqa: ANN001, ANN202
    """``load(name)`` for the file a scenario names: an unknown name points at the scenario's key."""
    from host.config import ConfigError

    try:
        return load(name)
    except ConfigError as exc:
        if "unknown" in str(exc) or "not found" in str(exc):
            raise ConfigError(f"scenario '{scenario}': key '{key}': {exc}") from None
        raise


def resolve_spec(args: argparse.Namespace) -> RunSpec:
    from host.control import load_gains, make_controller
    from host.model import load_motor_fit, load_profile
    from host.scenario import load_scenario
    from host.schema import check_run

    scenario = load_scenario(args.scenario or "bench")  # (None: a caller that skipped run()'s defaults)
    controller_name = args.controller or scenario.controller
    # an option given is used as given (its type checked the range): never a silent substitute
    period = args.period if args.period is not None else scenario.control_period_s
    duration = args.duration if args.duration is not None else scenario.duration_s
    grace = getattr(args, "link_grace", None)
    if grace is not None:
        if not (math.isfinite(grace) and grace > 0):
            raise CliError(f"--link-grace {grace:g}: give a finite number of seconds above 0")
        scenario = dataclasses.replace(scenario, link_lost_grace_s=grace)
    profile = _named(load_profile, scenario.robot, args.scenario, "robot")
    gains = load_gains(args.gains) if args.gains else _named(load_gains, scenario.gains, args.scenario, "gains")
    check_run(scenario, profile, period, duration, str(args.scenario))  # rules between the files
    traj_cfg = scenario.trajectory  # the schema checked it fits the arena: never shrunk silently
    make_controller(controller_name, profile.geometry, gains, period)  # fail early on a bad name
    # the host's drive model: the fitted file if given (the plant keeps the profile's truth)
    host_actuator = load_motor_fit(args.motor, profile.actuator) if args.motor else profile.actuator
    feedback = (args.feedback or scenario.feedback) if args.sim else "vision"
    return RunSpec(scenario, profile, gains, controller_name, feedback, period, duration, traj_cfg,
                   host_actuator, args.seed, args.motor or "profile")


def check_run_folder(folder: Path, force: bool) -> None:
    """``--log DIR`` creates a run folder: a run already there is kept unless ``--force``
    (which clears it, recording and replays included, so no old file sits beside the new log)."""
    import shutil

    if folder.exists() and not folder.is_dir():
        raise CliError(f"--log {folder} is a file: give a folder name")
    if not folder.is_dir() or not any(folder.iterdir()):
        return
    is_run = any((folder / name).exists() for name in ("steps.csv", "summary.json", "config.yaml"))
    if not is_run:
        raise CliError(f"--log {folder} is a folder with other files in it: give a new folder name")
    if not force:
        raise CliError(f"--log {folder} holds a run already: give another name, or --force to replace it")
    shutil.rmtree(folder)


def _run(args: argparse.Namespace) -> int:
    from host.cli.compose import compose_bench, compose_sim  # sim is imported only inside compose_sim

    spec = resolve_spec(args)
    if args.log:
        check_run_folder(Path(args.log), args.force)
    if args.record and spec.feedback != "vision":
        raise CliError("--record saves camera frames: state feedback has none (add --feedback vision)")
    view_control, remote = getattr(args, "view_control", False), getattr(args, "allow_remote_control", False)
    if (view_control or remote) and not args.view:
        raise CliError("--view-control adds the controls to the live view: give --view [HOST:]PORT too")
    if args.view:
        from host.cli.live_view import check_view_address

        check_view_address(args.view, view_control, remote)  # before the robot is armed
    foxglove = getattr(args, "foxglove", None)  # (a Namespace built elsewhere may not have it)
    if foxglove:
        from host.cli.foxglove_live import check_address

        check_address(foxglove)
    operator, keys = _operator_for(args, spec)
    if args.sim:
        speed = args.speed if args.speed is not None else (1.0 if args.view or foxglove else 0.0)
        ends = compose_sim(spec.scenario, spec.profile, spec.gains, spec.period_s, spec.feedback, args.seed,
                           args.fault, spec.host_actuator, args.firmware, wall_speed=speed or None)
    else:
        ends = compose_bench(args.camera, args.port, args.calibration or ".", spec.scenario, spec.profile, spec.gains,
                             spec.host_actuator, _confirm_with(args, operator, keys), baud=args.baud)

    folder = Path(args.log) if args.log else None
    try:
        # progress in the sim only: on the bench it would mix with the arming prompts
        summary, folder = drive(spec, ends, folder,
                                lambda loop, folder: _attach_observers(args, ends, loop, folder, spec, operator, keys),
                                progress_label="host run" if args.sim and not args.quiet else None, operator=operator)
    finally:
        ends.close()  # STOP to the firmware, cameras released, whatever happened above
    _print_summary(args, summary, folder)
    status = for_stop_reason(str(summary.get("stop_reason", "")))
    if status == ExitCode.SAFETY_STOP and not args.json:
        print(f"stopped for safety ({summary.get('stop_reason')}): exit status {int(status)}")
    return status


def _operator_for(args: argparse.Namespace, spec: RunSpec):
    """(operator commands, terminal keys) for this run: the mailbox exists when the page has
    controls or the terminal's keys are read (stdin a terminal, no --no-keys); else (None, None)."""
    import sys

    from host.operator import OperatorCommands, TeleopLimits

    on_tty = not getattr(args, "no_keys", False) and sys.stdin is not None and sys.stdin.isatty()
    if not (getattr(args, "view_control", False) or on_tty):
        return None, None
    operator = OperatorCommands(TeleopLimits().within(spec.scenario.max_speed_m_s or 1e9))
    keys = None
    if on_tty:
        from host.cli.keys import TerminalKeys

        keys = TerminalKeys(operator, sys.stdin.fileno())
    return operator, keys


def drive(spec: RunSpec, ends, folder: Path | None, attach=None, progress_label: str | None = None,  # noqa: ANN001
          operator=None):  # noqa: ANN001
    """Run the loop of ``spec`` on composed ``ends``; returns (summary, run folder).

    ``attach(loop, folder)`` hooks observers on (recorder, live view) and returns their closers;
    ``operator`` (:class:`host.operator.OperatorCommands`) takes STOP / ARM / teleop."""
    from host.runlog import RunLog, default_run_dir
    from host.trajectory import Trajectory

    scenario = spec.scenario
    folder = folder or default_run_dir("runs", scenario.name, spec.controller)
    trajectory = Trajectory(spec.trajectory)
    run_log = RunLog(folder, {**spec.config(), **ends.described})
    opened = time.monotonic()
    try:
        return _drive_logged(spec, ends, folder, run_log, trajectory, attach, progress_label, operator)
    except BaseException as exc:
        # a failed run says why, where a user looks: events.log and a summary with stop_reason
        reason = "interrupted" if isinstance(exc, KeyboardInterrupt) else "error"
        message = "interrupted" if reason == "interrupted" else f"{type(exc).__name__}: {exc}".splitlines()[0]
        try:
            run_log.event(time.monotonic() - opened, f"{reason}: {message}")
            run_log.close({"stop_reason": reason, "error": message, "run_dir": str(folder)})
        except Exception as log_exc:  # noqa: BLE001 - the original error matters more
            log.error("could not record the failure in %s: %s", folder, log_exc)
        raise


def _drive_logged(spec: RunSpec, ends, folder: Path, run_log, trajectory, attach,  # noqa: ANN001
                  progress_label: str | None, operator=None):  # noqa: ANN001
    from host.actuation import Actuation
    from host.control import make_controller
    from host.loop import ControlLoop, LoopConfig
    from host.metrics import timing_warnings

    scenario, profile, gains, period = spec.scenario, spec.profile, spec.gains, spec.period_s
    if not trajectory.feasible:
        msg = ("the paper's reference theta_d = t violates the no-side-slip constraint "
               f"(A qdot_d = 2 - d = {2 - profile.geometry.com_offset_m:.2f} m/s != 0): heading cannot be tracked")
        log.warning(msg)
        run_log.event(0.0, "warning: " + msg)
    loop = ControlLoop(LoopConfig(period, spec.duration_s, scenario.settle_s, scenario.arena,
                                  latency_budget_ms=scenario.latency_budget_ms,
                                  max_speed_m_s=scenario.max_speed_m_s or 1e9,
                                  settling_band_m=scenario.settling_band_m,
                                  link_lost_grace_s=scenario.link_lost_grace_s),
                       ends.clock, ends.pacer, ends.estimator,
                       lambda: make_controller(spec.controller, profile.geometry, gains, period),
                       Actuation(spec.host_actuator), ends.link, trajectory, profile.geometry, run_log,
                       truth_fn=ends.truth_fn, capture_time_fn=ends.capture_time_fn,
                       rearm=ends.rearm, accepted_in_a_row=ends.accepted_in_a_row,
                       arrival_wall_fn=ends.arrival_wall_fn, measured_fn=ends.measured_fn, operator=operator)
    attached = attach(loop, folder) if attach else []  # (closes its own part if it fails)
    if progress_label:
        from host.cli.progress import Progress

        progress = Progress(progress_label, spec.duration_s, "s")
        # a row is stamped with its step's start: the step ends one period later
        loop.step_observers.append(lambda row: progress.update(row[0] + period))
        attached.append(progress.close)
    with _StopOnSignals(loop) as signals:
        try:
            summary = loop.run()
        finally:
            signals.closing = True  # the recording is being finished: a signal now waits for it
            close_each(attached)
    summary = {"controller": spec.controller, "scenario": scenario.name, "feedback": spec.feedback,
               "period_s": period, **summary, **ends.summary_extras(), "run_dir": str(folder)}
    if operator is not None:
        summary["operator"] = dict(operator.counts)
    if summary.get("frames") and summary.get("duration_s"):
        summary["camera_fps_measured"] = summary["frames"] / summary["duration_s"]
    warnings = timing_warnings(summary, period)
    for msg in warnings:
        log.warning(msg)
        run_log.event(summary.get("duration_s", 0.0), "warning: " + msg)
    summary["timing_warnings"] = warnings
    run_log.close(summary)
    return summary, folder


def close_each(closers: list) -> None:
    """Close every observer, in order, whatever one of them raises: one failure must not
    cost the others (or the run log) their data."""
    for close in closers:
        try:
            close()
        except Exception as exc:  # noqa: BLE001
            log.error("closing %s failed: %s", getattr(close, "__qualname__", close), exc)


def attach_snapshot(ends, loop, folder: Path) -> list:  # noqa: ANN001
    """A camera run keeps one frame and its calibration, for the report's path overlay."""
    if ends.feed is not None:
        from host.recording import Snapshot

        ends.feed.frame_observers.append(Snapshot(folder, ends.localiser).on_frame)
    return []


def _attach_observers(args: argparse.Namespace, ends, loop, folder: Path, spec: RunSpec,  # noqa: ANN001
                      operator=None, keys=None) -> list:  # noqa: ANN001
    """Recorder, live view and the terminal's keys; returns their closers."""
    closers = attach_snapshot(ends, loop, folder)
    try:
        _attach_recorder_and_view(args, ends, loop, folder, spec, closers, operator if getattr(args, "view_control", False) else None)
        if keys is not None:
            keys.start()
            closers.append(keys.close)
    except BaseException:
        close_each(closers)
        raise
    return closers


def _attach_recorder_and_view(args: argparse.Namespace, ends, loop, folder: Path, spec: RunSpec,  # noqa: ANN001
                              closers: list, control=None) -> None:  # noqa: ANN001
    if args.record:
        from host.recording import Recorder

        recorder = Recorder(folder / "recording", ends.localiser, ends.clock, robot=ends.feed.robot,
                            # an unpaced sim waits for the writer (its clock waits too); the bench and a
                            # sim in real time never wait: a frame that does not fit is left out
                            block_when_full=args.sim and getattr(ends.clock, "wall_speed", None) is None,
                            source="sim" if args.sim else f"camera {args.camera}")
        ends.feed.frame_observers.append(recorder.on_frame)

        def close_recorder() -> None:
            recorder.set_loop_start(loop.t0_s)
            recorder.close()

        closers.append(close_recorder)
    if args.view:
        from host.cli.live_view import attach_view
        from host.trajectory import Trajectory

        closers.append(attach_view(args.view, ends, loop, Trajectory(spec.trajectory), spec.duration_s,
                                   spec.scenario.name, control=control))
    if getattr(args, "foxglove", None):
        from host.cli.foxglove_live import attach_foxglove
        from host.trajectory import Trajectory

        closers.append(attach_foxglove(args.foxglove, ends, loop, Trajectory(spec.trajectory)))


def _print_summary(args: argparse.Namespace, summary: dict, folder: Path) -> None:
    if args.json:
        print(json.dumps(summary))
        return
    from host.cli import plain_value

    print(f"run folder: {folder}")
    for key in ("rms_position_error_m", "max_position_error_m", "chattering_nm_per_s", "k_hat_max",
                "saturated_fraction", "latency_ms_p99", "frames_dropped", "realtime_factor", "stop_reason"):
        if key in summary:
            print(f"  {key}: {plain_value(key, summary[key])}")
