"""What is on the serial ports: the USB-serial chip behind each port, and the robot firmware's banner.

Used by ``host ports`` and ``host doctor``. Listing reads the operating system's port list
(``serial.tools.list_ports``) and opens nothing. Probing opens a port (which resets most
Arduinos, as any serial open does), sends HELLO every 0.25 s and waits for the firmware's INFO
(its boot banner or the reply): it changes nothing on the firmware, which boots DISARMED.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass
from typing import Any, Iterable, Optional

from host.link import protocol as P
from host.link.baud import DEFAULT_BAUD

# (vid, pid) -> what it is in plain words; pid None = any product of that vendor
USB_SERIAL_CHIPS: dict[tuple[int, Optional[int]], str] = {
    (0x2341, 0x0043): "Arduino Uno R3 (ATmega16U2 USB-serial)",
    (0x2341, 0x0001): "Arduino Uno (ATmega8U2 USB-serial)",
    (0x2341, 0x0243): "Genuino Uno (ATmega16U2 USB-serial)",
    (0x2A03, 0x0043): "Arduino Uno (arduino.org, ATmega16U2 USB-serial)",
    (0x2341, 0x0042): "Arduino Mega 2560 R3 (not a board this firmware is built for)",
    (0x2341, 0x8036): "Arduino Leonardo (not a board this firmware is built for)",
    (0x2341, None): "an Arduino board",
    (0x1A86, 0x7523): "CH340 USB-serial (most Uno and Nano clones)",
    (0x1A86, 0x55D4): "CH9102 USB-serial (newer Nano clones, some ESP32 boards)",
    (0x0403, 0x6001): "FTDI FT232R USB-serial (genuine Nano, FTDI adapters)",
    (0x0403, 0x6015): "FTDI FT231X USB-serial",
    (0x0403, None): "an FTDI USB-serial adapter",
    (0x10C4, 0xEA60): "CP210x USB-serial (NodeMCU/ESP8266 and ESP32 boards, some adapters)",
    (0x067B, 0x2303): "PL2303 USB-serial adapter",
    (0x303A, 0x1001): "ESP32-S3/C3 native USB (USB-serial/JTAG)",
    (0x303A, None): "an Espressif ESP32 board (native USB)",
}
NOT_FLASHED = "no answer (not our firmware, or it is not flashed: see docs/bench.md)"
STATE_NAMES = {0: "DISARMED", 1: "ARMED", 2: "FAILSAFE", 3: "FAULT"}


def usb_serial_chip(vid: Optional[int], pid: Optional[int]) -> str:
    """A plain-words guess of the board or USB-serial chip from the USB vendor and product ids."""
    if vid is None:
        return "built-in serial port (no USB id)"
    name = USB_SERIAL_CHIPS.get((vid, pid)) or USB_SERIAL_CHIPS.get((vid, None))
    return name or f"unknown USB device {vid:04x}:{pid or 0:04x}"


@dataclass(frozen=True)
class SerialPort:
    """One port as the operating system lists it, with the guess of what is behind it."""

    device: str
    description: str
    hwid: str
    vid_pid: Optional[str]  # "1a86:7523", None for a built-in UART
    manufacturer: Optional[str]
    serial_number: Optional[str]
    board_guess: str

    @property
    def is_usb(self) -> bool:
        return self.vid_pid is not None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _from_port_info(info: Any) -> SerialPort:
    vid, pid = getattr(info, "vid", None), getattr(info, "pid", None)

    def text(name: str) -> Optional[str]:
        value = getattr(info, name, None)
        return None if value in (None, "", "n/a") else str(value)

    return SerialPort(device=str(info.device), description=text("description") or "",
                      hwid=text("hwid") or "", vid_pid=None if vid is None else f"{vid:04x}:{pid or 0:04x}",
                      manufacturer=text("manufacturer"), serial_number=text("serial_number"),
                      board_guess=usb_serial_chip(vid, pid))


def list_serial_ports(infos: Iterable[Any] | None = None) -> list[SerialPort]:
    """Every serial port the operating system lists (``infos``: ``comports()`` entries, for tests)."""
    if infos is None:
        from serial.tools import list_ports

        infos = list_ports.comports()
    return sorted((_from_port_info(i) for i in infos), key=lambda p: (not p.is_usb, p.device))


@dataclass(frozen=True)
class Banner:
    """What the firmware says about itself in INFO."""

    protocol_version: int
    firmware_version: str
    board: str
    driver: str
    state: str
    reset_cause: int

    @staticmethod
    def from_info(info: P.Info) -> "Banner":
        return Banner(info.protocol_version, "%d.%d.%d" % info.fw_version,
                      P.BOARDS.get(info.board, f"board {info.board}"), P.DRIVERS.get(info.driver, "?"),
                      STATE_NAMES.get(info.state, f"state {info.state}"), info.reset_cause)

    def describe(self) -> str:
        text = f"tde-robot firmware {self.firmware_version}, protocol v{self.protocol_version}, board {self.board}"
        if self.protocol_version != P.PROTOCOL_VERSION:
            text += f" (this host speaks v{P.PROTOCOL_VERSION}: flash this version's firmware)"
        return text


def add_baud_argument(p: argparse.ArgumentParser) -> None:
    """``--baud`` on every command that opens a port (the firmware's FW_BAUD)."""
    p.add_argument("--baud", type=int, default=None, metavar="N",
                   help=f"serial baud rate: the firmware's FW_BAUD (default: bench.yaml's baud with --bench, "
                        f"else {DEFAULT_BAUD}; socket:// URLs carry bytes at any rate)")


def probe_port(port_url: str, timeout_s: float = 2.5, baudrate: int = DEFAULT_BAUD) -> tuple[Optional[Banner], str]:
    """The firmware's banner on ``port_url`` at ``baudrate`` (None if nothing answers) and, when
    garbage came back instead, a one-line baud mismatch finding naming the rate that answers
    (other rates tried: each reopen resets the board). Raises the link's one-line LinkFailure
    (an OSError) when the port cannot be opened."""
    from host.link.baud import find_baud, listen, mismatch_message

    heard = listen(port_url, baudrate, timeout_s)
    if heard.info is not None:
        return Banner.from_info(heard.info), ""
    if heard.garbage:
        return None, mismatch_message(port_url, heard, find_baud(port_url, baudrate, timeout_s))
    return None, ""


def probe_banner(port_url: str, timeout_s: float = 2.5, baudrate: int = DEFAULT_BAUD) -> Optional[Banner]:
    """Open ``port_url``, send HELLO until the firmware's INFO arrives or ``timeout_s`` passes.

    Returns None when nothing answers in protocol v1 framing; raises the link's one-line
    :class:`host.link.LinkFailure` (an ``OSError``) when the port cannot be opened."""
    from host.link.baud import listen

    heard = listen(port_url, baudrate, timeout_s)
    return None if heard.info is None else Banner.from_info(heard.info)
