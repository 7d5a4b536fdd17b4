"""Mission items as the vehicle stores them, and their validation for PX4 and ArduPilot.

One `MissionItem` is one MISSION_ITEM_INT, whatever it came in as: x/y hold latitude/longitude
in degE7 for global frames, metres * 1e4 for local frames and param5/param6 as plain integers
otherwise (MAVLink's MISSION_ITEM_INT encoding); z is a float (altitude in m for global frames).
A legacy MISSION_ITEM (float x/y in degrees) is converted on arrival and back on download.

`validate(items, mission_type, dialect)` checks a complete upload the way the autopilots do
before they accept it, and `validate_item` the checks that need only the one item (the vehicle
runs those as each item arrives, so a bad item ends the upload at once as on PX4 and ArduPilot).
Every refusal is `(MAV_MISSION_RESULT, reason)` with a reason naming the item and the field.

Dialect differences (verified in the autopilots' sources):
- ArduPilot keeps home at mission seq 0 (AP_Mission::read_cmd_from_storage returns home for
  index 0; MissionItemProtocol_Waypoints::get_item always lets seq 0 be read). An upload's
  item 0 is stored but never flown and reads back as home: NAV_WAYPOINT, frame GLOBAL (AMSL),
  params 0. Missions start at seq 1. PX4 has no such item: seq 0 is the first real item.
- NaN parameters: ArduPilot refuses a NaN param1..param4 except param4 (yaw) of NAV_WAYPOINT,
  NAV_LAND and NAV_TAKEOFF, and any infinite one (AP_Mission::sanity_check_params). PX4 is
  laxer: NaN means "default" for yaw and for reserved fields; here NaN is refused where the
  command needs a number, and infinities always.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vehicles.frames import GeoPoint

# MAV_MISSION_TYPE
MISSION, FENCE, RALLY, ALL_TYPES = 0, 1, 2, 255
MISSION_TYPES = (MISSION, FENCE, RALLY)

# MAV_MISSION_RESULT
ACCEPTED = 0
ERROR = 1
UNSUPPORTED_FRAME = 2
UNSUPPORTED = 3
NO_SPACE = 4
INVALID = 5
INVALID_PARAM1 = 6
INVALID_PARAM2 = 7
INVALID_PARAM3 = 8
INVALID_PARAM4 = 9
INVALID_PARAM5_X = 10
INVALID_PARAM6_Y = 11
INVALID_PARAM7 = 12
INVALID_SEQUENCE = 13
DENIED = 14
OPERATION_CANCELLED = 15
_INVALID_PARAM = (INVALID_PARAM1, INVALID_PARAM2, INVALID_PARAM3, INVALID_PARAM4)

# MAV_FRAME
FRAME_GLOBAL = 0
FRAME_LOCAL_NED = 1
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_LOCAL_ENU = 4
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_LOCAL_OFFSET_NED = 7
FRAME_BODY_NED = 8
FRAME_BODY_OFFSET_NED = 9
FRAME_GLOBAL_TERRAIN_ALT = 10
FRAME_GLOBAL_TERRAIN_ALT_INT = 11
FRAME_BODY_FRD = 12
FRAME_LOCAL_FRD = 20
FRAME_LOCAL_FLU = 21
GLOBAL_FRAMES = frozenset(
    (
        FRAME_GLOBAL,
        FRAME_GLOBAL_RELATIVE_ALT,
        FRAME_GLOBAL_INT,
        FRAME_GLOBAL_RELATIVE_ALT_INT,
        FRAME_GLOBAL_TERRAIN_ALT,
        FRAME_GLOBAL_TERRAIN_ALT_INT,
    )
)
LOCAL_FRAMES = frozenset(
    (
        FRAME_LOCAL_NED,
        FRAME_LOCAL_ENU,
        FRAME_LOCAL_OFFSET_NED,
        FRAME_BODY_NED,
        FRAME_BODY_OFFSET_NED,
        FRAME_BODY_FRD,
        FRAME_LOCAL_FRD,
        FRAME_LOCAL_FLU,
    )
)
RELATIVE_ALT_FRAMES = frozenset((FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT))
# Frames accepted for items with a position (terrain frames need terrain data we do not have).
POSITION_FRAMES = frozenset(
    (FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT)
)

# MAV_CMD
NAV_WAYPOINT = 16
NAV_LOITER_UNLIM = 17
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
DO_JUMP = 177
DO_CHANGE_SPEED = 178
FENCE_RETURN_POINT = 5000
FENCE_POLYGON_VERTEX_INCLUSION = 5001
FENCE_POLYGON_VERTEX_EXCLUSION = 5002
FENCE_CIRCLE_INCLUSION = 5003
FENCE_CIRCLE_EXCLUSION = 5004
NAV_RALLY_POINT = 5100

COMMAND_NAMES = {
    NAV_WAYPOINT: "NAV_WAYPOINT",
    NAV_LOITER_UNLIM: "NAV_LOITER_UNLIM",
    NAV_LOITER_TIME: "NAV_LOITER_TIME",
    NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH",
    NAV_LAND: "NAV_LAND",
    NAV_TAKEOFF: "NAV_TAKEOFF",
    DO_JUMP: "DO_JUMP",
    DO_CHANGE_SPEED: "DO_CHANGE_SPEED",
    FENCE_RETURN_POINT: "FENCE_RETURN_POINT",
    FENCE_POLYGON_VERTEX_INCLUSION: "FENCE_POLYGON_VERTEX_INCLUSION",
    FENCE_POLYGON_VERTEX_EXCLUSION: "FENCE_POLYGON_VERTEX_EXCLUSION",
    FENCE_CIRCLE_INCLUSION: "FENCE_CIRCLE_INCLUSION",
    FENCE_CIRCLE_EXCLUSION: "FENCE_CIRCLE_EXCLUSION",
    NAV_RALLY_POINT: "NAV_RALLY_POINT",
}

# Supported commands per mission type. DO_JUMP is accepted: param1 = target seq, param2 =
# repeat count (-1 = forever); the mission executor follows it.
MISSION_COMMANDS = frozenset(
    (
        NAV_WAYPOINT,
        NAV_LOITER_UNLIM,
        NAV_LOITER_TIME,
        NAV_RETURN_TO_LAUNCH,
        NAV_LAND,
        NAV_TAKEOFF,
        DO_JUMP,
        DO_CHANGE_SPEED,
    )
)
FENCE_COMMANDS = frozenset(
    (
        FENCE_RETURN_POINT,
        FENCE_POLYGON_VERTEX_INCLUSION,
        FENCE_POLYGON_VERTEX_EXCLUSION,
        FENCE_CIRCLE_INCLUSION,
        FENCE_CIRCLE_EXCLUSION,
    )
)
RALLY_COMMANDS = frozenset((NAV_RALLY_POINT,))
COMMANDS_BY_TYPE = {MISSION: MISSION_COMMANDS, FENCE: FENCE_COMMANDS, RALLY: RALLY_COMMANDS}
# Commands whose x/y/z are a position (the others accept any frame: their x/y/z are unused).
POSITION_COMMANDS = (
    frozenset((NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF))
    | FENCE_COMMANDS
    | RALLY_COMMANDS
)
NAV_COMMANDS = frozenset(
    (NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF)
)
POLYGON_COMMANDS = frozenset((FENCE_POLYGON_VERTEX_INCLUSION, FENCE_POLYGON_VERTEX_EXCLUSION))
CIRCLE_COMMANDS = frozenset((FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION))

# Params (1-based) each command needs as a number: NaN there is refused (PX4 dialect). Elsewhere
# NaN passes, as on PX4, where it means "the default" (yaw, hold time, acceptance radius...).
_NEEDED_PARAMS = {
    NAV_LOITER_TIME: (1,),
    DO_JUMP: (1, 2),
    DO_CHANGE_SPEED: (2,),
    FENCE_POLYGON_VERTEX_INCLUSION: (1,),
    FENCE_POLYGON_VERTEX_EXCLUSION: (1,),
    FENCE_CIRCLE_INCLUSION: (1,),
    FENCE_CIRCLE_EXCLUSION: (1,),
}
# ArduPilot (AP_Mission::sanity_check_params): only these commands may carry a NaN param4.
_ARDUPILOT_NAN_PARAM4 = frozenset((NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF))

DEFAULT_CAPACITY = 500  # items per mission type (PX4's default mission size is 500 too)
DIALECTS = ("px4", "ardupilot")
_LAT_MAX_E7 = 900_000_000
_LON_MAX_E7 = 1_800_000_000
# ArduPilot's largest |altitude| in m (LOCATION_ALT_MAX_M: a Location's 24-bit cm field);
# AP_Mission refuses located items at or beyond it, ArduCopter's DO_REPOSITION beyond it.
LOCATION_ALT_MAX_M = 83000.0


def command_name(command: int) -> str:
    return COMMAND_NAMES.get(command) or _mavlink_command_name(command)


def _mavlink_command_name(command: int) -> str:
    try:
        from mavproto.codec import MAV

        entry = MAV.enums["MAV_CMD"].get(command)
    except Exception:  # pragma: no cover - the dialect tables are always importable here
        entry = None
    if entry is None or not entry.name or entry.name.endswith("ENUM_END"):
        return "unknown"
    return entry.name.removeprefix("MAV_CMD_")


def xy_scale(frame: int) -> float:
    """How MISSION_ITEM_INT scales x/y for `frame`: degE7 (global), 1e4 (local) or 1."""
    if frame in GLOBAL_FRAMES:
        return 1e7
    if frame in LOCAL_FRAMES:
        return 1e4
    return 1.0


def _float_to_int32(v: float, scale: float) -> int:
    if math.isnan(v):
        return 0  # the integer fields cannot carry NaN; 0 is "unset" there
    if math.isinf(v):
        return 2**31 - 1 if v > 0 else -(2**31)  # saturates, so the range checks refuse it
    return max(-(2**31), min(2**31 - 1, round(v * scale)))


@dataclass(frozen=True, slots=True)
class MissionItem:
    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0  # degE7 latitude for global frames (see the module docstring)
    y: int = 0  # degE7 longitude for global frames
    z: float = 0.0  # m
    mission_type: int = MISSION

    # ------------------------------------------------------------------ wire forms
    @classmethod
    def from_item_int(cls, msg) -> MissionItem:
        """From a decoded MISSION_ITEM_INT."""
        return cls(
            seq=int(msg.seq),
            frame=int(msg.frame),
            command=int(msg.command),
            current=int(msg.current),
            autocontinue=int(msg.autocontinue),
            param1=float(msg.param1),
            param2=float(msg.param2),
            param3=float(msg.param3),
            param4=float(msg.param4),
            x=int(msg.x),
            y=int(msg.y),
            z=float(msg.z),
            mission_type=int(getattr(msg, "mission_type", 0)),
        )

    @classmethod
    def from_item(cls, msg) -> MissionItem:
        """From a decoded legacy MISSION_ITEM (float x/y: degrees for global frames)."""
        scale = xy_scale(int(msg.frame))
        return cls(
            seq=int(msg.seq),
            frame=int(msg.frame),
            command=int(msg.command),
            current=int(msg.current),
            autocontinue=int(msg.autocontinue),
            param1=float(msg.param1),
            param2=float(msg.param2),
            param3=float(msg.param3),
            param4=float(msg.param4),
            x=_float_to_int32(float(msg.x), scale),
            y=_float_to_int32(float(msg.y), scale),
            z=float(msg.z),
            mission_type=int(getattr(msg, "mission_type", 0)),
        )

    def to_item_int(self, mav, target_system: int, target_component: int, current: int | None = None):
        """The MISSION_ITEM_INT message (encoded, not packed); `current` overrides the flag."""
        return mav.mission_item_int_encode(
            *self._fields(target_system, target_component, current, self.x, self.y)
        )

    def to_item(self, mav, target_system: int, target_component: int, current: int | None = None):
        """The legacy MISSION_ITEM message (float x/y, degrees for global frames)."""
        scale = xy_scale(self.frame)
        fields = self._fields(target_system, target_component, current, self.x / scale, self.y / scale)
        return mav.mission_item_encode(*fields)

    def _fields(self, target_system, target_component, current, x, y) -> tuple:
        """The fields both item messages share, in their order."""
        return (
            target_system,
            target_component,
            self.seq,
            self.frame,
            self.command,
            self.current if current is None else current,
            self.autocontinue,
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            x,
            y,
            self.z,
            self.mission_type,
        )

    # ------------------------------------------------------------------ helpers
    @property
    def params(self) -> tuple[float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4)

    @property
    def is_global(self) -> bool:
        return self.frame in GLOBAL_FRAMES

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7

    def altitude_amsl_m(self, home_alt_m: float) -> float:
        """z as an AMSL altitude: relative frames count from home."""
        return self.z + home_alt_m if self.frame in RELATIVE_ALT_FRAMES else self.z

    def geo(self, home: GeoPoint) -> GeoPoint:
        """The item's position (global frames only), altitude AMSL."""
        return GeoPoint(self.lat_deg, self.lon_deg, self.altitude_amsl_m(home.alt_m))

    def describe(self) -> str:
        return f"item {self.seq}: {command_name(self.command)}"


