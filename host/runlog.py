"""The run record: a folder with the resolved configuration, one CSV row per control
step (flushed as it goes, so nothing is lost on a crash or Ctrl-C) and ``summary.json``."""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

STEP_COLUMNS = (
    "t_s",
    "x_m", "y_m", "theta_rad",  # measured (state feedback: true; vision: the newest tracker pose, NaN if lost)
    "x_est_m", "y_est_m", "theta_est_rad",  # the estimator's
    "x_true_m", "y_true_m", "theta_true_rad",  # ground truth (sim only, else empty)
    "x_ref_m", "y_ref_m", "theta_ref_rad",
    "e_x_m", "e_y_m", "e_theta_rad",  # reference − estimate
    "s_1", "s_2", "s_3",  # sliding variables (eq. (8))
    "k_hat_1", "k_hat_2", "k_hat_3",  # switching gains (eq. (16))
    "tau_r_nm", "tau_l_nm",  # torque applied (after limits)
    "tau_req_r_nm", "tau_req_l_nm",  # torque requested by the controller
    "duty_r", "duty_l",  # sent to the firmware
    "saturated", "tracking", "armed",  # flags (0/1)
    "latency_ms",  # capture → command (vision only)
    "moving",  # 1 when the controller drove the motors, 0 while motion is held
    "battery_v",  # from the firmware's telemetry (NaN without one): the torque → PWM map uses it
    "host_ms",  # wall time from the frame's arrival (or the tick) to the command written
    "telemetry_age_ms",  # how old the newest telemetry was at this step (NaN: none): the link-lost rule reads it
)


def default_run_dir(root: str | Path, scenario: str, controller: str) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"{stamp}-{scenario}-{controller}"
    path, n = base, 1
    while path.exists():
        n += 1
        path = Path(f"{base}-{n}")
    return path


class RunLog:
    def __init__(self, folder: Path, config: Mapping[str, Any]) -> None:
        self.folder = Path(folder)
        if self.folder.exists() and not self.folder.is_dir():
            raise FileExistsError(f"run folder '{self.folder}' is a file: give --log a folder name")
        self.folder.mkdir(parents=True, exist_ok=True)
        with open(self.folder / "config.yaml", "w", encoding="utf-8") as fh:
            yaml.safe_dump(_plain(config), fh, sort_keys=False)
        self._fh = open(self.folder / "steps.csv", "w", newline="", encoding="utf-8")
        self._fh.write(",".join(STEP_COLUMNS) + "\n")
        # one %-format per row: 4x faster than csv.writer on floats (bench control measures it)
        self._row_format = ",".join(["%.9g"] * len(STEP_COLUMNS)) + "\n"
        self.rows = 0
        (self.folder / "events.log").write_text("", encoding="utf-8")  # a reused folder starts afresh
        self._flushed_at = time.monotonic()

    def step(self, values: Sequence[float]) -> None:
        """One row of :data:`STEP_COLUMNS` (floats; NaN where not applicable)."""
        self._fh.write(self._row_format % tuple(values))
        now = time.monotonic()
        if now - self._flushed_at > 0.25:  # nothing older than 0.25 s is lost on a crash
            self._fh.flush()
            self._flushed_at = now

    def event(self, t_s: float, message: str) -> None:
        with open(self.folder / "events.log", "a", encoding="utf-8") as fh:
            fh.write(f"{t_s:.3f} {message}\n")

    def flush(self) -> None:
        if not self._fh.closed:
            self._fh.flush()

    def close(self, summary: Mapping[str, Any]) -> None:
        self._fh.flush()
        self._fh.close()
        with open(self.folder / "summary.json", "w", encoding="utf-8") as fh:
            json.dump(_plain(summary), fh, indent=2)
            fh.write("\n")


def _plain(obj: Any) -> Any:
    """Dataclasses, tuples and numpy scalars → YAML/JSON-safe values."""
    import dataclasses

    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {k: _plain(v) for k, v in dataclasses.asdict(obj).items()}
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


def read_steps(folder: str | Path) -> dict[str, np.ndarray]:
    """The step CSV as columns of floats (NaN where empty), complete rows only
    (:func:`host.steps_table.read_step_table` says what it left out)."""
    from host.steps_table import read_step_table

    path = Path(folder) / "steps.csv"
    if not path.is_file():
        raise FileNotFoundError(f"'{folder}' is not a run folder (no steps.csv): give the folder a run wrote")
    return read_step_table(path).columns
