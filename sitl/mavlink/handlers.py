"""The vehicle's side of the protocols: commands, setpoints, parameters, ping/timesync, missions.

`MessageHandler.handle(msg, reply)` acts on one valid message; `reply(bytes)` sends to the peer
that sent it. Messages addressed to another system (target_system not 0 and not ours) are
ignored, as PX4 and ArduPilot do. Every COMMAND_LONG/COMMAND_INT for us gets a COMMAND_ACK.

Broadcasts (target_system 0) that change the flight are refused: arming, disarming, takeoff,
landing, return, reposition, mission start, mode changes (COMMAND_* DENIED, SET_MODE's ACK
DENIED) and setpoints. Our choice, stricter than ArduPilot (whose routing delivers a broadcast
to the vehicle itself) and close to PX4's MAVLink receiver (which takes target 0 only for a few
information requests): a broadcast arm or setpoint would reach every vehicle of a fleet at once.
Information requests (REQUEST_MESSAGE, SET_MESSAGE_INTERVAL, ...) may still be broadcast.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from mavproto import fastcodec
from mavproto.codec import MAV
from mavproto.setpoints import (
    FORCE_SET,
    IGNORE_AX,
    IGNORE_AY,
    IGNORE_AZ,
    IGNORE_PX,
    IGNORE_PY,
    IGNORE_PZ,
    IGNORE_VX,
    IGNORE_VY,
    IGNORE_VZ,
    IGNORE_YAW,
    IGNORE_YAW_RATE,
    MAV_CMD_GUIDED_CHANGE_HEADING,
    MAV_CMD_GUIDED_CHANGE_SPEED,
)
from sitl.autopilot import commander as cmdr
from sitl.autopilot import orbit
from sitl.autopilot.attitude_orders import AttitudeOrders
from sitl.autopilot.commander import Autopilot
from sitl.autopilot.mission_items import LOCATION_ALT_MAX_M
from sitl.autopilot.params import ParamError, ParamTable
from sitl.autopilot.setpoint_limits import setpoint_problem
from sitl.mavlink.telemetry import StreamScheduler, TelemetryEncoder
from vehicles.control.setpoint import Setpoint
from vehicles.frames import GeoPoint, euler_from_quat, geodetic_to_ned, ned_to_geodetic

Reply = Callable[[bytes], None]
_POS_BITS = (IGNORE_PX, IGNORE_PY, IGNORE_PZ)
FORCE_DISARM_MAGIC = 21196
MAVLINK_IFLAG_SIGNED = 0x01
_TIMESYNC_HAS_TARGET = "target_system" in MAV.MAVLink_timesync_message.fieldnames
ADDRESSED_ONLY_COMMANDS = frozenset(
    (
        MAV.MAV_CMD_COMPONENT_ARM_DISARM,
        MAV.MAV_CMD_NAV_TAKEOFF,
        MAV.MAV_CMD_NAV_LAND,
        MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH,
        MAV.MAV_CMD_DO_REPOSITION,
        MAV.MAV_CMD_DO_ORBIT,
        MAV.MAV_CMD_DO_CHANGE_SPEED,
        MAV.MAV_CMD_MISSION_START,
        MAV.MAV_CMD_DO_SET_MISSION_CURRENT,
        MAV.MAV_CMD_DO_SET_MODE,
        MAV_CMD_GUIDED_CHANGE_HEADING,
        MAV_CMD_GUIDED_CHANGE_SPEED,
    )
)
ADDRESSED_ONLY_MESSAGES = frozenset(
    (
        "SET_MODE",
        "SET_POSITION_TARGET_LOCAL_NED",
        "SET_POSITION_TARGET_GLOBAL_INT",
        "SET_ATTITUDE_TARGET",
        "RC_CHANNELS_OVERRIDE",
    )
)


class MessageHandler:
    def __init__(
        self,
        mav,
        autopilot: Autopilot,
        params: ParamTable,
        telemetry: TelemetryEncoder,
        streams: StreamScheduler,
        compid: int = 1,
        missions=None,
    ) -> None:
        self.mav = mav
        self.ap = autopilot
        self.params = params
        self.telemetry = telemetry
        self.streams = streams
        self.compid = compid
        self._warned: set[str] = set()
        self.missions = missions  # sitl.mavlink.mission_protocol.MissionServer
        self.attitude_orders = AttitudeOrders(autopilot)
        self.signing = None  # sitl.mavlink.signing_state.VehicleSigning (set by the vehicle)
        self._dispatch = {
            "HEARTBEAT": self._heartbeat,
            "REQUEST_DATA_STREAM": self._request_data_stream,
            "COMMAND_LONG": self._command_long,
            "COMMAND_INT": self._command_int,
            "SET_MODE": self._set_mode_msg,
            "SET_POSITION_TARGET_LOCAL_NED": self._set_position_target_local,
            "SET_POSITION_TARGET_GLOBAL_INT": self._set_position_target_global,
            "SET_ATTITUDE_TARGET": self._set_attitude_target,
            "PARAM_REQUEST_LIST": self._param_request_list,
            "PARAM_REQUEST_READ": self._param_request_read,
            "PARAM_SET": self._param_set,
            "PING": self._ping,
            "TIMESYNC": self._timesync,
            "SETUP_SIGNING": self._setup_signing,
            "MANUAL_CONTROL": self._manual_control,
            "RC_CHANNELS_OVERRIDE": self._rc_channels_override,
        }
        for name in MISSION_MESSAGES:
            self._dispatch[name] = self._mission

    @property
    def sysid(self) -> int:
        return self.ap.sysid  # follows SYSID_THISMAV from the message after the change

    # ------------------------------------------------------------------ entry
    def handle(self, msg, reply: Reply) -> None:
        fn = self._dispatch.get(msg.get_type())
        if fn is None:
            return
        if msg.get_header().incompat_flags & MAVLINK_IFLAG_SIGNED and not (
            self.signing is not None and self.signing.enabled
        ):
            # No signing key here, so no signature can be checked: a library that does not
            # support signing must drop signed packets (mavlink.io message signing).
            self._warn_once("signed", "Signed MAVLink frames ignored: this vehicle has no signing key")
            return
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.sysid):
            self.telemetry.error_counts.foreign_messages += 1
            return
        if target == 0 and self._refuse_broadcast(msg, reply):
            return
        target_comp = getattr(msg, "target_component", 0)
        if target_comp not in (0, self.compid) and msg.get_type() != "SET_MODE":
            self.telemetry.error_counts.foreign_messages += 1
            return
        fn(msg, reply)

    def _refuse_broadcast(self, msg, reply: Reply) -> bool:
        """A flight-changing broadcast (see the module docstring): refuse it, ACK DENIED, say so once."""
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if msg.command not in ADDRESSED_ONLY_COMMANDS:
                return False
            self._ack(msg, msg.command, cmdr.DENIED, reply)
        elif kind == "SET_MODE":
            self._ack(msg, MAV.MAV_CMD_DO_SET_MODE, cmdr.DENIED, reply)
        elif kind not in ADDRESSED_ONLY_MESSAGES:
            return False
        self.telemetry.error_counts.broadcast_refused += 1
        self._warn_once(
            f"bcast{kind}",
            f"Broadcast {kind} refused: address sysid {self.sysid}",
        )
        return True

    def _setup_signing(self, msg, reply: Reply) -> None:
        if self.signing is None:
            self._warn_once("setupsig", "SETUP_SIGNING ignored: this vehicle has no signing support")
            return
        if msg.target_system != self.sysid:
            self._warn_once("setupsig0", "SETUP_SIGNING refused: it must name this vehicle's sysid")
            return
        self.signing.handle_setup(msg, bool(msg.get_header().incompat_flags & MAVLINK_IFLAG_SIGNED))

    def _warn_once(self, key: str, text: str) -> None:
        """A STATUSTEXT for a recurring bad input, once per kind (a 20 Hz stream must not flood)."""
        if key not in self._warned:
            self._warned.add(key)
            self.ap.say(cmdr.SEV_WARNING, text)

    # ------------------------------------------------------------------ commands
    def _ack(self, msg, command: int, result: int, reply: Reply) -> None:
        ack = self.mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        reply(fastcodec.pack(self.mav, ack))

    def _command_long(self, msg, reply: Reply) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        result, followups = self._run_command(msg.command, p, frame=None, reply=reply)
        self._ack(msg, msg.command, result, reply)
        for send in followups:
            send()

    def _command_int(self, msg, reply: Reply) -> None:
        # x, y carry lat/lon in degE7 for global frames; z is a float.
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
        result, followups = self._run_command(msg.command, p, frame=msg.frame, reply=reply)
        self._ack(msg, msg.command, result, reply)
        for send in followups:
            send()

    def _run_command(self, command: int, p, frame, reply: Reply):
        """Returns (MAV_RESULT, [callables sending the follow-up messages after the ACK])."""
        ap = self.ap
        followups: list = []
        if command == MAV.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1.0:
                return ap.arm(), followups
            if p[0] == 0.0:
                return ap.disarm(force=p[1] == FORCE_DISARM_MAGIC), followups
            ap.say(cmdr.SEV_ERROR, f"Arm/disarm denied: param1 must be 0 or 1, got {p[0]}")
            return cmdr.DENIED, followups
        if command == MAV.MAV_CMD_NAV_TAKEOFF:
            alt = p[6]
            relative = frame in (MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
            # PX4 reads COMMAND_LONG's param7 as AMSL; ArduPilot as metres above home.
            if frame is None and ap.dialect == "ardupilot":
                relative = True
            if relative and math.isfinite(alt):
                alt = alt + ap.home.alt_m if alt > 0 else math.nan
            return ap.takeoff(alt), followups
        if command == MAV.MAV_CMD_NAV_LAND:
            return ap.land(), followups
        if command == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ap.return_to_launch(), followups
        if command == MAV.MAV_CMD_DO_REPOSITION:
            return self._reposition(p, frame), followups
        if command == MAV.MAV_CMD_DO_ORBIT and ap.settings.orbit_radius_max_m > 0:
            return self._do_orbit(p, frame), followups
        if command == MAV.MAV_CMD_DO_CHANGE_SPEED:
            result = ap.change_speed(p[1])
            if result == cmdr.ACCEPTED:
                self.attitude_orders.change_speed()
            return result, followups
        if command == MAV_CMD_GUIDED_CHANGE_HEADING and ap.dialect == "ardupilot":
            return self.attitude_orders.guided_change_heading(p[0], p[1]), followups
        if command == MAV_CMD_GUIDED_CHANGE_SPEED and ap.dialect == "ardupilot":
            return self.attitude_orders.guided_change_speed(p[0], p[1]), followups
        if command == MAV.MAV_CMD_MISSION_START:
            first = int(p[0]) if math.isfinite(p[0]) and p[0] > 0 else None
            return ap.start_mission(first), followups
        if command == MAV.MAV_CMD_DO_SET_MISSION_CURRENT:
            if not math.isfinite(p[0]) or not ap.set_mission_current(int(p[0])):
                ap.say(cmdr.SEV_ERROR, f"Set mission current denied: item {p[0]} does not exist")
                return cmdr.DENIED, followups
            return cmdr.ACCEPTED, followups
        if command == MAV.MAV_CMD_DO_SET_MODE:
            return self._do_set_mode(p[0], p[1], p[2]), followups
        if command == MAV.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id, interval = p[0], p[1]
            if not (math.isfinite(msg_id) and math.isfinite(interval)) or not self.telemetry.can_encode(
                int(msg_id)
            ):
                ap.say(cmdr.SEV_ERROR, f"SET_MESSAGE_INTERVAL denied: message id {msg_id} is not available")
                return cmdr.DENIED, followups
            self.streams.set_interval(int(msg_id), interval)
            return cmdr.ACCEPTED, followups
        if command == MAV.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(p[0], reply, followups), followups
        if command == MAV.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return self._request_message(MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION, reply, followups), followups
        if command == MAV.MAV_CMD_GET_HOME_POSITION:
            return self._request_message(MAV.MAVLINK_MSG_ID_HOME_POSITION, reply, followups), followups
        self._warn_once(f"cmd{command}", f"Command {command} is not supported by this vehicle")
        return cmdr.UNSUPPORTED, followups

    def _request_message(self, msg_id: float, reply: Reply, followups: list) -> int:
        if not math.isfinite(msg_id) or not self.telemetry.can_encode(int(msg_id)):
            self.ap.say(cmdr.SEV_ERROR, f"REQUEST_MESSAGE denied: message id {msg_id} is not available")
            return cmdr.DENIED
        if int(msg_id) == MAV.MAVLINK_MSG_ID_HOME_POSITION and not self.ap.position_valid:
            return cmdr.TEMPORARILY_REJECTED  # home is set with the first position fix
        data = self.telemetry.encode(int(msg_id))
        if data is None:
            return cmdr.TEMPORARILY_REJECTED
        followups.append(lambda: reply(data))
        return cmdr.ACCEPTED

    def _do_set_mode(self, base_mode: float, param2: float, param3: float) -> int:
        if not all(math.isfinite(v) for v in (base_mode, param2, param3)):
            self.ap.say(cmdr.SEV_ERROR, "Mode change denied: non-finite parameters")
            return cmdr.DENIED
        if not int(base_mode) & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.ap.say(cmdr.SEV_ERROR, "Mode change denied: only custom modes are supported")
            return cmdr.UNSUPPORTED
        return self._request_custom_mode(self.ap.codec.custom_mode_from_set_mode(param2, param3))

    def _request_custom_mode(self, custom_mode: int) -> int:
        codec = self.ap.codec
        mode = codec.mode_from_custom_mode(custom_mode)
        if mode is None:
            self.ap.say(cmdr.SEV_ERROR, f"Mode {codec.name(custom_mode)} is not implemented")
            return cmdr.UNSUPPORTED
        return self.ap.request_mode(mode)

    def _set_mode_msg(self, msg, reply: Reply) -> None:
        if not msg.base_mode & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.ap.say(cmdr.SEV_ERROR, f"SET_MODE denied: base mode {msg.base_mode} without custom mode")
            result = cmdr.UNSUPPORTED
        else:
            result = self._request_custom_mode(msg.custom_mode)
        self._ack(msg, MAV.MAV_CMD_DO_SET_MODE, result, reply)

    def _reposition(self, p, frame) -> int:
        """DO_REPOSITION: param1 speed (-1: unchanged), param2 flags (1: change mode), param4 yaw,
        x/y lat/lon (degrees in COMMAND_LONG, degE7 in COMMAND_INT), z altitude (frame; AMSL in
        COMMAND_LONG). NaN lat/lon or altitude keep the current one, as in PX4."""
        ap = self.ap
        speed, flags, lat, lon, alt = p[0], p[1], p[4], p[5], p[6]
        if frame is not None:
            lat, lon = lat * 1e-7, lon * 1e-7
        here = ap.sim.estimate().position_ned_m
        here_geo = ned_to_geodetic(here, ap.home)
        if math.isnan(lat) or math.isnan(lon) or (lat == 0 and lon == 0):
            lat, lon = here_geo.lat_deg, here_geo.lon_deg
        if math.isnan(alt):
            alt = here_geo.alt_m
        elif frame in (MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            alt += ap.home.alt_m
        if (
            not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(alt))
            or abs(lat) > 90
            or abs(lon) > 180
            or (ap.dialect == "ardupilot" and abs(p[6]) > LOCATION_ALT_MAX_M)  # ArduCopter denies these
        ):
            ap.say(cmdr.SEV_ERROR, "Reposition denied: position out of range")
            return cmdr.DENIED
        target = tuple(float(v) for v in geodetic_to_ned(GeoPoint(lat, lon, alt), ap.home))
        change_mode = math.isfinite(flags) and int(flags) & 1 == 1
        return ap.reposition(target, speed if math.isfinite(speed) else -1.0, change_mode)

    def _do_orbit(self, p, frame) -> int:
        """MAV_CMD_DO_ORBIT (PX4 multicopters): see sitl/autopilot/orbit.py for the parameters."""
        ap = self.ap
        last = ap.orbit
        radius = p[0] if math.isfinite(p[0]) else (last.radius_m if last else orbit.DEFAULT_RADIUS_M)
        clockwise = p[0] > 0 if math.isfinite(p[0]) else (last is None or last.speed_mps > 0)
        speed = p[1] if math.isfinite(p[1]) else (abs(last.speed_mps) if last else orbit.DEFAULT_SPEED_MPS)
        problem = orbit.orbit_problem(radius, speed, ap.settings.orbit_radius_max_m)
        if problem:
            ap.say(cmdr.SEV_ERROR, f"Orbit denied: {problem}")
            return cmdr.DENIED
        lat, lon, alt = p[4], p[5], p[6]
        if frame is not None:
            lat, lon = lat * 1e-7, lon * 1e-7
        here = ap.sim.estimate().position_ned_m
        center_n, center_e, down = here
        if math.isfinite(lat) and math.isfinite(lon) and not (lat == 0 and lon == 0):
            if abs(lat) > 90 or abs(lon) > 180:
                ap.say(cmdr.SEV_ERROR, "Orbit denied: centre out of range")
                return cmdr.DENIED
            ned = geodetic_to_ned(GeoPoint(lat, lon, ap.home.alt_m), ap.home)
            center_n, center_e = float(ned[0]), float(ned[1])
        if math.isfinite(alt):
            # AMSL whatever the frame, as PX4 reads it (MAVSDK's do_orbit sends an absolute altitude
            # in a COMMAND_INT left at its default GLOBAL_RELATIVE_ALT frame).
            down = -(alt - ap.home.alt_m)
        limits = ap.settings.limits
        speed = orbit.sanitized_speed_mps(
            abs(radius), speed, cmdr.CARROT_ACCEL_MPS2, limits.max_speed_xy_mps if limits else math.inf
        )
        yaw_mode = int(p[2]) if math.isfinite(p[2]) and 0 <= p[2] <= 4 else orbit.YAW_TO_CENTER
        yaw = euler_from_quat(ap.sim.state.attitude_q)[2]
        circle = orbit.Orbit(
            (center_n, center_e), down, abs(radius), speed if clockwise else -speed, yaw_mode, yaw
        )
        return ap.start_orbit(circle)

    # ------------------------------------------------------------------ setpoints
    def _set_position_target_local(self, msg, reply: Reply) -> None:
        frame = msg.coordinate_frame
        if frame not in (MAV.MAV_FRAME_LOCAL_NED, MAV.MAV_FRAME_BODY_NED):
            self.telemetry.error_counts.rejected_setpoints += 1
            self._warn_once(
                f"frame{frame}",
                f"Offboard setpoint ignored: frame {frame} unsupported (use LOCAL_NED or BODY_NED)",
            )
            return
        mask = msg.type_mask
        pos = tuple(math.nan if mask & b else float(v) for v, b in zip((msg.x, msg.y, msg.z), _POS_BITS))
        if frame == MAV.MAV_FRAME_BODY_NED and not all(math.isnan(v) for v in pos):
            self.telemetry.error_counts.rejected_setpoints += 1
            self._warn_once(
                "bodypos",
                "Offboard setpoint ignored: BODY_NED takes velocity/acceleration only, not position",
            )
            return
        sp = self._decode_setpoint(msg, pos)
        if sp is None:
            return
        if frame == MAV.MAV_FRAME_BODY_NED:
            sp = _rotate_heading_frame(sp, euler_from_quat(self.ap.sim.state.attitude_q)[2])
        self.ap.set_offboard_setpoint(sp)

    def _set_position_target_global(self, msg, reply: Reply) -> None:
        frame = msg.coordinate_frame
        if frame not in (MAV.MAV_FRAME_GLOBAL_INT, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            self.telemetry.error_counts.rejected_setpoints += 1
            self._warn_once(
                f"gframe{frame}",
                f"Global setpoint ignored: frame {frame} unsupported "
                "(use GLOBAL_INT or GLOBAL_RELATIVE_ALT_INT)",
            )
            return
        mask = msg.type_mask
        pos = (math.nan, math.nan, math.nan)
        if not mask & (IGNORE_PX | IGNORE_PY | IGNORE_PZ):
            alt = msg.alt + (self.ap.home.alt_m if frame == MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT else 0.0)
            if not math.isfinite(alt) or abs(msg.lat_int) > 900_000_000 or abs(msg.lon_int) > 1_800_000_000:
                self.telemetry.error_counts.rejected_setpoints += 1
                self._warn_once("gbad", "Global setpoint ignored: position out of range")
                return
            pos = tuple(
                float(v)
                for v in geodetic_to_ned(GeoPoint(msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt), self.ap.home)
            )
        sp = self._decode_setpoint(msg, pos)
        if sp is not None:
            self.ap.set_offboard_setpoint(sp)

    def _set_attitude_target(self, msg, reply: Reply) -> None:
        """A plane's pitch / heading orders (sitl/autopilot/attitude_orders.py), a multicopter's
        attitude + thrust (sitl/autopilot/quad_attitude.py)."""
        refused, notes = self.attitude_orders.attitude_target(msg.q, msg.type_mask, msg.thrust)
        if refused is not None:
            self.telemetry.error_counts.rejected_setpoints += 1
            self._warn_once(f"att:{refused}", f"Attitude target ignored: {refused}")
        for note in notes:
            self._warn_once(f"att:{note}", f"Attitude target: {note}")

    def _manual_control(self, msg, reply: Reply) -> None:
        """A joystick (sitl/autopilot/sticks.py): x pitch, y roll, z throttle, r yaw."""
        if msg.target != self.sysid:
            return  # MANUAL_CONTROL names its vehicle in `target`
        self.ap.sticks.from_manual_control(msg.x, msg.y, msg.z, msg.r, self.ap.t_s)
        self.ap.note_sticks()

    def _rc_channels_override(self, msg, reply: Reply) -> None:
        """ArduPilot's RC overrides (channels 1-4: roll, pitch, throttle, yaw); PX4 ignores them."""
        if self.ap.dialect != "ardupilot":
            self._warn_once("rcov", "RC_CHANNELS_OVERRIDE ignored: PX4 takes MANUAL_CONTROL")
            return
        channels = (msg.chan1_raw, msg.chan2_raw, msg.chan3_raw, msg.chan4_raw)
        self.ap.sticks.from_rc_override(channels, self.ap.t_s)
        self.ap.note_sticks()

    def _decode_setpoint(self, msg, pos) -> Setpoint | None:
        """Setpoint from the masked fields; `pos` already has NaN where the mask ignores it."""
        mask = msg.type_mask
        if mask & FORCE_SET:
            self.telemetry.error_counts.rejected_setpoints += 1
            self._warn_once("force", "Offboard setpoint ignored: force setpoints are not supported")
            return None

        def pick(values, bits):
            return tuple(math.nan if mask & b else float(v) for v, b in zip(values, bits))

        vel = pick((msg.vx, msg.vy, msg.vz), (IGNORE_VX, IGNORE_VY, IGNORE_VZ))
        acc = pick((msg.afx, msg.afy, msg.afz), (IGNORE_AX, IGNORE_AY, IGNORE_AZ))
        yaw = math.nan if mask & IGNORE_YAW else float(msg.yaw)
        yaw_rate = math.nan if mask & IGNORE_YAW_RATE else float(msg.yaw_rate)
        used = [v for v, b in zip(pos, _POS_BITS) if not mask & b]
        used += [
            v
            for v, b in zip(vel + acc, (IGNORE_VX, IGNORE_VY, IGNORE_VZ, IGNORE_AX, IGNORE_AY, IGNORE_AZ))
            if not mask & b
        ]
        used += [v for v, b in ((yaw, IGNORE_YAW), (yaw_rate, IGNORE_YAW_RATE)) if not mask & b]
        if not all(math.isfinite(v) for v in used):
            self.telemetry.error_counts.rejected_setpoints += 1
            self._warn_once("nan", "Offboard setpoint ignored: a used field is NaN or infinite")
            return None
        out_of_range = setpoint_problem(pos, vel, acc, yaw_rate)  # NaN (ignored) fields compare False
        if out_of_range is not None:
            self.telemetry.error_counts.rejected_setpoints += 1
            self._warn_once(
                f"range:{out_of_range.split(' ', 2)[:2]}", f"Offboard setpoint ignored: {out_of_range}"
            )
            return None
        sp = Setpoint(pos, vel, acc, yaw, yaw_rate)
        if not sp.is_trackable():
            self.telemetry.error_counts.rejected_setpoints += 1
            self._warn_once(
                "mask",
                f"Offboard setpoint ignored: type_mask {mask} leaves an axis without position, "
                "velocity or acceleration",
            )
            return None
        return sp

    # ------------------------------------------------------------------ params
    def _param_value(self, name: str):
        d = self.params.definition(name)
        value = self.mav.param_value_encode(
            name.encode(),
            self.params.encode(name),
            d.param_type,
            len(self.params),
            self.params.index_of(name),
        )
        return fastcodec.pack(self.mav, value)

    def _param_request_list(self, msg, reply: Reply) -> None:
        for name in self.params.names():
            reply(self._param_value(name))

    def _param_request_read(self, msg, reply: Reply) -> None:
        name = _param_name(msg.param_id) if msg.param_index < 0 else self.params.name_at(msg.param_index)
        if name is None or self.params.definition(name) is None:
            self._warn_once(
                f"pr{msg.param_id}{msg.param_index}",
                f"Parameter {_param_name(msg.param_id) or msg.param_index} does not exist",
            )
            return
        reply(self._param_value(name))

    def _param_set(self, msg, reply: Reply) -> None:
        name = _param_name(msg.param_id)
        d = self.params.definition(name)
        if d is None:
            self.ap.say(cmdr.SEV_ERROR, f"PARAM_SET rejected: unknown parameter {name!r}")
            return
        try:
            self.params.set(name, self.params.decode(name, msg.param_value))
        except ParamError as err:
            self.ap.say(cmdr.SEV_ERROR, f"PARAM_SET rejected: {err}")
        # The echo is the acknowledgement; after a rejection it carries the unchanged value.
        reply(self._param_value(name))
        # SYSID_THISMAV: every message after the echo is sent from, and answered for, the new id.
        self.mav.srcSystem = self.ap.sysid

    # ------------------------------------------------------------------ misc
    def _ping(self, msg, reply: Reply) -> None:
        if msg.target_system == 0:
            pong = self.mav.ping_encode(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent())
            reply(fastcodec.pack(self.mav, pong))

    def _timesync(self, msg, reply: Reply) -> None:
        if msg.tc1 == 0:
            now_ns = int(self.ap.t_s * 1e9)
            # TIMESYNC's target_system/component are a newer extension some pymavlink releases lack.
            to = (msg.get_srcSystem(), msg.get_srcComponent()) if _TIMESYNC_HAS_TARGET else ()
            out = self.mav.timesync_encode(now_ns, msg.ts1, *to)
            reply(fastcodec.pack(self.mav, out))

    def _mission(self, msg, reply: Reply) -> None:
        if self.missions is None or not self.missions.handle(msg, reply):
            self._warn_once(f"mis{msg.get_type()}", f"{msg.get_type()} ignored")

    def _heartbeat(self, msg, reply: Reply) -> None:
        self.ap.note_heartbeat(msg.get_srcSystem(), msg.type)

    def _request_data_stream(self, msg, reply: Reply) -> None:
        """REQUEST_DATA_STREAM (MAVProxy, Mission Planner): set the rate of a stream group."""
        ids = DATA_STREAMS.get(msg.req_stream_id)
        if ids is None:
            self._warn_once(f"ds{msg.req_stream_id}", f"Data stream {msg.req_stream_id} is unknown")
            return
        for msg_id in ids:
            if msg.start_stop == 0 or msg.req_message_rate == 0:
                self.streams.set_interval(msg_id, -1)
            else:
                self.streams.set_interval(msg_id, 1e6 / msg.req_message_rate)


