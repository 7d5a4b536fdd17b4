"""From the planned acceleration to the setpoint a vehicle flies ("the actual input from eq. (17)").

Method note: docs/methods/dmpc_relative_sensing_2022.md section 2.1 (the virtual input) and
"Implementation notes" (the plane's lead). The QP plans the acceleration u_0 over the next
step; the vehicles do not take accelerations alone:
- quad: velocity v_0 + u_0 T/2 (the plan's mean velocity over the step) with u_0 as the
  acceleration feed-forward of its velocity loop;
- plane: its guidance flies a velocity setpoint as airspeed |v|, course atan2(v_e, v_n) and
  climb -v_d, each followed by a first-order loop (vehicles/fixed_wing.py: tau_v, tau_psi,
  tau_climb). Inverting those loops gives the command whose response over the step has the
  planned acceleration: airspeed V + tau_v (t . u) / f(tau_v), course chi + tau_psi
  (n . u) / V_h / f(tau_psi), climb c + tau_climb (-u_d) / f(tau_climb), where
  f(tau) = (tau / T)(1 - exp(-T / tau)) is the mean of the loop's decaying response over one
  step of T (the setpoint is held for the step). The airspeed is read as the ground speed
  (the planner knows no wind).
"""

from __future__ import annotations

import math

import numpy as np

from gcs.planners.base import SetpointCommand
from gcs.planners.dmpc_relative.envelope import PlaneEnvelope, course_axes


def step_mean(tau_s: float, dt_s: float) -> float:
    """f(tau): the mean over one step of a first-order loop's response to a held step, per unit."""
    return tau_s / dt_s * (1.0 - math.exp(-dt_s / tau_s))


QUAD_COMMAND_WINDOW_MPS = 2.0


class QuadCommander:
    """The quad's velocity setpoint integrates the planned accelerations (the velocity the plan
    flies, not the measured one), kept within QUAD_COMMAND_WINDOW_MPS of the measured velocity
    (anti-windup): a setpoint re-anchored on the measurement every step would leave the drag to
    the velocity loop's slow integrator and the formation with a steady offset."""

    def __init__(self) -> None:
        self._v_cmd: np.ndarray | None = None

    def command(
        self, velocity_ned_mps: np.ndarray, accel_ned_mps2: np.ndarray, dt_s: float
    ) -> SetpointCommand:
        v = np.asarray(velocity_ned_mps, float)
        u = np.asarray(accel_ned_mps2, float)
        base = v if self._v_cmd is None else self._v_cmd
        base = np.clip(base, v - QUAD_COMMAND_WINDOW_MPS, v + QUAD_COMMAND_WINDOW_MPS)
        self._v_cmd = base + dt_s * u
        return SetpointCommand(velocity_ned_mps=base + 0.5 * dt_s * u, acceleration_ned_mps2=u.copy())


def plane_command(
    velocity_ned_mps: np.ndarray, yaw_rad: float, accel_ned_mps2: np.ndarray, env: PlaneEnvelope, dt_s: float
) -> SetpointCommand:
    """The velocity setpoint whose airspeed, course and climb commands give the acceleration."""
    v = np.asarray(velocity_ned_mps, float)
    u = np.asarray(accel_ned_mps2, float)
    t, n = course_axes(v, yaw_rad)
    speed = max(float(np.linalg.norm(v)), env.min_speed_mps)
    speed_h = max(math.hypot(v[0], v[1]), 1.0)
    along = float(u @ v) / speed if np.linalg.norm(v) > 1e-6 else float(u @ t)
    airspeed = speed + env.tau_airspeed_s * along / step_mean(env.tau_airspeed_s, dt_s)
    airspeed = min(max(airspeed, env.min_speed_mps), env.max_speed_mps)
    course = math.atan2(t[1], t[0])
    course_rate = float(u @ n) / speed_h
    course += env.tau_heading_s * course_rate / step_mean(env.tau_heading_s, dt_s)
    climb = -float(v[2]) - env.tau_climb_s * float(u[2]) / step_mean(env.tau_climb_s, dt_s)
    climb = min(max(climb, -env.max_sink_mps), env.max_climb_mps)
    horizontal = math.sqrt(max(airspeed * airspeed - climb * climb, 1.0))
    return SetpointCommand(
        velocity_ned_mps=np.array([horizontal * math.cos(course), horizontal * math.sin(course), -climb])
    )
