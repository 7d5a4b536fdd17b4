"""Frames and rotations, in one place for the whole project.

Conventions:
- Local frames are NED (x north, y east, z down), origin at a geodetic point.
- Body frame is FRD (x forward, y right, z down).
- Quaternions are (w, x, y, z) and rotate body vectors into NED: v_ned = q * v_body * q^-1.
- Euler angles are the aerospace ZYX sequence: yaw (psi), pitch (theta), roll (phi).
- The dashboard draws in ENU (x east, y north, z up).

Geodetic conversions go through WGS-84 ECEF exactly (no flat-earth approximation), so
positions stay consistent between a vehicle's own home frame and the mission's origin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# WGS-84
_A_M = 6378137.0
_F = 1.0 / 298.257223563
_E2 = _F * (2.0 - _F)
_B_M = _A_M * (1.0 - _F)
_EP2 = (_A_M * _A_M - _B_M * _B_M) / (_B_M * _B_M)


@dataclass(frozen=True, slots=True)
class GeoPoint:
    """A WGS-84 point: latitude and longitude in degrees, altitude above the ellipsoid in m."""

    lat_deg: float
    lon_deg: float
    alt_m: float


def wrap_angle_rad(angle_rad: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    wrapped = math.fmod(angle_rad + math.pi, 2.0 * math.pi)
    if wrapped <= 0.0:
        wrapped += 2.0 * math.pi
    return wrapped - math.pi


def geodetic_to_ecef(point: GeoPoint) -> np.ndarray:
    lat = math.radians(point.lat_deg)
    lon = math.radians(point.lon_deg)
    sin_lat = math.sin(lat)
    n = _A_M / math.sqrt(1.0 - _E2 * sin_lat * sin_lat)
    cos_lat = math.cos(lat)
    return np.array(
        [
            (n + point.alt_m) * cos_lat * math.cos(lon),
            (n + point.alt_m) * cos_lat * math.sin(lon),
            (n * (1.0 - _E2) + point.alt_m) * sin_lat,
        ]
    )


def ecef_to_geodetic(ecef: np.ndarray) -> GeoPoint:
    """Bowring's method with two refinements: sub-millimetre for any altitude used here."""
    x, y, z = float(ecef[0]), float(ecef[1]), float(ecef[2])
    lon = math.atan2(y, x)
    p = math.hypot(x, y)
    theta = math.atan2(z * _A_M, p * _B_M)
    lat = math.atan2(z + _EP2 * _B_M * math.sin(theta) ** 3, p - _E2 * _A_M * math.cos(theta) ** 3)
    for _ in range(2):
        sin_lat = math.sin(lat)
        n = _A_M / math.sqrt(1.0 - _E2 * sin_lat * sin_lat)
        alt = p / math.cos(lat) - n if abs(lat) < math.radians(89.0) else z / sin_lat - n * (1 - _E2)
        lat = math.atan2(z, p * (1.0 - _E2 * n / (n + alt)))
    sin_lat = math.sin(lat)
    n = _A_M / math.sqrt(1.0 - _E2 * sin_lat * sin_lat)
    alt = p / math.cos(lat) - n if abs(lat) < math.radians(89.0) else z / sin_lat - n * (1 - _E2)
    return GeoPoint(math.degrees(lat), math.degrees(lon), alt)


def _ecef_to_ned_matrix(origin: GeoPoint) -> np.ndarray:
    lat = math.radians(origin.lat_deg)
    lon = math.radians(origin.lon_deg)
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    return np.array(
        [
            [-sl * co, -sl * so, cl],
            [-so, co, 0.0],
            [-cl * co, -cl * so, -sl],
        ]
    )


def geodetic_to_ned(point: GeoPoint, origin: GeoPoint) -> np.ndarray:
    """Position of `point` in the NED frame whose origin is `origin` (metres)."""
    delta = geodetic_to_ecef(point) - geodetic_to_ecef(origin)
    return _ecef_to_ned_matrix(origin) @ delta


def ned_to_geodetic(ned_m, origin: GeoPoint) -> GeoPoint:
    """Inverse of geodetic_to_ned."""
    ecef = geodetic_to_ecef(origin) + _ecef_to_ned_matrix(origin).T @ np.asarray(ned_m, dtype=float)
    return ecef_to_geodetic(ecef)


def ned_to_enu(v) -> np.ndarray:
    """Swap a NED vector (or an (..., 3) array of them) into ENU."""
    a = np.asarray(v, dtype=float)
    return np.stack([a[..., 1], a[..., 0], -a[..., 2]], axis=-1)


def quat_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> tuple[float, float, float, float]:
    """ZYX Euler angles -> quaternion (w, x, y, z), body FRD to NED."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_from_quat(q) -> tuple[float, float, float]:
    """Quaternion (w, x, y, z) -> (roll, pitch, yaw) in rad."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if s > 1.0 else -1.0 if s < -1.0 else s)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def quat_multiply(a, b) -> tuple[float, float, float, float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


_S = math.sqrt(0.5)
_Q_NED_TO_ENU = (0.0, _S, _S, 0.0)  # 180 deg about (north + east): swaps N/E, flips down
_Q_FLU_TO_FRD = (0.0, 1.0, 0.0, 0.0)  # 180 deg about forward


def quat_ned_frd_to_enu_flu(q) -> tuple[float, float, float, float]:
    """Re-express a body(FRD)->NED attitude as body(FLU)->ENU, for drawing in ENU."""
    return quat_multiply(quat_multiply(_Q_NED_TO_ENU, q), _Q_FLU_TO_FRD)


def rotation_matrix_from_quat(q) -> np.ndarray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def yaw_rotation(yaw_rad: float) -> np.ndarray:
    """Rotation about +z (down) by yaw: formation/body frame (x fwd, y right) -> NED."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
