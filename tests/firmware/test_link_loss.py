"""A lost link never stalls the loop: measured with the real firmware in simavr behind socket://.

* the bench run (`host run --camera VIDEO --port socket://…`) with the harness killed mid-run:
  "link lost" at the step that sees the closed socket, the robot held, the loop stepping on,
  the run ended with stop_reason link_lost and exit status 3 after the grace;
* the link itself: with its reconnect stuck (the reopen blocks), every call the loop makes
  returns at once; when the harness is back, the link reconnects by itself, disarmed;
* line noise: every frame behind a 0x00 delimiter loses no command; without, the noise costs
  the command after it.

tools/measure_link_loss.py makes the measurements (the figures in its output are the issue's).
"""

from __future__ import annotations

import importlib.util
import json
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from host.interfaces import FirmwareState, WheelDuty

REPO = Path(__file__).resolve().parents[2]
TOOL = REPO / "tools" / "measure_link_loss.py"


def _tool():
    spec = importlib.util.spec_from_file_location("measure_link_loss", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.avr
@pytest.mark.slow
def test_bench_run_with_the_harness_killed_holds_the_robot_and_ends_link_lost(built_firmware):
    grace = 1.5
    r = subprocess.run([sys.executable, str(TOOL), "--kill-at", "1.5", "--grace", str(grace), "--json"],
                       capture_output=True, text=True, timeout=300, cwd=REPO)
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout.strip().splitlines()[-1])
    print(json.dumps({k: v for k, v in m.items() if k not in ("events", "stderr_tail")}))
    assert m["exit_status"] == 3 and m["stop_reason"] == "link_lost", m
    assert m["moving_before_loss"] > 20  # it was driving
    # seen from the closed socket at the first step after it, not by the telemetry-age rule (200 ms)
    assert "link lost (read failed" in m["link_lost_event"], m["link_lost_event"]  # EOF or reset
    assert m["telemetry_age_at_detection_ms"] < 200
    # held: zero duty, nothing driven, from that step to the end
    assert m["duty_max_during_loss"] == 0 and m["moving_during_loss"] == 0
    # the loop stepped on through the grace (a reconnect in its thread blocked it for seconds):
    # at least half the camera's frames in that time became steps
    assert m["steps_during_loss"] >= 0.5 * grace * 30
    ended = [e for e in m["events"] if e.endswith("run ended")]
    assert len(ended) == 1 and f"beyond the {grace:g} s grace" in ended[0]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _harness(port: int) -> subprocess.Popen:
    from sim.avr import DEFAULT_ELF, DEFAULT_HARNESS

    proc = subprocess.Popen([str(DEFAULT_HARNESS), str(DEFAULT_ELF), "--port", str(port), "--adc0", "2467",
                             "--free", "--realtime"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    assert proc.stdout.readline().startswith("port "), "harness did not start"
    return proc


@pytest.mark.avr
def test_link_calls_never_wait_for_a_stuck_reconnect_and_recover_by_themselves(built_firmware):
    from host.clock import WallClock
    from host.link import LinkConfig, ProtocolLink, open_serial

    port = _free_port()
    url = f"socket://127.0.0.1:{port}"
    cfg = LinkConfig(backoff_initial_s=0.05, backoff_max_s=0.2)
    harness = _harness(port)
    gate = threading.Event()  # the reconnect's reopen waits here: a loop that waited for it would hang
    reopen_calls, in_callers_thread = [], []
    caller = threading.current_thread()

    def reopen():
        reopen_calls.append(1)
        if threading.current_thread() is caller:  # the loop's thread would stall here
            in_callers_thread.append(1)
            raise OSError("reopened in the caller's thread")
        if not gate.wait(timeout=60):
            raise OSError("test gate never opened")
        return open_serial(url, cfg)

    link = ProtocolLink(open_serial(url, cfg), cfg, WallClock(), threaded=True, reopen=reopen, port_name=url)
    try:
        link.connect()
        link.arm()
        link.send_duty(WheelDuty(0.3, 0.3))
        harness.kill()
        harness.wait()
        while link.lost_since_s() is None:  # the reader sees the socket close (bounded by the test timeout)
            link.send_duty(WheelDuty(0.3, 0.3))
            time.sleep(0.005)
        assert link.lost_reason.startswith(("read failed", "write failed"))
        while not reopen_calls:
            time.sleep(0.005)
        # the reconnect is stuck in its reopen: everything the loop calls returns, nothing is sent
        sent = link.stats()["commands_sent"]
        for _ in range(100):
            link.send_duty(WheelDuty(0.3, 0.3))
            link.latest_telemetry()
        link.stop()
        assert not gate.is_set() and link.lost_since_s() is not None and not in_callers_thread
        assert link.stats()["commands_sent"] == sent and link.stats()["commands_dropped"] >= 100
        # the bridge comes back: the link reconnects in the background, disarmed, and can be re-armed
        harness = _harness(port)
        gate.set()
        for _ in range(2000):
            if link.lost_since_s() is None:
                break
            time.sleep(0.005)
        assert link.lost_since_s() is None and link.stats()["reconnects"] == 1 and not in_callers_thread
        tel = link.request_telemetry()
        assert tel is not None and tel.state == FirmwareState.DISARMED
        link.arm()
        link.send_duty(WheelDuty(0.5, 0.5))
        link.ping()  # a barrier: the command before it was handled
        tel = link.request_telemetry()
        assert tel.state == FirmwareState.ARMED and tel.duty.right == pytest.approx(128 / 255)
    finally:
        gate.set()
        link.close()
        harness.kill()
        harness.wait()


@pytest.mark.avr
def test_line_noise_costs_no_command_behind_the_leading_delimiter(built_firmware):
    res = _tool().measure_noise(400)
    with_, without = res["with_delimiter"], res["without_delimiter"]
    assert with_["lost"] == 0
    # without the delimiter nearly every burst (100) spoils the command after it (unless it held a 0x00)
    assert without["lost"] >= 0.8 * without["noise_bursts"]
