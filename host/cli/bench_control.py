"""``host bench control``: the paper scenario's real-time factor, the step's cost, memory.

Three variants of ``host run --sim --scenario paper --feedback state``, run in turn in each of
``--repeats`` rounds (interleaved, so the machine's noise falls on all alike), as a user runs
them (subprocesses, no progress output):

* ``compiled``: the default: the compiled plant step and CSV formatter (``make setup``);
* ``reference``: the same run on the pure-Python paths (``SIM_NATIVE=0 HOST_NATIVE=0``): the
  reference the speed-up is a ratio against, round by round, and whose results must agree
  (``max_result_difference``, over the summary's numbers);
* ``firmware_model``: ``--firmware model``: the real C firmware core behind the simulated wire.

Also the controller's and the plant's step alone (µs per call, median of interleaved batches).
Reported: median with min–max of each, the children's peak RSS, the load average, and the loop
thread's CPU time per step (`step_cpu_us`, `cpu_realtime_factor`: what the loop reaches with a core to
itself; the wall-clock real-time factor on a shared machine is lower).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time


from host.cli import count, positive


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--repeats", type=count(1, 1000), default=3, help="rounds of interleaved runs (median taken; >= 3)")
    p.add_argument("--duration", type=positive(86400.0, "s"), default=20.0, help="simulated seconds per run (default 20)")


def _batch_us(fn, calls: int) -> float:
    t0 = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - t0) / calls * 1e6


def _micro(repeats: int) -> dict:
    import numpy as np

    from host.control import load_gains, make_controller
    from host.control.base import ControlInput
    from host.model import load_profile
    from host.trajectory import Trajectory, TrajectoryConfig
    from sim.plant import PaperDisturbance, Plant

    profile = load_profile("paper")
    ctrl = make_controller("tde-asmc", profile.geometry, load_gains("paper"), 1e-3)
    ref = Trajectory(TrajectoryConfig("paper_circle", 2.0, 2.0)).sample(1.0)
    x = ControlInput(1.0, (1.9, 0.1, 1.6), (1.9, 1.0), (0.1, 1.9, 1.0), (0.01, -0.02, 0.0), ref)  # as the loop gives it

    def controller_step() -> None:
        out = ctrl.step(x)
        ctrl.applied(out.torque_nm, False)

    compiled = Plant(profile, np.array([1.0, 0.0, 0.0]), disturbance=PaperDisturbance(), native=None)
    python = Plant(profile, np.array([1.0, 0.0, 0.0]), disturbance=PaperDisturbance(), native=False)
    duty = (0.1, 0.12)
    steps = {"controller": controller_step,
             "plant": lambda: compiled.advance(compiled.t_s + 1e-3, duty),
             "plant_python": lambda: python.advance(python.t_s + 1e-3, duty)}
    samples: dict[str, list[float]] = {k: [] for k in steps}
    for _ in range(max(3, repeats)):
        for name, fn in steps.items():  # interleaved batches
            samples[name].append(_batch_us(fn, 2000))
    med = {k: statistics.median(v) for k, v in samples.items()}
    return {"controller_step_us": round(med["controller"], 2), "plant_step_us": round(med["plant"], 2),
            "plant_step_python_us": round(med["plant_python"], 2),
            "plant_speedup": round(med["plant_python"] / med["plant"], 2), "plant_compiled": compiled.native}


def _max_difference(a: dict, b: dict) -> float:
    """Largest |a − b| over the summary's numbers that do not depend on the wall clock."""
    worst = 0.0
    for key, va in a.items():
        if key.startswith(("host_ms", "realtime", "deadlines", "loop_cpu")) or isinstance(va, bool) \
                or not isinstance(va, (int, float)) or not isinstance(b.get(key), (int, float)):
            continue
        vb = b[key]
        if math.isnan(va) and math.isnan(vb):
            continue
        worst = max(worst, abs(va - vb))
    return worst


def run(args: argparse.Namespace) -> dict:
    from host.cli.bench_runs import Variant, interleaved, judge, load_average, spread

    paper = ["--scenario", "paper", "--feedback", "state"]
    variants = [Variant("compiled", paper), Variant("reference", paper, {"SIM_NATIVE": "0", "HOST_NATIVE": "0"}),
                Variant("firmware_model", paper + ["--firmware", "model"])]
    load_before = load_average()
    micro = _micro(args.repeats)
    runs = interleaved(variants, args.duration, args.repeats)
    rtf = {name: [r.summary["realtime_factor"] for r in rs] for name, rs in runs.items()}
    # the loop thread's CPU time per step: the step's cost whatever else the machine runs
    cpu_us = {name: [r.summary["loop_cpu_s"] / r.summary["steps"] * 1e6 for r in rs] for name, rs in runs.items()}
    cpu_ratio = [b / a for a, b in zip(cpu_us["compiled"], cpu_us["reference"])]
    period_us = runs["compiled"][0].summary["period_s"] * 1e6
    ratios = [a / b for a, b in zip(rtf["compiled"], rtf["reference"])]
    fast, ref = spread(rtf["compiled"]), spread(rtf["reference"])
    fw = spread(rtf["firmware_model"])
    return judge({
        "realtime_factor": fast["median"], "realtime_factor_min": fast["min"], "realtime_factor_max": fast["max"],
        "realtime_factor_runs": fast["runs"],
        "step_us": round(period_us / fast["median"], 2),  # the whole step: loop, plant, logging
        "reference_realtime_factor": ref["median"], "reference_realtime_factor_runs": ref["runs"],
        "speedup_vs_reference": spread(ratios)["median"], "speedup_vs_reference_runs": spread(ratios)["runs"],
        "firmware_model_realtime_factor": fw["median"], "firmware_model_realtime_factor_min": fw["min"],
        "firmware_model_realtime_factor_max": fw["max"], "firmware_model_step_us": round(period_us / fw["median"], 2),
        "step_cpu_us": spread(cpu_us["compiled"])["median"], "step_cpu_us_runs": spread(cpu_us["compiled"])["runs"],
        "reference_step_cpu_us": spread(cpu_us["reference"])["median"],
        "firmware_model_step_cpu_us": spread(cpu_us["firmware_model"])["median"],
        "cpu_speedup_vs_reference": spread(cpu_ratio)["median"], "cpu_speedup_vs_reference_runs": spread(cpu_ratio)["runs"],
        # the real-time factor the loop reaches with a core to itself (1 / CPU per simulated second)
        "cpu_realtime_factor": round(period_us / spread(cpu_us["compiled"])["median"], 2),
        "firmware_model_cpu_realtime_factor": round(period_us / spread(cpu_us["firmware_model"])["median"], 2),
        "max_result_difference": _max_difference(runs["compiled"][0].summary, runs["reference"][0].summary),
        "peak_rss_mb": round(max(r.peak_rss_mb for rs in runs.values() for r in rs), 1),
        **micro,
        "sim_seconds": args.duration, "repeats": max(1, args.repeats),
        "load_average": {"before": load_before, "after": load_average()},
        "goals": {"realtime_factor": ">= 30", "firmware_model_realtime_factor": ">= 15",
                  "controller_step_us": "<= 20", "max_result_difference": "<= 1e-12", "peak_rss_mb": "<= 200"},
    })
