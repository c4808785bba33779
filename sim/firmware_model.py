"""In-process model of the robot firmware, speaking the same bytes as the real one.

:class:`FirmwareModel` runs the board's own C state machine (firmware/lib/fwcore) through the
compiled sim/native module when it is built (``make setup``), else the Python port below.

:class:`FwCore` is a line-by-line port of ``firmware/lib/fwcore/fwcore.c`` (the state machine:
DISARMED / ARMED / FAILSAFE / FAULT, failsafe timer, PWM limit, slew, battery fault, telemetry)
on top of the streaming decoder of ``host.link.protocol`` (a port of ``proto_rx_push``).
tests/firmware/test_model_vs_c.py feeds the same bytes and clock ticks to this port and to the
C code (``firmware/build/fwcore_driver``) and requires identical state and identical output bytes.

:class:`FirmwareModel` puts the core behind a pyserial-like :attr:`FirmwareModel.transport`
with the wire's timing (bytes take 10 bit times each at the firmware's real baud rate, the
transmit ring holds 63 bytes) and runs its millisecond clock on a :class:`VirtualClock`, so
the host's real :class:`host.link.ProtocolLink` is exercised in every simulated run.
"""

from __future__ import annotations

import collections
import logging
import math
import struct
from dataclasses import dataclass
from typing import Callable, Deque, Optional

from host.clock import VirtualClock
from host.link import protocol as P

log = logging.getLogger(__name__)

DISARMED, ARMED, FAILSAFE, FAULT = 0, 1, 2, 3
RESET_PORF, RESET_WDRF = 0x01, 0x08
LOW_BATTERY_MS = 500
FAILSAFE_MIN_MS, FAILSAFE_MAX_MS = 20, 5000
TELEMETRY_MIN_MS, TELEMETRY_MAX_MS = 10, 1000
FW_VERSION = (1, 1, 0)
U16 = 0xFFFF


def _clamp(v: int, lim: int) -> int:
    return lim if v > lim else (-lim if v < -lim else v)


def _step_toward(cur: int, target: int, step: int) -> int:
    d = target - cur
    if d > 0:
        return target if d <= step else cur + step
    if d < 0:
        return target if -d <= step else cur - step
    return cur


