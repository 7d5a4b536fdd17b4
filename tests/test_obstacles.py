"""Obstacle geometry and the convexified obstacle/separation constraints the MPC planners use."""

import math

import numpy as np
import pytest

from gcs.obstacles import (
    Cylinder,
    Prism,
    as_prism,
    detour,
    detour_direction,
    in_inflation_only,
    polytope_segment_enters,
    relative_steps_enter_box,
    resample_polyline,
    route_around,
    step_crosses,
)
from gcs.planners.obstacle_constraints import pair_separation_rows, segment_halfspaces

TRIANGLE = [[10.0, -3.0], [14.0, -3.0], [12.0, 1.5]]


def test_prism_inside_outside_and_winding():
    p = Prism(TRIANGLE, 0.0, 30.0)
    clockwise = Prism(TRIANGLE[::-1], 0.0, 30.0)
    for q in ([12, -1, -5], [12, -1, -40], [5, 0, -5], [12, -3, -5]):
        assert p.contains(q) == clockwise.contains(q)
    assert p.contains([12, -1, -5])
    assert not p.contains([12, -1, -40])  # above the top
    assert not p.contains([12, -3, -5])  # on a face: not inside


def test_prism_refuses_concave_or_flat_polygons():
    with pytest.raises(ValueError, match="not convex"):
        Prism([[0, 0], [4, 0], [1, 1], [0, 4]], 0, 1)
    with pytest.raises(ValueError, match="no area"):
        Prism([[0, 0], [1, 1], [2, 2]], 0, 1)
    with pytest.raises(ValueError, match="alt_min_m < alt_max_m"):
        Prism(TRIANGLE, 5, 5)


def test_segments_through_between_and_over():
    p = Prism(TRIANGLE, 0.0, 30.0)
    assert p.segment_intersects([0, -1, -5], [25, -1, -5])
    assert not p.segment_intersects([0, -5, -5], [25, -5, -5])  # passes south-west of it
    assert not p.segment_intersects([0, -1, -35], [25, -1, -35])  # flies over the top
    assert p.segment_intersects([0, -1, -35], [25, -1, -5])  # descends into it
    assert not p.segment_intersects([10, -3, -5], [14, -3, -5])  # rides a face


def test_inflated_prism_contains_the_original_grown_by_the_margin():
    p = Prism(TRIANGLE, 0.0, 30.0)
    big = p.inflated(0.5)
    a, b = p.halfspaces_2d()
    rng = np.random.default_rng(3)
    for q in rng.uniform([6, -7], [18, 5], size=(400, 2)):
        # distance to the triangle <= 0.5 (and not inside) -> inside the grown one
        if 0 < p.horizontal_distance_m([*q, -5]) < 0.5:
            assert big.contains([*q, -5])
    assert big.alt_min_m == -0.5 and big.alt_max_m == 30.5


def test_cylinder_segments_are_exact():
    c = Cylinder([12.0, 0.0], 0.4, 0.0, 10.0)
    assert c.segment_intersects([11, 0, -5], [13, 0, -5])
    assert not c.segment_intersects([11, 0.41, -5], [13, 0.41, -5])
    assert c.segment_intersects([11, 0.39, -5], [13, 0.39, -5])
    assert not c.segment_intersects([11, 0, -11], [13, 0, -11])
    assert c.as_prism(6).contains([12.0, 0.39, -5])  # the circumscribed polygon covers it
    assert math.isclose(c.horizontal_distance_m([15, 0, 0]), 2.6)


def test_convexified_obstacle_rows_keep_every_segment_out():
    """Whatever points satisfy the chosen half-planes (both ends of each segment), no segment
    between them crosses the obstacle: the guarantee holds between samples."""
    p = Prism(TRIANGLE, 0.0, 30.0).inflated(0.3)
    a, b = p.halfspaces_2d()
    rng = np.random.default_rng(7)
    path = np.column_stack([np.linspace(0, 25, 9), np.zeros(9)])  # straight through it
    g, h = segment_halfspaces(a, b, path)
    checked = 0
    for _ in range(3000):
        pts = path + rng.normal(0, 2.5, size=path.shape)
        pts[0] = path[0]
        ok = all(g[t] @ pts[t] >= h[t] and g[t] @ pts[t + 1] >= h[t] for t in range(len(g)))
        if ok:
            checked += 1
            for t in range(len(g)):
                assert not p.segment_intersects([*pts[t], -5], [*pts[t + 1], -5])
    assert checked > 50


def test_first_segment_uses_a_face_the_current_position_is_outside_of():
    p = Prism([[0, 0], [2, 0], [2, 2], [0, 2]], 0, 5)
    a, b = p.halfspaces_2d()
    # Start just south of the box's west face line but well west: only faces it is outside of.
    path = np.array([[-1.0, 1.0], [3.0, 1.0]])
    g, h = segment_halfspaces(a, b, path)
    assert g[0] @ path[0] >= h[0]


