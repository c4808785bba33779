"""Test helpers: run the ``host`` CLI in a subprocess, draw boards through a camera model."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
# OpenCV's own sample views (Apache-2.0, copied with its licence note: tests/data/opencv-calibration/README.md)
OPENCV_CALIBRATION = REPO / "tests" / "data" / "opencv-calibration"

# The dispatcher imports every subcommand module; on a branch where some are not written
# yet, keep only those that exist (the real dispatcher and its error handling still run).
_MAIN = (
    "import sys, importlib.util, host.cli as c; "
    "c.SUBCOMMANDS = {k: v for k, v in c.SUBCOMMANDS.items() if importlib.util.find_spec(f'host.cli.{v}')}; "
    "sys.exit(c.main(sys.argv[1:]))"
)


def run_host(*argv: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", _MAIN, *argv],
        capture_output=True,
        text=True,
        cwd=str(cwd or REPO),
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
    )


def assert_one_line_error(r: subprocess.CompletedProcess, *needles: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    for n in needles:
        assert n in lines[0], lines[0]


def render_floor_board(model, cols: int, rows: int, square_m: float, origin_m=(0.0, 0.0), noise_dn: float = 2.0, seed: int = 0) -> np.ndarray:
    """A checkerboard lying on the floor, seen through the camera model (anti-aliased, noisy).

    The board has (cols+1) x (rows+1) squares; its inner corner nearest the camera on the
    left (the image's bottom-left) is at ``origin_m``, rows along +x, columns along +y.
    """
    h, w = model.height_px, model.width_px
    uu, vv = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    xy = model.pixel_to_floor(np.column_stack([uu.ravel(), vv.ravel()]), 0.0)
    bx = (xy[:, 0] - origin_m[0]) / square_m
    by = (xy[:, 1] - origin_m[1]) / square_m
    foot = model.metres_per_pixel((w / 2, h / 2), 0.0) / square_m
    # smooth checker: product of two soft square waves, 4 px supersampling is overkill here
    sx = np.clip(np.sin(np.pi * bx) / (np.pi * foot) * 1.0, -1, 1)
    sy = np.clip(np.sin(np.pi * by) / (np.pi * foot) * 1.0, -1, 1)
    inside = (bx > -1) & (bx < cols) & (by > -1) & (by < rows)
    val = np.where(inside, 0.5 + 0.5 * sx * sy, 0.75)
    img = (40 + 180 * val).reshape(h, w)
    rng = np.random.default_rng(seed)
    img = np.clip(img + rng.normal(0, noise_dn, img.shape), 0, 255).astype(np.uint8)
    return np.dstack([img, img, img])