def home_item(home: GeoPoint) -> MissionItem:
    """ArduPilot's mission item 0: home as NAV_WAYPOINT, frame GLOBAL (AMSL), params 0."""
    return MissionItem(
        seq=0,
        frame=FRAME_GLOBAL,
        command=NAV_WAYPOINT,
        current=0,
        autocontinue=1,
        x=round(home.lat_deg * 1e7),
        y=round(home.lon_deg * 1e7),
        z=float(home.alt_m),
        mission_type=MISSION,
    )


# ---------------------------------------------------------------------- validation
Problem = tuple[int, str]


def validate_item(item: MissionItem, mission_type: int, dialect: str = "px4") -> Problem | None:
    """The checks one item allows on its own: command, frame, numbers, ranges."""
    where = f"item {item.seq}"
    cmd = item.command
    if item.mission_type != mission_type:
        return ERROR, f"{where}: mission_type {item.mission_type} in a mission_type {mission_type} upload"
    allowed = COMMANDS_BY_TYPE.get(mission_type)
    if allowed is None:
        return UNSUPPORTED, f"{where}: mission_type {mission_type} is not supported"
    if cmd not in allowed:
        kind = {MISSION: "mission", FENCE: "fence", RALLY: "rally point"}[mission_type]
        other = next((t for t, c in COMMANDS_BY_TYPE.items() if cmd in c), None)
        if other is not None:
            return (
                UNSUPPORTED,
                f"{where}: command {cmd} ({command_name(cmd)}) does not belong in a {kind} list",
            )
        return UNSUPPORTED, f"{where}: command {cmd} ({command_name(cmd)}) is not supported"

    # Parameters: infinities never; NaN where the command needs a number.
    for i, v in enumerate(item.params):
        if math.isinf(v):
            return _INVALID_PARAM[i], f"{where}: param{i + 1} is infinite"
        if math.isnan(v):
            if dialect == "ardupilot":
                if not (i == 3 and cmd in _ARDUPILOT_NAN_PARAM4):
                    return _INVALID_PARAM[i], f"{where}: param{i + 1} is NaN ({command_name(cmd)})"
            elif i + 1 in _NEEDED_PARAMS.get(cmd, ()):
                return _INVALID_PARAM[i], f"{where}: param{i + 1} is NaN; {command_name(cmd)} needs a number"

    if cmd in POSITION_COMMANDS:
        if item.frame not in POSITION_FRAMES:
            return UNSUPPORTED_FRAME, (
                f"{where}: frame {item.frame} is not supported for {command_name(cmd)} "
                "(use GLOBAL, GLOBAL_RELATIVE_ALT or their _INT forms)"
            )
        if abs(item.x) > _LAT_MAX_E7:
            return INVALID_PARAM5_X, f"{where}: latitude {item.x * 1e-7:.7f} deg is out of range (x)"
        if abs(item.y) > _LON_MAX_E7:
            return INVALID_PARAM6_Y, f"{where}: longitude {item.y * 1e-7:.7f} deg is out of range (y)"
        uses_altitude = cmd not in POLYGON_COMMANDS | CIRCLE_COMMANDS
        if uses_altitude and not math.isfinite(item.z):
            return INVALID_PARAM7, f"{where}: altitude z is {item.z}; {command_name(cmd)} needs a number"
        if uses_altitude and dialect == "ardupilot" and abs(item.z) >= LOCATION_ALT_MAX_M:
            return INVALID_PARAM7, f"{where}: altitude z {item.z:g} m is beyond +-{LOCATION_ALT_MAX_M:g} m"
    return _check_ranges(item, where, dialect)