def test_far_segments_are_switched_off():
    p = Prism(TRIANGLE, 0.0, 30.0)
    a, b = p.halfspaces_2d()
    path = np.array([[-50.0, 0], [-48, 0], [-46, 0]])
    g, h = segment_halfspaces(a, b, path, active_within_m=5.0)
    assert np.isnan(g).all() and np.isnan(h).all()


def test_pair_rows_pick_the_widest_axis_and_side():
    # Step 1: +north is 0.8 m or more throughout; step 2 swings to the south-east: +north still
    # has the largest worst case (0.1 m) of the four sides.
    g, h = pair_separation_rows(np.array([[1.0, 0.2], [0.8, 0.3], [0.1, -0.9]]), 0.5)
    assert g.tolist() == [[1.0, 0.0], [1.0, 0.0]]
    g, _ = pair_separation_rows(np.array([[0.1, -0.9], [0.2, -1.2]]), 0.5)
    assert g.tolist() == [[0.0, -1.0]]
    assert np.all(h == 0.5)


def test_polytope_segment_enters_matches_the_prism_in_3d_and_ignores_touching():
    box = Prism([[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]], 0.0, 10.0)
    a, b = box.halfspaces()
    through, over = ([-1.0, 1.0, -5.0], [5.0, 1.0, -5.0]), ([-1.0, 1.0, -11.0], [5.0, 1.0, -11.0])
    along_face = ([0.0, -1.0, -5.0], [0.0, 3.0, -5.0])  # in the plane of the north = 0 face
    assert polytope_segment_enters(a, b, *through) and box.segment_intersects(*through)
    assert not polytope_segment_enters(a, b, *over) and not box.segment_intersects(*over)
    assert not polytope_segment_enters(a, b, *along_face) and not box.segment_intersects(*along_face)
    a2, b2 = box.halfspaces_2d()
    assert polytope_segment_enters(a2, b2, [-1.0, 1.0], [1.0, 1.0])  # 2-D footprint, ends inside
    assert not polytope_segment_enters(a2, b2, [-1.0, 3.0], [5.0, 3.0])  # passes north of it


# ---------------------------------------------------------------------------------------------
# Moved from gcs/planners/central_mpc (issue 12)

SQUARE = Prism([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]], 0.0, 10.0)


def test_detour_direction_slides_along_the_pressed_face_towards_the_shorter_way_round():
    a, b = SQUARE.halfspaces_2d()
    # held 0.3 m south of the box's south face (north = 0) near its west end, the goal behind it
    path = np.array([[-0.3, 0.5]] * 4)
    faces, _ = segment_halfspaces(a, b, path)
    no_reach = np.zeros((3, 2))
    goal = np.array([5.0, 0.5])
    push = detour_direction(a, b, faces, SQUARE.footprint_ne_m(), path, goal, 0.0, no_reach, 0.5)
    np.testing.assert_allclose(push, [0.0, -1.0], atol=1e-12)  # round the west corner (0, 0)
    east_end = np.array([[-0.3, 1.6]] * 4)
    faces, _ = segment_halfspaces(a, b, east_end)
    push = detour_direction(
        a, b, faces, SQUARE.footprint_ne_m(), east_end, np.array([5.0, 1.6]), 0.0, no_reach, 0.5
    )
    np.testing.assert_allclose(push, [0.0, 1.0], atol=1e-12)  # round the east corner (0, 2)
    # not pressed (1 m off the face), or the goal not behind the face: no push
    far = np.array([[-1.0, 0.5]] * 4)
    faces_far, _ = segment_halfspaces(a, b, far)
    assert detour_direction(a, b, faces_far, SQUARE.footprint_ne_m(), far, goal, 0.0, no_reach, 0.5) is None
    faces, _ = segment_halfspaces(a, b, path)
    away = np.array([-5.0, 0.5])
    assert detour_direction(a, b, faces, SQUARE.footprint_ne_m(), path, away, 0.0, no_reach, 0.5) is None
    # the rows' tightening counts as pressing: 1 m off with 0.6 m of reach is pressed
    reach = np.full((3, 2), 0.6)
    assert detour_direction(a, b, faces_far, SQUARE.footprint_ne_m(), far, goal, 0.0, reach, 0.5) is not None


def test_relative_steps_enter_the_inf_norm_box_between_samples_not_on_its_face():
    clear = [[1.0, 1.0], [-1.0, 1.0]]  # 1 m east all along
    corner = [[1.0, -0.2], [-0.2, 1.0]]  # both ends 1 m out, the middle (0.4, 0.4) inside
    face = [[0.5, -1.0], [0.5, 1.0]]  # along the face north = 0.5: touching is not entering
    rel = np.stack([clear, corner, face], axis=1)  # (T+1, P, d)
    assert relative_steps_enter_box(rel, 0.5).tolist() == [False, True, False]
    two_steps = np.array([corner + [[-1.0, 2.0]]]).transpose(1, 0, 2)  # enters on step 0 only
    assert relative_steps_enter_box(two_steps, 0.5).tolist() == [True]
    assert relative_steps_enter_box(two_steps, 0.5, from_step=1).tolist() == [False]


