"""The vehicle's parameter table: typed values, limits, the dialect's wire encoding, a file.

Which parameters exist is the dialect's business (`sitl.autopilot.param_sets`); what they do
is read through `sitl.autopilot.settings`. On the wire PARAM_VALUE carries every value in a
float: PX4 puts the bytes of an INT32 into it bit-wise (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_
BYTEWISE), ArduPilot casts the integer to float (PARAM_ENCODE_C_CAST), see `encode_value`.

Values persist in a MAVProxy/Mission Planner style .parm file ("NAME VALUE" per line), so a
vehicle restarted with the same file boots with what a client set, as PX4 and ArduPilot SITL do.
"""

from __future__ import annotations

import math
import os
import struct
import tempfile
from dataclasses import dataclass
from pathlib import Path

MAV_PARAM_TYPE_UINT8 = 1
MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_INT16 = 4
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
_INTEGER_TYPES = (MAV_PARAM_TYPE_UINT8, MAV_PARAM_TYPE_INT8, MAV_PARAM_TYPE_INT16, MAV_PARAM_TYPE_INT32)

BYTEWISE = "bytewise"  # PX4
C_CAST = "c_cast"  # ArduPilot


@dataclass(frozen=True, slots=True)
class ParamDef:
    name: str
    param_type: int
    default: float
    minimum: float
    maximum: float
    description: str


def real(name: str, default: float, lo: float, hi: float, description: str) -> ParamDef:
    return ParamDef(name, MAV_PARAM_TYPE_REAL32, default, lo, hi, description)


def integer(
    name: str, default: int, lo: int, hi: int, description: str, param_type: int = MAV_PARAM_TYPE_INT32
):
    return ParamDef(name, param_type, float(default), float(lo), float(hi), description)


class ParamError(ValueError):
    pass


class ParamTable:
    def __init__(self, definitions: tuple[ParamDef, ...], encoding: str = BYTEWISE, path: Path | None = None):
        if encoding not in (BYTEWISE, C_CAST):
            raise ValueError(f"unknown parameter encoding {encoding!r}")
        self.encoding = encoding
        self._defs = {d.name: d for d in sorted(definitions, key=lambda d: d.name)}
        self._names = list(self._defs)
        self._index = {n: i for i, n in enumerate(self._names)}
        self._values = {d.name: d.default for d in self._defs.values()}
        self.version = 0  # bumps on every accepted change, so users re-derive what depends on params
        self.path = path
        self.load_problems: list[str] = []  # lines of the file that were refused, with why
        if path is not None and path.exists():
            self._load(path)

    def __len__(self) -> int:
        return len(self._names)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __contains__(self, name: str) -> bool:
        return name in self._defs

    def names(self) -> list[str]:
        return list(self._names)

    def index_of(self, name: str) -> int:
        return self._index[name]

    def name_at(self, index: int) -> str | None:
        return self._names[index] if 0 <= index < len(self._names) else None

    def definition(self, name: str) -> ParamDef | None:
        return self._defs.get(name)

    def values(self) -> dict[str, float]:
        return dict(self._values)

    def set(self, name: str, value: float, persist: bool = True) -> float:
        """Set a parameter; raises ParamError naming the problem. Returns the stored value."""
        d = self._defs.get(name)
        if d is None:
            raise ParamError(f"unknown parameter {name!r}")
        if not math.isfinite(value):
            raise ParamError(f"{name}: value {value} is not a finite number")
        if d.param_type in _INTEGER_TYPES:
            if value != int(value):
                raise ParamError(f"{name}: {value:g} is not an integer")
            value = float(int(value))
        if not d.minimum <= value <= d.maximum:
            raise ParamError(f"{name}: {value:g} is outside [{d.minimum:g}, {d.maximum:g}]")
        changed = self._values[name] != value
        self._values[name] = value
        self.version += 1
        if persist and changed and self.path is not None:
            self.save()
        return value

    def encode(self, name: str) -> float:
        return encode_value(self._values[name], self._defs[name].param_type, self.encoding)

    def decode(self, name: str, wire_value: float) -> float:
        return decode_value(wire_value, self._defs[name].param_type, self.encoding)

    # ------------------------------------------------------------------ file
    def save(self) -> None:
        """Write every value (atomically: a crash mid-write keeps the old file)."""
        assert self.path is not None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        lines = [f"{n} {_format(self._values[n], self._defs[n].param_type)}\n" for n in self._names]
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=self.path.name, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.writelines(lines)
        os.replace(tmp, self.path)

    def _load(self, path: Path) -> None:
        for number, line in enumerate(path.read_text().splitlines(), 1):
            text = line.split("#", 1)[0].strip()
            if not text:
                continue
            parts = text.replace(",", " ").split()
            if len(parts) != 2:
                self.load_problems.append(f"{path.name}:{number}: expected 'NAME VALUE', got {line!r}")
                continue
            try:
                self.set(parts[0], float(parts[1]), persist=False)
            except (ParamError, ValueError) as err:
                self.load_problems.append(f"{path.name}:{number}: {err}")


def _format(value: float, param_type: int) -> str:
    return str(int(value)) if param_type in _INTEGER_TYPES else repr(float(value))


def encode_value(value: float, param_type: int, encoding: str = BYTEWISE) -> float:
    """PX4 bytewise: an integer travels as the float whose bytes are the int's bytes.
    ArduPilot C cast: the float is the integer's value."""
    if param_type in _INTEGER_TYPES and encoding == BYTEWISE:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def decode_value(wire_value: float, param_type: int, encoding: str = BYTEWISE) -> float:
    if param_type in _INTEGER_TYPES and encoding == BYTEWISE:
        return float(struct.unpack("<i", struct.pack("<f", wire_value))[0])
    return float(wire_value)
