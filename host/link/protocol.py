"""Wire protocol v1 (docs/protocol.md): COBS framing, CRC-16/CCITT-FALSE, messages, error codes.

Byte-compatible with ``firmware/lib/protocol/protocol.c``; both are checked against
``firmware/lib/protocol/test_vectors.json``.

Frame on the wire: ``COBS(payload || crc16_be(payload)) 0x00`` with
``payload = type (u8) | seq (u16 LE) | body``. CRC-16/CCITT-FALSE: polynomial 0x1021,
initial value 0xFFFF, no reflection, no final XOR (check value 0x29B1 for b"123456789").
"""

from __future__ import annotations

import binascii

import enum
import struct
from dataclasses import dataclass, field
from typing import Iterator, Union

PROTOCOL_VERSION = 1
HEADER_LEN = 3
CRC_LEN = 2
MAX_PAYLOAD = 30
MAX_DECODED = MAX_PAYLOAD + CRC_LEN
MAX_ENCODED = MAX_DECODED + 1
PWM_MAX = 255


class MsgType(enum.IntEnum):
    """Message types: host → firmware below 0x80, firmware → host from 0x81."""

    HELLO = 0x01
    ARM = 0x02
    SET_PWM = 0x03
    STOP = 0x04
    CONFIG = 0x05
    GET_TELEMETRY = 0x06
    PING = 0x07
    INFO = 0x81
    ACK = 0x82
    NAK = 0x83
    TELEMETRY = 0x84
    PONG = 0x85


class ErrorCode(enum.IntEnum):
    """Numbered error codes (docs/protocol.md, "Error codes")."""

    OK = 0
    CRC = 1
    COBS = 2
    OVERSIZE = 3
    SHORT = 4
    UNKNOWN_TYPE = 5
    LENGTH = 6
    NOT_ARMED = 7
    RANGE = 8
    FAULT = 9
    RX_OVERFLOW = 10
    TX_OVERFLOW = 11
    FAILSAFE = 12
    STALE = 13


ERROR_TEXT: dict[int, str] = {
    0: "no error",
    1: "CRC mismatch, frame discarded",
    2: "malformed COBS framing",
    3: "frame longer than 33 encoded bytes",
    4: "frame shorter than header and CRC",
    5: "unknown message type",
    6: "wrong body length for the message type",
    7: "wheel command while not armed",
    8: "field out of range",
    9: "refused: firmware in FAULT (low battery or watchdog reset)",
    10: "UART receive buffer overflowed",
    11: "transmit buffer full, a frame was dropped",
    12: "failsafe timeout expired, motors stopped",
    13: "wheel command not newer than the last one applied (replayed or reordered)",
}

BOARDS = {0: "sim", 1: "uno", 2: "nanoatmega328", 3: "nanoatmega328old"}
DRIVERS = {0: "none", 1: "L298N", 2: "TB6612", 3: "dual-PWM"}


class ProtocolError(ValueError):
    """A frame could not be decoded; ``code`` is an :class:`ErrorCode`."""

    def __init__(self, code: ErrorCode, message: str = "") -> None:
        super().__init__(message or ERROR_TEXT[int(code)])
        self.code = ErrorCode(code)


