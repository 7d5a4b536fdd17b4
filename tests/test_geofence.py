"""Geofence and rally-point geometry in the local NED frame about home."""

from __future__ import annotations

import math

import pytest

from sitl.autopilot import mission_items as mi
from sitl.autopilot.geofence import (
    FenceError,
    Geofence,
    RallyError,
    closest_return_point,
    rally_points_ned,
)
from sitl.autopilot.mission_items import MissionItem
from vehicles.frames import GeoPoint, ned_to_geodetic

HOME = GeoPoint(47.397742, 8.545594, 488.0)


def at(n: float, e: float) -> tuple[int, int]:
    g = ned_to_geodetic((n, e, 0.0), HOME)
    return round(g.lat_deg * 1e7), round(g.lon_deg * 1e7)


class FenceBuilder:
    """Fence items from NED corners, numbered as they are added."""

    def __init__(self) -> None:
        self.items: list[MissionItem] = []

    def _add(self, command: int, n: float, e: float, p1: float, p2: float = 0.0, z: float = 0.0) -> None:
        x, y = at(n, e)
        seq = len(self.items)
        self.items.append(MissionItem(seq, 5, command, param1=p1, param2=p2, x=x, y=y, z=z, mission_type=1))

    def polygon(self, corners, inclusion: bool = True, group: int = 0, count: int | None = None):
        cmd = mi.FENCE_POLYGON_VERTEX_INCLUSION if inclusion else mi.FENCE_POLYGON_VERTEX_EXCLUSION
        for n, e in corners:
            self._add(cmd, n, e, len(corners) if count is None else count, group)
        return self

    def circle(self, n, e, radius, inclusion: bool = True, group: int = 0):
        cmd = mi.FENCE_CIRCLE_INCLUSION if inclusion else mi.FENCE_CIRCLE_EXCLUSION
        self._add(cmd, n, e, radius, group)
        return self

    def fence(self, **kw) -> Geofence:
        return Geofence.from_items(self.items, HOME, **kw)


SQUARE = [(-100, -100), (-100, 100), (100, 100), (100, -100)]
# A U opening north: the notch is 20 < n <= 100, -20 < e < 20.
U_SHAPE = [(-100, -100), (-100, 100), (100, 100), (100, 20), (20, 20), (20, -20), (100, -20), (100, -100)]


def test_convex_polygon_inside_and_outside():
    gf = FenceBuilder().polygon(SQUARE).fence()
    assert not gf.empty and len(gf.inclusions) == 1
    assert gf.breach((0, 0, -10)) is None
    assert gf.breach((99, -99, -10)) is None
    assert gf.breach((101, 0, -10)) == "outside inclusion polygon 1"
    assert gf.breach((0, -150, 0)) == "outside inclusion polygon 1"
    zone = gf.inclusions[0]
    assert zone.first_seq == 0 and zone.vertices[0] == pytest.approx((-100, -100), abs=0.02)


def test_concave_polygon_and_segment_through_the_notch():
    gf = FenceBuilder().polygon(U_SHAPE).fence()
    assert gf.breach((0, 0, -10)) is None
    assert gf.breach((60, -60, -10)) is None  # left arm
    assert gf.breach((60, 60, -10)) is None  # right arm
    assert gf.breach((60, 0, -10)) == "outside inclusion polygon 1"  # the notch
    # Both ends inside, the straight line between the arms crosses the notch.
    r = gf.segment_breach((60, -60, -10), (60, 60, -10))
    assert r is not None and r.startswith("outside inclusion polygon 1")
    assert "40.0 m along the segment" in r
    assert gf.segment_breach((0, -60, -10), (0, 60, -10)) is None  # below the notch
    assert gf.segment_breach((0, 0, -10), (60, 0, -10)).startswith("end point outside")
    assert gf.segment_breach((150, 0, -10), (0, 0, -10)).startswith("start point outside")


