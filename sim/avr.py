"""The real firmware (.elf) running in simavr, through the project's harness (firmware/sim/harness.c).

    fw = AvrFirmware("firmware/build/uno/firmware.elf", clock)       # lockstep with a VirtualClock
    link = ProtocolLink(fw.transport, LinkConfig(), clock)            # deterministic, no threads
    ...  clock.sleep_until(t)  # runs the AVR to t; fw.motor_duty() reads OCRxx and port pins

    fw = AvrFirmware(elf, None, realtime=True)                        # free-running, wall-clock paced
    link = open_link(fw.port_url, LinkConfig(), WallClock())

In lockstep the harness only runs when the clock advances ("run until cycle N"); bytes the host
wrote are counted, the harness waits for all of them before running, and the host's transport
waits for every byte the firmware sent in that step, so a run is reproducible byte for byte.
The harness is a child process that exits when its stdin closes; :meth:`AvrFirmware.close`
(also called by the context manager and at interpreter exit) stops it.
"""

from __future__ import annotations

import json
import logging
import os
import select
import shutil
import socket
import subprocess
import time
import weakref
from pathlib import Path
from typing import Any, Optional

from host.clock import VirtualClock

log = logging.getLogger(__name__)

F_CPU = 16_000_000
REPO = Path(__file__).resolve().parents[1]
DEFAULT_HARNESS = REPO / "firmware" / "build" / "simavr-harness"
DEFAULT_ELF = REPO / "firmware" / "build" / "uno" / "firmware.elf"

# ATmega328P data-space addresses of the registers the motor driver depends on
REG = {
    "PINB": 0x23, "DDRB": 0x24, "PORTB": 0x25, "PINC": 0x26, "DDRC": 0x27, "PORTC": 0x28,
    "PIND": 0x29, "DDRD": 0x2A, "PORTD": 0x2B, "TCCR0A": 0x44, "TCCR0B": 0x45, "OCR0A": 0x47,
    "OCR0B": 0x48, "TCCR1A": 0x80, "TCCR1B": 0x81, "OCR1A": 0x88, "OCR1B": 0x8A, "TCCR2A": 0xB0,
    "TCCR2B": 0xB1, "OCR2A": 0xB3, "OCR2B": 0xB4, "UCSR0B": 0xC1, "MCUSR": 0x54, "WDTCSR": 0x60,
}


class AvrError(RuntimeError):
    """The simavr harness failed (missing toolchain, crash, timeout)."""


def toolchain_missing() -> Optional[str]:
    """None if avr-gcc, simavr's library and headers are installed, else what is missing."""
    if shutil.which("avr-gcc") is None:
        return "avr-gcc not installed (bash tools/install-system-deps.sh)"
    if not Path("/usr/include/simavr/sim_avr.h").exists():
        return "libsimavr-dev not installed (bash tools/install-system-deps.sh)"
    return None


def build(targets: tuple[str, ...] = ("firmware", "harness")) -> None:
    """Build the firmware and the harness with the project's Makefile (no-op when up to date)."""
    r = subprocess.run(["make", "-s", "-C", str(REPO / "firmware"), *targets], capture_output=True, text=True)
    if r.returncode != 0:
        tail = (r.stderr or r.stdout).strip().splitlines()[-1:] or ["make failed"]
        raise AvrError(f"building the firmware failed: {tail[0]}")


class _LockstepTransport:
    """pyserial-like socket to the harness that keeps byte counts for deterministic lockstep."""

    def __init__(self, port: int) -> None:
        self._sock = socket.create_connection(("127.0.0.1", port), timeout=5.0)
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.local_port = self._sock.getsockname()[1]  # the harness identifies us by it
        self.written = 0
        self.received = 0
        self._buf = bytearray()
        self.closed = False

    def write(self, data: bytes) -> int:
        if self.closed:
            raise OSError("transport closed")
        try:
            self._sock.sendall(data)
        except socket.timeout:
            # the harness buffers 8 KiB and the socket some more; beyond that a lockstep host
            # must let the clock run (the UART drains at the firmware's baud rate)
            raise AvrError(f"the host wrote {self.written + len(data)} bytes ahead of the simulated UART "
                           "and the socket is full: advance the clock between writes") from None
        self.written += len(data)
        return len(data)

    def sync(self, total: int, timeout_s: float = 10.0) -> None:
        """Receive until ``total`` bytes arrived on this connection (what the harness sent)."""
        deadline = time.monotonic() + timeout_s
        while self.received < total:
            left = deadline - time.monotonic()
            if left <= 0:
                raise AvrError(f"harness sent {total} bytes, received {self.received}")
            self._sock.settimeout(left)
            chunk = self._sock.recv(65536)
            if not chunk:
                raise AvrError("harness closed the UART connection")
            self._buf += chunk
            self.received += len(chunk)

    def read(self, size: int = 1) -> bytes:
        n = min(size, len(self._buf))
        out = bytes(self._buf[:n])
        del self._buf[:n]
        return out

    @property
    def in_waiting(self) -> int:
        return len(self._buf)

    def reset_input_buffer(self) -> None:
        self._buf.clear()

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._sock.close()


