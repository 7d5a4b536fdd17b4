"""The autopilot: arming, flight modes, navigation, missions, failsafes, battery, land detection.

Pure logic on simulated time (no sockets, no clocks): the vehicle process calls `tick()` at
the physics rate and the MAVLink layer calls the command methods, which answer with a
MAV_RESULT and queue a STATUSTEXT for every refusal, mode change and failsafe, as PX4 and
ArduPilot do. What the parameters say is read from `self.settings` (sitl/autopilot/settings.py);
where PX4 and ArduPilot behave differently, `self.dialect` decides.

Behaviour (PX4 commander/navigator and ArduCopter/ArduPlane modes, simplified where noted):
- Boots disarmed in HOLD (ArduPilot: LOITER), or a plane booted in the air armed in POSCTL
  (CRUISE), flying on; arming needs a position fix, a landed vehicle, a
  battery above its low level and a position inside the geofence.
- TAKEOFF climbs over the takeoff point, then PX4 holds (HOLD); ArduCopter takes off inside
  GUIDED/LOITER and stays in that mode; ArduPlane's TAKEOFF mode ends in LOITER.
- LAND descends at the land speed; after touchdown the vehicle disarms after the landing delay.
- OFFBOARD (GUIDED) tracks the client's setpoints. PX4 needs a stream before the switch and
  runs the offboard-loss action after COM_OF_LOSS_T without one; ArduPilot holds the last
  position target forever and stops after GUID_TIMEOUT without a velocity target.
- MISSION (AUTO) flies the uploaded items; RTL climbs to the return altitude, flies to the closest
  of home and the rally points, loiters, and lands (planes loiter).
- Failsafes: offboard/guided loss, GCS heartbeat loss, low/critical battery, geofence breach.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from mavproto.modes import FlightMode, ModeCodec
from sitl.autopilot.airframes import Phase
from sitl.autopilot.descent import land_speed_mps, rtl_descend_height_m, rtl_return_height_m
from sitl.autopilot.geofence import FenceError, Geofence, closest_return_point, rally_points_ned
from sitl.autopilot.mission_items import (
    DO_CHANGE_SPEED,
    DO_JUMP,
    NAV_LAND,
    NAV_LOITER_TIME,
    NAV_LOITER_UNLIM,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    MissionItem,
)
from sitl.autopilot.mission_store import MissionStore
from sitl.autopilot.orbit import Orbit
from sitl.autopilot.params import ParamTable
from sitl.autopilot.settings import Action, AutopilotSettings, settings_from_params
from sitl.autopilot.sticks import StickFlight, Sticks, check_sticks, stick_kind, stick_setpoint
from vehicles.battery import Battery, BatteryParams
from vehicles.control.setpoint import Setpoint, hold_position
from vehicles.frames import GeoPoint, euler_from_quat, geodetic_to_ned

# MAV_RESULT
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
# MAV_SEVERITY
SEV_EMERGENCY, SEV_ALERT, SEV_CRITICAL, SEV_ERROR, SEV_WARNING, SEV_NOTICE, SEV_INFO = 0, 1, 2, 3, 4, 5, 6

MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT = 0, 3
MAV_FRAME_GLOBAL_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 5, 6
MAV_FRAME_GLOBAL_TERRAIN_ALT, MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = 10, 11

TAKEOFF_DONE_TOLERANCE_M = 0.2
CLIMB_DONE_TOLERANCE_M = 0.5
PLANE_ALTITUDE_TOLERANCE_M = 2.0  # a plane's altitude hold is looser than a multicopter's
CARROT_ACCEL_MPS2 = 3.0  # how fast a fly-to target speeds up (PX4's MPC_ACC_HOR default)
FAILSAFE_CHECK_PERIOD_S = 0.1  # battery, fence and link checks at 10 Hz, like PX4's commander


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True, slots=True)
class StatusText:
    severity: int
    text: str


@dataclass(slots=True)
class Leg:
    """One navigation primitive; a mode or a mission item is a queue of legs."""

    kind: str  # "takeoff" | "climb" | "goto" | "loiter" | "land" | "speed"
    target_ned_m: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    radius_m: float = 0.0
    seconds: float = 0.0
    item_seq: int = -1  # mission item this leg completes (-1: not the item's last leg)
    started_s: float = math.nan


class Autopilot:
    def __init__(
        self,
        airframe,
        params: ParamTable,
        home: GeoPoint,
        physics_dt_s: float,
        codec: ModeCodec,
        missions: MissionStore | None = None,
        sysid: int = 1,
    ) -> None:
        self.airframe = airframe
        self.sim = airframe.sim
        self.params = params
        self.home = home
        self.dt_s = physics_dt_s
        self.codec = codec
        self.dialect = codec.dialect
        self.vehicle = airframe.vehicle
        self._boot_sysid = sysid  # --sysid; ArduPilot's SYSID_THISMAV replaces it once set
        self.missions = missions or MissionStore(self.dialect)
        self._settings: AutopilotSettings = settings_from_params(params, self.dialect, self.vehicle)
        self._params_version = params.version
        airframe.apply(self._settings)
        self.battery = self._new_battery()
        self.mode = FlightMode.HOLD
        self.armed = False
        self.status_texts: deque[StatusText] = deque(maxlen=64)
        self.mode_changes = 0
        self.active_setpoint: Setpoint | None = None
        self._legs: deque[Leg] = deque()
        self._hold_target: Setpoint | None = None
        self._carrot: list[float] | None = None
        self._carrot_speed = 0.0
        self._takeoff_return_mode = FlightMode.HOLD
        self._offboard_sp: Setpoint | None = None
        self._offboard_sp_time_s = -math.inf
        self._offboard_velocity_time_s = -math.inf
        self._guided_stopped = False
        self._on_ground_since_s = 0.0
        self._took_off_since_arming = False
        self._cruise_override_mps = math.nan
        self.on_item_reached: Callable[[int], None] | None = None  # the MAVLink layer announces it
        self.on_current_changed: Callable[[int], None] | None = None
        self.mission_finished = False
        self._mission_version = -1
        self._mission_seq = -1  # the item being flown (the store's current_seq while in range)
        self._jumps_done: dict[int, int] = {}  # DO_JUMP seq -> jumps made
        self._last_gcs_heartbeat_s = math.nan
        self._gcs_lost = False
        self.battery_level = 0  # 0 ok, 1 low, 2 critical, 3 emergency (BATTERY_STATUS shows it)
        self._battery_low_since_s = math.nan
        self.fence = Geofence.from_items([], home)
        self._fence_version = -1
        self.fence_breached = False  # SYS_STATUS clears the geofence health bit meanwhile
        self._next_check_s = 0.0
        self.orbit: Orbit | None = None  # the circle of ORBIT (sitl/autopilot/orbit.py)
        self.sticks = Sticks()  # MANUAL_CONTROL / RC_CHANNELS_OVERRIDE (sitl/autopilot/sticks.py)
        self.stick_flight = StickFlight()
        self.sticks_lost = False

    # ------------------------------------------------------------------ state
    @property
    def settings(self) -> AutopilotSettings:
        """What the parameters say, rebuilt as soon as one changed."""
        if self.params.version != self._params_version:
            self._apply_params()
        return self._settings

    @property
    def sysid(self) -> int:
        """The MAVLink system id this vehicle speaks and answers to."""
        s = self.settings.sysid
        return self._boot_sysid if s is None else s

    @property
    def t_s(self) -> float:
        return self.sim.t_s

    @property
    def landed(self) -> bool:
        return self.airframe.landed

    @property
    def position_valid(self) -> bool:
        return self.sim.position_valid

    @property
    def reported_mode(self) -> FlightMode:
        """The mode the heartbeat shows: ArduCopter takes off inside the mode it was in."""
        if self.mode is FlightMode.TAKEOFF and self.dialect == "ardupilot" and self.vehicle == "quad":
            return self._takeoff_return_mode
        return self.mode

    @property
    def custom_mode(self) -> int:
        return self.codec.custom_mode(self.reported_mode)

    @property
    def landed_state(self) -> LandedState:
        if self.landed:
            return LandedState.ON_GROUND
        kind = self._legs[0].kind if self._legs else ""
        if kind == "takeoff":
            return LandedState.TAKEOFF
        if kind == "land":
            return LandedState.LANDING
        return LandedState.IN_AIR

    @property
    def cruise_speed_mps(self) -> float:
        if math.isfinite(self._cruise_override_mps):
            return self._cruise_override_mps
        return self.settings.cruise_speed_mps

    def say(self, severity: int, text: str) -> None:
        self.status_texts.append(StatusText(severity, text))

    def mode_name(self, mode: FlightMode | None = None) -> str:
        return self.codec.name(self.codec.custom_mode(mode or self.reported_mode))

    def _yaw(self) -> float:
        return euler_from_quat(self.sim.state.attitude_q)[2]

    def yaw_rad(self) -> float:
        """The vehicle's heading (for the helper modules, sticks.py). A method, not an alias of
        _yaw: a class-level alias breaks the mypyc-compiled class."""
        return self._yaw()

    def _position(self) -> tuple[float, float, float]:
        return self.sim.estimate().position_ned_m

    def _set_mode(self, mode: FlightMode, reason: str = "") -> None:
        if mode is self.mode:
            return
        previous_reported = self.reported_mode
        if self.mode is FlightMode.MISSION:
            self._cruise_override_mps = math.nan  # a mission's DO_CHANGE_SPEED ends with it
        self.mode = mode
        self.mode_changes += 1
        self.stick_flight.reset()
        self._legs.clear()
        self._carrot = None
        if mode in (FlightMode.HOLD, FlightMode.POSCTL, FlightMode.BRAKE, FlightMode.FBWA):
            self._hold_here()
        if mode is FlightMode.OFFBOARD:
            self._guided_stopped = False
            if self.dialect == "ardupilot" and self._offboard_sp is None:
                self._hold_here()
        self.airframe.hold_yaw(self._yaw())
        if self.reported_mode is not previous_reported or mode is FlightMode.TAKEOFF:
            self.say(SEV_INFO, f"Mode {self.mode_name()}{': ' + reason if reason else ''}")

    def _hold_here(self) -> None:
        if self.vehicle == "plane" and self.mode is FlightMode.POSCTL:  # a plane cannot stop: fly on
            self._hold_target = self.airframe.course_hold()
            return
        self._hold_target = hold_position(self._position(), self._yaw())

    def boot_in_flight(self, course_rad: float) -> None:
        """A plane booted in the air (sitl --airborne): armed, in POSCTL (ArduPlane: CRUISE) flying
        on along `course_rad`, holding its altitude, until told otherwise."""
        self.armed = True
        self._took_off_since_arming = True
        self._set_mode(FlightMode.POSCTL, "booted in flight")
        self._hold_target = self.airframe.course_hold(course_rad)

    # ------------------------------------------------------------------ commands
    def arm(self) -> int:
        if self.armed:
            return ACCEPTED
        problem = self.prearm_problem()
        if problem:
            prefix = "PreArm" if self.dialect == "ardupilot" else "Arming denied"
            self.say(SEV_CRITICAL, f"{prefix}: {problem}")
            return FAILED if self.dialect == "ardupilot" else TEMPORARILY_REJECTED
        self.armed = True
        self._took_off_since_arming = False
        self._on_ground_since_s = self.t_s
        self.airframe.reset(self._yaw())
        self._hold_here()
        self.say(SEV_INFO, "Armed")
        return ACCEPTED

    def prearm_problem(self) -> str:
        if not self.landed:
            return "vehicle is not landed"
        if not self.settings.arming_checks:
            return ""  # ArduPilot ARMING_CHECK 0: the pilot takes the risk
        if not self.position_valid:
            return "no position fix yet (GPS)"
        if self.mode in (FlightMode.LAND, FlightMode.RTL):
            return f"switch out of {self.mode_name()} first"
        if self.mode is FlightMode.OFFBOARD and self.dialect == "px4" and not self._offboard_stream_alive():
            return "OFFBOARD without a setpoint stream"
        if self.mode is FlightMode.MISSION and not self._mission_nav_items():
            return "no mission to fly"
        if self.battery_level >= 1 or self.battery.depleted:
            return f"battery low ({self.battery.remaining * 100:.0f} %, {self.battery.voltage_v:.2f} V)"
        if self.settings.fence.enabled:
            breach = self.fence.breach(self._position())
            if breach:
                return f"outside the geofence ({breach})"
        return ""

    def disarm(self, force: bool = False) -> int:
        if not self.armed:
            return ACCEPTED
        if not self.landed and not force:
            self.say(SEV_CRITICAL, "Disarming denied: not landed")
            return TEMPORARILY_REJECTED if self.dialect == "px4" else FAILED
        self._disarm("forced" if force and not self.landed else "by command")
        return ACCEPTED

    def _disarm(self, why: str) -> None:
        self.armed = False
        self.say(SEV_INFO, f"Disarmed ({why})")
        if self.mode not in (FlightMode.HOLD, FlightMode.MISSION) or self._legs:
            self._set_mode(FlightMode.HOLD, "disarmed")

    def takeoff(self, altitude_amsl_m: float) -> int:
        """NAV_TAKEOFF: the altitude is AMSL; NaN means the dialect's default takeoff height."""
        if not self.armed:
            self.say(SEV_CRITICAL, "Takeoff denied: disarmed")
            return TEMPORARILY_REJECTED if self.dialect == "px4" else FAILED
        if not self.position_valid:
            self.say(SEV_CRITICAL, "Takeoff denied: no position fix")
            return TEMPORARILY_REJECTED
        if self.dialect == "ardupilot" and self.vehicle == "quad":
            if self.mode not in (FlightMode.OFFBOARD, FlightMode.HOLD, FlightMode.POSCTL):
                self.say(SEV_ERROR, f"Takeoff denied: not available in {self.mode_name()} (use GUIDED)")
                return FAILED
            if not self.landed:
                self.say(SEV_ERROR, "Takeoff denied: already flying")
                return FAILED
        if math.isnan(altitude_amsl_m) or (
            self.dialect == "ardupilot" and altitude_amsl_m <= self.home.alt_m
        ):
            height_m = self.settings.takeoff_alt_m
            if not math.isfinite(height_m):
                self.say(SEV_ERROR, "Takeoff denied: give the altitude in param7 (m above home)")
                return DENIED if self.dialect == "px4" else FAILED
        elif not math.isfinite(altitude_amsl_m):
            self.say(SEV_ERROR, "Takeoff denied: altitude is not finite")
            return DENIED
        else:
            height_m = altitude_amsl_m - self.home.alt_m
            if height_m < 0.5:
                self.say(
                    SEV_ERROR,
                    f"Takeoff denied: altitude {altitude_amsl_m:.1f} m AMSL is not above home "
                    f"({self.home.alt_m:.1f} m)",
                )
                return DENIED
        self._takeoff_return_mode = (
            self.reported_mode if self.mode is not FlightMode.TAKEOFF else FlightMode.HOLD
        )
        self._set_mode(FlightMode.TAKEOFF, f"climbing to {height_m:.1f} m")
        n, e, _ = self._position()
        self._legs.append(Leg("takeoff", (n, e, -height_m)))
        return ACCEPTED

    def land(self) -> int:
        if not self.armed and self.landed:
            return ACCEPTED
        if self.vehicle == "plane" and self.dialect == "ardupilot":
            self.say(SEV_ERROR, "Land denied: ArduPlane lands in AUTO with a NAV_LAND item")
            return UNSUPPORTED
        self._set_mode(FlightMode.LAND)
        n, e, _ = self._position()
        self._legs.append(Leg("land", (n, e, 0.0)))
        return ACCEPTED

    def return_to_launch(self, reason: str = "") -> int:
        if not self.armed or self.landed:
            self.say(SEV_ERROR, f"{self.mode_name(FlightMode.RTL)} denied: not flying")
            return TEMPORARILY_REJECTED if self.dialect == "px4" else FAILED
        self._set_mode(FlightMode.RTL, reason)
        self._legs.extend(self._rtl_legs())
        return ACCEPTED

    def reposition(
        self, target_ned_m: tuple[float, float, float], speed_mps: float, change_mode: bool
    ) -> int:
        """DO_REPOSITION: fly to a point and hold there (PX4: in HOLD; ArduPilot: in GUIDED)."""
        if not self.armed or self.landed:
            self.say(SEV_ERROR, "Reposition denied: not flying")
            return TEMPORARILY_REJECTED if self.dialect == "px4" else FAILED
        mode = FlightMode.HOLD if self.dialect == "px4" else FlightMode.OFFBOARD
        if self.mode is not mode:
            if not change_mode:
                self.say(SEV_ERROR, f"Reposition denied: not in {self.mode_name(mode)}")
                return DENIED
            self._set_mode(mode, "reposition")
        if math.isfinite(speed_mps) and speed_mps > 0:
            self._cruise_override_mps = speed_mps
        self._legs.clear()
        self._carrot = None
        self._offboard_sp = None
        self._legs.append(Leg("goto", target_ned_m, radius_m=self.settings.acceptance_radius_m))
        return ACCEPTED

    def start_orbit(self, orbit: Orbit) -> int:
        """DO_ORBIT (PX4): fly to the circle and round it, in ORBIT, until another mode."""
        if not self.armed or self.landed:
            self.say(SEV_ERROR, "Orbit denied: not flying")
            return TEMPORARILY_REJECTED
        self._set_mode(FlightMode.ORBIT, f"radius {orbit.radius_m:.1f} m at {abs(orbit.speed_mps):.1f} m/s")
        self._carrot = None
        self.orbit = orbit
        return ACCEPTED

    def change_speed(self, speed_mps: float) -> int:
        """DO_CHANGE_SPEED param2: a speed in m/s; -1 keeps the current one, -2 restores the default
        (MAVLink's conventions)."""
        if speed_mps == -1:
            return ACCEPTED
        if speed_mps == -2:
            self._cruise_override_mps = math.nan
            return ACCEPTED
        if not (math.isfinite(speed_mps) and speed_mps > 0):
            self.say(SEV_ERROR, f"Speed change denied: {speed_mps} m/s is not a positive speed")
            return DENIED
        self._cruise_override_mps = speed_mps
        return ACCEPTED

    def request_mode(self, mode: FlightMode) -> int:
        if mode is self.mode and mode is not FlightMode.MISSION:
            return ACCEPTED
        if mode not in self.codec.implemented:
            self.say(SEV_ERROR, f"Mode {mode.value} is not available on this vehicle")
            return UNSUPPORTED
        if mode is FlightMode.OFFBOARD:
            if self.dialect == "px4" and not self._offboard_stream_alive():
                self.say(SEV_CRITICAL, "Switching to OFFBOARD denied: no offboard setpoint stream")
                return TEMPORARILY_REJECTED
            if not self.position_valid:
                self.say(SEV_CRITICAL, f"Switching to {self.mode_name(mode)} denied: no position fix")
                return TEMPORARILY_REJECTED if self.dialect == "px4" else FAILED
        if mode in (FlightMode.ALTCTL, FlightMode.MANUAL) and not self.sticks_alive():
            self.say(SEV_CRITICAL, f"Switching to {self.mode_name(mode)} denied: no manual control input")
            return TEMPORARILY_REJECTED if self.dialect == "px4" else FAILED
        if mode is FlightMode.TAKEOFF:
            return self.takeoff(math.nan)
        if mode is FlightMode.LAND:
            return self.land()
        if mode is FlightMode.RTL:
            return self.return_to_launch()
        if mode is FlightMode.MISSION:
            return self.start_mission(None)
        self._set_mode(mode)
        return ACCEPTED

    def set_offboard_setpoint(self, sp: Setpoint) -> None:
        self._offboard_sp = sp
        self._offboard_sp_time_s = self.t_s
        # A velocity-like target (velocity, acceleration or a plane's attitude orders) must keep coming.
        if (
            sp.is_attitude_order()
            or sp.is_attitude_target()
            or (
                any(math.isfinite(v) for v in sp.velocity_ned_mps + sp.acceleration_ned_mps2)
                and not all(math.isfinite(v) for v in sp.position_ned_m)
            )
        ):
            self._offboard_velocity_time_s = self.t_s
        if self.mode is FlightMode.OFFBOARD:
            self._legs.clear()  # a new target replaces a reposition in GUIDED
            self._guided_stopped = False

    def _offboard_stream_alive(self) -> bool:
        return (
            self._offboard_sp is not None
            and self.t_s - self._offboard_sp_time_s <= self.settings.offboard_loss_s
        )

    # ------------------------------------------------------------------ sticks
    def sticks_alive(self) -> bool:
        return self.t_s - self.sticks.t_s <= self.settings.sticks.loss_s

    def note_sticks(self) -> None:
        """A MANUAL_CONTROL / RC override arrived (the handler filled `self.sticks`)."""
        if self.sticks_lost:
            self.sticks_lost = False
            self.say(SEV_INFO, "Manual control regained")

    # ------------------------------------------------------------------ link
    def note_heartbeat(self, sysid: int, mav_type: int) -> None:
        """A heartbeat from a peer: counts for the GCS-loss failsafe if it is our GCS.

        PX4 counts any MAV_TYPE_GCS heartbeat except its own sysid; ArduPilot counts only
        heartbeats from SYSID_MYGCS, whatever their type, and arms the failsafe at the first."""
        gcs = self.settings.gcs_sysid
        ours = (sysid == gcs) if gcs is not None else (mav_type == 6 and sysid != self.sysid)
        if not ours:
            return
        self._last_gcs_heartbeat_s = self.t_s
        if self._gcs_lost:
            self._gcs_lost = False
            self.say(SEV_INFO, "GCS link regained" if self.dialect == "ardupilot" else "Data link regained")

    # ------------------------------------------------------------------ missions
    def _mission_nav_items(self) -> tuple[MissionItem, ...]:
        items = self.missions.items(0)
        first = 1 if self.dialect == "ardupilot" else 0  # ArduPilot's item 0 is home
        return items[first:]

    def start_mission(self, first_seq: int | None) -> int:
        items = self._mission_nav_items()
        if not items:
            self.say(SEV_ERROR, f"{self.mode_name(FlightMode.MISSION)} denied: no mission uploaded")
            return DENIED if self.dialect == "px4" else FAILED
        if not self.position_valid:
            self.say(SEV_CRITICAL, "Mission denied: no position fix")
            return TEMPORARILY_REJECTED
        if first_seq is not None and not self.missions.set_current(first_seq):
            self.say(SEV_ERROR, f"Mission denied: item {first_seq} does not exist")
            return DENIED
        if self.dialect == "ardupilot" and self.missions.current_seq == 0:
            self.missions.set_current(1)
        if self.mission_finished and first_seq is None:
            self.missions.set_current(self.missions.first_seq)  # a finished mission starts over
        self._set_mode(FlightMode.MISSION)
        self._restart_mission_at(self.missions.current_seq)
        return ACCEPTED

    def set_mission_current(self, seq: int) -> bool:
        if not self.missions.set_current(seq):
            return False
        if self.mode is FlightMode.MISSION:
            self._restart_mission_at(self.missions.current_seq)
        if self.on_current_changed:
            self.on_current_changed(self.missions.current_seq)
        return True

    def _restart_mission_at(self, seq: int) -> None:
        self._legs.clear()
        self._carrot = None
        self.mission_finished = False
        self._jumps_done.clear()
        self._mission_version = self.missions.version(0)
        self._mission_seq = seq
        self._load_current_item()

    @property
    def mission_state(self) -> int | None:
        """MISSION_STATE for MISSION_CURRENT: 3 active, 4 paused, 5 complete, None: the default."""
        if self.mission_finished:
            return 5
        if self.mode is FlightMode.MISSION:
            return 3
        if self._mission_seq >= 0:
            return 4
        return None

    def _item_position(self, item: MissionItem, default_down_m: float) -> tuple[float, float, float]:
        n, e, d = self._position()
        if item.x == 0 and item.y == 0:
            north, east = n, e
        else:
            geo = GeoPoint(item.x * 1e-7, item.y * 1e-7, self.home.alt_m)
            ned = geodetic_to_ned(geo, self.home)
            north, east = float(ned[0]), float(ned[1])
        if item.frame in (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT):
            down = -(item.z - self.home.alt_m)
        elif item.frame in (MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            down = -item.z
        else:
            down = default_down_m
        return north, east, down

    def _load_current_item(self) -> None:
        """Queue the legs of the current item; runs DO items at once, finishes after the last."""
        items = self.missions.items(0)
        for _ in range(len(items) + 1):  # DO_JUMPs that only jump to each other cannot hang us
            seq = self._mission_seq
            if seq >= len(items):
                self._finish_mission()
                return
            self.missions.set_current(seq)
            item = items[seq]
            if item.command == DO_JUMP:
                self._mission_seq = self._jump(seq, item)
                continue
            legs = self._item_legs(item)
            if legs is None:  # a DO item: done at once
                self._mission_seq = seq + 1
                continue
            if self.landed and item.command != NAV_TAKEOFF:
                # PX4 takes off by itself when a mission starts on the ground.
                alt = self.settings.takeoff_alt_m if math.isfinite(self.settings.takeoff_alt_m) else 2.5
                target = self._item_position(item, -max(alt, 1.0))
                n, e, _ = self._position()
                self._legs.append(Leg("takeoff", (n, e, min(target[2], -1.0))))
            legs[-1].item_seq = seq
            self._legs.extend(legs)
            return
        self.say(SEV_ERROR, "Mission stopped: DO_JUMP items jump in a loop without a navigation item")
        self._finish_mission()

    def _jump(self, seq: int, item: MissionItem) -> int:
        """DO_JUMP: param1 target item, param2 repeats (-1: forever). Returns the next seq."""
        repeats = int(item.param2)
        done = self._jumps_done.get(seq, 0)
        if repeats >= 0 and done >= repeats:
            return seq + 1
        self._jumps_done[seq] = done + 1
        return int(item.param1)

    def _item_legs(self, item: MissionItem) -> list[Leg] | None:
        s = self.settings
        here_down = self._position()[2]
        cmd = item.command
        if cmd == DO_CHANGE_SPEED:
            if item.param2 > 0:
                self._cruise_override_mps = item.param2
            return None
        if cmd == NAV_TAKEOFF:
            n, e, _ = self._position()
            down = self._item_position(item, -s.takeoff_alt_m)[2]
            return (
                [Leg("takeoff", (n, e, down))]
                if self.landed
                else [Leg("climb", (n, e, min(down, here_down)))]
            )
        if cmd == NAV_WAYPOINT:
            target = self._item_position(item, here_down)
            radius = item.param2 if item.param2 > 0 else s.acceptance_radius_m
            legs = [Leg("goto", target, radius_m=radius)]
            if item.param1 > 0:
                legs.append(Leg("loiter", target, seconds=item.param1))
            return legs
        if cmd in (NAV_LOITER_TIME, NAV_LOITER_UNLIM):
            target = self._item_position(item, here_down)
            seconds = item.param1 if cmd == NAV_LOITER_TIME else math.inf
            radius = abs(item.param3) if cmd == NAV_LOITER_TIME else abs(item.param3)
            return [
                Leg("goto", target, radius_m=s.acceptance_radius_m),
                Leg("loiter", target, seconds=seconds, radius_m=radius),
            ]
        if cmd == NAV_LAND:
            target = self._item_position(item, here_down)
            return [Leg("goto", (target[0], target[1], here_down), radius_m=s.acceptance_radius_m),
                    Leg("land", (target[0], target[1], 0.0))]  # fmt: skip
        if cmd == NAV_RETURN_TO_LAUNCH:
            return self._rtl_legs()
        return None  # validated at upload: any other command is a DO item

    def _item_reached(self, seq: int) -> None:
        self.say(SEV_INFO, f"Mission item {seq} reached")
        if self.on_item_reached:
            self.on_item_reached(seq)
        self._mission_seq = seq + 1
        if seq + 1 < self.missions.count(0):
            self.missions.set_current(seq + 1)
            if self.on_current_changed:
                self.on_current_changed(seq + 1)

    def _finish_mission(self) -> None:
        if not self.mission_finished:
            self.mission_finished = True
            self.say(SEV_INFO, "Mission finished" if self.dialect == "px4" else "Mission complete")
        self._hold_here()

    def _rtl_legs(self) -> list[Leg]:
        s = self.settings
        n, e, d = self._position()
        rally = rally_points_ned(self.missions.items(2), self.home)
        target = closest_return_point((n, e, d), rally)
        alt = s.rtl_alt_m if s.rtl_alt_m >= 0 else -d
        cruise_down = min(d, -alt)
        hold_down, land = cruise_down, self.vehicle != "plane" and s.rtl_land_delay_s >= 0
        if self.vehicle == "quad":  # the return cone near home, the descent before landing (descent.py)
            distance = math.hypot(target[0] - n, target[1] - e)
            height = rtl_return_height_m(s.descent, max(alt, 0.0), s.acceptance_radius_m, distance, -d)
            cruise_down = -height
            hold_down = -rtl_descend_height_m(s.descent, height)
            land = land and not (s.descent.dialect == "ardupilot" and s.descent.rtl_descend_alt_m > 0)
        legs = [
            Leg("climb", (n, e, cruise_down)),
            Leg("goto", (target[0], target[1], cruise_down), radius_m=max(1.0, s.acceptance_radius_m / 2.0)),
        ]
        if hold_down != cruise_down:
            legs.append(Leg("goto", (target[0], target[1], hold_down), radius_m=0.5))
        if not land:
            legs.append(Leg("loiter", (target[0], target[1], hold_down), seconds=math.inf))
        else:
            legs.append(Leg("loiter", (target[0], target[1], hold_down), seconds=s.rtl_land_delay_s))
            legs.append(Leg("land", (target[0], target[1], 0.0)))
        return legs

    # ------------------------------------------------------------------ loop
    def tick(self) -> None:
        """One physics step: choose the setpoint of the mode, control, advance, detect."""
        if self.t_s >= self._next_check_s:
            self._next_check_s = self.t_s + FAILSAFE_CHECK_PERIOD_S
            self._periodic_checks()
        if self.mode is FlightMode.OFFBOARD:
            self._check_offboard_stream()
        if self.mode is FlightMode.MISSION:
            if self.missions.version(0) != self._mission_version:
                self.say(SEV_WARNING, "Mission changed in flight: flying it from its current item")
                self._restart_mission_at(self.missions.current_seq)
            elif self.missions.current_seq != self._mission_seq and not self.mission_finished:
                self._restart_mission_at(self.missions.current_seq)  # MISSION_SET_CURRENT

        sp, phase = self._mode_setpoint() if self.armed else (None, Phase.IDLE)
        self.active_setpoint = sp
        # The pack's voltage under load scales what the motors reach (thrust sag as it drains).
        self.airframe.supply_voltage_ratio = self.battery.voltage_v / self.battery.params.full_voltage_v
        self.airframe.step(sp, phase, self.armed, self.dt_s)
        self.battery.step(self.airframe.electrical_power_w() if self.armed else 0.0, self.dt_s)
        event = self.airframe.update_landed(self.armed, sp is not None, self.dt_s)
        if event == "liftoff":
            self._took_off_since_arming = True
        elif event == "touchdown":
            self._on_ground_since_s = self.t_s
            self.say(SEV_INFO, "Landing detected")
            if self._legs and self._legs[0].kind == "land":
                self._complete_leg()
        self._auto_disarm()

    def _apply_params(self) -> None:
        self._params_version = self.params.version
        old = self._settings
        new = self._settings = settings_from_params(self.params, self.dialect, self.vehicle)
        self.airframe.apply(new)
        if new.battery.capacity_mah != old.battery.capacity_mah:
            self.battery = self._new_battery(self.battery.consumed_mah)
        if new.fence != old.fence:
            self._fence_version = -1
        if new.sysid != old.sysid:
            self.say(SEV_INFO, f"System id is now {new.sysid}")

    def _new_battery(self, consumed_mah: float = 0.0) -> Battery:
        b = self.settings.battery
        capacity = max(b.capacity_mah, 1.0)
        params = BatteryParams(cells=b.cells, capacity_mah=capacity)
        return Battery(params, initial_remaining=max(0.0, 1.0 - consumed_mah / capacity))

    def _check_offboard_stream(self) -> None:
        s = self.settings
        if self.dialect == "px4":
            if not self._offboard_stream_alive():
                action = s.offboard_loss_action
                self.say(SEV_WARNING, f"Failsafe: offboard setpoints lost for {s.offboard_loss_s:.1f} s")
                self._failsafe(action, "offboard lost")
            return
        # ArduPilot GUIDED: a velocity/acceleration target times out; a position target is kept.
        sp = self._offboard_sp
        if (
            sp is not None
            and not self._guided_stopped
            and not all(math.isfinite(v) for v in sp.position_ned_m)
            and self.t_s - self._offboard_velocity_time_s > s.guided_timeout_s
        ):
            self._guided_stopped = True
            if sp.is_attitude_target():  # ArduCopter angle_control_run: level, yaw kept, climb 0
                self._offboard_sp = Setpoint(velocity_ned_mps=(math.nan, math.nan, 0.0), yaw_rad=sp.yaw_rad,
                                             roll_rad=0.0, pitch_rad=0.0)  # fmt: skip
                self.say(SEV_WARNING, f"Guided: no attitude target for {s.guided_timeout_s:.1f} s, levelling")
                return
            self._offboard_sp = None
            self._hold_here()
            self.say(SEV_WARNING, f"Guided: no velocity target for {s.guided_timeout_s:.1f} s, stopping")

    def run_failsafe(self, action: Action, why: str) -> None:
        self._failsafe(action, why)

    def _failsafe(self, action: Action, why: str) -> None:
        """Carry out a failsafe action (each failsafe has already said what happened)."""
        if action in (Action.NONE, Action.WARN):
            return
        if action is Action.DISARM or (self.landed and action is not Action.TERMINATE):
            if self.armed:
                self._disarm(why)
            return
        if action is Action.TERMINATE:
            self.say(SEV_EMERGENCY, f"Flight termination: {why}")
            self.armed = False
            self._set_mode(FlightMode.HOLD, why)
            return
        if action is Action.RTL:
            self.return_to_launch(why)
            return
        if action is Action.LAND or action is Action.BRAKE_LAND:
            if self.vehicle == "plane" and self.dialect == "ardupilot":
                self.return_to_launch(why)
            else:
                self.land()
            return
        if action is Action.GLIDE and FlightMode.FBWA in self.codec.implemented:
            self._set_mode(FlightMode.FBWA, why)
            return
        self._set_mode(FlightMode.HOLD, why)

    def _periodic_checks(self) -> None:
        self._check_battery()
        check_sticks(self)
        if self.armed and not self.landed:
            self._check_gcs_link()
            self._check_fence()
        if self.missions.version(1) != self._fence_version or self._fence_version == -1:
            self._rebuild_fence()

    def _check_gcs_link(self) -> None:
        s = self.settings
        if s.gcs_loss_action is Action.NONE or math.isnan(self._last_gcs_heartbeat_s) or self._gcs_lost:
            return
        if self.t_s - self._last_gcs_heartbeat_s > s.gcs_loss_s:
            self._gcs_lost = True
            text = (
                "Failsafe: GCS heartbeat lost" if self.dialect == "ardupilot" else "Failsafe: data link lost"
            )
            self.say(SEV_CRITICAL, f"{text} for {s.gcs_loss_s:.0f} s: {s.gcs_loss_action.value}")
            self._failsafe(s.gcs_loss_action, "GCS link lost")

    def _check_battery(self) -> None:
        b, batt = self.settings.battery, self.battery
        level = 0
        remaining_mah = batt.remaining * b.capacity_mah
        if b.low_remaining and batt.remaining <= b.low_remaining:
            level = 1
        if b.critical_remaining and batt.remaining <= b.critical_remaining:
            level = 2
        if b.emergency_remaining and batt.remaining <= b.emergency_remaining:
            level = 3
        volt_level = 0
        if b.low_voltage_v and batt.voltage_v < b.low_voltage_v:
            volt_level = 1
        if b.critical_voltage_v and batt.voltage_v < b.critical_voltage_v:
            volt_level = 2
        if b.low_mah and remaining_mah < b.low_mah:
            level = max(level, 1)
        if b.critical_mah and remaining_mah < b.critical_mah:
            level = max(level, 2)
        if volt_level:  # ArduPilot: the voltage must stay low for BATT_LOW_TIMER
            if math.isnan(self._battery_low_since_s):
                self._battery_low_since_s = self.t_s
            if self.t_s - self._battery_low_since_s >= b.low_timer_s:
                level = max(level, volt_level)
        else:
            self._battery_low_since_s = math.nan
        if batt.depleted:
            level = 3 if b.emergency_remaining else max(level, 2)
        if level <= self.battery_level:
            return
        self.battery_level = level
        name = ("", "low", "critical", "emergency")[level]
        action = (Action.NONE, b.low_action, b.critical_action, b.emergency_action)[level]
        self.say(
            SEV_CRITICAL if level >= 2 else SEV_WARNING,
            f"Battery {name}: {batt.remaining * 100:.0f} % remaining, {batt.voltage_v:.2f} V"
            + (f", {action.value}" if action not in (Action.NONE, Action.WARN) and self.armed else ""),
        )
        if self.armed and not self.landed:
            self._failsafe(action, f"battery {name}")

    def _rebuild_fence(self) -> None:
        self._fence_version = self.missions.version(1)
        f = self.settings.fence
        items = self.missions.items(1) if f.use_zones else []
        try:
            self.fence = Geofence.from_items(
                items, self.home, max_alt_m=f.max_alt_m, max_dist_m=f.max_radius_m,
                skip_invalid_circles=self.dialect == "px4",
            )  # fmt: skip
            for text in self.fence.ignored:  # PX4 accepts such a zone and leaves it out, saying so
                self.say(SEV_WARNING, f"Geofence: {text}")
        except FenceError as err:  # validated at upload, so only a parameter change can get here
            self.say(SEV_ERROR, f"Geofence not usable: {err}")
            self.fence = Geofence.from_items([], self.home)

    def _check_fence(self) -> None:
        f = self.settings.fence
        if not f.enabled or f.action is Action.NONE:
            return
        breach = self.fence.breach(self._position())
        if breach and not self.fence_breached:
            self.fence_breached = True
            self.say(SEV_CRITICAL, f"Geofence breached: {breach}: {f.action.value}")
            self._failsafe(f.action, "geofence breach")
        elif not breach:
            self.fence_breached = False

    def _auto_disarm(self) -> None:
        if not (self.armed and self.landed) or self.mode is FlightMode.TAKEOFF:
            return
        s = self.settings
        limit = s.disarm_after_landing_s if self._took_off_since_arming else s.disarm_preflight_s
        if limit < 0.0 or (self._legs and self._legs[0].kind == "takeoff"):
            return
        if self.t_s - self._on_ground_since_s >= limit:
            self._disarm("landed" if self._took_off_since_arming else "no takeoff after arming")

    # ------------------------------------------------------------------ navigation
    def _mode_setpoint(self) -> tuple[Setpoint | None, Phase]:
        """The setpoint the current mode flies, or None for idle rotors on the ground."""
        if self._legs:
            return self._leg_setpoint(self._legs[0])
        mode = self.mode
        if mode is FlightMode.OFFBOARD and self._offboard_sp is not None:
            return self._offboard_sp, Phase.FLY
        if self.landed:
            return None, Phase.IDLE
        if mode is FlightMode.FBWA:
            return self._wings_level_setpoint(), Phase.FLY
        if mode is FlightMode.ORBIT and self.orbit is not None:
            sp = self.orbit.setpoint(self._position(), self.dt_s)
            if sp is None:  # still flying to the circle
                return self._carrot_setpoint(
                    self.orbit.entry_ned_m(self._position()), self.cruise_speed_mps
                ), Phase.FLY
            self._carrot = None
            return sp, Phase.FLY
        kind = stick_kind(self)
        if kind and math.isfinite(self.sticks.t_s):  # once a joystick has spoken, it flies these modes
            return stick_setpoint(self, kind), Phase.FLY
        if self._hold_target is None:
            self._hold_here()
        return self._hold_target, Phase.FLY

    def _wings_level_setpoint(self) -> Setpoint:
        yaw = self._yaw()
        v = self.cruise_speed_mps
        hold = self._hold_target
        down = hold.position_ned_m[2] if hold else self._position()[2]
        return Setpoint(
            position_ned_m=(math.nan, math.nan, down),
            velocity_ned_mps=(v * math.cos(yaw), v * math.sin(yaw), math.nan),
        )

    def _complete_leg(self) -> None:
        leg = self._legs.popleft()
        self._carrot = None
        if self.vehicle == "plane":
            self.airframe.leg_loiter_radius_m = 0.0
        if leg.kind in ("takeoff", "climb", "goto", "loiter"):
            self._hold_target = hold_position(
                leg.target_ned_m if all(math.isfinite(v) for v in leg.target_ned_m) else self._position(),
                self._yaw(),
            )
        if leg.kind == "takeoff":
            self.say(SEV_INFO, "Takeoff complete")
            if self.mode is FlightMode.TAKEOFF:
                after = (
                    FlightMode.HOLD
                    if self.dialect == "px4" or self.vehicle == "plane"
                    else self._takeoff_return_mode
                )
                self._set_mode(after, "takeoff complete")
                self._hold_target = hold_position(leg.target_ned_m, self._yaw())
                return
        if self.mode is FlightMode.MISSION and leg.item_seq >= 0:
            self._item_reached(leg.item_seq)
            if not self._legs:
                self._load_current_item()

    def _leg_setpoint(self, leg: Leg) -> tuple[Setpoint | None, Phase]:
        if math.isnan(leg.started_s):
            leg.started_s = self.t_s
        s = self.settings
        pos = self._position()
        if leg.kind == "takeoff":
            return self._takeoff_setpoint(leg, pos), Phase.TAKEOFF
        if self.landed and leg.kind != "land":
            return None, Phase.IDLE
        if leg.kind == "climb":
            n, e, down = leg.target_ned_m
            tolerance = PLANE_ALTITUDE_TOLERANCE_M if self.vehicle == "plane" else CLIMB_DONE_TOLERANCE_M
            if abs(pos[2] - down) < tolerance or pos[2] < down:
                self._complete_leg()
                return self._mode_setpoint()
            if self.vehicle == "plane":
                return hold_position((n, e, down), self._yaw()), Phase.FLY  # circle up
            return self._carrot_setpoint((n, e, down), s.limits.max_climb_mps if s.limits else 3.0), Phase.FLY
        if leg.kind == "goto":
            target = leg.target_ned_m
            dh = math.hypot(target[0] - pos[0], target[1] - pos[1])
            if dh <= leg.radius_m and abs(target[2] - pos[2]) <= max(1.0, leg.radius_m):
                self._complete_leg()
                return self._mode_setpoint()
            return self._carrot_setpoint(target, self.cruise_speed_mps), Phase.FLY
        if leg.kind == "loiter":
            if self.vehicle == "plane":
                self.airframe.leg_loiter_radius_m = leg.radius_m
            if self.t_s - leg.started_s >= leg.seconds:
                self._complete_leg()
                return self._mode_setpoint()
            return hold_position(leg.target_ned_m, self._yaw()), Phase.FLY
        if leg.kind == "land":
            n, e, _ = leg.target_ned_m
            if self.landed:
                return None, Phase.IDLE
            return (
                Setpoint(
                    position_ned_m=(n, e, math.nan),
                    velocity_ned_mps=(0.0, 0.0, self._land_speed_mps(pos)),
                    yaw_rad=self._hold_target.yaw_rad if self._hold_target else self._yaw(),
                ),
                Phase.LAND,
            )
        raise AssertionError(f"unknown leg {leg.kind}")

    def _land_speed_mps(self, pos) -> float:
        """LAND's descent speed: faster high up, the land speed near the ground (descent.py)."""
        s = self.settings
        if self.vehicle != "quad":
            return s.land_speed_mps
        return land_speed_mps(s.descent, s.land_speed_mps, -pos[2])

    def _takeoff_setpoint(self, leg: Leg, pos) -> Setpoint:
        n, e, target_down = leg.target_ned_m
        if self.vehicle == "plane":  # the plane climbs out at its own rate to the altitude
            if not self.landed and pos[2] <= target_down + PLANE_ALTITUDE_TOLERANCE_M:
                self._complete_leg()
            return hold_position((n, e, target_down), self._yaw())
        speed = self.settings.takeoff_speed_mps
        if self._carrot is None:
            self._carrot = [n, e, min(pos[2], 0.0)]
        self._carrot[2] = max(target_down, self._carrot[2] - speed * self.dt_s)
        climbing = self._carrot[2] > target_down
        if not climbing and abs(pos[2] - target_down) < TAKEOFF_DONE_TOLERANCE_M:
            self._complete_leg()
            return hold_position((n, e, target_down), self._yaw())
        return Setpoint(
            position_ned_m=(n, e, self._carrot[2]),
            velocity_ned_mps=(0.0, 0.0, -speed if climbing else 0.0),
        )

    def _carrot_setpoint(self, target, speed_mps: float) -> Setpoint:
        """A point moving from where we are to the target at `speed_mps`, with its velocity as
        feed-forward: the vehicle flies there at that speed and stops on the target. A plane
        gets the target itself and the speed towards it (it flies at it; it cannot stop)."""
        if self.vehicle == "plane":
            pos = self._position()
            d = [t - x for t, x in zip(target, pos)]
            dist = math.sqrt(d[0] * d[0] + d[1] * d[1]) or 1.0
            return Setpoint(
                position_ned_m=tuple(target),
                velocity_ned_mps=(d[0] / dist * speed_mps, d[1] / dist * speed_mps, 0.0),
            )
        if self._carrot is None:
            self._carrot = list(self._position())
            # The carrot starts at the speed the vehicle already makes towards the target and
            # speeds up no faster than the vehicle can follow: a carrot that ran ahead would make
            # it fly faster than `speed_mps` to catch up.
            d0 = [t - x for t, x in zip(target, self._carrot)]
            n0 = math.sqrt(sum(x * x for x in d0)) or 1.0
            vel = self.sim.estimate().velocity_ned_mps
            self._carrot_speed = max(0.0, sum(a * b for a, b in zip(vel, d0)) / n0)
        c = self._carrot
        d = [t - x for t, x in zip(target, c)]
        dist = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        # Speed up at CARROT_ACCEL_MPS2 up to the cruise speed, and slow down at the same rate so
        # that the carrot stops on the target: a carrot stopping dead would be overshot.
        braking_speed = math.sqrt(2.0 * CARROT_ACCEL_MPS2 * dist)
        accel = 0.0
        if self._carrot_speed > braking_speed:
            self._carrot_speed = braking_speed
            accel = -CARROT_ACCEL_MPS2
        elif self._carrot_speed < speed_mps:
            self._carrot_speed = min(speed_mps, self._carrot_speed + CARROT_ACCEL_MPS2 * self.dt_s)
            accel = CARROT_ACCEL_MPS2
        else:
            self._carrot_speed = speed_mps
        speed_mps = self._carrot_speed
        step = speed_mps * self.dt_s
        if dist <= step or dist == 0.0:
            self._carrot = list(target)
            return Setpoint(position_ned_m=tuple(target), velocity_ned_mps=(0.0, 0.0, 0.0))
        k = step / dist
        for i in range(3):
            c[i] += d[i] * k
        v = speed_mps / dist
        yaw = math.atan2(d[1], d[0]) if math.hypot(d[0], d[1]) > 1.0 else math.nan
        a = accel / dist
        return Setpoint(
            position_ned_m=(c[0], c[1], c[2]),
            velocity_ned_mps=(d[0] * v, d[1] * v, d[2] * v),
            acceleration_ned_mps2=(d[0] * a, d[1] * a, d[2] * a),
            yaw_rad=yaw if self.vehicle == "quad" and math.isfinite(yaw) else math.nan,
        )
