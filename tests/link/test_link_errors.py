"""One-line LinkErrors for the usual failures; the link against a fake firmware."""

from __future__ import annotations

import errno
import os
import struct

import pytest
import serial

from host.clock import VirtualClock, WallClock
from host.interfaces import LinkError
from host.link import LinkConfig, ProtocolLink, open_link
from host.link import protocol as P
from host.link.link import _open_error


def _one_line(exc: BaseException) -> str:
    text = str(exc)
    assert "\n" not in text and text
    assert isinstance(exc, LinkError) and isinstance(exc, OSError)  # the CLI prints OSError as one line
    return text


def test_missing_port():
    with pytest.raises(LinkError) as e:
        open_link("/dev/ttyDOESNOTEXIST0", LinkConfig(), WallClock())
    assert "not found" in _one_line(e.value)


def test_permission_denied_names_dialout():
    exc = serial.SerialException(errno.EACCES, "could not open port /dev/ttyUSB0: [Errno 13] Permission denied")
    assert "dialout" in _one_line(_open_error("/dev/ttyUSB0", exc))


@pytest.mark.skipif(os.geteuid() == 0, reason="root bypasses file permissions")
def test_permission_denied_real_file(tmp_path):
    dev = tmp_path / "ttyFAKE"
    dev.write_text("")
    dev.chmod(0)
    with pytest.raises(LinkError, match="dialout"):
        open_link(str(dev), LinkConfig(), WallClock())


def test_socket_refused():
    with pytest.raises(LinkError) as e:
        open_link("socket://127.0.0.1:1", LinkConfig(), WallClock())
    assert "cannot connect" in _one_line(e.value)


def test_no_banner_on_a_loopback():
    with pytest.raises(LinkError) as e:
        open_link("loop://", LinkConfig(banner_timeout_s=0.3), WallClock())
    assert "no banner" in _one_line(e.value)


def test_bad_config_is_a_value_error():
    with pytest.raises(ValueError, match="failsafe timeout 10 ms"):
        LinkConfig(failsafe_timeout_ms=10).firmware_config()


class FakeFirmware:
    """Answers HELLO with an INFO of the given protocol version, ACKs everything else."""

    def __init__(self, version: int) -> None:
        self.version = version
        self.out = bytearray()
        self.dec = P.FrameDecoder()
        self.received: list[P.Message] = []

    def write(self, data: bytes) -> int:
        for item in self.dec.feed(data):
            m = P.Message.parse(item)
            self.received.append(m)
            if m.type == P.MsgType.HELLO:
                body = bytes([self.version, 9, 9, 9, 1, 1, 255, 0, 1]) + P.Config().pack()
                self.out += P.Message(P.MsgType.INFO, m.seq, body).wire()
            elif m.type in (P.MsgType.CONFIG, P.MsgType.STOP, P.MsgType.ARM):
                self.out += P.Message(P.MsgType.ACK, m.seq, bytes([m.type])).wire()
            elif m.type == P.MsgType.PING:
                self.out += P.Message(P.MsgType.PONG, m.seq, m.body + struct.pack("<I", 5)).wire()
        return len(data)

    def read(self, n: int = 1) -> bytes:
        data, self.out = bytes(self.out[:n]), self.out[n:]
        return data

    @property
    def in_waiting(self) -> int:
        return len(self.out)

    def reset_input_buffer(self) -> None:
        self.out.clear()

    def close(self) -> None:
        pass


def test_wrong_protocol_version():
    link = ProtocolLink(FakeFirmware(version=2), LinkConfig(), VirtualClock())
    with pytest.raises(LinkError) as e:
        link.connect()
    assert "protocol v2" in _one_line(e.value)


def test_handshake_pushes_config_then_stop_and_close_sends_stop():
    fake = FakeFirmware(version=1)
    cfg = LinkConfig(failsafe_timeout_ms=300, pwm_limit=200, slew_per_s=500, telemetry_period_ms=20)
    link = ProtocolLink(fake, cfg, VirtualClock())
    info = link.connect()
    assert info.firmware_version == "9.9.9" and info.failsafe_timeout_ms == 300
    types = [m.type for m in fake.received]
    assert types[:3] == [P.MsgType.HELLO, P.MsgType.CONFIG, P.MsgType.STOP]
    assert P.Config.unpack(fake.received[1].body) == cfg.firmware_config()
    assert link.connect() is info  # idempotent
    link.close()
    assert fake.received[-1].type == P.MsgType.STOP
    link.close()  # idempotent


def test_rtt_statistics_from_ping():
    clock = VirtualClock()
    link = ProtocolLink(FakeFirmware(version=1), LinkConfig(), clock)
    link.connect()
    for _ in range(5):
        link.ping()
    s = link.stats()
    assert s["rtt_samples"] == 5 and s["rtt_ms_p50"] is not None and s["rtt_ms_p99"] >= s["rtt_ms_p50"]
