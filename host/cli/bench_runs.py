"""What every ``host bench`` target shares: runs in subprocesses (as a user runs them),
interleaved between the variants compared, summarised as median with min–max, with the
machine's load average beside them (a loaded machine is slow for every variant alike, which
is why the ratios are taken round by round)."""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from typing import Sequence


@dataclass
class ChildRun:
    summary: dict
    peak_rss_mb: float  # the child's peak resident set (ru_maxrss from wait4)
    stderr: str = ""


@dataclass
class Variant:
    """One way of running the thing compared: a ``host`` argument list and its environment."""

    name: str
    argv: list[str]
    env: dict[str, str] = field(default_factory=dict)


def run_host(argv: Sequence[str], env: dict[str, str] | None = None) -> ChildRun:
    """``python -m host.cli ARGV --json`` in a child; its summary (last stdout line) and peak RSS."""
    from host.cli import CliError

    child_env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", **(env or {})}
    with tempfile.TemporaryFile("w+") as err:
        p = subprocess.Popen([sys.executable, "-m", "host.cli", *argv], stdout=subprocess.PIPE, stderr=err,
                             text=True, env=child_env)
        assert p.stdout is not None
        out = p.stdout.read()
        _, status, usage = os.wait4(p.pid, 0)
        p.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        stderr = err.read()
    if p.returncode != 0:
        last = stderr.strip().splitlines()[-1] if stderr.strip() else f"exit status {p.returncode}"
        raise CliError(f"'host {' '.join(argv)}' failed: {last}")
    lines = out.strip().splitlines()
    if not lines:
        raise CliError(f"'host {' '.join(argv)}' printed no summary")
    return ChildRun(json.loads(lines[-1]), usage.ru_maxrss / 1024.0, stderr)


def run_sim(variant: Variant, duration_s: float) -> ChildRun:
    with tempfile.TemporaryDirectory() as tmp:
        return run_host(["run", "--sim", *variant.argv, "--duration", str(duration_s), "--json", "-q",
                         "--log", f"{tmp}/run"], variant.env)


def interleaved(variants: Sequence[Variant], duration_s: float, repeats: int) -> dict[str, list[ChildRun]]:
    """``repeats`` rounds, each running every variant once (in turn): the noise of the machine
    falls on all of them alike."""
    runs: dict[str, list[ChildRun]] = {v.name: [] for v in variants}
    for _ in range(max(1, repeats)):
        for v in variants:
            runs[v.name].append(run_sim(v, duration_s))
    return runs


def spread(values: Sequence[float], digits: int = 2) -> dict[str, float | list[float]]:
    """Median, min, max (and every value) of a measurement over the runs."""
    vals = [float(v) for v in values]
    return {"median": round(statistics.median(vals), digits), "min": round(min(vals), digits),
            "max": round(max(vals), digits), "runs": [round(v, digits) for v in vals]}


def load_average() -> list[float]:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:  # pragma: no cover (not on this platform)
        return []


_OPS = {"<=": lambda a, b: a <= b, ">=": lambda a, b: a >= b, "<": lambda a, b: a < b,
        ">": lambda a, b: a > b, "==": lambda a, b: a == b}


def judge(result: dict) -> dict:
    """``result`` with ``goals_met`` and ``goals_missed`` from its ``goals`` ({key: ">= 30"}).

    A key that was not measured (absent, None, NaN) is a miss, never a pass. A bench that
    already judged itself (``goals_met`` given) keeps its verdict, and its ``goals_missed`` (or
    ``misses``) if it lists them. ``host bench`` exits 4 when ``goals_met`` is false."""
    import math

    goals = result.get("goals") or {}
    judged = "goals_met" in result  # the bench judged itself: its verdict and misses stand
    missed: list[str] = list(result.get("goals_missed") or result.get("misses") or [])
    for key, rule in ({} if judged else goals).items():
        op, _, bound = str(rule).strip().partition(" ")
        if op not in _OPS:
            raise ValueError(f"bench goal '{key}: {rule}' is not 'OP NUMBER' (OP one of {', '.join(_OPS)})")
        value = result.get(key)
        ok = (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
              and _OPS[op](value, float(bound)))
        if not ok:
            missed.append(f"{key} = {value} (goal {rule})")
    met = bool(result.get("goals_met", True)) and not missed if judged else not missed
    return {**result, "goals_met": met, "goals_missed": missed}
