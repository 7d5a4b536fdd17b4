"""Missions flown in AUTO (PX4 AUTO.MISSION, ArduPilot AUTO), as a user sees them fly.

In-process, like tests/test_failsafes.py: the autopilot is built without its link, ticked at
400 Hz, and fed the way the MAVLink layer feeds it (the mission store is filled as a completed
upload fills it; `on_item_reached` is what MISSION_ITEM_REACHED announces). Every check is on
the simulator's truth (`ap.sim.state`), never on what the autopilot believes.

ArduPilot keeps home at seq 0: `upload` puts a placeholder there, so the items a test gives start
at seq 1 on ArduPilot and at 0 on PX4 (`first` is where they start).
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from mavproto.modes import FlightMode
from sitl.autopilot import commander as cmdr
from sitl.autopilot.mission_items import (
    DO_CHANGE_SPEED,
    DO_JUMP,
    FRAME_GLOBAL,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_MISSION,
    MISSION,
    NAV_LAND,
    NAV_LOITER_TIME,
    NAV_LOITER_UNLIM,
    NAV_RALLY_POINT,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    POSITION_COMMANDS,
    RALLY,
    MissionItem,
)
from sitl.vehicle_process import VehicleConfig, build_autopilot
from vehicles.frames import GeoPoint, ned_to_geodetic

HOME = GeoPoint(47.397742, 8.545594, 488.0)
DIALECTS = ("px4", "ardupilot")
RATE_HZ = 400
HOLD_TOLERANCE_S = 0.2
DEG_E7_M = 0.02  # an item's position is stored in degE7: about 1 cm of rounding


# ---------------------------------------------------------------------- helpers
class Flight:
    """One vehicle and what a GCS would see of its mission, plus the truth trace."""

    def __init__(self, dialect: str, vehicle: str = "quad", **params) -> None:
        cfg = VehicleConfig(sysid=1, home=HOME, dialect=dialect, vehicle=vehicle, param_overrides=params)
        self.ap = build_autopilot(cfg)
        self.reached: list[tuple[int, float, tuple[float, float, float]]] = []  # seq, t, true position
        self.current_changes: list[int] = []
        self.t: list[float] = []
        self.pos: list[tuple[float, float, float]] = []
        self.ap.on_item_reached = self._on_reached
        self.ap.on_current_changed = self.current_changes.append
        self.run(3.1)  # GPS fix

    def _on_reached(self, seq: int) -> None:
        self.reached.append((seq, self.ap.t_s, tuple(self.ap.sim.state.position_ned_m)))

    @property
    def first(self) -> int:
        """The seq of the first item a test gives (1 on ArduPilot: 0 is home)."""
        return self.ap.missions.first_seq

    @property
    def seqs(self) -> list[int]:
        return [seq for seq, _, _ in self.reached]

    def reached_at(self, seq: int) -> tuple[float, tuple[float, float, float]]:
        """Time and true position of the (last) MISSION_ITEM_REACHED of `seq`."""
        _, t, p = next(r for r in reversed(self.reached) if r[0] == seq)
        return t, p

    def upload(self, items: list[MissionItem], mission_type: int = MISSION) -> None:
        """As a completed upload does: the whole list at once (a placeholder at ArduPilot's seq 0)."""
        if mission_type == MISSION and self.ap.dialect == "ardupilot":
            items = [nav(NAV_WAYPOINT, 0.0, 0.0, 0.0, frame=FRAME_GLOBAL)] + list(items)
        numbered = [dataclasses.replace(it, seq=k, mission_type=mission_type) for k, it in enumerate(items)]
        self.ap.missions.replace(mission_type, numbered)

    def run(self, seconds: float, until=None) -> bool:
        """Tick up to `seconds`, recording the truth; True as soon as `until(self)` holds."""
        ap = self.ap
        for k in range(int(round(seconds * RATE_HZ))):
            ap.tick()
            self.t.append(ap.t_s)
            self.pos.append(tuple(ap.sim.state.position_ned_m))
            if until is not None and k % 20 == 0 and until(self):
                return True
        return until is None

    def run_until(self, until, timeout_s: float) -> None:
        assert self.run(timeout_s, until), f"not within {timeout_s} s: {self.texts()}"

    def fly_mission(self, items: list[MissionItem], arm_first: bool = True) -> None:
        self.upload(items)
        if arm_first:
            assert self.ap.arm() == cmdr.ACCEPTED
            assert self.ap.request_mode(FlightMode.MISSION) == cmdr.ACCEPTED
        else:
            assert self.ap.request_mode(FlightMode.MISSION) == cmdr.ACCEPTED
            assert self.ap.arm() == cmdr.ACCEPTED

    def texts(self) -> list[str]:
        return [s.text for s in self.ap.status_texts]

    def position(self) -> tuple[float, float, float]:
        return tuple(self.ap.sim.state.position_ned_m)

    def since(self, t_s: float) -> list[tuple[float, float, float]]:
        """Truth positions from `t_s` on."""
        k = next((i for i, t in enumerate(self.t) if t >= t_s), len(self.t))
        return self.pos[k:]

    def entered(self, ne, radius_m: float, after_s: float = 0.0, down: float | None = None) -> float:
        """First time after `after_s` the vehicle was within `radius_m` (horizontally) of `ne`
        (and, with `down`, within max(1, radius) vertically: the acceptance test)."""
        for t, p in zip(self.t, self.pos):
            if t < after_s or math.hypot(p[0] - ne[0], p[1] - ne[1]) > radius_m:
                continue
            if down is None or abs(p[2] - down) <= max(1.0, radius_m):
                return t
        raise AssertionError(f"never within {radius_m} m of {ne}")


def nav(
    command: int,
    north: float = 0.0,
    east: float = 0.0,
    alt: float = 0.0,
    p1: float = 0.0,
    p2: float = 0.0,
    p3: float = 0.0,
    p4: float = 0.0,
    frame: int = FRAME_GLOBAL_RELATIVE_ALT_INT,
    current: int = 0,
) -> MissionItem:
    """A mission item at `north`, `east` m from home, `alt` m in its frame (relative: above home)."""
    if command in POSITION_COMMANDS:
        geo = ned_to_geodetic((north, east, 0.0), HOME)
        x, y = round(geo.lat_deg * 1e7), round(geo.lon_deg * 1e7)
    else:
        x = y = 0
        frame = FRAME_MISSION
    return MissionItem(
        seq=0, frame=frame, command=command, current=current, param1=p1, param2=p2, param3=p3, param4=p4,
        x=x, y=y, z=alt,
    )  # fmt: skip


def do(command: int, p1: float = 0.0, p2: float = 0.0) -> MissionItem:
    return nav(command, p1=p1, p2=p2)


def horizontal(a, b) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def default_radius(f: Flight) -> float:
    return f.ap.settings.acceptance_radius_m


# ---------------------------------------------------------------------- quads
@pytest.mark.parametrize("dialect", DIALECTS)
def test_quad_flies_takeoff_three_waypoints_and_land_in_order(dialect):
    f = Flight(dialect)
    o = f.first
    wps = [((12.0, 0.0), 0.0), ((12.0, 12.0), 0.5), ((0.0, 12.0), 3.0)]  # (north, east), param2
    land_at = (4.0, 6.0)
    f.fly_mission(
        [nav(NAV_TAKEOFF, alt=5.0)]
        + [nav(NAV_WAYPOINT, n, e, 5.0, p2=r) for (n, e), r in wps]
        + [nav(NAV_LAND, *land_at)]
    )
    f.run_until(lambda f: not f.ap.armed, 90.0)

    assert f.seqs == [o, o + 1, o + 2, o + 3, o + 4]
    times = [t for _, t, _ in f.reached]
    assert times == sorted(times)
    _, p = f.reached_at(o)
    assert -p[2] == pytest.approx(5.0, abs=0.25) and horizontal(p, (0, 0)) < 0.5  # climbed straight up
    for k, (ne, r) in enumerate(wps, start=1):
        radius = r if r > 0 else default_radius(f)
        _, p = f.reached_at(o + k)
        assert horizontal(p, ne) <= radius + DEG_E7_M, f"item {o + k} reached {horizontal(p, ne):.2f} m away"
        assert -p[2] == pytest.approx(5.0, abs=0.5)
    assert horizontal(f.position(), land_at) < 1.0
    assert f.position()[2] == pytest.approx(0.0, abs=0.05)
    assert f.ap.mission_finished and f.ap.mission_state == 5
    assert f.ap.landed and not f.ap.armed


def test_px4_mission_started_on_the_ground_while_armed_takes_off_by_itself():
    f = Flight("px4")
    assert f.ap.arm() == cmdr.ACCEPTED
    f.upload([nav(NAV_WAYPOINT, 10.0, 0.0, 6.0), nav(NAV_LAND, 10.0, 0.0)])  # no NAV_TAKEOFF
    assert f.ap.start_mission(None) == cmdr.ACCEPTED
    assert f.ap.mode is FlightMode.MISSION
    f.run_until(lambda f: not f.ap.armed, 60.0)
    assert f.seqs == [0, 1]
    # Straight up to the waypoint's altitude first, then across.
    up = next(k for k, p in enumerate(f.pos) if -p[2] > 5.5)
    assert horizontal(f.pos[up], (0, 0)) < 1.0
    _, p = f.reached_at(0)
    assert horizontal(p, (10, 0)) <= default_radius(f) + DEG_E7_M and -p[2] == pytest.approx(6.0, abs=0.5)
    assert horizontal(f.position(), (10, 0)) < 1.0 and f.ap.mission_state == 5


@pytest.mark.parametrize("dialect", DIALECTS)
def test_waypoint_hold_time_and_loiter_time_hold_that_long(dialect):
    f = Flight(dialect)
    o = f.first
    wp, loiter = (8.0, 0.0), (8.0, 8.0)
    f.fly_mission(
        [
            nav(NAV_TAKEOFF, alt=5.0),
            nav(NAV_WAYPOINT, *wp, 5.0, p1=2.0),  # hold 2 s
            nav(NAV_LOITER_TIME, *loiter, 5.0, p1=3.5),  # loiter 3.5 s
            nav(NAV_LAND, *loiter),
        ]
    )
    f.run_until(lambda f: not f.ap.armed, 90.0)
    assert f.seqs == [o, o + 1, o + 2, o + 3]
    r = default_radius(f)
    for seq, ne, hold_s in ((o + 1, wp, 2.0), (o + 2, loiter, 3.5)):
        t_done, _ = f.reached_at(seq)
        t_in = f.entered(ne, r, after_s=f.reached_at(seq - 1)[0], down=-5.0)
        assert t_done - t_in == pytest.approx(hold_s, abs=HOLD_TOLERANCE_S)
        held = f.since(t_in)[: int((t_done - t_in) * RATE_HZ)]
        assert max(horizontal(p, ne) for p in held) <= r  # it stayed there
        assert all(abs(p[2] + 5.0) < 0.5 for p in held)


def _leg_speed(f: Flight, a, b, after_s: float = 0.0) -> float:
    """Mean true ground speed over the middle half of the straight leg a -> b (flown after `after_s`)."""
    length = horizontal(a, b)
    ux, uy = (b[0] - a[0]) / length, (b[1] - a[1]) / length
    along = [(t, (p[0] - a[0]) * ux + (p[1] - a[1]) * uy) for t, p in zip(f.t, f.pos) if t >= after_s]
    t0 = next(t for t, s in along if s >= 0.25 * length)
    t1 = next(t for t, s in along if s >= 0.75 * length)
    return 0.5 * length / (t1 - t0)


@pytest.mark.parametrize("dialect", DIALECTS)
def test_do_change_speed_sets_the_cruise_ground_speed(dialect):
    f = Flight(dialect)
    o = f.first
    a, b, c = (0.0, 0.0), (20.0, 0.0), (20.0, 20.0)
    f.fly_mission(
        [
            nav(NAV_TAKEOFF, alt=5.0),
            do(DO_CHANGE_SPEED, p1=1, p2=2.0),
            nav(NAV_WAYPOINT, *b, 5.0),
            do(DO_CHANGE_SPEED, p1=1, p2=6.0),
            nav(NAV_WAYPOINT, *c, 5.0),
            nav(NAV_LAND, *c),
        ]
    )
    f.run_until(lambda f: not f.ap.armed, 90.0)
    assert f.seqs == [o, o + 2, o + 4, o + 5]  # DO items run at once, no MISSION_ITEM_REACHED
    slow = _leg_speed(f, a, b)
    fast = _leg_speed(f, b, c, after_s=f.reached_at(o + 2)[0])
    assert slow == pytest.approx(2.0, rel=0.15)
    assert fast == pytest.approx(6.0, rel=0.15)


@pytest.mark.parametrize("dialect", DIALECTS)
@pytest.mark.parametrize("repeats", [0, 2])
def test_do_jump_repeats_the_section_exactly_that_many_times(dialect, repeats):
    f = Flight(dialect)
    o = f.first
    a, b, c = (6.0, 0.0), (6.0, 6.0), (0.0, 6.0)
    f.fly_mission(
        [
            nav(NAV_TAKEOFF, alt=4.0),  # o
            nav(NAV_WAYPOINT, *a, 4.0),  # o + 1
            nav(NAV_WAYPOINT, *b, 4.0),  # o + 2
            do(DO_JUMP, p1=o + 1, p2=repeats),  # o + 3
            nav(NAV_WAYPOINT, *c, 4.0),  # o + 4
            nav(NAV_LAND, *c),  # o + 5
        ]
    )
    f.run_until(lambda f: not f.ap.armed, 150.0)
    assert f.seqs == [o] + [o + 1, o + 2] * (repeats + 1) + [o + 4, o + 5]
    # And physically: the vehicle came back to `a` once per repeat.
    r = default_radius(f) + DEG_E7_M
    visits, inside = 0, False
    for p in f.pos:
        d = horizontal(p, a)
        visits += d <= r and not inside
        inside = d <= r or (inside and d < 2.0 * r)
    assert visits == repeats + 1
    assert f.ap.mission_state == 5


def _rtl_alt_params(dialect: str, alt_m: float) -> dict:
    return {"RTL_RETURN_ALT": alt_m} if dialect == "px4" else {"RTL_ALT": alt_m * 100, "RTL_LOIT_TIME": 1000}


def _climbed_first(f: Flight, start_s: float, alt_m: float, goal=(0.0, 0.0), sideways_m: float = 1.0) -> int:
    """Index of the sample where the return altitude was reached after `start_s`; checks the
    vehicle had not moved towards `goal`, nor more than `sideways_m` at all, before it."""
    k0 = next(i for i, t in enumerate(f.t) if t >= start_s)
    start = f.pos[k0]
    k = next(i for i in range(k0, len(f.pos)) if -f.pos[i][2] >= alt_m - 0.5)
    assert horizontal(f.pos[k], goal) > horizontal(start, goal) - 0.5, "flew back before climbing"
    assert horizontal(f.pos[k], start) < sideways_m
    return k


@pytest.mark.parametrize("dialect", DIALECTS)
def test_return_to_launch_item_climbs_returns_and_lands_at_home(dialect):
    f = Flight(dialect, **_rtl_alt_params(dialect, 8.0))
    o = f.first
    f.fly_mission([nav(NAV_TAKEOFF, alt=4.0), nav(NAV_WAYPOINT, 15.0, 10.0, 4.0), do(NAV_RETURN_TO_LAUNCH)])
    f.run_until(lambda f: not f.ap.armed, 120.0)
    assert f.seqs == [o, o + 1, o + 2]
    # The waypoint is passed at cruise speed (10 m/s on ArduPilot): it stops, climbing, then returns.
    k = _climbed_first(f, f.reached_at(o + 1)[0], 8.0, sideways_m=8.0)
    assert max(-p[2] for p in f.pos) < 8.5
    assert horizontal(f.pos[k], (0, 0)) > 15.0  # still out there at the return altitude
    assert horizontal(f.position(), (0, 0)) < 1.0 and f.ap.landed
    assert f.ap.mission_state == 5


def _rally(north: float, east: float, alt: float = 10.0) -> MissionItem:
    return nav(NAV_RALLY_POINT, north, east, alt, frame=FRAME_GLOBAL_RELATIVE_ALT)


@pytest.mark.parametrize("dialect", DIALECTS)
@pytest.mark.parametrize(
    "rally,expected",
    [
        ([(26.0, 8.0), (-30.0, 0.0)], (26.0, 8.0)),  # the nearer rally point
        ([(45.0, 30.0)], (0.0, 0.0)),  # home is nearer than the only rally point
    ],
    ids=["rally", "home"],
)
def test_rtl_climbs_then_goes_to_the_closest_of_home_and_rally_points(dialect, rally, expected):
    f = Flight(dialect, **_rtl_alt_params(dialect, 10.0))
    o = f.first
    f.upload([_rally(n, e) for n, e in rally], mission_type=RALLY)
    f.fly_mission(
        [nav(NAV_TAKEOFF, alt=4.0), nav(NAV_WAYPOINT, 20.0, 0.0, 4.0), nav(NAV_LOITER_UNLIM, 20.0, 0.0, 4.0)]
    )
    f.run_until(lambda f: o + 1 in f.seqs, 40.0)
    f.run(5.0)  # settled in the loiter
    start = f.ap.t_s
    assert f.ap.request_mode(FlightMode.RTL) == cmdr.ACCEPTED
    f.run_until(lambda f: not f.ap.armed, 90.0)
    k = _climbed_first(f, start, 10.0, goal=expected)
    k_land = next(i for i in range(k, len(f.pos)) if horizontal(f.pos[i], expected) < 1.0)
    assert all(abs(-p[2] - 10.0) < 0.6 for p in f.pos[k:k_land])  # crossed at the return altitude
    assert horizontal(f.position(), expected) < 1.0 and f.ap.landed


@pytest.mark.parametrize("dialect", DIALECTS)
def test_set_mission_current_mid_mission_flies_from_there(dialect):
    f = Flight(dialect)
    o = f.first
    f.fly_mission(
        [
            nav(NAV_TAKEOFF, alt=5.0),  # o
            nav(NAV_WAYPOINT, 12.0, 0.0, 5.0),  # o + 1
            nav(NAV_WAYPOINT, 12.0, 12.0, 5.0),  # o + 2
            nav(NAV_WAYPOINT, 0.0, 12.0, 5.0),  # o + 3
            nav(NAV_LAND, 0.0, 12.0),  # o + 4
        ]
    )
    f.run_until(lambda f: o in f.seqs, 20.0)
    f.run(1.0)  # on the way to o + 1
    assert f.ap.set_mission_current(99) is False
    assert f.ap.missions.current_seq == o + 1
    assert f.ap.set_mission_current(o + 3) is True
    assert f.current_changes[-1] == o + 3
    f.run_until(lambda f: not f.ap.armed, 60.0)
    assert f.seqs == [o, o + 3, o + 4]
    assert min(horizontal(p, (12.0, 12.0)) for p in f.pos) > 5.0  # o + 2 was skipped
    assert horizontal(f.position(), (0.0, 12.0)) < 1.0


@pytest.mark.parametrize("dialect", DIALECTS)
def test_new_mission_uploaded_in_flight_is_flown_from_its_current_item(dialect):
    f = Flight(dialect)
    o = f.first
    f.fly_mission(
        [
            nav(NAV_TAKEOFF, alt=5.0),
            nav(NAV_WAYPOINT, 15.0, 0.0, 5.0),
            nav(NAV_WAYPOINT, 15.0, 15.0, 5.0),
            nav(NAV_LAND, 15.0, 15.0),
        ]
    )
    f.run_until(lambda f: o + 1 in f.seqs, 30.0)
    before = len(f.reached)
    # PX4 flies the item uploaded with current=1; ArduPilot (which ignores the flag) item 1.
    f.upload(
        [
            nav(NAV_TAKEOFF, alt=5.0),
            nav(NAV_WAYPOINT, 15.0, -10.0, 5.0, current=1),
            nav(NAV_WAYPOINT, 0.0, -10.0, 5.0),
            nav(NAV_LAND, 0.0, -10.0),
        ]
    )
    start = f.ap.missions.current_seq
    assert start == 1
    f.run_until(lambda f: not f.ap.armed, 60.0)
    assert "Mission changed in flight: flying it from its current item" in f.texts()
    assert f.seqs[before:] == list(range(start, f.ap.missions.count()))
    assert min(horizontal(p, (15.0, 15.0)) for p in f.pos) > 5.0  # the old mission was dropped
    assert horizontal(f.position(), (0.0, -10.0)) < 1.0


def test_ardupilot_never_flies_item_0_which_reads_back_as_home():
    f = Flight("ardupilot")
    decoy = nav(NAV_WAYPOINT, 40.0, 40.0, 10.0)
    items = [decoy, nav(NAV_TAKEOFF, alt=4.0), nav(NAV_WAYPOINT, 8.0, 0.0, 4.0), nav(NAV_LAND, 8.0, 0.0)]
    f.ap.missions.replace(MISSION, [dataclasses.replace(it, seq=k) for k, it in enumerate(items)])
    home = f.ap.missions.items(MISSION)[0]
    assert (home.frame, home.z) == (FRAME_GLOBAL, HOME.alt_m)
    assert home.x == round(HOME.lat_deg * 1e7) and home.y == round(HOME.lon_deg * 1e7)
    assert f.ap.arm() == cmdr.ACCEPTED
    assert f.ap.start_mission(0) == cmdr.ACCEPTED  # seq 0 selects the first item, 1
    assert f.ap.missions.current_seq == 1
    f.run_until(lambda f: not f.ap.armed, 60.0)
    assert f.seqs == [1, 2, 3]
    assert max(horizontal(p, (0, 0)) for p in f.pos) < 12.0  # nowhere near the decoy at 56 m
    assert horizontal(f.position(), (8.0, 0.0)) < 1.0


@pytest.mark.parametrize("dialect", DIALECTS)
@pytest.mark.parametrize(
    "amsl_frame,relative_frame",
    [(FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT), (FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT)],
    ids=["float", "int"],
)
def test_global_frames_are_amsl_and_relative_frames_above_home(dialect, amsl_frame, relative_frame):
    f = Flight(dialect)
    o = f.first
    f.fly_mission(
        [
            nav(NAV_TAKEOFF, alt=HOME.alt_m + 5.0, frame=amsl_frame),  # 5 m above home
            nav(NAV_WAYPOINT, 6.0, 0.0, HOME.alt_m + 7.0, p1=4.0, frame=amsl_frame),  # 7 m above home
            nav(NAV_WAYPOINT, 6.0, 6.0, 3.0, p1=4.0, frame=relative_frame),  # 3 m above home
            nav(NAV_LAND, 6.0, 6.0, frame=relative_frame),
        ],
        arm_first=False,  # AUTO first, then arm: the mission starts with the arming
    )
    f.run_until(lambda f: not f.ap.armed, 60.0)
    assert f.seqs == [o, o + 1, o + 2, o + 3]
    for seq, height in ((o, 5.0), (o + 1, 7.0), (o + 2, 3.0)):  # at the end of each hold
        assert -f.reached_at(seq)[1][2] == pytest.approx(height, abs=0.25)


# ---------------------------------------------------------------------- planes
PLANE_RTL_ALT_M = 50.0


def _plane_params(dialect: str) -> dict:
    if dialect == "px4":
        return {"RTL_RETURN_ALT": PLANE_RTL_ALT_M}
    return {"ALT_HOLD_RTL": PLANE_RTL_ALT_M * 100}


@pytest.mark.parametrize("dialect", DIALECTS)
@pytest.mark.parametrize("rtl_by", ["item", "mode"])
def test_plane_mission_takeoff_waypoints_loiter_then_rtl_loiters_over_home(dialect, rtl_by):
    f = Flight(dialect, vehicle="plane", **_plane_params(dialect))
    o = f.first
    wp1, wp2, loiter = (250.0, 0.0), (250.0, 250.0), (0.0, 250.0)
    items = [
        nav(NAV_TAKEOFF, alt=30.0),
        nav(NAV_WAYPOINT, *wp1, 40.0),
        nav(NAV_WAYPOINT, *wp2, 40.0),
        nav(NAV_LOITER_TIME, *loiter, 40.0, p1=15.0),
    ]
    if rtl_by == "item":
        items.append(do(NAV_RETURN_TO_LAUNCH))
    f.fly_mission(items)
    f.run_until(lambda f: o + 3 in f.seqs, 200.0)
    assert f.seqs == [o, o + 1, o + 2, o + 3]
    t_takeoff, p = f.reached_at(o)
    assert -p[2] == pytest.approx(30.0, abs=2.5)
    r = default_radius(f)
    for seq, ne in ((o + 1, wp1), (o + 2, wp2)):
        _, p = f.reached_at(seq)
        assert horizontal(p, ne) <= r + DEG_E7_M, (
            f"item {seq} reached {horizontal(p, ne):.1f} m away (radius {r})"
        )
    t_done, _ = f.reached_at(o + 3)
    t_in = f.entered(loiter, r, after_s=f.reached_at(o + 2)[0], down=-40.0)
    assert t_done - t_in == pytest.approx(15.0, abs=HOLD_TOLERANCE_S)

    if rtl_by == "mode":
        assert f.ap.request_mode(FlightMode.RTL) == cmdr.ACCEPTED
    f.run_until(lambda f: horizontal(f.position(), (0, 0)) < 150.0, 120.0)
    f.run(40.0)  # settle into the loiter over home
    t_settled = f.ap.t_s
    f.run(40.0)  # well over one circle
    circle = f.since(t_settled)
    loiter_radius = abs(f.ap.settings.plane.loiter_radius_m)
    distances = [horizontal(p, (0, 0)) for p in circle]
    assert sum(distances) / len(distances) == pytest.approx(loiter_radius, rel=0.15)
    assert max(distances) - min(distances) < 0.3 * loiter_radius
    assert all(abs(-p[2] - PLANE_RTL_ALT_M) < 3.0 for p in circle)
    assert f.ap.armed and not f.ap.landed