def _check_ranges(item: MissionItem, where: str, dialect: str = "px4") -> Problem | None:
    cmd, p1, p2 = item.command, item.param1, item.param2
    name = command_name(cmd)
    if cmd == NAV_WAYPOINT:
        if p1 < 0:
            return INVALID_PARAM1, f"{where}: hold time param1 {p1} s is negative"
        if p2 < 0:
            return INVALID_PARAM2, f"{where}: acceptance radius param2 {p2} m is negative"
    elif cmd == NAV_LOITER_TIME:
        if p1 < 0:
            return INVALID_PARAM1, f"{where}: loiter time param1 {p1} s is negative"
    elif cmd == DO_CHANGE_SPEED:
        if p2 < 0 and p2 not in (-1.0, -2.0):
            return INVALID_PARAM2, f"{where}: speed param2 {p2} m/s is negative (-1 no change, -2 default)"
    elif cmd == DO_JUMP:
        if p1 != int(p1) or p1 < 0:
            return INVALID_PARAM1, f"{where}: jump target param1 {p1} is not a sequence number"
        if p2 != int(p2) or p2 < -1:
            return INVALID_PARAM2, f"{where}: repeat count param2 {p2} is not an integer >= -1"
    elif cmd in POLYGON_COMMANDS:
        if p1 != int(p1) or p1 < 3:
            return INVALID, f"{where}: {name} vertex count param1 {p1} (a polygon needs at least 3 vertices)"
    elif cmd in CIRCLE_COMMANDS and dialect == "ardupilot":
        # PX4 takes a circle of radius <= 0 and ignores it when it builds the fence, saying so
        # (Geofence.from_items skip_invalid_circles); ArduPilot's fence loader refuses it.
        if not p1 > 0:
            return INVALID_PARAM1, f"{where}: {name} radius param1 {p1} m must be positive"
    return None


