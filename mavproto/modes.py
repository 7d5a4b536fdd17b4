"""Flight-mode encodings clients branch on (spec mavlink_surface.md section 2.3).

PX4: custom_mode = main_mode << 16 | sub_mode << 24; DO_SET_MODE carries main in param2 and
sub in param3.
"""

from __future__ import annotations

import enum


class FlightMode(enum.Enum):
    """Modes the vehicles implement, by their PX4 names."""

    POSCTL = "POSCTL"
    HOLD = "HOLD"  # AUTO.LOITER
    TAKEOFF = "TAKEOFF"  # AUTO.TAKEOFF
    LAND = "LAND"  # AUTO.LAND
    OFFBOARD = "OFFBOARD"


PX4_MAIN_MANUAL, PX4_MAIN_ALTCTL, PX4_MAIN_POSCTL, PX4_MAIN_AUTO = 1, 2, 3, 4
PX4_MAIN_ACRO, PX4_MAIN_OFFBOARD, PX4_MAIN_STABILIZED = 5, 6, 7
PX4_SUB_AUTO_READY, PX4_SUB_AUTO_TAKEOFF, PX4_SUB_AUTO_LOITER = 1, 2, 3
PX4_SUB_AUTO_MISSION, PX4_SUB_AUTO_RTL, PX4_SUB_AUTO_LAND = 4, 5, 6

_PX4_MAIN_SUB = {
    FlightMode.POSCTL: (PX4_MAIN_POSCTL, 0),
    FlightMode.HOLD: (PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER),
    FlightMode.TAKEOFF: (PX4_MAIN_AUTO, PX4_SUB_AUTO_TAKEOFF),
    FlightMode.LAND: (PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND),
    FlightMode.OFFBOARD: (PX4_MAIN_OFFBOARD, 0),
}
_PX4_BY_MAIN_SUB = {v: k for k, v in _PX4_MAIN_SUB.items()}

# Every PX4 mode a client may ask for, so an unimplemented one is refused by name.
PX4_MODE_NAMES = {
    (1, 0): "MANUAL",
    (2, 0): "ALTCTL",
    (3, 0): "POSCTL",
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


def px4_custom_mode(mode: FlightMode) -> int:
    main, sub = _PX4_MAIN_SUB[mode]
    return (main << 16) | (sub << 24)


def px4_main_sub(mode: FlightMode) -> tuple[int, int]:
    return _PX4_MAIN_SUB[mode]


def px4_mode_from_main_sub(main: int, sub: int) -> FlightMode | None:
    """The implemented mode for (main, sub), or None. POSCTL/OFFBOARD ignore the sub mode."""
    if main in (PX4_MAIN_POSCTL, PX4_MAIN_OFFBOARD):
        sub = 0
    return _PX4_BY_MAIN_SUB.get((main, sub))


def px4_mode_from_custom_mode(custom_mode: int) -> FlightMode | None:
    return px4_mode_from_main_sub((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)


def px4_mode_name(main: int, sub: int) -> str:
    if main in (
        PX4_MAIN_POSCTL,
        PX4_MAIN_OFFBOARD,
        PX4_MAIN_MANUAL,
        PX4_MAIN_ALTCTL,
        PX4_MAIN_ACRO,
        PX4_MAIN_STABILIZED,
    ):
        sub = 0
    return PX4_MODE_NAMES.get((main, sub), f"UNKNOWN({main}/{sub})")
