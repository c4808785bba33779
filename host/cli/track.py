"""``host track VIDEO``: run the tracker over a video or image sequence, write a CSV.

Columns: ``frame, t_s, u_px, v_px, found, confidence, area_px, state`` (plus ``robot``
when the marker file lists several; ``discs`` for a two-disc marker: 2, or 1 for the
one-disc fallback), and with ``--calibration`` + ``--floor`` also ``x_m, y_m`` and, for a
two-patch marker, ``theta_rad``. ``state`` is ``tracking``, ``reacquired`` (found by a
whole-frame search after the target was lost) or ``lost``. A position is written only when
the tracker trusts it (confidence >= 0.5): a freshly (re-)acquired target is confirmed on
the next frame first. ``--at U,V`` seeds the target (the first lock must be within 25 px
of it), ``--roi X,Y,W,H`` limits every search to that region, ``--start-frame`` /
``--end-frame`` choose the frames (0-based, end exclusive). ``--json`` prints ``frames``,
``found``, ``ms_per_frame`` (tracking only) and ``ms_per_frame_total`` (with decoding) as
the last stdout line.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("track", help="track a colour marker in a video or image sequence, write a CSV")
    p.add_argument("video", metavar="VIDEO", help="video file, image directory or glob ('frames/*.png')")
    p.add_argument("--csv", required=True, metavar="OUT", help="per-frame results")
    p.add_argument("--calibration", metavar="CAMERA_YAML", help="intrinsics (ROS camera_info) for floor coordinates")
    p.add_argument("--floor", metavar="FLOOR_YAML", help="floor pose (with --calibration)")
    p.add_argument("--markers", metavar="MARKER_YAML", help="marker file (default: the bench robot's two-patch marker)")
    colour = p.add_mutually_exclusive_group()
    colour.add_argument("--hsv", nargs=2, metavar=("H,S,V", "H,S,V"), help="single-colour target: HSV low and high (OpenCV: H 0..179)")
    colour.add_argument("--bgr", nargs=2, metavar=("B,G,R", "B,G,R"), help="single-colour target: BGR low and high")
    p.add_argument("--radius-m", type=float, default=0.0, help="single-colour target radius in metres (enables size checks)")
    p.add_argument("--height-m", type=float, default=0.0, help="single-colour target height above the floor in metres")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate for image sequences (t_s = frame / fps)")
    p.add_argument("--at", metavar="U,V", help="seed: the target's pixel in the first frame tracked (what you would click)")
    p.add_argument("--roi", metavar="X,Y,W,H", help="search only inside this pixel region")
    p.add_argument("--start-frame", type=int, default=0, metavar="N", help="first frame to track (0-based)")
    p.add_argument("--end-frame", type=int, default=None, metavar="N", help="stop before this frame")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    return p


def _triple(text: str, what: str) -> tuple[int, int, int]:
    from host.cli import CliError

    try:
        vals = tuple(int(round(float(v))) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3:
        raise CliError(f"{what} '{text}' must be three comma-separated numbers")
    return vals  # type: ignore[return-value]


def _numbers(text: str, what: str, n: int) -> tuple[float, ...]:
    from host.cli import CliError

    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise CliError(f"{what} '{text}' must be {n} comma-separated numbers (pixels)")
    return vals


TRUST = 0.5  # below this the position is not written (the loop treats it as lost too)


class _States:
    """Per robot: ``tracking``; ``reacquired`` on the first trusted frame after a loss; ``lost``."""

    def __init__(self) -> None:
        self._locked: set[str] = set()  # robots found at least once
        self._prev: dict[str, bool] = {}  # robot -> the previous frame had a position

    def __call__(self, found: bool, robot: str) -> str:
        before = self._prev.get(robot)
        self._prev[robot] = found
        if not found:
            return "lost"
        if robot in self._locked and before is False:
            return "reacquired"
        self._locked.add(robot)
        return "tracking"


def run(args: argparse.Namespace) -> int:
    from host.cli import CliError
    from host.interfaces import EndOfStream
    from host.vision import BENCH_MARKER_YAML
    from host.vision.geometry import load_camera_model
    from host.vision.localiser import Localiser
    from host.vision.marker import HsvBounds, MarkerSet, single_colour_target
    from host.vision.sources import CameraSourceConfig, open_camera

    if bool(args.calibration) != bool(args.floor):
        raise CliError("floor coordinates need both --calibration CAMERA_YAML and --floor FLOOR_YAML")
    model = load_camera_model(Path(args.calibration), Path(args.floor)) if args.calibration else None
    if args.hsv or args.bgr:
        space, pair = ("hsv", args.hsv) if args.hsv else ("bgr", args.bgr)
        lo, hi = (_triple(v, f"--{space}") for v in pair)
        markers = single_colour_target(HsvBounds(lo, hi, space), height_m=args.height_m, radius_m=args.radius_m)
    else:
        markers = MarkerSet.load(Path(args.markers) if args.markers else BENCH_MARKER_YAML)
    two = any(r.rear is not None for r in markers.robots)
    several = len(markers.robots) > 1
    from host.vision.tracker import TrackerConfig

    seed = _numbers(args.at, "--at", 2) if args.at else None
    roi = None
    if args.roi:
        x, y, w, h = (int(round(v)) for v in _numbers(args.roi, "--roi", 4))
        if w < 8 or h < 8 or x < 0 or y < 0:
            raise CliError(f"--roi {args.roi}: the region must start inside the image and be at least 8x8 pixels")
        roi = (x, y, w, h)
    if args.start_frame < 0 or (args.end_frame is not None and args.end_frame <= args.start_frame):
        raise CliError("--start-frame must be >= 0 and --end-frame greater than it")
    if seed is not None and roi is not None and not (roi[0] <= seed[0] < roi[0] + roi[2] and roi[1] <= seed[1] < roi[1] + roi[3]):
        raise CliError(f"--at {args.at} is outside --roi {args.roi}")
    # without geometry the expected patch sizes are unknown: colour, shape and what is
    # learned of the target once found decide
    loc = Localiser(model, markers, TrackerConfig(seed_px=seed, roi_px=roi))

    cam = open_camera(args.video, CameraSourceConfig(sequence_fps=args.fps))
    fields = (["robot"] if several else []) + ["frame", "t_s", "u_px", "v_px", "found", "confidence", "area_px", "state"]
    fields += ["discs"] if two else []
    if model is not None:
        fields += ["x_m", "y_m"] + (["theta_rad"] if two else [])
    n_frames = n_found = 0
    states = _States()
    track_s = 0.0
    t_start = time.perf_counter()
    out = Path(args.csv)
    with out.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(fields)
        try:
            while True:
                try:
                    frame = cam.read()
                except EndOfStream:
                    break
                if frame is None:
                    continue
                if frame.index < args.start_frame:
                    continue
                if args.end_frame is not None and frame.index >= args.end_frame:
                    break
                if roi is not None and (roi[0] + roi[2] > frame.image.shape[1] or roi[1] + roi[3] > frame.image.shape[0]):
                    raise CliError(f"--roi {args.roi} does not fit in the {frame.image.shape[1]}x{frame.image.shape[0]} frames")
                t0 = time.perf_counter()
                results = loc.localise(frame.image, frame.capture_time_s)
                track_s += time.perf_counter() - t0
                n_frames += 1
                for res in results:
                    m, tr = res.measurement, res.track
                    found = tr.found and m.confidence >= TRUST and (m.pose is not None or model is None)
                    n_found += int(found)
                    uv = tr.centre_px if found else None
                    area = tr.area_px if found else None
                    row = ([m.robot] if several else []) + [
                        frame.index,
                        f"{frame.capture_time_s:.6f}",
                        f"{uv[0]:.3f}" if uv else "",
                        f"{uv[1]:.3f}" if uv else "",
                        int(found),
                        f"{m.confidence:.3f}",
                        f"{area:.1f}" if area is not None else "",
                        states(found, m.robot),
                    ]
                    if two:
                        row.append((1 if tr.one_disc else 2) if found else "")
                    if model is not None:
                        p = m.pose if found else None
                        row += [f"{p.x_m:.5f}" if p else "", f"{p.y_m:.5f}" if p else ""]
                        if two:
                            row.append(f"{p.theta_rad:.5f}" if p and not math.isnan(p.theta_rad) else "")
                    writer.writerow(row)
        finally:
            cam.close()
    total_s = time.perf_counter() - t_start
    if n_frames == 0:
        raise CliError(f"no frames could be read from '{args.video}'")
    summary = {
        "frames": n_frames,
        "found": n_found,
        "ms_per_frame": round(1000 * track_s / n_frames, 4),
        "ms_per_frame_total": round(1000 * total_s / n_frames, 4),
        "csv": str(out),
    }
    print(f"{n_frames} frames, marker found in {n_found} ({n_found / max(1, n_frames * len(markers.robots)):.0%}); "
          f"{summary['ms_per_frame']:.3f} ms/frame tracking, {summary['ms_per_frame_total']:.3f} ms/frame with decoding; wrote {out}")
    if args.json:
        print(json.dumps(summary))
    return 0
