"""The ``host`` command. Each subcommand lives in its own module of this package.

A subcommand module defines ``add_parser(subparsers) -> argparse.ArgumentParser``
and ``run(args) -> int``. Modules are imported lazily, so ``host track`` does not pay
for the simulator and ``host run`` on the bench never imports the calibration tools.

Errors a user can fix are raised as :class:`CliError` (or any ``ValueError``/``OSError``
subclass the runtime raises with a one-line message) and printed as one line on stderr,
exit status 2, no traceback.
"""

from __future__ import annotations

import os

# One BLAS thread: the loop's vectors are tiny, and OpenBLAS's worker would spin on the other
# core (≈ 4 µs per 1 kHz step in issue 14's profile) that the run-log writer and the OS need. Set
# before anything imports numpy; an explicit setting in the environment wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import logging  # noqa: E402
import sys  # noqa: E402
from typing import Sequence  # noqa: E402

# subcommand -> module (relative to this package)
SUBCOMMANDS: dict[str, str] = {
    "run": "run",
    "report": "report",
    "sweep": "sweep",
    "track": "track",
    "calibrate": "calibrate",
    "bench": "bench",
    "replay": "replay",
    "ports": "ports",
    "doctor": "doctor",
    "export": "export",
    "init-bench": "init_bench",
}


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


def print_summary(summary: dict, as_json: bool) -> None:
    """A command's result: ``key: value`` lines, or (``--json``) one JSON line, last on stdout."""
    import json

    if as_json:
        print(json.dumps(summary))
        return
    width = max((len(k) for k in summary), default=0)
    for key, value in summary.items():
        print(f"{key:>{width}}: {value}")


class OneLineParser(argparse.ArgumentParser):
    """argparse prints usage blocks; we print one line that names the problem and the fix."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="host", description=__doc__.splitlines()[0])
    _add_output_options(parser, 0, False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True
    for name, module in SUBCOMMANDS.items():
        mod = importlib.import_module(f"{__name__}.{module}")
        p = mod.add_parser(sub)
        # also after the subcommand (``host run --sim -q``, ``host bench view -q``), counted apart
        # and added to the top level's by parse_args
        for each in _with_nested(p):
            _add_output_options(each, argparse.SUPPRESS, argparse.SUPPRESS, suffix="_after")
        p.set_defaults(_run=mod.run)
    return parser


def _with_nested(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    """The parser and the parsers of its own subcommands (``host bench view``, ``host calibrate floor``)."""
    nested = [choice for action in parser._actions if isinstance(action, argparse._SubParsersAction)
              for choice in action.choices.values()]
    return [parser] + [q for n in nested for q in _with_nested(n)]


def _add_output_options(parser: argparse.ArgumentParser, verbose_default: object, quiet_default: object,
                        suffix: str = "") -> None:
    parser.add_argument("-v", "--verbose", action="count", default=verbose_default, dest=f"verbose{suffix}",
                        help="more log output (-vv: debug)")
    parser.add_argument("-q", "--quiet", action="store_true", default=quiet_default, dest=f"quiet{suffix}",
                        help="no progress and no log output below errors (wins over -v)")


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """The command line, with -v/-q counted wherever they stand (``host -v run -v`` is -vv)."""
    args = build_parser().parse_args(argv)
    args.verbose += vars(args).pop("verbose_after", 0) or 0
    args.quiet = args.quiet or bool(vars(args).pop("quiet_after", False))
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    level = logging.ERROR if args.quiet else logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(
        level=level,
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    try:
        return int(args._run(args) or 0)
    except (CliError, ValueError, OSError, KeyError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"host {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"host {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
