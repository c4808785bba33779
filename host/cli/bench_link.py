"""``host bench link``: link throughput, round-trip time and command-to-PWM latency.

Against the real firmware in simavr by default (built by ``make firmware``), or against a board
or WiFi bridge with ``--port`` (then without the cycle-level latency, which needs the simulator).

* ``commands_per_s``: SET_PWM commands the firmware applied per second while the host streams
  them as fast as the link takes them (simavr paced to real time, threaded link over
  ``socket://``); ``lost`` = sent - applied (firmware's own frame counter).
* ``wire_limit_per_s``: what the UART carries for this frame size (10 bits a byte at the baud
  rate the firmware really runs: 250000 exactly with U2X at 16 MHz, 117647 for 115200).
* ``rtt_ms_p50/p99``: PING/PONG round trips, one at a time.
* ``cmd_to_pwm_cycles``: median CPU cycles from the UART receiving a command's last byte (its
  0x00 delimiter) to the first motor-output register change (simavr lockstep run).
"""

from __future__ import annotations

import argparse
import logging
import statistics
import time
from pathlib import Path
from typing import Any, Optional

from host.clock import VirtualClock, WallClock
from host.interfaces import WheelDuty
from host.link import RESYNC, LinkConfig, ProtocolLink, open_link
from host.link import protocol as P
from host.cli import count, positive

log = logging.getLogger(__name__)
REPO = Path(__file__).resolve().parents[2]


def add_arguments(p: argparse.ArgumentParser) -> None:
    from host.cli.serial_ports import add_baud_argument

    p.add_argument("--port", help="bench a real board or bridge at this port/URL instead of simavr")
    p.add_argument("--elf", default=str(REPO / "firmware/build/uno/firmware.elf"),
                   help="firmware to run in simavr (default: the Uno L298N build)")
    p.add_argument("--seconds", type=positive(3600.0, "s"), default=2.0, help="length of the throughput run (default 2 s)")
    p.add_argument("--pings", type=count(1, 1_000_000), default=200, help="round trips to time (default 200)")
    add_baud_argument(p)


def _wire_limit(baud: int, frame_bytes: int) -> tuple[float, float]:
    ubrr = (16_000_000 // 4 // baud - 1) // 2  # the firmware's U2X setting at 16 MHz
    actual = 16_000_000 / (8 * (ubrr + 1))
    return actual, actual / 10.0 / frame_bytes


def _throughput(link: ProtocolLink, seconds: float, limit_per_s: float) -> tuple[float, int, int]:
    """Stream SET_PWM as fast as the link takes them; a PING after the last is the barrier.
    The link runs with telemetry on request only, so the firmware's rx_ok counter tells exactly
    how many frames it accepted: lost = sent - (delta rx_ok - PING - GET_TELEMETRY)."""
    tel0 = link.request_telemetry()
    if tel0 is None:
        raise OSError("no telemetry from the firmware")
    n = max(50, int(limit_per_s * seconds * 1.1))
    t0 = time.perf_counter()
    for i in range(n):
        link.send_duty(WheelDuty(0.3 + 0.001 * (i % 100), -0.3))
    link.ping(timeout_s=10.0 + 2 * seconds)
    t1 = time.perf_counter()
    tel = link.request_telemetry()
    if tel is None:
        raise OSError("no telemetry after the throughput run")
    applied = ((tel.error_counters["rx_ok"] - tel0.error_counters["rx_ok"]) & 0xFFFF) - 2
    return applied / (t1 - t0), max(0, n - applied), n


def _rtts(link: ProtocolLink, count: int) -> list[float]:
    out = []
    for _ in range(count):
        out.append(link.ping() * 1000.0)
    return out


def _pct(v: list[float], q: float) -> Optional[float]:
    if not v:
        return None
    s = sorted(v)
    return round(s[min(len(s) - 1, int(round(q / 100 * (len(s) - 1))))], 3)


def _latency_cycles(elf: str) -> tuple[int, int, int]:
    from sim.avr import AvrFirmware

    clock = VirtualClock()
    with AvrFirmware(elf, clock) as fw:
        link = ProtocolLink(fw.transport, LinkConfig(), clock)
        link.connect()
        link.arm()
        fw.reset_latency()
        for i in range(200):
            link.send_duty(WheelDuty(0.2 + 0.01 * (i % 9), -0.2 - 0.01 * (i % 5)))
            clock.sleep_until(clock.now_s() + 0.003)
        result = fw.latency_cycles()
        link.close()
    return result


def run(args: argparse.Namespace) -> dict[str, Any]:
    from host.link.baud import DEFAULT_BAUD

    args.baud = args.baud or DEFAULT_BAUD
    frame_bytes = len(RESYNC + P.set_pwm(1, 0, 0))  # the link sends each frame behind a delimiter
    baud_actual, limit = _wire_limit(args.baud, frame_bytes)
    cfg = LinkConfig(baudrate=args.baud, reply_timeout_s=0.5, telemetry_period_ms=0)
    fw = None
    sim_cpb = 0
    target = args.port
    if args.port is None:
        from sim.avr import AvrError, AvrFirmware

        if not Path(args.elf).exists():
            raise OSError(f"firmware {args.elf} not found: run 'make firmware' first")
        try:
            fw = AvrFirmware(args.elf, None, realtime=True)
        except AvrError as exc:
            raise OSError(str(exc)) from None
        target = f"simavr {Path(args.elf).parent.name}"
    try:
        link = open_link(fw.port_url if fw else args.port, cfg, WallClock())
        try:
            link.arm()
            rate, lost, sent = _throughput(link, args.seconds, limit)
            link.stop()
            rtts = _rtts(link, args.pings)
        finally:
            link.close()
        if fw is not None:
            sim_cpb = fw.stat()["cycles_per_byte"]  # after the firmware set the baud rate
    finally:
        if fw is not None:
            fw.close()
    lat: tuple[Optional[int], Optional[int], Optional[int]] = (None, None, None)
    if args.port is None:
        lat = _latency_cycles(args.elf)
    return {
        "commands_per_s": round(rate, 1),
        "wire_limit_per_s": round(limit, 1),
        "lost": lost,
        "rtt_ms_p50": _pct(rtts, 50),
        "rtt_ms_p99": _pct(rtts, 99),
        "cmd_to_pwm_cycles": lat[1],
        "cmd_to_pwm_cycles_max": lat[2],
        "cmd_to_pwm_samples": lat[0],
        "fraction_of_wire": round(rate / limit, 3),
        # simavr's UART model spends cycles_per_byte per byte (11 bit times, not 10)
        "sim_wire_limit_per_s": round(16e6 / sim_cpb / frame_bytes, 1) if sim_cpb else None,
        "commands_sent": sent,
        "frame_bytes": frame_bytes,
        "baud_actual": round(baud_actual),
        "rtt_ms_mean": round(statistics.fmean(rtts), 3) if rtts else None,
        "target": target,
        # docs/bench.md: no command lost; a command reaches the compare register within 2000 cycles
        "goals": {"lost": "<= 0", **({"cmd_to_pwm_cycles_max": "<= 2000"} if args.port is None else {})},
    }
