"""The setpoint watch (gcs/link/stranger_watch.py) on the sequences a link sees: a vehicle's own
failsafe target and the GCS's rejoin stream after a link cut raise no warning (the false alarm
of bench_faults.py's "cut 5 s" run), a stranger's setpoints between OFFBOARD heartbeats do."""

from __future__ import annotations

import math
from types import SimpleNamespace

from gcs.link.stranger_watch import StrangerWatch
from mavproto.setpoints import type_mask_for

POSITION_YAW = type_mask_for(True, False, False, True, False)  # the planners' and the rejoin's hold
LAND_TARGET = type_mask_for(False, True, False, True, False)  # sitl's LAND leg: (n, e, NaN) + (0, 0, v)


class Link:
    """What the vehicle link tells the watch, with the mode the GCS believes (from heartbeats)."""

    def __init__(self) -> None:
        self.warnings: list[str] = []
        self.believed_offboard = True
        self.watch = StrangerWatch("uav3", self.warnings.append, lambda: self.believed_offboard)

    def send(self, x: float, y: float, z: float) -> None:
        self.watch.sent(POSITION_YAW, (x, y, z, math.nan, math.nan, math.nan))

    def report(self, mask: int, x: float, y: float, z: float, vz: float = 0.0) -> None:
        self.watch.observed_target(SimpleNamespace(type_mask=mask, x=x, y=y, z=z, vx=0.0, vy=0.0, vz=vz))

    def heartbeat(self, offboard: bool) -> None:
        self.believed_offboard = offboard  # the fleet reads the mode first (gcs/link/vehicle_link.py)
        self.watch.own_heartbeat()

    def formation_second(self, t_s: float) -> None:
        """One second of the formation: setpoints at 10 Hz, the vehicle reporting ours at ~3.7 Hz."""
        for k in range(10):
            x = t_s + 0.1 * k
            self.send(x, 0.0, -3.0)
            if k % 3 == 0:
                self.report(POSITION_YAW, x, 0.0, -3.0)
        self.heartbeat(offboard=True)


def test_a_vehicles_own_land_target_and_the_rejoin_stream_after_a_cut_raise_no_warning():
    link = Link()
    for t in range(3):
        link.formation_second(float(t))
    for k in range(30):  # the cut: 3 s of setpoints into the void until the vehicle is dropped
        link.send(3.0 + 0.1 * k, 0.0, -3.0)
    # Its offboard stream gone, the vehicle took a LAND of its own where it stood; the link comes
    # back and its land target arrives before any heartbeat, so the GCS still believes OFFBOARD.
    link.report(LAND_TARGET, 0.0, 0.0, 0.0, vz=0.7)
    for k in range(30):  # the land failsafe accepted, the rejoin streams a hold where it is
        link.send(0.02, -0.01, -2.1)
        if k % 3 == 0:
            link.report(LAND_TARGET, 0.0, 0.0, 0.0, vz=0.7)
        if k == 6:
            link.heartbeat(offboard=False)  # LAND
    link.report(POSITION_YAW, 0.02, -0.01, -2.1)  # in OFFBOARD on the rejoin's hold
    link.heartbeat(offboard=True)
    for t in range(7, 12):
        link.formation_second(float(t))
    assert link.warnings == []
    assert link.watch.foreign_setpoint_reports == 0


def test_a_vehicles_own_offboard_loss_hold_before_its_heartbeat_says_so_raises_no_warning():
    link = Link()
    link.formation_second(0.0)
    for _ in range(10):  # the GCS stalls a moment: the vehicle holds on its own, still "OFFBOARD"
        link.send(1.0, 0.0, -3.0)
        link.report(POSITION_YAW, 1.4, 0.2, -3.0)
    link.heartbeat(offboard=False)  # HOLD
    assert link.warnings == []


def test_a_strangers_setpoints_between_offboard_heartbeats_are_warned_about_at_the_next_one():
    link = Link()
    link.formation_second(0.0)
    for k in range(10):
        link.send(1.0 + 0.1 * k, 0.0, -3.0)
        if k % 3 == 0:
            link.report(POSITION_YAW, 0.0, 3.0, -6.0)  # the stranger's, flown
    assert link.warnings == []  # judged once the heartbeat says the mode was OFFBOARD throughout
    link.heartbeat(offboard=True)
    assert link.warnings == [
        "uav3: the vehicle is tracking setpoints this GCS did not send (x 0.0 y 3.0 z -6.0): "
        "another station is commanding it"
    ]
