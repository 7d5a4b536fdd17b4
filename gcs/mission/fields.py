"""Field types and plain-data helpers shared by the mission schema and the planners' configs.

A planner declares its own configuration (gcs/planners/<name>/config.py) with these types, and
the schema builds its `planner:` union from those declarations, so this module must not import
the schema.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, StringConstraints
from pydantic_core import PydanticCustomError

Loc = tuple[str | int, ...]
Problems = Iterator[tuple[Loc, str]]  # (field path, message) pairs of the cross-field checks


def fixed_length(n: int, what: str):
    """Turn pydantic's 'Field required' at index k of a short tuple into one clear message."""

    def check(value: Any) -> Any:
        if isinstance(value, (list, tuple)) and len(value) != n:
            raise PydanticCustomError(
                "wrong_length", "expected {what}, got {count} item(s)", {"what": what, "count": len(value)}
            )
        return value

    return BeforeValidator(check)


# ---------------------------------------------------------------------------------------------
# Physical ranges: the one place that says how far, how high, how long and how fast a mission may
# go. Limits no real user of a simulated formation flight reaches; a number beyond them is a typo
# or a hostile file (takeoff_alt_m: 1e6 would make the takeoff wait some 23 days).
MAX_RANGE_M = 100_000.0  # north/east of the origin, and any horizontal distance or radius: 100 km
MAX_ALT_M = 10_000.0  # above (or below) the origin, takeoff altitude, obstacle heights: 10 km
MAX_DURATION_S = 86_400.0  # mission times and durations: one day
MAX_SPEED_MPS = 200.0  # speeds, velocities and winds (a fast plane's ~150 m/s, with margin)
MAX_ANGLE_RAD = 1_000.0  # headings and phases (a yaw schedule may wind up: ~160 turns)
MAX_RATE_RADPS = 50.0  # angular rates (an acrobatic quad's ~20 rad/s, with margin)
MAX_RATE_HZ = 1_000.0  # sensor rates
MAX_NUMBER = 1e9  # any other number in a mission file (a planner's gains and weights)
MAX_ITEMS = 2_000  # entries of any list or mapping (waypoints, events, obstacles, slots, ...)
MAX_NODES = 200_000  # values in a whole mission file (after expanding YAML aliases)
# The file itself (vehicles/yaml_files.py, shared with airframe files): at most MAX_YAML_BYTES
# (1 MiB), nested at most MAX_YAML_DEPTH (32) deep; an airframe file must be a regular file.


def ranged(lo: float, hi: float, unit: str, what: str) -> AfterValidator:
    """Refuse a number outside [lo, hi] with a message naming the limit (pydantic's own bound
    check would only say 'less than or equal to 100000')."""

    def check(value: float) -> float:
        if not lo <= value <= hi:
            message = f"{value:g} {unit} is out of range: {what} must be within [{lo:g}, {hi:g}] {unit}"
            raise PydanticCustomError("out_of_range", message)
        return value

    return AfterValidator(check)


def limits(lo: float, hi: float) -> Any:
    """The range in the JSON Schema (editors show it); `ranged` enforces it."""
    return Field(json_schema_extra={"minimum": lo, "maximum": hi})


_POS = Field(gt=0)
NORTH_EAST = Annotated[
    float,
    limits(-MAX_RANGE_M, MAX_RANGE_M),
    ranged(-MAX_RANGE_M, MAX_RANGE_M, "m", "a north/east coordinate (100 km of the origin)"),
]
DOWN = Annotated[
    float,
    limits(-MAX_ALT_M, MAX_ALT_M),
    ranged(-MAX_ALT_M, MAX_ALT_M, "m", "a down coordinate (10 km of the origin's altitude)"),
]
SPEED_COMPONENT = Annotated[
    float,
    limits(-MAX_SPEED_MPS, MAX_SPEED_MPS),
    ranged(-MAX_SPEED_MPS, MAX_SPEED_MPS, "m/s", "a velocity component"),
]

