"""Zhu 2017's formation keeping: coordination variables, second-order consensus (9), orders (10)-(12).

Method note: docs/methods/zhu2017_consensus.md section 2 (forms
reconstructed from the prose; the paper's equations are lost):
- (1) position coordination variable rho_iF = P_i + r_iF, r_iF the vector from U_i to its
  formation reference point: minus its slot, turned from the formation frame (x forward, y
  right, z down) into NED by the path's course at the plane (the formation turns with its path:
  outer planes fly larger radii). Its rate rho_iF' = v_i - psi_F' (d/dpsi R(psi)) s_i removes
  the slot's turning on an arc, where the outer plane must fly faster (on a line it is v_i);
- (9) desired acceleration a_i = - sum_j a_ij [(rho_iF - rho_jF) + gamma (rho_iF' - rho_jF')],
  per axis in the ground frame, over the neighbours the plane hears (a silent one drops out);
- (10)-(12) the acceleration as rates of speed, flight path and course, the exact inversion of
  the point-mass kinematics x' = V cos(gamma) cos(chi), y' = V cos(gamma) sin(chi), h' = V sin(gamma):
  V' = a.t, gamma' = a.n_v / V, chi' = a.n_h / (V cos(gamma)) (t along the velocity, n_h to the
  right, n_v up, orthonormal);
- (7)-(8) the paper's error measures (unit weights on the graph's edges, c of the config).
Pure functions on numpy vectors.
"""

from __future__ import annotations

import math

import numpy as np

from vehicles.frames import wrap_angle_rad

MIN_SPEED_MPS = 1.0  # below this a velocity has no direction (a plane at rest: tests only)


def slot_offset_ned_m(slot_m: np.ndarray, course_rad: float) -> np.ndarray:
    """The slot (formation frame: forward, right, down) turned into NED by the course."""
    c, s = math.cos(course_rad), math.sin(course_rad)
    return np.array([c * slot_m[0] - s * slot_m[1], s * slot_m[0] + c * slot_m[1], slot_m[2]])


def coordination_variables(
    position_ned_m: np.ndarray,
    velocity_ned_mps: np.ndarray,
    slot_m: np.ndarray,
    course_rad: float,
    turn_rate_radps: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(rho_iF, rho_iF') of (1): the formation reference point as this plane sees it, and its rate."""
    r = slot_offset_ned_m(slot_m, course_rad)
    r_rate = turn_rate_radps * np.array([-r[1], r[0], 0.0])
    return position_ned_m - r, velocity_ned_mps - r_rate


def consensus_acceleration(
    rho: np.ndarray, rho_rate: np.ndarray, i: int, weights: np.ndarray, heard: np.ndarray, gamma_s: float
) -> np.ndarray:
    """(9) for plane i: rho, rho_rate are (n, 3); weights[i, j] = a_ij; heard[j]: j's state is known."""
    a = np.zeros(3)
    for j in np.flatnonzero((weights[i] > 0.0) & heard):
        a -= weights[i, j] * ((rho[i] - rho[j]) + gamma_s * (rho_rate[i] - rho_rate[j]))
    return a


def flight_angles(velocity_ned_mps: np.ndarray, yaw_rad: float) -> tuple[float, float, float]:
    """(speed, course, flight-path angle) of a velocity (course = yaw when it is too slow)."""
    vn, ve, vd = (float(x) for x in velocity_ned_mps)
    speed = math.sqrt(vn * vn + ve * ve + vd * vd)
    if speed < MIN_SPEED_MPS:
        return MIN_SPEED_MPS, yaw_rad, 0.0
    return speed, math.atan2(ve, vn), math.asin(max(-1.0, min(1.0, -vd / speed)))


def rates_from_acceleration(
    accel_ned_mps2: np.ndarray, speed_mps: float, course_rad: float, gamma_rad: float
) -> tuple[float, float, float]:
    """(10)-(12): (V', gamma', chi') that give the acceleration (exact for the point mass)."""
    cg, sg = math.cos(gamma_rad), math.sin(gamma_rad)
    cc, sc = math.cos(course_rad), math.sin(course_rad)
    ax, ay, az = (float(x) for x in accel_ned_mps2)
    along = ax * cg * cc + ay * cg * sc - az * sg
    up = -ax * sg * cc - ay * sg * sc - az * cg
    right = -ax * sc + ay * cc
    return along, up / speed_mps, right / (speed_mps * max(cg, 0.1))


def formation_errors(
    i: int,
    rho: np.ndarray,
    speeds: np.ndarray,
    courses: np.ndarray,
    heard: np.ndarray,
    edges: np.ndarray,
    speed_ref_mps: float,
    heading_ref_rad: float,
    c: float,
) -> dict[str, float]:
    """(7)-(8) for plane i: position |sum_j (rho_i - rho_j)|; speed and heading c sum_j (x_i - x_j)
    + (1 - c)(x_i - x_i_ref) over the neighbours it hears (edges[i, j] = 1 where i hears j)."""
    nbrs = np.flatnonzero((edges[i] > 0.0) & heard)
    e_pos = np.sum(rho[i] - rho[nbrs], axis=0) if nbrs.size else np.zeros(3)
    e_v = c * float(np.sum(speeds[i] - speeds[nbrs])) + (1.0 - c) * (speeds[i] - speed_ref_mps)
    e_psi = c * sum(wrap_angle_rad(courses[i] - courses[j]) for j in nbrs) + (1.0 - c) * wrap_angle_rad(
        courses[i] - heading_ref_rad
    )
    return {"position_m": float(np.linalg.norm(e_pos)), "speed_mps": float(e_v), "heading_rad": float(e_psi)}
