"""One vehicle's MAVLink link, seen from the ground station (the GCS's one place for sockets).

The GCS binds one UDP port per vehicle and listens; the vehicle speaks first (heartbeat at
boot) and the GCS answers to the address it heard from (pymavlink's udpin semantics).
Commands wait for their COMMAND_ACK with retries (the MAVLink command protocol: `confirmation`
counts the retries); parameters wait for the PARAM_VALUE echo.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable

import numpy as np

from gcs.clock import GcsClock
from gcs.planners.base import SetpointCommand
from mavproto.codec import MAV, DatagramParser, new_mavlink
from mavproto.setpoints import type_mask_for
from mavproto.tlog import TlogWriter

GCS_SYSID = 255
PEER_SILENCE_WALL_S = 1.0  # a vehicle silent this long may come back from a new address (restart)
GCS_COMPID = MAV.MAV_COMP_ID_MISSIONPLANNER

RESULT_NAMES = {
    MAV.MAV_RESULT_ACCEPTED: "ACCEPTED",
    MAV.MAV_RESULT_TEMPORARILY_REJECTED: "TEMPORARILY_REJECTED",
    MAV.MAV_RESULT_DENIED: "DENIED",
    MAV.MAV_RESULT_UNSUPPORTED: "UNSUPPORTED",
    MAV.MAV_RESULT_FAILED: "FAILED",
    MAV.MAV_RESULT_IN_PROGRESS: "IN_PROGRESS",
}


def command_name(command: int) -> str:
    entry = MAV.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"command {command}"


class CommandFailed(Exception):
    """A command was refused or never acknowledged; names the vehicle, the command and why."""

    def __init__(self, vehicle: str, what: str, reason: str) -> None:
        super().__init__(f"{vehicle}: {what} failed: {reason}")
        self.vehicle = vehicle
        self.what = what
        self.reason = reason


class VehicleLink(asyncio.DatagramProtocol):
    def __init__(
        self,
        vehicle_id: str,
        sysid: int,
        clock: GcsClock,
        on_message: Callable,
        tlog: TlogWriter | None = None,
    ) -> None:
        self.vehicle_id = vehicle_id
        self.tlog = tlog  # the GCS's telemetry log, shared by every link
        self.sysid = sysid
        self.clock = clock
        self.on_message = on_message
        self.mav = new_mavlink(GCS_SYSID, GCS_COMPID)
        self.parser = DatagramParser(new_mavlink(GCS_SYSID, GCS_COMPID))
        self.transport: asyncio.DatagramTransport | None = None
        self.peer: tuple[str, int] | None = None
        self.foreign_messages = 0
        self._ack_waiters: dict[int, asyncio.Future] = {}
        self._param_waiters: dict[str, asyncio.Future] = {}
        self.peer_seen = asyncio.Event()
        self._peer_heard_wall_s = 0.0
        self.conflict: tuple[str, int] | None = None  # a second address speaking with our sysid

    # ------------------------------------------------------------------ asyncio protocol
    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        if self.tlog is not None:
            self.tlog.write_datagram(data)
        for msg in self.parser.parse(data):
            if msg.get_srcSystem() != self.sysid:
                self.foreign_messages += 1
                continue
            if not self._accept_peer(addr):
                continue
            self._resolve_waiters(msg)
            self.on_message(self.vehicle_id, msg)

    def _accept_peer(self, addr) -> bool:
        """The vehicle is whoever speaks with its sysid. A restarted vehicle comes back from a new
        address once the old one is silent; two live addresses with one sysid are two vehicles
        claiming the same identity, which the runner reports instead of flying both."""
        now = time.monotonic()
        if self.peer is None or addr == self.peer:
            if self.peer is None:
                self.peer_seen.set()
            self.peer = addr
            self._peer_heard_wall_s = now
            return True
        if now - self._peer_heard_wall_s > PEER_SILENCE_WALL_S:
            self.peer = addr
            self._peer_heard_wall_s = now
            return True
        self.conflict = addr
        return False

    def error_received(self, exc) -> None:  # ICMP unreachable while the vehicle restarts
        pass

    def _resolve_waiters(self, msg) -> None:
        kind = msg.get_type()
        if kind == "COMMAND_ACK":
            if msg.target_system not in (0, GCS_SYSID):
                return
            fut = self._ack_waiters.get(msg.command)
            if fut is not None and not fut.done() and msg.result != MAV.MAV_RESULT_IN_PROGRESS:
                fut.set_result(msg.result)
        elif kind == "PARAM_VALUE":
            name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
            fut = self._param_waiters.get(name.rstrip("\x00"))
            if fut is not None and not fut.done():
                fut.set_result(msg.param_value)

    # ------------------------------------------------------------------ sending
    def send(self, msg) -> None:
        if self.transport is None or self.peer is None:
            return
        data = msg.pack(self.mav)
        if self.tlog is not None:
            self.tlog.write(data)
        self.transport.sendto(data, self.peer)

    def send_heartbeat(self) -> None:
        self.send(
            self.mav.heartbeat_encode(
                MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, MAV.MAV_STATE_ACTIVE, 3
            )
        )

    async def _exchange(self, waiters: dict, key, send, timeout_s: float, retries: int):
        """Send, wait for the matching reply on simulated time, resend on silence.
        Returns the reply's value, or None when every try went unanswered."""
        loop = asyncio.get_running_loop()
        for attempt in range(retries + 1):
            fut = loop.create_future()
            waiters[key] = fut
            send(attempt)
            try:
                return await asyncio.wait_for(fut, timeout_s / self.clock.speedup)
            except TimeoutError:
                continue
            finally:
                waiters.pop(key, None)
        return None

    async def command(self, command: int, *params: float, timeout_s: float = 0.5, retries: int = 3) -> None:
        """COMMAND_LONG with retries (`confirmation` counts them); raises CommandFailed unless ACCEPTED."""
        p = list(params) + [0.0] * (7 - len(params))
        what = command_name(command)
        if self.peer is None:
            raise CommandFailed(self.vehicle_id, what, "no link (the vehicle has not been heard)")

        def send(attempt: int) -> None:
            self.send(self.mav.command_long_encode(self.sysid, 1, command, attempt, *p))

        result = await self._exchange(self._ack_waiters, command, send, timeout_s, retries)
        if result is None:
            raise CommandFailed(self.vehicle_id, what, f"no COMMAND_ACK after {retries + 1} tries")
        if result != MAV.MAV_RESULT_ACCEPTED:
            raise CommandFailed(self.vehicle_id, what, RESULT_NAMES.get(result, f"result {result}"))

    async def set_param(self, name: str, value: float, timeout_s: float = 0.5, retries: int = 3) -> None:
        """PARAM_SET (REAL32) and wait for the echo; raises CommandFailed if the value did not stick."""
        what = f"PARAM_SET {name}={value:g}"

        def send(_attempt: int) -> None:
            msg = self.mav.param_set_encode(
                self.sysid, 1, name.encode(), float(value), MAV.MAV_PARAM_TYPE_REAL32
            )
            self.send(msg)

        echoed = await self._exchange(self._param_waiters, name, send, timeout_s, retries)
        if echoed is None:
            raise CommandFailed(self.vehicle_id, what, f"no PARAM_VALUE after {retries + 1} tries")
        if not math.isclose(echoed, value, rel_tol=1e-6, abs_tol=1e-6):
            raise CommandFailed(self.vehicle_id, what, f"rejected (the vehicle kept {echoed:g})")

    def send_setpoint(
        self, cmd: SetpointCommand, home_offset_ned_m: np.ndarray, time_boot_ms: int = 0
    ) -> None:
        """SET_POSITION_TARGET_LOCAL_NED from a planner command in the shared frame."""
        has_pos, has_vel, has_acc = (
            cmd.position_ned_m is not None,
            cmd.velocity_ned_mps is not None,
            cmd.acceleration_ned_mps2 is not None,
        )
        pos = (np.asarray(cmd.position_ned_m) - home_offset_ned_m) if has_pos else (0.0, 0.0, 0.0)
        vel = cmd.velocity_ned_mps if has_vel else (0.0, 0.0, 0.0)
        acc = cmd.acceleration_ned_mps2 if has_acc else (0.0, 0.0, 0.0)
        mask = type_mask_for(
            has_pos, has_vel, has_acc, cmd.yaw_rad is not None, cmd.yaw_rate_radps is not None
        )
        self.send(
            self.mav.set_position_target_local_ned_encode(
                time_boot_ms,
                self.sysid,
                1,
                MAV.MAV_FRAME_LOCAL_NED,
                mask,
                float(pos[0]),
                float(pos[1]),
                float(pos[2]),
                float(vel[0]),
                float(vel[1]),
                float(vel[2]),
                float(acc[0]),
                float(acc[1]),
                float(acc[2]),
                float(cmd.yaw_rad or 0.0),
                float(cmd.yaw_rate_radps or 0.0),
            )
        )

    def request_message(self, msg_id: int) -> None:
        """REQUEST_MESSAGE without waiting (used while polling for HOME_POSITION)."""
        self.send(
            self.mav.command_long_encode(
                self.sysid, 1, MAV.MAV_CMD_REQUEST_MESSAGE, 0, msg_id, 0, 0, 0, 0, 0, 0
            )
        )


async def open_link(
    vehicle_id: str,
    sysid: int,
    port: int,
    clock: GcsClock,
    on_message,
    host: str = "127.0.0.1",
    tlog: TlogWriter | None = None,
) -> VehicleLink:
    loop = asyncio.get_running_loop()
    try:
        _, protocol = await loop.create_datagram_endpoint(
            lambda: VehicleLink(vehicle_id, sysid, clock, on_message, tlog), local_addr=(host, port)
        )
    except OSError as err:
        raise OSError(f"{vehicle_id}: cannot listen on UDP {host}:{port}: {err.strerror or err}") from None
    return protocol
