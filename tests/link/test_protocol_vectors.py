"""The Python codec against the shared vectors (the C tests read the same file)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from host.link import protocol as P

VECTORS = json.loads((Path(__file__).resolve().parents[2] / "firmware/lib/protocol/test_vectors.json").read_text())


def test_protocol_version_matches():
    assert VECTORS["protocol_version"] == P.PROTOCOL_VERSION


@pytest.mark.parametrize("v", VECTORS["crc16_ccitt_false"], ids=lambda v: v["data"][:16] or "empty")
def test_crc(v):
    assert P.crc16_ccitt_false(bytes.fromhex(v["data"])) == int(v["crc"], 16)


@pytest.mark.parametrize("v", VECTORS["cobs"], ids=lambda v: v["decoded"][:12])
def test_cobs(v):
    dec, enc = bytes.fromhex(v["decoded"]), bytes.fromhex(v["encoded"])
    assert P.cobs_encode(dec) == enc
    assert P.cobs_decode(enc) == dec


@pytest.mark.parametrize("v", VECTORS["frames"], ids=lambda v: v["name"])
def test_frames(v):
    payload, wire = bytes.fromhex(v["payload"]), bytes.fromhex(v["wire"])
    assert P.frame(payload) == wire
    assert list(P.FrameDecoder().feed(wire)) == [payload]
    msg = P.Message.parse(payload)
    assert msg.wire() == wire


@pytest.mark.parametrize("v", VECTORS["invalid"], ids=lambda v: v["name"])
def test_invalid(v):
    out = list(P.FrameDecoder().feed(bytes.fromhex(v["wire"])))
    assert len(out) == 1 and isinstance(out[0], P.ProtocolError)
    assert int(out[0].code) == v["error"]


@pytest.mark.parametrize("v", VECTORS["seq_newer"], ids=lambda v: f"{v['seq']}-vs-{v['ref']}")
def test_seq_newer(v):
    assert P.seq_newer(v["seq"], v["ref"]) == bool(v["newer"])


@pytest.mark.parametrize("v", VECTORS["streams"], ids=lambda v: v["name"])
def test_streams(v):
    out = list(P.FrameDecoder().feed(bytes.fromhex(v["wire"])))
    assert sum(isinstance(o, bytes) for o in out) == v["frames"]
    assert sum(isinstance(o, P.ProtocolError) for o in out) == v["errors"]
    # byte by byte, as the firmware receives it: the same
    dec = P.FrameDecoder()
    items = [i for i in (dec.push(b) for b in bytes.fromhex(v["wire"])) if i is not None]
    assert sum(isinstance(o, bytes) for o in items) == v["frames"]
    assert sum(isinstance(o, P.ProtocolError) for o in items) == v["errors"]


def test_message_encoders_match_vectors():
    by_name = {v["name"]: bytes.fromhex(v["wire"]) for v in VECTORS["frames"]}
    assert P.hello(1) == by_name["hello seq 1"]
    assert P.arm(2) == by_name["arm seq 2"]
    assert P.set_pwm(3, 100, -200) == by_name["set_pwm seq 3 right 100 left -200"]
    assert P.stop(4) == by_name["stop seq 4"]
    assert P.get_telemetry(6) == by_name["get_telemetry seq 6"]
    assert P.ping(7, 0xDEADBEEF) == by_name["ping seq 7 token 0xdeadbeef"]
    cfg = P.Config(failsafe_ms=250, pwm_limit=200, slew_per_s=1000, telemetry_ms=20, battery_min_mv=6000)
    assert P.config(5, cfg) == by_name["config seq 5"]


def test_set_pwm_range_is_checked():
    with pytest.raises(ValueError, match="outside -255..255"):
        P.set_pwm(1, 256, 0)
    assert P.duty_to_counts(2.0) == 255 and P.duty_to_counts(-0.5) == -128
    with pytest.raises(ValueError):
        P.duty_to_counts(float("nan"))
