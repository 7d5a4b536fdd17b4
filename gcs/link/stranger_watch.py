"""Noticing another station on a vehicle's link (without signing, anyone may talk to a vehicle).

Two signs, each warned about (log and the report's `warnings`), never a reason to abort:
- setpoints this GCS did not send: while the vehicle is in OFFBOARD and we stream setpoints,
  the setpoint it says it tracks (POSITION_TARGET_LOCAL_NED, 3.7 Hz) must be one of the last ones
  we sent (the same position/velocity type_mask, a vector with an axis ignored counting as
  ignored as the vehicle reports it, and the same values, float32 on the wire both ways);
  MISMATCHES_TO_WARN of the last WINDOW reports that are none of them mean someone else's
  setpoints are being flown (a few mismatches around a mode change are the vehicle's own
  setpoint, hence the window). The stream's rate is set in gcs/runner.py (QUIET_STREAMS_HZ).
  A report is judged only once the vehicle's next HEARTBEAT is heard, and only when that one and
  the one before both showed OFFBOARD: the GCS knows the mode from the 1 Hz heartbeat, so a
  report judged on arrival may belong to a mode the vehicle has already left (its own offboard-
  loss failsafe, or a LAND failsafe seen when a cut link comes back before its heartbeat, whose
  target is the vehicle's own; the rejoin's hold stream is sent meanwhile). Such reports are
  dropped, not counted.
- another station's HEARTBEAT (MAV_TYPE_GCS, another sysid) arriving on the vehicle's port.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

from mavproto.codec import MAV
from mavproto.setpoints import IGNORE_PX, IGNORE_PY, IGNORE_PZ, IGNORE_VX, IGNORE_VY, IGNORE_VZ

RECENT_SENT = 32  # setpoints remembered (a few seconds of planner steps)
WINDOW = 8  # reports judged together (2.2 s at 3.7 Hz)
MISMATCHES_TO_WARN = 3
TOLERANCE = 1e-3  # m, m/s: float32 rounding is far below this
_BITS = (IGNORE_PX, IGNORE_PY, IGNORE_PZ, IGNORE_VX, IGNORE_VY, IGNORE_VZ)
_POS_VEL_MASK = sum(_BITS)


class StrangerWatch:
    def __init__(self, vehicle_id: str, warn: Callable[[str], None], offboard: Callable[[], bool]) -> None:
        self.vehicle_id = vehicle_id
        self.warn = warn
        self.offboard = offboard
        self._sent: deque[tuple[int, tuple[float, ...]]] = deque(maxlen=RECENT_SENT)
        self._sent_since_report = 0
        self._window: deque[bool] = deque(maxlen=WINDOW)
        # Reports heard since the last heartbeat (foreign? and its text), judged at the next one
        # (bounded: heartbeats lost in a row on a lossy link leave only the latest few).
        self._pending: deque[tuple[bool, str]] = deque(maxlen=4 * WINDOW)
        self._offboard_at_last_heartbeat = False
        self._alarm = False
        self.foreign_setpoint_reports = 0
        self.foreign_stations: set[tuple[int, tuple[str, int]]] = set()

    def sent(self, type_mask: int, values: tuple[float, ...]) -> None:
        """A SET_POSITION_TARGET_LOCAL_NED we sent: its mask and x, y, z, vx, vy, vz."""
        self._sent.append((_as_reported(type_mask), values))
        self._sent_since_report += 1

    def observed_target(self, msg) -> None:
        """The vehicle's POSITION_TARGET_LOCAL_NED: matched now, judged at the next heartbeat."""
        streaming, self._sent_since_report = self._sent_since_report > 0, 0
        if not streaming or not self._sent or not self.offboard():
            return
        got_mask = msg.type_mask & _POS_VEL_MASK
        got = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
        ours = any(m == got_mask and _close(got, v, m) for m, v in self._sent)
        self._pending.append((not ours, f"x {msg.x:.1f} y {msg.y:.1f} z {msg.z:.1f}"))

    def own_heartbeat(self) -> None:
        """The vehicle's own HEARTBEAT (after the fleet took its mode): the reports since the
        previous one count if the vehicle was in OFFBOARD at both, else they are dropped."""
        offboard = self.offboard()
        pending = list(self._pending)
        self._pending.clear()
        if not (offboard and self._offboard_at_last_heartbeat):
            self._offboard_at_last_heartbeat = offboard
            return
        self._offboard_at_last_heartbeat = offboard
        for foreign, where in pending:
            self._judge(foreign, where)

    def _judge(self, foreign: bool, where: str) -> None:
        self._window.append(foreign)
        if foreign:
            self.foreign_setpoint_reports += 1
        if not self._alarm and sum(self._window) >= MISMATCHES_TO_WARN:
            self._alarm = True
            self.warn(
                f"{self.vehicle_id}: the vehicle is tracking setpoints this GCS did not send "
                f"({where}): another station is commanding it"
            )
        elif self._alarm and len(self._window) == WINDOW and not any(self._window):
            self._alarm = False

    def foreign_heartbeat(self, msg, addr: tuple[str, int]) -> None:
        if msg.type != MAV.MAV_TYPE_GCS:
            return
        key = (msg.get_srcSystem(), addr)
        if key in self.foreign_stations:
            return
        self.foreign_stations.add(key)
        self.warn(
            f"{self.vehicle_id}: another ground station (sysid {key[0]}, {addr[0]}:{addr[1]}) "
            "is on this vehicle's link"
        )


def _as_reported(type_mask: int) -> int:
    """The position/velocity bits as the vehicle reports them: a vector with any axis ignored is
    reported ignored as a whole (a plane's altitude hold: position (NaN, NaN, d))."""
    out = 0
    for group in (_BITS[:3], _BITS[3:]):
        if any(type_mask & b for b in group):
            out |= sum(group)
    return out


def _close(got: tuple[float, ...], sent: tuple[float, ...], mask: int) -> bool:
    return all(mask & bit or math.isclose(g, s, abs_tol=TOLERANCE) for g, s, bit in zip(got, sent, _BITS))
