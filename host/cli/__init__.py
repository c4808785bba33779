"""Drive a small two-wheel robot around a path with a camera watching it, or simulate it.

The ``host`` command. Each subcommand lives in its own module of this package.

A subcommand module defines ``add_parser(subparsers) -> argparse.ArgumentParser``
and ``run(args) -> int``. Modules are imported lazily, so ``host track`` does not pay
for the simulator and ``host run`` on the bench never imports the calibration tools.

Errors a user can fix are raised as :class:`CliError` (or any ``ValueError``/``OSError``
subclass the runtime raises with a one-line message) and printed as one line on stderr,
exit status 2, no traceback. Anything else is a bug: one line, exit status 1 (the traceback
with -vv). The statuses are :class:`host.cli.exit_codes.ExitCode`.
"""

from __future__ import annotations

import os

# One BLAS thread: the loop's vectors are tiny, and OpenBLAS's worker would spin on the other
# core (≈ 4 µs per 1 kHz step in issue 14's profile), and a busy second core slows this one. Set
# before anything imports numpy; an explicit setting in the environment wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import logging  # noqa: E402
import math  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
from typing import Callable, Sequence  # noqa: E402

from host.cli.exit_codes import ExitCode  # noqa: E402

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


USAGE_EPILOG = """\
first steps:
  host run --sim --view 8080          watch a simulated run in the browser, then read the report
  host report runs/<folder>           the report of a run (picture and page)
  host ports                          find the robot's USB port
  host doctor --camera 0 --port /dev/ttyUSB0 --calibration DIR
                                      check the camera, the robot and the calibration before a run
  host run --camera 0 --port /dev/ttyUSB0 --calibration DIR
                                      drive the real robot (it asks before the motors move)

exit status: 0 done, 1 internal error (a bug: report it), 2 bad usage or input (one line says
which), 3 the run ended on a safety stop, 4 a benchmark missed its goals.
'host COMMAND --help' explains each command; README.md and docs/ the rest."""


def number(low: float | None = None, high: float | None = None, *, integer: bool = False,
           low_open: bool = False, unit: str = "") -> Callable[[str], float]:
    """An argparse ``type`` for a finite number in ``[low, high]`` (``low_open``: above ``low``).

    ``nan``, ``inf`` and out-of-range values are usage errors (one line, exit 2), never a
    silent substitute or a run without end."""
    def parse(text: str) -> float:
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}' is not {'an integer' if integer else 'a number'}") from None
        u = f" {unit}" if unit else ""
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"'{text}' is not a finite number")
        if low is not None and (value <= low if low_open else value < low):
            raise argparse.ArgumentTypeError(f"{text}{u}: must be {'above' if low_open else 'at least'} {low:g}{u}")
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(f"{text}{u}: must be at most {high:g}{u}")
        return value

    parse.__name__ = "integer" if integer else "number"  # argparse names the type in its message
    return parse


def speed_factor(text: str) -> float:
    """``--speed``: 0 (as fast as it goes) or 0.01..1000 times real time (slower would take ages,
    and a factor like 1e-300 overflows the clock)."""
    value = number(0.0, 1000.0)(text)
    if 0 < value < 0.01:
        raise argparse.ArgumentTypeError(f"{text}: must be 0 (as fast as it goes) or 0.01 to 1000 (times real time)")
    return value


def positive(high: float, unit: str = "") -> Callable[[str], float]:
    """A finite number above 0 and at most ``high``."""
    return number(0.0, high, low_open=True, unit=unit)


def count(low: int = 1, high: int = 1_000_000) -> Callable[[str], float]:
    return number(low, high, integer=True)


def refuse_overwrite(path: "os.PathLike[str] | str", force: bool, option: str = "-o") -> None:
    """Outputs never replace a file without ``--force``: checked before the work starts."""
    from pathlib import Path

    path = Path(path)
    if path.is_dir():
        raise CliError(f"{option} {path} is a folder: give a file name")
    if path.exists() and not force:
        raise CliError(f"{option} {path} exists: give another name, or --force to replace it")


def add_calibration_options(p: argparse.ArgumentParser, files: Sequence[str], required: bool = False) -> None:
    """``--calibration DIR`` (the folder the calibration commands fill) and, per file, an option
    naming that one file (``--intrinsics``, ``--floor``, ``--markers``), which wins over the folder's."""
    p.add_argument("--calibration", metavar="DIR",
                   help="calibration folder (camera.yaml, floor.yaml, markers.yaml)"
                   + ("" if required else "; or name the files one by one"))
    for name in files:
        option, what = CALIBRATION_FILE_OPTIONS[name]
        p.add_argument(f"--{option}", metavar=name.upper().replace(".", "_"), help=f"{what} (instead of DIR/{name})")


CALIBRATION_FILE_OPTIONS = {"camera.yaml": ("intrinsics", "camera intrinsics file (ROS camera_info)"),
                            "floor.yaml": ("floor", "floor pose file"),
                            "markers.yaml": ("markers", "marker file")}


