"""``host export RUN_DIR --mcap``: a run folder as one MCAP file, for Foxglove (docs/foxglove.md).

    host export runs/demo --mcap                 # runs/demo/run.mcap
    host export runs/demo --mcap -o demo.mcap --force

The file has the channels ``host run --foxglove`` serves live: every step row, the poses, the
path and the arena, the events, and the camera frames with the detections when the run was
recorded (``--record``). Made after the run, so it costs the loop nothing.

Exit status: 0; 2 for a folder that is not a run, an existing output (without ``--force``),
or a missing foxglove-sdk.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from host.cli import CliError, print_summary


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("export", help="write a run folder as an MCAP file (--mcap) for Foxglove")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run folder (host run --log DIR)")
    p.add_argument("--mcap", action="store_true", required=True, help="write MCAP (the one format for now)")
    p.add_argument("-o", "--output", metavar="FILE", help="the file to write (default: RUN_DIR/run.mcap)")
    p.add_argument("--force", action="store_true", help="write over an existing output file")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    return p


def run(args: argparse.Namespace) -> int:
    from host.cli.foxglove_live import import_sdk

    import_sdk()
    from host.foxglove_bridge.export import export_mcap

    folder = Path(args.run_dir)
    if not (folder / "steps.csv").is_file():
        raise CliError(f"'{folder}' is not a run folder (no steps.csv): give the folder 'host run --log' wrote")
    out = Path(args.output) if args.output else folder / "run.mcap"
    if out.exists() and not args.force:
        raise CliError(f"'{out}' exists: pass --force to write over it, or -o another file")
    path_m, arena_m = _scene_of(folder)
    result = export_mcap(folder, out, path_m, arena_m, overwrite=args.force)
    import sys

    for problem in result.problems:
        print(f"host export: warning: {problem}", file=sys.stderr)
    print_summary({"mcap": str(result.path), "steps": result.steps, "frames": result.frames,
                   "events": result.events, "bytes": result.path.stat().st_size}, args.json)
    return 0


def _scene_of(folder: Path):  # noqa: ANN202
    """The reference path and the arena, rebuilt from the run's config.yaml."""
    from host.cli.run import RunSpec
    from host.config import load_yaml
    from host.trajectory import Trajectory
    from host.view import reference_path

    spec = RunSpec.from_config(load_yaml(folder / "config.yaml"), str(folder / "config.yaml"))
    arena = spec.scenario.arena
    return (reference_path(Trajectory(spec.trajectory)),
            (arena.width_m, arena.height_m, arena.margin_m) if arena is not None else None)
