"""Telemetry the vehicle streams, and the encoders of every message it can send.

Rates are on simulated time. Defaults sit between PX4's GCS and onboard stream sets
(performance_anchors.md): enough for a 10-20 Hz planner, cheap enough for fleets at speed-up.
Clients change them with SET_MESSAGE_INTERVAL and fetch one-offs with REQUEST_MESSAGE.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavproto import fastcodec
from mavproto.codec import MAV
from mavproto.modes import FlightMode
from mavproto.setpoints import type_mask_for
from sitl.autopilot.commander import Autopilot
from sitl.mavlink.imu_message import highres_imu_fields
from vehicles.frames import euler_from_quat, ned_to_geodetic

UINT16_MAX = 65535
INT16_MAX = 32767

# MAV_SYS_STATUS_SENSOR bits the vehicle has.
SENSOR_GYRO, SENSOR_ACCEL, SENSOR_MAG, SENSOR_BARO, SENSOR_GPS = 1, 2, 4, 8, 32
CONTROL_BITS = 1024 | 2048 | 4096 | 8192 | 16384 | 32768  # rate, attitude, yaw, z, xy, motors
SENSOR_AHRS = 2097152
PREARM_CHECK = 0x10000000
SENSORS_PRESENT = (
    SENSOR_GYRO | SENSOR_ACCEL | SENSOR_MAG | SENSOR_BARO | SENSOR_GPS | CONTROL_BITS | SENSOR_AHRS
)

SENSOR_GEOFENCE = 1048576
SENSOR_BATTERY = 33554432

# MAV_PROTOCOL_CAPABILITY: exactly what is implemented; the parameter encoding is the dialect's.
CAPABILITIES = (
    MAV.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | MAV.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | MAV.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    | MAV.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | MAV.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | MAV.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
PARAM_ENCODING_CAPABILITY = {
    "bytewise": MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
    "c_cast": MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
}
FLIGHT_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 255  # 0.1.0 release (PX4 layout)

DEFAULT_RATES_HZ = {
    MAV.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    MAV.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    MAV.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    MAV.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    MAV.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    MAV.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 20.0,
    MAV.MAVLINK_MSG_ID_ATTITUDE: 20.0,
    MAV.MAVLINK_MSG_ID_SIM_STATE: 10.0,
    MAV.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 4.0,
    MAV.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    MAV.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    MAV.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    MAV.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    MAV.MAVLINK_MSG_ID_NAMED_VALUE_INT: 10.0,  # CTRL_SAT: the onboard controller's saturated axes
    MAV.MAVLINK_MSG_ID_DEBUG_VECT: 10.0,  # PCH_HEDGE: its pseudo-control hedge
    MAV.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 10.0,  # NN_WNORM: nn_adaptive's largest NN weight norm
}
# PX4 streams HOME_POSITION at 0.5 Hz on its normal (GCS/API) link (mavlink_main.cpp's stream
# list), so a MAVSDK `telemetry.home()` subscription started late still yields. ArduPilot sends
# it when home is set and on request only (GCS_MAVLINK::send_home_position callers).
PX4_EXTRA_RATES_HZ = {MAV.MAVLINK_MSG_ID_HOME_POSITION: 0.5}


def default_rates_hz(dialect: str) -> dict[int, float]:
    """The streams a vehicle of `dialect` sends without being asked."""
    rates = dict(DEFAULT_RATES_HZ)
    if dialect == "px4":
        rates.update(PX4_EXTRA_RATES_HZ)
    return rates


def _base_mode(ap: Autopilot) -> int:
    base = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV.MAV_MODE_FLAG_STABILIZE_ENABLED
    base |= MAV.MAV_MODE_FLAG_GUIDED_ENABLED | MAV.MAV_MODE_FLAG_AUTO_ENABLED
    if ap.armed:
        base |= MAV.MAV_MODE_FLAG_SAFETY_ARMED
    return base


def _finite_or_zero(x: float) -> float:
    return x if math.isfinite(x) else 0.0


class TelemetryEncoder:
    """Builds each message from the autopilot's current state."""

    def __init__(self, mav, autopilot: Autopilot) -> None:
        self.mav = mav
        self.ap = autopilot
        self.load_permille = 0
        # Bad-input counters the process fills in, reported in SYS_STATUS (see sys_status).
        self.error_counts = ErrorCounts()
        self._encoders = {
            MAV.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            MAV.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            MAV.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            MAV.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            MAV.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            MAV.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            MAV.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            MAV.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
            MAV.MAVLINK_MSG_ID_SIM_STATE: self.sim_state,
            MAV.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: self.position_target_local_ned,
            MAV.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
            MAV.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            MAV.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            MAV.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            MAV.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            MAV.MAVLINK_MSG_ID_NAMED_VALUE_INT: self.control_saturation,
            MAV.MAVLINK_MSG_ID_DEBUG_VECT: self.control_hedge,
            MAV.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: self.nn_weight_norm,
            MAV.MAVLINK_MSG_ID_HIGHRES_IMU: self.highres_imu,
        }
        self._fast = {
            MAV.MAVLINK_MSG_ID_LOCAL_POSITION_NED: (
                MAV.MAVLink_local_position_ned_message,
                self._local_position_ned,
            ),
            MAV.MAVLINK_MSG_ID_ATTITUDE: (MAV.MAVLink_attitude_message, self._attitude),
            MAV.MAVLINK_MSG_ID_SIM_STATE: (MAV.MAVLink_sim_state_message, self._sim_state),
        }
        self.mission_server = None  # sitl.mavlink.mission_protocol.MissionServer, set by the process
        self.boot_unix_us = 0  # wall time at boot; SYSTEM_TIME = boot + simulated time

    def can_encode(self, msg_id: int) -> bool:
        return msg_id in self._encoders

    def encode(self, msg_id: int) -> bytes | None:
        fast = self._fast.get(msg_id)
        if fast is not None:  # the streams sent most: fields straight into the frame
            cls, fields = fast
            return fastcodec.pack_fields(self.mav, cls, *fields())
        fn = self._encoders.get(msg_id)
        if fn is None:
            return None
        msg = fn()
        return None if msg is None else fastcodec.pack(self.mav, msg)

    @property
    def _time_boot_ms(self) -> int:
        return int(self.ap.t_s * 1000.0) & 0xFFFFFFFF

    # ------------------------------------------------------------------ messages
    def heartbeat(self):
        ap = self.ap
        status = MAV.MAV_STATE_ACTIVE if ap.armed else MAV.MAV_STATE_STANDBY
        return self.mav.heartbeat_encode(
            ap.airframe.mav_type, ap.codec.autopilot, _base_mode(ap), ap.custom_mode, status, 3
        )

    def sys_status(self):
        ap = self.ap
        present = SENSORS_PRESENT | SENSOR_BATTERY
        fence_on = ap.settings.fence.enabled and not ap.fence.empty
        if fence_on:
            present |= SENSOR_GEOFENCE
        health = present & ~SENSOR_GPS
        if ap.position_valid:
            health |= SENSOR_GPS
        if ap.battery.remaining <= 0.0:
            health &= ~SENSOR_BATTERY
        if ap.fence_breached:
            health &= ~SENSOR_GEOFENCE
        if ap.armed or not ap.prearm_problem():
            health |= PREARM_CHECK
        batt = ap.battery
        return self.mav.sys_status_encode(
            present,
            present,
            health,
            self.load_permille,
            min(UINT16_MAX - 1, int(batt.voltage_v * 1000.0)),
            min(32767, int(batt.current_a * 100.0)),
            max(0, min(100, int(round(batt.remaining * 100.0)))),
            0,
            *self.error_counts.as_sys_status(),
        )

    def battery_status(self):
        batt = self.ap.battery
        cells = self.ap.settings.battery.cells
        cell_mv = min(UINT16_MAX - 1, int(batt.voltage_v / cells * 1000.0))
        voltages = [cell_mv] * min(cells, 10) + [UINT16_MAX] * (10 - min(cells, 10))
        level = self.ap.battery_level
        charge_state = (
            MAV.MAV_BATTERY_CHARGE_STATE_OK,
            MAV.MAV_BATTERY_CHARGE_STATE_LOW,
            MAV.MAV_BATTERY_CHARGE_STATE_CRITICAL,
            MAV.MAV_BATTERY_CHARGE_STATE_EMERGENCY,
        )[level]
        return self.mav.battery_status_encode(
            0,
            MAV.MAV_BATTERY_FUNCTION_ALL,
            MAV.MAV_BATTERY_TYPE_LIPO,
            INT16_MAX,  # temperature unknown
            voltages,
            min(32767, int(batt.current_a * 100.0)),
            int(batt.consumed_mah),
            int(batt.consumed_energy_j / 100.0),  # hJ
            max(0, min(100, int(round(batt.remaining * 100.0)))),
            0,
            charge_state,
            [0, 0, 0, 0],
            MAV.MAV_BATTERY_MODE_UNKNOWN,
            0,
        )

    def vfr_hud(self):
        ap = self.ap
        est = ap.sim.estimate()
        vn, ve, vd = est.velocity_ned_mps
        yaw = euler_from_quat(est.attitude_q)[2]
        geo = self._geodetic(est.position_ned_m)
        return self.mav.vfr_hud_encode(
            ap.airframe.airspeed_mps,
            math.hypot(vn, ve),
            int(round(math.degrees(yaw))) % 360,
            int(round(ap.airframe.throttle_fraction * 100.0)) if ap.armed else 0,
            geo.alt_m,
            -vd,
        )

    def system_time(self):
        return self.mav.system_time_encode(self.boot_unix_us + int(self.ap.t_s * 1e6), self._time_boot_ms)

    def mission_current(self):
        if self.mission_server is None:
            return None
        ap = self.ap
        return self.mission_server.mission_current_msg(ap.mission_state, int(ap.mode is FlightMode.MISSION))

    def _geodetic(self, position_ned_m):
        return ned_to_geodetic(position_ned_m, self.ap.home)

    def global_position_int(self):
        ap = self.ap
        est = ap.sim.estimate()
        geo = self._geodetic(est.position_ned_m)
        vn, ve, vd = est.velocity_ned_mps
        yaw = euler_from_quat(est.attitude_q)[2]
        hdg = int(round(math.degrees(yaw) * 100.0)) % 36000
        return self.mav.global_position_int_encode(
            self._time_boot_ms,
            int(round(geo.lat_deg * 1e7)),
            int(round(geo.lon_deg * 1e7)),
            int(round(geo.alt_m * 1000.0)),
            int(round(-est.position_ned_m[2] * 1000.0)),
            _clamp16(vn * 100.0),
            _clamp16(ve * 100.0),
            _clamp16(vd * 100.0),
            hdg,
        )

    def local_position_ned(self):
        return self.mav.local_position_ned_encode(*self._local_position_ned())

    def _local_position_ned(self) -> tuple:
        est = self.ap.sim.estimate()
        x, y, z = est.position_ned_m
        vx, vy, vz = est.velocity_ned_mps
        return self._time_boot_ms, x, y, z, vx, vy, vz

    def attitude(self):
        return self.mav.attitude_encode(*self._attitude())

    def _attitude(self) -> tuple:
        s = self.ap.sim.state
        roll, pitch, yaw = euler_from_quat(s.attitude_q)
        p, q, r = s.body_rates_radps
        return self._time_boot_ms, roll, pitch, yaw, p, q, r

    def attitude_quaternion(self):
        """On request or SET_MESSAGE_INTERVAL only (MAVSDK's attitude_quaternion telemetry)."""
        s = self.ap.sim.state
        w, x, y, z = s.attitude_q
        p, q, r = s.body_rates_radps
        return self.mav.attitude_quaternion_encode(self._time_boot_ms, w, x, y, z, p, q, r, [0.0] * 4)

    def gps_raw_int(self):
        ap = self.ap
        spec = ap.sim.gps_spec
        fix = ap.position_valid
        raw = ap.sim.latest_gps_fix()  # the receiver's own fix, not the filtered estimate
        geo = self._geodetic(raw.position_ned_m)
        vn, ve, _ = raw.velocity_ned_mps
        speed = math.hypot(vn, ve)
        cog = int(round(math.degrees(math.atan2(ve, vn)) * 100.0)) % 36000 if speed > 0.2 else UINT16_MAX
        eph = min(UINT16_MAX - 1, int(max(spec.horizontal_sigma_m, 0.01) * 100))
        epv = min(UINT16_MAX - 1, int(max(spec.vertical_sigma_m, 0.01) * 100))
        return self.mav.gps_raw_int_encode(
            int(ap.t_s * 1e6),
            MAV.GPS_FIX_TYPE_3D_FIX if fix else MAV.GPS_FIX_TYPE_NO_FIX,
            int(round(geo.lat_deg * 1e7)) if fix else 0,
            int(round(geo.lon_deg * 1e7)) if fix else 0,
            int(round(geo.alt_m * 1000.0)) if fix else 0,
            eph,
            epv,
            min(UINT16_MAX - 1, int(speed * 100.0)),
            cog,
            12 if fix else 0,
            int(round(geo.alt_m * 1000.0)) if fix else 0,
            int(spec.horizontal_sigma_m * 1000),
            int(spec.vertical_sigma_m * 1000),
            int(spec.velocity_sigma_mps * 1000),
            0,
            0,
        )

    def extended_sys_state(self):
        return self.mav.extended_sys_state_encode(MAV.MAV_VTOL_STATE_UNDEFINED, int(self.ap.landed_state))

    def control_saturation(self):
        """NAMED_VALUE_INT "CTRL_SAT": bits of the axes the mixer saturated since the last one
        (1 collective thrust, 2 roll, 4 pitch, 8 yaw; vehicles/control/pid.py SAT_*)."""
        report = getattr(self.ap.sim, "control_report", None)
        if report is None:
            return None  # a plane: its loops report no saturation
        return self.mav.named_value_int_encode(self._time_boot_ms, b"CTRL_SAT", report.take_saturated_axes())

    def control_hedge(self):
        """DEBUG_VECT "PCH_HEDGE": mean pseudo-control hedge (rad/s^2 about roll, pitch, yaw)
        since the last one: the angular acceleration asked for and lost to saturation. Only the
        nn_adaptive controller hedges; the others report zeros."""
        report = getattr(self.ap.sim, "control_report", None)
        if report is None:
            return None
        x, y, z = report.take_mean_hedge_radps2()
        return self.mav.debug_vect_encode(b"PCH_HEDGE", self._time_boot_ms * 1000, x, y, z)

    def nn_weight_norm(self):
        """NAMED_VALUE_FLOAT "NN_WNORM": the largest of the attitude channels' NN weight norms
        ||(V, W)|| (nn_adaptive only; Zhao 2012 Fig. 6.11 shows them bounded). None otherwise."""
        norms = getattr(getattr(self.ap.airframe, "controller", None), "weight_norms", None)
        if norms is None:
            return None
        return self.mav.named_value_float_encode(self._time_boot_ms, b"NN_WNORM", max(norms()))

    def sim_state(self):
        """Ground truth (position, velocity, attitude) for metrics: SIM_STATE is the standard
        message for "the simulation's state", distinct from what the vehicle estimates."""
        return self.mav.sim_state_encode(*self._sim_state())

    def _sim_state(self) -> tuple:
        ap = self.ap
        s = ap.sim.state
        geo = self._geodetic(s.position_ned_m)
        roll, pitch, yaw = euler_from_quat(s.attitude_q)
        p, q, r = s.body_rates_radps
        an, ae, ad = s.acceleration_ned_mps2
        spec = ap.sim.gps_spec
        return (
            s.attitude_q[0],
            s.attitude_q[1],
            s.attitude_q[2],
            s.attitude_q[3],
            roll,
            pitch,
            yaw,
            an,
            ae,
            ad - 9.81,
            p,
            q,
            r,
            geo.lat_deg,
            geo.lon_deg,
            geo.alt_m,
            spec.horizontal_sigma_m,
            spec.vertical_sigma_m,
            s.velocity_ned_mps[0],
            s.velocity_ned_mps[1],
            s.velocity_ned_mps[2],
            int(round(geo.lat_deg * 1e7)),
            int(round(geo.lon_deg * 1e7)),
        )

    def position_target_local_ned(self):
        sp = self.ap.active_setpoint
        if sp is None:
            return None
        fin = math.isfinite
        mask = type_mask_for(
            all(fin(v) for v in sp.position_ned_m),
            all(fin(v) for v in sp.velocity_ned_mps),
            all(fin(v) for v in sp.acceleration_ned_mps2),
            fin(sp.yaw_rad),
            fin(sp.yaw_rate_radps),
        )
        p, v, a = sp.position_ned_m, sp.velocity_ned_mps, sp.acceleration_ned_mps2
        z = _finite_or_zero
        return self.mav.position_target_local_ned_encode(
            self._time_boot_ms,
            MAV.MAV_FRAME_LOCAL_NED,
            mask,
            z(p[0]),
            z(p[1]),
            z(p[2]),
            z(v[0]),
            z(v[1]),
            z(v[2]),
            z(a[0]),
            z(a[1]),
            z(a[2]),
            z(sp.yaw_rad),
            z(sp.yaw_rate_radps),
        )

    def highres_imu(self):
        """On request or SET_MESSAGE_INTERVAL only (sitl/mavlink/imu_message.py)."""
        ap = self.ap
        alt = self._geodetic(ap.sim.state.position_ned_m).alt_m
        return self.mav.highres_imu_encode(*highres_imu_fields(ap.sim, int(ap.t_s * 1e6), alt))

    def home_position(self):
        if not self.ap.position_valid:
            return None  # home is set with the first position fix (the stream starts then)
        h = self.ap.home
        return self.mav.home_position_encode(
            int(round(h.lat_deg * 1e7)),
            int(round(h.lon_deg * 1e7)),
            int(round(h.alt_m * 1000.0)),
            0.0,
            0.0,
            0.0,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
            int(self.ap.t_s * 1e6),
        )

    def autopilot_version(self):
        uid = 0x5349544C00000000 | self.ap.sysid  # "SITL" + sysid: unique per vehicle
        return self.mav.autopilot_version_encode(
            CAPABILITIES | PARAM_ENCODING_CAPABILITY[self.ap.params.encoding],
            FLIGHT_SW_VERSION,
            0,
            0,
            0,
            [0] * 8,
            [0] * 8,
            [0] * 8,
            0,
            0,
            uid,
            [0] * 18,
        )

    def statustext(self, severity: int, text: str, chunk_id: int) -> list[bytes]:
        """STATUSTEXT, split in 50-byte chunks sharing an id when longer (MAVLink 2 rule)."""
        data = text.encode("utf-8", "replace")
        if len(data) <= 50:
            return [fastcodec.pack(self.mav, self.mav.statustext_encode(severity, data, 0, 0))]
        chunks = [data[i : i + 50] for i in range(0, len(data), 50)]
        return [
            fastcodec.pack(self.mav, self.mav.statustext_encode(severity, c, chunk_id, n))
            for n, c in enumerate(chunks)
        ]


