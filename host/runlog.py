"""The run record: a folder with the resolved configuration, one CSV row per control
step (flushed as it goes, so nothing is lost on a crash or Ctrl-C) and ``summary.json``."""

from __future__ import annotations

import array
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
    "driver",  # who drove: 0 the controller (or nobody, while held), 1 teleop from the browser, 2 from the terminal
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
    """The run folder. :meth:`step` only appends the row to a buffer of doubles; at least every
    ``flush_s`` (0.25 s) the buffer is formatted (the compiled formatter, ~1 µs a row) and
    written and flushed at once, so nothing older than that is lost on a crash or Ctrl-C.

    In the loop's own thread, not a writer thread: on these 2-core machines a second busy
    thread slowed the loop more than the formatting it took over (docs/performance.md)."""

    FLUSH_S = 0.25
    MAX_BATCH_ROWS = 2048  # a batch is written when it is this big, whatever the time

    def __init__(self, folder: Path, config: Mapping[str, Any]) -> None:
        self.folder = Path(folder)
        if self.folder.exists() and not self.folder.is_dir():
            raise FileExistsError(f"run folder '{self.folder}' is a file: give --log a folder name")
        self.folder.mkdir(parents=True, exist_ok=True)
        with open(self.folder / "config.yaml", "w", encoding="utf-8") as fh:
            yaml.safe_dump(_plain(config), fh, sort_keys=False)
        self._fh = open(self.folder / "steps.csv", "wb", buffering=0)  # every write goes to the file
        self._fh.write((",".join(STEP_COLUMNS) + "\n").encode())
        self.rows = 0
        (self.folder / "events.log").write_text("", encoding="utf-8")  # a reused folder starts afresh
        self._ncols = len(STEP_COLUMNS)
        self._buf = array.array("d")
        self._flushed_at = time.monotonic()
        self._formatter = RowFormatter(self._ncols)

    def step(self, values: Sequence[float]) -> None:
        """One row of :data:`STEP_COLUMNS` (floats; NaN where not applicable)."""
        buf = self._buf
        if type(values) is list:
            buf.fromlist(values)  # half the cost of extend: the loop's rows are lists
        else:
            buf.extend(values)
        self.rows += 1
        now = time.monotonic()
        if now - self._flushed_at > self.FLUSH_S or len(buf) >= self.MAX_BATCH_ROWS * self._ncols:
            self._write_buffer()
            self._flushed_at = now

    def _write_buffer(self) -> None:
        if self._buf:
            batch, self._buf = self._buf, array.array("d")
            self._formatter.write(self._fh, batch)

    def event(self, t_s: float, message: str) -> None:
        with open(self.folder / "events.log", "a", encoding="utf-8") as fh:
            fh.write(f"{t_s:.3f} {message}\n")

    def flush(self) -> None:
        """Every row so far written to the file."""
        if not self._fh.closed:
            self._write_buffer()

    def close(self, summary: Mapping[str, Any]) -> None:
        if not self._fh.closed:
            try:
                self._write_buffer()
            finally:
                self._fh.close()
        with open(self.folder / "summary.json", "w", encoding="utf-8") as fh:
            json.dump(_plain(summary), fh, indent=2)
            fh.write("\n")


class RowFormatter:
    """Rows of doubles → CSV lines, ``%.9g`` per value: the compiled formatter
    (host/native/rowfmt.c), else Python's %-format (the same text)."""

    CHUNK_ROWS = 512  # formatted into one reused buffer, a chunk at a time

    def __init__(self, ncols: int) -> None:
        from host import native

        self._ncols = ncols
        self._mod = native.load()
        self._row_format = ",".join(["%.9g"] * ncols) + "\n"
        self._out = None if self._mod is None else self._mod.ffi.new("char[]", 32 * self.CHUNK_ROWS * ncols + 1)

    def write(self, fh, batch: array.array) -> None:  # noqa: ANN001 (an unbuffered binary file)
        k = self.CHUNK_ROWS * self._ncols
        for i in range(0, len(batch), k):
            data = memoryview(self.format(batch[i:i + k]))
            while data:  # a raw file may take part of a write (a signal, a nearly full disk)
                data = data[fh.write(data):]

    def format(self, batch: array.array) -> bytes:
        rows = len(batch) // self._ncols
        if self._mod is not None:
            ffi, lib = self._mod.ffi, self._mod.lib
            cap = 32 * len(batch) + 1
            out = self._out if self._out is not None and len(self._out) >= cap else ffi.new("char[]", cap)
            n = lib.rowfmt_csv(ffi.from_buffer("double[]", batch), rows, self._ncols, out, cap)
            return ffi.buffer(out, n)[:]
        fmt, k = self._row_format, self._ncols
        return "".join([fmt % tuple(batch[i * k:(i + 1) * k]) for i in range(rows)]).encode()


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
