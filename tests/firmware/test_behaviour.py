"""Behaviour of the firmware, the same test cases against the in-process model and against the
real firmware in simavr (lockstep with the virtual clock), both through the host's real link.
This is what keeps sim/firmware_model.py in step with the C firmware."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from host.clock import VirtualClock
from host.interfaces import FirmwareState, WheelDuty
from host.link import LinkConfig, ProtocolLink
from host.link import protocol as P

ELF = Path(__file__).resolve().parents[2] / "firmware/build/uno/firmware.elf"
Q = 1.0 / 128  # 8-bit quantisation (and fast-PWM (OCR+1)/256 on the AVR)


class Backend:
    def __init__(self, kind: str, clock: VirtualClock, fw) -> None:
        self.kind, self.clock, self.fw = kind, clock, fw

    def advance(self, dt: float) -> None:
        self.clock.sleep_until(self.clock.now_s() + dt)

    def new_link(self, **cfg) -> ProtocolLink:
        return ProtocolLink(self.fw.transport, LinkConfig(**cfg), self.clock, threaded=False)


@pytest.fixture(params=["model", "model-python", pytest.param("avr", marks=pytest.mark.avr)])
def backend(request):
    clock = VirtualClock()
    if request.param.startswith("model"):
        from sim.firmware_model import FirmwareModel

        # the compiled model (the board's C core) and its Python port: both must behave alike
        yield Backend("model", clock, FirmwareModel(clock, native=request.param == "model"))
        return
    request.getfixturevalue("built_firmware")
    from sim.avr import AvrFirmware

    fw = AvrFirmware(ELF, clock)
    try:
        yield Backend("avr", clock, fw)
    finally:
        fw.close()


def _drive(b: Backend, link: ProtocolLink, duty: WheelDuty, seconds: float, period: float = 0.02) -> int:
    seq = 0
    t_end = b.clock.now_s() + seconds
    while b.clock.now_s() < t_end:
        seq = link.send_duty(duty)
        b.advance(period)
    return seq


def test_boots_disarmed_and_rejects_wheel_commands(backend):
    link = backend.new_link()
    info = link.connect()
    assert info.protocol_version == P.PROTOCOL_VERSION and info.pwm_max == 255
    assert info.failsafe_timeout_ms == 250
    link.send_duty(WheelDuty(0.8, 0.8))
    backend.advance(0.05)
    assert backend.fw.motor_duty() == (0.0, 0.0)
    tel = link.latest_telemetry()
    assert tel is not None and tel.state == FirmwareState.DISARMED
    assert link.stats()["naks"].get("not_armed", 0) >= 1


def test_arm_then_duty_reaches_the_motor_outputs(backend):
    link = backend.new_link()
    link.connect()
    link.arm()
    seq = link.send_duty(WheelDuty(0.5, -0.25))
    backend.advance(0.01)
    r, l = backend.fw.motor_duty()
    assert abs(r - 0.5) <= Q and abs(l + 0.25) <= Q
    backend.advance(0.06)
    tel = link.latest_telemetry()
    assert tel.state == FirmwareState.ARMED and tel.seq_applied == seq
    assert tel.duty.right == pytest.approx(128 / 255) and tel.duty.left == pytest.approx(-64 / 255)


def test_failsafe_stops_within_the_timeout_by_the_firmware_clock(backend):
    link = backend.new_link(telemetry_period_ms=10)
    link.connect()
    link.arm()
    _drive(backend, link, WheelDuty(0.6, 0.6), 0.5)
    assert backend.fw.motor_duty()[0] > 0.5
    link.send_duty(WheelDuty(0.6, 0.6))
    t_cmd = link.request_telemetry().firmware_time_ms  # the request follows the command: ~1 ms later
    duties = []
    n0 = len(link.telemetry_log)
    for _ in range(40):  # 400 ms without commands
        backend.advance(0.01)
        link.latest_telemetry()
        duties.append((link.telemetry_log[-1].state, backend.fw.motor_duty()))
    states = [(t.firmware_time_ms, t.state) for t in list(link.telemetry_log)[n0:]]
    first_failsafe = next(t for t, s in states if s == FirmwareState.FAILSAFE)
    # by the firmware's own clock: stopped after 250 ms (+1 ms tick, +2 ms for the command's age)
    assert 245 <= first_failsafe - t_cmd <= 253, (t_cmd, first_failsafe)
    print(f"{backend.kind}: FAILSAFE {first_failsafe - t_cmd} ms (firmware clock) after the last command")
    assert all(d == (0.0, 0.0) for s, d in duties if s == FirmwareState.FAILSAFE)
    assert all(s == FirmwareState.ARMED for t, s in states if t - t_cmd < 245)
    # failsafe needs an explicit re-arm
    link.send_duty(WheelDuty(0.6, 0.6))
    backend.advance(0.02)
    assert backend.fw.motor_duty() == (0.0, 0.0)
    link.arm()
    link.send_duty(WheelDuty(0.6, 0.6))
    backend.advance(0.02)
    assert backend.fw.motor_duty()[0] > 0.5


def test_pwm_limit_and_slew(backend):
    link = backend.new_link(pwm_limit=128, slew_per_s=1000)  # 1 count per ms
    link.connect()
    link.arm()
    link.send_duty(WheelDuty(1.0, -1.0))
    backend.advance(0.05)
    r, l = backend.fw.motor_duty()
    assert 40 / 255 <= r <= 60 / 255 and -60 / 255 <= l <= -40 / 255, (r, l)  # slewing
    _drive(backend, link, WheelDuty(1.0, -1.0), 0.2)
    r, l = backend.fw.motor_duty()
    assert abs(r - 128 / 255) <= Q and abs(l + 128 / 255) <= Q  # limited


def test_stop_and_close_send_stop(backend):
    link = backend.new_link()
    link.connect()
    link.arm()
    _drive(backend, link, WheelDuty(0.4, 0.4), 0.1)
    link.stop()
    backend.advance(0.02)
    assert backend.fw.motor_duty() == (0.0, 0.0)
    assert link.request_telemetry().state == FirmwareState.DISARMED
    link.arm()
    _drive(backend, link, WheelDuty(0.4, 0.4), 0.1)
    link.close()  # well before the failsafe would fire
    backend.advance(0.02)
    assert backend.fw.motor_duty() == (0.0, 0.0)


def test_host_restart_reconnects_and_is_disarmed(backend):
    link = backend.new_link()
    link.connect()
    link.arm()
    _drive(backend, link, WheelDuty(0.3, 0.3), 0.1)
    link._t.close()  # the host dies without sending stop
    backend.advance(0.4)  # the failsafe stops the robot
    assert backend.fw.motor_duty() == (0.0, 0.0)
    link2 = backend.new_link()  # the host restarts (a new connection on the AVR)
    link2.connect()
    tel = link2.request_telemetry()
    assert tel.state == FirmwareState.DISARMED
    link2.arm()
    _drive(backend, link2, WheelDuty(-0.3, 0.3), 0.05)
    r, l = backend.fw.motor_duty()
    assert abs(r + 0.3) <= Q and abs(l - 0.3) <= Q


def test_soak_random_bytes_and_bit_flips_move_nothing(backend):
    rng = random.Random(4)
    link = backend.new_link()
    link.connect()
    # 1) disarmed: nothing received may move a motor
    for _ in range(60):
        link._send(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80))))
        good = bytearray(P.set_pwm(rng.randrange(1, 65535), 200, -200))
        good[rng.randrange(len(good) - 1)] ^= 1 << rng.randrange(8)
        link._send(bytes(good))
        backend.advance(0.005)
        assert backend.fw.motor_duty() == (0.0, 0.0)
    # 2) armed at a held duty: corrupted commands for other duties never take effect
    link._send(b"\x00")  # resync after the garbage
    link.arm()
    for _ in range(40):
        link.send_duty(WheelDuty(0.2, 0.2))
        bad = bytearray(P.set_pwm(rng.randrange(1, 65535), 255, -255))
        bad[rng.randrange(len(bad) - 1)] ^= 1 << rng.randrange(8)
        link._send(bytes(bad) + bytes(rng.randrange(1, 256) for _ in range(rng.randrange(0, 40))) + b"\x00")
        backend.advance(0.01)
        r, l = backend.fw.motor_duty()
        assert abs(r - 0.2) <= Q and abs(l - 0.2) <= Q, (r, l)
    # still alive, counted the damage, never reset
    assert link.ping() < 0.1
    tel = link.request_telemetry()
    assert tel.error_counters["crc"] + tel.error_counters["frame"] > 50
    assert tel.state == FirmwareState.ARMED and link.stats()["firmware_resets"] == 0
    if backend.kind == "avr":
        st = backend.fw.stat()
        assert st["resets"] == 0 and st["crashed"] == 0


@pytest.mark.avr
def test_model_and_avr_drive_the_same_outputs(built_firmware):
    """One random session (duties, gaps that trip the failsafe, re-arms, stops, a new config)
    against both: the motor outputs agree at every sample, away from the switching instants."""
    from sim.avr import AvrFirmware
    from sim.firmware_model import FirmwareModel

    rng = random.Random(11)
    script = []  # (time offset s, action, args)
    t = 0.0
    for _ in range(120):
        r = rng.random()
        if r < 0.75:
            script.append((t, "duty", (rng.uniform(-1, 1), rng.uniform(-1, 1))))
            t += rng.choice([0.02, 0.03, 0.05])
        elif r < 0.85:
            t += 0.35  # gap longer than the failsafe
            script.append((t, "arm", None))
            t += 0.02
        elif r < 0.92:
            script.append((t, "stop", None))
            t += 0.03
            script.append((t, "arm", None))
            t += 0.02
        else:
            script.append((t, "limit", rng.choice([100, 200, 255])))
            t += 0.02
    results = {}
    for kind in ("model", "avr"):
        clock = VirtualClock()
        fw = FirmwareModel(clock) if kind == "model" else AvrFirmware(ELF, clock)
        try:
            link = ProtocolLink(fw.transport, LinkConfig(), clock)
            link.connect()
            link.arm()
            t0 = clock.now_s()
            samples = []
            for i, (dt, action, arg) in enumerate(script):
                clock.sleep_until(t0 + dt)
                if action == "duty":
                    link.send_duty(WheelDuty(*arg))
                elif action == "arm":
                    link.arm()
                elif action == "stop":
                    link.stop()
                else:
                    link._send(P.config(link._next_seq(), P.Config(pwm_limit=arg)))
                nxt = t0 + (script[i + 1][0] if i + 1 < len(script) else dt + 0.02)
                clock.sleep_until(max(clock.now_s(), (clock.now_s() + nxt) / 2))  # midway to the next action
                samples.append(fw.motor_duty())
                clock.sleep_until(max(clock.now_s(), nxt - 0.005))  # and just before it (failsafe gaps)
                samples.append(fw.motor_duty())
            results[kind] = samples
        finally:
            if kind == "avr":
                fw.close()
    bad = [(i, m, a) for i, (m, a) in enumerate(zip(results["model"], results["avr"]))
           if abs(m[0] - a[0]) > Q or abs(m[1] - a[1]) > Q]
    assert not bad, bad[:5]
    assert sum(1 for m in results["model"] if m != (0.0, 0.0)) > 60  # the session really drove
    assert sum(1 for m in results["model"][1::2] if m == (0.0, 0.0)) >= 10  # and was stopped by failsafes


def test_low_battery_faults_and_recovers(backend):
    """Battery below the minimum for 500 ms -> FAULT (motors off, ARM refused); recovers by STOP."""
    from host.interfaces import LinkError

    link = backend.new_link(battery_min_v=6.0)
    link.connect()
    backend.advance(0.2)
    tel = link.request_telemetry()
    assert tel.battery_v == pytest.approx(7.4, abs=0.05)  # through the ADC divider on the AVR
    link.arm()
    backend.fw.set_battery_v(5.0)
    _drive(backend, link, WheelDuty(0.5, 0.5), 0.3)
    assert backend.fw.motor_duty()[0] > 0.4  # a short dip is tolerated
    _drive(backend, link, WheelDuty(0.5, 0.5), 0.5)
    assert backend.fw.motor_duty() == (0.0, 0.0)
    assert link.request_telemetry().state == FirmwareState.FAULT
    with pytest.raises(LinkError, match="refused to arm"):
        link.arm()
    backend.fw.set_battery_v(7.4)
    backend.advance(0.2)
    link.stop()
    link.arm()
    _drive(backend, link, WheelDuty(0.5, 0.5), 0.05)
    assert backend.fw.motor_duty()[0] > 0.4


def test_board_reset_is_noticed(backend):
    """A board reset in the middle of a session: banner seen, robot disarmed, link keeps working."""
    link = backend.new_link()
    link.connect()
    link.arm()
    _drive(backend, link, WheelDuty(0.5, 0.5), 0.1)
    backend.fw.reset()
    backend.advance(0.05)
    link.latest_telemetry()
    assert link.stats()["firmware_resets"] == 1
    assert backend.fw.motor_duty() == (0.0, 0.0)
    link.arm()
    _drive(backend, link, WheelDuty(0.5, 0.5), 0.05)
    assert backend.fw.motor_duty()[0] > 0.4


def test_replayed_wheel_commands_are_rejected_and_never_hold_off_the_failsafe(backend):
    """A bridge that buffers and re-sends old SET_PWM frames (issue 11 item 6): every replay is
    answered NAK 13 (STALE) and counted, the motors keep the newest command, and replays alone
    do not keep the robot driving past the failsafe. A host that restarts drives after ARM."""
    link = backend.new_link()
    link.connect()
    link.arm()
    old = []
    for k in range(10):  # commands a bridge could have buffered
        seq = link.send_duty(WheelDuty(0.8, -0.8))
        old.append(P.set_pwm(seq, 204, -204))
        backend.advance(0.02)
    last = link.send_duty(WheelDuty(0.2, 0.2))
    backend.advance(0.02)
    for w in old:  # the bridge re-sends them all, in order, then the newest again
        link._send(w)
        backend.advance(0.01)
    link._send(P.set_pwm(last, 255, 255))
    backend.advance(0.02)
    r, l = backend.fw.motor_duty()
    assert abs(r - 0.2) <= Q and abs(l - 0.2) <= Q, (r, l)
    tel = link.request_telemetry()
    assert link.stats()["naks"].get("stale", 0) == 11
    assert tel.state == FirmwareState.ARMED and tel.seq_applied == last
    assert tel.error_counters["last_error"] == P.ErrorCode.STALE
    # replays only, for longer than the failsafe: the motors stop at the failsafe
    t_last = backend.clock.now_s()
    while backend.clock.now_s() - t_last < 0.4:
        link._send(old[int(backend.clock.now_s() * 100) % len(old)])
        backend.advance(0.02)
    assert backend.fw.motor_duty() == (0.0, 0.0)
    assert link.request_telemetry().state == FirmwareState.FAILSAFE
    # re-ARM opens a new window: the next command drives again
    link.arm()
    link.send_duty(WheelDuty(-0.4, 0.4))
    backend.advance(0.02)
    r, l = backend.fw.motor_duty()
    assert abs(r + 0.4) <= Q and abs(l - 0.4) <= Q
