"""``host bench foxglove``: what serving Foxglove costs the loop, with a client subscribed.

As ``host bench view``: the ``host bench sim`` scenario (bench, vision in the loop, 640×480 at
30 Hz) as fast as it goes (``--speed 0``) in a subprocess, alternately without Foxglove and with
``--foxglove 127.0.0.1:0`` and a client in this process that speaks the Foxglove WebSocket
protocol (``websockets``) and subscribes to every channel. Alternating runs share the
machine's noise; the result is the medians of each kind and their ratio, with the min-max.
``--speed 1`` runs in real time instead, where the
host latency is the number that matters (the real-time factor is then pinned near 1).
As fast as it goes is the worst case for the loop: the publisher then takes its whole budget
(1000 rows and 30 frames per wall second) while the loop runs ~20× real time.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import re
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field

GOALS = {"realtime_factor_ratio": 0.8, "host_ms_p99_ratio": 1.5}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=30.0, help="simulated seconds per run (default 30)")
    p.add_argument("--repeats", type=int, default=3, help="runs of each kind, alternating; medians are reported")
    p.add_argument("--speed", type=float, default=0.0,
                   help="times real time (default 0: as fast as it goes; 1: real time, as --foxglove runs by default)")


@dataclass
class _ClientStats:
    messages: dict[str, int] = field(default_factory=dict)
    payload_bytes: int = 0
    connected_at: float | None = None
    ended_at: float | None = None


def _watch(url: str, stats: _ClientStats) -> threading.Thread:
    """A Foxglove client: subscribe to everything advertised, count what arrives, until the server closes."""

    async def client() -> None:
        import websockets

        try:
            async with websockets.connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
                                          max_size=None) as ws:
                stats.connected_at = time.perf_counter()
                topics: dict[int, str] = {}
                async for m in ws:
                    if isinstance(m, str):
                        d = json.loads(m)
                        if d.get("op") == "advertise":
                            subs = []
                            for c in d["channels"]:
                                topics[len(topics) + 1] = c["topic"]
                                subs.append({"id": len(topics), "channelId": c["id"]})
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    elif m[0] == 1:
                        sid = struct.unpack_from("<I", m, 1)[0]
                        stats.messages[topics[sid]] = stats.messages.get(topics[sid], 0) + 1
                        stats.payload_bytes += len(m) - 13
        except (OSError, Exception):  # noqa: BLE001 (the run ended: the server closed)
            pass
        stats.ended_at = time.perf_counter()

    thread = threading.Thread(target=lambda: asyncio.run(client()), daemon=True)
    thread.start()
    return thread


def _one_run(duration: float, foxglove: bool, speed: float = 0.0) -> tuple[dict, _ClientStats | None]:
    from host.cli import CliError

    with tempfile.TemporaryDirectory() as tmp:
        argv = [sys.executable, "-m", "host.cli", "run", "--sim", "--scenario", "bench", "--feedback", "vision",
                "--duration", str(duration), "--speed", str(speed), "--json", "--log", f"{tmp}/run", "-q"]
        if foxglove:
            argv += ["--foxglove", "127.0.0.1:0"]
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        stats, threads, err_lines = _ClientStats(), [], []

        def read_stderr() -> None:
            assert proc.stderr is not None
            for line in proc.stderr:
                err_lines.append(line)
                m = re.search(r"foxglove: (ws://\S+)", line)
                if foxglove and m and not threads:
                    threads.append(_watch(m.group(1), stats))

        reader = threading.Thread(target=read_stderr, daemon=True)
        reader.start()
        assert proc.stdout is not None
        out = proc.stdout.read()
        proc.wait()
        reader.join(timeout=10)
        for t in threads:
            t.join(timeout=10)
    if proc.returncode != 0:
        raise CliError(f"the sim run failed: {err_lines[-1].strip() if err_lines else proc.returncode}")
    if foxglove and not threads:
        raise CliError("the run with --foxglove printed no 'foxglove: ws://…' line")
    return json.loads(out.strip().splitlines()[-1]), (stats if foxglove else None)


def run(args: argparse.Namespace) -> dict:
    plain: list[dict] = []
    served: list[tuple[dict, _ClientStats]] = []
    for _ in range(max(1, args.repeats)):  # alternate, so both kinds see the same machine load
        plain.append(_one_run(args.duration, foxglove=False, speed=args.speed)[0])
        summary, stats = _one_run(args.duration, foxglove=True, speed=args.speed)
        served.append((summary, stats))  # type: ignore[arg-type]
    fox = [s for s, _ in served]
    med = lambda runs, key: statistics.median(r[key] for r in runs)  # noqa: E731
    span = lambda runs, key: [round(min(r[key] for r in runs), 3), round(max(r[key] for r in runs), 3)]  # noqa: E731
    rtf_ratio = med(fox, "realtime_factor") / med(plain, "realtime_factor")
    p99_ratio = med(fox, "host_ms_p99") / med(plain, "host_ms_p99")
    clients = [c for _, c in served]
    steps = [c.messages.get("/step", 0) for c in clients]
    images = [c.messages.get("/camera/image", 0) for c in clients]
    result = {
        "realtime_factor_no_foxglove": round(med(plain, "realtime_factor"), 2),
        "realtime_factor_foxglove": round(med(fox, "realtime_factor"), 2),
        "realtime_factor_ratio": round(rtf_ratio, 3),
        "realtime_factor_min_max_no_foxglove": span(plain, "realtime_factor"),
        "realtime_factor_min_max_foxglove": span(fox, "realtime_factor"),
        "host_ms_p50_no_foxglove": round(med(plain, "host_ms_p50"), 3),
        "host_ms_p50_foxglove": round(med(fox, "host_ms_p50"), 3),
        "host_ms_p99_no_foxglove": round(med(plain, "host_ms_p99"), 3),
        "host_ms_p99_foxglove": round(med(fox, "host_ms_p99"), 3),
        "host_ms_p99_ratio": round(p99_ratio, 3),
        "host_ms_p99_min_max_no_foxglove": span(plain, "host_ms_p99"),
        "host_ms_p99_min_max_foxglove": span(fox, "host_ms_p99"),
        "steps_per_run": [int(round(s["duration_s"] / s["period_s"])) for s in fox],
        "client_step_messages": steps,
        "client_image_messages": images,
        "client_mb": [round(c.payload_bytes / 1e6, 1) for c in clients],
        "duration_s": args.duration,
        "speed": args.speed,
        "repeats": args.repeats,
        "goals": {"realtime_factor_ratio": f">= {GOALS['realtime_factor_ratio']}",
                  "host_ms_p99_ratio": f"<= {GOALS['host_ms_p99_ratio']}", "client received steps and images": "> 0"},
    }
    misses = []
    if rtf_ratio < GOALS["realtime_factor_ratio"]:
        misses.append(f"realtime_factor_ratio {rtf_ratio:.3f} < {GOALS['realtime_factor_ratio']}")
    if p99_ratio > GOALS["host_ms_p99_ratio"]:
        misses.append(f"host_ms_p99_ratio {p99_ratio:.3f} > {GOALS['host_ms_p99_ratio']}")
    if not all(steps) or not all(images):
        misses.append("a client received no step or no image messages")
    result["goals_met"] = not misses
    result["misses"] = misses
    return result
