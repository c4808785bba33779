"""Progress of a sim run or a replay: a bar on a terminal, plain lines in logs and CI.

It writes to stderr, so ``--json`` output on stdout stays one machine-readable line, and
it costs the loop one comparison per step (the bar is redrawn at most 10 times a second).
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

BAR_WIDTH = 30
LINE_EVERY = 0.1  # plain lines: one per 10 %


class Progress:
    def __init__(self, label: str, total: float, unit: str = "", stream: TextIO | None = None,
                 interactive: bool | None = None) -> None:
        self.label, self.total, self.unit = label, max(float(total), 1e-12), unit
        self.stream = stream or sys.stderr
        if interactive is None:  # a bar only when a person is looking at both streams
            interactive = _isatty(sys.stdout) and _isatty(self.stream)
        self.interactive = interactive
        self._next = LINE_EVERY if not interactive else 0.0  # next fraction (lines) or redraw time (bar)
        self._done = 0.0
        self._closed = False

    def update(self, done: float) -> None:
        self._done = done
        if self.interactive:
            now = time.monotonic()
            if now >= self._next:
                self._next = now + 0.1
                self._draw()
        elif done >= self._next * self.total:
            while done >= self._next * self.total:
                self._next += LINE_EVERY
            self.stream.write(f"{self.label}: {self._text()}\n")
            self.stream.flush()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self.interactive:
            self._draw()
            self.stream.write("\n")
            self.stream.flush()

    def _text(self) -> str:
        frac = min(self._done / self.total, 1.0)
        digits = 1 if self.unit == "s" else 0  # seconds to a tenth; counts whole
        return (f"{100 * frac:3.0f}% {self._done:.{digits}f}/{self.total:.{digits}f}"
                f"{(' ' + self.unit) if self.unit else ''}")

    def _draw(self) -> None:
        frac = min(max(self._done / self.total, 0.0), 1.0)
        filled = int(round(frac * BAR_WIDTH))
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (BAR_WIDTH - filled)}] {self._text()}")
        self.stream.flush()


def _isatty(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False
