"""Loading the project's YAML files with one-line errors.

Profiles, gains and scenarios ship as package data under ``host/data/``; a name
(``paper``) selects a shipped file and a path selects the user's own.
"""

from __future__ import annotations

import dataclasses
import re
import typing
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, TypeVar

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration file is missing or malformed; the message names the file and the fix."""


class YamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader, reading ``1e-3`` and ``1e300`` as numbers (YAML 1.1 wants ``1.0e-3``
    and PyYAML gives the string '1e-3', which a user never means)."""


YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                |[-+]?\.(?:inf|Inf|INF)
                |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def parse_yaml(text: str) -> Any:
    """YAML text with :class:`YamlLoader` (the project's one way to read YAML)."""
    return yaml.load(text, Loader=YamlLoader)  # noqa: S506 (a SafeLoader subclass)


def data_dir(kind: str) -> Path:
    """Folder of the shipped files of one kind (``robots``, ``gains``, ``scenarios``...)."""
    return Path(str(resources.files("host") / "data" / kind))


def shipped_names(kind: str) -> list[str]:
    return sorted(p.stem for p in data_dir(kind).glob("*.yaml"))


def resolve(kind: str, name_or_path: str | Path) -> Path:
    """A shipped file by name, or the user's file by path."""
    text = str(name_or_path)
    if text.endswith((".yaml", ".yml")) or "/" in text:
        path = Path(text)
        if not path.is_file():
            raise ConfigError(f"{kind} file '{path}' not found")
        return path
    path = data_dir(kind) / f"{text}.yaml"
    if not path.is_file():
        raise ConfigError(
            f"unknown {kind[:-1] if kind.endswith('s') else kind} '{text}'"
            f" (choose one of: {', '.join(shipped_names(kind))}, or give a .yaml path)"
        )
    return path


def load_yaml(path: Path, what: str = "", fix: str = "",
              error: type[ConfigError] = ConfigError) -> dict[str, Any]:
    """A YAML mapping from ``path``; a missing or malformed file raises ``error`` with one line.

    ``what`` names the kind of file and ``fix`` says what to do, e.g.
    ``load_yaml(p, "floor pose", "run 'host calibrate floor'")``.
    """
    path = Path(path)
    name = f"{what} file '{path}'" if what else f"'{path}'"
    hint = f": {fix}" if fix else ""
    if not path.is_file():
        raise error(f"{name} not found{hint}")
    try:
        data = parse_yaml(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" at line {where.line + 1}" if where is not None else ""
        raise error(f"{name} is not valid YAML{at}{hint or ': fix the syntax'}") from None
    if not isinstance(data, dict):
        raise error(f"{name} is not a YAML mapping of keys to values{hint}")
    return data


def load_checked(kind: str, name_or_path: str | Path, what: str = "", fix: str = "",
                 error: type[ConfigError] = ConfigError) -> tuple[Path, dict[str, Any]]:
    """(path, mapping) of a user file checked against its schema (:mod:`host.schema`).

    ``kind`` is a schema name (``scenario``, ``robot``, ``gains``, ``motor``, ``camera``,
    ``floor``, ``markers``, ``recording``); shipped names are resolved for the first three."""
    from host.schema import validate

    folders = {"scenario": "scenarios", "robot": "robots", "gains": "gains"}
    path = resolve(folders[kind], name_or_path) if kind in folders else Path(name_or_path)
    data = load_yaml(path, what, fix, error)
    validate(kind, data, str(path), error)
    return path, data


def from_mapping(cls: type[T], data: Mapping[str, Any], where: str) -> T:
    """Build a (possibly nested) dataclass from a mapping, rejecting unknown or missing keys.

    Numbers are checked and converted (``float`` fields accept ints), lists become tuples,
    nested dataclasses (also ``X | None``) are built recursively; ``where`` prefixes errors.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping for {cls.__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where}: unknown key '{unknown[0]}' (known: {', '.join(fields)})")
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(f"{where}: missing key '{name}'")
            continue
        kwargs[name] = _convert(hints[name], data[name], f"{where}.{name}")
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _convert(ftype: Any, value: Any, where: str) -> Any:
    args = typing.get_args(ftype)
    if type(None) in args:  # Optional[X]
        if value is None:
            return None
        ftype = next(a for a in args if a is not type(None))
        args = typing.get_args(ftype)
    if dataclasses.is_dataclass(ftype):
        return from_mapping(ftype, value, where)  # type: ignore[arg-type]
    if ftype in (float, int):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got '{value}'")
        if ftype is int and not float(value).is_integer():
            raise ConfigError(f"{where}: expected an integer, got '{value}'")
        return ftype(value)
    if typing.get_origin(ftype) is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got '{value}'")
        inner = args[0] if args else Any
        return tuple(_convert(inner, v, f"{where}[{i}]") if inner in (float, int) else v
                     for i, v in enumerate(value))
    if ftype is str and not isinstance(value, str):
        raise ConfigError(f"{where}: expected text, got '{value}'")
    if ftype is bool and not isinstance(value, bool):
        raise ConfigError(f"{where}: expected true or false, got '{value}'")
    return value
