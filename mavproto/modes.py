"""Flight-mode encodings clients branch on (spec mavlink_surface.md section 2.3).

The vehicles implement a set of behaviours (`FlightMode`, named after PX4); each dialect
encodes them in HEARTBEAT.custom_mode and DO_SET_MODE its own way:
- PX4 (autopilot 12): custom_mode = main_mode << 16 | sub_mode << 24; DO_SET_MODE carries
  main in param2 and sub in param3.
- ArduPilot (autopilot 3): custom_mode is the mode number of the vehicle's table (ArduCopter
  or ArduPlane); DO_SET_MODE carries it in param2.
`ModeCodec` is one table; `mode_codec(autopilot, mav_type)` picks it, so the vehicles and the
ground station share one definition.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_FIXED_WING = 1
MAV_TYPE_QUADROTOR = 2


class FlightMode(enum.Enum):
    """Behaviours the vehicles implement, by their PX4 names (ArduPilot names in brackets)."""

    POSCTL = "POSCTL"  # [POSHOLD]: position hold without sticks; a plane's: course and altitude [CRUISE]
    HOLD = "HOLD"  # AUTO.LOITER [LOITER]
    TAKEOFF = "TAKEOFF"  # AUTO.TAKEOFF [ArduPlane TAKEOFF; ArduCopter takes off inside GUIDED]
    LAND = "LAND"  # AUTO.LAND [LAND]
    OFFBOARD = "OFFBOARD"  # [GUIDED]
    MISSION = "MISSION"  # AUTO.MISSION [AUTO]
    RTL = "RTL"  # AUTO.RTL [RTL]
    BRAKE = "BRAKE"  # [ArduCopter BRAKE]: stop as fast as possible, then hold
    FBWA = "FBWA"  # [ArduPlane FBWA]: wings level, hold altitude and airspeed (no sticks)
    ALTCTL = "ALTCTL"  # [ArduCopter ALT_HOLD]: sticks tilt, throttle climbs (sitl/autopilot/sticks.py)
    MANUAL = "MANUAL"  # [ArduCopter STABILIZE]: sticks tilt, throttle is the thrust
    ORBIT = "ORBIT"  # PX4 POSCTL.ORBIT (MAV_CMD_DO_ORBIT): circle a point (sitl/autopilot/orbit.py)


PX4_MAIN_MANUAL, PX4_MAIN_ALTCTL, PX4_MAIN_POSCTL, PX4_MAIN_AUTO = 1, 2, 3, 4
PX4_MAIN_ACRO, PX4_MAIN_OFFBOARD, PX4_MAIN_STABILIZED = 5, 6, 7
PX4_SUB_AUTO_READY, PX4_SUB_AUTO_TAKEOFF, PX4_SUB_AUTO_LOITER = 1, 2, 3
PX4_SUB_AUTO_MISSION, PX4_SUB_AUTO_RTL, PX4_SUB_AUTO_LAND = 4, 5, 6

# Every PX4 mode a client may ask for, so an unimplemented one is refused by name.
PX4_MODE_NAMES = {
    (1, 0): "MANUAL",
    (2, 0): "ALTCTL",
    (3, 0): "POSCTL",
    (3, 1): "ORBIT",  # PX4_CUSTOM_SUB_MODE_POSCTL_ORBIT
    (4, 1): "AUTO.READY",
    (4, 2): "AUTO.TAKEOFF",
    (4, 3): "AUTO.LOITER",
    (4, 4): "AUTO.MISSION",
    (4, 5): "AUTO.RTL",
    (4, 6): "AUTO.LAND",
    (4, 8): "AUTO.FOLLOW_TARGET",
    (4, 9): "AUTO.PRECLAND",
    (5, 0): "ACRO",
    (6, 0): "OFFBOARD",
    (7, 0): "STABILIZED",
}
_PX4_MAINS_WITHOUT_SUB = (
    PX4_MAIN_POSCTL,
    PX4_MAIN_OFFBOARD,
    PX4_MAIN_MANUAL,
    PX4_MAIN_ALTCTL,
    PX4_MAIN_ACRO,
    PX4_MAIN_STABILIZED,
)

# ArduPilot mode numbers (ArduCopter defines.h / ArduPlane mode.h; pymavlink mode_mapping_acm/apm).
ARDUCOPTER_MODE_NAMES = {
    0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
    7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP", 15: "AUTOTUNE", 16: "POSHOLD",
    17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB", 20: "GUIDED_NOGPS", 21: "SMART_RTL", 22: "FLOWHOLD",
    23: "FOLLOW", 24: "ZIGZAG", 25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO_RTL", 28: "TURTLE",
}  # fmt: skip
ARDUPLANE_MODE_NAMES = {
    0: "MANUAL", 1: "CIRCLE", 2: "STABILIZE", 3: "TRAINING", 4: "ACRO", 5: "FBWA", 6: "FBWB",
    7: "CRUISE", 8: "AUTOTUNE", 10: "AUTO", 11: "RTL", 12: "LOITER", 13: "TAKEOFF", 14: "AVOID_ADSB",
    15: "GUIDED", 16: "INITIALISING", 17: "QSTABILIZE", 18: "QHOVER", 19: "QLOITER", 20: "QLAND",
    21: "QRTL", 22: "QAUTOTUNE", 23: "QACRO", 24: "THERMAL", 25: "LOITERALTQLAND", 26: "AUTOLAND",
}  # fmt: skip


@dataclass(frozen=True)
class ModeCodec:
    """One dialect's table: behaviour <-> custom_mode <-> DO_SET_MODE (param2, param3)."""

    dialect: str  # "px4" | "ardupilot"
    vehicle: str  # "copter" | "plane"
    autopilot: int
    encoding: dict[FlightMode, int]  # custom_mode reported for each implemented behaviour
    decoding: dict[int, FlightMode]  # custom_mode a client may request -> behaviour

    def custom_mode(self, mode: FlightMode) -> int:
        return self.encoding[mode]

    def mode_from_custom_mode(self, custom_mode: int) -> FlightMode | None:
        if self.dialect == "px4":
            main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
            if main in _PX4_MAINS_WITHOUT_SUB:
                sub = 0
            custom_mode = (main << 16) | (sub << 24)
        return self.decoding.get(custom_mode)

    def custom_mode_from_set_mode(self, param2: float, param3: float) -> int:
        """custom_mode asked by DO_SET_MODE's params (finite numbers expected)."""
        if self.dialect == "px4":
            return ((int(param2) & 0xFF) << 16) | ((int(param3) & 0xFF) << 24)
        return int(param2)

    def set_mode_params(self, mode: FlightMode) -> tuple[float, float]:
        """(param2, param3) of DO_SET_MODE that asks for `mode`."""
        custom = self.encoding[mode]
        if self.dialect == "px4":
            return float((custom >> 16) & 0xFF), float((custom >> 24) & 0xFF)
        return float(custom), 0.0

    def name(self, custom_mode: int) -> str:
        """The mode's name as this autopilot's ground stations show it."""
        if self.dialect == "px4":
            main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
            return px4_mode_name(main, sub)
        table = ARDUPLANE_MODE_NAMES if self.vehicle == "plane" else ARDUCOPTER_MODE_NAMES
        return table.get(custom_mode, f"UNKNOWN({custom_mode})")

    @property
    def implemented(self) -> tuple[FlightMode, ...]:
        return tuple(self.encoding)


