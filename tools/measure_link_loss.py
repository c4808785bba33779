#!/usr/bin/env python3
"""Measure what a lost link does to a bench run, with the real firmware in simavr.

    .venv/bin/python tools/measure_link_loss.py [--kill-at 1.5] [--grace 1.5] [--json]
    .venv/bin/python tools/measure_link_loss.py --noise [--commands 2000] [--json]

Link loss: ``host run --camera VIDEO --port socket://…`` (the bench path: camera thread,
tracker, threaded serial link) against the firmware free-running in simavr behind a TCP socket,
as a WiFi bridge presents it; the harness is killed (SIGKILL) once the run has logged
``--kill-at`` seconds. Reported from the run's own log: the loop period before and during the
loss, the time from the last telemetry received to "link lost" in events.log (an upper bound of
the time from the kill: the firmware reports every 50 ms), the duties sent during the loss, the
stop reason and the exit status.

Noise (``--noise``): the firmware in simavr in lockstep (deterministic); before one command in
four, a burst of 1-12 random bytes on the wire. Counts the SET_PWM frames the firmware accepted
(its rx_ok counter) when each frame goes behind a 0x00 delimiter (what the link sends) and when
it does not.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
FPS = 30.0


def render_video(out: Path, seconds: float, radius_m: float = 0.3) -> Path:
    """A robot driving a circle, drawn by the software camera (the bench fixture's video)."""
    import cv2

    from host.interfaces import Pose2D
    from sim.camera import MarkerRenderer, load_software_camera_config

    cfg = load_software_camera_config()
    renderer = MarkerRenderer(cfg, seed=3)
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (cfg.camera.width_px, cfg.camera.height_px))
    for k in range(int(seconds * FPS)):
        phase = 0.2 / radius_m * k / FPS
        pose = Pose2D(radius_m * math.cos(phase), radius_m * math.sin(phase), phase + math.pi / 2)
        writer.write(renderer.render(k / FPS, {"robot": pose}, k).image)
    writer.release()
    return out


def bench_calibration(folder: Path) -> Path:
    data = REPO / "host" / "data"
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(data / "camera" / "bench_640x480.yaml", folder / "camera.yaml")
    shutil.copy(data / "camera" / "bench_floor.yaml", folder / "floor.yaml")
    shutil.copy(data / "markers" / "bench_robot.yaml", folder / "markers.yaml")
    return folder


def _last_t(steps: Path) -> float:
    try:
        lines = steps.read_text().strip().splitlines()
    except OSError:
        return -1.0
    if len(lines) < 2:
        return -1.0
    try:
        return float(lines[-1].split(",")[0])
    except ValueError:  # a row cut by the flush
        return float(lines[-2].split(",")[0]) if len(lines) > 2 else -1.0


