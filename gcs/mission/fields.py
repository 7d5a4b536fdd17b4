"""Field types and plain-data helpers shared by the mission schema and the planners' configs.

A planner declares its own configuration (gcs/planners/<name>/config.py) with these types, and
the schema builds its `planner:` union from those declarations, so this module must not import
the schema.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, StringConstraints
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


Vec3 = Annotated[tuple[float, float, float], fixed_length(3, "a list of 3 numbers [x, y, z]")]
Edge = Annotated[tuple[str, str], fixed_length(2, "a pair of vehicle ids [id, id]")]
VEHICLE_ID_PATTERN = r"^[a-z][a-z0-9_]*$"
VehicleId = Annotated[str, StringConstraints(pattern=VEHICLE_ID_PATTERN)]
Positive = Annotated[float, Field(gt=0)]
Negative = Annotated[float, Field(lt=0)]
NonNegative = Annotated[float, Field(ge=0)]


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
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        return float(value)
    return None


def seq(value: Any) -> list:
    return list(value) if isinstance(value, (list, tuple)) else []


def as_map(value: Any) -> Mapping:
    return value if isinstance(value, Mapping) else {}


def unknown_vehicle(vid: Any, ids: list[str]) -> str:
    return f"unknown vehicle {vid!r}; vehicles: {', '.join(dict.fromkeys(ids))}"