def validate(
    items: list[MissionItem],
    mission_type: int,
    dialect: str = "px4",
    capacity: int = DEFAULT_CAPACITY,
) -> Problem | None:
    """None if the whole list is acceptable, else (MAV_MISSION_RESULT, reason)."""
    if dialect not in DIALECTS:
        raise ValueError(f"unknown dialect {dialect!r}; expected one of {', '.join(DIALECTS)}")
    if mission_type not in MISSION_TYPES:
        return UNSUPPORTED, f"mission_type {mission_type} is not supported"
    n = len(items)
    if n > capacity:
        return NO_SPACE, f"{n} items exceed the capacity of {capacity}"
    for i, item in enumerate(items):
        if item.seq != i:
            return INVALID_SEQUENCE, f"item {i}: seq is {item.seq}, expected {i}"
    first = 1 if dialect == "ardupilot" and mission_type == MISSION else 0
    for item in items:
        problem = validate_item(item, mission_type, dialect)
        if problem is not None:
            return problem
    if mission_type == MISSION:
        for item in items:
            if item.command == DO_JUMP:
                target = int(item.param1)
                if target >= n or target < first or target == item.seq:
                    return INVALID_PARAM1, (
                        f"item {item.seq}: DO_JUMP target param1 {target} is not another item "
                        f"of the mission ({first}..{n - 1})"
                    )
    elif mission_type == FENCE:
        return _check_fence_structure(items)
    return None