# ------------------------------------------------------------------------- CRC, COBS
def crc16_ccitt_false(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, MSB first, no final XOR).

    The standard library's ``binascii.crc_hqx`` is exactly this CRC with the initial value
    given (in C: 50x faster than a Python loop); the bitwise definition is
    :func:`crc16_ccitt_false_bitwise`, and the tests check the two against the shared vectors.
    """
    return binascii.crc_hqx(data, crc)


def crc16_ccitt_false_bitwise(data: bytes, crc: int = 0xFFFF) -> int:
    """The CRC by its definition, bit by bit (the reference for :func:`crc16_ccitt_false`)."""
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def cobs_encode(data: bytes) -> bytes:
    """COBS-encode ``data`` (no trailing delimiter); identical to ``proto_cobs_encode``."""
    out = bytearray([0])
    code_at = 0
    code = 1
    n = len(data)
    for i, b in enumerate(data):
        if b != 0:
            out.append(b)
            code += 1
        if b == 0 or (code == 0xFF and i + 1 < n):
            out[code_at] = code
            code = 1
            code_at = len(out)
            out.append(0)
    out[code_at] = code
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Decode COBS (without the delimiter); raises :class:`ProtocolError` (COBS) if malformed."""
    out = bytearray()
    i = 0
    n = len(data)
    while i < n:
        code = data[i]
        i += 1
        if code == 0:
            raise ProtocolError(ErrorCode.COBS, "zero byte inside a COBS frame")
        end = i + code - 1
        if end > n:
            raise ProtocolError(ErrorCode.COBS, "COBS group runs past the end of the frame")
        chunk = data[i:end]
        if 0 in chunk:
            raise ProtocolError(ErrorCode.COBS, "zero byte inside a COBS frame")
        out += chunk
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


def frame(payload: bytes) -> bytes:
    """Complete wire frame for ``payload`` (type, seq, body): COBS + CRC + trailing 0x00."""
    if not HEADER_LEN <= len(payload) <= MAX_PAYLOAD:
        raise ValueError(f"payload length {len(payload)} outside {HEADER_LEN}..{MAX_PAYLOAD}")
    crc = crc16_ccitt_false(payload)
    return cobs_encode(payload + bytes([crc >> 8, crc & 0xFF])) + b"\x00"


def unframe(encoded: bytes) -> bytes:
    """Payload of one encoded frame (without its 0x00); raises :class:`ProtocolError`."""
    if len(encoded) > MAX_ENCODED:
        raise ProtocolError(ErrorCode.OVERSIZE)
    decoded = cobs_decode(encoded)
    if len(decoded) < HEADER_LEN + CRC_LEN:
        raise ProtocolError(ErrorCode.SHORT)
    if crc16_ccitt_false(decoded) != 0:
        raise ProtocolError(ErrorCode.CRC)
    return decoded[:-CRC_LEN]


