"""``host report RUN_DIR [RUN_DIR2]``: the report of one run, or two side by side.

Writes ``report.png`` and ``report.html`` (one self-contained page) in the first run's
folder, or where ``-o`` says (``-o FILE.png`` or ``-o FILE.html``: the other beside it).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("report", help="a run's report: picture (PNG) and page (HTML)")
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="one run folder, or two to compare")
    p.add_argument("-o", "--output", help="report.png / report.html path (default: in the first RUN_DIR)")
    return p


def run(args: argparse.Namespace) -> int:
    from host.cli import CliError
    from host.report import draw_runs, load_run, write_html

    if len(args.runs) > 2:
        raise CliError("give one run folder, or two to compare side by side")
    out = Path(args.output) if args.output else Path(args.runs[0]) / "report.png"
    if out.suffix.lower() not in (".png", ".html"):
        raise CliError(f"-o {out}: the report is a .png or an .html file")
    out.parent.mkdir(parents=True, exist_ok=True)
    runs = [load_run(d) for d in args.runs]
    png = draw_runs(runs, out.with_suffix(".png"))
    page = write_html(runs, png, out.with_suffix(".html"))
    print(png)
    print(page)
    return 0
