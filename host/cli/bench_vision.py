"""``host bench vision``: tracker and acquisition against the tutorial pipeline, same run.

Frames come from the software camera (bench geometry, noise, blur, lighting gradient and
shadow, JPEG, motion blur) along a figure-eight over the table. Every timing is the median
per frame; each frame is freshly copied before each timed call.

**Cold (the headline, ``track_speedup``, ``acquire_speedup``)**: per frame the reference,
the tracker and the acquisition run in turn on that frame, so each starts with its code
and data evicted by the others' full-frame work — as in the loop, where the tracker runs
between rendering, the estimator and the controller. **Warm (``*_warm``)**: the three
passes each run over a chunk of 30 frames in a row (the tracker's best case).
OpenCV runs single-threaded (``--threads``) so the ratios compare the algorithms, not the
core count. ``--runs N`` repeats everything and reports the medians, with min-max of the
speed-ups (``*_min``, ``*_max``).

Accuracy is against ground truth. ``rms_px`` / ``reference_rms_px`` are the patch-centre
errors on the scene without look-alike objects (the reference would otherwise lock onto
the largest look-alike, see ``reference_correct_with_lookalikes``); ``heading_rms_deg`` and
``position_rms_mm`` are the floor pose errors of the tracker; the ``*_lookalikes`` keys
repeat the tracker's figures on the default scene with look-alikes.

Goals (``goals_met``, ``misses``; exit status 4 when missed): cold track speed-up >= 10,
cold acquisition speed-up >= 5, rms_px <= 0.25 and not above the reference's,
heading_rms_deg <= 0.5, render_fps >= 500.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

import numpy as np

CHUNK = 30  # frames rendered ahead of the timed passes (bounded memory)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--frames", type=int, default=300, help="frames per scene (default 300)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--threads", type=int, default=1, help="OpenCV threads (default 1: per-core comparison)")
    parser.add_argument("--no-720p", action="store_true", help="skip the 1280x720 figures")
    parser.add_argument("--runs", type=int, default=5, help="repeat and report medians (default 5)")


def _trajectory(t: float) -> tuple[Any, tuple[float, float, float]]:
    from host.interfaces import Pose2D

    w = 0.5  # figure-eight across most of the table, up to ~0.35 m/s
    x, y = 0.75 * math.sin(w * t), 0.45 * math.sin(2 * w * t)
    dx, dy = 0.75 * w * math.cos(w * t), 0.9 * w * math.cos(2 * w * t)
    ddx, ddy = -0.75 * w * w * math.sin(w * t), -1.8 * w * w * math.sin(2 * w * t)
    th = math.atan2(dy, dx)
    om = (dx * ddy - dy * ddx) / max(dx * dx + dy * dy, 1e-9)
    return Pose2D(x, y, th), (dx, dy, om)


def _render_fps(cfg, n: int, seed: int) -> float:
    from host.clock import VirtualClock
    from sim.camera import SoftwareCamera

    clock = VirtualClock()
    cam = SoftwareCamera(cfg, clock, lambda t: {"robot": _trajectory(t)[0]}, seed=seed)
    dt = 1.0 / cfg.fps
    times = []
    for k in range(n):
        t0 = time.perf_counter()
        clock.sleep_until((k + 1) * dt)
        frame = cam.read()
        t1 = time.perf_counter()
        if frame is not None:
            times.append(t1 - t0)
    return 1.0 / float(np.median(times))


def _scene(cfg, n: int, seed: int, measure_reference: bool) -> dict[str, Any]:
    """Time and score tracker, acquisition and reference over ``n`` frames of one scene."""
    from host.vision.localiser import Localiser
    from host.vision.reference import reference_track
    from sim.camera import MarkerRenderer

    renderer = MarkerRenderer(cfg, seed=seed)
    loc = Localiser(cfg.camera, cfg.markers)
    tracker = loc.trackers[0]
    warm_tracker = Localiser(cfg.camera, cfg.markers).trackers[0]
    robot = cfg.markers.robots[0]
    dt = 1.0 / cfg.fps
    track_s, acq_s, ref_s = [], [], []
    track_w, acq_w, ref_w = [], [], []
    px, ref_px, head, pos = [], [], [], []
    ref_correct = 0
    confident = 0
    clock = time.perf_counter
    for start in range(0, n, CHUNK):
        frames = []
        for k in range(start, min(n, start + CHUNK)):
            pose, vel = _trajectory(k * dt)
            frames.append(renderer.render(k * dt, {"robot": pose}, k, {"robot": vel}, reference_poses={"robot": pose}))
        # cold: per frame reference, tracker, acquisition in turn (the loop's situation)
        results, refs = [], []
        for f in frames:
            img = f.image.copy()
            t0 = clock()
            ref = reference_track(img, robot)
            ref_s.append(clock() - t0)
            refs.append(ref)
            img = f.image.copy()
            t0 = clock()
            res = tracker.update(img, f.capture_time_s)
            track_s.append(clock() - t0)
            results.append(res)
            img = f.image.copy()
            t0 = clock()
            tracker.acquire(img)
            acq_s.append(clock() - t0)
        # warm: each over the chunk in a row
        for f in frames:
            img = f.image.copy()
            t0 = clock()
            warm_tracker.update(img, f.capture_time_s)
            track_w.append(clock() - t0)
        for f in frames:
            img = f.image.copy()
            t0 = clock()
            warm_tracker.acquire(img)
            acq_w.append(clock() - t0)
        for f in frames:
            img = f.image.copy()
            t0 = clock()
            reference_track(img, robot)
            ref_w.append(clock() - t0)
        for f, res, ref in zip(frames, results, refs):
            tp = f.truth["patch_px"]["robot"]
            truth_uv = [tp["front"], tp["rear"]]
            if res.found and res.confidence >= 0.5 and res.rear is not None and res.front is not None:
                confident += 1
                for o, t in zip((res.front, res.rear), truth_uv):
                    px.append(math.hypot(o.uv_px[0] - t[0], o.uv_px[1] - t[1]))
                loc_res = loc.to_floor(robot, res, f.capture_time_s)
                p, tr = loc_res.measurement.pose, f.truth["poses"]["robot"]
                head.append(math.degrees(math.atan2(math.sin(p.theta_rad - tr.theta_rad), math.cos(p.theta_rad - tr.theta_rad))))
                pos.append(1000 * math.hypot(p.x_m - tr.x_m, p.y_m - tr.y_m))
            errs = [math.hypot(b.uv_px[0] - t[0], b.uv_px[1] - t[1]) for b, t in zip(ref, truth_uv) if b is not None]
            if len(errs) == 2 and max(errs) < 3.0:
                ref_correct += 1
            if measure_reference:
                ref_px += errs
    rms = lambda a: float(np.sqrt(np.mean(np.square(a)))) if a else float("nan")  # noqa: E731
    med = lambda a: 1000 * float(np.median(a))  # noqa: E731
    return {
        "track_ms": med(track_s),
        "acquire_ms": med(acq_s),
        "reference_ms": med(ref_s),
        "track_ms_warm": med(track_w),
        "acquire_ms_warm": med(acq_w),
        "reference_ms_warm": med(ref_w),
        "rms_px": rms(px),
        "reference_rms_px": rms(ref_px),
        "heading_rms_deg": rms(head),
        "position_rms_mm": rms(pos),
        "confident_fraction": confident / n,
        "reference_correct": ref_correct / n,
    }


def _one_run(args: argparse.Namespace, run_index: int) -> dict[str, float]:
    from host.vision import BENCH_CAMERA_720P_YAML, BENCH_FLOOR_YAML
    from host.vision.geometry import load_camera_model
    from sim.camera import load_software_camera_config

    base = load_software_camera_config(drop_probability=0.0)
    clean = base.with_(distractors=())
    n = max(30, int(args.frames))
    seed = args.seed + 10 * run_index
    a = _scene(clean, n, seed, measure_reference=True)
    b = _scene(base, n, seed + 1, measure_reference=False)
    render_fps = _render_fps(base.with_(drop_probability=0.0), n, seed)
    out: dict[str, float] = {
        "acquire_ms": a["acquire_ms"],
        "track_ms": a["track_ms"],
        "reference_ms": a["reference_ms"],
        "acquire_speedup": a["reference_ms"] / a["acquire_ms"],
        "track_speedup": a["reference_ms"] / a["track_ms"],
        "acquire_ms_warm": a["acquire_ms_warm"],
        "track_ms_warm": a["track_ms_warm"],
        "reference_ms_warm": a["reference_ms_warm"],
        "acquire_speedup_warm": a["reference_ms_warm"] / a["acquire_ms_warm"],
        "track_speedup_warm": a["reference_ms_warm"] / a["track_ms_warm"],
        "rms_px": a["rms_px"],
        "reference_rms_px": a["reference_rms_px"],
        "heading_rms_deg": a["heading_rms_deg"],
        "position_rms_mm": a["position_rms_mm"],
        "render_fps": render_fps,
        "confident_fraction": a["confident_fraction"],
        "rms_px_lookalikes": b["rms_px"],
        "heading_rms_deg_lookalikes": b["heading_rms_deg"],
        "confident_fraction_lookalikes": b["confident_fraction"],
        "reference_correct_with_lookalikes": b["reference_correct"],
        "track_speedup_lookalikes": b["reference_ms"] / b["track_ms"],
    }
    if not args.no_720p:
        cam720 = load_camera_model(BENCH_CAMERA_720P_YAML, BENCH_FLOOR_YAML)
        c = _scene(clean.with_(camera=cam720), max(30, n // 2), seed + 2, measure_reference=True)
        out.update(
            {
                "acquire_ms_1280x720": c["acquire_ms"],
                "track_ms_1280x720": c["track_ms"],
                "reference_ms_1280x720": c["reference_ms"],
                "acquire_speedup_1280x720": c["reference_ms"] / c["acquire_ms"],
                "track_speedup_1280x720": c["reference_ms"] / c["track_ms"],
                "rms_px_1280x720": c["rms_px"],
                "reference_rms_px_1280x720": c["reference_rms_px"],
            }
        )
    return out


GOALS = (
    ("track_speedup", ">=", 10.0),
    ("acquire_speedup", ">=", 5.0),
    ("rms_px", "<=", 0.25),
    ("heading_rms_deg", "<=", 0.5),
    ("render_fps", ">=", 500.0),
)


def goal_misses(out: dict[str, Any]) -> list[str]:
    """The goals a result misses, each as 'key value < goal' (empty: all met)."""
    misses = []
    for key, op, goal in GOALS:
        v = out.get(key)
        ok = v is not None and math.isfinite(v) and (v >= goal if op == ">=" else v <= goal)
        if not ok:
            misses.append(f"{key} {v} {'<' if op == '>=' else '>'} {goal}")
    if not out["rms_px"] <= out["reference_rms_px"]:
        misses.append(f"rms_px {out['rms_px']} > reference_rms_px {out['reference_rms_px']}")
    return misses


def run(args: argparse.Namespace) -> dict:
    import os

    import cv2

    threads_before = cv2.getNumThreads()
    cv2.setNumThreads(max(1, int(args.threads)))
    try:
        runs = [_one_run(args, i) for i in range(max(1, int(args.runs)))]
    finally:
        cv2.setNumThreads(threads_before)
    out: dict[str, Any] = {}
    for key in runs[0]:
        vals = [r[key] for r in runs]
        out[key] = round(float(np.median(vals)), 4)
        if key.endswith("_speedup") or key.endswith("_speedup_warm"):
            out[key + "_min"] = round(float(min(vals)), 2)
            out[key + "_max"] = round(float(max(vals)), 2)
    misses = goal_misses(out)
    out.update(
        {
            "frames": max(30, int(args.frames)),
            "runs": len(runs),
            "opencv_threads": max(1, int(args.threads)),
            "opencv": cv2.__version__,
            "load_average": round(os.getloadavg()[0], 2),
            "goals_met": not misses,
            "misses": misses,
        }
    )
    return out
