"""The host side of the robot link: :class:`ProtocolLink` implements :class:`host.interfaces.Link`.

It runs over any pyserial-like byte transport (``write``, ``read``, ``in_waiting``,
``reset_input_buffer``, ``close``):

* a real port or URL opened by :func:`open_link` (``/dev/ttyUSB0``, ``socket://IP:PORT`` for an
  ESP-Link / ESP8266 WiFi bridge or the simavr harness, ``loop://``), opened exclusively, with a
  reader thread for telemetry (``threaded=True``) and reconnection with backoff in a thread of
  its own: a lost port never blocks the caller (commands are dropped, counted, while it is down;
  :meth:`ProtocolLink.lost_since_s` tells since when);
* an in-process transport (the simulator's firmware model, the simavr lockstep transport) with
  ``threaded=False``: no threads, the link polls the transport in every call and waits by
  advancing the loop's clock, so a simulated run is deterministic.

Connecting (the board may have been reset by opening the port): wait for the firmware's INFO
banner (bounded, HELLO is resent), check the protocol version, push the configuration, send
STOP (disarmed, clears a watchdog FAULT). ``close()`` sends STOP before releasing the port.

Every frame goes out behind a 0x00 delimiter (the decoders take an empty frame as nothing): line
noise or a half-sent frame before it ends at that delimiter instead of spoiling the command.
"""

from __future__ import annotations

import collections
import errno
import logging
import math
import signal
import threading
import time
from dataclasses import dataclass, replace
from typing import Any, Callable, Deque, Optional, Protocol

from host.interfaces import FirmwareState, LinkError, LinkInfo, Telemetry, WheelDuty
from host.link import protocol as P
from host.link.baud import DEFAULT_BAUD

log = logging.getLogger(__name__)

# sent before every frame: whatever came before (noise, a frame cut by a reconnect) ends here
RESYNC = b"\x00"
PORTS_HINT = "list the ports with 'host ports'"


class LinkFailure(LinkError, OSError):
    """A :class:`LinkError` that is also an ``OSError``, so the CLI prints it as one line."""


@dataclass(frozen=True)
class LinkConfig:
    """Link and firmware settings (the firmware fields are pushed with CONFIG on connect).

    Units: milliseconds where the name says ``_ms``, seconds for ``_s``, PWM counts (0..255)
    for ``pwm_limit``, counts per second for ``slew_per_s`` (0 = no slew limit).
    """

    baudrate: int = DEFAULT_BAUD  # the firmware's FW_BAUD
    failsafe_timeout_ms: int = 250  # 20..5000; motors stop if no valid command this long
    pwm_limit: int = 255  # 0..255
    slew_per_s: int = 0  # 0 = off
    telemetry_period_ms: int = 50  # 0 = only on request, else 10..1000
    battery_min_v: float = 0.0  # 0 = off; below it for 500 ms -> FAULT
    banner_timeout_s: float = 4.0  # covers the bootloader after a DTR reset (old Nano ~2 s)
    reply_timeout_s: float = 0.3  # per request attempt (WiFi bridges add 100-250 ms)
    retries: int = 3
    reconnect: bool = True  # reopen the port with backoff when it fails, until closed (real ports only)
    backoff_initial_s: float = 0.1
    backoff_max_s: float = 2.0
    auto_rearm: bool = False  # re-arm by itself after a FAILSAFE (off: the caller decides)
    poll_interval_s: float = 0.001  # wait step when polling (threaded=False)
    read_timeout_s: float = 0.02  # pyserial read timeout of the reader thread

    def firmware_config(self) -> P.Config:
        cfg = P.Config(
            failsafe_ms=int(self.failsafe_timeout_ms),
            pwm_limit=int(self.pwm_limit),
            slew_per_s=int(self.slew_per_s),
            telemetry_ms=int(self.telemetry_period_ms),
            battery_min_mv=int(round(self.battery_min_v * 1000)),
        )
        cfg.validate()
        return cfg


