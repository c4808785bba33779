"""The terminal's keys during `host run` (issue 15 item 5): Space = STOP, a = ARM, arrows = drive,
through the same operator commands as the live view. End to end under a pseudo-terminal, as a
user's shell runs it; the run log says who drove, the plant's true pose says it moved."""

from __future__ import annotations

import json
import os
import pty
import select
import signal
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path

import numpy as np

from host.cli.keys import TerminalKeys
from host.operator import OperatorCommands, OperatorMode
from host.runlog import read_steps

REPO = Path(__file__).resolve().parents[1]


def test_key_bytes_become_operator_commands():
    ops = OperatorCommands()
    keys = TerminalKeys(ops, fd=-1, hold_s=0.6, out=open(os.devnull, "w"))
    keys.feed(b"\x1b[")  # an arrow split across two reads
    assert ops.take().mode is OperatorMode.AUTO
    keys.feed(b"A")
    d = ops.take()
    assert d.mode is OperatorMode.TELEOP and d.source == "terminal" and d.v_m_s > 0 and d.w_rad_s == 0
    keys.feed(b"\x1bOD")  # left, in the terminal's application mode: turn counter-clockwise in place
    d = ops.take()
    assert d.v_m_s == 0 and d.w_rad_s > 0
    keys.feed(b" ")
    assert ops.take().mode is OperatorMode.STOPPED
    keys.feed(b"\x1b[B")  # refused after STOP (a hint, no exception)
    assert ops.take().mode is OperatorMode.STOPPED and ops.counts["refused"] == 1
    keys.feed(b"\x1ba")  # a lone Escape, then a: the a still counts
    assert ops.take().mode is OperatorMode.AUTO
    keys.feed(b"xyz\x1b[Z")  # other keys do nothing
    assert ops.take().mode is OperatorMode.AUTO


def test_space_a_and_arrows_drive_a_run_under_a_pty(tmp_path):
    folder = tmp_path / "run"
    master, slave = pty.openpty()
    before = termios.tcgetattr(slave)
    proc = subprocess.Popen([sys.executable, "-m", "host.cli", "run", "--sim", "--feedback", "state", "--duration",
                             "600", "--speed", "1", "--json", "-q", "--log", str(folder)],
                            cwd=REPO, stdin=slave, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    started = threading.Event()

    def drain() -> None:
        for line in proc.stderr:
            lines.append(line)
            if line.startswith("keys:"):
                started.set()
        started.set()

    threading.Thread(target=drain, daemon=True).start()
    try:
        assert started.wait(120) and any(line.startswith("keys:") for line in lines), "".join(lines)

        def steps() -> int:
            path = folder / "steps.csv"  # (rows as flushed so far: the header line aside)
            return max(0, path.read_bytes().count(b"\n") - 1) if path.exists() else 0

        def wait_rows(n: int) -> None:
            deadline = time.monotonic() + 60
            while steps() < n and time.monotonic() < deadline:
                time.sleep(0.05)

        wait_rows(30)
        for _ in range(20):  # a held up-arrow: the terminal repeats it (here every 0.1 s)
            os.write(master, b"\x1b[A")
            time.sleep(0.1)
        time.sleep(1.0)  # let go: the press holds 0.6 s, then the robot stops
        os.write(master, b" ")
        wait_rows(steps() + 15)
        os.write(master, b"a")
        wait_rows(steps() + 30)
    finally:
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, "".join(lines)
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["operator"]["teleop"] == 20 and summary["operator"]["stop"] == 1 and summary["operator"]["arm"] == 1
    # the terminal is given back as it was (echo, line mode)
    assert termios.tcgetattr(slave) == before
    os.close(master)
    os.close(slave)

    cols = read_steps(folder)
    events = (folder / "events.log").read_text()
    drove = np.flatnonzero(cols["driver"] == 2)
    assert len(drove) > 30, "the arrows did not drive"
    assert np.all(cols["moving"][drove] == 0)
    x, y = cols["x_true_m"], cols["y_true_m"]
    assert np.hypot(x[drove[-1]] - x[drove[0]], y[drove[-1]] - y[drove[0]]) > 0.05, "teleop did not move the robot"
    assert "teleop (terminal): the operator drives" in events and "dead-man" in events
    assert "operator STOP (terminal)" in events and "operator ARM (terminal): the controller drives" in events
    t_stop = float(next(ln for ln in events.splitlines() if ln.endswith("operator STOP (terminal)")).split()[0])
    t_arm = float(next(ln for ln in events.splitlines() if "operator ARM (terminal)" in ln).split()[0])
    between = (cols["t_s"] >= t_stop) & (cols["t_s"] < t_arm - 1e-3)  # (events.log has 3 decimals)
    assert between.sum() >= 10 and np.all(cols["duty_r"][between] == 0) and np.all(cols["duty_l"][between] == 0)
    assert cols["moving"][cols["t_s"] > t_arm + 0.1].all(), "ARM did not hand back to the controller"


def test_no_keys_without_a_terminal_or_with_no_keys(host_cli, tmp_path):
    r = host_cli("run", "--sim", "--feedback", "state", "--duration", "1", "--json", "--log", str(tmp_path / "a"))
    # (host_cli's stdin is not a terminal)
    assert r.returncode == 0 and "keys:" not in r.stderr
    assert "operator" not in json.loads(r.stdout.strip().splitlines()[-1])
    master, slave = pty.openpty()
    try:
        p = subprocess.run([sys.executable, "-m", "host.cli", "run", "--sim", "--feedback", "state", "--duration", "1",
                            "--json", "--no-keys", "--log", str(tmp_path / "b")], cwd=REPO, stdin=slave,
                           capture_output=True, text=True, timeout=120)
    finally:
        os.close(master)
        os.close(slave)
    assert p.returncode == 0 and "keys:" not in p.stderr, p.stderr


def test_view_control_needs_view_and_localhost(host_cli):
    r = host_cli("run", "--sim", "--duration", "1", "--view-control")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--view" in r.stderr
    r = host_cli("run", "--sim", "--duration", "1", "--view", "0.0.0.0:0", "--view-control")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "--allow-remote-control" in r.stderr and "Traceback" not in r.stderr
