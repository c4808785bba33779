"""Property tests of the Python codec (hypothesis)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from host.link import protocol as P

payloads = st.binary(min_size=P.HEADER_LEN, max_size=P.MAX_PAYLOAD)


@given(st.binary(max_size=1200))
def test_cobs_roundtrip_and_no_zero(data):
    enc = P.cobs_encode(data)
    assert 0 not in enc
    assert len(enc) <= len(data) + 1 + len(data) // 254
    assert P.cobs_decode(enc) == data


@given(payloads)
def test_frame_roundtrip(payload):
    wire = P.frame(payload)
    assert wire[-1] == 0 and 0 not in wire[:-1]
    assert len(wire) <= P.MAX_ENCODED + 1
    assert list(P.FrameDecoder().feed(wire)) == [payload]
    assert P.unframe(wire[:-1]) == payload


@given(st.lists(payloads, min_size=1, max_size=8), st.binary(max_size=64))
def test_stream_of_frames_after_garbage(frames, garbage):
    """Garbage then a delimiter, then frames back to back: every frame comes out, in order."""
    stream = garbage + b"\x00" + b"".join(P.frame(p) for p in frames)
    good = [x for x in P.FrameDecoder().feed(stream) if isinstance(x, bytes)]
    assert good[-len(frames):] == frames


@given(payloads, st.integers(min_value=0), st.integers(min_value=0, max_value=7))
def test_single_bit_flip_never_accepted(payload, pos, bit):
    wire = bytearray(P.frame(payload))
    i = pos % (len(wire) - 1)
    wire[i] ^= 1 << bit
    out = list(P.FrameDecoder().feed(bytes(wire) + b"\x00"))
    assert payload not in out
    assert all(not isinstance(x, bytes) or len(x) >= P.HEADER_LEN for x in out)


@settings(max_examples=300)
@given(st.binary(max_size=2000))
def test_random_bytes_are_bounded(data):
    dec = P.FrameDecoder()
    for item in dec.feed(data):
        if isinstance(item, bytes):
            assert P.HEADER_LEN <= len(item) <= P.MAX_PAYLOAD
        else:
            assert isinstance(item, P.ProtocolError) and 1 <= int(item.code) <= 4
    assert len(dec._buf) <= P.MAX_DECODED


@given(st.integers(-255, 255), st.integers(-255, 255), st.integers(0, 0xFFFF))
def test_set_pwm_decodes_to_its_fields(r, l, seq):
    (payload,) = list(P.FrameDecoder().feed(P.set_pwm(seq, r, l)))
    m = P.Message.parse(payload)
    assert (m.type, m.seq) == (P.MsgType.SET_PWM, seq)
    assert int.from_bytes(m.body[:2], "little", signed=True) == r
    assert int.from_bytes(m.body[2:], "little", signed=True) == l


@given(st.binary(max_size=300), st.integers(0, 0xFFFF))
def test_fast_crc_equals_the_bitwise_definition(data, init):
    assert P.crc16_ccitt_false(data, init) == P.crc16_ccitt_false_bitwise(data, init)


def _per_byte(stream: bytes):
    dec, out = P.FrameDecoder(), []
    for b in stream:
        item = dec.push(b)
        if item is not None:
            out.append(item if isinstance(item, bytes) else ("error", item.code))
    return out


@given(st.lists(st.one_of(st.builds(lambda p: P.frame(p), st.binary(min_size=P.HEADER_LEN, max_size=P.MAX_PAYLOAD)),
                          st.binary(max_size=40), st.binary(min_size=P.MAX_ENCODED - 2, max_size=P.MAX_ENCODED + 4)),
                max_size=12),
       st.lists(st.integers(1, 50), min_size=1, max_size=20))
@settings(max_examples=300)
def test_chunked_feed_equals_the_byte_by_byte_decoder(parts, cuts):
    """The fast path of feed() must say exactly what the firmware's byte decoder says."""
    stream = b"".join(parts)
    dec, got, i, k = P.FrameDecoder(), [], 0, 0
    while i < len(stream):
        n = cuts[k % len(cuts)]
        for item in dec.feed(stream[i:i + n]):
            got.append(item if isinstance(item, bytes) else ("error", item.code))
        i, k = i + n, k + 1
    assert got == _per_byte(stream)
