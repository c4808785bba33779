"""Marker description: per robot two colour patches (front, rear) on a plate at a height.

A marker file (YAML, ``format: markers``, ``version: 1``) lists the robots::

    robots:
      - name: robot
        height_m: 0.09              # patch plane above the floor (parallax correction)
        reference_offset_m: 0.0     # C = patch midpoint + offset along the heading
        plate: {length_m: 0.16, width_m: 0.11, bgr: [225, 225, 225]}
        front: {offset_m: 0.045, radius_m: 0.018, hsv_low: [45, 90, 50], hsv_high: [80, 255, 255], bgr: [60, 170, 40]}
        rear:  {offset_m: -0.045, radius_m: 0.018, hsv_low: [100, 120, 50], hsv_high: [125, 255, 255], bgr: [190, 90, 20]}

HSV is OpenCV's (H 0..179, S and V 0..255). A hue range whose low end is above its high end
wraps through 0 (reds). ``bgr`` is the patch colour the software camera paints; the tracker
only uses the HSV bounds. A robot without ``rear`` is a single-colour target (position only).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any


from host.vision.geometry import CalibrationFileError, read_versioned, write_commented_yaml

MARKER_FORMAT = "markers"
MARKER_VERSION = 1


@dataclass(frozen=True)
class HsvBounds:
    """Inclusive HSV box; ``low[0] > high[0]`` means the hue range wraps through 0.

    ``space="bgr"`` makes it a plain BGR box instead (``host track --bgr``); marker files
    always hold HSV.
    """

    low: tuple[int, int, int]
    high: tuple[int, int, int]
    space: str = "hsv"

    def __post_init__(self) -> None:
        low = tuple(int(v) for v in self.low)
        high = tuple(int(v) for v in self.high)
        if len(low) != 3 or len(high) != 3:
            raise ValueError(f"colour bounds need 3 numbers each, got {list(low)} and {list(high)}")
        if self.space not in ("hsv", "bgr"):
            raise ValueError(f"colour space must be 'hsv' or 'bgr', got '{self.space}'")
        if self.space == "bgr":
            if not all(0 <= a <= b <= 255 for a, b in zip(low, high)):
                raise ValueError(f"BGR bounds must satisfy 0 <= low <= high <= 255, got {list(low)} {list(high)}")
            object.__setattr__(self, "low", low)
            object.__setattr__(self, "high", high)
            return
        if not (0 <= low[0] <= 179 and 0 <= high[0] <= 179):
            raise ValueError(f"hue bounds must be in 0..179 (OpenCV HSV), got {low[0]} and {high[0]}")
        for i in (1, 2):
            if not (0 <= low[i] <= high[i] <= 255):
                raise ValueError(f"S and V bounds must satisfy 0 <= low <= high <= 255, got {list(low)} {list(high)}")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    @property
    def wraps(self) -> bool:
        return self.space == "hsv" and self.low[0] > self.high[0]


@dataclass(frozen=True)
class PatchSpec:
    """One colour disc of a marker, at ``offset_m`` along the robot's heading from the marker centre."""

    offset_m: float
    radius_m: float
    hsv: HsvBounds
    bgr: tuple[int, int, int] = (0, 0, 255)


@dataclass(frozen=True)
class PlateSpec:
    """The card the patches sit on (the software camera paints it; its colour is the patches' background)."""

    length_m: float = 0.16
    width_m: float = 0.11
    bgr: tuple[int, int, int] = (225, 225, 225)


@dataclass(frozen=True)
class RobotMarker:
    name: str
    height_m: float
    front: PatchSpec
    rear: PatchSpec | None = None  # None: single-colour target, position only
    reference_offset_m: float = 0.0
    plate: PlateSpec | None = field(default_factory=PlateSpec)

    @property
    def spacing_m(self) -> float:
        return 0.0 if self.rear is None else abs(self.front.offset_m - self.rear.offset_m)

    @property
    def patches(self) -> tuple[PatchSpec, ...]:
        return (self.front,) if self.rear is None else (self.front, self.rear)


