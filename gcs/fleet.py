"""Live view of every vehicle, in the mission's shared NED frame.

`Fleet.update(vehicle_id, msg, now_s)` folds one MAVLink message into that vehicle's state.
Vehicles report local NED relative to their own home; HOME_POSITION gives the home, whose
position in the shared frame (`home_offset_ned_m`) turns local positions into shared ones.
NED axes at two homes a few hundred metres apart differ by ~1e-5 rad, so the translation is
exact to well under a millimetre at fleet scale.
SIM_STATE (the simulator's truth) fills `truth_*`; real vehicles do not send it.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from gcs.frames import position_in_shared_frame
from mavproto.codec import MAV
from mavproto.modes import MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_AUTOPILOT_PX4, FlightMode, ModeCodec, mode_codec
from vehicles.frames import GeoPoint, geodetic_to_ned

PREARM_CHECK = 0x10000000
SENSOR_GPS = 32


ESTIMATE_EXTRAPOLATION_MAX_S = 0.5


@dataclass
class VehicleState:
    id: str
    sysid: int
    connected: bool = False
    last_heartbeat_s: float = -math.inf
    last_heartbeat_wall_s: float = -math.inf  # time.monotonic() of the last heartbeat
    last_heard_s: float = -math.inf  # any message (gcs/link_health.py)
    last_heard_wall_s: float = -math.inf
    autopilot: int = 0
    mav_type: int = 0
    mode: str = "UNKNOWN"
    custom_mode: int = 0
    codec: ModeCodec | None = None  # the dialect's mode table, from the heartbeat
    armed: bool = False
    system_status: int = 0
    landed_state: int = 0  # MAV_LANDED_STATE
    gps_ok: bool = False
    prearm_ok: bool = False
    home: GeoPoint | None = None
    home_offset_ned_m: np.ndarray | None = None
    position_ned_m: np.ndarray | None = None  # estimate, shared frame
    velocity_ned_mps: np.ndarray | None = None
    position_time_s: float = -math.inf
    attitude_rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    truth_position_ned_m: np.ndarray | None = None
    truth_velocity_ned_mps: np.ndarray | None = None
    truth_time_s: float = -math.inf
    time_boot_s: float = 0.0  # the vehicle's own clock (since its boot) in its last message
    time_boot_heard_s: float = -math.inf  # GCS time that message came
    first_time_boot: tuple[float, float] | None = None  # (vehicle time, GCS time) at first contact
    clock_lag_s: float = 0.0  # how far the vehicle's simulated time lags the GCS clock
    load_permille: int = 0
    battery_remaining_pct: int = -1  # SYS_STATUS; -1: the vehicle does not say
    battery_voltage_v: float = math.nan
    # The onboard controller's saturation (CTRL_SAT bits: 1 thrust, 2 roll, 4 pitch, 8 yaw, over
    # the last report period) and pseudo-control hedge (PCH_HEDGE, rad/s^2 roll/pitch/yaw), so a
    # planner can back off a vehicle that cannot follow.
    controller_saturated_axes: int = 0
    controller_hedge_radps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    controller_nn_weight_norm: float = math.nan  # NN_WNORM (nn_adaptive), NaN: not reported
    status_texts: deque = field(default_factory=lambda: deque(maxlen=50))
    messages: int = 0
    # Every SIM_STATE payload heard, in order: equal digests mean equal true trajectories.
    sim_state_digest: hashlib._Hash = field(default_factory=hashlib.sha256)
    sim_state_samples: int = 0

    def mode_is(self, mode: FlightMode) -> bool:
        """The heartbeat shows `mode` (in the vehicle's own dialect)."""
        return self.codec is not None and self.codec.mode_from_custom_mode(self.custom_mode) is mode

    @property
    def yaw_rad(self) -> float:
        return self.attitude_rpy_rad[2]

    def vehicle_time_s(self, t_s: float) -> float:
        """The vehicle's clock (simulated seconds since its boot) at GCS time t_s, from its last
        time-stamped message (-inf: none heard yet)."""
        return self.time_boot_s + (t_s - self.time_boot_heard_s)

    def estimate_at(self, t_s: float) -> np.ndarray:
        """The vehicle's position estimate moved to GCS time t_s at its velocity: the last
        LOCAL_POSITION_NED is up to its period old (more when the loop was busy), which a planner
        at 10-50 Hz would otherwise take for now. At most ESTIMATE_EXTRAPOLATION_MAX_S."""
        age_s = min(max(t_s - self.position_time_s, 0.0), ESTIMATE_EXTRAPOLATION_MAX_S)
        assert self.position_ned_m is not None and self.velocity_ned_mps is not None, "no estimate yet"
        return self.position_ned_m + self.velocity_ned_mps * age_s

    def truth_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Truth extrapolated to GCS time t_s from the last SIM_STATE (samples are 0.1 s apart)."""
        if self.truth_position_ned_m is None or self.truth_velocity_ned_mps is None:
            return None
        dt = t_s - self.truth_time_s
        return self.truth_position_ned_m + self.truth_velocity_ned_mps * dt, self.truth_velocity_ned_mps


class Fleet:
    def __init__(self, origin: GeoPoint, vehicles: dict[str, int]) -> None:
        """vehicles: id -> MAVLink system id."""
        self.origin = origin
        self.vehicles = {vid: VehicleState(vid, sysid) for vid, sysid in vehicles.items()}

    def __getitem__(self, vehicle_id: str) -> VehicleState:
        return self.vehicles[vehicle_id]

    def __iter__(self):
        return iter(self.vehicles.values())

    def update(self, vehicle_id: str, msg, now_s: float) -> None:
        v = self.vehicles[vehicle_id]
        v.messages += 1
        v.last_heard_s = now_s
        v.last_heard_wall_s = time.monotonic()
        kind = msg.get_type()
        handler = _HANDLERS.get(kind)
        if handler is not None:
            handler(self, v, msg, now_s)
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None:
            self._track_clock(v, boot_ms * 1e-3, now_s)

    def _track_clock(self, v: VehicleState, boot_s: float, now_s: float) -> None:
        v.time_boot_s = boot_s
        v.time_boot_heard_s = now_s
        if v.first_time_boot is None:
            v.first_time_boot = (boot_s, now_s)
            return
        # Both clocks should advance at the same speed-up; a slower vehicle falls behind.
        v.clock_lag_s = (now_s - v.first_time_boot[1]) - (boot_s - v.first_time_boot[0])

    # ------------------------------------------------------------------ handlers
    def _heartbeat(self, v: VehicleState, msg, now_s: float) -> None:
        v.connected = True
        v.last_heartbeat_s = now_s
        v.last_heartbeat_wall_s = time.monotonic()
        v.autopilot = msg.autopilot
        v.mav_type = msg.type
        v.custom_mode = msg.custom_mode
        v.armed = bool(msg.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
        v.system_status = msg.system_status
        known = msg.autopilot in (MAV_AUTOPILOT_PX4, MAV_AUTOPILOT_ARDUPILOTMEGA)
        if msg.base_mode & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and known:
            v.codec = mode_codec(msg.autopilot, msg.type)
            v.mode = v.codec.name(msg.custom_mode)
        else:
            v.mode = f"custom {msg.custom_mode}"

    def _home(self, v: VehicleState, msg, now_s: float) -> None:
        v.home = GeoPoint(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        v.home_offset_ned_m = geodetic_to_ned(v.home, self.origin)

    def _local_position(self, v: VehicleState, msg, now_s: float) -> None:
        if v.home_offset_ned_m is None:
            return
        v.position_ned_m = position_in_shared_frame((msg.x, msg.y, msg.z), v.home_offset_ned_m)
        v.velocity_ned_mps = np.array((msg.vx, msg.vy, msg.vz))
        v.position_time_s = now_s

    def _attitude(self, v: VehicleState, msg, now_s: float) -> None:
        v.attitude_rpy_rad = (msg.roll, msg.pitch, msg.yaw)

    def _sys_status(self, v: VehicleState, msg, now_s: float) -> None:
        v.gps_ok = bool(msg.onboard_control_sensors_health & SENSOR_GPS)
        v.prearm_ok = bool(msg.onboard_control_sensors_health & PREARM_CHECK)
        v.load_permille = msg.load
        v.battery_remaining_pct = msg.battery_remaining
        v.battery_voltage_v = msg.voltage_battery * 1e-3 if msg.voltage_battery != 0xFFFF else math.nan

    def _extended_sys_state(self, v: VehicleState, msg, now_s: float) -> None:
        v.landed_state = msg.landed_state

    def _sim_state(self, v: VehicleState, msg, now_s: float) -> None:
        v.sim_state_digest.update(msg.get_payload())
        v.sim_state_samples += 1
        point = GeoPoint(msg.lat_int * 1e-7, msg.lon_int * 1e-7, msg.alt)
        v.truth_position_ned_m = geodetic_to_ned(point, self.origin)
        v.truth_velocity_ned_mps = np.array((msg.vn, msg.ve, msg.vd))
        v.truth_time_s = now_s

    def _named_value_int(self, v: VehicleState, msg, now_s: float) -> None:
        if _text(msg.name) == "CTRL_SAT":
            v.controller_saturated_axes = int(msg.value)

    def _named_value_float(self, v: VehicleState, msg, now_s: float) -> None:
        if _text(msg.name) == "NN_WNORM":
            v.controller_nn_weight_norm = float(msg.value)

    def _debug_vect(self, v: VehicleState, msg, now_s: float) -> None:
        if _text(msg.name) == "PCH_HEDGE":
            v.controller_hedge_radps2 = (msg.x, msg.y, msg.z)

    def _statustext(self, v: VehicleState, msg, now_s: float) -> None:
        v.status_texts.append((now_s, msg.severity, _text(msg.text)))


def _text(field) -> str:
    """A MAVLink char[] field as text (pymavlink gives str or bytes), without its NUL padding."""
    text = field if isinstance(field, str) else field.decode("utf-8", "replace")
    return text.rstrip("\x00")


_HANDLERS = {
    "HEARTBEAT": Fleet._heartbeat,
    "HOME_POSITION": Fleet._home,
    "LOCAL_POSITION_NED": Fleet._local_position,
    "ATTITUDE": Fleet._attitude,
    "SYS_STATUS": Fleet._sys_status,
    "EXTENDED_SYS_STATE": Fleet._extended_sys_state,
    "SIM_STATE": Fleet._sim_state,
    "STATUSTEXT": Fleet._statustext,
    "NAMED_VALUE_INT": Fleet._named_value_int,
    "NAMED_VALUE_FLOAT": Fleet._named_value_float,
    "DEBUG_VECT": Fleet._debug_vect,
}

# What the ground station decodes at all (Fleet.update's handlers, plus the replies the links
# wait for); the rest of a vehicle's streams goes to the tlog only.
MESSAGE_IDS_USED = frozenset(
    getattr(MAV, f"MAVLINK_MSG_ID_{name}") for name in (*_HANDLERS, "COMMAND_ACK", "PARAM_VALUE")
)
# Of these the fleet keeps only the newest: in a bundle of several, only the last is decoded.
MESSAGE_IDS_LATEST_ONLY = frozenset(
    (
        MAV.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
        MAV.MAVLINK_MSG_ID_ATTITUDE,
        MAV.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    )
)
