"""``host report RUN_DIR...``: the report of one run, or of several overlaid; ``host report
--sweep DIR``: the report of a sweep (``host sweep``'s DIR/sweep.csv).

Writes ``report.png`` and ``report.html`` (one self-contained page) in the first run's
folder (``sweep-report.png`` / ``sweep-report.html`` in DIR for a sweep: ``host sweep``'s own
``sweep.png`` stays), or where ``-o`` says (``-o
FILE.png`` or ``-o FILE.html``: the other beside it). A cut, header-only or summary-less log
is drawn with a warning; an empty one is an error (exit status 2).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

log = logging.getLogger(__name__)


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("report", help="a run's report (or several runs overlaid, or a sweep): PNG and HTML")
    p.add_argument("runs", nargs="*", metavar="RUN_DIR", help="run folders: one, or several to overlay")
    p.add_argument("--sweep", metavar="DIR", help="draw the sweep in DIR/sweep.csv (host sweep's output) instead")
    p.add_argument("-o", "--output", help="report .png / .html path (default: in the first RUN_DIR, or DIR)")
    return p


def run(args: argparse.Namespace) -> int:
    from host.cli import CliError
    from host import report

    if args.sweep and args.runs:
        raise CliError("give run folders or --sweep DIR, not both")
    if not args.sweep and not args.runs:
        raise CliError("give a run folder (or several to overlay), or --sweep DIR")
    default = Path(args.sweep) / "sweep-report.png" if args.sweep else Path(args.runs[0]) / "report.png"
    out = Path(args.output) if args.output else default
    if out.suffix.lower() not in (".png", ".html"):
        raise CliError(f"-o {out}: the report is a .png or an .html file")
    if args.sweep:
        sweep = report.load_sweep(args.sweep)
        out.parent.mkdir(parents=True, exist_ok=True)
        png = report.draw_sweep(sweep, out.with_suffix(".png"))
        page = report.write_sweep_html(sweep, png, out.with_suffix(".html"))
    else:
        runs = [report.load_run(d) for d in args.runs]  # an empty log raises here: nothing written
        for r in runs:
            for problem in r.problems:
                log.warning(problem)
        out.parent.mkdir(parents=True, exist_ok=True)
        png = report.draw_runs(runs, out.with_suffix(".png"))
        page = report.write_html(runs, png, out.with_suffix(".html"))
    print(png)
    print(page)
    return 0
