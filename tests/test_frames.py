"""Frame conversions: geodetic <-> NED, NED <-> ENU, attitudes for the ENU dashboard."""

import math

import numpy as np
import pytest

from vehicles.frames import (
    GeoPoint,
    euler_from_quat,
    geodetic_to_ned,
    ned_to_enu,
    ned_to_geodetic,
    quat_from_euler,
    quat_ned_frd_to_enu_flu,
    rotation_matrix_from_quat,
    wrap_angle_rad,
    yaw_rotation,
)

ORIGIN = GeoPoint(1.2966, 103.7764, 15.0)


def test_geodetic_round_trip_is_submillimetre():
    for ned in ([0, 0, 0], [100.0, -250.0, -30.0], [-5000.0, 3000.0, 12.5]):
        back = geodetic_to_ned(ned_to_geodetic(ned, ORIGIN), ORIGIN)
        assert np.allclose(back, ned, atol=1e-4)


def test_north_east_down_directions():
    north = ned_to_geodetic([111.32, 0, 0], ORIGIN)
    assert north.lat_deg > ORIGIN.lat_deg and abs(north.lon_deg - ORIGIN.lon_deg) < 1e-9
    # One degree of latitude is about 110.6 km near the equator.
    assert (north.lat_deg - ORIGIN.lat_deg) * 110_574 == pytest.approx(111.32, rel=2e-3)
    east = ned_to_geodetic([0, 50.0, 0], ORIGIN)
    assert east.lon_deg > ORIGIN.lon_deg
    up = ned_to_geodetic([0, 0, -10.0], ORIGIN)
    assert up.alt_m == pytest.approx(25.0, abs=1e-6)


def test_ned_enu_swap():
    assert np.allclose(ned_to_enu([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    batch = ned_to_enu(np.array([[1.0, 2.0, -5.0], [0.0, -1.0, 0.0]]))
    assert np.allclose(batch, [[2.0, 1.0, 5.0], [-1.0, 0.0, 0.0]])


def test_wrap_angle():
    assert wrap_angle_rad(math.pi) == pytest.approx(math.pi)
    assert wrap_angle_rad(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle_rad(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle_rad(-0.1 + 4 * math.pi) == pytest.approx(-0.1)


def test_euler_quaternion_round_trip_and_matrix():
    rng = np.random.default_rng(3)
    for _ in range(50):
        roll, pitch, yaw = rng.uniform(-1.4, 1.4), rng.uniform(-1.4, 1.4), rng.uniform(-3.1, 3.1)
        q = quat_from_euler(roll, pitch, yaw)
        assert np.allclose(euler_from_quat(q), (roll, pitch, yaw), atol=1e-9)
        r = rotation_matrix_from_quat(q)
        cz, sz, cy, sy, cx, sx = (
            math.cos(yaw),
            math.sin(yaw),
            math.cos(pitch),
            math.sin(pitch),
            math.cos(roll),
            math.sin(roll),
        )
        rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
        ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
        rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
        assert np.allclose(r, rz @ ry @ rx, atol=1e-12)


def test_attitude_re_expressed_in_enu_rotates_vectors_consistently():
    ned_to_enu_m = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]], dtype=float)
    flu_to_frd = np.diag([1.0, -1.0, -1.0])
    rng = np.random.default_rng(7)
    for _ in range(50):
        q = quat_from_euler(*rng.uniform(-1.0, 1.0, 3))
        expected = ned_to_enu_m @ rotation_matrix_from_quat(q) @ flu_to_frd
        assert np.allclose(rotation_matrix_from_quat(quat_ned_frd_to_enu_flu(q)), expected, atol=1e-12)


def test_yaw_rotation_turns_forward_into_heading():
    assert np.allclose(yaw_rotation(math.pi / 2) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])  # heading east
    assert np.allclose(
        yaw_rotation(math.pi / 2) @ [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]
    )  # right of east is south
