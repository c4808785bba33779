"""``host bench TARGET``: benchmarks, each against a reference measured in the same run.

Targets live in their own modules (``bench_<target>.py``) with ``add_arguments(parser)``
and ``run(args) -> dict``; this module prints the result (``--json``: one JSON line).
"""

from __future__ import annotations

import argparse
import importlib

TARGETS = {
    "control": "controller and plant step time, real-time factor of the paper scenario",
    "vision": "tracker and acquisition time against the tutorial pipeline, accuracy",
    "link": "commands per second, round-trip time and command-to-PWM latency in simavr",
    "sim": "real-time factor and host latency of the vision-in-the-loop sim",
    "memory": "peak RSS of an hour's paper run at 1 kHz and an hour's vision sim (flat memory)",
    "view": "cost of the live view: real-time factor and host latency with a client watching, vs without",
    "foxglove": "cost of --foxglove: real-time factor and host latency with a client subscribed, vs without",
}


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("bench", help="measure speed and accuracy against references (benchmarks)")
    targets = p.add_subparsers(dest="target", metavar="TARGET")
    targets.required = True
    for name, help_text in TARGETS.items():
        t = targets.add_parser(name, help=help_text)
        t.add_argument("--json", action="store_true", help="print the result as one JSON line")
        try:
            mod = importlib.import_module(f"host.cli.bench_{name}")
        except ModuleNotFoundError:
            t.set_defaults(_bench=None)
            continue
        mod.add_arguments(t)
        t.set_defaults(_bench=mod.run)
    return p


def run(args: argparse.Namespace) -> int:
    from host.cli import CliError
    from host.cli.exit_codes import ExitCode

    if args._bench is None:
        raise CliError(f"benchmark '{args.target}' is not available in this version")
    from host.cli import print_summary
    from host.cli.bench_runs import judge, load_average

    load_before = load_average()
    result = args._bench(args)
    # every bench says how loaded the machine was (a loaded machine slows every variant alike)
    result.setdefault("load_average", {"before": load_before, "after": load_average()})
    result = judge(result)
    print_summary(result, args.json)
    return ExitCode.OK if result["goals_met"] else ExitCode.GOALS_MISSED
