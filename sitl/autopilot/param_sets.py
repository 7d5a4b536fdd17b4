# ruff: noqa: E501  (a table: one parameter per line reads better than wrapped descriptions)
"""The parameters each dialect lists, with its names, units, defaults and ranges.

Each parameter here changes the behaviour it names: `sitl.autopilot.settings` turns every one
into a field of `AutopilotSettings` in SI units, and tests/test_params.py checks that changing
any of them changes the settings. Defaults are the autopilots' own (PX4 v1.14 parameter
reference; ArduCopter/ArduPlane 4.5), except where a comment says why not. Tables are built per
(dialect, vehicle) from shared groups.
"""

from __future__ import annotations

import dataclasses
import math

from sitl.autopilot.params import MAV_PARAM_TYPE_INT8, MAV_PARAM_TYPE_INT16, ParamDef, integer, real

I8, I16 = MAV_PARAM_TYPE_INT8, MAV_PARAM_TYPE_INT16

# ---------------------------------------------------------------------------------------- PX4
_PX4_COMMON = (
    real("COM_DISARM_LAND", 2.0, -1.0, 20.0, "s on the ground after landing before auto-disarm (<0: never)"),
    real("COM_DISARM_PRFLT", 10.0, -1.0, 20.0, "s armed on the ground without takeoff before auto-disarm"),
    real("COM_OF_LOSS_T", 1.0, 0.0, 60.0, "s without offboard setpoints before the offboard-loss action"),
    integer(
        "COM_OBL_RC_ACT", 0, 0, 7,
        "offboard-loss action: 0 Position, 1 Altitude, 2 Manual, 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm",
    ),
    integer("COM_DL_LOSS_T", 10, 5, 300, "s without GCS heartbeats before the datalink-loss action"),
    integer("NAV_DLL_ACT", 0, 0, 6, "datalink-loss action: 0 off, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm"),
    real("MIS_TAKEOFF_ALT", 2.5, 0.0, 1000.0, "m takeoff height above home when NAV_TAKEOFF gives no altitude"),
    real("RTL_RETURN_ALT", 60.0, 0.0, 1000.0, "m above home at which RTL returns (climbs first if lower)"),
    real("RTL_LAND_DELAY", 0.0, -1.0, 300.0, "s RTL loiters over home before landing (-1: loiter, never land)"),
    integer("BAT1_CAPACITY", 2100, 50, 100000, "mAh battery capacity"),
    integer("BAT1_N_CELLS", 3, 1, 14, "series cells of the battery"),
    real("BAT_LOW_THR", 0.15, 0.12, 0.5, "remaining fraction at which the battery is low (warning)"),
    real("BAT_CRIT_THR", 0.07, 0.05, 0.5, "remaining fraction at which the battery is critical"),
    real("BAT_EMERGEN_THR", 0.05, 0.03, 0.5, "remaining fraction of a battery emergency"),
    integer(
        "COM_LOW_BAT_ACT", 0, 0, 3,
        "battery action: 0 warn, 1 Return at critical, 2 Land at critical, 3 Return at critical + Land at emergency",
    ),
    integer("GF_ACTION", 2, 0, 5, "geofence breach action: 0 none, 1 warn, 2 Hold, 3 Return, 4 Terminate, 5 Land"),
    real("GF_MAX_HOR_DIST", 0.0, 0.0, 10000.0, "m max horizontal distance from home (0: no limit)"),
    real("GF_MAX_VER_DIST", 0.0, 0.0, 10000.0, "m max height above home (0: no limit)"),
)  # fmt: skip