@dataclass(slots=True)
class ErrorCounts:
    """What the vehicle refused, so a user can see it: SYS_STATUS errors_comm holds the invalid
    frames, errors_count1 the refused setpoints, errors_count2 the messages addressed to another
    system, errors_count3 the internal errors while handling a message, errors_count4 the frames
    refused by signing (unsigned, bad signature, replayed) and commands refused as broadcasts."""

    invalid_frames: int = 0
    rejected_setpoints: int = 0
    foreign_messages: int = 0
    internal_errors: int = 0
    signing_refused: int = 0
    broadcast_refused: int = 0

    def as_sys_status(self) -> tuple[int, int, int, int, int]:
        counts = (
            self.invalid_frames,
            self.rejected_setpoints,
            self.foreign_messages,
            self.internal_errors,
            self.signing_refused + self.broadcast_refused,
        )
        return tuple(min(n, UINT16_MAX) for n in counts)  # type: ignore[return-value]


def _clamp16(x: float) -> int:
    return max(-32768, min(32767, int(round(x))))


class StreamScheduler:
    """Which streamed messages are due, on simulated time."""

    def __init__(self, rates_hz: dict[int, float] | None = None) -> None:
        self._defaults = dict(rates_hz or DEFAULT_RATES_HZ)
        self._interval_s = {k: 1.0 / v for k, v in self._defaults.items() if v > 0}
        self._next_s = dict.fromkeys(self._interval_s, 0.0)

    def set_interval(self, msg_id: int, interval_us: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics: -1 stops, 0 restores the default."""
        if interval_us < 0:
            self._interval_s.pop(msg_id, None)
            self._next_s.pop(msg_id, None)
            return
        if interval_us == 0:
            rate = self._defaults.get(msg_id, 0.0)
            if rate <= 0:
                self._interval_s.pop(msg_id, None)
                self._next_s.pop(msg_id, None)
                return
            interval_s = 1.0 / rate
        else:
            interval_s = interval_us * 1e-6
        self._interval_s[msg_id] = interval_s
        self._next_s[msg_id] = 0.0  # the new interval starts now, not after the old one

    def next_due_s(self) -> float:
        """When the next streamed message is due (inf: nothing streams)."""
        return min(self._next_s.values(), default=math.inf)

    def due(self, t_s: float) -> list[int]:
        out = []
        for msg_id, nxt in self._next_s.items():
            if t_s >= nxt:
                out.append(msg_id)
                interval = self._interval_s[msg_id]
                # Keep phase; skip missed slots instead of bursting.
                nxt += interval
                if nxt <= t_s:
                    nxt = t_s + interval
                self._next_s[msg_id] = nxt
        return out
