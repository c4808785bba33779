"""``--bench DIR`` on the commands that touch the bench: their options filled in from
``DIR/bench.yaml`` (host/bench_profile.py) where the command line left them out."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Mapping

PATHS = ("calibration", "motor")  # relative to the folder of bench.yaml


def add_bench_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--bench", metavar="DIR",
                   help="read the bench profile DIR/bench.yaml (host init-bench); a flag given here wins over it")


def apply_bench(args: argparse.Namespace, options: Mapping[str, str], defaults: Mapping[str, Any] | None = None):
    """Fill ``args.<option>`` from the profile's ``<key>`` (``options``: key → option) where it
    is None, then whatever is still None from ``defaults``. Returns (profile, calibration
    folder) or (None, None) without ``--bench``. A key the command has no option for is left
    out (``baud`` before a command opens a port at a chosen speed)."""
    profile = folder = None
    if getattr(args, "bench", None):
        from host.bench_profile import load_bench_profile, resolve_camera, resolve_path

        profile, base = load_bench_profile(args.bench)
        for key, option in options.items():
            value = getattr(profile, key)
            if value is None or not hasattr(args, option) or getattr(args, option) is not None:
                continue
            if key in PATHS:
                value = resolve_path(base, value)
            elif key == "camera":
                value = resolve_camera(base, value)
            setattr(args, option, value)
        folder = Path(resolve_path(base, profile.calibration))
    for option, value in (defaults or {}).items():
        if getattr(args, option, None) is None:
            setattr(args, option, value)
    return profile, folder
