"""The lockstep clock's wire format, shared by the ground station (master) and the vehicles.

MAVLink has no message for "advance to simulated time T" (PX4's lockstep rides on the
simulator's HIL_SENSOR stream, which a ground station must not send), so the clock uses a small
side channel of its own: one UDP datagram per grant or report, on its own ports.

- GRANT, master -> vehicle: "you may advance to `until_us`". `mav_datagrams` is how many MAVLink
  datagrams the master sent to the vehicle's MAVLink socket since its previous grant: the
  vehicle processes exactly those, at simulated time `apply_at_us` (the time the master sent
  them plus the uplink latency), whatever the sockets' relative timing. `pace` is the speed-up
  the vehicle goes on at in wall time should the master vanish.
- REPORT, vehicle -> master: "I am at `at_us`", with the MAVLink datagrams it sent to the
  master's MAVLink socket since its previous report (the master dispatches exactly those before
  it treats the frame as done). A vehicle also reports while it waits (hello, re-sends).

Times are integer microseconds of simulated time since the vehicle booted, multiples of the
400 Hz physics tick. Grants and reports are idempotent (a repeat of a time already granted or
reported is recognised and only answered), so loss, duplication and reordering are survived by
re-sending. Ports: the master listens for vehicle k's reports LOCKSTEP_PORT_OFFSET above the
port it receives vehicle k's MAVLink on (PX4 layout: 14540 + k -> 15540 + k).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

MAGIC = b"FGLS"
VERSION = 1
KIND_GRANT = 1
KIND_REPORT = 2
LOCKSTEP_PORT_OFFSET = 1000
TICK_US = 2500  # one 400 Hz physics tick: the clock's resolution

# magic, version, kind, sysid, run id, time (us), apply at (us), MAVLink datagram count, MAVLink
# port, pace (x wall)
_FORMAT = struct.Struct("<4sBBBxIQQIHf")
SIZE = _FORMAT.size


@dataclass(frozen=True, slots=True)
class Grant:
    sysid: int
    run_id: int
    until_us: int
    apply_at_us: int  # when the MAVLink datagrams this grant counts take effect
    mav_datagrams: int
    mav_port: int  # the port the master's MAVLink socket for this vehicle is bound to
    pace: float  # speed-up to go on at in wall time if the master vanishes


@dataclass(frozen=True, slots=True)
class Report:
    sysid: int
    run_id: int  # the run the vehicle follows (0: none yet)
    at_us: int
    mav_datagrams: int
    mav_port: int  # the vehicle's own MAVLink socket port


def encode_grant(g: Grant) -> bytes:
    return pack_grant(g.sysid, g.run_id, g.until_us, g.apply_at_us, g.mav_datagrams, g.mav_port, g.pace)


def pack_grant(
    sysid: int, run_id: int, until_us: int, apply_at_us: int, mav_datagrams: int, mav_port: int, pace: float
) -> bytes:
    """encode_grant without building a Grant (the master sends one per vehicle per frame)."""
    return _FORMAT.pack(
        MAGIC, VERSION, KIND_GRANT, sysid, run_id, until_us, apply_at_us, mav_datagrams, mav_port, pace
    )


def encode_report(r: Report) -> bytes:
    return _FORMAT.pack(
        MAGIC, VERSION, KIND_REPORT, r.sysid, r.run_id, r.at_us, 0, r.mav_datagrams, r.mav_port, 0.0
    )


def decode(data: bytes) -> Grant | Report | None:
    """A grant or a report, or None for anything else (wrong size, magic, version or kind)."""
    if len(data) != SIZE:
        return None
    magic, version, kind, sysid, run_id, t_us, apply_us, count, port, pace = _FORMAT.unpack(data)
    if magic != MAGIC or version != VERSION:
        return None
    if kind == KIND_GRANT:
        return Grant(sysid, run_id, t_us, apply_us, count, port, pace)
    if kind == KIND_REPORT:
        return Report(sysid, run_id, t_us, count, port)
    return None


def master_port_for(mavlink_port: int) -> int:
    """Where the master listens for the reports of the vehicle whose MAVLink it receives on
    `mavlink_port` (the vehicle's first --out port)."""
    return mavlink_port + LOCKSTEP_PORT_OFFSET


def ticks_ceil_us(t_s: float) -> int:
    """Simulated seconds rounded up to the tick grid, in microseconds."""
    ticks = -(-round(t_s * 1e6) // TICK_US)
    return int(ticks) * TICK_US