Vec3 = Annotated[
    tuple[NORTH_EAST, NORTH_EAST, DOWN],
    fixed_length(3, "a list of 3 numbers [x, y, z]"),
]  # a position or an offset in NED (or a slot [forward, right, down]), m
VelocityNed = Annotated[
    tuple[SPEED_COMPONENT, SPEED_COMPONENT, SPEED_COMPONENT],
    fixed_length(3, "a list of 3 numbers [north, east, down] in m/s"),
]
Edge = Annotated[tuple[str, str], fixed_length(2, "a pair of vehicle ids [id, id]")]
VEHICLE_ID_PATTERN = r"^[a-z][a-z0-9_]*$"
VehicleId = Annotated[str, StringConstraints(pattern=VEHICLE_ID_PATTERN)]
Positive = Annotated[float, Field(gt=0)]
Negative = Annotated[float, Field(lt=0)]
NonNegative = Annotated[float, Field(ge=0)]

# Physical quantities (the limits above).
Distance_m = Annotated[
    float, _POS, limits(0.0, MAX_RANGE_M), ranged(0.0, MAX_RANGE_M, "m", "a distance")
]  # radii, tolerances, errors
NonNegDistance_m = Annotated[
    float, limits(0.0, MAX_RANGE_M), ranged(0.0, MAX_RANGE_M, "m", "a distance")
]  # margins, noise sigmas
Altitude_m = Annotated[
    float,
    limits(-MAX_ALT_M, MAX_ALT_M),
    ranged(-MAX_ALT_M, MAX_ALT_M, "m", "an altitude (10 km of the origin's)"),
]
Height_m = Annotated[
    float, _POS, limits(0.0, MAX_ALT_M), ranged(0.0, MAX_ALT_M, "m", "a height")
]  # takeoff altitude
Time_s = Annotated[
    float, limits(0.0, MAX_DURATION_S), ranged(0.0, MAX_DURATION_S, "s", "a mission time (one day)")
]
Duration_s = Annotated[
    float, _POS, limits(0.0, MAX_DURATION_S), ranged(0.0, MAX_DURATION_S, "s", "a duration (one day)")
]
Speed_mps = Annotated[float, _POS, limits(0.0, MAX_SPEED_MPS), ranged(0.0, MAX_SPEED_MPS, "m/s", "a speed")]
SignedSpeed_mps = Annotated[
    float, limits(-MAX_SPEED_MPS, MAX_SPEED_MPS), ranged(-MAX_SPEED_MPS, MAX_SPEED_MPS, "m/s", "a speed")
]
NonNegSpeed_mps = Annotated[float, limits(0.0, MAX_SPEED_MPS), ranged(0.0, MAX_SPEED_MPS, "m/s", "a speed")]
Angle_rad = Annotated[
    float, limits(-MAX_ANGLE_RAD, MAX_ANGLE_RAD), ranged(-MAX_ANGLE_RAD, MAX_ANGLE_RAD, "rad", "an angle")
]
Rate_radps = Annotated[
    float, _POS, limits(0.0, MAX_RATE_RADPS), ranged(0.0, MAX_RATE_RADPS, "rad/s", "an angular rate")
]
SignedRate_radps = Annotated[
    float,
    limits(-MAX_RATE_RADPS, MAX_RATE_RADPS),
    ranged(-MAX_RATE_RADPS, MAX_RATE_RADPS, "rad/s", "an angular rate"),
]
Rate_hz = Annotated[float, _POS, limits(0.0, MAX_RATE_HZ), ranged(0.0, MAX_RATE_HZ, "Hz", "a rate")]


# Tags of discriminated unions show up in pydantic's error locations; the loader drops them from
# the field paths it reports. Names no mission key can have ("<field>:<variant>").
UNION_TAGS: set[str] = set()


def union_tag(name: str) -> str:
    UNION_TAGS.add(name)
    return name


class Strict(BaseModel):
    """Unknown keys are errors (a typo is not silently ignored); no inf/NaN; immutable."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


# Plain-data helpers for the cross-field checks, which run on the raw mission data (lenient: a
# malformed piece is skipped, pydantic reports it).


def num(value: Any) -> float | None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or abs(value) > MAX_NUMBER:
        return None  # beyond every range (refused at its field; 10**400 is not even a float)
    return float(value) if math.isfinite(value) else None


def seq(value: Any) -> list:
    return list(value) if isinstance(value, (list, tuple)) else []


def as_map(value: Any) -> Mapping:
    return value if isinstance(value, Mapping) else {}


def unknown_vehicle(vid: Any, ids: list[str]) -> str:
    return f"unknown vehicle {vid!r}; vehicles: {', '.join(dict.fromkeys(ids))}"
