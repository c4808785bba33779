"""The Python port of the state machine (sim/firmware_model.FwCore) against the C code itself
(lib/fwcore + lib/protocol compiled for the host as build/fwcore_driver): identical state and
identical transmitted bytes after every step of random and scripted sessions."""

from __future__ import annotations

import random
import struct
import subprocess

import pytest

from host.link import protocol as P
from sim.firmware_model import FwCore


class CDriver:
    def __init__(self, path) -> None:
        self.p = subprocess.Popen([str(path)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1)

    def cmd(self, line: str) -> str | None:
        self.p.stdin.write(line + "\n")
        self.p.stdin.flush()
        if line.startswith(("state", "tx")):
            return self.p.stdout.readline().strip()
        return None

    def close(self) -> None:
        self.p.stdin.close()
        self.p.wait(timeout=5)


class PyDriver:
    def __init__(self) -> None:
        self.tx = bytearray()
        self.now = 0
        self.core = FwCore(self._tx, 0, 0, 1, 0)
        self.dec = P.FrameDecoder()

    def _tx(self, wire: bytes) -> bool:
        if len(self.tx) + len(wire) > 65536:
            return False
        self.tx += wire
        return True

    def cmd(self, line: str) -> str | None:
        op, _, arg = line.partition(" ")
        c = self.core
        if op == "init":
            self.core = FwCore(self._tx, 0, 0, int(arg), self.now)
            self.dec = P.FrameDecoder()
        elif op == "t":
            while self.now < int(arg):
                self.now += 1
                c.tick(self.now)
        elif op == "rx":
            for item in self.dec.feed(bytes.fromhex(arg)):
                if isinstance(item, bytes):
                    c.on_frame(item, self.now)
                else:
                    c.on_error(int(item.code))
        elif op == "batt":
            c.set_battery(int(arg))
        elif op == "state":
            return "state %d %d %d %d %d %d %d %d %d %d %d" % (
                c.state, c.applied[0], c.applied[1], c.seq_applied, c.rx_ok, c.err_crc, c.err_frame,
                c.err_rejected, c.err_overflow, c.failsafe_count, c.err_stale)
        elif op == "tx":
            out = ("tx " + self.tx.hex()).strip()
            self.tx.clear()
            return out
        return None


def _random_frame(rng: random.Random) -> bytes:
    seq = rng.randrange(0, 65536)
    kind = rng.randrange(12)
    if kind == 0:
        return P.hello(seq)
    if kind == 1:
        return P.arm(seq)
    if kind in (2, 3, 4):
        return P.set_pwm(seq, rng.randint(-255, 255), rng.randint(-255, 255))
    if kind == 5:
        return P.Message(P.MsgType.SET_PWM, seq, struct.pack("<hh", rng.randint(-400, 400), 0)).wire()
    if kind == 6:
        return P.stop(seq)
    if kind == 7:
        cfg = P.Config(rng.choice([10, 20, 100, 250, 5000, 6000]), rng.randrange(256),
                       rng.choice([0, 0, 500, 1000, 40000]), rng.choice([0, 5, 10, 20, 50, 1001]),
                       rng.choice([0, 0, 6000]))
        return P.config(seq, cfg)
    if kind == 8:
        return P.get_telemetry(seq)
    if kind == 9:
        return P.ping(seq, rng.getrandbits(32))
    if kind == 10:  # valid frame, odd type or length
        return P.Message(rng.randrange(256), seq, bytes(rng.randrange(256) for _ in range(rng.randrange(0, 10)))).wire()
    w = bytearray(P.set_pwm(seq, 100, 100))  # corrupted
    w[rng.randrange(len(w) - 1)] ^= 1 << rng.randrange(8)
    return bytes(w)


@pytest.mark.parametrize("seed", range(12))
def test_model_matches_c_state_machine(host_tools, seed):
    rng = random.Random(seed)
    c, py = CDriver(host_tools / "fwcore_driver"), PyDriver()
    try:
        t = 0
        script = ["init %d" % rng.choice([1, 1, 1, 8])]
        for _ in range(300):
            r = rng.random()
            if r < 0.5:
                script.append("rx " + _random_frame(rng).hex())
            elif r < 0.55:
                script.append("rx " + bytes(rng.randrange(256) for _ in range(rng.randrange(1, 60))).hex())
            elif r < 0.6:
                script.append("batt %d" % rng.choice([0, 5000, 7400]))
            else:
                t += rng.choice([1, 3, 10, 49, 120, 251, 600])
                script.append("t %d" % t)
            script += ["state", "tx"]
        for line in script:
            a, b = c.cmd(line), py.cmd(line)
            assert a == b, (seed, line, a, b)
    finally:
        c.close()
