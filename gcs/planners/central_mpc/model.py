"""The fleet model central_mpc plans with: each quad's position loop, its input delay, its
limits, the tracking law and the robust tightening (docs/methods/zhao2012_mpc_ch1-4.md §3.2).

Zhao's Assumption 1 (4.2): each quad flies its own position loop, state [p; v], input the
commanded position: gcs.planners.quad_model.position_command_model at sample_time_s (the PX4
cascade of the onboard pid), in 2-D (N-E at the group's altitude) or 3-D. The stacked state is
x = [p_1 v_1 .. p_M v_M]. On top of the linear loop:
- delay: the real quad's command acts model_delay_s late (horizontal / vertical); the measured
  state is carried forward by it under the command being flown (a Smith-predictor reading), at
  no cost in the QP;
- tracking law u = u_plan + K (x - x_plan), the per-axis single-quad LQR (Q = I, R = TRACK_R),
  and the reach of its error e+ = (A + B K) e + w, |w| <= disturbance (gcs.planners.tightening):
  the tightening of every position row, grown over TIGHTEN_STEPS steps then held;
- limits (spec §3.2 (4.5), project choices): a per-axis speed box (max_speed_mps capped by the
  mission's limits; in 3-D also the onboard climb / descent limits), and an acceleration bound
  per axis of accel_fraction g tan(max tilt) horizontally, 0.5 g vertically.
Where these numbers come from (measurements): the method note's implementation notes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcs.planners.base import Limits
from gcs.planners.central_mpc.config import CentralMpcConfig
from gcs.planners.periodic_lq import dlqr
from gcs.planners.quad_model import (
    PX4_HORIZONTAL,
    PX4_VERTICAL,
    AxisLoop,
    continuous_model,
    position_command_model,
    zoh,
)
from gcs.planners.tightening import tightening_margins
from vehicles.control.setpoint import FlightLimits

GRAVITY_MPS2 = 9.81
ONBOARD_LIMITS = FlightLimits()  # the onboard pid's PX4 defaults: climb 3 m/s, descent 1.5 m/s, tilt 45 deg
TIGHTEN_STEPS = 3  # the tightening grows over the first 3 steps, then is held
TRACK_R = 0.1  # input weight of the tracking law (project choice: = the default input_weight)
VERTICAL_ACCEL_G = 0.5  # vertical acceleration bound, in g (the thrust margin of a hovering quad)
AXIS_LOOPS: tuple[AxisLoop, AxisLoop, AxisLoop] = (PX4_HORIZONTAL, PX4_HORIZONTAL, PX4_VERTICAL)  # N, E, D


@dataclass(frozen=True)
class Plan:
    """A plan the fleet flies: made at t_s, inputs (N, nu) and states (N+1, nx), absolute NED."""

    t_s: float
    inputs: np.ndarray
    states: np.ndarray


class StackedSizes:
    """The sizes of M stacked vehicles of d dimensions (fields `vehicles`, `dims`)."""

    vehicles: int
    dims: int

    @property
    def state_size(self) -> int:
        """One vehicle's state [p; v]."""
        return 2 * self.dims

    @property
    def nx(self) -> int:
        return self.vehicles * self.state_size

    @property
    def nu(self) -> int:
        return self.vehicles * self.dims


@dataclass(frozen=True, eq=False)
class FleetModel(StackedSizes):
    """The stacked fleet of M quads over N steps of sample_time_s in d dimensions."""

    vehicles: int  # M
    dims: int  # d
    horizon: int  # N
    sample_time_s: float
    a1: np.ndarray  # (2d, 2d) one quad's x+ = a1 x + b1 u
    b1: np.ndarray  # (2d, d)
    delay_ab: tuple[tuple[np.ndarray, np.ndarray], ...]  # per axis, the (2, 2), (2, 1) of the delay
    lag_s: np.ndarray  # (d,) the loop's steady lag 2 zeta / omega: u = p + lag v holds speed v
    k_track: np.ndarray  # (d, 2) tracking law gain per axis on (p, v)
    margin: np.ndarray  # (N+1, d) tightening of a position row at point t
    vmax: np.ndarray  # (M,) speed limit per vehicle
    v_lo: np.ndarray  # (M, d) velocity box
    v_hi: np.ndarray  # (M, d)
    a_max: np.ndarray  # (d,) acceleration bound per axis


