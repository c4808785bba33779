import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def host_cli():
    """Run the real `host` command (as a user would) and return the CompletedProcess."""

    def run(*argv: str, timeout: float = 600) -> subprocess.CompletedProcess:
        # stdin: not the developer's terminal (a run on a tty reads its keys: tests/test_terminal_keys.py)
        return subprocess.run([sys.executable, "-m", "host.cli", *argv], capture_output=True,
                              text=True, cwd=REPO, timeout=timeout, stdin=subprocess.DEVNULL)

    return run


@pytest.fixture
def calibration_dir(tmp_path) -> Path:
    """A bench calibration folder (camera.yaml, floor.yaml, markers.yaml) from the shipped data."""
    data = REPO / "host" / "data"
    d = tmp_path / "bench"
    d.mkdir()
    shutil.copy(data / "camera" / "bench_640x480.yaml", d / "camera.yaml")
    shutil.copy(data / "camera" / "bench_floor.yaml", d / "floor.yaml")
    shutil.copy(data / "markers" / "bench_robot.yaml", d / "markers.yaml")
    return d