def _check_fence_structure(items: list[MissionItem]) -> Problem | None:
    """Polygons are runs of `param1` consecutive vertices of one command; one return point."""
    i, n, return_points = 0, len(items), 0
    while i < n:
        item = items[i]
        if item.command == FENCE_RETURN_POINT:
            return_points += 1
            if return_points > 1:
                return INVALID, f"item {item.seq}: a fence can have only one FENCE_RETURN_POINT"
            i += 1
            continue
        if item.command not in POLYGON_COMMANDS:
            i += 1
            continue
        count = int(item.param1)
        name = command_name(item.command)
        if i + count > n:
            return INVALID, (
                f"item {item.seq}: {name} polygon of {count} vertices starting here has only {n - i} "
                "items left in the fence"
            )
        for k in range(1, count):
            v = items[i + k]
            if v.command != item.command or v.param1 != item.param1:
                return INVALID, (
                    f"item {v.seq}: vertex {k + 1} of the {count}-vertex {name} polygon starting at item "
                    f"{item.seq} is {command_name(v.command)} with param1 {v.param1}"
                )
            if item.command == FENCE_POLYGON_VERTEX_INCLUSION and v.param2 != item.param2:
                if not (math.isnan(v.param2) and math.isnan(item.param2)):
                    return INVALID, (
                        f"item {v.seq}: inclusion group param2 {v.param2} differs from {item.param2} "
                        f"of the polygon starting at item {item.seq}"
                    )
        i += count
    return None
