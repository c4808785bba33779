"""``host bench vision``: tracker and acquisition against the tutorial pipeline, same run.

Frames come from the software camera (bench geometry, noise, blur, lighting gradient and
shadow, JPEG, motion blur) along a figure-eight over the table. Every timing is the median
per frame; each frame is freshly copied before each timed call so every contender starts
from the same cache state, and the three passes (tracking, acquisition, reference) run over
the same chunk of frames in turn. OpenCV runs single-threaded (``--threads``) so the ratios
compare the algorithms, not the core count.

Accuracy is against ground truth. ``rms_px`` / ``reference_rms_px`` are the patch-centre
errors on the scene without look-alike objects (the reference would otherwise lock onto
the largest look-alike, see ``reference_correct_with_lookalikes``); ``heading_rms_deg`` and
``position_rms_mm`` are the floor pose errors of the tracker; the ``*_lookalikes`` keys
repeat the tracker's figures on the default scene with look-alikes.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

import numpy as np

from host.cli import count

CHUNK = 30  # frames rendered ahead of the timed passes (bounded memory)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--frames", type=count(1, 1_000_000), default=300, help="frames per scene (default 300)")
    parser.add_argument("--seed", type=count(0, 2**32 - 1), default=1)
    parser.add_argument("--threads", type=count(1, 256), default=1, help="OpenCV threads (default 1: per-core comparison)")
    parser.add_argument("--no-720p", action="store_true", help="skip the 1280x720 figures")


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
    robot = cfg.markers.robots[0]
    dt = 1.0 / cfg.fps
    track_s, acq_s, ref_s = [], [], []
    px, ref_px, head, pos = [], [], [], []
    ref_correct = 0
    confident = 0
    for start in range(0, n, CHUNK):
        frames = []
        for k in range(start, min(n, start + CHUNK)):
            pose, vel = _trajectory(k * dt)
            frames.append(renderer.render(k * dt, {"robot": pose}, k, {"robot": vel}, reference_poses={"robot": pose}))
        # pass 1: tracking (the loop's per-frame cost), state carried across frames
        results = []
        for f in frames:
            img = f.image.copy()
            t0 = time.perf_counter()
            res = tracker.update(img, f.capture_time_s)
            track_s.append(time.perf_counter() - t0)
            results.append(res)
        # pass 2: acquisition (what a lost frame costs)
        for f in frames:
            img = f.image.copy()
            t0 = time.perf_counter()
            tracker.acquire(img)
            acq_s.append(time.perf_counter() - t0)
        # pass 3: the tutorial reference
        refs = []
        for f in frames:
            img = f.image.copy()
            t0 = time.perf_counter()
            refs.append(reference_track(img, robot))
            ref_s.append(time.perf_counter() - t0)
        for f, res, ref in zip(frames, results, refs):
            tp = f.truth["patch_px"]["robot"]
            truth_uv = [tp["front"], tp["rear"]]
            if res.found and res.confidence >= 0.5 and res.rear is not None:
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
    return {
        "track_ms": 1000 * float(np.median(track_s)),
        "acquire_ms": 1000 * float(np.median(acq_s)),
        "reference_ms": 1000 * float(np.median(ref_s)),
        "rms_px": rms(px),
        "reference_rms_px": rms(ref_px),
        "heading_rms_deg": rms(head),
        "position_rms_mm": rms(pos),
        "confident_fraction": confident / n,
        "reference_correct": ref_correct / n,
    }


def run(args: argparse.Namespace) -> dict:
    import cv2

    from host.vision import BENCH_CAMERA_720P_YAML, BENCH_FLOOR_YAML
    from host.vision.geometry import load_camera_model
    from sim.camera import load_software_camera_config

    threads_before = cv2.getNumThreads()
    cv2.setNumThreads(max(1, int(args.threads)))
    try:
        base = load_software_camera_config(drop_probability=0.0)
        clean = base.with_(distractors=())
        n = max(30, int(args.frames))
        a = _scene(clean, n, args.seed, measure_reference=True)
        b = _scene(base, n, args.seed + 1, measure_reference=False)
        render_fps = _render_fps(base.with_(drop_probability=0.0), n, args.seed)
        out: dict[str, Any] = {
            "acquire_ms": round(a["acquire_ms"], 4),
            "track_ms": round(a["track_ms"], 4),
            "reference_ms": round(a["reference_ms"], 4),
            "acquire_speedup": round(a["reference_ms"] / a["acquire_ms"], 2),
            "track_speedup": round(a["reference_ms"] / a["track_ms"], 2),
            "rms_px": round(a["rms_px"], 4),
            "reference_rms_px": round(a["reference_rms_px"], 4),
            "heading_rms_deg": round(a["heading_rms_deg"], 4),
            "position_rms_mm": round(a["position_rms_mm"], 4),
            "render_fps": round(render_fps, 1),
            "confident_fraction": round(a["confident_fraction"], 4),
            "rms_px_lookalikes": round(b["rms_px"], 4),
            "heading_rms_deg_lookalikes": round(b["heading_rms_deg"], 4),
            "confident_fraction_lookalikes": round(b["confident_fraction"], 4),
            "reference_correct_with_lookalikes": round(b["reference_correct"], 4),
            "track_speedup_lookalikes": round(b["reference_ms"] / b["track_ms"], 2),
        }
        if not args.no_720p:
            cam720 = load_camera_model(BENCH_CAMERA_720P_YAML, BENCH_FLOOR_YAML)
            c = _scene(clean.with_(camera=cam720), max(30, n // 2), args.seed + 2, measure_reference=True)
            out.update(
                {
                    "acquire_ms_1280x720": round(c["acquire_ms"], 4),
                    "track_ms_1280x720": round(c["track_ms"], 4),
                    "reference_ms_1280x720": round(c["reference_ms"], 4),
                    "acquire_speedup_1280x720": round(c["reference_ms"] / c["acquire_ms"], 2),
                    "track_speedup_1280x720": round(c["reference_ms"] / c["track_ms"], 2),
                    "rms_px_1280x720": round(c["rms_px"], 4),
                    "reference_rms_px_1280x720": round(c["reference_rms_px"], 4),
                }
            )
        out.update(
            {
                "frames": n,
                "opencv_threads": max(1, int(args.threads)),
                "opencv": cv2.__version__,
                # judged by host bench (check_goals): goals_met, goals_missed, exit 4 on a miss
                "goals": {"track_speedup": ">= 10", "acquire_speedup": ">= 5", "rms_px": "<= 0.25",
                          "heading_rms_deg": "<= 0.5", "render_fps": ">= 500"},
                "goals_missed": [] if out["rms_px"] <= out["reference_rms_px"] else
                [f"rms_px = {out['rms_px']} (goal <= reference_rms_px = {out['reference_rms_px']})"],
            }
        )
        return out
    finally:
        cv2.setNumThreads(threads_before)
