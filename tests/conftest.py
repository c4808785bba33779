import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def host_cli():
    """Run the real `host` command (as a user would) and return the CompletedProcess."""

    def run(*argv: str, timeout: float = 600) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "host.cli", *argv], capture_output=True,
                              text=True, cwd=REPO, timeout=timeout)

    return run
