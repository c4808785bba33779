"""``host doctor``: check the bench before a run, one line per check.

    host doctor --camera 0 --port /dev/ttyUSB0 --calibration bench
    host doctor --port socket://192.168.1.50:23 --json
    host doctor --bench bench        # camera, port and calibration from bench/bench.yaml
    host doctor                      # the serial ports, and calibration files in . if there are any

Each line is ``ok|warn|FAIL  <what>: <finding>[ — fix: <what to do>]``. The camera is read for
about 1.5 s (real frame rate and resolution, exposure control); the port gets the same
handshake as ``host run`` (banner, protocol version, configuration, STOP) and is closed with
STOP, so the robot is left DISARMED; the calibration files are loaded with the loaders of
``host run``, and their image size is compared with the camera's.

Exit status: 0 when nothing FAILed (warnings allowed), 1 when a check FAILed, 2 for usage errors.
"""

from __future__ import annotations

import argparse
import json

from host.cli.doctor_checks import FAIL, Finding

NEXT_STEP = ("pass what to check: --camera SPEC (device index, video file, image folder or URL), "
             "--port PORT (host ports lists them), --calibration DIR, or --bench DIR (host init-bench)")


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from host.cli.serial_ports import add_baud_argument

    p = sub.add_parser("doctor", help="check camera, serial port/firmware and calibration before a run")
    p.add_argument("--camera", metavar="SPEC", help="device index, video file, image folder or stream URL")
    p.add_argument("--port", metavar="PORT", help="serial device or pyserial URL (socket://HOST:PORT)")
    add_baud_argument(p)
    p.add_argument("--calibration", metavar="DIR", help="folder with camera.yaml, floor.yaml, markers.yaml "
                                                         "[, motor.yaml, capture.yaml]")
    from host.cli.bench_options import add_bench_option

    add_bench_option(p)
    p.add_argument("--seconds", type=float, default=1.5, metavar="S",
                   help="how long to read the camera to measure its frame rate (default 1.5)")
    p.add_argument("--json", action="store_true",
                   help="print the findings as one JSON line (list of {check, status, message, fix})")
    return p


def format_finding(f: Finding) -> str:
    """``ok    camera 0: 640x480 at 30.0 fps measured — fix: …``"""
    line = f"{f.status:<4}  {f.check}: {f.message}"
    return f"{line} — fix: {f.fix}" if f.fix else line


def run(args: argparse.Namespace) -> int:
    from host.cli import CliError
    from host.cli.bench_options import apply_bench
    from host.cli.doctor_checks import run_checks

    apply_bench(args, {"camera": "camera", "port": "port", "baud": "baud", "calibration": "calibration"})
    if args.seconds <= 0:
        raise CliError("--seconds must be positive")
    for option in ("camera", "port", "calibration"):
        value = getattr(args, option)
        if value is not None and not value.strip():
            raise CliError(f"--{option} is empty")
    findings = []
    for finding in run_checks(args.camera, args.port, args.calibration, args.seconds,
                              baud=getattr(args, "baud", None)):
        findings.append(finding)
        if not args.json:
            print(format_finding(finding), flush=True)
    if args.json:
        print(json.dumps([f.to_dict() for f in findings]))
    elif args.camera is None and args.port is None and args.calibration is None:
        print(NEXT_STEP)
    return 1 if any(f.status == FAIL for f in findings) else 0
