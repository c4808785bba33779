"""``host bench sim``: the vision-in-the-loop sim's real-time factor and the host's per-frame latency.

Runs ``host run --sim`` on the bench scenario (640×480 at 30 Hz, tracker + EKF + TDE-ASMC +
link + firmware model in the loop) in subprocesses, as a user would, interleaved with the same
run on the pure-Python paths (``SIM_NATIVE=0 HOST_NATIVE=0``: the reference of the speed-up,
round by round). ``latency_ms_*`` is the host's own work per frame on the wall clock: from the
frame's arrival (after decoding/rendering) to the command bytes written; ``vision_ms_p50`` the
tracker's. The camera's own latency (60 ms in the sim) is ``capture_to_command_ms_p50``.
Every figure is the median over the runs, with min–max; the load average is beside them.
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=30.0, help="simulated seconds per run (default 30)")
    p.add_argument("--firmware", default=None, help="pass --firmware to host run (model or avr)")
    p.add_argument("--repeats", type=int, default=3, help="rounds of interleaved runs; medians are reported (>= 3)")


def run(args: argparse.Namespace) -> dict:
    from host.cli.bench_runs import Variant, interleaved, judge, load_average, spread

    argv = ["--scenario", "bench", "--feedback", "vision"] + (["--firmware", args.firmware] if args.firmware else [])
    load_before = load_average()
    runs = interleaved([Variant("compiled", argv), Variant("reference", argv, {"SIM_NATIVE": "0", "HOST_NATIVE": "0"})],
                       args.duration, args.repeats)
    fast = runs["compiled"]
    values = lambda key, rs=fast: [r.summary.get(key, float("nan")) for r in rs]  # noqa: E731
    rtf = spread(values("realtime_factor"))
    cpu_s_per_s = [r.summary["loop_cpu_s"] / r.summary["duration_s"] for r in fast]  # loop thread CPU per sim second
    ratios = [a / b for a, b in zip(values("realtime_factor"), values("realtime_factor", runs["reference"]))]
    s = fast[0].summary  # the runs are deterministic: only the timings differ
    host_p50, host_p99, vision = spread(values("host_ms_p50"), 3), spread(values("host_ms_p99"), 3), \
        spread(values("vision_ms_p50"), 3)
    return judge({
        "realtime_factor": rtf["median"], "realtime_factor_min": rtf["min"], "realtime_factor_max": rtf["max"],
        "realtime_factor_runs": rtf["runs"],
        "cpu_realtime_factor": round(1.0 / spread(cpu_s_per_s, 6)["median"], 2),
        "reference_realtime_factor": spread(values("realtime_factor", runs["reference"]))["median"],
        "speedup_vs_reference": spread(ratios)["median"], "speedup_vs_reference_runs": spread(ratios)["runs"],
        "latency_ms_p50": host_p50["median"], "latency_ms_p50_min": host_p50["min"], "latency_ms_p50_max": host_p50["max"],
        "latency_ms_p99": host_p99["median"], "latency_ms_p99_min": host_p99["min"], "latency_ms_p99_max": host_p99["max"],
        "vision_ms_p50": vision["median"], "vision_ms_p50_min": vision["min"], "vision_ms_p50_max": vision["max"],
        "capture_to_command_ms_p50": round(s.get("latency_ms_p50", float("nan")), 1),
        "rms_position_error_m": s["rms_position_error_m"],
        "reference_rms_position_error_m": runs["reference"][0].summary["rms_position_error_m"],
        "frames": s.get("frames"),
        "frames_dropped": s.get("frames_dropped"),
        "peak_rss_mb": round(max(r.peak_rss_mb for r in fast), 1),
        "sim_seconds": args.duration, "repeats": max(1, args.repeats),
        "load_average": {"before": load_before, "after": load_average()},
        "goals": {"realtime_factor": ">= 35", "latency_ms_p99": "<= 3", "peak_rss_mb": "<= 200"},
    })
