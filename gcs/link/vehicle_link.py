"""One vehicle's MAVLink link, seen from the ground station (the GCS's one place for sockets).

The GCS binds one UDP port per vehicle and listens; the vehicle speaks first (heartbeat at
boot) and the GCS answers to the address it heard from (pymavlink's udpin semantics).
Commands wait for their COMMAND_ACK with retries (the MAVLink command protocol: `confirmation`
counts the retries); parameters wait for the PARAM_VALUE echo. Both time out on the wall clock
with a backoff sized for lossy links (gcs/link/retry.py): a lost datagram is a matter of the
network, whatever the simulated clock does.

In lockstep (gcs/link/lockstep_master.py) what the vehicle sends is parsed as it arrives but
acted on only when the master says the frame it belongs to is complete (`deliver`), and what
the GCS sends is counted for the master's next grant: both sides then see each other's messages
at the same simulated time in every run.
"""

from __future__ import annotations

import asyncio
import math
import struct
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from gcs.clock import Clock, LockstepClock
from gcs.fleet import MESSAGE_IDS_LATEST_ONLY, MESSAGE_IDS_USED
from gcs.frames import command_in_home_frame
from gcs.link.attitude_orders import attitude_order_messages
from gcs.link.retry import HEARD_RECENTLY_WALL_S, LOSSY_LINK, Backoff
from gcs.link.signing_setup import SigningSetup
from gcs.link.stranger_watch import StrangerWatch
from gcs.planners.base import SetpointCommand
from mavproto import fastcodec
from mavproto.codec import BUNDLE_MAX_BYTES, MAV, DatagramParser, new_mavlink
from mavproto.setpoints import IGNORE_AX, IGNORE_PX, IGNORE_VX, type_mask_for
from mavproto.signing import Verifier, enable_signing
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
        clock: Clock,
        on_message: Callable,
        tlog: TlogWriter | None = None,
        signing_key: bytes | None = None,
        watch: StrangerWatch | None = None,
    ) -> None:
        self.vehicle_id = vehicle_id
        self.watch = watch  # another station on this link (gcs/link/stranger_watch.py)
        self.tlog = tlog  # the GCS's telemetry log, shared by every link
        self.sysid = sysid
        self.clock = clock
        self.on_message = on_message
        self.mav = new_mavlink(GCS_SYSID, GCS_COMPID)
        self.parser = DatagramParser(
            new_mavlink(GCS_SYSID, GCS_COMPID),
            wanted=MESSAGE_IDS_USED | {MAV.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED},
            latest_only=MESSAGE_IDS_LATEST_ONLY,
        )
        if signing_key is not None:  # sign all we send, act only on what is signed (mavproto/signing.py)
            enable_signing(self.mav, signing_key)
            self.parser.verifier = Verifier(signing_key)
        self.signing_setup = None if signing_key is None else SigningSetup(signing_key, sysid)
        self.transport: asyncio.DatagramTransport | None = None
        self.peer: tuple[str, int] | None = None
        self.foreign_messages = 0
        self._ack_waiters: dict[int, asyncio.Future] = {}
        self._param_waiters: dict[str, asyncio.Future] = {}
        self.peer_seen = asyncio.Event()
        self._peer_heard_wall_s = 0.0
        self.conflict: tuple[str, int] | None = None  # a second address speaking with our sysid
        # Lockstep: datagrams from `lockstep_source` wait in `_pending` until delivered; what we
        # send is counted for the next grant.
        self.lockstep_source: tuple[str, int] | None = None
        self._pending: deque[tuple[tuple[str, int], list]] = deque()
        self.received_counted = 0  # datagrams from lockstep_source since the master adopted it
        self.delivered_counted = 0
        self.sent_since_grant = 0
        self._count_waiter: tuple[int, asyncio.Future] | None = None
        self._outbox: bytearray | None = None  # what this loop iteration sends, as one datagram

    # ------------------------------------------------------------------ asyncio protocol
    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        if self.tlog is not None:
            self.tlog.write_datagram(data)
        if self.signing_setup is not None and not self.peer_seen.is_set():
            self._set_up_signing(data, addr)  # a vehicle without our key yet (gcs/link/signing_setup.py)
        msgs = self.parser.parse(data)
        if addr == self.lockstep_source:
            self._pending.append((addr, msgs))
            self.received_counted += 1
            waiter = self._count_waiter
            if waiter is not None and self.received_counted >= waiter[0] and not waiter[1].done():
                waiter[1].set_result(None)
            return
        self._dispatch(addr, msgs)

    def _set_up_signing(self, data: bytes, addr) -> None:
        assert self.signing_setup is not None
        frame = self.signing_setup.reply_to(data)
        if frame is None or self.transport is None:
            return
        if self.tlog is not None:
            self.tlog.write(frame)
        if addr == self.lockstep_source:
            self.sent_since_grant += 1  # counted in the next grant like all we send
        self.transport.sendto(frame, addr)

    def _dispatch(self, addr, msgs) -> None:
        watch = self.watch
        for msg in msgs:
            if msg.get_srcSystem() != self.sysid:
                self.foreign_messages += 1
                if watch is not None and msg.get_type() == "HEARTBEAT":
                    watch.foreign_heartbeat(msg, addr)
                continue
            if not self._accept_peer(addr):
                continue
            self._resolve_waiters(msg)
            msg_id = msg.get_msgId()
            if watch is not None and msg_id == MAV.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
                watch.observed_target(msg)
            self.on_message(self.vehicle_id, msg)
            if watch is not None and msg_id == MAV.MAVLINK_MSG_ID_HEARTBEAT:
                watch.own_heartbeat()  # after the fleet has read its mode

    # ------------------------------------------------------------------ lockstep
    def start_counting(self, source: tuple[str, int]) -> None:
        """The master adopted the vehicle whose MAVLink comes from `source`: count from now."""
        self.lockstep_source = source
        self.received_counted = self.delivered_counted = self.sent_since_grant = 0

    def stop_counting(self) -> None:
        """Out of the lockstep barrier (the vehicle was dropped): deliver as datagrams come."""
        self.deliver(self.received_counted)
        self.lockstep_source = None

    async def wait_received(self, count: int, timeout_wall_s: float) -> bool:
        """Wait until `count` datagrams from the vehicle have arrived; False on time-out."""
        if self.received_counted >= count:
            return True
        fut = asyncio.get_running_loop().create_future()
        self._count_waiter = (count, fut)
        try:
            await asyncio.wait_for(fut, timeout_wall_s)
            return True
        except TimeoutError:
            return False
        finally:
            self._count_waiter = None

    def deliver(self, count: int) -> None:
        """Act on the vehicle's datagrams up to the `count`-th since counting started."""
        while self.delivered_counted < count and self._pending:
            addr, msgs = self._pending.popleft()
            self.delivered_counted += 1
            self._dispatch(addr, msgs)

    def take_sent_count(self) -> int:
        self.flush()
        n, self.sent_since_grant = self.sent_since_grant, 0
        return n

    def _accept_peer(self, addr) -> bool:
        """The vehicle is whoever speaks with its sysid. A restarted vehicle comes back from a new
        address once the old one is silent; a second live address with the sysid (a stale vehicle
        or a spoofed heartbeat) is ignored and left in `conflict` for the runner to warn about."""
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
        self._queue(fastcodec.pack(self.mav, msg))

    def _queue(self, data: bytes) -> None:
        if self.tlog is not None:
            self.tlog.write(data)
        outbox = self._outbox
        if outbox is not None and len(outbox) + len(data) > BUNDLE_MAX_BYTES:
            self.flush()
            outbox = None
        if outbox is None:
            self._outbox = bytearray(data)
            asyncio.get_running_loop().call_soon(self.flush)
        else:
            outbox += data

    def flush(self) -> None:
        """Send what was queued (one datagram; what one step sends to a vehicle leaves together)."""
        outbox, self._outbox = self._outbox, None
        if not outbox or self.transport is None or self.peer is None:
            return
        if self.peer == self.lockstep_source:
            self.sent_since_grant += 1
        self.transport.sendto(bytes(outbox), self.peer)

    def send_heartbeat(self) -> None:
        self.send(
            self.mav.heartbeat_encode(
                MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, MAV.MAV_STATE_ACTIVE, 3
            )
        )

    async def _exchange(self, waiters: dict, key, send, backoff: Backoff) -> tuple[Any, int, float]:
        """Send, wait for the matching reply, resend on silence (gcs/link/retry.py): while the
        vehicle is heard, silence is loss and the wait stays `first_s`; once it is quiet, the
        wait grows and the exchange ends after `tries`. Returns the reply's value (None when
        every try went unanswered), the tries made and the seconds waited (the planned waits)."""
        loop = asyncio.get_running_loop()
        tries, waited_s, quiet_wait_s = 0, 0.0, backoff.first_s
        for attempt in range(backoff.most_tries):
            heard = time.monotonic() - self._peer_heard_wall_s <= HEARD_RECENTLY_WALL_S
            if attempt >= backoff.tries and not heard:
                break  # the vehicle itself is silent: a lost link, not a lost reply
            wait_s = backoff.first_s if heard else quiet_wait_s
            quiet_wait_s = min(quiet_wait_s * backoff.factor, backoff.max_s)
            tries, waited_s = attempt + 1, waited_s + wait_s
            fut = loop.create_future()
            waiters[key] = fut
            sent_us = self.clock.now_us if isinstance(self.clock, LockstepClock) else 0
            send(attempt)
            try:
                while True:
                    done, _ = await asyncio.wait({fut}, timeout=wait_s)
                    if done:
                        return fut.result(), tries, waited_s
                    # In lockstep the vehicle answers in the frame after the send: until that
                    # frame is in, silence says nothing about the network (the machine is slow).
                    if not (isinstance(self.clock, LockstepClock) and self.clock.now_us <= sent_us):
                        break
            finally:
                waiters.pop(key, None)
        return None, tries, waited_s

    async def command(self, command: int, *params: float, backoff: Backoff = LOSSY_LINK) -> None:
        """COMMAND_LONG with retries (`confirmation` counts them); raises CommandFailed unless ACCEPTED."""
        p = list(params) + [0.0] * (7 - len(params))
        what = command_name(command)
        if self.peer is None:
            raise CommandFailed(self.vehicle_id, what, "no link (the vehicle has not been heard)")

        def send(attempt: int) -> None:
            self.send(self.mav.command_long_encode(self.sysid, 1, command, min(attempt, 255), *p))

        result, attempts, waited_s = await self._exchange(self._ack_waiters, command, send, backoff)
        if result is None:
            why = f"no COMMAND_ACK after {attempts} tries ({waited_s:.1f} s)"
            raise CommandFailed(self.vehicle_id, what, why)
        if result != MAV.MAV_RESULT_ACCEPTED:
            raise CommandFailed(self.vehicle_id, what, RESULT_NAMES.get(result, f"result {result}"))

    async def set_param(
        self, name: str, value: float, backoff: Backoff = LOSSY_LINK, int32_bytewise: bool = False
    ) -> None:
        """PARAM_SET (REAL32) and wait for the echo; raises CommandFailed if the value did not stick.
        `int32_bytewise`: an INT32 parameter of a PX4 vehicle, whose value travels as the float
        whose bytes are the integer's (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)."""
        what = f"PARAM_SET {name}={value:g}"
        wire, kind = float(value), MAV.MAV_PARAM_TYPE_REAL32
        if int32_bytewise:
            wire, kind = struct.unpack("<f", struct.pack("<i", int(value)))[0], MAV.MAV_PARAM_TYPE_INT32

        def send(_attempt: int) -> None:
            self.send(self.mav.param_set_encode(self.sysid, 1, name.encode(), wire, kind))

        echoed, attempts, waited_s = await self._exchange(self._param_waiters, name, send, backoff)
        if echoed is None:
            why = f"no PARAM_VALUE after {attempts} tries ({waited_s:.1f} s)"
            raise CommandFailed(self.vehicle_id, what, why)
        if int32_bytewise:
            echoed = float(struct.unpack("<i", struct.pack("<f", echoed))[0])
        if not math.isclose(echoed, value, rel_tol=1e-6, abs_tol=1e-6):
            raise CommandFailed(self.vehicle_id, what, f"rejected (the vehicle kept {echoed:g})")

    def send_setpoint(
        self, cmd: SetpointCommand, home_offset_ned_m: np.ndarray, time_boot_ms: int = 0, dialect: str = "px4"
    ) -> None:
        """SET_POSITION_TARGET_LOCAL_NED from a planner command in the shared frame. A NaN
        component of a vector is an axis not commanded (its type_mask bit set): a plane's
        altitude hold with a horizontal velocity is position (NaN, NaN, d) + velocity (n, e, NaN).
        A plane's attitude orders go as its dialect takes them (gcs/link/attitude_orders.py)."""
        if cmd.is_attitude_order:
            if self.transport is not None and self.peer is not None:
                for msg in attitude_order_messages(self.mav, cmd, dialect, self.sysid, time_boot_ms):
                    self._queue(fastcodec.pack(self.mav, msg))
            return
        cmd = command_in_home_frame(cmd, home_offset_ned_m)
        has_pos, has_vel, has_acc = (
            cmd.position_ned_m is not None,
            cmd.velocity_ned_mps is not None,
            cmd.acceleration_ned_mps2 is not None,
        )
        mask = type_mask_for(
            has_pos, has_vel, has_acc, cmd.yaw_rad is not None, cmd.yaw_rate_radps is not None
        )
        pos, pos_mask = _axes(cmd.position_ned_m, IGNORE_PX)
        vel, vel_mask = _axes(cmd.velocity_ned_mps, IGNORE_VX)
        acc, acc_mask = _axes(cmd.acceleration_ned_mps2, IGNORE_AX)
        mask |= pos_mask | vel_mask | acc_mask
        if self.transport is None or self.peer is None:
            return
        if self.watch is not None:
            wire = np.array([*pos, *vel], dtype=np.float32)  # as the vehicle will read them
            self.watch.sent(mask, tuple(float(x) for x in wire))
        self._queue(
            fastcodec.pack_fields(
                self.mav,
                MAV.MAVLink_set_position_target_local_ned_message,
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
    clock: Clock,
    on_message,
    host: str = "127.0.0.1",
    tlog: TlogWriter | None = None,
    signing_key: bytes | None = None,
    watch: StrangerWatch | None = None,
) -> VehicleLink:
    loop = asyncio.get_running_loop()
    try:
        _, protocol = await loop.create_datagram_endpoint(
            lambda: VehicleLink(vehicle_id, sysid, clock, on_message, tlog, signing_key, watch),
            local_addr=(host, port),
        )
    except OSError as err:
        raise OSError(f"{vehicle_id}: cannot listen on UDP {host}:{port}: {err.strerror or err}") from None
    return protocol


def _axes(vector, first_ignore_bit: int) -> tuple[tuple[float, float, float], int]:
    """A command vector's three values for the wire (0 where not commanded) and the type_mask
    bits of its NaN components (x, y, z: the bit, twice it, four times it)."""
    if vector is None:
        return (0.0, 0.0, 0.0), 0
    values, mask = [], 0
    for i in range(3):
        x = float(vector[i])
        if math.isnan(x):
            mask |= first_ignore_bit << i
            x = 0.0
        values.append(x)
    return (values[0], values[1], values[2]), mask
