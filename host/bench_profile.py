"""The bench profile: one commented ``bench.yaml`` instead of seven long flags on every command.

``host init-bench DIR`` writes it; ``host run --bench DIR``, ``host doctor --bench DIR`` and the
``host calibrate`` commands read it, and a flag given on the command line wins over it.
Paths in the file (the calibration folder, the motor file, a video used as the camera) are
relative to the folder that holds ``bench.yaml``. Validated by a pydantic model: a wrong key
or value is one line naming the file, the key, the value and what is allowed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from host.config import ConfigError

FILE_NAME = "bench.yaml"
FORMAT = "tde-robot-bench"
VERSION = 1


class BenchProfile(BaseModel):
    """One bench: its camera, its robot's link, its calibration and the run's defaults."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    format: str = Field(FORMAT, description=f"always {FORMAT}")
    version: int = Field(VERSION, ge=1, le=VERSION, description=f"1 (this host reads up to {VERSION})")
    camera: Optional[str] = Field(None, description="a device index (0), a stream URL, a video file or an image folder")
    port: Optional[str] = Field(None, description="a serial device (/dev/ttyUSB0, COM3) or a pyserial URL (socket://HOST:PORT)")
    baud: Optional[int] = Field(None, gt=0, le=4_000_000, description="a whole number of bits per second, e.g. 250000")
    calibration: str = Field(".", min_length=1, description="a folder with camera.yaml, floor.yaml, markers.yaml")
    motor: Optional[str] = Field(None, description="a motor file from 'host calibrate motor' (e.g. motor.yaml)")
    scenario: str = Field("bench", min_length=1, description="a scenario name (bench, paper) or a .yaml path")
    controller: Optional[str] = Field(None, description="tde-asmc, tde-smc, literal or kinematic (empty: the scenario's)")
    view: Optional[str] = Field(None, description="[HOST:]PORT for the live view, e.g. 8765 (empty: off)")
    foxglove: Optional[str] = Field(None, description="[HOST:]PORT for Foxglove, e.g. 8766 (empty: off)")

    @field_validator("camera", "port", "view", "foxglove", mode="before")
    @classmethod
    def _text(cls, value: Any) -> Any:
        # YAML reads `camera: 0` and `view: 8765` as numbers: they are names here
        if isinstance(value, bool):
            raise ValueError("a yes/no, not a name")
        return str(value) if isinstance(value, int) else value

    @field_validator("format")
    @classmethod
    def _format(cls, value: str) -> str:
        if value != FORMAT:
            raise ValueError(f"must be {FORMAT}")
        return value


def profile_path(folder: str | Path) -> Path:
    """``DIR`` or ``DIR/bench.yaml`` → the file."""
    path = Path(folder)
    return path if path.suffix in (".yaml", ".yml") else path / FILE_NAME


def load_bench_profile(folder: str | Path) -> tuple[BenchProfile, Path]:
    """(the profile, the folder its relative paths start from); one-line ConfigError otherwise."""
    path = profile_path(folder)
    if not path.is_file():
        raise ConfigError(f"bench profile '{path}' not found: make it with 'host init-bench {Path(folder)}'")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise ConfigError(f"'{path}' is not valid YAML ({str(exc).splitlines()[0]}): fix the line it names") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"'{path}' must be a mapping of keys (camera:, port:, ...), not a {type(data).__name__}")
    try:
        return BenchProfile.model_validate(data), path.parent
    except ValidationError as exc:
        raise ConfigError(_one_line(path, exc, data)) from None


def _one_line(path: Path, exc: ValidationError, data: dict[str, Any]) -> str:
    err = exc.errors()[0]
    key = ".".join(str(p) for p in err["loc"]) or "(top level)"
    if err["type"] == "extra_forbidden":
        known = ", ".join(BenchProfile.model_fields)
        return f"'{path}': unknown key '{key}' (known: {known})"
    value = data.get(str(err["loc"][0])) if err["loc"] else None
    allowed = BenchProfile.model_fields[str(err["loc"][0])].description if err["loc"] else ""
    reason = err["msg"].removeprefix("Value error, ")
    return f"'{path}': {key}: {value!r} is not allowed ({reason}): give {allowed}"


def resolve_path(base: Path, value: str) -> str:
    """A path from the file, relative to the folder of bench.yaml (absolute ones stay)."""
    p = Path(value).expanduser()
    return str(p if p.is_absolute() else base / p)


def resolve_camera(base: Path, spec: str) -> str:
    """A device index or URL stays; a file or folder next to bench.yaml is found there."""
    if spec.isdigit() or "://" in spec:
        return spec
    here = base / spec
    return str(here) if not Path(spec).is_absolute() and here.exists() else spec


TEMPLATE = """\
# The bench profile (host init-bench; docs/bench.md). Every command that takes --bench DIR reads
# it — host run, host doctor, host calibrate intrinsics|floor|colour|motor — and a flag given on
# the command line wins over the value here. Paths are relative to this file's folder.
# Empty values are unset. Checked when read: a wrong key or value names itself (exit 2).
format: {format}
version: {version}

# camera: a device index (0, 1, ...), a stream URL (http://..., rtsp://...), a video file or an
# image folder (replayed in real time)
camera: {camera}

# port: the robot's link, a serial device (/dev/ttyUSB0, /dev/ttyACM0, COM3) or a pyserial URL
# (socket://192.168.4.1:23 for a WiFi bridge). 'host ports --probe' tells which one it is.
port: {port}

# baud: the serial speed the firmware was built with, FW_BAUD (empty: the default, 250000)
baud: {baud}

# calibration: the folder with camera.yaml, floor.yaml and markers.yaml (the host calibrate
# commands write them there when given --bench), and optionally capture.yaml
calibration: {calibration}

# motor: the fitted drive model from 'host calibrate motor --bench DIR' (empty: the robot
# profile's nominal motors). Fill in once the file exists.
motor: {motor}

# scenario: bench, paper, or your own .yaml; controller: tde-asmc, tde-smc, literal, kinematic
# (empty: the scenario's)
scenario: {scenario}
controller: {controller}

# view: the live view in a browser, [HOST:]PORT (8765 serves http://127.0.0.1:8765/ on this
# machine only; 0.0.0.0:8765 to every network: there is no authentication). Empty: off.
view: {view}

# foxglove: the run served to Foxglove, [HOST:]PORT, localhost by default (docs/foxglove.md).
# Empty: off.
foxglove: {foxglove}
"""


def render_template(**values: Any) -> str:
    """The commented bench.yaml with ``values`` filled in (None → empty)."""
    defaults = BenchProfile().model_dump()
    defaults.update({k: v for k, v in values.items() if v is not None})
    text = TEMPLATE.format(**{k: _yaml_scalar(v) for k, v in defaults.items()})
    text = "\n".join(line.rstrip() for line in text.splitlines()) + "\n"
    load_check = yaml.safe_load(text)  # the template must read back as what it says
    BenchProfile.model_validate(load_check)
    return text


def _yaml_scalar(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, str):
        dumped = yaml.safe_dump(value, default_flow_style=True).strip()
        return dumped.removesuffix("\n...").removesuffix("...").strip()
    return str(value)