def _px4(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


_PX4_ENCODING = {
    FlightMode.POSCTL: _px4(PX4_MAIN_POSCTL),
    FlightMode.HOLD: _px4(PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER),
    FlightMode.TAKEOFF: _px4(PX4_MAIN_AUTO, PX4_SUB_AUTO_TAKEOFF),
    FlightMode.LAND: _px4(PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND),
    FlightMode.OFFBOARD: _px4(PX4_MAIN_OFFBOARD),
    FlightMode.MISSION: _px4(PX4_MAIN_AUTO, PX4_SUB_AUTO_MISSION),
    FlightMode.RTL: _px4(PX4_MAIN_AUTO, PX4_SUB_AUTO_RTL),
}


def _codec(dialect: str, vehicle: str, encoding: dict[FlightMode, int], shown_only=()) -> ModeCodec:
    """A table whose requests decode as the inverse of its encoding; `shown_only` behaviours
    share another one's number and are never asked for (ArduCopter's takeoff shows as GUIDED)."""
    autopilot = MAV_AUTOPILOT_PX4 if dialect == "px4" else MAV_AUTOPILOT_ARDUPILOTMEGA
    decoding = {custom: mode for mode, custom in encoding.items() if mode not in shown_only}
    return ModeCodec(dialect, vehicle, autopilot, encoding, decoding)


PX4_SUB_POSCTL_ORBIT = 1
# Orbit is entered with DO_ORBIT only; the heartbeat shows it as POSCTL's ORBIT sub mode.
_PX4_COPTER_ENCODING = {
    **_PX4_ENCODING,
    FlightMode.ALTCTL: _px4(PX4_MAIN_ALTCTL),
    FlightMode.MANUAL: _px4(PX4_MAIN_MANUAL),
    FlightMode.ORBIT: _px4(PX4_MAIN_POSCTL, PX4_SUB_POSCTL_ORBIT),
}
PX4_COPTER = _codec("px4", "copter", _PX4_COPTER_ENCODING, shown_only=(FlightMode.ORBIT,))
PX4_PLANE = _codec("px4", "plane", _PX4_ENCODING)

_COPTER_ENCODING = {
    FlightMode.POSCTL: 16,  # POSHOLD
    FlightMode.HOLD: 5,  # LOITER
    FlightMode.TAKEOFF: 4,  # ArduCopter climbs out inside GUIDED
    FlightMode.LAND: 9,
    FlightMode.OFFBOARD: 4,  # GUIDED
    FlightMode.MISSION: 3,  # AUTO
    FlightMode.RTL: 6,
    FlightMode.BRAKE: 17,
    FlightMode.ALTCTL: 2,  # ALT_HOLD
    FlightMode.MANUAL: 0,  # STABILIZE
}
ARDUCOPTER = _codec("ardupilot", "copter", _COPTER_ENCODING, shown_only=(FlightMode.TAKEOFF,))

_PLANE_ENCODING = {
    FlightMode.POSCTL: 7,  # CRUISE: course and altitude hold at the cruise airspeed (PX4 FW POSCTL)
    FlightMode.HOLD: 12,  # LOITER
    FlightMode.TAKEOFF: 13,
    FlightMode.LAND: 10,  # ArduPlane lands in AUTO (a NAV_LAND item); there is no LAND mode
    FlightMode.OFFBOARD: 15,  # GUIDED
    FlightMode.MISSION: 10,  # AUTO
    FlightMode.RTL: 11,
    FlightMode.FBWA: 5,
}
ARDUPLANE = _codec("ardupilot", "plane", _PLANE_ENCODING, shown_only=(FlightMode.LAND,))


def mode_codec(autopilot: int, mav_type: int) -> ModeCodec:
    """The table a client must use for a vehicle announcing (autopilot, type) in its heartbeat."""
    plane = mav_type == MAV_TYPE_FIXED_WING
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ARDUPLANE if plane else ARDUCOPTER
    return PX4_PLANE if plane else PX4_COPTER


def codec_for(dialect: str, vehicle: str) -> ModeCodec:
    """The table of a dialect ("px4" | "ardupilot") and vehicle ("quad" | "plane")."""
    plane = vehicle == "plane"
    if dialect == "ardupilot":
        return ARDUPLANE if plane else ARDUCOPTER
    if dialect == "px4":
        return PX4_PLANE if plane else PX4_COPTER
    raise ValueError(f"unknown dialect {dialect!r} (px4 or ardupilot)")


# PX4 helpers kept for readability where only PX4 is meant.
def px4_custom_mode(mode: FlightMode) -> int:
    return _PX4_ENCODING[mode]


def px4_main_sub(mode: FlightMode) -> tuple[int, int]:
    c = _PX4_ENCODING[mode]
    return (c >> 16) & 0xFF, (c >> 24) & 0xFF


def px4_mode_from_main_sub(main: int, sub: int) -> FlightMode | None:
    """The implemented mode for (main, sub), or None. POSCTL/OFFBOARD ignore the sub mode."""
    return PX4_COPTER.mode_from_custom_mode(_px4(main & 0xFF, sub & 0xFF))


def px4_mode_from_custom_mode(custom_mode: int) -> FlightMode | None:
    return PX4_COPTER.mode_from_custom_mode(custom_mode)


def px4_mode_name(main: int, sub: int) -> str:
    if (main, sub) in PX4_MODE_NAMES:
        return PX4_MODE_NAMES[(main, sub)]
    if main in _PX4_MAINS_WITHOUT_SUB:
        sub = 0
    return PX4_MODE_NAMES.get((main, sub), f"UNKNOWN({main}/{sub})")
