"""Helpers of the Foxglove tests: a protobuf wire-format reader (enough for Foxglove's message
types, no protobuf package needed) and a Foxglove WebSocket client built on ``websockets``."""

from __future__ import annotations

import asyncio
import json
import struct
import time
from dataclasses import dataclass, field

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]  # the SDK's, and the older name


def fields(buf: bytes) -> dict[int, list]:
    """Protobuf wire format → {field number: [values]} (varints as int, fixed64 as double,
    length-delimited as bytes: decode those again with ``fields``)."""
    out: dict[int, list] = {}
    i = 0
    while i < len(buf):
        key, i = _varint(buf, i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, i = _varint(buf, i)
        elif wire == 1:
            value, = struct.unpack_from("<d", buf, i)
            i += 8
        elif wire == 2:
            n, i = _varint(buf, i)
            value, i = buf[i:i + n], i + n
        elif wire == 5:
            value, = struct.unpack_from("<f", buf, i)
            i += 4
        else:
            raise ValueError(f"wire type {wire}")
        out.setdefault(number, []).append(value)
    return out


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    shift = value = 0
    while True:
        b = buf[i]
        i += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return value, i


def xyz(msg: bytes) -> tuple[float, float, float]:
    """A Vector3 / Point3 (1 x, 2 y, 3 z; absent = 0)."""
    f = fields(msg)
    return tuple(f.get(k, [0.0])[0] for k in (1, 2, 3))  # type: ignore[return-value]


def pose_in_frame(msg: bytes) -> tuple[str, float, float, float]:
    """foxglove.PoseInFrame → (frame_id, x, y, yaw)."""
    import math

    f = fields(msg)
    pose = fields(f[3][0])
    x, y, _ = xyz(pose[1][0])
    q = fields(pose[2][0])
    qz, qw = q.get(3, [0.0])[0], q.get(4, [0.0])[0]
    return f[2][0].decode(), x, y, 2 * math.atan2(qz, qw)


def stamp_ns(msg: bytes, number: int = 1) -> int:
    """A message's Timestamp field (1 sec, 2 nsec) in ns."""
    t = fields(fields(msg)[number][0])
    return t.get(1, [0])[0] * 1_000_000_000 + t.get(2, [0])[0]


@dataclass
class Received:
    subprotocol: str | None = None
    channels: dict[str, dict] = field(default_factory=dict)  # topic → advertised channel
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)  # topic → (timestamp, payload)
    closed_by_server: bool = False


async def _watch(url: str, seconds: float, topics: set[str] | None) -> Received:
    import websockets

    got = Received()
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None) as ws:
        got.subprotocol = ws.subprotocol
        by_sub: dict[int, str] = {}
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                m = await asyncio.wait_for(ws.recv(), 0.5)
            except asyncio.TimeoutError:
                continue
            except websockets.ConnectionClosed:
                got.closed_by_server = True
                break
            if isinstance(m, str):
                d = json.loads(m)
                if d["op"] == "advertise":
                    subs = []
                    for c in d["channels"]:
                        got.channels[c["topic"]] = c
                        if topics is None or c["topic"] in topics:
                            sid = len(by_sub) + 1
                            by_sub[sid] = c["topic"]
                            subs.append({"id": sid, "channelId": c["id"]})
                    if subs:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            elif m[0] == 1:  # messageData: opcode, subscription id, log time, payload
                _, sid, ts = struct.unpack_from("<BIQ", m)
                got.messages.setdefault(by_sub[sid], []).append((ts, m[13:]))
    return got


def watch(url: str, seconds: float, topics: set[str] | None = None) -> Received:
    """Subscribe to every channel (or ``topics``) and collect until the server closes or ``seconds``."""
    return asyncio.run(_watch(url, seconds, topics))