# MAV_DATA_STREAM groups (ArduPilot's GCS_MAVLINK stream sets, restricted to what we send).
_RAW_SENSORS = (MAV.MAVLINK_MSG_ID_GPS_RAW_INT,)
_EXTENDED_STATUS = (
    MAV.MAVLINK_MSG_ID_SYS_STATUS,
    MAV.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    MAV.MAVLINK_MSG_ID_BATTERY_STATUS,
    MAV.MAVLINK_MSG_ID_MISSION_CURRENT,
    MAV.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
    MAV.MAVLINK_MSG_ID_SYSTEM_TIME,
)
_POSITION = (MAV.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, MAV.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
_EXTRA1 = (MAV.MAVLINK_MSG_ID_ATTITUDE, MAV.MAVLINK_MSG_ID_SIM_STATE)
_EXTRA2 = (MAV.MAVLINK_MSG_ID_VFR_HUD,)
DATA_STREAMS = {
    MAV.MAV_DATA_STREAM_ALL: _RAW_SENSORS + _EXTENDED_STATUS + _POSITION + _EXTRA1 + _EXTRA2,
    MAV.MAV_DATA_STREAM_RAW_SENSORS: _RAW_SENSORS,
    MAV.MAV_DATA_STREAM_EXTENDED_STATUS: _EXTENDED_STATUS,
    MAV.MAV_DATA_STREAM_RC_CHANNELS: (),
    MAV.MAV_DATA_STREAM_RAW_CONTROLLER: (),
    MAV.MAV_DATA_STREAM_POSITION: _POSITION,
    MAV.MAV_DATA_STREAM_EXTRA1: _EXTRA1,
    MAV.MAV_DATA_STREAM_EXTRA2: _EXTRA2,
    MAV.MAV_DATA_STREAM_EXTRA3: (),
}
MISSION_MESSAGES = (
    "MISSION_REQUEST_LIST",
    "MISSION_COUNT",
    "MISSION_ITEM",
    "MISSION_ITEM_INT",
    "MISSION_REQUEST",
    "MISSION_REQUEST_INT",
    "MISSION_ACK",
    "MISSION_CLEAR_ALL",
    "MISSION_SET_CURRENT",
)


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


def _rotate_heading_frame(sp: Setpoint, yaw: float) -> Setpoint:
    """BODY_NED in PX4: velocity/acceleration in the heading frame (x forward, y right, z down)."""
    c, s = math.cos(yaw), math.sin(yaw)

    def rot(v):
        return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])

    return Setpoint(
        rot(sp.position_ned_m),
        rot(sp.velocity_ned_mps),
        rot(sp.acceleration_ned_mps2),
        sp.yaw_rad,
        sp.yaw_rate_radps,
    )
