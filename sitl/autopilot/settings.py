"""What the autopilot does, in SI units, read from the dialect's parameters.

The commander never reads a parameter by name: it reads `AutopilotSettings`, which
`settings_from_params` rebuilds whenever the table changes. So one commander serves PX4 and
ArduPilot, and a dialect is a table of names plus this translation.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from sitl.autopilot.descent import DescentSettings
from sitl.autopilot.params import ParamTable
from sitl.autopilot.sticks import StickSettings
from vehicles.control.setpoint import FlightLimits


class Action(enum.Enum):
    """What a failsafe makes the vehicle do."""

    NONE = "none"  # not even a message
    WARN = "warn"  # a STATUSTEXT, nothing else
    HOLD = "hold"
    POSCTL = "position"  # position hold (no sticks in a simulation)
    RTL = "return"
    LAND = "land"
    BRAKE_LAND = "brake, then land"
    GLIDE = "glide"  # planes: FBWA, wings level
    TERMINATE = "terminate"  # motors off in flight
    DISARM = "disarm"


@dataclass(frozen=True, slots=True)
class BatterySettings:
    capacity_mah: float
    cells: int
    low_remaining: float  # fraction, 0 = off
    critical_remaining: float
    emergency_remaining: float
    low_voltage_v: float  # 0 = off
    critical_voltage_v: float
    low_mah: float  # mAh remaining, 0 = off
    critical_mah: float
    low_timer_s: float  # the condition must hold this long
    low_action: Action
    critical_action: Action
    emergency_action: Action


@dataclass(frozen=True, slots=True)
class FenceSettings:
    enabled: bool
    action: Action
    max_alt_m: float  # 0 = off
    max_radius_m: float  # 0 = off
    use_zones: bool  # the uploaded polygons/circles


@dataclass(frozen=True, slots=True)
class PlaneSettings:
    airspeed_min_mps: float
    airspeed_cruise_mps: float
    airspeed_max_mps: float
    bank_max_rad: float
    climb_max_mps: float
    sink_max_mps: float
    loiter_radius_m: float  # negative: counter-clockwise


@dataclass(frozen=True, slots=True)
class AutopilotSettings:
    limits: FlightLimits | None  # multicopter controller limits
    plane: PlaneSettings | None
    takeoff_alt_m: float  # above home, when the command gives none
    takeoff_alt_from_param_only: bool  # PX4: NAV_TAKEOFF from MAVSDK carries no altitude
    takeoff_speed_mps: float
    land_speed_mps: float
    cruise_speed_mps: float  # MISSION, RTL, reposition
    acceptance_radius_m: float
    disarm_after_landing_s: float  # <0 never
    disarm_preflight_s: float  # <0 never
    offboard_loss_s: float  # PX4: no setpoints at all for this long -> offboard_loss_action
    offboard_loss_action: Action
    guided_timeout_s: float  # ArduPilot: no velocity/acceleration target for this long -> stop
    gcs_loss_s: float
    gcs_loss_action: Action  # NONE: off
    gcs_sysid: int | None  # only this GCS's heartbeats count; None: any GCS-type heartbeat
    rtl_alt_m: float  # < 0: current altitude
    rtl_land_delay_s: float  # < 0: loiter over home forever
    battery: BatterySettings
    fence: FenceSettings
    sysid: int | None  # ArduPilot SYSID_THISMAV
    arming_checks: bool = True  # ArduPilot ARMING_CHECK 0 skips the pre-arm checks
    descent: DescentSettings = DescentSettings()  # a multicopter's RTL heights and land speeds
    guided_options: int = 0  # ArduCopter GUID_OPTIONS bitmask (sitl/autopilot/quad_attitude.py)
    orbit_radius_max_m: float = 0.0  # PX4 MC_ORBIT_RAD_MAX (0: no DO_ORBIT)
    sticks: StickSettings = StickSettings()  # MANUAL_CONTROL / RC overrides (sitl/autopilot/sticks.py)
    manual_loss_action: Action = Action.NONE  # PX4 NAV_RCL_ACT


_PX4_OBL = {0: Action.POSCTL, 1: Action.POSCTL, 2: Action.POSCTL, 3: Action.RTL, 4: Action.LAND,
            5: Action.HOLD, 6: Action.TERMINATE, 7: Action.DISARM}  # fmt: skip
_PX4_DLL = {0: Action.NONE, 1: Action.HOLD, 2: Action.RTL, 3: Action.LAND, 4: Action.RTL,
            5: Action.TERMINATE, 6: Action.DISARM}  # fmt: skip
_PX4_RCL = {0: Action.NONE, 1: Action.HOLD, 2: Action.RTL, 3: Action.LAND, 4: Action.RTL,
            5: Action.TERMINATE, 6: Action.DISARM}  # fmt: skip
_PX4_GF = {0: Action.NONE, 1: Action.WARN, 2: Action.HOLD, 3: Action.RTL, 4: Action.TERMINATE, 5: Action.LAND}
# SmartRTL is not implemented: it falls back to RTL, as ArduCopter does when it has no path.
_COPTER_GCS = {0: Action.NONE, 1: Action.RTL, 2: Action.RTL, 3: Action.RTL, 4: Action.RTL, 5: Action.LAND,
               6: Action.RTL, 7: Action.BRAKE_LAND}  # fmt: skip
_COPTER_BATT = {
    0: Action.WARN,
    1: Action.LAND,
    2: Action.RTL,
    3: Action.RTL,
    4: Action.RTL,
    5: Action.TERMINATE,
}
_COPTER_FENCE = {0: Action.WARN, 1: Action.RTL, 2: Action.LAND, 3: Action.RTL, 4: Action.BRAKE_LAND,
                 5: Action.RTL}  # fmt: skip
_PLANE_LONG = {0: Action.RTL, 1: Action.RTL, 2: Action.GLIDE, 3: Action.RTL}
_PLANE_BATT = {
    0: Action.WARN,
    1: Action.RTL,
    2: Action.LAND,
    3: Action.TERMINATE,
    4: Action.RTL,
    5: Action.HOLD,
}
_PLANE_FENCE = {0: Action.WARN, 1: Action.RTL, 2: Action.RTL, 3: Action.RTL, 4: Action.RTL, 5: Action.RTL,
                6: Action.RTL}  # fmt: skip


def settings_from_params(p: ParamTable, dialect: str, vehicle: str) -> AutopilotSettings:
    if dialect == "px4":
        return _px4(p, vehicle)
    return _ardupilot(p, vehicle)


def _px4(p: ParamTable, vehicle: str) -> AutopilotSettings:
    quad = vehicle == "quad"
    low_act = int(p["COM_LOW_BAT_ACT"])
    battery = BatterySettings(
        capacity_mah=p["BAT1_CAPACITY"],
        cells=int(p["BAT1_N_CELLS"]),
        low_remaining=p["BAT_LOW_THR"],
        critical_remaining=p["BAT_CRIT_THR"],
        emergency_remaining=p["BAT_EMERGEN_THR"],
        low_voltage_v=0.0,
        critical_voltage_v=0.0,
        low_mah=0.0,
        critical_mah=0.0,
        low_timer_s=0.0,
        low_action=Action.WARN,
        critical_action={0: Action.WARN, 1: Action.RTL, 2: Action.LAND, 3: Action.RTL}[low_act],
        emergency_action={0: Action.WARN, 1: Action.RTL, 2: Action.LAND, 3: Action.LAND}[low_act],
    )
    fence = FenceSettings(
        enabled=True,
        action=_PX4_GF[int(p["GF_ACTION"])],
        max_alt_m=p["GF_MAX_VER_DIST"],
        max_radius_m=p["GF_MAX_HOR_DIST"],
        use_zones=True,
    )
    if quad:
        limits = FlightLimits(
            max_speed_xy_mps=p["MPC_XY_VEL_MAX"],
            max_climb_mps=p["MPC_Z_VEL_MAX_UP"],
            max_descent_mps=p["MPC_Z_VEL_MAX_DN"],
            max_tilt_rad=math.radians(p["MPC_TILTMAX_AIR"]),
            max_roll_pitch_rate_radps=math.radians(min(p["MC_ROLLRATE_MAX"], p["MC_PITCHRATE_MAX"])),
            max_yaw_rate_radps=math.radians(p["MC_YAWRATE_MAX"]),
        )
        plane = None
        takeoff_speed, land_speed, cruise = p["MPC_TKO_SPEED"], p["MPC_LAND_SPEED"], p["MPC_XY_CRUISE"]
        descent = DescentSettings(
            dialect="px4",
            rtl_min_dist_m=p["RTL_MIN_DIST"],
            rtl_cone_deg=p["RTL_CONE_ANG"],
            rtl_descend_alt_m=p["RTL_DESCEND_ALT"],
            land_slow_alt_m=min(p["MPC_LAND_ALT1"], p["MPC_LAND_ALT2"]),
            land_fast_alt_m=max(p["MPC_LAND_ALT1"], p["MPC_LAND_ALT2"]),  # PX4 keeps ALT1 >= ALT2
            land_fast_speed_mps=p["MPC_Z_VEL_MAX_DN"],
        )
    else:
        limits = None
        plane = PlaneSettings(
            airspeed_min_mps=p["FW_AIRSPD_MIN"],
            airspeed_cruise_mps=p["FW_AIRSPD_TRIM"],
            airspeed_max_mps=p["FW_AIRSPD_MAX"],
            bank_max_rad=math.radians(p["FW_R_LIM"]),
            climb_max_mps=p["FW_T_CLMB_MAX"],
            sink_max_mps=p["FW_T_SINK_MAX"],
            loiter_radius_m=p["NAV_LOITER_RAD"],
        )
        takeoff_speed, land_speed, cruise = p["FW_T_CLMB_MAX"], p["FW_T_SINK_MAX"], p["FW_AIRSPD_TRIM"]
        descent = DescentSettings()
    return AutopilotSettings(
        limits=limits,
        plane=plane,
        takeoff_alt_m=p["MIS_TAKEOFF_ALT"],
        takeoff_alt_from_param_only=True,
        takeoff_speed_mps=takeoff_speed,
        land_speed_mps=land_speed,
        cruise_speed_mps=cruise,
        acceptance_radius_m=p["NAV_ACC_RAD"],
        disarm_after_landing_s=p["COM_DISARM_LAND"],
        disarm_preflight_s=p["COM_DISARM_PRFLT"],
        offboard_loss_s=p["COM_OF_LOSS_T"],
        offboard_loss_action=_PX4_OBL[int(p["COM_OBL_RC_ACT"])],
        guided_timeout_s=math.inf,
        gcs_loss_s=p["COM_DL_LOSS_T"],
        gcs_loss_action=_PX4_DLL[int(p["NAV_DLL_ACT"])],
        gcs_sysid=None,
        rtl_alt_m=p["RTL_RETURN_ALT"],
        rtl_land_delay_s=p["RTL_LAND_DELAY"],
        battery=battery,
        fence=fence,
        sysid=None,
        descent=descent,
        orbit_radius_max_m=p["MC_ORBIT_RAD_MAX"] if quad else 0.0,
        sticks=StickSettings(
            manual_speed_mps=p["MPC_VEL_MANUAL"],
            climb_mps=p["MPC_Z_VEL_MAX_UP"],
            descent_mps=p["MPC_Z_VEL_MAX_DN"],
            yaw_rate_radps=math.radians(p["MPC_MAN_Y_MAX"]),
            tilt_max_rad=math.radians(p["MPC_MAN_TILT_MAX"]),
            deadzone=p["MPC_HOLD_DZ"],
            loss_s=p["COM_RC_LOSS_T"],
        )
        if quad
        else StickSettings(),
        manual_loss_action=_PX4_RCL[int(p["NAV_RCL_ACT"])] if quad else Action.NONE,
    )


def _ardupilot(p: ParamTable, vehicle: str) -> AutopilotSettings:
    quad = vehicle == "quad"
    cells = max(1, round(p["SIM_BATT_VOLTAGE"] / 4.2))  # ArduPilot SITL: the pack's full voltage
    if quad:
        batt_map, fence_map = _COPTER_BATT, _COPTER_FENCE
    else:
        batt_map, fence_map = _PLANE_BATT, _PLANE_FENCE
    battery = BatterySettings(
        capacity_mah=p["BATT_CAPACITY"],
        cells=cells,
        low_remaining=0.0,
        critical_remaining=0.0,
        emergency_remaining=0.0,
        low_voltage_v=p["BATT_LOW_VOLT"],
        critical_voltage_v=p["BATT_CRT_VOLT"],
        low_mah=p["BATT_LOW_MAH"],
        critical_mah=p["BATT_CRT_MAH"],
        low_timer_s=p["BATT_LOW_TIMER"],
        low_action=batt_map.get(int(p["BATT_FS_LOW_ACT"]), Action.WARN),
        critical_action=batt_map.get(int(p["BATT_FS_CRT_ACT"]), Action.WARN),
        emergency_action=Action.NONE,
    )
    fence_type = int(p["FENCE_TYPE"])
    fence = FenceSettings(
        enabled=p["FENCE_ENABLE"] == 1,
        action=fence_map.get(int(p["FENCE_ACTION"]), Action.RTL),
        max_alt_m=p["FENCE_ALT_MAX"] if fence_type & 1 else 0.0,
        max_radius_m=p["FENCE_RADIUS"] if fence_type & 2 else 0.0,
        use_zones=bool(fence_type & 4),
    )
    if quad:
        limits = FlightLimits(
            max_speed_xy_mps=p["WPNAV_SPEED"] / 100.0,
            max_climb_mps=p["WPNAV_SPEED_UP"] / 100.0,
            max_descent_mps=p["WPNAV_SPEED_DN"] / 100.0,
            max_tilt_rad=math.radians(p["ANGLE_MAX"] / 100.0),
            max_roll_pitch_rate_radps=math.radians(min(p["ATC_RATE_R_MAX"], p["ATC_RATE_P_MAX"])),
            max_yaw_rate_radps=math.radians(p["ATC_RATE_Y_MAX"]),
        )
        gcs_action = _COPTER_GCS[int(p["FS_GCS_ENABLE"])]
        delay = p["DISARM_DELAY"] if p["DISARM_DELAY"] > 0 else -1.0
        return AutopilotSettings(
            limits=limits,
            plane=None,
            takeoff_alt_m=math.nan,  # ArduCopter needs the altitude in NAV_TAKEOFF
            takeoff_alt_from_param_only=False,
            takeoff_speed_mps=p["WPNAV_SPEED_UP"] / 100.0,
            land_speed_mps=p["LAND_SPEED"] / 100.0,
            cruise_speed_mps=p["WPNAV_SPEED"] / 100.0,
            acceptance_radius_m=p["WPNAV_RADIUS"] / 100.0,
            disarm_after_landing_s=delay,
            disarm_preflight_s=delay,
            offboard_loss_s=math.inf,  # GUIDED holds the last position target forever
            offboard_loss_action=Action.HOLD,
            guided_timeout_s=p["GUID_TIMEOUT"],
            gcs_loss_s=p["FS_GCS_TIMEOUT"],
            gcs_loss_action=gcs_action,
            gcs_sysid=int(p["SYSID_MYGCS"]),
            rtl_alt_m=p["RTL_ALT"] / 100.0,
            rtl_land_delay_s=p["RTL_LOIT_TIME"] / 1000.0,
            battery=battery,
            fence=fence,
            sysid=int(p["SYSID_THISMAV"]),
            arming_checks=p["ARMING_CHECK"] != 0,
            descent=DescentSettings(
                dialect="ardupilot",
                rtl_cone_slope=p["RTL_CONE_SLOPE"],
                rtl_descend_alt_m=p["RTL_ALT_FINAL"] / 100.0,
                land_slow_alt_m=p["LAND_ALT_LOW"] / 100.0,
                land_fast_alt_m=p["LAND_ALT_LOW"] / 100.0,
                land_fast_speed_mps=(p["LAND_SPEED_HIGH"] or p["WPNAV_SPEED_DN"]) / 100.0,
            ),
            guided_options=int(p["GUID_OPTIONS"]),
            sticks=StickSettings(
                manual_speed_mps=p["LOIT_SPEED"] / 100.0,
                climb_mps=p["PILOT_SPEED_UP"] / 100.0,
                descent_mps=(p["PILOT_SPEED_DN"] or p["PILOT_SPEED_UP"]) / 100.0,
                yaw_rate_radps=math.radians(p["PILOT_Y_RATE"]),
                tilt_max_rad=math.radians(p["ANGLE_MAX"] / 100.0),
                deadzone=p["THR_DZ"] / 500.0,
                loss_s=p["RC_OVERRIDE_TIME"] if p["RC_OVERRIDE_TIME"] >= 0 else math.inf,
                loss_failsafe=False,
            ),
        )
    plane = PlaneSettings(
        airspeed_min_mps=p["AIRSPEED_MIN"],
        airspeed_cruise_mps=p["AIRSPEED_CRUISE"],
        airspeed_max_mps=p["AIRSPEED_MAX"],
        bank_max_rad=math.radians(p["ROLL_LIMIT_DEG"]),
        climb_max_mps=p["TECS_CLMB_MAX"],
        sink_max_mps=p["TECS_SINK_MAX"],
        loiter_radius_m=p["WP_LOITER_RAD"],
    )
    gcs_on = int(p["FS_GCS_ENABL"]) != 0
    return AutopilotSettings(
        limits=None,
        plane=plane,
        takeoff_alt_m=p["TKOFF_ALT"],
        takeoff_alt_from_param_only=False,
        takeoff_speed_mps=p["TECS_CLMB_MAX"],
        land_speed_mps=p["TECS_SINK_MAX"],
        cruise_speed_mps=p["AIRSPEED_CRUISE"],
        acceptance_radius_m=p["WP_RADIUS"],
        disarm_after_landing_s=-1.0,  # ArduPlane does not auto-disarm after landing by default
        disarm_preflight_s=-1.0,
        offboard_loss_s=math.inf,
        offboard_loss_action=Action.HOLD,
        guided_timeout_s=p["GUID_TIMEOUT"],
        gcs_loss_s=p["FS_LONG_TIMEOUT"],
        gcs_loss_action=_PLANE_LONG[int(p["FS_LONG_ACTN"])] if gcs_on else Action.NONE,
        gcs_sysid=int(p["SYSID_MYGCS"]),
        rtl_alt_m=p["ALT_HOLD_RTL"] / 100.0 if p["ALT_HOLD_RTL"] >= 0 else -1.0,
        rtl_land_delay_s=-1.0,  # ArduPlane RTL loiters over home
        battery=battery,
        fence=fence,
        sysid=int(p["SYSID_THISMAV"]),
        arming_checks=p["ARMING_CHECK"] != 0,
    )
