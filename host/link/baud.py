"""Baud rates: the firmware's (FW_BAUD), the host's (``--baud``), and telling a mismatch.

A host that opens the port at another rate than the firmware's UART does not see silence: it sees
bytes, sampled at the wrong instants -- garbage that never decodes to a CRC-valid frame. So "bytes
but no frame" after the banner timeout means a baud mismatch, and trying the rates the firmware
is built with finds the right one (each reopen resets an Arduino: the banner comes again).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Iterable, Optional

from host.link import protocol as P

log = logging.getLogger(__name__)

#: the host's and the firmware's default (firmware/include/config.h FW_BAUD)
DEFAULT_BAUD = 250000
#: what the firmware is built with (FW_BAUD; exact or U2X-close on a 16 MHz AVR), the default first,
#: then the rates other serial programs leave a board at
CANDIDATE_BAUDS = (250000, 115200, 500000, 1000000, 57600, 230400, 38400, 9600)


@dataclass(frozen=True)
class Listening:
    """What came back on a port at one baud rate while HELLO was sent every 0.25 s."""

    baud: int
    info: Optional[P.Info]
    rx_bytes: int
    frames: int
    errors: int

    @property
    def garbage(self) -> bool:
        """Bytes arrived but not one of them was part of a valid frame: the rate is wrong."""
        return self.info is None and self.frames == 0 and self.rx_bytes > 0


def listen(port_url: str, baud: int, timeout_s: float = 2.5) -> Listening:
    """Open ``port_url`` at ``baud``, send HELLO every 0.25 s until INFO arrives or ``timeout_s``
    passes, and count what came back. Raises the link's one-line ``LinkFailure`` (an OSError)
    when the port cannot be opened."""
    from host.link.link import RESYNC, LinkConfig, LinkFailure, open_serial

    transport = open_serial(port_url, LinkConfig(baudrate=baud, read_timeout_s=0.05))
    decoder = P.FrameDecoder()
    rx_bytes = frames = errors = 0
    try:
        deadline = time.monotonic() + timeout_s
        next_hello, seq = 0.0, 0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_hello:
                seq += 1
                transport.write(RESYNC + P.hello(seq))  # behind a delimiter, as the link sends
                next_hello = time.monotonic() + 0.25
            data = transport.read(max(1, transport.in_waiting))
            rx_bytes += len(data)
            for item in decoder.feed(data):
                if isinstance(item, P.ProtocolError):
                    errors += 1
                    continue
                frames += 1
                try:
                    msg = P.Message.parse(item)
                    if msg.type == P.MsgType.INFO:
                        return Listening(baud, P.Info.unpack(msg.body), rx_bytes, frames, errors)
                except P.ProtocolError:
                    continue
        return Listening(baud, None, rx_bytes, frames, errors)
    except OSError as exc:  # the port went away while we read
        raise LinkFailure(f"{port_url}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
    finally:
        try:
            transport.close()
        except Exception:  # noqa: BLE001 - closing a dead port must not raise
            pass


def find_baud(port_url: str, tried: int, timeout_s: float = 2.5,
              candidates: Iterable[int] = CANDIDATE_BAUDS) -> Optional[Listening]:
    """The first candidate rate (other than ``tried``) at which the firmware's banner arrives."""
    for baud in candidates:
        if baud == tried:
            continue
        try:
            heard = listen(port_url, baud, timeout_s)
        except OSError as exc:
            log.info("%s at %d baud: %s", port_url, baud, exc)
            return None
        if heard.info is not None:
            return heard
    return None


def mismatch_message(port_url: str, heard: Listening, found: Optional[Listening]) -> str:
    """One line for a port that sent garbage at ``heard.baud``: what was seen, which rate to use."""
    seen = (f"{heard.rx_bytes} bytes but no valid frame at {heard.baud} baud on {port_url} "
            f"({heard.errors} damaged frames): a baud rate mismatch")
    if found is not None:
        return (f"{seen}; the firmware answers at {found.baud} baud: use --baud {found.baud} "
                f"(or rebuild the firmware with FW_BAUD={heard.baud})")
    others = ", ".join(str(b) for b in CANDIDATE_BAUDS if b != heard.baud)
    return (f"{seen}; none of {others} answered either: check the firmware's FW_BAUD, or the baud "
            "rate of a WiFi bridge in between")