def fleet_model(config: CentralMpcConfig, vehicles: int, limits: Limits) -> FleetModel:
    """The model of `vehicles` quads for `config`, under the mission's (fleet-wide) limits."""
    d = config.dims
    a1, b1 = position_command_model(config.sample_time_s, d)
    vmax = speed_limits(config.max_speed_mps, vehicles, limits)
    # per-axis velocity box (M, d): +-max_speed; in 3-D the vertical axis also keeps to the
    # onboard climb / descent limits (PX4 defaults), which the position loop would clip
    v_lo = -np.repeat(vmax[:, None], d, axis=1)
    v_hi = np.repeat(vmax[:, None], d, axis=1)
    if d == 3:
        v_lo[:, 2] = np.maximum(v_lo[:, 2], -ONBOARD_LIMITS.max_climb_mps)
        v_hi[:, 2] = np.minimum(v_hi[:, 2], ONBOARD_LIMITS.max_descent_mps)
    delays = (config.model_delay_s[0], config.model_delay_s[0], config.model_delay_s[1])
    delay_ab = tuple(
        zoh(*continuous_model([loop]), delay) if delay > 0.0 else (np.eye(2), np.zeros((2, 1)))
        for loop, delay in zip(AXIS_LOOPS[:d], delays[:d], strict=True)
    )
    lag_s = np.array([2.0 * lp.zeta / lp.omega_radps for lp in AXIS_LOOPS[:d]])
    k_track, margin = tracking_law(a1, b1, d, config.horizon_steps, config.disturbance)
    return FleetModel(
        vehicles, d, config.horizon_steps, config.sample_time_s, a1, b1, delay_ab, lag_s, k_track, margin,
        vmax, v_lo, v_hi, acceleration_limits(config.accel_fraction, d, limits),
    )  # fmt: skip


def speed_limits(max_speed_mps: float, vehicles: int, limits: Limits) -> np.ndarray:
    """Per vehicle: max_speed_mps, capped by the mission's speed limit where it sets one."""
    vmax = np.full(vehicles, max_speed_mps)
    speed = limits.max_speed_mps
    if isinstance(speed, int | float) and math.isfinite(speed) and speed > 0:
        vmax[:] = min(max_speed_mps, float(speed))
    return vmax


def acceleration_limits(accel_fraction: float, dims: int, limits: Limits) -> np.ndarray:
    """Per-axis acceleration bound (d,): accel_fraction g tan(max tilt) horizontally (room for
    the real quad's attitude lag, drag and velocity integrator), VERTICAL_ACCEL_G g vertically.
    The tilt is the mission's or PX4's default 45 deg. The model is linear only while the tilt
    does not saturate."""
    tilt = limits.max_tilt_rad
    if not (isinstance(tilt, int | float) and 0.0 < tilt < math.pi / 2):
        tilt = ONBOARD_LIMITS.max_tilt_rad
    horizontal = accel_fraction * GRAVITY_MPS2 * math.tan(tilt)
    return np.array([horizontal, horizontal, VERTICAL_ACCEL_G * GRAVITY_MPS2][:dims])


