"""``host bench sim``: the vision-in-the-loop sim's real-time factor and the host's per-frame latency.

Runs ``host run --sim`` on the bench scenario (640×480 at 30 Hz, tracker + EKF + TDE-ASMC +
link in the loop) in a subprocess, as a user would. ``latency_ms_*`` here is the host's own
work per frame on the wall clock: from the frame's arrival (after decoding/rendering) to the
command bytes written. The camera's own latency (60 ms in the sim) is in the run's summary.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile

from host.cli import count, positive


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=positive(86400.0, "s"), default=30.0, help="simulated seconds (default 30)")
    p.add_argument("--firmware", default=None, help="pass --firmware to host run (model or avr)")
    p.add_argument("--repeats", type=count(1, 1000), default=3, help="runs; medians are reported (the machine is noisy)")


def _one_run(args: argparse.Namespace) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        argv = [sys.executable, "-m", "host.cli", "run", "--sim", "--scenario", "bench", "--feedback", "vision",
                "--duration", str(args.duration), "--json", "--log", f"{tmp}/run"]
        if args.firmware:
            argv += ["--firmware", args.firmware]
        out = subprocess.run(argv, capture_output=True, text=True)
    if out.returncode != 0:
        from host.cli import CliError

        raise CliError(f"the sim run failed: {out.stderr.strip().splitlines()[-1] if out.stderr.strip() else out.returncode}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def run(args: argparse.Namespace) -> dict:
    import statistics

    runs = [_one_run(args) for _ in range(max(1, args.repeats))]
    med = lambda key: statistics.median(r[key] for r in runs)  # noqa: E731
    s = runs[0]  # the runs are deterministic: only the timings differ
    return {
        "realtime_factor": round(med("realtime_factor"), 2),
        "realtime_factor_runs": [round(r["realtime_factor"], 2) for r in runs],
        "latency_ms_p50": round(med("host_ms_p50"), 3),
        "latency_ms_p99": round(med("host_ms_p99"), 3),
        "vision_ms_p50": round(s.get("vision_ms_p50", float("nan")), 3),
        "capture_to_command_ms_p50": round(s.get("latency_ms_p50", float("nan")), 1),
        "rms_position_error_m": s["rms_position_error_m"],
        "frames": s.get("frames"),
        "frames_dropped": s.get("frames_dropped"),
        "goals": {"realtime_factor": ">= 20", "latency_ms_p99": "<= 3"},
    }
