"""``host ports``: the serial ports of this computer and what is on them.

    host ports                 # USB serial ports: device, chip/board guess, VID:PID, manufacturer
    host ports --probe         # ... and the robot firmware's banner on each (opening resets an Arduino)
    host ports --all --json    # built-in UARTs (ttyS*) too; one JSON line, last on stdout
    host ports --probe --baud 250000   # the rate the firmware was built with (FW_BAUD)

With --probe, a port that answers with garbage instead of a banner is a baud rate mismatch: the
other rates the firmware is built with are tried, and the one that answers is named.

Exit status 0 (also when there are no ports), 2 for usage errors.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict

NO_PORTS_HINT = ("plug in the robot's USB cable (a charge-only cable carries no data; 'dmesg | tail' shows "
                 "whether the adapter was seen); to open the port you also need the 'dialout' group "
                 "(sudo usermod -aG dialout $USER, then log out and in)")


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from host.cli.serial_ports import add_baud_argument

    p = sub.add_parser("ports", help="list the serial ports and what is on them (before a bench run)")
    p.add_argument("--probe", action="store_true",
                   help="open each port and ask for the firmware's banner (resets most Arduinos; they boot disarmed)")
    p.add_argument("--timeout", type=float, default=2.5, metavar="S",
                   help="seconds to wait for a banner per port with --probe (default 2.5: covers the bootloader)")
    p.add_argument("--all", action="store_true", help="include built-in serial ports without a USB id (ttyS*)")
    add_baud_argument(p)
    p.add_argument("--json", action="store_true", help="print the ports as one JSON line, last on stdout")
    return p


def run(args: argparse.Namespace) -> int:
    from host.cli import CliError
    from host.cli.serial_ports import NOT_FLASHED, list_serial_ports, probe_port
    from host.link.baud import DEFAULT_BAUD

    if args.timeout <= 0:
        raise CliError("--timeout must be positive")
    ports = list_serial_ports()
    builtin = [p for p in ports if not p.is_usb]
    shown = ports if args.all else [p for p in ports if p.is_usb]
    rows = []
    for port in shown:
        row = port.to_dict()
        if args.probe:
            try:
                banner, mismatch = probe_port(port.device, args.timeout, args.baud or DEFAULT_BAUD)
                row["firmware"] = banner.describe() if banner else (mismatch or NOT_FLASHED)
                row["banner"] = None if banner is None else asdict(banner)
            except OSError as exc:
                row["firmware"] = f"cannot open: {str(exc).splitlines()[0]}"
                row["banner"] = None
        rows.append(row)
        if not args.json:
            _print_port(row)
    if args.json:
        print(json.dumps(rows))
    elif not shown:
        what = "serial ports" if args.all else "USB serial ports"
        ignored = "" if args.all or not builtin else (
            f" ({len(builtin)} built-in port{'s' if len(builtin) > 1 else ''} without a USB id not shown: "
            f"{', '.join(p.device for p in builtin)}; --all lists them)")
        print(f"no {what} found{ignored}: {NO_PORTS_HINT}")
    return 0


def _print_port(row: dict) -> None:
    ids = f" [{row['vid_pid']}]" if row["vid_pid"] else ""
    extra = [s for s in (row["description"], row["manufacturer"]) if s]
    print(f"{row['device']}: {row['board_guess']}{ids}" + (f" — {', '.join(extra)}" if extra else ""))
    if row["hwid"]:
        print(f"    hwid {row['hwid']}")
    if "firmware" in row:
        print(f"    {row['firmware']}")
