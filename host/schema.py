"""One schema for every file a user gives: scenario, robot, gains, motor fit, camera, floor,
markers and recording description (pydantic v2 models).

Each model states the keys, their types, units (in the names) and allowed ranges, and the
rules between keys of one file. :func:`check_run` adds the rules between files (the
reference within the robot's top speed, the path inside the arena). A failure is one line
naming the file, the key path, the value and what is allowed: :func:`validate` raises
:class:`host.config.ConfigError` with it.

The models only check; the runtime keeps its frozen dataclasses (built from the checked
mapping by :func:`host.config.from_mapping`), so nothing here runs per control step.

``host sweep --set a.b=v`` overrides apply to the raw mappings; :func:`validate` is the step
that checks a composed mapping (``validate("scenario", mapping, where)``).
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Mapping

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from host.config import ConfigError

# ----------------------------------------------------------------------------- types
Finite = Annotated[float, Field(allow_inf_nan=False)]
Num = Annotated[float, Field(ge=-1e6, le=1e6, allow_inf_nan=False)]
Pos = Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)]
Fraction = Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)]
Triple = Annotated[list[Num], Field(min_length=3, max_length=3)]
PosTriple = Annotated[list[Pos], Field(min_length=3, max_length=3)]
NonNegTriple = Annotated[list[NonNeg], Field(min_length=3, max_length=3)]
Pair = Annotated[list[Num], Field(min_length=2, max_length=2)]
Byte = Annotated[int, Field(ge=0, le=255)]
Bgr = Annotated[list[Byte], Field(min_length=3, max_length=3)]

# Bounds that keep a run finite and the numbers physical: a day of run time, a control
# period between 0.1 ms and 1 s, a plant step of at least 10 µs.
MAX_DURATION_S = 86_400.0
MIN_PERIOD_S, MAX_PERIOD_S = 1e-4, 1.0
MIN_PLANT_STEP_S = 1e-5


class _Model(BaseModel):
    # strict: a string is not a number and true is not 1; unknown keys are errors
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


# ----------------------------------------------------------------------------- robot
class Geometry(_Model):
    mass_kg: Annotated[float, Field(ge=0.01, le=1000)]
    inertia_kg_m2: Annotated[float, Field(ge=1e-6, le=1000)]
    wheel_radius_m: Annotated[float, Field(ge=0.005, le=2)]
    half_track_m: Annotated[float, Field(ge=0.01, le=5)]
    com_offset_m: Annotated[float, Field(ge=-5, le=5)]

    @model_validator(mode="after")
    def _inertia(self) -> "Geometry":
        need = self.mass_kg * self.com_offset_m ** 2
        if self.inertia_kg_m2 <= need:
            raise ValueError(f"inertia_kg_m2 = {self.inertia_kg_m2:g} must exceed mass_kg * com_offset_m**2 "
                             f"= {need:g} (the yaw inertia I - m d^2 must be positive)")
        return self


class Motor(_Model):
    supply_v: Annotated[float, Field(gt=0, le=60)]
    driver_drop_v: Annotated[float, Field(ge=0, le=60)]
    resistance_ohm: Annotated[float, Field(ge=0.01, le=1e4)]
    back_emf_v_s_per_rad: Annotated[float, Field(ge=1e-4, le=100)]
    gear_efficiency: Fraction
    pwm_bits: Annotated[int, Field(ge=1, le=16)] = 8

    @model_validator(mode="after")
    def _supply(self) -> "Motor":
        if self.supply_v <= self.driver_drop_v:
            raise ValueError(f"supply_v = {self.supply_v:g} V must be above driver_drop_v = "
                             f"{self.driver_drop_v:g} V (the driver would pass no voltage)")
        return self

    def top_wheel_speed_rad_s(self) -> float:
        """No-load wheel speed at full duty: the back-EMF takes all the voltage left."""
        return (self.supply_v - self.driver_drop_v) / self.back_emf_v_s_per_rad


class Actuator(_Model):
    kind: Literal["torque", "dc_motor"]
    torque_limit_nm: Annotated[float, Field(ge=1e-4, le=1e4)]
    motor: Motor | None = None

    @model_validator(mode="after")
    def _motor(self) -> "Actuator":
        if self.kind == "dc_motor" and self.motor is None:
            raise ValueError("kind 'dc_motor' needs a 'motor' section (supply_v, driver_drop_v, ...)")
        return self


class Friction(_Model):
    viscous_nm_s_per_rad: NonNeg = 0.0
    coulomb_nm: NonNeg = 0.0


class RobotFile(_Model):
    name: str
    geometry: Geometry
    actuator: Actuator
    friction: Friction = Friction()
    marker: str = "default"
    source: str = ""


class MotorFitFile(_Model):
    model_config = ConfigDict(extra="allow", strict=True, allow_inf_nan=False, frozen=True)  # quality, steps
    format_version: Literal[1]
    kind: Literal["motor_fit"]
    robot: str = ""
    motor: Motor


# ----------------------------------------------------------------------------- gains
class Tde(_Model):
    nominal_inertia: PosTriple
    k_p: PosTriple
    k_d: PosTriple
    adapt_rate: PosTriple
    adapt_offset: PosTriple
    band: Pos
    switching_gain: NonNegTriple
    initial_gain: NonNegTriple = [0.0, 0.0, 0.0]
    gain_min: NonNeg = 0.05
    gain_max: Pos | None = None
    boundary_layer: NonNeg = 0.0
    integral_limit: Pos = 1.0
    reaching_rate_per_s: NonNeg = 0.0
    noise_band_factor: NonNeg = 0.0
    noise_window_s: Pos = 0.5
    tde_filter_s: NonNeg = 0.0

    @model_validator(mode="after")
    def _ceiling(self) -> "Tde":
        if self.gain_max is not None and self.gain_max < self.gain_min:
            raise ValueError(f"gain_max = {self.gain_max:g} must be at least gain_min = {self.gain_min:g}")
        return self


class Kinematic(_Model):
    k_position: Annotated[list[Pos], Field(min_length=2, max_length=2)] = [2.0, 2.0]
    max_speed_m_s: Pos = 0.5
    max_yaw_rate_rad_s: Pos = 4.0
    speed_loop_gain_nm_s: NonNeg = 0.0
    speed_loop_integral_nm_per_rad: NonNeg = 0.0


class GainsFile(_Model):
    tde: Tde
    kinematic: Kinematic = Kinematic()
    source: str = ""
    join_s: NonNeg = 0.0


# -------------------------------------------------------------------------- scenario
class TrajectorySection(_Model):
    kind: Literal["paper_circle", "circle", "figure_eight"]
    radius_m: Annotated[float, Field(gt=0, le=100)] = 2.0
    speed_m_s: Annotated[float, Field(gt=0, le=100)] = 2.0
    centre_m: Annotated[list[Annotated[float, Field(ge=-100, le=100)]], Field(min_length=2, max_length=2)] = [0.0, 0.0]
    clockwise: bool = False

    def peak_speed_m_s(self) -> float:
        # the figure-eight's speed_m_s is its rate × radius; its path is fastest at the crossing (√2 ×)
        return self.speed_m_s * (math.sqrt(2.0) if self.kind == "figure_eight" else 1.0)

    def half_extent_m(self) -> tuple[float, float]:
        """Half width and half height of the path around its centre."""
        return self.radius_m, self.radius_m * (0.5 if self.kind == "figure_eight" else 1.0)


class ArenaSection(_Model):
    width_m: Annotated[float, Field(gt=0, le=100)]
    height_m: Annotated[float, Field(gt=0, le=100)]
    margin_m: NonNeg = 0.08

    @model_validator(mode="after")
    def _margin(self) -> "ArenaSection":
        if 2 * self.margin_m >= min(self.width_m, self.height_m):
            raise ValueError(f"margin_m = {self.margin_m:g} leaves no room inside the arena (width_m x height_m "
                             f"= {self.width_m:g} x {self.height_m:g} m): it must be below half the smaller side")
        return self


class DisturbanceSection(_Model):
    """A shaped disturbance (sim.plant.ShapedDisturbance; a sine is the paper's with other figures)."""

    kind: Literal["sine", "square", "step", "pulse"]
    amplitude_n: Num | None = None
    rate_rad_s: NonNeg | None = None
    start_s: NonNeg | None = None
    width_s: NonNeg | None = None
    moment_nm: Num | None = None


class StateNoiseSection(_Model):
    position_m: NonNeg = 0.0
    heading_rad: NonNeg = 0.0
    velocity_m_s: NonNeg = 0.0


Unit = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]


