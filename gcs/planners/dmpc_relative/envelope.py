"""What one UAV may do in the dmpc_relative QP: the paper's per-axis limits and the plane's envelope.

Method note: docs/methods/dmpc_relative_sensing_2022.md section 5 (the limits and the reading of
their units) and "Implementation notes" (the plane rows). Every UAV: per axis |u| <= 12 m/s^2 (the
virtual input, an acceleration; printed "12 m/s"), |v| <= 20 m/s, |u(k) - u(k-1)| <= 10 m/s^2
per 0.1 s step. A quad's horizontal acceleration is also capped at g tan(max tilt) and its
vertical speeds and accelerations at PX4's multicopter defaults (project choices: what its
onboard controller can follow). A plane adds, linearised about its current course t (unit,
horizontal) and its normal n (project choices, the paper gives no minimum speed):
- airspeed window: V_min + margin <= t.v <= V_max (half-space inner approximation of the
  non-convex |v| >= V_min), and the cuts d.v <= V_max along t turned by +-20, +-40 deg (an
  outer approximation of |v_h| <= V_max; the guidance clamps the rest);
- the first-order airspeed loop (tau_v): the airspeed command V + tau_v t.u stays in the
  envelope, t.u + t.v / tau_v in [V_min, V_max] / tau_v (exact for the plane's speed lag);
- the turn-rate limit of a coordinated turn at the bank limit, omega <= g tan(phi_max) / V,
  i.e. |n.u| <= g tan(phi_max);
- the climb loop (tau_climb): the climb command -v_d - tau_climb u_d within [-sink, climb].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehicles.control.setpoint import FlightLimits
from vehicles.fixed_wing import GRAVITY_MPS2, FixedWingParams

SPEED_CUT_ANGLES_RAD = tuple(math.radians(a) for a in (-40.0, -20.0, 20.0, 40.0))
# PX4 multicopter defaults for the vertical channel [MPC_ACC_UP_MAX, MPC_ACC_DOWN_MAX]
QUAD_MAX_UP_ACCEL_MPS2 = 4.0
QUAD_MAX_DOWN_ACCEL_MPS2 = 3.0


@dataclass(frozen=True, slots=True)
class PlaneEnvelope:
    """The plane's convexified envelope (module docstring), from its FixedWingParams."""

    min_speed_mps: float  # V_min + margin
    max_speed_mps: float
    tau_airspeed_s: float
    tau_heading_s: float
    tau_climb_s: float
    max_lateral_accel_mps2: float  # g tan(phi_max)
    max_climb_mps: float
    max_sink_mps: float


@dataclass(frozen=True, slots=True)
class Envelope:
    """Per-axis bounds (NED) of the input, its change per step and the velocity; the plane rows."""

    input_low_mps2: np.ndarray
    input_high_mps2: np.ndarray
    max_input_change_mps2: float
    velocity_low_mps: np.ndarray
    velocity_high_mps: np.ndarray
    plane: PlaneEnvelope | None = None


def quad_envelope(
    max_input_mps2: float,
    max_velocity_mps: float,
    max_input_change_mps2: float,
    max_tilt_rad: float | None = None,
    max_speed_mps: float | None = None,
) -> Envelope:
    """The paper's per-axis limits within what a PX4-like multicopter controller follows."""
    base = FlightLimits()
    tilt = base.max_tilt_rad if max_tilt_rad is None else max_tilt_rad
    horizontal = min(max_input_mps2, GRAVITY_MPS2 * math.tan(tilt))
    v_h = min(max_velocity_mps, base.max_speed_xy_mps if max_speed_mps is None else max_speed_mps)
    return Envelope(
        np.array([-horizontal, -horizontal, -min(max_input_mps2, QUAD_MAX_UP_ACCEL_MPS2)]),
        np.array([horizontal, horizontal, min(max_input_mps2, QUAD_MAX_DOWN_ACCEL_MPS2)]),
        max_input_change_mps2,
        np.array([-v_h, -v_h, -min(max_velocity_mps, base.max_climb_mps)]),
        np.array([v_h, v_h, min(max_velocity_mps, base.max_descent_mps)]),
    )


def plane_envelope(
    params: FixedWingParams,
    max_input_mps2: float,
    max_velocity_mps: float,
    max_input_change_mps2: float,
    min_speed_margin_mps: float,
) -> Envelope:
    """The paper's per-axis limits plus the plane's rows (module docstring)."""
    climb = min(params.max_climb_mps, max_velocity_mps)
    sink = min(params.max_sink_mps, max_velocity_mps)
    plane = PlaneEnvelope(
        min_speed_mps=params.min_airspeed_mps + min_speed_margin_mps,
        max_speed_mps=min(params.max_airspeed_mps, max_velocity_mps * math.sqrt(2.0)),
        tau_airspeed_s=params.tau_airspeed_s,
        tau_heading_s=params.tau_heading_s,
        tau_climb_s=params.tau_climb_s,
        max_lateral_accel_mps2=GRAVITY_MPS2 * math.tan(params.max_bank_rad),
        max_climb_mps=climb,
        max_sink_mps=sink,
    )
    u = max_input_mps2
    return Envelope(
        np.array([-u, -u, -u]),
        np.array([u, u, u]),
        max_input_change_mps2,
        np.array([-max_velocity_mps, -max_velocity_mps, -climb]),
        np.array([max_velocity_mps, max_velocity_mps, sink]),
        plane,
    )


def course_axes(velocity_ned_mps: np.ndarray, yaw_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """(t, n): the unit horizontal course (from the velocity; the yaw when slower than 1 m/s)
    and its normal to the right, the directions the plane rows are linearised about."""
    vn, ve = float(velocity_ned_mps[0]), float(velocity_ned_mps[1])
    speed = math.hypot(vn, ve)
    course = math.atan2(ve, vn) if speed >= 1.0 and math.isfinite(speed) else float(yaw_rad)
    if not math.isfinite(course):
        course = 0.0
    c, s = math.cos(course), math.sin(course)
    return np.array([c, s, 0.0]), np.array([-s, c, 0.0])


def speed_cut_directions(t: np.ndarray) -> list[np.ndarray]:
    """The unit directions of the max-speed cuts: t turned by SPEED_CUT_ANGLES_RAD."""
    out = []
    for a in SPEED_CUT_ANGLES_RAD:
        c, s = math.cos(a), math.sin(a)
        out.append(np.array([c * t[0] - s * t[1], s * t[0] + c * t[1], 0.0]))
    return out