class Transport(Protocol):
    """The subset of ``serial.Serial`` the link uses."""

    def write(self, data: bytes) -> Optional[int]: ...

    def read(self, size: int = 1) -> bytes: ...

    @property
    def in_waiting(self) -> int: ...

    def reset_input_buffer(self) -> None: ...

    def close(self) -> None: ...


class _Clock(Protocol):
    def now_s(self) -> float: ...

    def sleep_until(self, t_s: float) -> None: ...


def _percentile(values: list[float], q: float) -> Optional[float]:
    if not values:
        return None
    v = sorted(values)
    k = min(len(v) - 1, max(0, int(round(q / 100.0 * (len(v) - 1)))))
    return v[k]


class ProtocolLink:
    """:class:`host.interfaces.Link` over protocol v1 (docs/protocol.md)."""

    def __init__(
        self,
        transport: Transport,
        config: LinkConfig,
        clock: _Clock,
        *,
        threaded: bool = False,
        reopen: Optional[Callable[[], Transport]] = None,
        port_name: str = "link",
    ) -> None:
        self._t = transport
        self.config = config
        self._fw_config = config.firmware_config()
        self._clock = clock
        self._threaded = threaded
        self._reopen = reopen
        self.port_name = port_name
        self._decoder = P.FrameDecoder()
        self._lock = threading.RLock()
        self._cond = threading.Condition(self._lock)
        self._write_lock = threading.Lock()
        self._replies: Deque[P.Message] = collections.deque(maxlen=64)
        self._telemetry: Optional[Telemetry] = None
        #: the last telemetry reports, oldest first (for logs and tests)
        self.telemetry_log: Deque[Telemetry] = collections.deque(maxlen=512)
        self._info: Optional[P.Info] = None
        self._link_info: Optional[LinkInfo] = None
        self._seq = 0
        self._token = 0
        self._closed = False
        self._closed_event = threading.Event()  # wakes the reconnect thread's back-off on close
        self._broken = False  # the transport failed: nothing is read or written through it
        # link clock time the connection was lost (None while up): set on a read/write failure,
        # cleared when a reconnect has finished its handshake; commands are dropped meanwhile
        self._lost_since: Optional[float] = None
        self._lost_reason = ""
        self._reconnector: Optional[threading.Thread] = None
        self._told_stop_unsent = False
        self._next_attempt_s = -math.inf  # non-threaded links: next inline reconnect attempt
        self._backoff_s = config.backoff_initial_s
        self._armed_wanted = False
        self._last_rearm_s = -1e9
        self._last_telem_seq: Optional[int] = None
        self._rtt_ms: Deque[float] = collections.deque(maxlen=2000)
        self._stats: dict[str, Any] = {
            "tx_frames": 0,
            "tx_bytes": 0,
            "rx_frames": 0,
            "rx_bytes": 0,
            "rx_errors": collections.Counter(),
            "naks": collections.Counter(),
            "commands_sent": 0,
            "commands_dropped": 0,
            "telemetry_received": 0,
            "telemetry_lost": 0,
            "firmware_resets": 0,
            "reconnects": 0,
            "rearms": 0,
        }
        self._reader: Optional[threading.Thread] = None
        if threaded:
            self._reader = threading.Thread(target=self._reader_loop, name=f"link-reader {port_name}", daemon=True)
            self._reader.start()

    # ------------------------------------------------------------------ Link API
    def connect(self) -> LinkInfo:
        """Wait for the banner, check the version, push the configuration, send STOP."""
        with self._lock:
            if self._link_info is not None and not self._broken:
                return self._link_info
        self._handshake()
        assert self._link_info is not None
        return self._link_info

    def arm(self) -> None:
        msg = self._request(P.MsgType.ARM, lambda seq: P.arm(seq))
        if msg.type == P.MsgType.NAK:
            code = msg.body[1] if len(msg.body) > 1 else 0
            tel = self._telemetry
            detail = f" (battery {tel.battery_v:.2f} V)" if tel is not None else ""
            raise LinkFailure(f"firmware refused to arm: {P.ERROR_TEXT.get(code, f'error {code}')}{detail}; "
                              "fix the cause, then stop() and arm() again")
        self._armed_wanted = True

    def send_duty(self, duty: WheelDuty) -> int:
        """Send both wheel duties (normalised [-1, 1], quantised to PWM counts); returns the seq."""
        right = P.duty_to_counts(duty.right)
        left = P.duty_to_counts(duty.left)
        seq = self._next_seq()
        if not self._send(P.set_pwm(seq, right, left)):
            self._stats["commands_dropped"] += 1
        else:
            self._stats["commands_sent"] += 1
        self._poll()
        if self.config.auto_rearm and self._armed_wanted:
            tel = self._telemetry
            now = self._clock.now_s()
            if tel is not None and tel.state == FirmwareState.FAILSAFE and now - self._last_rearm_s > 0.5:
                self._last_rearm_s = now
                log.warning("%s: firmware in FAILSAFE, re-arming", self.port_name)
                self._stats["rearms"] += 1
                self._send(P.arm(self._next_seq()))
        return seq

    def stop(self) -> None:
        """Stop both motors and disarm. Best effort: never raises when the link is gone."""
        self._armed_wanted = False
        if self._closed:
            return
        if self._lost_since is not None:
            if not self._told_stop_unsent:
                self._told_stop_unsent = True
                log.warning("%s: STOP not sent, the link is lost (the firmware's failsafe stops the motors "
                            "%d ms after the last command)", self.port_name, self._fw_config.failsafe_ms)
            return
        for _ in range(max(1, self.config.retries)):
            seq = self._next_seq()
            if not self._send(P.stop(seq), reconnect=False):
                break  # the link is down: nothing to wait for
            if self._wait(lambda m, s=seq: m.seq == s and m.type in (P.MsgType.ACK, P.MsgType.NAK),
                          self.config.reply_timeout_s) is not None:
                return
        log.warning("%s: no acknowledgement of STOP (the firmware failsafe stops the motors)", self.port_name)

    def latest_telemetry(self) -> Optional[Telemetry]:
        self._poll()
        return self._telemetry

    def close(self) -> None:
        """Send STOP, then release the port (idempotent)."""
        if self._closed:
            return
        try:
            self.stop()
        finally:
            self.release()

    def release(self) -> None:
        """Release the port without sending anything (a link that never connected). The reader
        thread is joined first: while it waits in a read the port stays open (and locked)."""
        self._closed = True
        self._closed_event.set()
        with self._cond:  # wake anyone waiting for a reply: the link is closed
            self._cond.notify_all()
        for thread in (self._reader, self._reconnector):
            if thread is not None and thread is not threading.current_thread():
                thread.join(timeout=1.0)
        try:
            self._t.close()
        except Exception:  # noqa: BLE001 - closing a dead port must not raise
            pass

    # ------------------------------------------------------------------ extras
    def resync(self) -> LinkInfo:
        """Redo the handshake (banner, version, configuration; disarmed): after the firmware
        restarted, its configuration is back to the defaults."""
        with self._lock:
            self._link_info = None
        return self.connect()

    def lost_since_s(self) -> Optional[float]:
        """Clock time at which the connection was lost (the port failed), None while it is up.

        A silent link (a bridge that keeps the socket but passes nothing) is not seen here: the
        loop's telemetry-age rule covers it."""
        return self._lost_since

    @property
    def lost_reason(self) -> str:
        """Why the connection was lost (the port's error), '' while it is up."""
        return self._lost_reason if self._lost_since is not None else ""

    @property
    def info(self) -> Optional[P.Info]:
        """The last INFO received (versions, board, driver, active configuration)."""
        return self._info

    def ping(self, timeout_s: Optional[float] = None) -> float:
        """One PING/PONG round trip; returns the round-trip time in seconds (raises on timeout).

        The firmware handles frames in order, so a PONG also proves that everything sent
        before the PING was processed (a barrier). ``timeout_s`` overrides the reply timeout."""
        self._token = (self._token + 1) & 0xFFFFFFFF
        token = self._token
        timeout = self.config.reply_timeout_s if timeout_s is None else timeout_s
        for _ in range(max(1, self.config.retries)):
            seq = self._next_seq()
            t0 = self._now_for_rtt()
            self._send(P.ping(seq, token))
            msg = self._wait(lambda m, s=seq: m.seq == s and m.type == P.MsgType.PONG, timeout)
            if msg is not None:
                rtt = self._now_for_rtt() - t0
                self._rtt_ms.append(rtt * 1000.0)
                return rtt
        raise LinkFailure(f"{self.port_name}: no PONG within {timeout:g} s "
                          f"({self.config.retries} tries)")

    def request_telemetry(self) -> Optional[Telemetry]:
        """Ask for one telemetry frame now and wait for it (None on timeout)."""
        before = self._stats["telemetry_received"]
        self._send(P.get_telemetry(self._next_seq()))
        deadline = self._deadline(self.config.reply_timeout_s)
        while not self._expired(deadline):
            self._poll()
            if self._stats["telemetry_received"] > before:
                return self._telemetry
            self._idle()
        return None

    def stats(self) -> dict[str, Any]:
        """Counters of this link (host side) and the firmware's own, plus RTT percentiles (ms)."""
        s = dict(self._stats)
        s["rx_errors"] = {P.ErrorCode(k).name.lower(): v for k, v in self._stats["rx_errors"].items()}
        s["naks"] = {P.ErrorCode(k).name.lower(): v for k, v in self._stats["naks"].items()}
        rtts = list(self._rtt_ms)
        s["rtt_samples"] = len(rtts)
        s["rtt_ms_p50"] = _percentile(rtts, 50)
        s["rtt_ms_p99"] = _percentile(rtts, 99)
        tel = self._telemetry
        s["firmware"] = dict(tel.error_counters) if tel is not None else {}
        return s

    def __enter__(self) -> "ProtocolLink":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ internals
    def _next_seq(self) -> int:
        with self._lock:
            self._seq = (self._seq % 0xFFFF) + 1  # 1..65535; seq 0 is the firmware's banner
            return self._seq

    def _now_for_rtt(self) -> float:
        return time.perf_counter() if self._threaded else self._clock.now_s()

    def _deadline(self, timeout_s: float) -> float:
        return (time.monotonic() if self._threaded else self._clock.now_s()) + timeout_s

    def _expired(self, deadline: float) -> bool:
        return (time.monotonic() if self._threaded else self._clock.now_s()) >= deadline

    def _idle(self) -> None:
        if self._threaded:
            with self._cond:
                self._cond.wait(timeout=0.005)
        else:
            self._clock.sleep_until(self._clock.now_s() + self.config.poll_interval_s)

    def _send(self, wire: bytes, reconnect: bool = True, internal: bool = False) -> bool:
        """Write one frame (behind :data:`RESYNC`); False when the link is down. Never waits for
        a reconnect: a threaded link reconnects in its own thread, a non-threaded one makes at
        most one attempt here, spaced by the back-off on its clock. ``internal``: the handshake
        of a reconnect, which writes before the link is up again."""
        if self._closed:
            raise LinkFailure(f"{self.port_name}: link is closed")
        if self._lost_since is not None and not internal:
            if reconnect and not self._threaded:
                self._reconnect_inline()
            if self._lost_since is not None:
                return False
        if self._broken:
            return False
        data = RESYNC + wire
        try:
            with self._write_lock:
                self._t.write(data)
        except Exception as exc:  # noqa: BLE001 - pyserial raises SerialException/OSError
            self._mark_broken(_failed("write", exc))
            return False
        self._stats["tx_frames"] += 1
        self._stats["tx_bytes"] += len(data)
        return True

    def _poll(self) -> None:
        if self._threaded or self._broken:
            return
        try:
            n = self._t.in_waiting
            data = self._t.read(n) if n else b""
        except Exception as exc:  # noqa: BLE001
            self._mark_broken(_failed("read", exc))
            return
        if data:
            self._ingest(data)

    def _mark_broken(self, reason: str, transport: Optional[Transport] = None) -> None:
        """The port failed: stop using it, note since when, and reconnect (in the background).
        ``transport``: the one that failed (an old port closed under the reader by a reconnect
        is not news)."""
        with self._lock:
            if transport is not None and transport is not self._t:
                return
            self._broken = True
            if self._lost_since is not None:
                return  # a reconnect's handshake failed: its thread retries
            self._lost_since = self._clock.now_s()
            self._lost_reason = reason
            self._backoff_s = self.config.backoff_initial_s
            self._next_attempt_s = -math.inf
        log.warning("%s: link lost (%s)%s", self.port_name, reason,
                    ": reconnecting in the background" if self._can_reconnect() else "")
        if self._threaded and self._can_reconnect():
            self._reconnector = threading.Thread(target=self._reconnect_loop, daemon=True,
                                                 name=f"link-reconnect {self.port_name}")
            self._reconnector.start()

    def _can_reconnect(self) -> bool:
        return self._reopen is not None and self.config.reconnect and not self._closed

    def _reader_loop(self) -> None:
        while not self._closed:
            if self._broken:
                time.sleep(0.02)
                continue
            t = self._t
            try:
                n = t.in_waiting
                data = t.read(n if n > 0 else 1)
            except Exception as exc:  # noqa: BLE001
                if self._closed:
                    return
                self._mark_broken(_failed("read", exc), t)
                continue
            if data:
                self._ingest(data)

    def _ingest(self, data: bytes) -> None:
        with self._cond:
            self._stats["rx_bytes"] += len(data)
            for item in self._decoder.feed(data):
                if isinstance(item, P.ProtocolError):
                    self._stats["rx_errors"][int(item.code)] += 1
                    continue
                try:
                    self._handle(P.Message.parse(item))
                except P.ProtocolError as exc:
                    self._stats["rx_errors"][int(exc.code)] += 1
            self._cond.notify_all()

    def _handle(self, msg: P.Message) -> None:
        self._stats["rx_frames"] += 1
        if msg.type == P.MsgType.TELEMETRY:
            body = P.TelemetryBody.unpack(msg.body)
            if self._last_telem_seq is not None:
                gap = (msg.seq - self._last_telem_seq - 1) & 0xFFFF
                if gap < 1000:
                    self._stats["telemetry_lost"] += gap
            self._last_telem_seq = msg.seq
            self._stats["telemetry_received"] += 1
            self._telemetry = Telemetry(
                receive_time_s=self._clock.now_s(),
                firmware_time_ms=body.time_ms,
                seq_applied=body.seq_applied,
                duty=WheelDuty(body.duty_right / P.PWM_MAX, body.duty_left / P.PWM_MAX),
                battery_v=body.battery_mv / 1000.0,
                state=FirmwareState(body.state) if body.state in (0, 1, 2, 3) else FirmwareState.FAULT,
                error_counters={
                    "rx_ok": body.rx_ok,
                    "crc": body.err_crc,
                    "frame": body.err_frame,
                    "rejected": body.err_rejected,
                    "overflow": body.err_overflow,
                    "failsafe": body.failsafe_count,
                    "last_error": body.last_error,
                    "reset_cause": body.reset_cause,
                },
            )
            self.telemetry_log.append(self._telemetry)
            return
        if msg.type == P.MsgType.INFO:
            info = P.Info.unpack(msg.body)
            if msg.seq == 0 and self._link_info is not None:
                self._stats["firmware_resets"] += 1
                log.warning("%s: the firmware restarted (reset cause 0x%02x); it is disarmed",
                            self.port_name, info.reset_cause)
                self._last_telem_seq = None
            self._info = info
        elif msg.type == P.MsgType.NAK and len(msg.body) >= 2:
            self._stats["naks"][msg.body[1]] += 1
        self._replies.append(msg)

    def _wait(self, pred: Callable[[P.Message], bool], timeout_s: float) -> Optional[P.Message]:
        deadline = self._deadline(timeout_s)
        while True:
            self._poll()
            with self._cond:
                for m in list(self._replies):
                    if pred(m):
                        self._replies.remove(m)
                        return m
            if self._expired(deadline) or self._closed:
                return None
            self._idle()

    def _request(self, mtype: P.MsgType, make: Callable[[int], bytes], internal: bool = False) -> P.Message:
        for _ in range(max(1, self.config.retries)):
            seq = self._next_seq()
            if not self._send(make(seq), internal=internal):
                continue
            msg = self._wait(lambda m, s=seq: m.seq == s and m.type in (P.MsgType.ACK, P.MsgType.NAK),
                             self.config.reply_timeout_s)
            if msg is not None:
                return msg
        raise LinkFailure(f"{self.port_name}: no reply to {mtype.name} within {self.config.reply_timeout_s} s "
                          f"({self.config.retries} tries): check the link")

    def _handshake(self) -> None:
        try:
            self._t.reset_input_buffer()
        except Exception:  # noqa: BLE001 - not every transport has an input buffer
            pass
        with self._cond:
            self._replies.clear()
        deadline = self._deadline(self.config.banner_timeout_s)
        next_hello = -1.0
        info_msg: Optional[P.Message] = None
        while info_msg is None:
            now = self._deadline(0.0)
            if now >= next_hello:
                self._send(P.hello(self._next_seq()), reconnect=False, internal=True)
                next_hello = now + 0.25
            info_msg = self._wait(lambda m: m.type == P.MsgType.INFO, 0.05)
            if info_msg is None and self._expired(deadline):
                raise LinkFailure(
                    f"no banner from the firmware on {self.port_name} within {self.config.banner_timeout_s:g} s: "
                    f"is the robot firmware flashed (make -C firmware flash), the board powered and the baud "
                    f"rate {self.config.baudrate}?")
        info = P.Info.unpack(info_msg.body)
        if info.protocol_version != P.PROTOCOL_VERSION:
            raise LinkFailure(
                f"firmware on {self.port_name} speaks protocol v{info.protocol_version}, this host needs "
                f"v{P.PROTOCOL_VERSION}: flash the firmware of this version (make -C firmware flash PORT=...)")
        self._info = info
        msg = self._request(P.MsgType.CONFIG, lambda seq: P.config(seq, self._fw_config), internal=True)
        if msg.type == P.MsgType.NAK:
            raise LinkFailure(f"firmware rejected the configuration {self._fw_config}: "
                              f"{P.ERROR_TEXT.get(msg.body[1], 'error')}")
        self._request(P.MsgType.STOP, lambda seq: P.stop(seq), internal=True)
        self._info = replace(info, config=self._fw_config)
        self._armed_wanted = False
        self._link_info = LinkInfo(
            protocol_version=info.protocol_version,
            firmware_version="%d.%d.%d" % info.fw_version,
            board=P.BOARDS.get(info.board, f"board {info.board}"),
            pwm_max=info.pwm_max,
            failsafe_timeout_ms=self._fw_config.failsafe_ms,
        )
        log.info("%s: firmware %s on %s (%s driver), protocol v%d", self.port_name,
                 self._link_info.firmware_version, self._link_info.board,
                 P.DRIVERS.get(info.driver, "?"), info.protocol_version)

    def _reconnect_once(self) -> bool:
        """One attempt: reopen the port, redo the handshake (the firmware stays disarmed)."""
        try:
            self._t.close()
        except Exception:  # noqa: BLE001 - the old port is gone anyway
            pass
        assert self._reopen is not None
        try:
            transport = self._reopen()
            with self._lock:
                self._t = transport
                self._decoder = P.FrameDecoder()
                self._link_info = None
                self._broken = False
            self._handshake()
        except (LinkError, OSError) as exc:
            with self._lock:
                self._broken = True
            log.info("%s: reconnect failed (%s), retrying in %.1f s", self.port_name, _first_line(exc),
                     self._backoff_s)
            return False
        with self._lock:
            down_s = self._clock.now_s() - (self._lost_since or 0.0)
            self._lost_since, self._lost_reason = None, ""
        self._stats["reconnects"] += 1
        log.warning("%s: reconnected after %.1f s (disarmed)", self.port_name, down_s)
        return True

    def _reconnect_loop(self) -> None:
        """The reconnect thread: attempts with exponential back-off until it works or the link
        is closed (the caller decides how long a lost link may last)."""
        while not self._closed:
            if self._reconnect_once():
                return
            if self._closed_event.wait(self._backoff_s):
                return
            self._backoff_s = min(self._backoff_s * 2, self.config.backoff_max_s)

    def _reconnect_inline(self) -> None:
        """A non-threaded link (in-process transports): one attempt when its back-off is over."""
        now = self._clock.now_s()
        if not self._can_reconnect() or now < self._next_attempt_s:
            return
        if not self._reconnect_once():
            self._next_attempt_s = now + self._backoff_s
            self._backoff_s = min(self._backoff_s * 2, self.config.backoff_max_s)