class WebcamSection(_Model):
    """A real webcam's faults in the software camera (sim/camera.py WebcamFaults); all off by default."""

    auto_exposure: Unit = 0.0
    auto_exposure_period_s: Pos = 5.0
    white_balance: Unit = 0.0
    white_balance_period_s: Pos = 13.0
    flicker: Unit = 0.0
    mains_hz: Annotated[float, Field(gt=0, le=1000)] = 50.0
    duplicate_probability: Unit = 0.0
    rolling_shutter_s: Unit = 0.0
    clutter: Annotated[int, Field(ge=0, le=1000)] = 0
    clutter_seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = 0
    distortion: Annotated[list[Num], Field(min_length=4, max_length=14)] | None = None
    exposure_s: Unit | None = None
    drop_probability: Unit | None = None


class SimSection(_Model):
    start_pose: Triple = [0.0, 0.0, 0.0]
    disturbance: Any = "none"  # "none" | "paper" | a DisturbanceSection mapping
    state_noise: StateNoiseSection | None = None
    plant_step_s: Annotated[float, Field(ge=MIN_PLANT_STEP_S, le=MAX_PERIOD_S)] = 1e-3
    firmware: Literal["ideal", "model", "avr"] = "ideal"
    faults: list[str] = []
    camera: str | None = None
    seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = 0
    webcam: WebcamSection | None = None

    @field_validator("disturbance")
    @classmethod
    def _disturbance(cls, value: Any) -> Any:
        if value in ("none", "paper"):
            return value
        if not isinstance(value, Mapping):
            raise ValueError(f"disturbance = {_short(value)}: must be none, paper, or a mapping with a kind "
                             "(sine, square, step, pulse)")
        try:
            DisturbanceSection.model_validate(value)
        except ValidationError as exc:
            raise ValueError(describe(exc, DisturbanceSection, "").removeprefix("input: ")
                             .replace("(the file)", "disturbance", 1)) from None
        return value