PX4_COPTER_PARAMS: tuple[ParamDef, ...] = _PX4_COMMON + (
    # PX4's default of 10 m suits planes; a multicopter turning 10 m early would cut every corner.
    real(
        "NAV_ACC_RAD",
        2.0,
        0.05,
        200.0,
        "m default waypoint acceptance radius (items with param2 > 0 override)",
    ),
    real("MC_PITCHRATE_MAX", 220.0, 0.0, 1800.0, "deg/s max pitch rate"),
    real("MC_ROLLRATE_MAX", 220.0, 0.0, 1800.0, "deg/s max roll rate"),
    real("MC_YAWRATE_MAX", 200.0, 0.0, 1800.0, "deg/s max yaw rate"),
    real("MPC_LAND_SPEED", 0.7, 0.3, 3.0, "m/s descent speed in LAND below MPC_LAND_ALT2"),
    real(
        "COM_RC_LOSS_T",
        0.5,
        0.0,
        35.0,
        "s without MANUAL_CONTROL (once it came) before the manual-control-loss action",
    ),
    integer(
        "NAV_RCL_ACT",
        2,
        0,
        6,
        "manual-control-loss action in stick modes: 0 off, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm",
    ),
    real("MPC_VEL_MANUAL", 10.0, 3.0, 20.0, "m/s horizontal speed at full stick in POSCTL"),
    real("MPC_MAN_TILT_MAX", 35.0, 0.0, 90.0, "deg tilt at full stick in ALTCTL and MANUAL"),
    real("MPC_MAN_Y_MAX", 150.0, 0.0, 400.0, "deg/s yaw rate at full yaw stick"),
    real("MPC_HOLD_DZ", 0.1, 0.0, 1.0, "stick deadzone (fraction of travel) inside which the vehicle holds"),
    real("MC_ORBIT_RAD_MAX", 1000.0, 1.0, 10000.0, "m largest radius DO_ORBIT accepts"),
    real("MPC_LAND_ALT1", 10.0, 0.0, 122.0, "m above home below which LAND slows from MPC_Z_VEL_MAX_DN"),
    real("MPC_LAND_ALT2", 5.0, 0.0, 122.0, "m above home below which LAND descends at MPC_LAND_SPEED"),
    real(
        "RTL_MIN_DIST",
        10.0,
        0.5,
        100.0,
        "m from the return point inside which RTL climbs only to the RTL_CONE_ANG cone",
    ),
    integer(
        "RTL_CONE_ANG", 45, 0, 90, "deg half-angle of the RTL return cone (0: no cone, always RTL_RETURN_ALT)"
    ),
    real(
        "RTL_DESCEND_ALT",
        30.0,
        2.0,
        500.0,
        "m above the return point RTL descends to before RTL_LAND_DELAY and landing",
    ),
    real("MPC_TILTMAX_AIR", 45.0, 1.0, 89.0, "deg max tilt in flight"),
    real("MPC_TKO_SPEED", 1.5, 0.2, 5.0, "m/s climb speed in TAKEOFF"),
    real("MPC_XY_CRUISE", 5.0, 0.5, 20.0, "m/s horizontal speed in MISSION, RTL and reposition"),
    real("MPC_XY_VEL_MAX", 12.0, 0.0, 20.0, "m/s max horizontal speed in every mode"),
    real("MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4.0, "m/s max descent speed"),
    real("MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8.0, "m/s max climb speed"),
)

_PX4_PLANE_ONLY = (
    real(
        "NAV_ACC_RAD",
        10.0,
        0.05,
        200.0,
        "m default waypoint acceptance radius (items with param2 > 0 override)",
    ),
    # Ranges up to 100 m/s, not PX4's 40: the 6-DOF plane (--plane-model 6dof) cruises at 39 and tops out at 47.
    real("FW_AIRSPD_MIN", 10.0, 0.5, 100.0, "m/s minimum airspeed the controller commands"),
    real("FW_AIRSPD_TRIM", 15.0, 0.5, 100.0, "m/s cruise airspeed"),
    real("FW_AIRSPD_MAX", 20.0, 0.5, 100.0, "m/s maximum airspeed the controller commands"),
    real("FW_R_LIM", 50.0, 35.0, 65.0, "deg maximum bank angle"),
    real("FW_T_CLMB_MAX", 5.0, 1.0, 15.0, "m/s maximum climb rate"),
    real("FW_T_SINK_MAX", 5.0, 2.0, 15.0, "m/s maximum sink rate"),
    real("NAV_LOITER_RAD", 50.0, 25.0, 1000.0, "m loiter radius in HOLD, RTL and loiter items"),
)

# A plane's takeoff height is its airframe's: PX4's rc_cessna SITL airframe (4003_gz_rc_cessna)
# sets MIS_TAKEOFF_ALT 30 m; the 2.5 m of the parameter's own default is a multicopter's.
PX4_PLANE_TAKEOFF_ALT_M = 30.0
_PX4_PLANE_PARAMS = (
    tuple(
        dataclasses.replace(d, default=PX4_PLANE_TAKEOFF_ALT_M) if d.name == "MIS_TAKEOFF_ALT" else d
        for d in _PX4_COMMON
    )
    + _PX4_PLANE_ONLY
)

# ------------------------------------------------------------------------------- ArduPilot
_ARDU_COMMON = (
    integer("ARMING_CHECK", 1, 0, 0x7FFFFFFF, "pre-arm checks bitmask (0: none; any other value: all of them)"),
    integer("SYSID_THISMAV", 1, 1, 255, "MAVLink system id of this vehicle (takes effect at once)", I16),
    integer("SYSID_MYGCS", 255, 1, 255, "system id of the GCS whose heartbeats count for the GCS failsafe", I16),
    integer("BATT_CAPACITY", 2100, 0, 1000000, "mAh battery capacity"),
    real("BATT_LOW_VOLT", 10.5, 0.0, 100.0, "V (under load) below which the battery is low (0: off)"),
    real("BATT_CRT_VOLT", 9.9, 0.0, 100.0, "V (under load) below which the battery is critical (0: off)"),
    integer("BATT_LOW_MAH", 0, 0, 1000000, "mAh remaining below which the battery is low (0: off)"),
    integer("BATT_CRT_MAH", 0, 0, 1000000, "mAh remaining below which the battery is critical (0: off)"),
    integer("BATT_LOW_TIMER", 10, 0, 120, "s the voltage must stay low before the low-battery failsafe", I8),
    integer("FENCE_ENABLE", 0, 0, 1, "geofence on (1) or off (0)", I8),
    integer("FENCE_TYPE", 7, 0, 15, "fence kinds bitmask: 1 max altitude, 2 circle around home, 4 polygons/circles", I8),
    real("FENCE_ALT_MAX", 100.0, 10.0, 1000.0, "m max altitude above home"),
    real("FENCE_RADIUS", 300.0, 30.0, 10000.0, "m max distance from home (circle fence)"),
    real("GUID_TIMEOUT", 3.0, 0.1, 5.0, "s in GUIDED without velocity/acceleration targets before the vehicle stops"),
    # ArduPilot SITL's own: the simulated pack's full voltage (its cell count is this / 4.2 V).
    real("SIM_BATT_VOLTAGE", 12.6, 4.2, 58.8, "V full voltage of the simulated battery (4.2 V per cell)"),
)  # fmt: skip

ARDUCOPTER_PARAMS: tuple[ParamDef, ...] = _ARDU_COMMON + (
    integer("GUID_OPTIONS", 0, 0, 1023, "GUIDED options bitmask: 8 = SET_ATTITUDE_TARGET thrust is a thrust, not a climb rate"),
    integer(
        "FS_GCS_ENABLE", 0, 0, 7,
        "GCS failsafe: 0 off, 1 RTL, 3 SmartRTL->RTL, 4 SmartRTL->Land, 5 Land, 6 DO_LAND_START/RTL, 7 Brake->Land", I8,
    ),
    real("FS_GCS_TIMEOUT", 5.0, 2.0, 120.0, "s without SYSID_MYGCS heartbeats before the GCS failsafe"),
    integer("BATT_FS_LOW_ACT", 0, 0, 5, "low battery action: 0 none, 1 Land, 2 RTL, 3 SmartRTL->RTL, 4 SmartRTL->Land, 5 Terminate", I8),
    integer("BATT_FS_CRT_ACT", 0, 0, 5, "critical battery action: same values as BATT_FS_LOW_ACT", I8),
    integer("FENCE_ACTION", 1, 0, 5, "fence breach action: 0 report, 1 RTL or Land, 2 Land, 3 SmartRTL->RTL, 4 Brake->Land, 5 SmartRTL->Land", I8),
    real("WPNAV_SPEED", 1000.0, 20.0, 2000.0, "cm/s horizontal speed in AUTO, RTL and GUIDED (max speed)"),
    real("WPNAV_SPEED_UP", 250.0, 10.0, 1000.0, "cm/s max climb speed (also takeoff)"),
    real("WPNAV_SPEED_DN", 150.0, 10.0, 500.0, "cm/s max descent speed"),
    real("WPNAV_RADIUS", 200.0, 5.0, 1000.0, "cm waypoint acceptance radius"),
    integer("RTL_ALT", 1500, 200, 300000, "cm above home at which RTL returns"),
    integer("RTL_LOIT_TIME", 5000, 0, 60000, "ms RTL loiters over home before landing"),
    integer("LAND_SPEED", 50, 30, 200, "cm/s final descent speed in LAND (below LAND_ALT_LOW)", I16),
    integer("LAND_SPEED_HIGH", 0, 0, 2500, "cm/s descent speed in LAND above LAND_ALT_LOW (0: WPNAV_SPEED_DN)", I16),
    integer("LAND_ALT_LOW", 1000, 100, 10000, "cm above home below which LAND descends at LAND_SPEED", I16),
    real("RC_OVERRIDE_TIME", 3.0, -1.0, 120.0, "s an RC_CHANNELS_OVERRIDE / MANUAL_CONTROL input lasts (-1: for ever)"),
    integer("LOIT_SPEED", 1250, 20, 3500, "cm/s horizontal speed at full stick in LOITER and POSHOLD"),
    integer("PILOT_SPEED_UP", 250, 50, 500, "cm/s climb rate at full throttle in LOITER, POSHOLD, ALT_HOLD", I16),
    integer("PILOT_SPEED_DN", 0, 0, 500, "cm/s descent rate at zero throttle (0: PILOT_SPEED_UP)", I16),
    real("PILOT_Y_RATE", 202.5, 1.0, 500.0, "deg/s yaw rate at full yaw stick"),
    integer("THR_DZ", 100, 0, 300, "throttle deadzone around mid-stick (PWM us; the other sticks: ours 10 %)", I16),
    real("RTL_CONE_SLOPE", 3.0, 0.0, 10.0, "RTL climb cone slope: height <= slope x distance from home (0: no cone)"),
    integer("RTL_ALT_FINAL", 0, 0, 1000, "cm above home RTL descends to and holds (0: land)"),
    integer("ANGLE_MAX", 3000, 1000, 8000, "cdeg max lean angle", I16),
    real("ATC_RATE_R_MAX", 220.0, 1.0, 1080.0, "deg/s max roll rate (ArduPilot's 0 = unlimited is not offered)"),
    real("ATC_RATE_P_MAX", 220.0, 1.0, 1080.0, "deg/s max pitch rate"),
    real("ATC_RATE_Y_MAX", 200.0, 1.0, 1080.0, "deg/s max yaw rate"),
    integer("DISARM_DELAY", 10, 0, 127, "s landed (or armed without takeoff) before auto-disarm (0: never)", I8),
)  # fmt: skip

ARDUPLANE_PARAMS: tuple[ParamDef, ...] = _ARDU_COMMON + (
    integer("FS_GCS_ENABL", 0, 0, 2, "GCS failsafe: 0 off, 1 heartbeat loss, 2 heartbeat or RC loss (both: heartbeat)", I8),
    real("FS_LONG_TIMEOUT", 5.0, 1.0, 300.0, "s without SYSID_MYGCS heartbeats before the long failsafe"),
    integer("FS_LONG_ACTN", 0, 0, 3, "long failsafe action: 0 continue (RTL if in GUIDED/LOITER), 1 RTL, 2 glide (FBWA), 3 parachute=RTL", I8),
    integer("BATT_FS_LOW_ACT", 0, 0, 5, "low battery action: 0 none, 1 RTL, 2 Land (AUTO land), 3 Terminate, 5 loiter", I8),
    integer("BATT_FS_CRT_ACT", 0, 0, 5, "critical battery action: same values as BATT_FS_LOW_ACT", I8),
    integer("FENCE_ACTION", 1, 0, 6, "fence breach action: 0 report, 1 RTL, 6 guided to return point (=RTL here)", I8),
    real("AIRSPEED_CRUISE", 15.0, 5.0, 100.0, "m/s cruise airspeed"),
    real("AIRSPEED_MIN", 10.0, 5.0, 100.0, "m/s minimum airspeed the controller commands"),
    real("AIRSPEED_MAX", 20.0, 5.0, 100.0, "m/s maximum airspeed the controller commands"),
    real("ROLL_LIMIT_DEG", 45.0, 0.0, 90.0, "deg maximum bank angle"),
    real("TECS_CLMB_MAX", 5.0, 0.1, 20.0, "m/s maximum climb rate"),
    real("TECS_SINK_MAX", 5.0, 0.0, 20.0, "m/s maximum sink rate"),
    real("TKOFF_ALT", 50.0, 0.0, 1000.0, "m altitude of TAKEOFF mode"),
    real("WP_RADIUS", 30.0, 1.0, 1000.0, "m waypoint acceptance radius"),
    real("WP_LOITER_RAD", 60.0, -1000.0, 1000.0, "m loiter radius (negative: counter-clockwise)"),
    integer("ALT_HOLD_RTL", 10000, -1, 100000, "cm above home at which RTL returns (-1: current altitude)"),
)  # fmt: skip


def param_definitions(
    dialect: str, vehicle: str, defaults: dict[str, float] | None = None
) -> tuple[ParamDef, ...]:
    """The dialect's table; `defaults` replaces the default of the parameters it names (what an
    airframe brings, e.g. its battery: see `battery_defaults`)."""
    if dialect == "px4":
        table = PX4_COPTER_PARAMS if vehicle == "quad" else _PX4_PLANE_PARAMS
    elif dialect == "ardupilot":
        table = ARDUCOPTER_PARAMS if vehicle == "quad" else ARDUPLANE_PARAMS
    else:
        raise ValueError(f"unknown dialect {dialect!r}")
    if not defaults:
        return table
    unknown = set(defaults) - {d.name for d in table}
    if unknown:
        raise ValueError(f"no parameter {', '.join(sorted(unknown))} in the {dialect} {vehicle} table")
    return tuple(
        dataclasses.replace(d, default=float(defaults[d.name])) if d.name in defaults else d for d in table
    )


# The parameters of a plane's flight envelope, in the order of `plane_envelope_defaults`' values.
_ENVELOPE_PARAMS = {
    "px4": ("FW_AIRSPD_MIN", "FW_AIRSPD_TRIM", "FW_AIRSPD_MAX", "FW_R_LIM", "FW_T_CLMB_MAX", "FW_T_SINK_MAX",
            "NAV_LOITER_RAD"),
    "ardupilot": ("AIRSPEED_MIN", "AIRSPEED_CRUISE", "AIRSPEED_MAX", "ROLL_LIMIT_DEG", "TECS_CLMB_MAX",
                  "TECS_SINK_MAX", "WP_LOITER_RAD"),
}  # fmt: skip


def plane_envelope_defaults(dialect: str, perf, loiter_radius_m: float) -> dict[str, float]:
    """Parameter defaults that put a plane model's own envelope (a FixedWingParams) on board, so
    its legs fly at its cruise airspeed and loiter on a circle it can turn."""
    values = (
        perf.min_airspeed_mps,
        perf.cruise_airspeed_mps,
        perf.max_airspeed_mps,
        math.degrees(perf.max_bank_rad),
        perf.max_climb_mps,
        perf.max_sink_mps,
        loiter_radius_m,
    )
    return dict(zip(_ENVELOPE_PARAMS[dialect], values, strict=True))


def battery_defaults(dialect: str, cells: int, capacity_mah: float) -> dict[str, float]:
    """Parameter defaults for an airframe's pack. ArduPilot's failsafe voltages follow the cell
    count at its own per-cell defaults (10.5 V and 9.9 V on 3S: 3.5 V and 3.3 V per cell)."""
    if dialect == "px4":
        return {"BAT1_N_CELLS": cells, "BAT1_CAPACITY": round(capacity_mah)}
    return {
        "BATT_CAPACITY": round(capacity_mah),
        "SIM_BATT_VOLTAGE": 4.2 * cells,
        "BATT_LOW_VOLT": 3.5 * cells,
        "BATT_CRT_VOLT": 3.3 * cells,
    }