@dataclass(frozen=True)
class MarkerSet:
    robots: tuple[RobotMarker, ...]

    def by_name(self, name: str) -> RobotMarker:
        for r in self.robots:
            if r.name == name:
                return r
        raise ValueError(f"no robot '{name}' in the marker file (have: {', '.join(r.name for r in self.robots)})")

    def with_robot(self, robot: RobotMarker) -> "MarkerSet":
        return MarkerSet(tuple(robot if r.name == robot.name else r for r in self.robots))

    # -- files ----------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        def patch(p: PatchSpec) -> dict[str, Any]:
            return {
                "offset_m": p.offset_m,
                "radius_m": p.radius_m,
                "hsv_low": list(p.hsv.low),
                "hsv_high": list(p.hsv.high),
                "bgr": list(p.bgr),
            }

        robots = []
        for r in self.robots:
            d: dict[str, Any] = {"name": r.name, "height_m": r.height_m, "reference_offset_m": r.reference_offset_m}
            if r.plate is not None:
                d["plate"] = {"length_m": r.plate.length_m, "width_m": r.plate.width_m, "bgr": list(r.plate.bgr)}
            d["front"] = patch(r.front)
            if r.rear is not None:
                d["rear"] = patch(r.rear)
            robots.append(d)
        return {"format": MARKER_FORMAT, "version": MARKER_VERSION, "robots": robots}

    def save(self, path: Path) -> None:
        write_commented_yaml(path, "Marker geometry and colour bounds (docs/calibration.md); HSV is OpenCV's (H 0..179)",
                             self.to_dict())

    @staticmethod
    def load(path: Path) -> "MarkerSet":
        path = Path(path)
        fix = "see docs/calibration.md for the marker file, 'host calibrate colour' writes the bounds"
        data = read_versioned(path, "marker", fix, MARKER_FORMAT, MARKER_VERSION)
        from host.schema import validate

        validate("markers", data, str(path), CalibrationFileError)
        try:
            return MarkerSet.from_dict(data)
        except (KeyError, TypeError, ValueError) as exc:
            raise CalibrationFileError(f"marker file '{path}' is malformed ({exc}): {fix}") from None

    @staticmethod
    def from_dict(data: dict[str, Any]) -> "MarkerSet":
        def patch(d: dict[str, Any]) -> PatchSpec:
            return PatchSpec(
                offset_m=float(d.get("offset_m", 0.0)),
                radius_m=float(d["radius_m"]),
                hsv=HsvBounds(tuple(d["hsv_low"]), tuple(d["hsv_high"])),
                bgr=tuple(int(v) for v in d.get("bgr", (0, 0, 255))),
            )

        robots = []
        for r in data["robots"]:
            plate = r.get("plate")
            robots.append(
                RobotMarker(
                    name=str(r["name"]),
                    height_m=float(r.get("height_m", 0.0)),
                    front=patch(r["front"]),
                    rear=patch(r["rear"]) if r.get("rear") else None,
                    reference_offset_m=float(r.get("reference_offset_m", 0.0)),
                    plate=None
                    if plate is None
                    else PlateSpec(float(plate["length_m"]), float(plate["width_m"]), tuple(int(v) for v in plate["bgr"])),
                )
            )
        if not robots:
            raise ValueError("no robots listed")
        names = [r.name for r in robots]
        if len(set(names)) != len(names):
            raise ValueError(f"robot names must be unique, got {names}")
        return MarkerSet(tuple(robots))


def single_colour_target(hsv: HsvBounds, name: str = "target", height_m: float = 0.0, radius_m: float = 0.0) -> MarkerSet:
    """A position-only target of one colour (``host track --hsv``); radius 0 = size unknown."""
    return MarkerSet((RobotMarker(name, height_m, PatchSpec(0.0, radius_m, hsv), None, 0.0, None),))


def replace_bounds(robot: RobotMarker, front: HsvBounds | None = None, rear: HsvBounds | None = None) -> RobotMarker:
    out = robot
    if front is not None:
        out = replace(out, front=replace(out.front, hsv=front))
    if rear is not None and out.rear is not None:
        out = replace(out, rear=replace(out.rear, hsv=rear))
    return out