class EstimatorSection(_Model):
    position_noise_m: Pos = 0.002
    heading_noise_rad: Pos = 0.02
    accel_noise_m_s2: Pos = 0.2
    yaw_accel_noise_rad_s2: Pos = 2.0
    bias_walk_m_s3: NonNeg = 0.5
    bias_walk_rad_s3: NonNeg = 2.0
    command_delay_s: Annotated[float, Field(ge=0, le=1)] = 0.004
    max_step_s: Annotated[float, Field(gt=0, le=1)] = 0.02
    gate_sigma: Pos = 6.0
    reacquire_after_rejects: Annotated[int, Field(ge=1, le=1000)] = 5
    max_age_s: Annotated[float, Field(gt=0, le=60)] = 0.25
    min_confidence: Annotated[float, Field(ge=0, le=1)] = 0.3


class ScenarioFile(_Model):
    name: str
    description: str = ""
    robot: str
    gains: str
    controller: Literal["tde-asmc", "tde-smc", "literal", "kinematic"]
    feedback: Literal["state", "vision"]
    control_period_s: Annotated[float, Field(ge=MIN_PERIOD_S, le=MAX_PERIOD_S)]
    duration_s: Annotated[float, Field(gt=0, le=MAX_DURATION_S)]
    settle_s: NonNeg
    trajectory: TrajectorySection
    arena: ArenaSection | None = None
    estimator: EstimatorSection = EstimatorSection()
    latency_budget_ms: Annotated[float, Field(gt=0, le=1e4)] | None = None
    max_speed_m_s: Annotated[float, Field(gt=0, le=100)] | None = None
    sim: SimSection = SimSection()
    settling_band_m: Annotated[float, Field(gt=0, le=10)] = 0.02  # host.metrics: settling time
    link_lost_grace_s: Annotated[float, Field(gt=0, le=MAX_DURATION_S)] = 10.0  # then stop: link_lost, exit 3

    @model_validator(mode="after")
    def _between_keys(self) -> "ScenarioFile":
        if self.settle_s >= self.duration_s:
            raise ValueError(f"settle_s = {self.settle_s:g} must be below duration_s = {self.duration_s:g} "
                             "(the metrics are taken after settle_s)")
        if self.sim.plant_step_s > self.control_period_s:
            raise ValueError(f"sim.plant_step_s = {self.sim.plant_step_s:g} must not exceed control_period_s = "
                             f"{self.control_period_s:g}")
        if self.arena is not None:  # (a start pose outside it is allowed: the run stops at once, exit 3)
            fits_arena(self.trajectory, self.arena)
        return self


