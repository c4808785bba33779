"""A serial line with a baud rate on each end, for the simulated board: what a host at the wrong
rate really reads.

:func:`uart_resample` turns bytes sent 8N1 at one rate into what a UART at another rate samples
(start-bit edge, mid-bit samples, a framing error when the stop bit reads 0, delivered as 0x00
as Linux does without PARMRK/IGNPAR). :class:`PtyLine` is a pseudo-terminal in front of the simavr
harness's TCP port: the host opens ``PtyLine.device`` with pyserial at ``--baud``, the line reads
the rate the host set (termios2 on the pty master) and re-times every byte between it and the
firmware's UART rate, so a mismatch gives the garbage a real USB-serial adapter would.
"""

from __future__ import annotations

import fcntl
import os
import select
import socket
import struct
import threading
import tty
from typing import Optional

TCGETS2 = 0x802C542A  # Linux, struct termios2 (44 bytes): c_ispeed at 36, c_ospeed at 40


def avr_actual_baud(nominal: int, f_cpu: int = 16_000_000) -> float:
    """The rate an ATmega328P's UART runs at for ``nominal`` (U2X, as the firmware sets it)."""
    ubrr = (f_cpu // 4 // nominal - 1) // 2
    return f_cpu / (8 * (ubrr + 1))


def uart_resample(data: bytes, tx_baud: float, rx_baud: float) -> bytes:
    """The bytes a UART at ``rx_baud`` receives when ``data`` is sent back to back, 8N1, at
    ``tx_baud``. Identical rates (within the ~4 % a UART tolerates) give ``data`` back."""
    if not data:
        return b""
    bits: list[int] = []
    for b in data:
        bits.append(0)
        bits.extend((b >> k) & 1 for k in range(8))
        bits.append(1)
    n = len(bits)
    t_bit, r_bit = 1.0 / tx_baud, 1.0 / rx_baud

    def level(t: float) -> int:
        i = int(t / t_bit)
        return bits[i] if 0 <= i < n else 1

    out = bytearray()
    i = 0  # tx bit index from which to look for the next start edge
    while True:
        while i < n and not (bits[i] == 0 and (i == 0 or bits[i - 1] == 1)):
            i += 1
        if i >= n:
            return bytes(out)
        t0 = i * t_bit
        if level(t0 + 0.5 * r_bit) != 0:  # a glitch, not a start bit
            i += 1
            continue
        value = 0
        for k in range(8):
            value |= level(t0 + (1.5 + k) * r_bit) << k
        stop_t = t0 + 9.5 * r_bit
        out.append(value if level(stop_t) == 1 else 0x00)  # framing error: read as \0
        i = max(i + 1, int(stop_t / t_bit) + 1)


def pty_baud(fd: int) -> int:
    """The output baud rate set on a pty (through its master ``fd``), as pyserial set it."""
    buf = fcntl.ioctl(fd, TCGETS2, bytes(44))
    return struct.unpack_from("<I", buf, 40)[0]


class PtyLine:
    """A pty whose other end is the simulated board at ``socket://127.0.0.1:tcp_port``, running its
    UART at ``firmware_baud`` (nominal; the AVR's actual U2X rate is used)."""

    def __init__(self, tcp_port: int, firmware_baud: int) -> None:
        self._fw_baud = avr_actual_baud(firmware_baud)
        self._master, slave = os.openpty()
        tty.setraw(self._master)
        self.device = os.ttyname(slave)
        self._slave = slave  # held open so the pty survives the host closing and reopening it
        self._tcp_port = tcp_port
        self._sock: Optional[socket.socket] = None
        self._stop = False
        self.host_bytes = self.board_bytes = 0
        self._thread = threading.Thread(target=self._run, name="pty-line", daemon=True)
        self._thread.start()

    def _connect(self) -> socket.socket:
        s = socket.create_connection(("127.0.0.1", self._tcp_port), timeout=5.0)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return s

    def _run(self) -> None:
        self._sock = self._connect()
        while not self._stop:
            r, _, _ = select.select([self._master, self._sock], [], [], 0.05)
            if self._master in r:
                try:
                    data = os.read(self._master, 4096)
                except OSError:
                    data = b""
                if data:
                    self.host_bytes += len(data)
                    self._sock.sendall(uart_resample(data, pty_baud(self._master), self._fw_baud))
            if self._sock in r:
                data = self._sock.recv(4096)
                if not data:  # the board went away: reconnect (the harness takes the newest client)
                    self._sock.close()
                    self._sock = self._connect()
                    continue
                self.board_bytes += len(data)
                os.write(self._master, uart_resample(data, self._fw_baud, pty_baud(self._master)))

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2.0)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
        if self._sock is not None:
            self._sock.close()

    def __enter__(self) -> "PtyLine":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