def _failed(what: str, exc: BaseException) -> str:
    text = _first_line(exc)
    return text if text.lower().startswith(what) else f"{what} failed: {text}"


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


# ---------------------------------------------------------------------- opening ports
def open_serial(port_url: str, config: LinkConfig) -> Transport:
    """``serial.serial_for_url`` with one-line :class:`LinkError` messages for the usual failures."""
    import serial  # pyserial

    try:
        # exclusive: a serial monitor opened beside the run would silently take bytes
        return serial.serial_for_url(port_url, baudrate=config.baudrate, timeout=config.read_timeout_s,
                                     write_timeout=2.0, exclusive=True)
    except Exception as exc:  # noqa: BLE001 - mapped to one line below
        raise _open_error(port_url, exc) from None


def _open_error(port_url: str, exc: BaseException) -> LinkFailure:
    text = str(exc)
    code = getattr(exc, "errno", None)
    low = text.lower()
    if "exclusively lock" in low or code in (errno.EAGAIN, errno.EWOULDBLOCK):
        return LinkFailure(f"serial port {port_url} is held by another program (a serial monitor, another "
                           f"'host run'): close it, or {PORTS_HINT}")
    if code == errno.EACCES or isinstance(exc, PermissionError) or "permission denied" in low:
        return LinkFailure(f"permission denied on {port_url}: add your user to the 'dialout' group "
                           "(sudo usermod -aG dialout $USER), then log out and in again")
    if port_url.startswith("socket://") or "connection refused" in low:
        return LinkFailure(f"cannot connect to {port_url}: {text.split(':')[-1].strip() or 'refused'} "
                           "(is the WiFi bridge or the simulator running, and the address right?)")
    if code == errno.ENOENT or isinstance(exc, FileNotFoundError) or "no such file" in low:
        return LinkFailure(f"serial port {port_url} not found: check the USB cable, or {PORTS_HINT}")
    if code == errno.EBUSY or "busy" in low:
        return LinkFailure(f"serial port {port_url} is busy: close the serial monitor or other program using it, "
                           f"or {PORTS_HINT}")
    if isinstance(exc, ValueError):
        return LinkFailure(f"invalid port '{port_url}': {text} ({PORTS_HINT})")
    return LinkFailure(f"cannot open {port_url}: {text.splitlines()[0] if text else type(exc).__name__} "
                       f"({PORTS_HINT})")


def open_link(port_url: str, config: LinkConfig, clock: _Clock, *, threaded: bool = True,
              connect: bool = True) -> ProtocolLink:
    """Open ``port_url`` (device path or pyserial URL) and, by default, connect (banner, version,
    configuration). Raises :class:`LinkError` (one line) on failure."""
    transport = open_serial(port_url, config)
    link = ProtocolLink(transport, config, clock, threaded=threaded,
                        reopen=lambda: open_serial(port_url, config), port_name=port_url)
    if connect:
        try:
            link.connect()
        except BaseException:
            link.release()  # nothing to stop: we never got through
            raise
    return link


def stop_on_sigterm(link: ProtocolLink) -> None:
    """Make SIGTERM behave like Ctrl-C (KeyboardInterrupt), so ``finally: link.close()`` sends STOP."""

    def _handler(signum: int, frame: object) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _handler)