def tracking_law(
    a1: np.ndarray, b1: np.ndarray, dims: int, horizon: int, disturbance: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Per axis the gain K (d, 2) of u = u_plan + K (x - x_plan) that pulls a vehicle back onto
    its plan, the single-quad LQR with Q = I, R = TRACK_R, and the tightening margin[t, axis] of
    a position row at point t: the support of the reach set of the error e+ = (A + B K) e + w,
    |w| <= disturbance, held from TIGHTEN_STEPS on."""
    d = dims
    k = np.zeros((d, 2))
    margin = np.zeros((horizon + 1, d))
    for ax in range(d):
        a2 = a1[np.ix_([ax, d + ax], [ax, d + ax])]
        b2 = b1[[ax, d + ax], ax][:, None]
        k[ax] = dlqr(a2, b2, np.eye(2), np.array([[TRACK_R]]))[0][0]
        a_cl = a2 + b2 @ k[ax][None, :]
        margin[:, ax] = tightening_margins([[1.0, 0.0]], a_cl, np.eye(2), disturbance, horizon)[:, 0]
    margin[TIGHTEN_STEPS + 1 :] = margin[min(TIGHTEN_STEPS, horizon)]
    return k, margin


def rollout(model: FleetModel, x0: np.ndarray, us: np.ndarray) -> np.ndarray:
    """States (N+1, nx) of the fleet from x0 under the inputs us (N, nu)."""
    m, ns, d = model.vehicles, model.state_size, model.dims
    a1t, b1t = model.a1.T, model.b1.T
    xs = np.empty((model.horizon + 1, m, ns))
    xs[0] = x0.reshape(m, ns)
    for t in range(model.horizon):
        xs[t + 1] = xs[t] @ a1t + us[t].reshape(m, d) @ b1t
    return xs.reshape(model.horizon + 1, -1)


def delay_compensated(model: FleetModel, x0: np.ndarray, flying: dict[int, np.ndarray]) -> np.ndarray:
    """The measured state carried forward by the model delay under the command each vehicle
    flies now (flying: vehicle index -> its last command; without one, the steady command
    p + lag v): the state from which this step's command acts."""
    m, d, ns = model.vehicles, model.dims, model.state_size
    xm = x0.reshape(m, ns).copy()
    u_prev = xm[:, :d] + model.lag_s * xm[:, d:]
    for k, command in flying.items():
        u_prev[k] = command[:d]
    for ax, (a_d, b_d) in enumerate(model.delay_ab):
        pv = xm[:, [ax, d + ax]] @ a_d.T + u_prev[:, ax : ax + 1] @ b_d.T
        xm[:, ax], xm[:, d + ax] = pv[:, 0], pv[:, 1]
    return xm.ravel()


def candidate_inputs(
    model: FleetModel, plan: Plan | None, t_s: float, x0: np.ndarray, origin_u: np.ndarray, v_ref: np.ndarray
) -> np.ndarray:
    """The candidate (reference) inputs (N, nu), in the solve's coordinates (origin_u removed):
    the last plan's inputs shifted by the elapsed samples with the tracking law pulling the fleet
    back onto the plan's states, the tail (and all of it without a plan) flying the steady
    command u = p + lag v_ref. It meets the dynamics exactly from x0."""
    n_h, m, d, ns = model.horizon, model.vehicles, model.dims, model.state_size
    us = np.empty((n_h, model.nu))
    start = 0
    x = x0
    if plan is not None:
        shift = int(round((t_s - plan.t_s) / model.sample_time_s))
        shift = max(shift, 0)
        keep = max(0, n_h - shift)
        us[:keep] = plan.inputs[shift : shift + keep] - origin_u
        start = keep
        if start > 0:  # the old plan's inputs with the tracking law on the error from its states
            origin_x = np.tile(np.concatenate([origin_u[:d], np.zeros(d)]), m)
            xs_old = plan.states[shift : shift + start] - origin_x
            xm = x0.reshape(m, ns)
            for t in range(start):
                xo = xs_old[t].reshape(m, ns)
                e = xm - xo
                corr = e[:, :d] * model.k_track[:, 0] + e[:, d:] * model.k_track[:, 1]
                us[t] = (us[t].reshape(m, d) + corr).ravel()
                xm = xm @ model.a1.T + us[t].reshape(m, d) @ model.b1.T
            x = xm.ravel()
    steady = (model.lag_s * v_ref).ravel()  # the command that keeps v = v^e
    for t in range(start, n_h):
        us[t] = x.reshape(m, ns)[:, :d].ravel() + steady
        x = (x.reshape(m, ns) @ model.a1.T + us[t].reshape(m, d) @ model.b1.T).ravel()
    return us
