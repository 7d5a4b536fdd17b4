"""The nominal model of one formation-loop axis and its identification (the "feature model").

Chen & Deng's channel model (2)-(3), (23)-(25): Mn x_ddot + hn(x, x_dot) = u + rho(t). At the
formation loop the channel is one axis of the follower's position, the input u the acceleration
setpoint the ground station sends, and the plant the vehicle with its onboard attitude loop:
the nominal part is Mn x_ddot + k_d x_dot = u (Mn: how much acceleration a unit of setpoint
buys, k_d: the linear drag it flies against); rho lumps the rest (the attitude loop's lag, the
link latency, wind, drag that is not linear). Method note docs/methods/chen2023_leader_follower.md
section 9.2.

`identify_axis` is the identification step: it flies acceleration steps on the vehicle's own
model (vehicles.simulated_quad.SimulatedQuad with its onboard controller, the code the SITL
process runs) and fits x_ddot = b u(t - tau) - a x_dot by least squares, so Mn = 1 / b and
k_d = a / b; tau, the lag the fit needs, is not part of the nominal model (it is in rho) but
bounds how stiff the law may be. The planner's defaults are what it finds (tests check it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehicles.quadcopter import QuadParams


@dataclass(frozen=True, slots=True)
class AxisModel:
    """Mn x_ddot + k_d x_dot = u + rho on one axis (units: u in m/s^2, k_d in 1/s)."""

    mn: float
    kd_per_s: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mn) and self.mn > 0.0):
            raise ValueError(f"AxisModel.mn must be finite and > 0, got {self.mn!r}")
        if not (math.isfinite(self.kd_per_s) and self.kd_per_s >= 0.0):
            raise ValueError(f"AxisModel.kd_per_s must be finite and >= 0, got {self.kd_per_s!r}")

    def hn(self, velocity_mps: float) -> float:
        """hn(x_dot) = k_d x_dot: the nominal drag (the airspeed is unknown: ground velocity)."""
        return self.kd_per_s * velocity_mps


def airframe_models(
    params: QuadParams, mn: float = 1.0, kd_xy_per_s: float | None = None, kd_z_per_s: float | None = None
) -> tuple[AxisModel, AxisModel]:
    """(horizontal, vertical) nominal models of an airframe: k_d its linear drag over its mass
    where not given (what `identify_axis` finds on the vehicle model, within a few percent)."""
    kd_xy = params.drag_xy_n_per_mps / params.mass_kg if kd_xy_per_s is None else kd_xy_per_s
    kd_z = params.drag_z_n_per_mps / params.mass_kg if kd_z_per_s is None else kd_z_per_s
    return AxisModel(mn, kd_xy), AxisModel(mn, kd_z)


@dataclass(frozen=True, slots=True)
class IdentifiedAxis:
    """The fit of x_ddot = b u(t - tau) - a x_dot: Mn = 1 / b, k_d = a / b; residual_rms_mps2 of
    the fitted acceleration."""

    mn: float
    kd_per_s: float
    lag_s: float
    residual_rms_mps2: float


# The excitation: acceleration steps (m/s^2, held for s), back to rest at the end.
EXCITATION = ((1.5, 2.0), (-1.5, 3.0), (0.75, 2.0), (-0.75, 1.0), (0.0, 2.0))
VERTICAL_EXCITATION = ((1.0, 1.0), (-1.0, 2.0), (1.0, 1.0), (0.0, 2.0))


def identify_axis(params: QuadParams, controller: str = "pid", axis: int = 0) -> IdentifiedAxis:
    """Fly the excitation on `axis` (0 north, 1 east, 2 down) from a hover, the other axes held in
    position, and fit the axis model (module docstring). Deterministic; a few seconds of CPU."""
    from vehicles.control.registry import make_controller
    from vehicles.control.setpoint import Setpoint
    from vehicles.environment import GpsSpec
    from vehicles.quadcopter import QuadState
    from vehicles.simulated_quad import PHYSICS_RATE_HZ, SimulatedQuad

    dt = 1.0 / PHYSICS_RATE_HZ
    hover = params.hover_rpm
    start = (0.0, 0.0, -20.0)
    sim = SimulatedQuad(
        params,
        QuadState(position_ned_m=start, rotor_speeds_rpm=(hover,) * 4, on_ground=False),
        gps=GpsSpec(fix_delay_s=0.0),
    )
    ctrl = make_controller(controller, params)
    ctrl.reset(0.0)
    hold = Setpoint(position_ned_m=start, yaw_rad=0.0)
    for _ in range(int(2.0 / dt)):
        sim.fly(ctrl, hold, dt)
    steps = VERTICAL_EXCITATION if axis == 2 else EXCITATION
    u_log, v_log = [], []
    for u, hold_s in steps:
        pos = tuple(math.nan if k == axis else start[k] for k in range(3))
        acc = tuple(u if k == axis else math.nan for k in range(3))
        sp = Setpoint(
            position_ned_m=(pos[0], pos[1], pos[2]),
            acceleration_ned_mps2=(acc[0], acc[1], acc[2]),
            yaw_rad=0.0,
        )
        for _ in range(int(round(hold_s / dt))):
            sim.fly(ctrl, sp, dt)
            u_log.append(-u if axis == 2 else u)  # fitted as "up" on the vertical axis: b > 0 either way
            v_log.append(sim.state.velocity_ned_mps[axis] * (-1.0 if axis == 2 else 1.0))
    return fit_axis(np.array(u_log), np.array(v_log), dt)


def fit_axis(u: np.ndarray, v: np.ndarray, dt_s: float, max_lag_s: float = 0.4) -> IdentifiedAxis:
    """Least squares of v_dot = b u(t - tau) - a v over a grid of lags tau (the best fit wins)."""
    accel = np.gradient(v, dt_s)
    best: IdentifiedAxis | None = None
    for lag in range(int(max_lag_s / dt_s) + 1):
        delayed = np.concatenate([np.zeros(lag), u[: len(u) - lag]])
        a_mat = np.column_stack([delayed, -v])
        (b, a), *_ = np.linalg.lstsq(a_mat, accel, rcond=None)
        residual = float(np.sqrt(np.mean((a_mat @ np.array([b, a]) - accel) ** 2)))
        if b > 0 and (best is None or residual < best.residual_rms_mps2):
            best = IdentifiedAxis(1.0 / b, a / b, lag * dt_s, residual)
    if best is None:
        raise ValueError("no fit with a positive input gain: the axis does not follow its input")
    return best
