"""``host init-bench DIR``: write a commented DIR/bench.yaml (the bench profile) to edit.

    host init-bench bench --camera 0 --port /dev/ttyUSB0
    host run --bench bench            # as --camera 0 --port /dev/ttyUSB0 --calibration bench ...

Also copies the shipped marker file to DIR/markers.yaml (when there is none) for
``host calibrate colour --bench DIR`` to fill in. Nothing is overwritten without ``--force``.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from host.cli import CliError


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("init-bench", help="write a commented bench profile DIR/bench.yaml (then: --bench DIR)")
    p.add_argument("folder", metavar="DIR", help="the bench folder (made if missing)")
    p.add_argument("--camera", metavar="SPEC", help="device index, stream URL, video file or image folder")
    p.add_argument("--port", metavar="PORT", help="serial device or pyserial URL (socket://HOST:PORT)")
    p.add_argument("--baud", type=int, metavar="BPS", help="serial speed: the firmware's FW_BAUD (default: the host's, 250000)")
    p.add_argument("--force", action="store_true", help="write over an existing bench.yaml")
    return p


def run(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from host.bench_profile import FILE_NAME, render_template
    from host.config import data_dir

    folder = Path(args.folder)
    if folder.exists() and not folder.is_dir():
        raise CliError(f"'{folder}' is a file: give a folder for the bench")
    path = folder / FILE_NAME
    if path.exists() and not args.force:
        raise CliError(f"'{path}' exists: edit it, or pass --force to start it again")
    try:
        text = render_template(camera=args.camera, port=args.port, baud=args.baud)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise CliError(f"--{err['loc'][0]}: {err['msg']}") from None
    folder.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    print(f"wrote {path}")
    markers = folder / "markers.yaml"
    if not markers.exists():
        shutil.copy(data_dir("markers") / "bench_robot.yaml", markers)
        print(f"wrote {markers} (the shipped marker; 'host calibrate colour --bench {folder}' fits its colours)")
    return 0
