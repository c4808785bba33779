"""A parameter sweep: a grid of overrides × seeds, each a sim run, one CSV row per run.

The overrides apply to the raw YAML mappings (scenario, robot, gains) before they are
validated, so a value that breaks the schema makes a failed row, never a crashed sweep.
Lives in the CLI layer: a run composes :mod:`sim` (host/cli/compose.py).

    --set gains.tde.switching_gain=0,0.05,0.3     values (a list field takes a scalar: all entries)
    --set robot.geometry.mass_kg=x0.5,x2          ×factors of the file's value
    --set scenario.sim.start_pose=[1,0,0],[2,0,1.57]
    --set scenario.control_period_s=0.001,0.01
"""

from __future__ import annotations

import copy
import csv
import itertools
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import yaml

log = logging.getLogger(__name__)

ROOTS = ("scenario", "robot", "gains")


class SweepError(ValueError):
    """A bad --set (named, with the fix)."""


@dataclass(frozen=True)
class Override:
    path: str  # dotted, from one of ROOTS
    values: tuple[str, ...]  # as given (the CSV shows them so)


def split_values(text: str) -> list[str]:
    """'0,0.5,[1,0,0]' → ['0', '0.5', '[1,0,0]']: commas inside brackets stay."""
    out, depth, cur = [], 0, ""
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
        else:
            cur += ch
    if cur.strip():
        out.append(cur.strip())
    return out


def parse_override(text: str) -> Override:
    if "=" not in text:
        raise SweepError(f"--set '{text}': expected KEY=V1,V2,... (e.g. gains.tde.switching_gain=0,0.05)")
    path, values = text.split("=", 1)
    path = path.strip()
    root = path.split(".", 1)[0]
    if root not in ROOTS or "." not in path:
        raise SweepError(f"--set '{text}': the key starts with one of {', '.join(ROOTS)} "
                         "(e.g. robot.geometry.mass_kg)")
    vals = split_values(values)
    if not vals:
        raise SweepError(f"--set '{text}': no values")
    return Override(path, tuple(vals))


def apply_value(mapping: dict, dotted: str, text: str) -> None:
    """Set ``dotted`` (without its root) in ``mapping`` to ``text`` (YAML), or scale it by xFACTOR."""
    keys = dotted.split(".")
    node = mapping
    for k in keys[:-1]:
        if not isinstance(node, dict):
            raise SweepError(f"'{dotted}': '{k}' is not a mapping")
        node = node.setdefault(k, {})
        if node is None:
            node = {}
    last = keys[-1]
    if not isinstance(node, dict):
        raise SweepError(f"'{dotted}': the parent of '{last}' is not a mapping")
    old = node.get(last)
    if text.startswith(("x", "×")):
        try:
            factor = float(text[1:])
        except ValueError:
            raise SweepError(f"'{dotted}={text}': a factor is x followed by a number (x0.5)") from None
        if isinstance(old, (int, float)) and not isinstance(old, bool):
            node[last] = old * factor
        elif isinstance(old, list) and all(isinstance(v, (int, float)) for v in old):
            node[last] = [v * factor for v in old]
        else:
            raise SweepError(f"'{dotted}={text}': a factor needs a number in the file (found {old!r})")
        return
    value = yaml.safe_load(text)
    if isinstance(old, list) and isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value] * len(old)  # a scalar for a per-axis triple: every axis
    node[last] = value


@dataclass(frozen=True)
class RunRequest:
    index: int
    scenario: str  # name or path
    controller: str
    seed: int
    overrides: tuple[tuple[str, str], ...]  # (dotted path, value as given)
    duration_s: float | None
    period_s: float | None
    feedback: str | None
    folder: str | None  # run folder (None: no run log kept)


def grid(overrides: list[Override], seeds: int, controllers: list[str]) -> Iterable[tuple]:
    """(controller, seed, ((path, value), ...)) for every point of the grid."""
    axes = [[(o.path, v) for v in o.values] for o in overrides]
    for point in itertools.product(*axes):
        for controller in controllers:
            for seed in range(seeds):
                yield controller, seed, tuple(point)


def sample(overrides: list[Override], samples: int, controllers: list[str], rng_seed: int = 0) -> Iterable[tuple]:
    """A Monte-Carlo over the grid: ``samples`` points drawn uniformly (each override's value
    independently), the same points for every controller; point i runs with seed i."""
    import random

    rng = random.Random(rng_seed)
    points = [tuple((o.path, rng.choice(o.values)) for o in overrides) for _ in range(samples)]
    for i, point in enumerate(points):
        for controller in controllers:
            yield controller, i, point


