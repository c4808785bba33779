"""Regenerates firmware/lib/protocol/test_vectors.json (run from anywhere; checks every vector with the Python codec first)."""
import json, sys
import os
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..')
sys.path.insert(0, ROOT)
from host.link import protocol as P
h = bytes.fromhex
crc = [{"data": b"123456789".hex(), "crc": "29b1", "note": "CRC-16/CCITT-FALSE check value"},
       {"data": "", "crc": "ffff"}, {"data": "00", "crc": "e1f0"}, {"data": "ff", "crc": "ff00"},
       {"data": "0102030405060708", "crc": "%04x" % P.crc16_ccitt_false(h("0102030405060708"))}]
# independent reference values for the short ones (computed bitwise here, table-free byte step in C)
for c in crc: assert P.crc16_ccitt_false(h(c["data"])) == int(c["crc"], 16), c
seq254 = bytes(range(1, 255))
cobs = [("00", "0101"), ("0000", "010101"), ("001100", "01021101"), ("11220033", "0311220233"),
        ("11223344", "0511223344"), ("11000000", "0211010101"),
        (seq254.hex(), "ff" + seq254.hex()), ((b"\x00" + seq254).hex(), "01ff" + seq254.hex()),
        (bytes(range(1, 256)).hex(), "ff" + seq254.hex() + "02ff"),
        ((bytes(range(2, 256)) + b"\x00").hex(), "ff" + bytes(range(2, 256)).hex() + "0101"),
        ((bytes(range(3, 256)) + b"\x00\x01").hex(), "fe" + bytes(range(3, 256)).hex() + "0201")]
for d, e in cobs:
    assert P.cobs_encode(h(d)).hex() == e, (d, P.cobs_encode(h(d)).hex(), e)
    assert P.cobs_decode(h(e)).hex() == d
cfg = P.Config(failsafe_ms=250, pwm_limit=200, slew_per_s=1000, telemetry_ms=20, battery_min_mv=6000)
msgs = [("hello seq 1", P.Message(1, 1)), ("arm seq 2", P.Message(2, 2)),
        ("set_pwm seq 3 right 100 left -200", P.Message(3, 3, h("6400") + h("38ff"))),
        ("set_pwm seq 65535 right 255 left -255", P.Message(3, 65535, h("ff00") + h("01ff"))),
        ("set_pwm seq 256 zero", P.Message(3, 256, h("00000000"))),
        ("stop seq 4", P.Message(4, 4)), ("config seq 5", P.Message(5, 5, cfg.pack())),
        ("get_telemetry seq 6", P.Message(6, 6)), ("ping seq 7 token 0xdeadbeef", P.Message(7, 7, h("efbeadde"))),
        ("ack of arm seq 2", P.Message(0x82, 2, h("02"))), ("nak set_pwm not armed seq 3", P.Message(0x83, 3, h("0307"))),
        ("nak set_pwm stale seq 3", P.Message(0x83, 3, h("030d"))),
        ("pong seq 7", P.Message(0x85, 7, h("efbeadde") + h("10270000"))),
        ("info banner", P.Message(0x81, 0, h("010100000101ff0000") + P.Config().pack())),
        ("telemetry", P.Message(0x84, 9, P.TelemetryBody(1, 3, 100, -200, 7400, 123456, 0, 10, 1, 2, 3, 4, 5, 1).pack()))]
frames = [{"name": n, "payload": m.payload().hex(), "wire": m.wire().hex()} for n, m in msgs]
good = h(frames[2]["wire"])
bad_crc = bytearray(good); bad_crc[4] ^= 0x01
invalid = [
    {"name": "crc flipped bit", "wire": bytes(bad_crc).hex(), "error": 1},
    {"name": "cobs code past end", "wire": "05112233" + "00", "error": 2},
    {"name": "oversize 40 bytes", "wire": "01" * 40 + "00", "error": 3},
    {"name": "too short", "wire": "03010200", "error": 4},
    {"name": "truncated to 5 bytes (ends on a group boundary)", "wire": good[:5].hex() + "00", "error": 4},
    {"name": "truncated to 9 bytes (group cut short)", "wire": good[:9].hex() + "00", "error": 2},
    {"name": "two frames glued (delimiter lost)", "wire": good[:-1].hex() + good.hex(), "error": 1},
    {"name": "valid frame with one byte dropped", "wire": (good[:6] + good[7:]).hex(), "error": 2},
]
for inv in invalid:
    out = list(P.FrameDecoder().feed(h(inv["wire"])))
    assert len(out) == 1 and isinstance(out[0], P.ProtocolError), (inv, out)
    assert int(out[0].code) == inv["error"], (inv, out[0].code)
# the SET_PWM freshness rule: seq newer than ref in int16 wrap-around order
seq_order = [(2, 1, 1), (1, 1, 0), (1, 2, 0), (1, 65535, 1), (65535, 1, 0), (0x8000, 0, 0), (0x7FFF, 0, 1),
             (0x8001, 0, 0), (0, 0x8001, 1), (300, 65000, 1), (65000, 300, 0), (1, 0, 1), (0, 65535, 1)]
for s_, r_, n_ in seq_order:
    assert P.seq_newer(s_, r_) == bool(n_), (s_, r_, n_)
# byte streams: frames and discarded frames a receiver reports (empty frames between delimiters
# are nothing at all: a sender may start every frame with 0x00)
w1, w2 = h(frames[0]["wire"]), h(frames[2]["wire"])
streams = [
    {"name": "leading delimiter", "wire": ("00" + w1.hex()), "frames": 1, "errors": 0},
    {"name": "every frame delimited on both sides", "wire": ("00" + w1.hex() + "00" + w2.hex()), "frames": 2, "errors": 0},
    {"name": "a run of delimiters", "wire": "00" * 8 + w1.hex() + "00" * 8, "frames": 1, "errors": 0},
    {"name": "noise then a delimited frame", "wire": "1337ab" + "00" + w2.hex(), "frames": 1, "errors": 1},
    {"name": "noise glued to an undelimited frame", "wire": "1337ab" + w2.hex(), "frames": 0, "errors": 1},
]
for st in streams:
    out = list(P.FrameDecoder().feed(h(st["wire"])))
    assert sum(isinstance(o, bytes) for o in out) == st["frames"], st
    assert sum(isinstance(o, P.ProtocolError) for o in out) == st["errors"], st
doc = {"_comment": "Shared test vectors of protocol v1 (docs/protocol.md). Read by tests/link (Python) and firmware/test/test_protocol.c (C). Hex strings; 'wire' includes the trailing 00 delimiter.",
       "protocol_version": 1, "crc16_ccitt_false": crc,
       "cobs": [{"decoded": d, "encoded": e} for d, e in cobs], "frames": frames, "invalid": invalid,
       "seq_newer": [{"seq": a, "ref": b, "newer": n} for a, b, n in seq_order], "streams": streams}
json.dump(doc, open(os.path.join(ROOT, 'firmware/lib/protocol/test_vectors.json'), 'w'), indent=1)
print("ok", len(frames))
