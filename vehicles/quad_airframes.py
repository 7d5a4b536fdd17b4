"""Quadcopter airframes as data: one YAML file per airframe in vehicles/airframes/.

`load_quad_airframe("chen2023_leader")` reads vehicles/airframes/chen2023_leader.yaml; a path to
a user's own .yaml/.yml file works the same way. `available_quad_airframes()` lists the shipped
names (it reads each .yaml there for its `vehicle` key). `parse_quad_airframe(text, source)` checks
YAML text without a file. No other I/O.

File format: a flat mapping. `vehicle: quad` first (the directory is shared with other vehicle
kinds' airframe files, e.g. the fixed wing's aerosonde.yaml; only files that say `vehicle: quad`
are quadcopter airframes, listed and loadable here). Text keys `name`, `description`, `sources`;
every init field of vehicles.quadcopter.QuadParams under its own name (units in the names:
mass_kg, arm_m, ...); the battery as `battery_cells` (integer) and `battery_capacity_mah`. Every
key is required (an airframe states all its physics, and where each number comes from, in
`sources`); no other key is allowed. Numbers may be YAML integers or floats. PyYAML reads
YAML 1.1, where an exponent without a decimal point (`2e-4`) is a string: write `2.0e-4` (the
error says so).

Checks, each an AirframeError (a ValueError) naming the file and the key:
- not YAML, not a mapping, `vehicle` not "quad", a key given twice, an unknown key (with the
  closest known key), a missing key, a wrong type (text, true/false, integer, number), an empty
  text;
- every QuadParams range (vehicles/quadcopter.py): finite numbers, > 0 for masses, inertias,
  lengths, rotor constants and time constants, >= 0 for drag and idle speed, rotor_min_rpm below
  rotor_max_rpm, rotor_drag_fraction in [0, 1];
- the airframe must be flyable: thrust/weight at rotor_max_rpm (full battery, out of ground
  effect) at least MIN_THRUST_TO_WEIGHT = 1.3 (below that a multirotor has too little margin to
  hold altitude while it manoeuvres, rejects a gust or the battery sags: at 0.85 of full voltage
  1.3 becomes 0.94, i.e. it can no longer hover; project choice, design guides ask for ~2);
  idle thrust (four rotors at rotor_min_rpm) below the weight (else an armed vehicle takes off
  by itself);
- the principal moments of inertia satisfy the triangle inequality (each at most the sum of the
  other two; no rigid body violates it);
- propellers do not overlap: in the "+" layout neighbouring rotor axes are sqrt(2) * arm_m
  apart, so 2 * rotor_radius_m must not exceed that;
- battery_cells an integer >= 1, battery_capacity_mah positive and finite.
"""

from __future__ import annotations

import difflib
import math
import os
from dataclasses import dataclass, fields
from importlib import resources

import yaml

from vehicles.battery import BatteryParams
from vehicles.quadcopter import InvalidQuadParams, QuadParams
from vehicles.yaml_files import (
    MAX_YAML_BYTES,
    DuplicateKeyError,
    UnhashableKeyError,
    load_yaml,
    read_text_bounded,
)

MIN_THRUST_TO_WEIGHT = 1.3
_SUFFIXES = (".yaml", ".yml")
_VEHICLE = "quad"
_TEXT_KEYS = ("name", "description", "sources")
_PARAM_KEYS = tuple(f.name for f in fields(QuadParams) if f.init)
_BOOL_KEYS = ("ground_effect_enabled",)
_BATTERY_KEYS = ("battery_cells", "battery_capacity_mah")
ALL_KEYS = ("vehicle",) + _TEXT_KEYS + _PARAM_KEYS + _BATTERY_KEYS

__all__ = [
    "ALL_KEYS",
    "MIN_THRUST_TO_WEIGHT",
    "AirframeError",
    "QuadAirframeSpec",
    "available_quad_airframes",
    "load_quad_airframe",
    "parse_quad_airframe",
]


class AirframeError(ValueError):
    """Problems with an airframe file; `source` is the file, `key` the (first) offending key (or
    None), `problems` every (key, reason) found, one per line of the message."""

    def __init__(self, source: str, key: str | None, message: str, more=()) -> None:
        self.source = source
        self.key = key
        self.reason = message
        self.problems = [(key, message), *more]
        super().__init__(
            "\n".join(f"{source}: {k}: {m}" if k else f"{source}: {m}" for k, m in self.problems)
        )


