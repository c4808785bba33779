"""Shared by the input tests: the ``host`` command in this process (fast enough for a property
test), the shipped files as raw mappings, and writing a scenario that points at its own copies."""

from __future__ import annotations

import contextlib
import io
import signal
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from host.cli import main

DATA = Path(__file__).resolve().parents[1] / "host" / "data"


@dataclass
class Result:
    returncode: int
    stdout: str
    stderr: str

    @property
    def err_lines(self) -> list[str]:
        return [line for line in self.stderr.splitlines() if line.strip()]


class Hang(Exception):
    pass


def host(*argv: str, limit_s: int = 60) -> Result:
    """``host ARGV`` in this process; a command still running after ``limit_s`` is a hang (fails)."""
    out, err = io.StringIO(), io.StringIO()

    def alarm(signum, frame):  # noqa: ANN001
        raise Hang(f"host {' '.join(argv)} still running after {limit_s} s")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(limit_s)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = main(list(argv))
            except SystemExit as exc:  # argparse: --help, --version, usage errors
                rc = exc.code if isinstance(exc.code, int) else 2
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return Result(int(rc), out.getvalue(), err.getvalue())


def shipped(kind: str, name: str) -> dict[str, Any]:
    return yaml.safe_load((DATA / kind / f"{name}.yaml").read_text())


def write(path: Path, data: Any) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def scenario_with(tmp: Path, scenario: dict[str, Any] | None = None, robot: dict[str, Any] | None = None,
                  gains: dict[str, Any] | None = None, base: str = "bench") -> Path:
    """A scenario file in ``tmp`` (default: the shipped ``base``) using the given robot/gains files."""
    sc = dict(scenario if scenario is not None else shipped("scenarios", base))
    if robot is not None:
        sc["robot"] = str(write(tmp / "robot.yaml", robot))
    if gains is not None:
        sc["gains"] = str(write(tmp / "gains.yaml", gains))
    return write(tmp / "scenario.yaml", sc)