def fits_arena(trajectory: TrajectorySection, arena: ArenaSection) -> None:
    """The whole path inside the arena (centred on the floor origin) less its margin."""
    ex, ey = trajectory.half_extent_m()
    cx, cy = trajectory.centre_m
    half_w, half_h = arena.width_m / 2 - arena.margin_m, arena.height_m / 2 - arena.margin_m
    if abs(cx) + ex > half_w + 1e-9 or abs(cy) + ey > half_h + 1e-9:
        biggest = min(half_w - abs(cx), (half_h - abs(cy)) * ex / ey)
        allowed = f"at most {biggest:.3g} m here" if biggest > 0 else "none fits: move centre_m"
        raise ValueError(f"trajectory.radius_m = {trajectory.radius_m:g} around centre_m ({cx:g}, {cy:g}) does not fit "
                         f"the arena (width_m x height_m = {arena.width_m:g} x {arena.height_m:g} m) less its "
                         f"margin_m = {arena.margin_m:g} ({allowed})")


# ------------------------------------------------------------------- camera, floor, markers
class RosMatrix(_Model):
    rows: Annotated[int, Field(ge=1, le=4)]
    cols: Annotated[int, Field(ge=1, le=14)]
    data: list[Num]

    @model_validator(mode="after")
    def _size(self) -> "RosMatrix":
        if len(self.data) != self.rows * self.cols:
            raise ValueError(f"data has {len(self.data)} numbers, rows x cols = {self.rows * self.cols}")
        return self


class CameraFile(_Model):
    """ROS camera_info (camera_calibration_parsers)."""

    image_width: Annotated[int, Field(ge=1, le=20000)]
    image_height: Annotated[int, Field(ge=1, le=20000)]
    camera_name: str = "camera"
    camera_matrix: RosMatrix
    distortion_model: Literal["plumb_bob", "rational_polynomial"] = "plumb_bob"
    distortion_coefficients: RosMatrix
    rectification_matrix: RosMatrix | None = None
    projection_matrix: RosMatrix | None = None

    @model_validator(mode="after")
    def _intrinsics(self) -> "CameraFile":
        k = self.camera_matrix
        if (k.rows, k.cols) != (3, 3):
            raise ValueError(f"camera_matrix must be 3 x 3, got {k.rows} x {k.cols}")
        fx, cx, fy, cy = k.data[0], k.data[2], k.data[4], k.data[5]
        for i, name, v in ((0, "fx", fx), (4, "fy", fy)):
            if v <= 0:
                raise ValueError(f"camera_matrix.data[{i}] ({name}) = {v:g} px: a focal length must be positive")
        if k.data[8] != 1.0:
            raise ValueError(f"camera_matrix.data[8] = {k.data[8]:g}: must be 1")
        for i, name, v, size in ((2, "cx", cx, self.image_width), (5, "cy", cy, self.image_height)):
            if not 0 <= v <= size:
                raise ValueError(f"camera_matrix.data[{i}] ({name}) = {v:g} px: the principal point must lie inside "
                                 f"the {self.image_width} x {self.image_height} image (image_width, image_height)")
        return self


class FloorFile(_Model):
    model_config = ConfigDict(extra="allow", strict=True, allow_inf_nan=False, frozen=True)  # informative keys
    format: Literal["floor_pose"]
    version: Literal[1]
    rvec: Triple
    tvec_m: Triple
    reprojection_error_mm: NonNeg | None = None
    source: str = ""