def calibration_file(args: argparse.Namespace, name: str, needed_for: str = "") -> "Path | None":
    """The file ``name`` from its own option, else from ``--calibration DIR``; None if neither
    is given. ``needed_for`` makes it required (one line says how to give it)."""
    from pathlib import Path

    option = CALIBRATION_FILE_OPTIONS[name][0]
    given = getattr(args, option.replace("-", "_"), None)
    folder = getattr(args, "calibration", None)
    if folder is not None and Path(folder).is_file():
        raise CliError(f"--calibration {folder} is a file: --calibration names a folder; "
                       f"give the file with --{option} {folder}")
    if folder is not None and not Path(folder).is_dir():
        raise CliError(f"calibration folder '{folder}' not found: make it with the 'host calibrate' commands")
    if given:
        return Path(given)
    if folder is not None:
        return Path(folder) / name
    if needed_for:
        bench = ", --calibration DIR or --bench DIR" if hasattr(args, "bench") else " or --calibration DIR"
        raise CliError(f"{needed_for} needs --{option} FILE{bench}")
    return None


def print_summary(summary: dict, as_json: bool) -> None:
    """A command's result: ``key: value`` lines, or (``--json``) one JSON line, last on stdout."""
    import json

    if as_json:
        print(json.dumps(summary))
        return
    width = max((len(k) for k in summary), default=0)
    for key, value in summary.items():
        print(f"{key:>{width}}: {plain_value(key, value)}")


_UNITS = (("_m_s", "m/s"), ("_nm_per_s", "N·m/s"), ("_per_s", "/s"), ("_ms", "ms"), ("_us", "µs"),
          ("_mm", "mm"), ("_px", "px"), ("_rad", "rad"), ("_deg", "°"), ("_nm", "N·m"), ("_m", "m"),
          ("_s", "s"), ("_v", "V"), ("_hz", "Hz"), ("_fps", "fps"), ("_ohm", "Ω"))


def plain_value(key: str, value: object) -> str:
    """A summary value for people: 4 significant digits, with the unit its key names."""
    def num(v: object) -> str:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return str(v)
        if isinstance(v, int):
            return str(v)
        return "nan" if math.isnan(v) else f"{v:.4g}"

    if isinstance(value, (list, tuple)):
        text = "[" + ", ".join(num(v) for v in value) + "]"
    elif isinstance(value, dict):
        text = ", ".join(f"{k} {num(v)}" for k, v in value.items()) if value else "-"
        return text
    else:
        text = num(value)
    if isinstance(value, (int, float, list, tuple)) and not isinstance(value, bool):
        base = re.sub(r"_(p\d+|mean|median|max|min|runs)$", "", key)  # latency_ms_p99 is in ms
        unit = next((u for suffix, u in _UNITS if base.endswith(suffix)), "")
        if key.endswith("_fraction"):
            return f"{text}" if isinstance(value, (list, tuple)) else f"{100 * float(value):.3g} %"
        if unit:
            return f"{text} {unit}"
    return text


class OneLineParser(argparse.ArgumentParser):
    """argparse prints usage blocks; we print one line that names the problem and the fix."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="host", description=__doc__.splitlines()[0], epilog=USAGE_EPILOG,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"host {_version()}")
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


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("tde-robot-host")
    except PackageNotFoundError:  # run from a source tree without installing
        return "unknown (not installed)"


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


def _quiet_opencv(verbose: int) -> None:
    """OpenCV's own WARN lines (a camera backend probing, a codec) only with -v."""
    level = "INFO" if verbose >= 2 else ("WARNING" if verbose >= 1 else "ERROR")
    os.environ["OPENCV_LOG_LEVEL"] = level  # read when cv2 is first imported (here, or in a child process)
    if "cv2" in sys.modules:  # already imported: set it directly
        try:
            sys.modules["cv2"].setLogLevel({"ERROR": 2, "WARNING": 3, "INFO": 4}[level])
        except AttributeError:
            pass


def one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    if isinstance(exc, KeyError) and exc.args:
        text = f"missing or unknown key {exc.args[0]!r}"
    return text.splitlines()[0] if text else type(exc).__name__


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    level = logging.ERROR if args.quiet else logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(
        level=level,
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    _quiet_opencv(0 if args.quiet else args.verbose)
    try:
        return int(args._run(args) or 0)
    except (CliError, ValueError, OSError, KeyError) as exc:
        print(f"host {args.command}: error: {one_line(exc)}", file=sys.stderr)
        return ExitCode.USAGE
    except KeyboardInterrupt:
        print(f"host {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - a bug: say so in one line, the traceback with -vv
        if args.verbose >= 2:
            import traceback

            traceback.print_exc()
        print(f"host {args.command}: internal error: {type(exc).__name__}: {one_line(exc)} "
              "(a bug: -vv shows the traceback)", file=sys.stderr)
        return ExitCode.INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
