"""``host calibrate intrinsics|floor|colour``: produce the files the runtime reads.

Walkthrough: docs/calibration.md. With ``--json`` each prints its summary as the last
stdout line.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
from pathlib import Path


def _add_json(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print the summary as one JSON line (last line of stdout)")


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from host.cli.bench_options import add_bench_option

    p = sub.add_parser("calibrate", help="camera intrinsics, floor pose and marker colours (docs/calibration.md)")
    kinds = p.add_subparsers(dest="kind", metavar="KIND")
    kinds.required = True

    i = kinds.add_parser("intrinsics", help="camera matrix and distortion from checkerboard views")
    i.add_argument("images", nargs="*", metavar="IMAGES", help="board images (globs are expanded)")
    i.add_argument("--board", required=True, metavar="COLSxROWS", help="INNER corners, e.g. 9x6 for a 10x7-square board")
    i.add_argument("--square", required=True, type=float, metavar="METRES", help="square size in metres")
    i.add_argument("-o", "--output", help="ROS camera_info YAML to write (default camera.yaml; with --bench: in its calibration folder)")
    i.add_argument("--camera", metavar="SPEC", help="collect views live from this camera instead of IMAGES")
    i.add_argument("--views", type=int, default=15, help="views to collect with --camera (default 15)")
    i.add_argument("--save-views", metavar="DIR", help="with --camera: also save the collected views here")
    i.add_argument("--view", metavar="[HOST:]PORT", help="with --camera: show the views so far (coverage, RMS) in the browser")
    _add_json(i)
    add_bench_option(i)

    f = kinds.add_parser("floor", help="the floor's pose from a board lying on it or from measured floor points")
    f.add_argument("image", nargs="?", metavar="IMAGE", help="frame with the board flat on the table")
    f.add_argument("--calibration", metavar="CAMERA_YAML",
                   help="intrinsics from 'host calibrate intrinsics' (with --bench: its camera.yaml)")
    f.add_argument("--board", metavar="COLSxROWS", help="inner corners of the board on the floor")
    f.add_argument("--square", type=float, metavar="METRES", help="square size in metres")
    f.add_argument("--origin", default="0,0", metavar="X,Y", help="floor coordinates (m) of the board's first corner")
    f.add_argument("--board-thickness", type=float, default=0.0, metavar="METRES", help="board thickness (default 0)")
    f.add_argument("--points", metavar="CSV", help="instead of a board: u_px,v_px,x_m,y_m per line (>= 4 points)")
    f.add_argument("--camera", metavar="SPEC", help="grab the frame live instead of IMAGE")
    f.add_argument("--save-frame", metavar="PNG", help="with --camera: save the grabbed frame")
    f.add_argument("--view", metavar="[HOST:]PORT", help="with --camera: preview the detected corners and the fit in the browser; "
                   "the frame on the screen when you press Done is used")
    f.add_argument("-o", "--output", help="floor pose YAML to write (default floor.yaml; with --bench: in its calibration folder)")
    _add_json(f)
    add_bench_option(f)

    c = kinds.add_parser("colour", help="HSV bounds of the marker patches")
    c.add_argument("image", nargs="?", metavar="IMAGE", help="frame with the marker (or use --camera)")
    c.add_argument("--camera", metavar="SPEC", help="grab the frame live, exposure and white balance locked")
    c.add_argument("--save-frame", metavar="PNG", help="with --camera: save the grabbed frame")
    c.add_argument("--markers", metavar="MARKER_YAML",
                   help="marker file to update (geometry + bounds; with --bench: its markers.yaml)")
    c.add_argument("--robot", default=None, help="robot name in the marker file (default: the first)")
    c.add_argument("--front", metavar="X,Y,W,H", help="pixel region inside the front patch")
    c.add_argument("--rear", metavar="X,Y,W,H", help="pixel region inside the rear patch")
    c.add_argument("--at", metavar="X,Y,THETA", help="instead of regions: the marker's known floor pose (m, m, rad)")
    c.add_argument("--calibration", metavar="CAMERA_YAML", help="intrinsics (needed with --at)")
    c.add_argument("--floor", metavar="FLOOR_YAML", help="floor pose (needed with --at)")
    c.add_argument("-o", "--output", help="marker file to write (default: overwrite --markers)")
    c.add_argument("--view", metavar="[HOST:]PORT", help="with --camera: pick the colours in the browser (click each patch "
                   "or drag a box; the mask is shown live; Save writes the marker file)")
    _add_json(c)
    add_bench_option(c)

    from host.cli import calibrate_motor

    calibrate_motor.add_arguments(kinds.add_parser("motor", help="drive model from PWM step tests (torque → PWM)"))
    return p


def run(args: argparse.Namespace) -> int:
    from host.cli import calibrate_motor

    _with_bench(args)
    return {"intrinsics": _intrinsics, "floor": _floor, "colour": _colour,
            "motor": calibrate_motor.run}[args.kind](args)


def _with_bench(args: argparse.Namespace) -> None:
    """``--bench DIR``: the camera (and port) from bench.yaml, and the files read and written
    in its calibration folder, wherever the command line left them out."""
    from host.cli import CliError
    from host.cli.bench_options import apply_bench

    # the profile's camera only where no picture was given: images on the command line win too
    given = {"intrinsics": lambda: bool(args.images), "floor": lambda: bool(args.image or args.points),
             "colour": lambda: bool(args.image), "motor": lambda: bool(args.sim)}[args.kind]()
    options = {} if given else {"camera": "camera"}
    if args.kind == "motor":
        options.update(port="port", baud="baud", calibration="calibration", scenario="scenario")
    _, cal = apply_bench(args, options)
    files = {"intrinsics": {"output": "camera.yaml"},
             "floor": {"calibration": "camera.yaml", "output": "floor.yaml"},
             "colour": {"markers": "markers.yaml", "calibration": "camera.yaml", "floor": "floor.yaml"},
             "motor": {"output": "motor.yaml"}}[args.kind]
    for option, name in files.items():
        if cal is not None and getattr(args, option, None) is None:
            setattr(args, option, str(cal / name))
    defaults = {"intrinsics": {"output": "camera.yaml"}, "floor": {"output": "floor.yaml"},
                "motor": {"output": "motor.yaml", "calibration": ".", "scenario": "bench"}}.get(args.kind, {})
    for option, value in defaults.items():
        if getattr(args, option, None) is None:
            setattr(args, option, value)
    if args.kind == "floor" and args.calibration is None:
        raise CliError("give --calibration CAMERA_YAML (the intrinsics), or --bench DIR")
    if args.kind == "colour" and args.markers is None:
        raise CliError("give --markers MARKER_YAML (the marker file to update), or --bench DIR")


def _emit(args: argparse.Namespace, summary: dict, lines: list[str]) -> None:
    for line in lines:
        print(line)
    if args.json:
        print(json.dumps(summary))


def _expand(patterns: list[str]) -> list[Path]:
    from host.cli import CliError

    out: list[Path] = []
    for pat in patterns:
        if any(ch in pat for ch in "*?["):
            hits = sorted(glob.glob(pat))
            if not hits:
                raise CliError(f"no files match '{pat}'")
            out += [Path(h) for h in hits]
        else:
            out.append(Path(pat))
    return out


def _intrinsics(args: argparse.Namespace) -> int:
    import cv2

    from calibration.intrinsics import BoardSpec, calibrate, collect_views, read_gray
    from host.cli import CliError

    board = BoardSpec.parse(args.board, args.square)
    if args.view and not args.camera:
        raise CliError("--view shows a live camera: give --camera SPEC too")
    if args.camera:
        from host.vision.sources import open_camera

        cam = open_camera(args.camera)
        page = None
        try:
            if args.view:
                from calibration.calib_view import IntrinsicsPreview

                preview = IntrinsicsPreview(views_wanted=args.views)
                page = _start_page(preview, args.view)

                def on_view(corners, views):  # noqa: ANN001
                    rms = calibrate(views, board).rms_px if len(views) >= 3 else None
                    with page._lock:
                        preview.add_view(corners, rms, views[-1][1].shape[:2])

                views = collect_views(cam, board, args.views, on_frame=page.put_frame, on_view=on_view,
                                      stop=page.quit.is_set)
                preview.done = True
                print(f"{len(views)} views collected: press Done on the page to calibrate and write {args.output}", flush=True)
                try:
                    while not page.quit.wait(0.2):
                        pass
                except KeyboardInterrupt:
                    pass
            else:
                views = collect_views(cam, board, args.views)
        finally:
            cam.close()
            if page is not None:
                page.close()
        if args.save_views:
            d = Path(args.save_views)
            d.mkdir(parents=True, exist_ok=True)
            for name, img in views:
                cv2.imwrite(str(d / f"{name}.png"), img)
    else:
        if not args.images:
            raise CliError("give board IMAGES... (e.g. 'calib/*.png') or --camera SPEC to collect views live")
        views = [(str(p), read_gray(p)) for p in _expand(args.images)]
    result = calibrate(views, board)
    out = Path(args.output)
    result.intrinsics.save(
        out,
        comment=f"board {board.cols}x{board.rows} inner corners, square {board.square_m} m, "
        f"{len(result.views_used)} views, RMS {result.rms_px:.4f} px",
    )
    k = result.intrinsics.camera_matrix
    lines = [
        f"RMS reprojection error {result.rms_px:.4f} px over {len(result.views_used)} views "
        f"({len(result.views_without_board)} without the board)",
        f"fx {k[0, 0]:.2f}  fy {k[1, 1]:.2f}  cx {k[0, 2]:.2f}  cy {k[1, 2]:.2f} px; "
        f"distortion {', '.join(f'{v:.5f}' for v in result.intrinsics.distortion)}",
        f"worst view {max(result.per_view_rms_px.values()):.3f} px; corner coverage {result.coverage:.0%}",
    ] + [f"warning: {w}" for w in result.warnings] + [f"wrote {out}"]
    summary = result.summary()
    summary["output"] = str(out)
    _emit(args, summary, lines)
    return 0


def _pair(text: str, what: str, n: int = 2) -> tuple[float, ...]:
    from host.cli import CliError

    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise CliError(f"{what} '{text}' must be {n} comma-separated numbers")
    return vals


def _floor(args: argparse.Namespace) -> int:
    from calibration.floor import floor_from_board, floor_from_points
    from calibration.intrinsics import BoardSpec
    from host.cli import CliError
    from host.vision.geometry import CameraIntrinsics
    from host.vision.sources import read_image

    intr = CameraIntrinsics.load(Path(args.calibration))
    if args.points:
        result = floor_from_points(intr, Path(args.points))
    else:
        if not (args.image or args.camera) or not args.board or args.square is None:
            raise CliError("give IMAGE (or --camera SPEC) --board COLSxROWS --square METRES, or --points CSV")
        board = BoardSpec.parse(args.board, args.square)
        origin = _pair(args.origin, "--origin")
        if args.view and not args.camera:
            raise CliError("--view shows a live camera: give --camera SPEC too")
        if args.camera and args.view:
            from calibration.calib_view import FloorPreview

            fit = lambda img: floor_from_board(intr, img, board, origin, args.board_thickness, "camera")  # noqa: E731
            image = _serve_until_done(FloorPreview(fit), args.camera, args.view, lock=False)
            if args.save_frame:
                import cv2

                cv2.imwrite(args.save_frame, image)
            name = f"camera {args.camera}"
        elif args.camera:
            image, notes = _grab(args.camera, args.save_frame, lock=False)
            for n in notes:
                print(n)
            name = f"camera {args.camera}"
        else:
            image, name = read_image(args.image), args.image
        result = floor_from_board(intr, image, board, origin, args.board_thickness, name)
    out = Path(args.output)
    result.pose.save(out)
    pos = result.pose.camera_position_m
    lines = [
        f"floor reprojection error {result.error_rms_mm:.2f} mm RMS, {result.error_max_mm:.2f} mm max "
        f"({result.points} points, {result.reprojection_rms_px:.3f} px)",
        f"camera at x {pos[0]:.3f} m, y {pos[1]:.3f} m, {pos[2]:.3f} m above the floor",
        f"wrote {out}",
    ]
    if result.error_rms_mm > 5:
        lines.insert(1, "warning: more than 5 mm: re-measure the points or check the intrinsics")
    summary = result.summary()
    summary["output"] = str(out)
    _emit(args, summary, lines)
    return 0


def _grab(spec: str, save: str | None, lock: bool):
    """One settled frame from a live camera (exposure and white balance locked if asked)."""
    import cv2

    from host.cli import CliError
    from host.vision.sources import CameraSourceConfig, open_camera

    cam = open_camera(spec, CameraSourceConfig(lock_exposure=lock, lock_white_balance=lock))
    notes = list(getattr(cam, "unsupported", []))
    frame = None
    try:
        for _ in range(30):  # let exposure settle, and skip the first frames webcams spoil
            frame = cam.read(timeout_s=2.0) or frame
    finally:
        cam.close()
    if frame is None:
        raise CliError(f"no frame from camera '{spec}'")
    if save:
        cv2.imwrite(save, frame.image)
    return frame.image, notes


def _start_page(tool, bind: str):  # noqa: ANN001, ANN202
    """Serve a calibration tool's page on [HOST:]PORT; prints the address."""
    from calibration.calib_view import CalibrationPage
    from host.cli import CliError
    from host.view.server import is_loopback, parse_bind

    try:
        host, port = parse_bind(bind)
    except ValueError as exc:
        raise CliError(f"--view {exc}") from None
    page = CalibrationPage(tool, host, port)
    try:
        url = page.start()
    except OSError as exc:
        raise CliError(f"--view {bind}: cannot listen there ({exc.strerror or exc}): choose another port, or 0 for a free one") from None
    if not is_loopback(host):
        print(f"warning: the calibration page at {url} has no authentication and is reachable from the network")
    print(f"calibration page at {url} (open it in a browser; Ctrl-C or the page's button ends)", flush=True)
    return page


