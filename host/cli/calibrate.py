"""`host calibrate` (placeholder until the vision issue lands)."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    return sub.add_parser("calibrate", help="not available yet")


def run(args: argparse.Namespace) -> int:
    from host.cli import CliError

    raise CliError("'host calibrate' is not implemented in this version")