class FrameDecoder:
    """Streaming receiver, a byte-for-byte port of ``proto_rx_push`` in protocol.c.

    ``feed(data)`` yields one item per frame: the payload (``bytes``, CRC stripped) or a
    :class:`ProtocolError` naming why the frame was discarded. Bounded: at most
    ``MAX_ENCODED`` bytes are buffered; a longer frame is dropped as OVERSIZE at its delimiter.
    Empty frames (two delimiters in a row) are ignored, so a sender may prefix 0x00 to resync.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._code = 0
        self._left = 0
        self._nbytes = 0
        self._error = 0
        self._crc = 0xFFFF

    def _emit(self, b: int) -> None:
        if len(self._buf) >= MAX_DECODED:
            self._error = ErrorCode.OVERSIZE
            return
        self._buf.append(b)
        self._crc = _crc_step(self._crc, b)

    def push(self, b: int) -> Union[bytes, ProtocolError, None]:
        """Feed one byte; returns a payload, a ProtocolError, or None (frame not complete)."""
        if b == 0:
            if self._nbytes == 0:
                return None
            self._nbytes = 0
            err = self._error
            if not err:
                if self._left != 0:
                    err = ErrorCode.COBS
                elif len(self._buf) < HEADER_LEN + CRC_LEN:
                    err = ErrorCode.SHORT
                elif self._crc != 0:
                    err = ErrorCode.CRC
            if err:
                return ProtocolError(ErrorCode(err))
            return bytes(self._buf[:-CRC_LEN])
        if self._nbytes == 0:
            self._buf = bytearray()
            self._code = self._left = self._error = 0
            self._crc = 0xFFFF
        if self._nbytes < 0xFF:
            self._nbytes += 1
        if self._error:
            return None
        if self._nbytes > MAX_ENCODED:
            self._error = ErrorCode.OVERSIZE
            return None
        if self._left == 0:
            if self._code not in (0, 0xFF):
                self._emit(0)
            self._code = b
            self._left = b - 1
        else:
            self._emit(b)
            self._left -= 1
        return None

    def feed(self, data: bytes) -> Iterator[Union[bytes, ProtocolError]]:
        """Feed a chunk; yields what :meth:`push` would, byte by byte.

        Whole frames inside the chunk take a fast path (split at the delimiters, decode, C CRC);
        any frame the fast path does not accept is replayed through :meth:`push`, so errors are
        classified exactly as the firmware's decoder does (tests check the equivalence).
        """
        data = bytes(data)
        start = 0
        if self._nbytes != 0:  # finish the frame in progress byte by byte
            end = data.find(0)
            if end < 0:
                for b in data:
                    self.push(b)
                return
            for b in data[: end + 1]:
                item = self.push(b)
                if item is not None:
                    yield item
            start = end + 1
        *complete, rest = data[start:].split(b"\x00")
        for encoded in complete:
            if not encoded:
                continue  # empty frame: ignored, as push() does
            payload = _whole_frame(encoded)
            if payload is None:
                for b in encoded:
                    self.push(b)
                item = self.push(0)
                assert item is not None
                yield item
            else:
                yield payload
        for b in rest:
            self.push(b)


def _whole_frame(encoded: bytes) -> bytes | None:
    """The payload of one complete, valid encoded frame, else None (let push() say why)."""
    if len(encoded) > MAX_ENCODED:
        return None
    try:
        decoded = cobs_decode(encoded)
    except ProtocolError:
        return None
    if not HEADER_LEN + CRC_LEN <= len(decoded) <= MAX_DECODED or crc16_ccitt_false(decoded) != 0:
        return None
    return decoded[:-CRC_LEN]


def _make_crc_table() -> list[int]:
    return [crc16_ccitt_false_bitwise(bytes([i]), 0) for i in range(256)]


_CRC_TABLE = _make_crc_table()


def _crc_step(crc: int, b: int) -> int:
    return ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[((crc >> 8) ^ b) & 0xFF]


def seq_newer(seq: int, ref: int) -> bool:
    """True if ``seq`` is newer than ``ref`` in 16-bit wrap-around order (the firmware's
    freshness rule for SET_PWM: ``(int16_t)(seq - ref) > 0``)."""
    d = (seq - ref) & 0xFFFF
    return 0 < d < 0x8000


# ------------------------------------------------------------------------- messages
@dataclass(frozen=True)
class Config:
    """CONFIG body: failsafe_ms 20..5000, pwm_limit 0..255, slew_per_s 0 (off)..65535 counts/s,
    telemetry_ms 0 (on request) or 10..1000, battery_min_mv 0 (off)..65535."""

    failsafe_ms: int = 250
    pwm_limit: int = 255
    slew_per_s: int = 0
    telemetry_ms: int = 50
    battery_min_mv: int = 0

    _FMT = "<HBHHH"

    def pack(self) -> bytes:
        return struct.pack(self._FMT, self.failsafe_ms, self.pwm_limit, self.slew_per_s,
                           self.telemetry_ms, self.battery_min_mv)

    @classmethod
    def unpack(cls, body: bytes) -> "Config":
        return cls(*struct.unpack(cls._FMT, body))

    def validate(self) -> None:
        """Raise ValueError (one line) if the firmware would reject this configuration."""
        if not 20 <= self.failsafe_ms <= 5000:
            raise ValueError(f"failsafe timeout {self.failsafe_ms} ms outside 20..5000 ms")
        if not 0 <= self.pwm_limit <= 255:
            raise ValueError(f"PWM limit {self.pwm_limit} outside 0..255")
        if not 0 <= self.slew_per_s <= 65535:
            raise ValueError(f"slew {self.slew_per_s} counts/s outside 0..65535")
        if self.telemetry_ms != 0 and not 10 <= self.telemetry_ms <= 1000:
            raise ValueError(f"telemetry period {self.telemetry_ms} ms outside 10..1000 (or 0)")
        if not 0 <= self.battery_min_mv <= 65535:
            raise ValueError(f"battery minimum {self.battery_min_mv} mV outside 0..65535")


@dataclass(frozen=True)
class Info:
    protocol_version: int
    fw_version: tuple[int, int, int]
    board: int
    driver: int
    pwm_max: int
    state: int
    reset_cause: int
    config: Config

    @classmethod
    def unpack(cls, body: bytes) -> "Info":
        if len(body) != 18:
            raise ProtocolError(ErrorCode.LENGTH, f"INFO body of {len(body)} bytes, expected 18")
        pv, ma, mi, pa, board, drv, pmax, state, rc = body[:9]
        return cls(pv, (ma, mi, pa), board, drv, pmax, state, rc, Config.unpack(body[9:]))


@dataclass(frozen=True)
class TelemetryBody:
    state: int
    seq_applied: int
    duty_right: int
    duty_left: int
    battery_mv: int
    time_ms: int
    last_error: int
    rx_ok: int
    err_crc: int
    err_frame: int
    err_rejected: int
    err_overflow: int
    failsafe_count: int
    reset_cause: int

    _FMT = "<BHhhHIBHHHHHHB"

    @classmethod
    def unpack(cls, body: bytes) -> "TelemetryBody":
        if len(body) != struct.calcsize(cls._FMT):
            raise ProtocolError(ErrorCode.LENGTH, f"TELEMETRY body of {len(body)} bytes")
        return cls(*struct.unpack(cls._FMT, body))

    def pack(self) -> bytes:
        return struct.pack(self._FMT, self.state, self.seq_applied, self.duty_right,
                           self.duty_left, self.battery_mv, self.time_ms & 0xFFFFFFFF,
                           self.last_error, self.rx_ok, self.err_crc, self.err_frame,
                           self.err_rejected, self.err_overflow, self.failsafe_count,
                           self.reset_cause)


@dataclass(frozen=True)
class Message:
    """One decoded payload: type, sequence number and raw body."""

    type: int
    seq: int
    body: bytes = field(default=b"")

    def payload(self) -> bytes:
        return struct.pack("<BH", self.type, self.seq & 0xFFFF) + self.body

    def wire(self) -> bytes:
        return frame(self.payload())

    @classmethod
    def parse(cls, payload: bytes) -> "Message":
        if len(payload) < HEADER_LEN:
            raise ProtocolError(ErrorCode.SHORT)
        t, seq = struct.unpack_from("<BH", payload)
        return cls(t, seq, bytes(payload[HEADER_LEN:]))


# -- encoders for the host → firmware messages
def hello(seq: int) -> bytes:
    return Message(MsgType.HELLO, seq).wire()


def arm(seq: int) -> bytes:
    return Message(MsgType.ARM, seq).wire()


def stop(seq: int) -> bytes:
    return Message(MsgType.STOP, seq).wire()


def get_telemetry(seq: int) -> bytes:
    return Message(MsgType.GET_TELEMETRY, seq).wire()


def set_pwm(seq: int, right: int, left: int) -> bytes:
    """SET_PWM with PWM counts in -255..255 (positive = forward)."""
    for name, v in (("right", right), ("left", left)):
        if not -PWM_MAX <= v <= PWM_MAX:
            raise ValueError(f"{name} PWM {v} outside -255..255")
    return Message(MsgType.SET_PWM, seq, struct.pack("<hh", right, left)).wire()


def config(seq: int, cfg: Config) -> bytes:
    return Message(MsgType.CONFIG, seq, cfg.pack()).wire()


def ping(seq: int, token: int) -> bytes:
    return Message(MsgType.PING, seq, struct.pack("<I", token & 0xFFFFFFFF)).wire()


def duty_to_counts(duty: float, pwm_max: int = PWM_MAX) -> int:
    """Normalised duty [-1, 1] → PWM counts (rounded to nearest, clamped)."""
    if duty != duty:  # NaN
        raise ValueError("wheel duty is NaN")
    d = max(-1.0, min(1.0, float(duty)))
    return int(round(d * pwm_max))
