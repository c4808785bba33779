"""``host track VIDEO``: run the tracker over a video or image sequence, write a CSV.

Columns: ``frame, t_s, u_px, v_px, found, confidence`` (plus ``robot`` when the marker file
lists several), and with ``--calibration`` + ``--floor`` also ``x_m, y_m`` and, for a
two-patch marker, ``theta_rad``. ``--json`` prints ``frames``, ``found``, ``ms_per_frame``
(tracking only) and ``ms_per_frame_total`` (with decoding) as the last stdout line.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from pathlib import Path

from host.cli import add_calibration_options, number, positive


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("track", help="track a colour marker in a video or image sequence, write a CSV")
    p.add_argument("video", metavar="VIDEO", help="video file, image directory or glob ('frames/*.png')")
    p.add_argument("-o", "--output", required=True, metavar="CSV", help="per-frame results (CSV file to write)")
    p.add_argument("--force", action="store_true", help="replace the CSV file if it exists")
    # floor coordinates need camera.yaml and floor.yaml; the marker default is the bench robot's
    add_calibration_options(p, ["camera.yaml", "floor.yaml", "markers.yaml"])
    colour = p.add_mutually_exclusive_group()
    colour.add_argument("--hsv", nargs=2, metavar=("H,S,V", "H,S,V"), help="single-colour target: HSV low and high (OpenCV: H 0..179)")
    colour.add_argument("--bgr", nargs=2, metavar=("B,G,R", "B,G,R"), help="single-colour target: BGR low and high")
    p.add_argument("--radius-m", type=number(0.0, 10.0, unit="m"), default=0.0, help="single-colour target radius in metres (enables size checks)")
    p.add_argument("--height-m", type=number(0.0, 10.0, unit="m"), default=0.0, help="single-colour target height above the floor in metres")
    p.add_argument("--fps", type=positive(10000.0, "fps"), default=30.0, help="frame rate for image sequences (t_s = frame / fps)")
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


def run(args: argparse.Namespace) -> int:
    from host.cli import CliError
    from host.interfaces import EndOfStream
    from host.vision import BENCH_MARKER_YAML
    from host.vision.geometry import load_camera_model
    from host.vision.localiser import Localiser
    from host.vision.marker import HsvBounds, MarkerSet, single_colour_target
    from host.vision.sources import CameraSourceConfig, open_camera

    from host.cli import calibration_file, refuse_overwrite

    refuse_overwrite(args.output, args.force)
    camera_yaml, floor_yaml = calibration_file(args, "camera.yaml"), calibration_file(args, "floor.yaml")
    if bool(camera_yaml) != bool(floor_yaml):
        raise CliError("floor coordinates need both --intrinsics FILE and --floor FILE (or --calibration DIR)")
    model = load_camera_model(camera_yaml, floor_yaml) if camera_yaml else None
    markers_yaml = calibration_file(args, "markers.yaml")
    if markers_yaml is not None and not markers_yaml.is_file() and not args.markers:
        markers_yaml = None  # a calibration folder without its own marker file: the bench robot's
    if args.hsv or args.bgr:
        space, pair = ("hsv", args.hsv) if args.hsv else ("bgr", args.bgr)
        lo, hi = (_triple(v, f"--{space}") for v in pair)
        markers = single_colour_target(HsvBounds(lo, hi, space), height_m=args.height_m, radius_m=args.radius_m)
    else:
        markers = MarkerSet.load(markers_yaml or BENCH_MARKER_YAML)
    two = any(r.rear is not None for r in markers.robots)
    several = len(markers.robots) > 1
    # without geometry the expected patch sizes are unknown: only colour and shape decide
    loc = Localiser(model, markers)

    cam = open_camera(args.video, CameraSourceConfig(sequence_fps=args.fps))
    fields = (["robot"] if several else []) + ["frame", "t_s", "u_px", "v_px", "found", "confidence"]
    if model is not None:
        fields += ["x_m", "y_m"] + (["theta_rad"] if two else [])
    n_frames = n_found = 0
    track_s = 0.0
    t_start = time.perf_counter()
    out = Path(args.output)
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
                t0 = time.perf_counter()
                results = loc.localise(frame.image, frame.capture_time_s)
                track_s += time.perf_counter() - t0
                n_frames += 1
                for res in results:
                    m = res.measurement
                    found = res.track.found and (m.pose is not None or model is None)
                    n_found += int(found)
                    uv = res.track.centre_px if res.track.found else None
                    row = ([m.robot] if several else []) + [
                        frame.index,
                        f"{frame.capture_time_s:.6f}",
                        f"{uv[0]:.3f}" if uv else "",
                        f"{uv[1]:.3f}" if uv else "",
                        int(found),
                        f"{m.confidence:.3f}",
                    ]
                    if model is not None:
                        p = m.pose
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