def test_circles_and_exclusion_zones():
    gf = (
        FenceBuilder()
        .circle(0, 0, 150)
        .polygon([(10, 10), (10, 40), (40, 40), (40, 10)], inclusion=False)
        .circle(-50, -50, 10, inclusion=False)
        .circle(80, -80, 5, inclusion=False)
        .fence()
    )
    assert gf.breach((0, 0, -5)) is None
    assert gf.breach((149, 0, -5)) is None
    assert gf.breach((151, 0, -5)) == "outside inclusion circle 1"
    assert gf.breach((25, 25, -5)) == "inside exclusion polygon 1"
    assert gf.breach((-52, -49, -5)) == "inside exclusion circle 1"
    assert gf.breach((80, -81, -5)) == "inside exclusion circle 2"
    # Both ends outside the exclusion circle, the segment passes through it.
    r = gf.segment_breach((-50, -80, -5), (-50, -20, -5))
    assert r is not None and r.startswith("inside exclusion circle 1") and "20.0 m along" in r
    assert gf.segment_breach((-50, -80, -5), (-80, -80, -5)) is None
    # ... and through the exclusion polygon.
    assert gf.segment_breach((0, 25, -5), (60, 25, -5)).startswith("inside exclusion polygon 1")


def test_altitude_and_distance_limits():
    gf = Geofence(max_alt_m=60.0, max_dist_m=200.0)
    assert not gf.empty
    assert gf.breach((0, 0, -59.9)) is None
    assert gf.breach((0, 0, -61.2)) == "altitude 61.2 m above the 60.0 m limit"
    assert gf.breach((150, 150, -10)) == "212.1 m from home, beyond the 200.0 m limit"
    assert gf.segment_breach((0, 0, -10), (100, 0, -50)) is None
    assert gf.segment_breach((0, 0, -10), (100, 0, -70)).startswith("end point altitude 70.0 m")
    assert gf.segment_breach((-150, 100, -10), (150, 100, -10)) is None  # a chord stays inside
    assert gf.segment_breach((-150, 190, -10), (0, 0, -10)).startswith("start point 242.1 m from home")
    off = gf.with_limits(0.0, 0.0)
    assert off.empty and off.breach((1000, 0, -500)) is None
    polygon_with_limits = FenceBuilder().polygon(SQUARE).fence(max_alt_m=30.0)
    assert polygon_with_limits.breach((0, 0, -31)).startswith("altitude 31.0 m")


def test_several_inclusion_zones_all_any_and_groups():
    b = FenceBuilder().circle(0, 0, 50, group=0).circle(0, 200, 50, group=1).circle(0, 30, 50, group=0)
    all_ = b.fence()  # PX4 and ArduPilot by default: inside every inclusion zone
    assert all_.breach((0, 10, -5)) == "outside inclusion circle 2"  # in circles 1 and 3 only
    assert FenceBuilder().circle(0, 0, 50).circle(0, 30, 50).fence().breach((0, 10, -5)) is None
    any_ = b.fence(inclusion="any")  # ArduPilot FENCE_OPTIONS INCLUSION_UNION
    assert any_.breach((0, 200, -5)) is None
    assert any_.breach((0, 120, -5)).startswith("outside every inclusion zone")
    groups = b.fence(inclusion="groups")  # MAVLink: all zones of one group
    assert groups.breach((0, 10, -5)) is None  # group 0: circles 1 and 3
    assert groups.breach((0, 200, -5)) is None  # group 1: circle 2
    assert groups.breach((0, -40, -5)).startswith("outside every inclusion group")
    # A segment from one zone to the other leaves the union in the gap between them.
    r = any_.segment_breach((0, 40, -5), (0, 190, -5))
    assert r is not None and "40.0 m along" in r
    with pytest.raises(ValueError):
        b.fence(inclusion="some")


