"""``host bench control``: controller and plant step time, and the paper scenario's real-time factor.

Step times are medians over batches (µs per call); the reference for the plant is the same
RK4 on numpy 2-vectors (the obvious implementation), so ``plant_speedup`` is a same-run ratio.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

import numpy as np

from host.cli import count, positive


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--repeats", type=count(1, 1000), default=7, help="batches per timing (median taken)")
    p.add_argument("--duration", type=positive(86400.0, "s"), default=20.0, help="simulated seconds for the real-time factor")


def _median_us(fn, calls: int, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / calls * 1e6)
    return statistics.median(samples)


def run(args: argparse.Namespace) -> dict:
    from host.control import load_gains, make_controller
    from host.control.base import ControlInput
    from host.model import load_profile
    from host.trajectory import Trajectory, TrajectoryConfig
    from sim.plant import PaperDisturbance, Plant

    profile = load_profile("paper")
    gains = load_gains("paper")
    ctrl = make_controller("tde-asmc", profile.geometry, gains, 1e-3)
    traj = Trajectory(TrajectoryConfig("paper_circle", 2.0, 2.0))
    ref = traj.sample(1.0)
    x = ControlInput(1.0, np.array([1.9, 0.1, 1.6]), np.array([1.9, 1.0]), np.array([0.1, 1.9, 1.0]),
                     np.array([0.01, -0.02, 0.0]), ref)

    def controller_step() -> None:
        out = ctrl.step(x)
        ctrl.applied(out.torque_nm, False)

    plant = Plant(profile, np.array([1.0, 0.0, 0.0]), disturbance=PaperDisturbance())
    duty = np.array([0.1, 0.12])

    def plant_step() -> None:
        plant.advance(plant.t_s + 1e-3, duty)

    def reference_plant_step(state=[np.array([1.0, 0.0, 0.0]), np.zeros(2), 0.0]) -> None:
        q, nu, t = state
        h = 1e-3
        f = lambda tt, qq, nn: plant.derivatives(tt, qq, nn, duty)[:2]  # noqa: E731
        k1 = f(t, q, nu)
        k2 = f(t + h / 2, q + h / 2 * k1[0], nu + h / 2 * k1[1])
        k3 = f(t + h / 2, q + h / 2 * k2[0], nu + h / 2 * k2[1])
        k4 = f(t + h, q + h * k3[0], nu + h * k3[1])
        state[0] = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        state[1] = nu + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        state[2] = t + h

    controller_us = _median_us(controller_step, 2000, args.repeats)
    plant_us = _median_us(plant_step, 2000, args.repeats)
    reference_us = _median_us(reference_plant_step, 1000, args.repeats)

    # real-time factor of the whole run (loop, logging, metrics), as a user runs it
    import json
    import tempfile

    factors = []
    for _ in range(3):  # the machine is noisy: the median of three runs
        with tempfile.TemporaryDirectory() as tmp:
            out = subprocess.run([sys.executable, "-m", "host.cli", "run", "--sim", "--scenario", "paper",
                                  "--feedback", "state", "--duration", str(args.duration), "--json",
                                  "--log", f"{tmp}/run"], capture_output=True, text=True, check=True)
        factors.append(json.loads(out.stdout.strip().splitlines()[-1])["realtime_factor"])
    return {
        "controller_step_us": round(controller_us, 2),
        "plant_step_us": round(plant_us, 2),
        "reference_plant_step_us": round(reference_us, 2),
        "plant_speedup": round(reference_us / plant_us, 2),
        "realtime_factor": round(statistics.median(factors), 2),
        "realtime_factor_runs": [round(f, 2) for f in factors],
        "sim_seconds": args.duration,
        "goals": {"controller_step_us": "<= 20", "realtime_factor": ">= 20"},
    }
