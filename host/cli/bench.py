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

    result = check_goals(args._bench(args))
    print_summary(result, args.json)
    return ExitCode.OK if result["goals_met"] else ExitCode.GOALS_MISSED


_OPS = {"<=": lambda a, b: a <= b, ">=": lambda a, b: a >= b, "<": lambda a, b: a < b,
        ">": lambda a, b: a > b, "==": lambda a, b: a == b}


def check_goals(result: dict) -> dict:
    """``result`` with ``goals_met`` and ``goals_missed`` from its ``goals`` ({key: ">= 20"}).

    Every bench returns ``goals``; a key it could not measure (None, NaN, absent) is a miss,
    never a pass. A bench that already judged itself (``goals_met`` given) keeps its verdict,
    and its ``goals_missed`` if it lists them. ``host bench`` exits 4 when a goal is missed."""
    import math

    goals = result.get("goals") or {}
    judged = "goals_met" in result  # the bench judged itself: its verdict and misses stand
    missed: list[str] = list(result.get("goals_missed") or result.get("misses") or [])
    for key, rule in ({} if judged else goals).items():
        op, _, bound = str(rule).strip().partition(" ")
        value = result.get(key)
        if op not in _OPS:
            raise ValueError(f"bench goal '{key}: {rule}' is not 'OP NUMBER' (OP one of {', '.join(_OPS)})")
        ok = (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
              and _OPS[op](value, float(bound)))
        if not ok:
            missed.append(f"{key} = {value} (goal {rule})")
    met = bool(result.get("goals_met", True)) and not missed if judged else not missed
    return {**result, "goals_met": met, "goals_missed": missed}