def load_mappings(scenario: str, overrides: tuple[tuple[str, str], ...]) -> dict[str, dict]:
    """The raw scenario, robot and gains mappings with the overrides applied (not yet validated)."""
    from host.config import load_yaml, resolve

    scen = copy.deepcopy(load_yaml(resolve("scenarios", scenario)))
    for path, value in overrides:  # scenario keys first: they may name another robot or gains file
        if path.startswith("scenario."):
            apply_value(scen, path.split(".", 1)[1], value)
    robot = copy.deepcopy(load_yaml(resolve("robots", str(scen.get("robot", "")))))
    gains = copy.deepcopy(load_yaml(resolve("gains", str(scen.get("gains", "")))))
    for path, value in overrides:
        root, rest = path.split(".", 1)
        if root == "robot":
            apply_value(robot, rest, value)
        elif root == "gains":
            apply_value(gains, rest, value)
    return {"scenario": scen, "robot": robot, "gains": gains}


def run_one(req: RunRequest) -> dict[str, Any]:
    """One sim run of the grid; never raises (an error is the row's ``error``)."""
    row: dict[str, Any] = {"index": req.index, "controller": req.controller, "seed": req.seed,
                           **{p: v for p, v in req.overrides}}
    try:
        summary = _run(req)
        row.update(_flat(summary))
        row["error"] = ""
    except Exception as exc:  # noqa: BLE001 - a failed run is a row
        row["error"] = f"{type(exc).__name__}: {exc}".replace("\n", " ")
    return row


def _flat(summary: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for k, v in summary.items():
        if isinstance(v, dict):
            for k2, v2 in v.items():
                out[f"{k}.{k2}"] = v2
        elif isinstance(v, list):
            out[k] = "; ".join(str(x) for x in v)
        else:
            out[k] = v
    return out


def _run(req: RunRequest) -> dict[str, Any]:
    import logging as _logging
    import tempfile

    from host.cli.compose import compose_sim
    from host.cli.run import RunSpec, drive
    from host.config import from_mapping
    from host.control import GainSet, make_controller
    from host.model import RobotProfile
    from host.scenario import Scenario
    from host.trajectory import scaled_to_arena

    _logging.getLogger().setLevel(_logging.ERROR)  # a worker's warnings would drown the progress
    maps = load_mappings(req.scenario, req.overrides)
    scenario = from_mapping(Scenario, maps["scenario"], f"scenario {req.scenario}")
    profile = from_mapping(RobotProfile, maps["robot"], f"robot {scenario.robot}")
    gains = from_mapping(GainSet, maps["gains"], f"gains {scenario.gains}")
    period = req.period_s or scenario.control_period_s
    duration = req.duration_s or scenario.duration_s
    feedback = req.feedback or scenario.feedback
    traj = scenario.trajectory
    if scenario.arena is not None:
        traj = scaled_to_arena(traj, scenario.arena.width_m, scenario.arena.height_m, scenario.arena.margin_m + 0.05)
    make_controller(req.controller, profile.geometry, gains, period)
    spec = RunSpec(scenario, profile, gains, req.controller, feedback, period, duration, traj,
                   profile.actuator, req.seed)
    ends = compose_sim(scenario, profile, gains, period, feedback, req.seed)
    try:
        if req.folder:
            summary, _ = drive(spec, ends, Path(req.folder))
        else:
            with tempfile.TemporaryDirectory() as tmp:
                summary, _ = drive(spec, ends, Path(tmp) / "run")
    finally:
        ends.close()
    return summary


# --------------------------------------------------------------------------- executors
def run_local(requests: list[RunRequest], workers: int, on_row: Callable[[dict], None]) -> None:
    """On this machine's cores: a process pool (one worker: in this process)."""
    if workers <= 1:
        for req in requests:
            on_row(run_one(req))
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn, not fork: a forked worker would inherit the parent's threads and locks
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(run_one, req) for req in requests]
        for fut in as_completed(futures):
            on_row(fut.result())


def run_ray(requests: list[RunRequest], address: str, on_row: Callable[[dict], None]) -> None:
    """On a Ray cluster (``address``; ``local`` starts one on this machine)."""
    try:
        import ray
    except ImportError:
        raise SweepError("--ray needs the ray package: .venv/bin/pip install -e '.[ray]'") from None
    ray.init(address=None if address == "local" else address, include_dashboard=False,
             ignore_reinit_error=True, log_to_driver=False, logging_level=logging.ERROR)
    try:
        remote = ray.remote(run_one)
        pending = [remote.remote(req) for req in requests]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                on_row(ray.get(ref))
    finally:
        ray.shutdown()


