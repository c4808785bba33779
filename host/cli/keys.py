"""The terminal's keys during ``host run`` on a tty: Space = STOP, ``a`` = ARM, arrows = drive.

They go into the same :class:`host.operator.OperatorCommands` as the live view's buttons, so a
bench works without a browser. The terminal is put in cbreak mode (keys arrive one by one,
unechoed; Ctrl-C still interrupts) and restored when the run ends, whatever happens.

A terminal has no key-release event, so each arrow press drives for ``hold_s`` (0.6 s): a held
key repeats (after the terminal's repeat delay, typically 0.25–0.66 s) and keeps it going;
let go and the robot stops within ``hold_s``. Up/Down: forward/backward at the teleop speed
limit; Left/Right: turn in place (counter-clockwise / clockwise).
"""

from __future__ import annotations

import logging
import os
import select
import sys
import threading
from typing import TextIO

from host.operator import OperatorCommands, Refused

log = logging.getLogger(__name__)
SOURCE = "terminal"
ARROWS = {b"A": (1.0, 0.0), b"B": (-1.0, 0.0), b"C": (0.0, -1.0), b"D": (0.0, 1.0)}  # up, down, right, left
HELP = "keys: Space = STOP · a = ARM · arrows = drive (each press 0.6 s) · Ctrl-C ends the run"


class TerminalKeys:
    def __init__(self, operator: OperatorCommands, fd: int, hold_s: float = 0.6, out: TextIO | None = None) -> None:
        self.operator, self.fd, self.hold_s = operator, fd, hold_s
        self.out = out or sys.stderr
        self._saved: list | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._pending = b""
        self._hinted: set[str] = set()

    @property
    def active(self) -> bool:
        return self._thread is not None and not self._stop.is_set()

    def start(self) -> None:
        import termios
        import tty

        try:
            self._saved = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd, termios.TCSANOW)
        except termios.error as exc:  # not a terminal after all (or not ours): no keys, the run goes on
            log.warning("terminal keys off: %s", exc)
            self._saved = None
            return
        self._thread = threading.Thread(target=self._read_loop, name="terminal-keys", daemon=True)
        self._thread.start()
        print(HELP, file=self.out, flush=True)

    def close(self) -> None:
        """Stop reading and give the terminal back as it was; idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self._saved is not None:
            import termios

            try:
                termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
            except termios.error:
                pass
            self._saved = None

    def hint(self, text: str) -> None:
        """One line on the terminal, once per distinct text (a re-arm question, a refusal)."""
        if text not in self._hinted:
            self._hinted.add(text)
            print(text, file=self.out, flush=True)

    # ------------------------------------------------------------------ reading
    def _read_loop(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self.fd], [], [], 0.1)
                if not ready:
                    continue
                data = os.read(self.fd, 64)
            except OSError:
                return
            if not data:
                return  # the terminal went away
            self.feed(data)

    def feed(self, data: bytes) -> None:
        """Interpret key bytes (also from a test): escape sequences may arrive split."""
        buf = self._pending + data
        self._pending = b""
        i = 0
        while i < len(buf):
            c = buf[i:i + 1]
            if c == b"\x1b":
                seq = buf[i:i + 3]
                if len(seq) > 1 and seq[1:2] not in (b"[", b"O"):  # a lone Escape: skip it alone
                    i += 1
                    continue
                if len(seq) < 3:
                    self._pending = buf[i:]  # the rest of an arrow comes with the next read
                    return
                if seq[2:3] in ARROWS:  # ESC [ A (normal mode) or ESC O A (application mode)
                    self._drive(*ARROWS[seq[2:3]])
                i += 3
                continue
            if c == b" ":
                self.operator.stop(SOURCE)
                self.hint("STOP: motors stopped (a = ARM hands back to the controller)")
            elif c in (b"a", b"A"):
                self.operator.arm(SOURCE)
            i += 1

    def _drive(self, forward: float, turn: float) -> None:
        try:
            self.operator.teleop(forward, turn, SOURCE, hold_s=self.hold_s)
        except Refused as exc:
            self.hint(f"{exc} (a)")
