"""Reading a run's ``steps.csv`` fast, in fixed memory beyond the table itself, and saying
what is wrong with it (a row cut by a kill, damaged rows, a header and nothing else).

numpy's C reader does the parsing (``np.loadtxt``): 36 floats a row become one float64 table,
columns are views of it. Reading the rows into Python floats first, as before, took ~8x
longer and 10x the memory on a 300 s run at 1 kHz (``tools/bench_report.py`` measures it).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

log = logging.getLogger(__name__)

_CHUNK = 1 << 22  # bytes read at a time when counting rows


class StepsError(ValueError):
    """A steps.csv that cannot be read at all; the message names the file and what to do."""


@dataclass
class StepTable:
    columns: dict[str, np.ndarray]  # header name → one value per complete row (views of one table)
    rows: int
    problems: list[str] = field(default_factory=list)  # in plain words, for the user


def read_step_table(path: str | Path, usecols: Sequence[str] | None = None) -> StepTable:
    """The complete rows of ``path`` as float columns (``usecols``: only these, if present).

    A last row without its line end (the run was killed while writing) is left out and
    reported; so are damaged rows (wrong number of fields, not numbers), read around."""
    path = Path(path)
    with open(path, "rb") as fh:
        header_line = fh.readline()
        if not header_line.strip():
            raise StepsError(f"'{path}' is empty: the run was killed before it logged its header "
                             "(nothing to report; run it again)")
        header = header_line.decode("utf-8", errors="replace").strip().split(",")
        body_start = fh.tell()
        lines, last_byte = _count_lines(fh)
    problems: list[str] = []
    complete = lines
    if last_byte not in (None, b"\n"):
        problems.append(f"'{path}': the last row is cut (the run was killed while writing it): "
                        f"read the {complete} complete rows before it")
    wanted = [c for c in (usecols or header) if c in header]
    index = [header.index(c) for c in wanted]
    if complete == 0:
        table = np.empty((0, len(wanted)))
    else:
        try:
            with open(path, "rb") as fh:
                fh.seek(body_start)
                table = np.loadtxt(fh, delimiter=",", max_rows=complete, usecols=index, ndmin=2,
                                   dtype=float, encoding="utf-8")
            if table.shape[0] != complete:
                raise ValueError("blank lines")
        except ValueError:  # a damaged row (or empty cells of an old log): the careful way
            table, skipped = _read_carefully(path, len(header), index, complete)
            if skipped:
                problems.append(f"'{path}': {skipped} damaged rows (wrong number of fields, or not "
                                "numbers) were left out")
    columns = {name: table[:, i] for i, name in enumerate(wanted)}
    return StepTable(columns, int(table.shape[0]), problems)


def _count_lines(fh) -> tuple[int, bytes | None]:  # noqa: ANN001
    """Line ends from the current position, and the file's last byte (None: nothing after)."""
    lines, last = 0, None
    while block := fh.read(_CHUNK):
        lines += block.count(b"\n")
        last = block[-1:]
    return lines, last


def _read_carefully(path: Path, n_fields: int, index: list[int], complete: int) -> tuple[np.ndarray, int]:
    """Row by row into a preallocated table: good rows kept, damaged ones counted."""
    table = np.empty((complete, len(index)))
    kept = skipped = 0
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        fh.readline()
        for n, line in enumerate(fh):
            if n >= complete:
                break
            parts = line.rstrip("\r\n").split(",")
            if len(parts) != n_fields:
                skipped += 1 if line.strip() else 0
                continue
            try:
                table[kept] = [float(parts[i]) if parts[i] not in ("", "nan") else math.nan for i in index]
            except ValueError:
                skipped += 1
                continue
            kept += 1
    return table[:kept], skipped