class PatchSection(_Model):
    offset_m: Annotated[float, Field(ge=-1, le=1)] = 0.0
    radius_m: Annotated[float, Field(ge=0.001, le=1)]  # a patch of at least 1 mm
    hsv_low: Annotated[list[Byte], Field(min_length=3, max_length=3)]
    hsv_high: Annotated[list[Byte], Field(min_length=3, max_length=3)]
    bgr: Bgr = [0, 0, 255]

    @model_validator(mode="after")
    def _bounds(self) -> "PatchSection":
        if self.hsv_low[0] > 179 or self.hsv_high[0] > 179:
            raise ValueError(f"hue bounds {self.hsv_low[0]}, {self.hsv_high[0]} must be in 0..179 (OpenCV HSV)")
        for i, name in ((1, "S"), (2, "V")):
            if self.hsv_low[i] > self.hsv_high[i]:
                raise ValueError(f"{name} bounds: hsv_low {self.hsv_low[i]} must not exceed hsv_high {self.hsv_high[i]}")
        return self


class PlateSection(_Model):
    length_m: Annotated[float, Field(ge=0.001, le=2)] = 0.16
    width_m: Annotated[float, Field(ge=0.001, le=2)] = 0.11
    bgr: Bgr = [225, 225, 225]


class RobotMarkerSection(_Model):
    name: str
    height_m: Annotated[float, Field(ge=0, le=5)] = 0.0
    reference_offset_m: Annotated[float, Field(ge=-1, le=1)] = 0.0
    plate: PlateSection | None = PlateSection()
    front: PatchSection
    rear: PatchSection | None = None


class MarkersFile(_Model):
    format: Literal["markers"]
    version: Literal[1]
    robots: Annotated[list[RobotMarkerSection], Field(min_length=1)]

    @model_validator(mode="after")
    def _unique(self) -> "MarkersFile":
        names = [r.name for r in self.robots]
        if len(set(names)) != len(names):
            raise ValueError(f"robots[].name must be unique, got {names}")
        return self


class RecordingFile(_Model):
    """A recording's ``recording.yaml`` (host/recording.py writes it)."""

    format: Literal["tde-robot-recording"]
    version: Annotated[int, Field(ge=1)]
    video: str
    codec: str = ""
    robot: str = "robot"
    source: str = ""
    loop_t0_s: Finite | None = None  # a clock time (monotonic: can exceed 1e6 s of uptime)
    frames: Annotated[int, Field(ge=0)] = 0
    complete: bool = False
    width_px: Annotated[int, Field(ge=1, le=20000)] | None = None  # set by the first frame
    height_px: Annotated[int, Field(ge=1, le=20000)] | None = None
    frames_left_out: Annotated[int, Field(ge=0)] | None = 0


SCHEMAS: dict[str, type[_Model]] = {
    "scenario": ScenarioFile, "robot": RobotFile, "gains": GainsFile, "motor": MotorFitFile,
    "camera": CameraFile, "floor": FloorFile, "markers": MarkersFile, "recording": RecordingFile,
}


# ----------------------------------------------------------------------------- checks
def validate(kind: str, data: Any, where: str, error: type[ConfigError] = ConfigError) -> BaseModel:
    """``data`` (a raw mapping, e.g. from YAML) checked against the schema of ``kind``.

    Raises ``error`` with one line: ``'<where>': <key path> = <value>: <what is allowed>``."""
    model = SCHEMAS[kind]
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise error(describe(exc, model, where)) from None


def describe(exc: ValidationError, model: type[BaseModel], where: str) -> str:
    """The first problem of ``exc`` as one line naming the file, the key, the value, what is allowed."""
    err = exc.errors(include_url=False)[0]
    loc = [p for p in err["loc"]]
    path = _dotted(loc)
    kind, msg = err["type"], err["msg"]
    head = f"'{where}'" if where else "input"
    if kind == "missing":
        return f"{head}: missing key '{path}' ({_known(model, loc[:-1])})"
    if kind == "extra_forbidden":
        return f"{head}: unknown key '{path}' ({_known(model, loc[:-1])})"
    if kind == "value_error":
        text = msg.removeprefix("Value error, ")
        return f"{head}: {path + ': ' if path else ''}{text}"
    allowed = msg.replace("Input should be", "must be").replace("Input should have", "must have")
    if kind in ("literal_error", "enum"):
        allowed = allowed.replace("must be ", "must be one of ", 1)
    if kind in ("model_type", "dict_type", "model_attributes_type"):
        allowed = "must be a mapping of keys to values"
    if kind in ("too_short", "too_long", "list_type"):
        want = (err.get("ctx") or {}).get("min_length" if kind == "too_short" else "max_length")
        allowed = f"must be a list of {want} items" if want is not None else "must be a list"
    if kind in ("float_type", "float_parsing", "int_type", "int_from_float", "int_parsing"):
        allowed = "must be an integer" if kind.startswith("int") else "must be a number"
    return f"{head}: {path or '(the file)'} = {_short(err.get('input'))}: {allowed}"