def test_in_inflation_only_in_3d_and_on_the_footprint_in_2d():
    grown = SQUARE.inflated(0.3)
    assert in_inflation_only(grown, SQUARE, np.array([-0.1, 1.0, -5.0]))
    assert not in_inflation_only(grown, SQUARE, np.array([1.0, 1.0, -5.0]))  # inside the box itself
    assert not in_inflation_only(grown, SQUARE, np.array([-1.0, 1.0, -5.0]))  # outside both
    assert not in_inflation_only(grown, SQUARE, np.array([-0.1, 1.0, -20.0]))  # above both
    assert in_inflation_only(grown, SQUARE, np.array([-0.1, 1.0]))  # 2-D: any altitude
    assert not in_inflation_only(grown, SQUARE, np.array([1.0, 1.0]))


def test_step_crosses_a_footprint_at_any_altitude_in_2d():
    over = (np.array([-1.0, 1.0, -15.0]), np.array([3.0, 1.0, -15.0]))  # 5 m above the top
    assert not step_crosses(SQUARE, *over)
    assert step_crosses(SQUARE, over[0][:2], over[1][:2])
    assert not step_crosses(SQUARE, np.array([-1.0, 3.0]), np.array([3.0, 3.0]))  # north of it
    pole = Cylinder(np.array([1.0, 1.0]), 0.5, 0.0, 10.0)
    assert step_crosses(pole, np.array([-1.0, 1.0]), np.array([3.0, 1.0]))


# Routing round an obstacle (as_prism, detour, route_around, resample_polyline)

SQUARE_NE_M = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]


def test_as_prism_keeps_a_prism_and_circumscribes_a_cylinder():
    p = Prism(SQUARE_NE_M, 0.0, 5.0)
    assert as_prism(p) is p
    c = Cylinder(np.array([3.0, 4.0]), 0.5, 0.0, 2.0)
    octagon = as_prism(c)
    assert isinstance(octagon, Prism) and len(octagon.vertices_ne_m) == 8
    assert np.allclose(octagon.halfspaces()[0], c.halfspaces()[0])
    with pytest.raises(TypeError, match="Prism or Cylinder"):
        as_prism("box")


def test_detour_puts_the_inside_points_on_one_face():
    a, b = Prism(SQUARE_NE_M, 0.0, 5.0).halfspaces()
    # Straight through the middle, slightly off-centre: every inside point onto one side face.
    path = np.column_stack([np.linspace(-3.0, 3.0, 13), np.full(13, 0.2), np.full(13, -2.0)])
    out = detour(path, a, b, 0.1)
    inside = np.all(path @ a.T < b + 0.1, axis=1)
    assert inside.sum() == 5
    assert np.allclose(out[inside, 1], 1.1)  # the east face of the square grown by 0.1 m
    assert np.array_equal(out[~inside], path[~inside])  # points outside are left alone
    assert np.all(np.max(out @ a.T - (b + 0.1), axis=1) >= -1e-12)
    clear = path + np.array([0.0, 5.0, 0.0])
    assert detour(clear, a, b, 0.1) is clear


def test_route_around_takes_the_shorter_side_and_stays_outside():
    box = Prism(SQUARE_NE_M, 0.0, 5.0)
    start, end = np.array([-3.0, 0.3, -2.0]), np.array([3.0, 0.3, -1.0])
    route = route_around(start, end, box, 0.05)
    assert np.array_equal(route[0], start) and np.array_equal(route[-1], end)
    assert np.all(route[1:-1, 1] > 1.0)  # round the east side (the start is east of the centre)
    grown = box.inflated(0.05)
    for p, q in zip(route[:-1], route[1:], strict=True):
        assert not grown.segment_intersects(p, q)
    assert np.all(np.diff(route[:, 2]) >= 0.0)  # the down coordinate interpolated along it
    # Nothing in the way: the straight line; start inside: the straight line too.
    assert len(route_around(start, start + np.array([0.0, 5.0, 0.0]), box, 0.05)) == 2
    inside = route_around(np.array([0.0, 0.0, -2.0]), end, box, 0.05)
    assert np.array_equal(inside, [[0.0, 0.0, -2.0], end])


def test_resample_polyline_by_arc_length():
    line = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 3.0, 0.0]])
    pts = resample_polyline(line, np.array([0.0, 0.25, 0.5, 1.0]))
    assert np.allclose(pts, [[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 3, 0]])
