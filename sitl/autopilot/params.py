"""The vehicle's parameter table (PX4 names and units).

Every parameter listed here changes the behaviour it names; `limits_from_params` and the
commander read them. Values are REAL32 or INT32; PX4 sends INT32 values bit-wise inside the
float field of PARAM_VALUE (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), see `encode_value`.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from vehicles.control.setpoint import FlightLimits

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True, slots=True)
class ParamDef:
    name: str
    param_type: int
    default: float
    minimum: float
    maximum: float
    description: str


PX4_PARAMS: tuple[ParamDef, ...] = (
    ParamDef(
        "COM_DISARM_LAND",
        MAV_PARAM_TYPE_REAL32,
        2.0,
        -1.0,
        20.0,
        "s on the ground after landing before auto-disarm (<0: never)",
    ),
    ParamDef(
        "COM_DISARM_PRFLT",
        MAV_PARAM_TYPE_REAL32,
        10.0,
        -1.0,
        20.0,
        "s armed on the ground without takeoff before auto-disarm (<0: never)",
    ),
    ParamDef(
        "COM_OF_LOSS_T",
        MAV_PARAM_TYPE_REAL32,
        1.0,
        0.0,
        60.0,
        "s without offboard setpoints before the vehicle leaves OFFBOARD for HOLD",
    ),
    ParamDef("MC_PITCHRATE_MAX", MAV_PARAM_TYPE_REAL32, 220.0, 0.0, 1800.0, "deg/s max pitch rate"),
    ParamDef("MC_ROLLRATE_MAX", MAV_PARAM_TYPE_REAL32, 220.0, 0.0, 1800.0, "deg/s max roll rate"),
    ParamDef("MC_YAWRATE_MAX", MAV_PARAM_TYPE_REAL32, 200.0, 0.0, 1800.0, "deg/s max yaw rate"),
    ParamDef(
        "MIS_TAKEOFF_ALT",
        MAV_PARAM_TYPE_REAL32,
        2.5,
        0.0,
        1000.0,
        "m takeoff height above home when NAV_TAKEOFF gives no altitude",
    ),
    ParamDef("MPC_LAND_SPEED", MAV_PARAM_TYPE_REAL32, 0.7, 0.3, 3.0, "m/s descent speed in LAND"),
    ParamDef("MPC_TILTMAX_AIR", MAV_PARAM_TYPE_REAL32, 45.0, 1.0, 89.0, "deg max tilt in flight"),
    ParamDef("MPC_TKO_SPEED", MAV_PARAM_TYPE_REAL32, 1.5, 0.2, 5.0, "m/s climb speed in TAKEOFF"),
    ParamDef(
        "MPC_XY_VEL_MAX", MAV_PARAM_TYPE_REAL32, 12.0, 0.0, 20.0, "m/s max horizontal speed in every mode"
    ),
    ParamDef("MPC_Z_VEL_MAX_DN", MAV_PARAM_TYPE_REAL32, 1.5, 0.5, 4.0, "m/s max descent speed"),
    ParamDef("MPC_Z_VEL_MAX_UP", MAV_PARAM_TYPE_REAL32, 3.0, 0.5, 8.0, "m/s max climb speed"),
)


class ParamError(ValueError):
    pass


class ParamTable:
    def __init__(self, definitions: tuple[ParamDef, ...] = PX4_PARAMS) -> None:
        self._defs = {d.name: d for d in sorted(definitions, key=lambda d: d.name)}
        self._names = list(self._defs)
        self._values = {d.name: d.default for d in self._defs.values()}
        self.version = 0  # bumps on every accepted change, so users re-derive what depends on params

    def __len__(self) -> int:
        return len(self._names)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def names(self) -> list[str]:
        return list(self._names)

    def index_of(self, name: str) -> int:
        return self._names.index(name)

    def name_at(self, index: int) -> str | None:
        return self._names[index] if 0 <= index < len(self._names) else None

    def definition(self, name: str) -> ParamDef | None:
        return self._defs.get(name)

    def set(self, name: str, value: float) -> float:
        """Set a parameter; raises ParamError naming the problem. Returns the stored value."""
        d = self._defs.get(name)
        if d is None:
            raise ParamError(f"unknown parameter {name!r}")
        if not math.isfinite(value):
            raise ParamError(f"{name}: value {value} is not a finite number")
        if d.param_type == MAV_PARAM_TYPE_INT32:
            value = float(int(value))
        if not d.minimum <= value <= d.maximum:
            raise ParamError(f"{name}: {value:g} is outside [{d.minimum:g}, {d.maximum:g}]")
        self._values[name] = value
        self.version += 1
        return value


def encode_value(value: float, param_type: int) -> float:
    """PX4 bytewise encoding: an INT32 travels as the float whose bytes are the int's bytes."""
    if param_type == MAV_PARAM_TYPE_INT32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def decode_value(wire_value: float, param_type: int) -> float:
    if param_type == MAV_PARAM_TYPE_INT32:
        return float(struct.unpack("<i", struct.pack("<f", wire_value))[0])
    return float(wire_value)


def limits_from_params(params: ParamTable) -> FlightLimits:
    return FlightLimits(
        max_speed_xy_mps=params["MPC_XY_VEL_MAX"],
        max_climb_mps=params["MPC_Z_VEL_MAX_UP"],
        max_descent_mps=params["MPC_Z_VEL_MAX_DN"],
        max_tilt_rad=math.radians(params["MPC_TILTMAX_AIR"]),
        max_roll_pitch_rate_radps=math.radians(min(params["MC_ROLLRATE_MAX"], params["MC_PITCHRATE_MAX"])),
        max_yaw_rate_radps=math.radians(params["MC_YAWRATE_MAX"]),
    )