class FwCore:
    """Port of fwcore.c. ``tx(wire) -> bool`` queues one wire frame (False = no room)."""

    def __init__(self, tx: Callable[[bytes], bool], board: int = 0, driver: int = 0,
                 reset_cause: int = RESET_PORF, now_ms: int = 0) -> None:
        self._tx = tx
        self.cfg = P.Config()
        self.board, self.driver, self.reset_cause = board, driver, reset_cause
        self.state = FAULT if reset_cause & RESET_WDRF else DISARMED
        self.last_error = 0
        self.low_batt = False
        self.seq_applied = 0
        self.seq_fresh = 0  # SET_PWM must be newer than this (the last applied, or the ARM's seq)
        self.err_stale = 0
        self.telem_seq = 0
        self.target = [0, 0]
        self.applied = [0, 0]
        self.slew_acc = 0
        self.battery_mv = 0
        self.rx_ok = self.err_crc = self.err_frame = self.err_rejected = 0
        self.err_overflow = self.failsafe_count = 0
        now_ms &= 0xFFFFFFFF
        self.last_cmd_ms = self.last_tick_ms = self.last_telem_ms = now_ms
        self.low_batt_since_ms = 0

    # -- helpers mirroring the C statics
    @staticmethod
    def _sat(v: int) -> int:
        return v + 1 if v != U16 else v

    def _send(self, payload: bytes) -> None:
        if not self._tx(P.frame(payload)):
            self.err_overflow = self._sat(self.err_overflow)
            self.last_error = P.ErrorCode.TX_OVERFLOW

    def _ack(self, mtype: int, seq: int) -> None:
        self._send(struct.pack("<BHB", P.MsgType.ACK, seq, mtype))

    def _nak(self, mtype: int, seq: int, err: int) -> None:
        self.err_rejected = self._sat(self.err_rejected)
        self.last_error = err
        self._send(struct.pack("<BHBB", P.MsgType.NAK, seq, mtype, err))

    def _info(self, seq: int) -> None:
        body = bytes([P.PROTOCOL_VERSION, *FW_VERSION, self.board, self.driver, P.PWM_MAX, self.state,
                      self.reset_cause]) + self.cfg.pack()
        self._send(struct.pack("<BH", P.MsgType.INFO, seq) + body)

    def send_telemetry(self, now_ms: int) -> None:
        body = P.TelemetryBody(self.state, self.seq_applied, self.applied[0], self.applied[1], self.battery_mv,
                               now_ms & 0xFFFFFFFF, int(self.last_error), self.rx_ok, self.err_crc,
                               self.err_frame, self.err_rejected, self.err_overflow, self.failsafe_count,
                               self.reset_cause).pack()
        seq = self.telem_seq
        self.telem_seq = (self.telem_seq + 1) & U16
        self._send(struct.pack("<BH", P.MsgType.TELEMETRY, seq) + body)

    def _motors_off(self) -> None:
        self.target = [0, 0]
        self.applied = [0, 0]
        self.slew_acc = 0

    # -- the C API
    def banner(self) -> None:
        self._info(0)

    def on_frame(self, p: bytes, now_ms: int) -> None:
        now_ms &= 0xFFFFFFFF
        if len(p) < P.HEADER_LEN:
            self.on_error(P.ErrorCode.SHORT)
            return
        mtype, seq = p[0], p[1] | (p[2] << 8)
        body = p[3:]
        self.rx_ok = (self.rx_ok + 1) & U16  # wraps: the host uses differences
        if not P.MsgType.HELLO <= mtype <= P.MsgType.PING:
            self._nak(mtype, seq, P.ErrorCode.UNKNOWN_TYPE)
            return
        want = {P.MsgType.SET_PWM: 4, P.MsgType.CONFIG: 9, P.MsgType.PING: 4}.get(P.MsgType(mtype), 0)
        if len(body) != want:
            self._nak(mtype, seq, P.ErrorCode.LENGTH)
            return
        if mtype == P.MsgType.SET_PWM:
            r, l = struct.unpack("<hh", body)
            if not (-P.PWM_MAX <= r <= P.PWM_MAX and -P.PWM_MAX <= l <= P.PWM_MAX):
                self._nak(mtype, seq, P.ErrorCode.RANGE)
                return
            if self.state != ARMED:
                self._nak(mtype, seq, P.ErrorCode.NOT_ARMED)
                return
            if not P.seq_newer(seq, self.seq_fresh):  # replayed or reordered
                self.err_stale = self._sat(self.err_stale)
                self._nak(mtype, seq, P.ErrorCode.STALE)
                return
            self.target = [_clamp(r, self.cfg.pwm_limit), _clamp(l, self.cfg.pwm_limit)]
            if self.cfg.slew_per_s == 0:
                self.applied = list(self.target)
            self.seq_applied = seq
            self.seq_fresh = seq
            self.last_cmd_ms = now_ms
        elif mtype == P.MsgType.ARM:
            if self.state == FAULT:
                self._nak(mtype, seq, P.ErrorCode.FAULT)
                return
            self._motors_off()
            self.state = ARMED
            self.seq_fresh = seq  # a new freshness window
            self.last_cmd_ms = self.last_tick_ms = now_ms
            self._ack(mtype, seq)
        elif mtype == P.MsgType.STOP:
            self._motors_off()
            if not (self.state == FAULT and self.low_batt
                    and ((now_ms - self.low_batt_since_ms) & 0xFFFFFFFF) >= LOW_BATTERY_MS):
                self.state = DISARMED
            self._ack(mtype, seq)
        elif mtype == P.MsgType.CONFIG:
            n = P.Config.unpack(body)
            if not (FAILSAFE_MIN_MS <= n.failsafe_ms <= FAILSAFE_MAX_MS) or (
                    n.telemetry_ms != 0 and not TELEMETRY_MIN_MS <= n.telemetry_ms <= TELEMETRY_MAX_MS):
                self._nak(mtype, seq, P.ErrorCode.RANGE)
                return
            self.cfg = n
            self.target = [_clamp(v, n.pwm_limit) for v in self.target]
            self.applied = [_clamp(v, n.pwm_limit) for v in self.applied]
            self._ack(mtype, seq)
        elif mtype == P.MsgType.GET_TELEMETRY:
            self.send_telemetry(now_ms)
        elif mtype == P.MsgType.PING:
            self._send(struct.pack("<BH", P.MsgType.PONG, seq) + body + struct.pack("<I", now_ms))
        else:  # HELLO
            self._info(seq)

    def on_error(self, err: int) -> None:
        self.last_error = int(err)
        if err == P.ErrorCode.CRC:
            self.err_crc = self._sat(self.err_crc)
        elif err in (P.ErrorCode.RX_OVERFLOW, P.ErrorCode.TX_OVERFLOW):
            self.err_overflow = self._sat(self.err_overflow)
        else:
            self.err_frame = self._sat(self.err_frame)

    def set_battery(self, mv: int) -> None:
        self.battery_mv = int(mv) & U16

    def tick(self, now_ms: int) -> None:
        now_ms &= 0xFFFFFFFF
        elapsed = (now_ms - self.last_tick_ms) & 0xFFFFFFFF
        self.last_tick_ms = now_ms
        if self.cfg.battery_min_mv != 0 and self.battery_mv < self.cfg.battery_min_mv:
            if not self.low_batt:
                self.low_batt = True
                self.low_batt_since_ms = now_ms
            elif ((now_ms - self.low_batt_since_ms) & 0xFFFFFFFF) >= LOW_BATTERY_MS and self.state != FAULT:
                self._motors_off()
                self.state = FAULT
                self.last_error = P.ErrorCode.FAULT
                self.send_telemetry(now_ms)
        else:
            self.low_batt = False
        if self.state == ARMED:
            if ((now_ms - self.last_cmd_ms) & 0xFFFFFFFF) > self.cfg.failsafe_ms:
                self._motors_off()
                self.state = FAILSAFE
                self.last_error = P.ErrorCode.FAILSAFE
                self.failsafe_count = self._sat(self.failsafe_count)
                self.send_telemetry(now_ms)
            elif self.cfg.slew_per_s == 0:
                self.applied = list(self.target)
            elif elapsed != 0:
                elapsed = min(elapsed, 1000)
                acc = self.slew_acc + self.cfg.slew_per_s * elapsed
                step = min(acc // 1000, 510)
                self.slew_acc = acc % 1000
                self.applied = [_step_toward(a, t, step) for a, t in zip(self.applied, self.target)]
        else:
            self._motors_off()
        if self.cfg.telemetry_ms != 0 and ((now_ms - self.last_telem_ms) & 0xFFFFFFFF) >= self.cfg.telemetry_ms:
            self.last_telem_ms = now_ms
            self.send_telemetry(now_ms)


@dataclass(frozen=True)
class FirmwareModelConfig:
    """Wire and board parameters of the model. ``baud`` is the nominal rate (the firmware's
    default FW_BAUD); like the real firmware (U2X at 16 MHz) the model runs the wire at the rate
    the AVR makes: 250000 exactly (UBRR 7), 117647 for 115200 (UBRR 16)."""

    baud: int = 250000
    boot_delay_s: float = 0.0  # time from reset to the banner (bootloader), 0 in the sim
    battery_v: float = 7.4
    board: int = 0  # 0 = "sim" in INFO
    driver: int = 0
    tx_ring_bytes: int = 64

    @property
    def wire_baud(self) -> float:
        ubrr = (16_000_000 // 4 // self.baud - 1) // 2
        return 16_000_000 / (8 * (ubrr + 1))


class _ModelTransport:
    """pyserial-like end of the simulated wire, held by the host link."""

    def __init__(self, model: "FirmwareModel") -> None:
        self._m = model
        self.closed = False

    def write(self, data: bytes) -> int:
        if self.closed:
            raise OSError("model transport is closed")
        self._m._host_write(bytes(data))
        return len(data)

    def read(self, size: int = 1) -> bytes:
        return self._m._host_read(size)

    @property
    def in_waiting(self) -> int:
        return self._m._host_available()

    def reset_input_buffer(self) -> None:
        self._m._host_read(1 << 30)

    def close(self) -> None:
        self.closed = True


class FirmwareModel:
    """The firmware state machine on the virtual clock behind a pyserial-like transport.

    ``native`` (None: when built): the board's own C code (firmware/lib/fwcore and the frame
    decoder of firmware/lib/protocol, with the wire in sim/native/fwsim.c, a line-by-line port
    of the Python below), so the sim runs what the board runs, and fast. ``native=False`` runs
    the Python port (:class:`FwCore` and :class:`host.link.protocol.FrameDecoder`): the
    reference tests/test_native.py holds the compiled one to, byte for byte."""

    def __init__(self, clock: VirtualClock, config: Optional[FirmwareModelConfig] = None,
                 native: bool | None = None) -> None:
        self.config = config or FirmwareModelConfig()
        self._clock = clock
        self._byte_s = 10.0 / self.config.wire_baud
        self._transport = _ModelTransport(self)
        self.resets = 0
        self._battery_mv = int(round(self.config.battery_v * 1000))
        self._native = None
        if native is not False:
            from sim import native as compiled

            mod = compiled.load()
            if mod is None and native:
                raise RuntimeError("the compiled firmware model is not built: run 'make setup'")
            if mod is not None:
                self._native = mod
        self.native = self._native is not None
        if self._native is not None:
            import functools

            ffi, lib = self._native.ffi, self._native.lib
            self._lib, self._ffi = lib, ffi
            self._sim = ffi.new("fwsim_t *")
            self._duty = ffi.new("double[2]")
            cfg = self.config
            lib.fwsim_init(self._sim, clock.now_s(), self._byte_s, cfg.tx_ring_bytes, cfg.boot_delay_s, cfg.board,
                           cfg.driver, self._battery_mv & U16)
            clock.on_advance(functools.partial(lib.fwsim_advance, self._sim))
            return
        self._to_fw: Deque[tuple[float, int]] = collections.deque()  # (arrival time, byte)
        self._to_host: Deque[tuple[float, int]] = collections.deque()
        self._last_in_t = -math.inf
        self._last_out_t = -math.inf
        self._event_t = clock.now_s()
        self._boot(clock.now_s(), RESET_PORF)
        clock.on_advance(self._advance)

    # ------------------------------------------------------------------ public
    @property
    def transport(self) -> _ModelTransport:
        """The host end of the wire; after it was closed, a new one (the host restarted)."""
        if self._transport.closed:
            if self._native is not None:
                self._lib.fwsim_clear_to_host(self._sim)
            else:
                self._to_host.clear()
            self._transport = _ModelTransport(self)
        return self._transport

    def motor_duty(self) -> tuple[float, float]:
        """(right, left) in [-1, 1] as the H-bridge sees it: after limit, slew, 8-bit PWM."""
        if self._native is not None:
            self._lib.fwsim_motor_duty(self._sim, self._duty)
            return (self._duty[0], self._duty[1])
        if not self._running:
            return (0.0, 0.0)
        return (self.core.applied[0] / P.PWM_MAX, self.core.applied[1] / P.PWM_MAX)

    @property
    def state(self) -> int:
        return self._sim.core.state if self._native is not None else self.core.state

    @property
    def lost_bytes(self) -> int:
        """Bytes the compiled wire dropped because a queue was full (never in a normal run)."""
        return int(self._sim.lost_bytes) if self._native is not None else 0

    def lose_bytes_to_host(self) -> None:
        """Every byte on its way to the host (sent or arrived, not yet read) is lost: a fault."""
        if self._native is not None:
            self._lib.fwsim_clear_to_host(self._sim)
        else:
            self._to_host.clear()

    def reset(self, cause: int = RESET_PORF) -> None:
        """Reset the board (DTR pulse, watchdog with ``cause=RESET_WDRF``): bytes in flight are lost."""
        self.resets += 1
        if self._native is not None:
            self._lib.fwsim_reset(self._sim, self._clock.now_s(), cause)
            return
        self._to_fw.clear()
        self._boot(self._clock.now_s(), cause)

    def set_battery_v(self, volts: float) -> None:
        self._battery_mv = int(round(volts * 1000))
        if self._native is not None:
            self._lib.fwsim_set_battery(self._sim, self._battery_mv & U16)
            return
        self.core.set_battery(self._battery_mv)

    # ------------------------------------------------------------------ internals
    def _boot(self, t: float, cause: int) -> None:
        self._boot_t = t + self.config.boot_delay_s
        self._now_ms = 0
        self._running = self.config.boot_delay_s <= 0
        self._event_t = t
        self.core = FwCore(self._fw_tx, self.config.board, self.config.driver, cause, 0)
        self.decoder = P.FrameDecoder()
        self.core.set_battery(self._battery_mv)
        if self._running:
            self.core.banner()

    def _fw_tx(self, wire: bytes) -> bool:
        t = self._event_t
        in_flight = sum(1 for (ta, _) in self._to_host if ta > t + 1e-12)
        if in_flight + len(wire) > self.config.tx_ring_bytes - 1:
            return False
        start = max(t, self._last_out_t)
        for i, b in enumerate(wire):
            self._to_host.append((start + (i + 1) * self._byte_s, b))
        self._last_out_t = start + len(wire) * self._byte_s
        return True

    def _host_write(self, data: bytes) -> None:
        if self._native is not None:
            self._lib.fwsim_host_write(self._sim, self._clock.now_s(), data, len(data))
            return
        start = max(self._clock.now_s(), self._last_in_t)
        for i, b in enumerate(data):
            self._to_fw.append((start + (i + 1) * self._byte_s, b))
        self._last_in_t = start + len(data) * self._byte_s

    def _host_available(self) -> int:
        if self._native is not None:
            return self._lib.fwsim_host_available(self._sim, self._clock.now_s())
        now = self._clock.now_s() + 1e-12
        n = 0
        for t, _ in self._to_host:
            if t > now:
                break
            n += 1
        return n

    def _host_read(self, size: int) -> bytes:
        if self._native is not None:
            now = self._clock.now_s()
            n = min(size, self._lib.fwsim_host_available(self._sim, now))
            if n <= 0:
                return b""
            buf = self._ffi.new("uint8_t[]", n)
            got = self._lib.fwsim_host_read(self._sim, now, buf, n)
            return self._ffi.buffer(buf, got)[:]
        n = min(size, self._host_available())
        return bytes(self._to_host.popleft()[1] for _ in range(n))

    def _advance(self, t_from: float, t_to: float) -> None:
        eps = 1e-12
        while True:
            if not self._running:
                if self._boot_t <= t_to + eps:
                    self._event_t = self._boot_t
                    self._running = True
                    self.core.banner()
                    continue
                # bytes sent to a board that is still in its bootloader are lost
                while self._to_fw and self._to_fw[0][0] <= t_to + eps:
                    self._to_fw.popleft()
                break
            next_tick = self._boot_t + (self._now_ms + 1) / 1000.0
            next_byte = self._to_fw[0][0] if self._to_fw else math.inf
            t = min(next_tick, next_byte)
            if t > t_to + eps:
                break
            self._event_t = t
            if next_byte <= next_tick:
                _, b = self._to_fw.popleft()
                item = self.decoder.push(b)
                if isinstance(item, bytes):
                    self.core.on_frame(item, self._now_ms)
                elif item is not None:
                    self.core.on_error(int(item.code))
            else:
                self._now_ms += 1
                self.core.tick(self._now_ms)
        self._event_t = t_to
