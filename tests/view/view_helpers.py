"""Helpers of the live-view tests: a `host run --view` in a subprocess, as a user starts it."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
OUTPUT = REPO / "tests" / "output"  # gitignored: screenshots a human can look at after a run
URL_LINE = re.compile(r"live view: (http://\S+)")


@dataclass
class ViewRun:
    proc: subprocess.Popen
    url: str
    stderr_lines: list[str] = field(default_factory=list)

    def stop(self, timeout_s: float = 60.0) -> tuple[int, str]:
        """SIGTERM, as a user's Ctrl-C: the run ends between steps; returns (status, stdout)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        # wait, then read: communicate() would also read stderr, racing the drain thread
        # (stdout is one summary line: the pipe never fills)
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        assert self.proc.stdout is not None
        return self.proc.returncode, self.proc.stdout.read()


def start_view_run(*argv: str, log_dir: Path, timeout_s: float = 120.0) -> ViewRun:
    return start_with_view(["run", "--sim", "--log", str(log_dir), *argv], timeout_s)


def start_with_view(host_argv: list[str], timeout_s: float = 120.0) -> ViewRun:
    """``host <host_argv> --view 127.0.0.1:0 --json``, once it has printed its URL."""
    cmd = [sys.executable, "-m", "host.cli", *host_argv, "--view", "127.0.0.1:0", "--json"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    lines: list[str] = []
    found = threading.Event()
    url: list[str] = []

    def drain() -> None:  # keep reading stderr so the run never blocks on a full pipe
        for line in proc.stderr:
            lines.append(line)
            m = URL_LINE.search(line)
            if m and not url:
                url.append(m.group(1))
                found.set()
        found.set()

    threading.Thread(target=drain, daemon=True).start()
    found.wait(timeout_s)
    if not url:
        proc.kill()
        proc.wait()
        raise AssertionError(f"no 'live view: URL' line on stderr: {''.join(lines)[-2000:]}")
    return ViewRun(proc, url[0], lines)