# --------------------------------------------------------------------------- outputs
def write_csv(path: Path, rows: list[dict], override_keys: list[str]) -> list[str]:
    """sweep.csv: override columns (dotted paths, values as given), seed, every summary key, error."""
    rows = sorted(rows, key=lambda r: r["index"])  # the grid's order, whatever order they finished in
    summary_keys: list[str] = []
    fixed = set(override_keys) | {"seed", "error", "index"}
    for r in rows:
        for k in r:
            if k not in fixed and k not in summary_keys:
                summary_keys.append(k)
    header = [*override_keys, "seed", *summary_keys, "error"]
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, header, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in header})
    return header


def pareto_front(points: list[tuple[float, float]]) -> list[int]:
    """Indices of the non-dominated points (smaller is better on both), sorted by x."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best_y = [], math.inf
    for i in order:
        if points[i][1] < best_y:
            front.append(i)
            best_y = points[i][1]
    return front


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def plot(path: Path, rows: list[dict], override_keys: list[str],
         x_key: str = "chattering_steady_nm_per_s", y_key: str = "rms_steady_m") -> str:
    """sweep.png: a heat map of the median steady RMS over two overrides (one controller), else
    the Pareto plane (steady chattering vs steady RMS) per controller with its frontier."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ok = [r for r in rows if not r.get("error")]
    controllers = sorted({str(r.get("controller")) for r in rows})
    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    if len(override_keys) == 2 and len(controllers) == 1:
        kx, ky = override_keys
        xs = list(dict.fromkeys(str(r[kx]) for r in rows if kx in r))
        ys = list(dict.fromkeys(str(r[ky]) for r in rows if ky in r))
        grid_ = np.full((len(ys), len(xs)), np.nan)
        for j, yv in enumerate(ys):
            for i, xv in enumerate(xs):
                vals = [_num(r.get(y_key)) for r in ok if str(r.get(kx)) == xv and str(r.get(ky)) == yv]
                vals = [v for v in vals if math.isfinite(v)]
                if vals:
                    grid_[j, i] = float(np.median(vals)) * 1e3
        im = ax.imshow(grid_, origin="lower", cmap="viridis", aspect="auto")
        ax.set_xticks(range(len(xs)), xs)
        ax.set_yticks(range(len(ys)), ys)
        ax.set_xlabel(kx)
        ax.set_ylabel(ky)
        for j in range(len(ys)):
            for i in range(len(xs)):
                txt = "fail" if math.isnan(grid_[j, i]) else f"{grid_[j, i]:.3g}"
                ax.text(i, j, txt, ha="center", va="center", color="w", fontsize=8)
        fig.colorbar(im, label=f"median {y_key} [mm]")
        ax.set_title(f"{controllers[0]}: median {y_key} [mm]")
    else:
        for c in controllers:
            pts = [(_num(r.get(x_key)), _num(r.get(y_key)) * 1e3, r) for r in ok if str(r.get("controller")) == c]
            pts = [p for p in pts if math.isfinite(p[0]) and math.isfinite(p[1])]
            if not pts:
                continue
            line = ax.scatter([max(p[0], 1e-3) for p in pts], [max(p[1], 1e-6) for p in pts], label=c, s=18)
            front = pareto_front([(p[0], p[1]) for p in pts])
            if len(front) > 1:
                ax.plot([max(pts[i][0], 1e-3) for i in front], [max(pts[i][1], 1e-6) for i in front],
                        color=line.get_facecolor()[0], lw=1)
            if len(override_keys) == 1:
                for p in pts:
                    if override_keys[0] in p[2]:
                        ax.annotate(str(p[2][override_keys[0]]), (max(p[0], 1e-3), max(p[1], 1e-6)), fontsize=7,
                                    xytext=(3, 3), textcoords="offset points")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"{x_key}")
        ax.set_ylabel(f"{y_key} [mm]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        failed = len(rows) - len(ok)
        unsettled = sum(1 for r in ok if str(r.get("settled")) not in ("True", "true", "1"))
        ax.set_title(f"{len(rows)} runs: {failed} failed, {unsettled} did not settle"
                     + (f"; {override_keys[0]} labelled" if len(override_keys) == 1 else ""), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


@dataclass
class SweepResult:
    rows: list[dict] = field(default_factory=list)
    csv: str = ""
    png: str = ""

    @property
    def failed(self) -> int:
        return sum(1 for r in self.rows if r.get("error"))
