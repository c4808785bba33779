"""``host bench view``: what the live view costs the loop, with a client watching.

Runs the ``host bench sim`` scenario (bench, vision in the loop, 640×480 at 30 Hz) as fast as
it goes (``--speed 0``) in a subprocess, alternately without the view and with ``--view
127.0.0.1:0`` and a client in this process that pulls ``/stream.mjpg`` and polls
``/state.json`` like the page does. Alternating runs share the machine's noise; the result
is the medians of each kind and their ratio. The client's frame rate is on the wall clock:
the encoder is capped (15 fps by default), so at 20× real time it sees one camera frame in ~40.

``--control``: the view runs also have ``--view-control`` and the client sends ARM every 80 ms
(the page's rate while a key is held: the control endpoint, its checks and the mailbox under
load) — ARM, so the controller keeps driving and both kinds do the same work in the loop.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from dataclasses import dataclass

from host.cli import count, positive


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=positive(86400.0, "s"), default=60.0, help="simulated seconds per run (default 60)")
    p.add_argument("--repeats", type=count(1, 1000), default=3, help="runs of each kind, alternating; medians are reported")
    p.add_argument("--control", action="store_true",
                   help="with the controls on (--view-control) and the client posting ARM every 80 ms")


@dataclass
class _ClientStats:
    frames: int = 0
    jpeg_bytes: int = 0
    polls: int = 0
    samples: int = 0
    control_posts: int = 0
    control_refused: int = 0
    connected_at: float | None = None
    ended_at: float | None = None


def _watch(url: str, stats: _ClientStats, stop: threading.Event, token: str | None = None) -> list[threading.Thread]:
    """A browser's load: the MJPEG stream read as it comes, /state.json polled every 250 ms
    (and, with a token, a control command every 80 ms)."""

    def stream() -> None:
        try:
            with urllib.request.urlopen(url + "stream.mjpg", timeout=30) as r:
                stats.connected_at = time.perf_counter()
                while not stop.is_set():
                    line = r.readline()
                    if not line:
                        break
                    if line.startswith(b"Content-Length:"):
                        n = int(line.split(b":")[1])
                        r.readline()
                        stats.jpeg_bytes += len(r.read(n))
                        stats.frames += 1
        except OSError:
            pass  # the run ended: the server closed the connection
        stats.ended_at = time.perf_counter()

    def poll() -> None:
        since = 0
        while not stop.is_set():
            try:
                with urllib.request.urlopen(f"{url}state.json?since={since}", timeout=30) as r:
                    state = json.loads(r.read())
                since = state["trace"]["last_seq"]
                stats.samples += len(state["trace"]["t_s"])
                stats.polls += 1
            except OSError:
                break
            stop.wait(0.25)

    def control() -> None:
        while not stop.is_set():
            req = urllib.request.Request(url + "control/arm", data=b"{}", method="POST",
                                         headers={"X-Control-Token": token or "", "Content-Type": "application/json"})
            try:
                with urllib.request.urlopen(req, timeout=30) as r:
                    r.read()
                stats.control_posts += 1
            except urllib.error.HTTPError:
                stats.control_refused += 1
            except OSError:
                break
            stop.wait(0.08)

    threads = [threading.Thread(target=f, daemon=True) for f in ((stream, poll, control) if token else (stream, poll))]
    for t in threads:
        t.start()
    return threads


def _one_run(duration: float, view: bool, control: bool = False) -> tuple[dict, _ClientStats | None]:
    from host.cli import CliError

    with tempfile.TemporaryDirectory() as tmp:
        argv = [sys.executable, "-m", "host.cli", "run", "--sim", "--scenario", "bench", "--feedback", "vision",
                "--duration", str(duration), "--speed", "0", "--json", "--log", f"{tmp}/run"]
        if view:
            argv += ["--view", "127.0.0.1:0"] + (["--view-control"] if control else [])
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        stats, stop, threads, err_lines = _ClientStats(), threading.Event(), [], []

        def read_stderr() -> None:  # the URL comes first; keep draining so the run never blocks
            assert proc.stderr is not None
            for line in proc.stderr:
                err_lines.append(line)
                m = re.search(r"live view: (http://\S+)", line)
                if view and m and not threads:
                    base, _, fragment = m.group(1).partition("#")  # --view-control: #token=...
                    token = fragment[len("token="):] if fragment.startswith("token=") else None
                    threads.extend(_watch(base, stats, stop, token))

        reader = threading.Thread(target=read_stderr, daemon=True)
        reader.start()
        assert proc.stdout is not None
        out = proc.stdout.read()  # (not communicate(): it would read stderr too, racing the reader)
        proc.wait()
        reader.join(timeout=10)
        stop.set()
        for t in threads:
            t.join(timeout=10)
    if proc.returncode != 0:
        raise CliError(f"the sim run failed: {err_lines[-1].strip() if err_lines else proc.returncode}")
    if view and not threads:
        raise CliError("the run with --view printed no 'live view: URL' line")
    return json.loads(out.strip().splitlines()[-1]), (stats if view else None)


def run(args: argparse.Namespace) -> dict:
    plain: list[dict] = []
    viewed: list[tuple[dict, _ClientStats]] = []
    for _ in range(max(1, args.repeats)):  # alternate, so both kinds see the same machine load
        plain.append(_one_run(args.duration, view=False)[0])
        summary, stats = _one_run(args.duration, view=True, control=getattr(args, "control", False))
        viewed.append((summary, stats))  # type: ignore[arg-type]
    med = lambda runs, key: statistics.median(r[key] for r in runs)  # noqa: E731
    view_runs = [s for s, _ in viewed]
    rtf_plain, rtf_view = med(plain, "realtime_factor"), med(view_runs, "realtime_factor")
    client_fps = [c.frames / (c.ended_at - c.connected_at) for _, c in viewed
                  if c.connected_at is not None and c.ended_at is not None and c.ended_at > c.connected_at]
    return {
        "realtime_factor_no_view": round(rtf_plain, 2),
        "realtime_factor_view": round(rtf_view, 2),
        "realtime_factor_ratio": round(rtf_view / rtf_plain, 3),
        "host_ms_p99_no_view": round(med(plain, "host_ms_p99"), 3),
        "host_ms_p99_view": round(med(view_runs, "host_ms_p99"), 3),
        "host_ms_p50_no_view": round(med(plain, "host_ms_p50"), 3),
        "host_ms_p50_view": round(med(view_runs, "host_ms_p50"), 3),
        "realtime_factor_min_max_no_view": [round(min(r["realtime_factor"] for r in plain), 2),
                                            round(max(r["realtime_factor"] for r in plain), 2)],
        "realtime_factor_min_max_view": [round(min(r["realtime_factor"] for r in view_runs), 2),
                                         round(max(r["realtime_factor"] for r in view_runs), 2)],
        "host_ms_p99_min_max_view": [round(min(r["host_ms_p99"] for r in view_runs), 3),
                                     round(max(r["host_ms_p99"] for r in view_runs), 3)],
        "realtime_factor_runs_no_view": [round(r["realtime_factor"], 2) for r in plain],
        "realtime_factor_runs_view": [round(r["realtime_factor"], 2) for r in view_runs],
        "client_frames": [c.frames for _, c in viewed],
        "client_fps_median": round(statistics.median(client_fps), 1) if client_fps else 0.0,
        "client_kb_per_frame": round(sum(c.jpeg_bytes for _, c in viewed) / max(1, sum(c.frames for _, c in viewed))
                                     / 1024, 1),
        "client_trace_samples": [c.samples for _, c in viewed],
        "control": bool(getattr(args, "control", False)),
        "client_control_posts": [c.control_posts for _, c in viewed],
        "client_control_refused": [c.control_refused for _, c in viewed],
        "duration_s": args.duration,
        "goals": {"realtime_factor_ratio": ">= 0.8", "host_ms_p99_view": "<= 3"},
    }
