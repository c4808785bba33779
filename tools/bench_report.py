#!/usr/bin/env python3
"""How ``host report`` scales: its time against ``np.loadtxt`` reading the same steps.csv, and
its peak memory, on a long run (default: the paper scenario, 300 s at 1 kHz = 300 000 steps).

    .venv/bin/python tools/bench_report.py [RUN_DIR] [--rounds 3] [--json]

Each round runs, one after the other (interleaved), a child process that times
``np.loadtxt(steps.csv)`` alone and a child ``host report RUN_DIR -o TMP.png`` (the whole
command: interpreter start, imports, reading, drawing, the page); wall times and the children's
peak RSS (``wait4``). Medians of the rounds with min-max, and the load average. Goals (issue
14 item 3): report time <= 3x loadtxt's, report peak RSS <= 300 MB. Exit status 4 when a goal
is missed. Without RUN_DIR it makes the run first (``host run --sim --scenario paper
--duration 300``; kept in /tmp/bench-report-paper300 for the next time).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_RUN = Path(tempfile.gettempdir()) / "bench-report-paper300"
GOAL_RATIO, GOAL_RSS_MB = 3.0, 300.0
LOADTXT = ("import sys, time, numpy as np\n"
           "t = time.perf_counter()\n"
           "a = np.loadtxt(sys.argv[1], delimiter=',', skiprows=1)\n"
           "print(time.perf_counter() - t, a.shape[0])\n")


def _child(argv: list[str]) -> tuple[float, float, str]:
    """(wall s, peak RSS MB, stdout) of one child process."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
                            env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    out, err = proc.stdout.read(), proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv[:4])}... failed ({proc.returncode}): {err.strip().splitlines()[-1:]}")
    return wall, usage.ru_maxrss / 1024.0, out


def _stats(values: list[float]) -> dict:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", nargs="?", help="run folder (default: a 300 s paper run, made if missing)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    run = Path(args.run) if args.run else DEFAULT_RUN
    if not (run / "summary.json").is_file():
        if args.run:
            raise SystemExit(f"'{run}' is not a finished run folder")
        print(f"making {run} (host run --sim --scenario paper --duration 300)...", file=sys.stderr)
        subprocess.run([sys.executable, "-m", "host.cli", "run", "--sim", "--scenario", "paper", "--duration", "300",
                        "--log", str(run), "-q"], check=True, cwd=REPO)
    steps = run / "steps.csv"
    loadtxt_s, loadtxt_rss, report_s, report_rss = [], [], [], []
    with tempfile.TemporaryDirectory(prefix="bench-report-") as tmp:
        for k in range(max(3, args.rounds)):
            pair = [("loadtxt", [sys.executable, "-c", LOADTXT, str(steps)]),
                    ("report", [sys.executable, "-m", "host.cli", "report", str(run), "-o", f"{tmp}/r{k}.png"])]
            for name, argv in (pair if k % 2 == 0 else pair[::-1]):  # interleaved, the order alternating
                wall, rss, out = _child(argv)
                if name == "loadtxt":
                    loadtxt_s.append(float(out.split()[0]))
                    loadtxt_rss.append(rss)
                    rows = int(out.split()[1])
                else:
                    report_s.append(wall)
                    report_rss.append(rss)
    ratios = [r / lt for r, lt in zip(report_s, loadtxt_s)]
    res = {"run": str(run), "rows": rows, "rounds": len(ratios), "loadavg": os.getloadavg(),
           "loadtxt_s": _stats(loadtxt_s), "report_s": _stats(report_s), "ratio_report_to_loadtxt": _stats(ratios),
           "loadtxt_peak_rss_mb": _stats(loadtxt_rss), "report_peak_rss_mb": _stats(report_rss)}
    misses = []
    if res["ratio_report_to_loadtxt"]["median"] > GOAL_RATIO:
        misses.append(f"report takes {res['ratio_report_to_loadtxt']['median']:.2f}x loadtxt's time (goal <= {GOAL_RATIO:g}x)")
    if res["report_peak_rss_mb"]["median"] > GOAL_RSS_MB:
        misses.append(f"report peak RSS {res['report_peak_rss_mb']['median']:.0f} MB (goal <= {GOAL_RSS_MB:g} MB)")
    res["goals_met"], res["misses"] = not misses, misses
    if args.json:
        print(json.dumps(res))
    else:
        for key, value in res.items():
            print(f"{key}: {value}")
    return 0 if not misses else 4


if __name__ == "__main__":
    sys.exit(main())
