"""``host report RUN_DIR [RUN_DIR2]``: the report picture of one run or two side by side."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("report", help="draw a run's report picture (PNG)")
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="one run folder, or two to compare")
    p.add_argument("-o", "--output", help="PNG path (default: RUN_DIR/report.png)")
    return p


def run(args: argparse.Namespace) -> int:
    from host.cli import CliError
    from host.report import draw_report

    if len(args.runs) > 2:
        raise CliError("give one run folder, or two to compare side by side")
    out = Path(args.output) if args.output else Path(args.runs[0]) / "report.png"
    draw_report(args.runs, out)
    print(out)
    return 0