class _Problems:
    """Collects the key-level problems of a file, so every one is reported at once."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.found: list[tuple[str | None, str]] = []

    def add(self, key: str | None, message: str) -> None:
        self.found.append((key, message))

    def check(self, fn, *args):
        """fn(*args), or None with its AirframeError recorded."""
        try:
            return fn(*args)
        except AirframeError as e:
            self.found.extend(e.problems)
            return None

    def raise_any(self) -> None:
        if self.found:
            (key, message), *more = self.found
            raise AirframeError(self.source, key, message, more)


@dataclass(frozen=True, slots=True)
class QuadAirframeSpec:
    name: str
    description: str
    params: QuadParams
    battery_cells: int
    battery_capacity_mah: float
    sources: str

    def battery_params(self) -> BatteryParams:
        """The pack for vehicles.battery.Battery (its other parameters at their defaults)."""
        return BatteryParams(cells=self.battery_cells, capacity_mah=self.battery_capacity_mah)


def _airframe_dir():
    return resources.files("vehicles").joinpath("airframes")


def available_quad_airframes() -> list[str]:
    """Names of the shipped quadcopter airframes (vehicles/airframes/*.yaml saying `vehicle: quad`)."""
    names = []
    for entry in _airframe_dir().iterdir():
        if not (entry.is_file() and entry.name.endswith(".yaml")):
            continue
        try:
            data = yaml.safe_load(entry.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, yaml.YAMLError):
            continue  # not listed; loading it by path reports what is wrong
        if isinstance(data, dict) and data.get("vehicle") == _VEHICLE:
            names.append(entry.name[: -len(".yaml")])
    return sorted(names)


def load_quad_airframe(name: str | os.PathLike) -> QuadAirframeSpec:
    """A shipped airframe by name, or any airframe file by path. Raises AirframeError."""
    if isinstance(name, os.PathLike):
        name = os.fspath(name)
    if not isinstance(name, str):
        raise AirframeError("airframe", None, f"an airframe name or a path is a string, got {name!r}")
    available = available_quad_airframes()
    if name in available:
        entry = _airframe_dir().joinpath(name + ".yaml")
        source = str(entry)
        text = entry.read_text(encoding="utf-8")
    elif name.endswith(_SUFFIXES) or "/" in name or os.sep in name:
        source = name
        try:
            # A regular file under the size limit: `airframe: /dev/zero` would otherwise read forever.
            text = read_text_bounded(name, MAX_YAML_BYTES, regular_only=True)
        except FileNotFoundError:
            hint = f" (shipped airframes load by name: {', '.join(available)})" if available else ""
            raise AirframeError(source, None, f"no such airframe file{hint}") from None
        except UnicodeDecodeError as e:
            message = f"cannot read the file: not UTF-8 text (byte {e.start})"
            raise AirframeError(source, None, message) from None
        except (OSError, ValueError) as e:
            message = f"cannot read the file: {getattr(e, 'strerror', None) or e}"
            raise AirframeError(source, None, message) from None
    else:
        raise AirframeError(
            f"airframe {name!r}",
            None,
            f"unknown airframe; available: {', '.join(available)} (or give the path to a .yaml file)",
        )
    return parse_quad_airframe(text, source)


def parse_quad_airframe(text: str, source: str = "<airframe>") -> QuadAirframeSpec:
    """Parse and check the YAML text of one airframe; `source` names it in errors."""
    try:
        data = load_yaml(text)
    except DuplicateKeyError as e:
        raise AirframeError(source, str(e.key), f"given twice (again on line {e.line})") from None
    except UnhashableKeyError as e:
        message = f"a key must be a plain name, got {_describe(e.key)} (line {e.line})"
        raise AirframeError(source, None, message) from None
    except yaml.YAMLError as e:
        raise AirframeError(source, None, f"not valid YAML: {e}") from None
    if not isinstance(data, dict):
        raise AirframeError(source, None, f"must be a mapping of key: value, got {type(data).__name__}")
    if "vehicle" not in data:
        raise AirframeError(source, "vehicle", "missing: a quadcopter airframe file says `vehicle: quad`")
    if data["vehicle"] != _VEHICLE:
        raise AirframeError(
            source,
            "vehicle",
            f"must be {_VEHICLE!r} (a quadcopter airframe), got {_describe(data['vehicle'])}",
        )
    problems = _Problems(source)  # every key-level problem at once
    for key in data:
        if key not in ALL_KEYS:
            close = difflib.get_close_matches(str(key), ALL_KEYS, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else f"; known keys: {', '.join(ALL_KEYS)}"
            problems.add(str(key), f"unknown key{hint}")
    for key in ALL_KEYS:
        if key not in data:
            problems.add(key, "missing (every airframe key is required)")

    for key in _TEXT_KEYS:
        value = data.get(key, "?")
        if not isinstance(value, str):
            problems.add(key, f"must be text, got {_describe(value)}")
        elif not value.strip():
            problems.add(key, "must not be empty")
    values = {}
    for key in _PARAM_KEYS:
        if key not in data:
            continue
        value = data[key]
        if key in _BOOL_KEYS:
            if not isinstance(value, bool):
                problems.add(key, f"must be true or false, got {_describe(value)}")
            values[key] = value
        else:
            values[key] = problems.check(_number, source, key, value)
    cells = data.get("battery_cells", 1)
    if isinstance(cells, bool) or not isinstance(cells, int):
        problems.add("battery_cells", f"must be an integer, got {_describe(cells)}")
    elif cells < 1:
        problems.add("battery_cells", f"must be >= 1, got {cells}")
    capacity = problems.check(_number, source, "battery_capacity_mah", data.get("battery_capacity_mah", 1.0))
    if capacity is not None and not capacity > 0.0:
        problems.add("battery_capacity_mah", f"must be > 0, got {capacity!r}")
    problems.raise_any()

    try:
        params = QuadParams(**values)
    except InvalidQuadParams as e:
        raise AirframeError(source, e.field_name, e.reason) from None
    _check_flyable(source, params)
    return QuadAirframeSpec(
        name=data["name"].strip(),
        description=data["description"].strip(),
        params=params,
        battery_cells=cells,
        battery_capacity_mah=capacity,
        sources=data["sources"].strip(),
    )


def _describe(value) -> str:
    if value is None:
        return "nothing (null)"
    if isinstance(value, bool):
        return f"{str(value).lower()} (true/false)"
    return f"{value!r} ({type(value).__name__})"


def _number(source: str, key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        hint = ""
        if isinstance(value, str):
            try:
                float(value)
                hint = (
                    "; YAML 1.1 reads an exponent without a decimal point as text: "
                    "write e.g. 2.0e-4, not 2e-4"
                )
            except ValueError:
                pass
        raise AirframeError(source, key, f"must be a number, got {_describe(value)}{hint}")
    value = float(value)
    if not math.isfinite(value):
        raise AirframeError(source, key, f"must be finite, got {value!r}")
    return value


def _check_flyable(source: str, p: QuadParams) -> None:
    tw = p.thrust_to_weight
    if tw < MIN_THRUST_TO_WEIGHT:
        raise AirframeError(
            source,
            "rotor_max_rpm",
            f"thrust/weight at full rotor speed is {tw:.2f} (4 x k_thrust x rotor_max_rpm^2 = "
            f"{4.0 * p.rotor_max_thrust_n:.2f} N against a weight of {p.weight_n:.2f} N); "
            f"it must be at least {MIN_THRUST_TO_WEIGHT} to fly safely",
        )
    if 4.0 * p.rotor_min_thrust_n >= p.weight_n:
        raise AirframeError(
            source,
            "rotor_min_rpm",
            f"idle thrust {4.0 * p.rotor_min_thrust_n:.2f} N lifts the {p.weight_n:.2f} N weight "
            f"(hover is at {p.hover_rpm:.0f} rpm); the idle speed must be below hover",
        )
    inertia = {"ixx_kgm2": p.ixx_kgm2, "iyy_kgm2": p.iyy_kgm2, "izz_kgm2": p.izz_kgm2}
    for key, value in inertia.items():
        others = sum(v for k, v in inertia.items() if k != key)
        if value > others * (1.0 + 1e-9):
            raise AirframeError(
                source,
                key,
                f"{value} exceeds the sum of the other two principal moments ({others:.6g}); "
                "no rigid body has these moments of inertia",
            )
    spacing = math.sqrt(2.0) * p.arm_m
    if 2.0 * p.rotor_radius_m > spacing:
        raise AirframeError(
            source,
            "rotor_radius_m",
            f"propellers of {2.0 * p.rotor_radius_m:.3f} m diameter overlap: neighbouring rotor axes "
            f"are sqrt(2) x arm_m = {spacing:.3f} m apart",
        )
