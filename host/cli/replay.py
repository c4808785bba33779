"""``host replay RUN_DIR``: the vision (and with ``--control`` the estimator and controller)
run again on a recording (``host run --record``), compared with what the run logged.

    host replay runs/demo                 # poses vs the log (and vs the truth, for a sim run)
    host replay runs/demo --control       # + the estimator and controller offline, vs the log
    host replay runs/demo --control --view 8765    # ... watched in the browser, in real time
    host report runs/demo runs/demo/replay

Exit status: 0; 1 when the recording is damaged (what is intact was replayed, and each
problem is named on stderr); 2 for a missing or unreadable recording.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from host.cli import CliError, print_summary, speed_factor
from host.cli.exit_codes import ExitCode

log = logging.getLogger(__name__)


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("replay", help="run the vision (and --control) again on a recorded run")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run folder made with 'host run --record' (or its recording/)")
    p.add_argument("--control", action="store_true",
                   help="also run the estimator and controller offline on the recording and compare with the log")
    p.add_argument("-o", "--output", metavar="DIR", help="where to write the replay (default: RUN_DIR/replay)")
    p.add_argument("--view", metavar="[HOST:]PORT",
                   help="with --control: watch the replay in the live view (as 'host run --view')")
    p.add_argument("--speed", type=speed_factor, metavar="FACTOR",
                   help="with --control: times real time (default: 1 with --view, else as fast as it goes)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    return p


def run(args: argparse.Namespace) -> int:
    from host.cli.progress import Progress
    from host.recording import open_recording
    from host.replay import replay_vision, write_poses
    from host.vision.localiser import load_localiser

    if (args.view or args.speed is not None) and not args.control:
        raise CliError("--view and --speed replay the loop: add --control")
    if args.view:
        from host.cli.live_view import check_view_address

        check_view_address(args.view)
    recording = open_recording(args.run_dir)
    run_dir = recording.folder.parent if recording.folder.name == "recording" else None
    out = Path(args.output) if args.output else (run_dir or recording.folder) / "replay"
    _check_out(out, recording.folder, run_dir)
    out.mkdir(parents=True, exist_ok=True)
    localiser = load_localiser(*recording.calibration_files())
    robot = str(recording.meta.get("robot", "robot"))

    progress = None if args.quiet else Progress("host replay", recording.frames_listed, "frames")
    vision = replay_vision(recording, localiser.measure, robot, progress.update if progress else None)
    if progress:
        progress.close()
    write_poses(out / "poses.csv", vision.poses)
    summary = {"recording": str(recording.folder), **vision.summary, "poses_csv": str(out / "poses.csv")}
    if args.control:
        summary.update(_replay_control(args, recording, run_dir, out))
    summary["problems"] = list(recording.problems)
    for problem in recording.problems:
        print(f"host replay: warning: {problem}", file=sys.stderr)
    print_summary(summary, args.json)
    # a damaged or unfinished recording is an input problem (the warnings above name it)
    return ExitCode.USAGE if recording.problems else ExitCode.OK


def _check_out(out: Path, recording_dir: Path, run_dir: Path | None) -> None:
    """A replay writes a run folder of its own: never over the run it replays, or another run."""
    target = out.resolve()
    if target in {recording_dir.resolve(), *([run_dir.resolve()] if run_dir else [])}:
        raise CliError(f"-o {out} is the recorded run itself: give another folder (default: RUN_DIR/replay)")
    config = target / "config.yaml"
    if (target / "steps.csv").is_file() and not (config.is_file() and "replay_of:" in config.read_text(errors="replace")):
        raise CliError(f"-o {out} holds another run (steps.csv): give an empty folder or a previous replay's")


def _replay_control(args: argparse.Namespace, recording, run_dir: Path | None, out: Path) -> dict:  # noqa: ANN001
    from host.cli.compose import compose_replay
    from host.cli.run import RunSpec, attach_snapshot, drive
    from host.config import load_yaml
    from host.replay import compare_steps
    from host.runlog import read_steps

    if run_dir is None or not (run_dir / "config.yaml").is_file():
        raise CliError(f"--control needs the run folder around the recording (config.yaml, steps.csv); "
                       f"'{recording.folder}' has none")
    config = load_yaml(run_dir / "config.yaml")
    spec = RunSpec.from_config(config, str(run_dir / "config.yaml"))
    logged = read_steps(run_dir)
    if len(logged["t_s"]) == 0:
        raise CliError(f"'{run_dir}/steps.csv' has no steps to replay")
    speed = args.speed if args.speed is not None else (1.0 if args.view else 0.0)
    ends = compose_replay(spec, recording, logged, config.get("estimator"), wall_speed=speed or None)

    def attach(loop, folder: Path) -> list:  # noqa: ANN001
        closers = attach_snapshot(ends, loop, folder)
        if args.view:
            from host.cli.live_view import attach_view
            from host.trajectory import Trajectory

            closers.append(attach_view(args.view, ends, loop, Trajectory(spec.trajectory), spec.duration_s,
                                       f"{spec.scenario.name} (replay of {run_dir.name})"))
        return closers

    try:
        summary, _ = drive(spec, ends, out, attach, progress_label=None if args.quiet else "host replay --control")
    finally:
        ends.close()
    logged_summary = load_yaml(run_dir / "summary.json") if (run_dir / "summary.json").is_file() else {}
    return {**compare_steps(read_steps(out), logged),
            "replay_rms_position_error_m": summary.get("rms_position_error_m"),
            "logged_rms_position_error_m": logged_summary.get("rms_position_error_m"),
            "replay_run_dir": str(out)}