def measure_loss(work: Path, kill_at_s: float, grace_s: float, video: Path | None = None) -> dict:
    from host.runlog import read_steps
    from sim.avr import AvrFirmware

    video = video or render_video(work / "circle.avi", kill_at_s + grace_s + 3.0)
    calib = bench_calibration(work / "bench")
    run = work / "run"
    fw = AvrFirmware(clock=None, realtime=True)
    try:
        proc = subprocess.Popen([sys.executable, "-m", "host.cli", "run", "--camera", str(video), "--port", fw.port_url,
                                 "--calibration", str(calib), "--yes", "--duration", str(kill_at_s + grace_s + 2.0),
                                 "--link-grace", str(grace_s), "--log", str(run), "--json"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
        deadline = time.monotonic() + 120
        while _last_t(run / "steps.csv") < kill_at_s and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        fw._proc.send_signal(signal.SIGKILL)  # the bridge dies: the socket closes under the host
        out, err = proc.communicate(timeout=120)
    finally:
        fw.close()
    cols = read_steps(run)
    events = (run / "events.log").read_text().splitlines()
    summary = json.loads((run / "summary.json").read_text())
    lost = [e for e in events if "motion held: link lost" in e]
    t = cols["t_s"]
    res: dict = {"exit_status": proc.returncode, "stop_reason": summary.get("stop_reason"), "events": events,
                 "steps": int(len(t)), "kill_at_s": kill_at_s, "grace_s": grace_s,
                 "stderr_tail": err.strip().splitlines()[-3:]}
    if not lost:
        return res
    t_lost = float(lost[0].split()[0])
    before, during = t < t_lost, t >= t_lost
    age_s = cols["telemetry_age_ms"] / 1e3
    t_last_telemetry = float(np.nanmax((t - age_s)[before]))
    gaps_before = np.diff(t[before & (t > 0.5)])
    gaps_during = np.diff(t[during])
    res.update({
        "link_lost_event": lost[0],
        "link_lost_at_s": t_lost,
        "time_to_link_lost_ms": 1e3 * (t_lost - t_last_telemetry),  # from the last telemetry: ≥ from the kill
        "telemetry_age_at_detection_ms": float(cols["telemetry_age_ms"][during][0]),
        "period_before_ms_median": 1e3 * float(np.median(gaps_before)),
        "period_before_ms_max": 1e3 * float(np.max(gaps_before)),
        "period_during_loss_ms_median": 1e3 * float(np.median(gaps_during)) if len(gaps_during) else None,
        "period_during_loss_ms_max": 1e3 * float(np.max(gaps_during)) if len(gaps_during) else None,
        "steps_during_loss": int(during.sum()),
        "loss_logged_s": float(t[during][-1] - t_lost) if during.any() else 0.0,
        "duty_max_during_loss": float(np.max(np.abs(np.concatenate([cols["duty_r"][during], cols["duty_l"][during]])))),
        "moving_during_loss": int(cols["moving"][during].sum()),
        "moving_before_loss": int(cols["moving"][before].sum()),
    })
    return res


def measure_noise(commands: int, seed: int = 1) -> dict:
    """SET_PWM frames the firmware accepts under line noise, with and without the leading 0x00."""
    from host.clock import VirtualClock
    from host.interfaces import WheelDuty
    from host.link import RESYNC, LinkConfig, ProtocolLink
    from host.link import protocol as P
    from sim.avr import AvrFirmware

    out = {}
    for prefixed in (True, False):
        rng = random.Random(seed)
        clock = VirtualClock()
        with AvrFirmware(clock=clock) as fw:
            link = ProtocolLink(fw.transport, LinkConfig(telemetry_period_ms=0, failsafe_timeout_ms=5000), clock)
            link.connect()
            link.arm()
            before = link.request_telemetry().error_counters["rx_ok"]
            bursts = 0
            for i in range(commands):
                if i % 4 == 0:
                    fw.transport.write(bytes(rng.randrange(256) for _ in range(rng.randint(1, 12))))
                    bursts += 1
                duty = WheelDuty(0.1 + 0.001 * (i % 50), -0.1)
                if prefixed:
                    link.send_duty(duty)
                else:  # the frame alone, as the host sent it before
                    fw.transport.write(P.set_pwm(link._next_seq(), P.duty_to_counts(duty.right),
                                                 P.duty_to_counts(duty.left)))
                clock.sleep_until(clock.now_s() + 0.004)
            clock.sleep_until(clock.now_s() + 0.05)
            # one clean frame closes whatever the last burst left open
            fw.transport.write(RESYNC)
            tel = link.request_telemetry()
            accepted = tel.error_counters["rx_ok"] - before - 1  # (the GET_TELEMETRY itself)
            link.close()
        out["with_delimiter" if prefixed else "without_delimiter"] = {
            "commands": commands, "noise_bursts": bursts, "accepted": int(accepted),
            "lost": int(commands - accepted), "lost_fraction": (commands - accepted) / commands}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kill-at", type=float, default=1.5, help="kill the harness once the run logged this many s")
    ap.add_argument("--grace", type=float, default=1.5, help="--link-grace of the run (s)")
    ap.add_argument("--noise", action="store_true", help="the line-noise soak instead")
    ap.add_argument("--commands", type=int, default=2000, help="noise soak: SET_PWM frames per variant")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    if args.noise:
        res = measure_noise(args.commands)
    else:
        with tempfile.TemporaryDirectory(prefix="link-loss-") as tmp:
            res = measure_loss(Path(tmp), args.kill_at, args.grace)
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
