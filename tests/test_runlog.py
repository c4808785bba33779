"""The run log: every row written, in order, as ``%.9g`` text; written as the run goes (nothing
older than the flush interval is left in memory), whatever the batch sizes."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from host import runlog
from host.runlog import STEP_COLUMNS, RunLog, read_steps


class FakeMonotonic:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


@pytest.mark.parametrize("compiled", [True, False])
def test_every_row_reaches_the_file_in_order(tmp_path, monkeypatch, compiled):
    if not compiled:
        monkeypatch.setenv("HOST_NATIVE", "0")
    clock = FakeMonotonic()
    monkeypatch.setattr(runlog.time, "monotonic", clock)
    monkeypatch.setattr(RunLog, "MAX_BATCH_ROWS", 97)  # batches cut by size and by time, both
    log = RunLog(tmp_path / "run", {"a": 1})
    assert (log._formatter._mod is not None) is compiled
    rng = random.Random(1)
    rows = []
    for k in range(5000):
        row = [float(k)] + [rng.choice([math.nan, rng.uniform(-5, 5), 0.0, 1.0]) for _ in STEP_COLUMNS[1:]]
        rows.append(row)
        log.step(row)
        clock.t += rng.choice([0.0, 0.0, 0.001, 0.3])
    log.close({"steps": len(rows)})
    steps = read_steps(tmp_path / "run")
    table = np.array(rows)
    assert len(steps["t_s"]) == len(rows)
    for i, name in enumerate(STEP_COLUMNS):  # %.9g: 9 significant digits
        np.testing.assert_allclose(steps[name], table[:, i], rtol=1e-8, atol=0, equal_nan=True, err_msg=name)


def test_rows_are_written_after_the_flush_interval_without_a_flush(tmp_path, monkeypatch):
    """Nothing older than 0.25 s stays in memory: a step after the interval writes the batch to
    the file (flush never called)."""
    clock = FakeMonotonic()
    monkeypatch.setattr(runlog.time, "monotonic", clock)
    log = RunLog(tmp_path / "run", {})
    path = tmp_path / "run" / "steps.csv"
    header = path.read_text()
    assert header.strip() == ",".join(STEP_COLUMNS)  # the header is on disk at once
    for k in range(10):
        log.step([float(k)] * len(STEP_COLUMNS))
    assert path.read_text() == header  # within the interval: buffered
    clock.t += RunLog.FLUSH_S + 0.01
    log.step([10.0] * len(STEP_COLUMNS))
    assert path.read_text().count("\n") == 12  # header + 11 rows, on disk
    log.close({})


def test_a_write_error_is_reported_not_lost(tmp_path, monkeypatch):
    log = RunLog(tmp_path / "run", {})

    class FullDisk:
        closed = False

        def write(self, data):  # noqa: ANN001
            raise OSError("No space left on device")

    real = log._fh
    monkeypatch.setattr(log, "_fh", FullDisk())
    log.step([1.0] * len(STEP_COLUMNS))
    with pytest.raises(OSError, match="No space left"):
        log.flush()
    real.close()


def test_a_partial_write_is_finished_not_dropped(tmp_path, monkeypatch):
    """The steps file is unbuffered: a write that takes only part of the bytes (POSIX allows it)
    must be continued, not lose the rest of the batch."""
    log = RunLog(tmp_path / "run", {})
    real = log._fh

    class Trickle:  # takes at most 1000 bytes a call, as a raw file may
        closed = False

        def write(self, data):  # noqa: ANN001
            return real.write(bytes(data[:1000]))

    monkeypatch.setattr(log, "_fh", Trickle())
    rows = [[float(k) + 0.123456789] * len(STEP_COLUMNS) for k in range(300)]
    for row in rows:
        log.step(row)
    log.flush()
    real.close()
    steps = read_steps(tmp_path / "run")
    np.testing.assert_allclose(steps["t_s"], [r[0] for r in rows], rtol=1e-8)
