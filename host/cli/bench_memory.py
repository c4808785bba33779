"""``host bench memory``: peak RSS of long runs (default one hour of simulated time each).

Two runs, as a user runs them: the paper scenario at 1 kHz (state feedback, 3.6 million steps
in an hour) and the vision-in-the-loop bench sim. The loop keeps no per-step history (the
metrics and the timing statistics stream, the run log writes as it goes), so the peak should
not depend on the duration: ``rss_growth_mb`` is each run's peak minus that of a short run of
the same kind (``--short``, default 20 s), measured interleaved with it.
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=3600.0, help="simulated seconds of each long run (default 3600)")
    p.add_argument("--short", type=float, default=20.0, help="simulated seconds of the short run each is compared with")


def run(args: argparse.Namespace) -> dict:
    from host.cli.bench_runs import Variant, judge, load_average, run_sim

    load_before = load_average()
    out: dict = {}
    for name, argv in (("paper", ["--scenario", "paper", "--feedback", "state"]),
                       ("bench_sim", ["--scenario", "bench", "--feedback", "vision"])):
        short = run_sim(Variant(name, argv), args.short)
        long = run_sim(Variant(name, argv), args.duration)
        out[f"{name}_peak_rss_mb"] = round(long.peak_rss_mb, 1)
        out[f"{name}_short_peak_rss_mb"] = round(short.peak_rss_mb, 1)
        out[f"{name}_rss_growth_mb"] = round(long.peak_rss_mb - short.peak_rss_mb, 1)
        out[f"{name}_steps"] = long.summary.get("steps")
        out[f"{name}_realtime_factor"] = long.summary.get("realtime_factor")
    out["peak_rss_mb"] = max(out["paper_peak_rss_mb"], out["bench_sim_peak_rss_mb"])
    out.update({"sim_seconds": args.duration, "load_average": {"before": load_before, "after": load_average()},
                "goals": {"paper_peak_rss_mb": "<= 200", "bench_sim_peak_rss_mb": "<= 200"}})
    return judge(out)
