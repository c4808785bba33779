"""Runtime vision: camera geometry, the colour-marker tracker, the localiser, camera sources.

This package never imports the simulator or the calibration tools.

Default data files (package data, see docs/calibration.md):

* ``BENCH_CAMERA_YAML``  — 640x480 webcam intrinsics (ROS camera_info)
* ``BENCH_FLOOR_YAML``   — its floor pose, 1.52 m above a 2 m x 1.5 m table
* ``BENCH_MARKER_YAML``  — the bench robot's two-patch marker
* ``SOFTWARE_CAMERA_YAML`` — the sim's software camera (sim.camera.load_software_camera_config)
"""

from __future__ import annotations

from pathlib import Path

DATA_DIR = Path(__file__).resolve().parents[1] / "data"
BENCH_CAMERA_YAML = DATA_DIR / "camera" / "bench_640x480.yaml"
BENCH_CAMERA_720P_YAML = DATA_DIR / "camera" / "bench_1280x720.yaml"
BENCH_FLOOR_YAML = DATA_DIR / "camera" / "bench_floor.yaml"
BENCH_MARKER_YAML = DATA_DIR / "markers" / "bench_robot.yaml"
TWO_ROBOTS_MARKER_YAML = DATA_DIR / "markers" / "two_robots.yaml"
SOFTWARE_CAMERA_YAML = DATA_DIR / "camera" / "software_camera.yaml"

__all__ = [
    "DATA_DIR",
    "BENCH_CAMERA_YAML",
    "BENCH_CAMERA_720P_YAML",
    "BENCH_FLOOR_YAML",
    "BENCH_MARKER_YAML",
    "TWO_ROBOTS_MARKER_YAML",
    "SOFTWARE_CAMERA_YAML",
]