def _serve_until_done(tool, camera_spec: str, bind: str, lock: bool):  # noqa: ANN001, ANN202
    """Show the camera with the tool's page until the user is done; returns the last frame."""
    from host.cli import CliError
    from host.vision.sources import CameraSourceConfig, open_camera

    cam = open_camera(camera_spec, CameraSourceConfig(lock_exposure=lock, lock_white_balance=lock))
    page = _start_page(tool, bind)
    try:
        page.follow(cam)
        try:
            while not page.quit.wait(0.2):
                pass
        except KeyboardInterrupt:
            pass
        image = page.latest()
    finally:
        page.close()
        cam.close()
    if image is None:
        raise CliError(f"no frame from camera '{camera_spec}'")
    return image


def _colour(args: argparse.Namespace) -> int:

    from calibration.colour import Region, learn_bounds, patch_mask_at
    from host.cli import CliError
    from host.vision.marker import MarkerSet, replace_bounds
    from host.vision.sources import read_image

    markers = MarkerSet.load(Path(args.markers))
    robot = markers.by_name(args.robot) if args.robot else markers.robots[0]
    if args.view:
        if not args.camera:
            raise CliError("--view shows a live camera: give --camera SPEC too")
        from calibration.calib_view import ColourPicker

        out = Path(args.output or args.markers)
        picker = ColourPicker(markers, robot, out)
        image = _serve_until_done(picker, args.camera, args.view, lock=True)
        if args.save_frame:
            import cv2

            cv2.imwrite(args.save_frame, image)
        summary: dict = {"robot": robot.name, "output": str(out), "saved": picker.saved is not None}
        lines = []
        for name, res in picker.results.items():
            summary[name] = res.summary()
            lines.append(f"{name}: HSV {list(res.bounds.low)}..{list(res.bounds.high)}")
        lines.append(f"wrote {out}" if picker.saved else "nothing saved (press Save on the page to write the marker file)")
        _emit(args, summary, lines)
        return 0
    if args.camera:
        image, notes = _grab(args.camera, args.save_frame, lock=True)
    elif args.image:
        image, notes = read_image(args.image), []
    else:
        raise CliError("give IMAGE (a saved frame with the marker) or --camera SPEC")
    shape = image.shape[:2]
    masks = []
    if args.at:
        if not (args.calibration and args.floor):
            raise CliError("--at needs --calibration CAMERA_YAML and --floor FLOOR_YAML")
        from host.vision.geometry import load_camera_model

        model = load_camera_model(Path(args.calibration), Path(args.floor))
        model.intrinsics.check_image_size(shape[1], shape[0])
        x, y, th = _pair(args.at, "--at", 3)
        masks = [patch_mask_at(model, robot, i, x, y, th, shape) for i in range(len(robot.patches))]
    else:
        regions = [args.front] + ([args.rear] if robot.rear is not None else [])
        if any(r is None for r in regions):
            raise CliError("give --front X,Y,W,H" + (" and --rear X,Y,W,H" if robot.rear is not None else "") + " or --at X,Y,THETA")
        masks = [Region.parse(r).mask(shape) for r in regions]
    import numpy as np

    others = np.zeros(shape, np.uint8)
    for m in masks:
        others |= m
    results = [learn_bounds(image, m, others & ~m) for m in masks]
    robot = replace_bounds(robot, results[0].bounds, results[1].bounds if len(results) > 1 else None)
    out = Path(args.output or args.markers)
    markers.with_robot(robot).save(out)
    lines = list(notes)
    summary: dict = {"robot": robot.name, "output": str(out)}
    for name, res in zip(("front", "rear"), results):
        s = res.summary()
        summary[name] = s
        lines.append(
            f"{name}: HSV {list(res.bounds.low)}..{list(res.bounds.high)}; {res.patch_inside:.1%} of the patch inside, "
            f"{res.background_inside:.3%} of the background inside, {res.background_blobs} patch-sized background blobs"
        )
        if res.background_blobs or res.background_inside > 0.002:
            lines.append(f"warning: {name} bounds also match the background: remove look-alike objects or choose another patch colour")
        if res.patch_inside < 0.9:
            lines.append(f"warning: {name} bounds miss {1 - res.patch_inside:.0%} of the patch: check the region")
    lines.append(f"wrote {out}")
    _emit(args, summary, lines)
    return 0