def _dotted(loc: list[Any]) -> str:
    out = ""
    for p in loc:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _short(value: Any) -> str:
    text = repr(value) if isinstance(value, str) else str(value)
    if isinstance(value, Mapping):
        text = "{" + ", ".join(map(str, list(value)[:6])) + ("...}" if len(value) > 6 else "}")
    return text if len(text) <= 60 else text[:57] + "..."


def _known(model: type[BaseModel], loc: list[Any]) -> str:
    """The keys the model at ``loc`` knows, for a missing- or unknown-key message."""
    import typing

    cls: Any = model
    for p in loc:
        if isinstance(p, int):
            continue
        field = getattr(cls, "model_fields", {}).get(p)
        if field is None:
            return "see the shipped files in host/data"
        ann = field.annotation
        cls = next((a for a in _flatten(ann) if isinstance(a, type) and issubclass(a, BaseModel)), None)
        if cls is None:
            return "see the shipped files in host/data"
    fields = getattr(cls, "model_fields", {})
    req = [n for n, f in fields.items() if f.is_required()]
    opt = [n for n, f in fields.items() if not f.is_required()]
    return "keys: " + ", ".join(req + [f"[{n}]" for n in opt]) if fields else typing.cast(str, "")


def _flatten(ann: Any) -> list[Any]:
    import typing

    args = typing.get_args(ann)
    return [ann] if not args else [x for a in args for x in _flatten(a)]


def check_run(scenario: Any, robot: Any, period_s: float, duration_s: float, where: str) -> None:
    """Rules between the files (and the options) of one run; raises ConfigError naming the key.

    ``scenario`` is a :class:`host.scenario.Scenario`, ``robot`` a :class:`host.model.RobotProfile`.
    """
    traj = scenario.trajectory
    peak = traj.speed_m_s * (math.sqrt(2.0) if traj.kind == "figure_eight" else 1.0)
    motor = robot.actuator.motor if robot.actuator.kind == "dc_motor" else None
    if motor is not None:
        top_m_s = robot.geometry.wheel_radius_m * (motor.supply_v - motor.driver_drop_v) / motor.back_emf_v_s_per_rad
        # on a circle the outer wheel runs faster than the centre by (R + L)/R
        outer = peak * (1 + robot.geometry.half_track_m / traj.radius_m) if traj.kind != "figure_eight" else peak
        if outer > top_m_s:
            raise ConfigError(
                f"'{where}': trajectory.speed_m_s = {traj.speed_m_s:g} asks the outer wheel for {outer:.3g} m/s "
                f"(radius_m {traj.radius_m:g}, half_track_m {robot.geometry.half_track_m:g}), but robot "
                f"'{robot.name}' tops out at {top_m_s:.3g} m/s = wheel_radius_m x (supply_v - driver_drop_v) / "
                "back_emf_v_s_per_rad: lower the speed")
    if period_s < MIN_PERIOD_S or period_s > MAX_PERIOD_S:
        raise ConfigError(f"control period {period_s:g} s: must be in {MIN_PERIOD_S:g}..{MAX_PERIOD_S:g} s")
    plant_step = float(scenario.sim.get("plant_step_s", 1e-3)) if scenario.sim else 1e-3
    if plant_step > period_s:
        raise ConfigError(f"'{where}': sim.plant_step_s = {plant_step:g} must not exceed the control period "
                          f"{period_s:g} s (give a longer --period)")
