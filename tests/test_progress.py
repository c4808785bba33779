"""Feedback: a progress bar on a terminal, plain lines in logs, nothing with --quiet, and
--json stdout that stays one machine-readable line."""

from __future__ import annotations

import io
import json
import os
import pty
import subprocess
import sys

from host.cli.progress import Progress

HOST = [sys.executable, "-m", "host.cli"]


def test_plain_lines_every_tenth_and_nothing_else() -> None:
    out = io.StringIO()
    p = Progress("job", 30.0, "s", stream=out, interactive=False)
    for k in range(0, 901):
        p.update(k / 30)
    p.close()
    lines = out.getvalue().splitlines()
    assert len(lines) == 10 and all(line.startswith("job: ") for line in lines)
    percents = [int(line.split()[1].rstrip("%")) for line in lines]
    assert percents == sorted(percents) and percents[-1] == 100 and "\r" not in out.getvalue()


def test_bar_redraws_in_place_and_ends_the_line() -> None:
    out = io.StringIO()
    p = Progress("job", 10, "frames", stream=out, interactive=True)
    p.update(5)
    p.close()
    text = out.getvalue()
    # one draw, one closing draw in place, then the line ends: a bar shows where it stopped
    assert text.startswith("\rjob [") and text.endswith("\n") and text.count("\r") == 2
    assert text.split("\r")[-1].strip().endswith("50% 5/10 frames")
    assert "#" * 15 + "." * 15 in text


def _run(args: list[str], tmp_path) -> subprocess.CompletedProcess:
    return subprocess.run(HOST + args, capture_output=True, text=True, timeout=120, cwd=tmp_path)


def test_json_stdout_stays_one_line_and_progress_goes_to_stderr(tmp_path) -> None:
    r = _run(["run", "--sim", "--scenario", "bench", "--feedback", "state", "--duration", "2", "--json",
              "--log", str(tmp_path / "a")], tmp_path)
    assert r.returncode == 0, r.stderr
    assert len(r.stdout.strip().splitlines()) == 1 and json.loads(r.stdout)["steps"] == 60
    progress = [line for line in r.stderr.splitlines() if line.startswith("host run: ")]
    assert len(progress) >= 9 and "\r" not in r.stderr


def test_quiet_prints_no_progress(tmp_path) -> None:
    r = _run(["run", "--sim", "--scenario", "bench", "--feedback", "state", "--duration", "2", "-q",
              "--log", str(tmp_path / "b")], tmp_path)
    assert r.returncode == 0 and r.stderr == ""
    assert "run folder:" in r.stdout


def test_a_terminal_gets_a_bar(tmp_path) -> None:
    master, slave = pty.openpty()
    proc = subprocess.Popen(HOST + ["run", "--sim", "--scenario", "bench", "--feedback", "state", "--duration", "2",
                                    "--log", str(tmp_path / "c")], stdin=slave, stdout=slave, stderr=slave,
                            cwd=tmp_path, close_fds=True)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    assert proc.wait(timeout=60) == 0
    text = b"".join(chunks).decode(errors="replace")
    assert "\rhost run [" in text and "#" in text and "run folder:" in text


def test_quiet_and_verbose_parse_before_and_after_any_subcommand() -> None:
    from host.cli import parse_args

    for argv in (["-q", "bench", "view"], ["bench", "view", "-q"], ["calibrate", "motor", "--sim", "--quiet"],
                 ["replay", "x", "-q"]):
        assert parse_args(argv).quiet is True, argv
    assert parse_args(["bench", "view"]).quiet is False
    assert parse_args(["run", "--sim", "-vv"]).verbose == 2
    assert parse_args(["-v", "run", "--sim"]).verbose == 1
    assert parse_args(["-v", "run", "--sim", "-v"]).verbose == 2  # counted wherever they stand