def _kill(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        try:
            proc.stdin.close()  # type: ignore[union-attr]
            proc.wait(timeout=2.0)
        except Exception:  # noqa: BLE001
            proc.kill()
            proc.wait(timeout=2.0)


class AvrFirmware:
    """The firmware .elf in simavr with UART0 on ``port_url`` and the motor outputs readable.

    ``clock``: a :class:`VirtualClock` to run in lockstep with (deterministic), or None to run
    freely (``realtime=True`` paces to the wall clock, for the link benchmark).
    ``battery_v``: the voltage applied to the battery divider (ADC0).
    """

    def __init__(self, elf_path: str | os.PathLike[str] = DEFAULT_ELF, clock: Optional[VirtualClock] = None, *,
                 realtime: bool = False, battery_v: float = 7.4, harness: Optional[str] = None,
                 build_missing: bool = True) -> None:
        self.elf_path = Path(elf_path)
        missing = toolchain_missing()
        if missing and not (self.elf_path.exists() and Path(harness or DEFAULT_HARNESS).exists()):
            raise AvrError(missing)
        harness_path = Path(harness) if harness else DEFAULT_HARNESS
        if build_missing and (not harness_path.exists() or not self.elf_path.exists()):
            build()
        if not self.elf_path.exists():
            raise AvrError(f"firmware {self.elf_path} not found: run 'make firmware'")
        pins_file = self.elf_path.parent / "pins.json"
        if not pins_file.exists():
            raise AvrError(f"{pins_file} not found: run 'make firmware'")
        self.pins: dict[str, Any] = json.loads(pins_file.read_text())
        self._clock = clock
        self._battery_v = battery_v
        args = [str(harness_path), str(self.elf_path), "--port", "0", "--adc0", str(self._adc_mv(battery_v))]
        if clock is None:
            args.append("--free")
            if realtime:
                args.append("--realtime")
        self._proc = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=subprocess.DEVNULL, text=True, bufsize=1)
        self._finalizer = weakref.finalize(self, _kill, self._proc)
        line = self._readline(5.0)
        if not line.startswith("port "):
            self.close()
            raise AvrError(f"harness did not start: {line!r}")
        self.port = int(line.split()[1])
        self.port_url = f"socket://127.0.0.1:{self.port}"
        self._transport: Optional[_LockstepTransport] = None
        self.cycle = 0
        if clock is not None:
            self._t0 = clock.now_s()
            clock.on_advance(self._on_advance)

    # ------------------------------------------------------------------ control channel
    def _readline(self, timeout_s: float = 10.0) -> str:
        assert self._proc.stdout is not None
        r, _, _ = select.select([self._proc.stdout], [], [], timeout_s)
        if not r:
            raise AvrError("simavr harness did not answer (timeout)")
        line = self._proc.stdout.readline()
        if not line:
            raise AvrError(f"simavr harness exited (status {self._proc.poll()})")
        return line.strip()

    def _cmd(self, cmd: str) -> str:
        if self._proc.poll() is not None:
            raise AvrError(f"simavr harness exited (status {self._proc.returncode})")
        assert self._proc.stdin is not None
        self._proc.stdin.write(cmd + "\n")
        self._proc.stdin.flush()
        return self._readline()

    def _on_advance(self, t_from: float, t_to: float) -> None:
        self.run_until_cycle(int(round((t_to - self._t0) * F_CPU)))

    def run_until_cycle(self, cycle: int) -> None:
        """Lockstep: run the AVR until ``cycle`` (after all bytes written so far have arrived)."""
        tr = self._transport
        if tr is not None and not tr.closed:
            reply = self._cmd(f"run {cycle} {tr.written} {tr.local_port}").split()
        else:
            reply = self._cmd(f"run {cycle} -1").split()
        if reply[0] != "ok":
            raise AvrError(f"harness: {' '.join(reply)}")
        self.cycle = int(reply[1])
        if tr is not None and not tr.closed:
            tr.sync(int(reply[2]))

    @property
    def transport(self) -> _LockstepTransport:
        """A pyserial-like connection to the UART for a ``threaded=False`` link (lockstep).
        Reading it again after ``close()`` opens a new connection (the host 'restarts')."""
        if self._transport is None or self._transport.closed:
            self._transport = _LockstepTransport(self.port)
        return self._transport

    # ------------------------------------------------------------------ outputs
    def regs(self) -> dict[str, int]:
        """The I/O registers the motor driver depends on (see REG), read from the simulated AVR."""
        reply = self._cmd("regs").split()
        data = bytes.fromhex(reply[2])
        self.cycle = int(reply[1])
        return {name: data[addr - 0x20] for name, addr in REG.items()}

    def _pin(self, regs: dict[str, int], pin: list[Any]) -> int:
        letter, bit = pin
        if not regs[f"DDR{letter}"] >> bit & 1:
            return 0
        return regs[f"PORT{letter}"] >> bit & 1

    def _pwm(self, regs: dict[str, int], ocr: str, pin: list[Any]) -> float:
        timer, ch = ocr[3], ocr[4]
        tccra = regs[f"TCCR{timer}A"]
        com1 = 7 if ch == "A" else 5
        letter, bit = pin
        if not regs[f"DDR{letter}"] >> bit & 1:
            return 0.0
        if tccra >> com1 & 1:
            v = regs[f"OCR{timer}{ch}"]
            wgm = tccra & 0x3
            if timer in "02" and wgm == 3:  # fast PWM: duty (OCR+1)/256
                return (v + 1) / 256.0
            return v / 255.0  # phase-correct PWM
        return float(self._pin(regs, pin))

    def motor_duty(self) -> tuple[float, float]:
        """(right, left) duty in [-1, 1] that the H-bridge sees, from OCRxx, COM bits and pins."""
        regs = self.regs()
        out = []
        for wheel in ("right", "left"):
            p = self.pins[wheel]
            pwm = self._pwm(regs, p["pwm"], p["pwm_pin"])
            if "pwm2" in p:  # dual-PWM: forward input minus reverse input
                value = pwm - self._pwm(regs, p["pwm2"], p["pwm2_pin"])
            else:
                d = self._pin(regs, p["in1"]) - self._pin(regs, p["in2"])
                value = d * pwm
                if self.pins.get("stby") is not None and not self._pin(regs, self.pins["stby"]):
                    value = 0.0
            if self.pins.get(f"invert_{wheel}"):
                value = -value
            out.append(max(-1.0, min(1.0, value)))
        return (out[0], out[1])

    def latency_cycles(self) -> tuple[int, int, int]:
        """(samples, median, max) cycles from a frame's last byte (RXC) to a motor-output change."""
        _, n, med, mx = self._cmd("lat").split()
        return int(n), int(med), int(mx)

    def reset_latency(self) -> None:
        self._cmd("latreset")

    def stat(self) -> dict[str, int]:
        """Harness counters: cycle, resets (watchdog/reset vector), crashed, rx, tx, dropped, conns."""
        parts = self._cmd("stat").split()[1:]
        return {k: int(v) for k, v in (p.split("=") for p in parts)}

    def reset(self) -> None:
        """External reset of the AVR (what opening a USB port does through DTR)."""
        self._cmd("reset")

    def _adc_mv(self, battery_v: float) -> int:
        full = self.pins.get("batt_full_scale_mv", 15000) if hasattr(self, "pins") else 15000
        return int(round(max(0.0, battery_v) * 1000 * 5000 / full))

    def set_battery_v(self, volts: float) -> None:
        self._battery_v = volts
        self._cmd(f"adc {self.pins.get('batt_adc_channel', 0)} {self._adc_mv(volts)}")

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
        if self._proc.poll() is None:
            try:
                assert self._proc.stdin is not None
                self._proc.stdin.write("quit\n")
                self._proc.stdin.flush()
            except (BrokenPipeError, OSError):
                pass
        _kill(self._proc)
        self._finalizer.detach()

    def __enter__(self) -> "AvrFirmware":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
