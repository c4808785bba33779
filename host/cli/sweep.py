"""``host sweep``: a grid of overrides × seeds in the simulator, one CSV row per run.

    host sweep paper --controller tde-smc --set gains.tde.switching_gain=0,0.05,0.3,1,3,7.5 \\
        [--set robot.geometry.mass_kg=x0.5,x2 ...] [--seeds N] [--workers N] [--ray ADDRESS] --out DIR [--json]

Writes DIR/sweep.csv (override columns, seed, every summary key, error), DIR/sweep.png,
progress on stderr, and a last stdout line {"runs", "failed", "csv", "png"} (docs/controller.md).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from host.cli import CliError
from host.cli.exit_codes import ExitCode


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("sweep", help="a grid of parameter overrides x seeds in the simulator (sweep.csv, sweep.png)")
    p.add_argument("scenario", help="scenario name or .yaml path")
    p.add_argument("--controller", help="controller, or several comma-separated (a grid axis); default: the scenario's")
    p.add_argument("--set", action="append", default=[], metavar="KEY=V1,V2",
                   help="override a scenario./robot./gains. key (dotted path) with values or xFACTORs; repeat for a grid")
    p.add_argument("--compare", metavar="C1,C2",
                   help="controllers run once per seed at the files' values (no overrides): points against the grid's frontier")
    p.add_argument("--seeds", type=int, default=1, help="seeds per grid point (0..N-1; default 1)")
    p.add_argument("--samples", type=int, metavar="N",
                   help="Monte-Carlo: N random points of the grid (seed i for point i) instead of all of it x --seeds")
    p.add_argument("--workers", type=int, help="local worker processes (default: the number of cores)")
    p.add_argument("--ray", metavar="ADDRESS", help="run on a Ray cluster at ADDRESS ('local': start one here)")
    p.add_argument("--duration", type=float, help="seconds per run (default: the scenario's)")
    p.add_argument("--period", type=float, help="control period in seconds (default: the scenario's)")
    p.add_argument("--feedback", choices=("state", "vision"), help="state or camera+tracker (default: the scenario's)")
    p.add_argument("--plot", default="chattering_steady_nm_per_s,rms_steady_m", metavar="X_KEY,Y_KEY",
                   help="summary keys of the picture's axes (default: chattering_steady_nm_per_s,rms_steady_m)")
    p.add_argument("--keep-runs", action="store_true", help="keep each run's folder in DIR/runs/NNNN")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (sweep.csv, sweep.png)")
    p.add_argument("--force", action="store_true", help="write over an earlier sweep in DIR")
    p.add_argument("--json", action="store_true", help="(the last stdout line is JSON in any case)")
    return p


def run(args: argparse.Namespace) -> int:
    from host.cli.progress import Progress
    from host.cli.sweep_grid import (RunRequest, SweepError, SweepResult, grid, load_mappings, parse_override,
                                     plot, run_local, run_ray, sample, write_csv)
    from host.config import ConfigError
    from host.scenario import load_scenario

    try:
        overrides = [parse_override(s) for s in args.set]
        base = load_scenario(args.scenario)
    except (SweepError, ConfigError) as exc:
        raise CliError(str(exc)) from None
    if len({o.path for o in overrides}) != len(overrides):
        raise CliError("a key is given twice with --set: give all its values in one --set KEY=V1,V2")
    if args.samples is not None and args.samples < 1:
        raise CliError("--samples must be at least 1")
    if args.seeds < 1:
        raise CliError("--seeds must be at least 1")
    if args.workers is not None and args.workers < 1:
        raise CliError("--workers must be at least 1")
    for o in overrides:  # a path that does not exist in the files is a typo, not a grid axis
        try:
            load_mappings(args.scenario, ((o.path, o.values[0]),))
        except SweepError as exc:
            raise CliError(str(exc)) from None
    plot_keys = [k.strip() for k in args.plot.split(",")]
    if len(plot_keys) != 2:
        raise CliError("--plot takes two summary keys: X_KEY,Y_KEY")
    controllers = [c.strip() for c in (args.controller or base.controller).split(",") if c.strip()]
    out = Path(args.out)
    if (out / "sweep.csv").exists() and not args.force:
        raise CliError(f"{out} already holds a sweep: choose another --out or add --force")
    out.mkdir(parents=True, exist_ok=True)
    requests = [RunRequest(i, args.scenario, c, seed, point, args.duration, args.period, args.feedback,
                           str(out / "runs" / f"{i:04d}") if args.keep_runs else None)
                for i, (c, seed, point) in enumerate(
                    sample(overrides, args.samples, controllers) if args.samples else grid(overrides, args.seeds, controllers))]
    # the compared controllers take the single-valued --set (settings), not the grid's axes
    fixed = tuple((o.path, o.values[0]) for o in overrides if len(o.values) == 1)
    for c in [c.strip() for c in (args.compare or "").split(",") if c.strip()]:
        for seed in range(args.seeds):
            requests.append(RunRequest(len(requests), args.scenario, c, seed, fixed, args.duration, args.period,
                                       args.feedback, str(out / "runs" / f"{len(requests):04d}") if args.keep_runs else None))
    result = SweepResult()
    progress = Progress("host sweep", len(requests), "runs") if not args.quiet else None

    def on_row(row: dict) -> None:
        result.rows.append(row)
        if row.get("error"):
            print(f"host sweep: run {row['index']} failed: {row['error']}", file=sys.stderr)
        if progress:
            progress.update(len(result.rows))

    keys = [o.path for o in overrides]
    try:
        if args.ray:
            run_ray(requests, args.ray, on_row)
        else:
            run_local(requests, args.workers or os.cpu_count() or 1, on_row)
    except SweepError as exc:
        raise CliError(str(exc)) from None
    finally:
        if progress:
            progress.close()
        if result.rows:  # what ran is kept, also after Ctrl-C
            result.csv = str(out / "sweep.csv")
            write_csv(out / "sweep.csv", result.rows, keys)
    result.png = plot(out / "sweep.png", result.rows, keys, *plot_keys)
    print(json.dumps({"runs": len(result.rows), "failed": result.failed, "csv": result.csv, "png": result.png}))
    return int(ExitCode.OK)