def test_bad_vertex_count_raises_naming_the_item():
    with pytest.raises(FenceError, match=r"item 0: .*vertex count param1 2: a polygon needs at least 3"):
        FenceBuilder().polygon([(0, 0), (0, 10)]).fence()
    with pytest.raises(
        FenceError, match=r"item 4: vertex 4 of the 4-vertex .* starting at item 1 is FENCE_CIRCLE_EXCLUSION"
    ):
        FenceBuilder().circle(0, 0, 50).polygon(SQUARE[:3], count=4).circle(0, 0, 10, inclusion=False).fence()
    with pytest.raises(FenceError, match=r"item 1: .*polygon of 4 vertices starting here has only 3"):
        FenceBuilder().circle(0, 0, 50).polygon(SQUARE[:3], count=4).fence()
    with pytest.raises(FenceError, match=r"item 0: FENCE_CIRCLE_EXCLUSION radius param1 0"):
        FenceBuilder().circle(0, 0, 0, inclusion=False).fence()
    wrong = [MissionItem(0, 5, mi.NAV_WAYPOINT, x=at(0, 0)[0], y=at(0, 0)[1], mission_type=1)]
    with pytest.raises(FenceError, match=r"item 0: command 16 \(NAV_WAYPOINT\) is not a fence command"):
        Geofence.from_items(wrong, HOME)
    local = [MissionItem(0, 1, mi.FENCE_CIRCLE_INCLUSION, param1=10, mission_type=1)]
    with pytest.raises(FenceError, match="item 0: frame 1"):
        Geofence.from_items(local, HOME)
    assert issubclass(FenceError, ValueError)


def test_return_point_and_empty_fence():
    x, y = at(30, -40)
    items = [MissionItem(0, 6, mi.FENCE_RETURN_POINT, x=x, y=y, z=15.0, mission_type=1)]
    gf = Geofence.from_items(items, HOME)
    assert gf.empty and gf.breach((500, 500, -500)) is None
    assert gf.return_point_ned == pytest.approx((30, -40, -15), abs=0.05)
    assert Geofence().empty and Geofence.from_items([], HOME).segment_breach((0, 0, 0), (1e4, 0, 0)) is None


def test_fence_built_from_an_upload_matches_validation():
    items = FenceBuilder().polygon(U_SHAPE).circle(0, 0, 5, inclusion=False).items
    assert mi.validate(items, mi.FENCE) is None
    assert Geofence.from_items(items, HOME).breach((0, 3, -1)) == "inside exclusion circle 1"


# ---------------------------------------------------------------------- rally points
def rally_items():
    (x1, y1), (x2, y2) = at(300, 0), at(0, -120)
    return [
        MissionItem(
            0, mi.FRAME_GLOBAL_RELATIVE_ALT_INT, mi.NAV_RALLY_POINT, x=x1, y=y1, z=20.0, mission_type=2
        ),
        MissionItem(1, mi.FRAME_GLOBAL_INT, mi.NAV_RALLY_POINT, x=x2, y=y2, z=498.0, mission_type=2),
    ]


def test_rally_points_in_ned_by_frame():
    pts = rally_points_ned(rally_items(), HOME)
    assert pts[0] == pytest.approx((300, 0, -20), abs=0.05)  # 20 m above home
    assert pts[1] == pytest.approx((0, -120, -10), abs=0.05)  # 498 m AMSL, home at 488 m
    with pytest.raises(RallyError, match=r"item 0: command 16 \(NAV_WAYPOINT\) is not NAV_RALLY_POINT"):
        rally_points_ned([MissionItem(0, 6, mi.NAV_WAYPOINT, mission_type=2)], HOME)
    with pytest.raises(RallyError, match="item 0: rally point altitude"):
        rally_points_ned([MissionItem(0, 6, mi.NAV_RALLY_POINT, z=math.nan, mission_type=2)], HOME)


def test_closest_return_point():
    pts = rally_points_ned(rally_items(), HOME)
    home = (0.0, 0.0, 0.0)
    # Near the first rally point: it wins over home.
    assert closest_return_point((280, 10, -30), pts) == pytest.approx(pts[0])
    # Near the second (horizontal distance decides, not altitude).
    assert closest_return_point((0, -100, -400), pts) == pytest.approx(pts[1])
    # Nearer home than any rally point: home.
    assert closest_return_point((20, 20, -30), pts) == home
    assert closest_return_point((20, 20, -30), pts, include_home=False) == pytest.approx(pts[1])
    # ArduPilot RALLY_LIMIT_KM: the nearest rally point is too far, home it is.
    assert closest_return_point((280, 10, -30), pts, limit_m=10.0) == home
    assert closest_return_point((280, 10, -30), []) == home
    assert closest_return_point((5, 0, 0), [(10, 0, -5)], home_ned=(0, 0, 0)) == home  # a tie: home
    assert closest_return_point((500, 0, 0), [], home_ned=(1, 2, 3)) == (1, 2, 3)
