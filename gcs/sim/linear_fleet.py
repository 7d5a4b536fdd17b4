"""Fleets of linear vehicles x+ = A x + B u with an optional input delay, no I/O.

The plants the MPC planners are designed on (Zhao 2012 ch. 4, Assumption 1: the position-command
quad of gcs.planners.quad_model, state [p; v], input the commanded position), run in closed loop
in-process. Three pieces:
- `InputDelay`: a command takes effect a whole number of steps after it is given, per input
  channel (the real loop's lag; the central MPC's model has 0.13 s horizontal, 0.03 s vertical);
- `LinearVehicle` (one state vector, x+ = A x + B u [+ E w]) and `LinearFleet` (all vehicles in
  one matrix product, X+ = X A^T + U B^T; `PositionCommandFleet` is it for the position-command
  quads in 2-D or 3-D). The two orders of the same arithmetic differ in the last bits, so each
  test keeps the one it was measured with;
- `simulate_fleet`: a planner driven through the planner interface exactly as the mission runner
  drives it, `step(t, observations, reference)` every 1/rate_hz seconds, commands held in between,
  each vehicle integrated exactly (zero-order hold over sim_dt_s). The plant may differ from the
  planner's model (pass other AxisLoops: robustness tests).

Disturbance (Zhao §4.6 Case 3, "disturbances |w| <= 1 m randomly injected to the x and y
position"): every `disturbance_period_s` a fresh w, uniform in the box |w_k| <= disturbance_m on N
and E, is either added to the vehicles' positions ("position", the contract's reading) or added to
the commanded N, E position held until the next draw ("command": Zhao's §4 intro speaks of bounded
INPUT disturbances, and the input is the commanded x, y position). Seeded: runs are reproducible.
Method notes: docs/methods/zhao2012_mpc_ch1-4.md, docs/methods/zhao2012_mpc_ch5-7.md.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from gcs.planners.base import FormationReference, VehicleObservation
from gcs.planners.quad_model import (
    PX4_HORIZONTAL,
    PX4_VERTICAL,
    AxisLoop,
    continuous_model,
    position_command_model,
    zoh,
)


class InputDelay:
    """A delay line: what `apply(u)` returns is, channel by channel, the input given
    `steps[c]` calls earlier (`initial` before there was one). Zero steps: u itself (a copy)."""

    def __init__(self, steps: int | Sequence[int], initial: np.ndarray) -> None:
        initial = np.array(initial, dtype=float)
        n_channels = initial.shape[-1]
        per_channel = np.broadcast_to(np.asarray(steps), (n_channels,))
        if not all(float(s).is_integer() and s >= 0 for s in per_channel):
            raise ValueError(f"input delay steps must be whole numbers >= 0, got {steps!r}")
        self.steps = tuple(int(s) for s in per_channel)
        self._given: deque[np.ndarray] = deque([initial] * max(self.steps), maxlen=max(self.steps) + 1)

    def apply(self, u: np.ndarray) -> np.ndarray:
        self._given.append(np.array(u, dtype=float))
        out = np.empty_like(self._given[-1])
        for c, lag in enumerate(self.steps):
            out[..., c] = self._given[-1 - lag][..., c]
        return out


def delay_steps(delay_s: float | Sequence[float], dt_s: float) -> tuple[int, ...]:
    """A delay in seconds (one per channel, or one for all) as whole steps of dt_s."""
    per_channel = np.atleast_1d(np.asarray(delay_s, dtype=float))
    steps = np.round(per_channel / dt_s)
    if not (np.all(per_channel >= 0) and np.allclose(steps * dt_s, per_channel, rtol=0.0, atol=1e-9)):
        raise ValueError(f"input delay {delay_s!r} s must be >= 0 and a whole number of {dt_s:g} s steps")
    return tuple(int(s) for s in steps)


class LinearVehicle:
    """One vehicle x+ = A x + B u_delayed (+ E w: a disturbance, when `step` is given one).

    x: the state (a new array every step). u0: the input held before the first step (default
    zeros), what a delayed channel applies until its first command arrives.
    """

    def __init__(
        self,
        a: np.ndarray,
        b: np.ndarray,
        x0: np.ndarray,
        *,
        e: np.ndarray | None = None,
        input_delay_steps: int | Sequence[int] = 0,
        u0: np.ndarray | None = None,
    ) -> None:
        self.a, self.b, self.e = a, b, e
        self.x = np.array(x0, dtype=float)
        self.delay = InputDelay(input_delay_steps, np.zeros(b.shape[1]) if u0 is None else u0)

    def step(self, u: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
        self.x = self.a @ self.x + self.b @ self.delay.apply(u)
        if w is not None:
            if self.e is None:
                raise ValueError("a disturbance needs the vehicle's disturbance matrix e")
            self.x = self.x + self.e @ w
        return self.x


class LinearFleet:
    """n vehicles of one model in one matrix product: X+ = X A^T + U_delayed B^T.

    x: (n, nx), one row per vehicle; u0: (n, nu), the inputs held before the first step.
    """

    def __init__(
        self,
        a: np.ndarray,
        b: np.ndarray,
        x0: np.ndarray,
        u0: np.ndarray,
        input_delay_steps: int | Sequence[int] = 0,
    ) -> None:
        self.a, self.b = a, b
        self.x = np.array(x0, dtype=float)
        self.delay = InputDelay(input_delay_steps, u0)

    def step(self, u: np.ndarray) -> np.ndarray:
        self.x = self.x @ self.a.T + self.delay.apply(u) @ self.b.T
        return self.x

    def fly(self, u: np.ndarray, steps: int) -> list[np.ndarray]:
        """Hold the inputs u (n, nu) for `steps` steps; returns the states after each."""
        return [self.step(u).copy() for _ in range(steps)]


class PositionCommandFleet(LinearFleet):
    """Zhao's position-command quads at dt_s (quad_model.position_command_model), hovering on
    their starts, commanded with positions in NED. dims = 3: state [N, E, D, vN, vE, vD];
    dims = 2: [N, E, vN, vE], the altitude held by each vehicle's own loop at the down of its
    last command (its start's before any). input_delay_steps: (horizontal, vertical) or one for
    all, in steps of dt_s."""

    def __init__(
        self, starts_ned_m: np.ndarray, dt_s: float, dims: int = 3, input_delay_steps: int | Sequence[int] = 0
    ) -> None:
        starts = np.asarray(starts_ned_m, dtype=float)
        a, b = position_command_model(dt_s, dims)
        x0 = np.zeros((len(starts), 2 * dims))
        x0[:, :dims] = starts[:, :dims]
        lag = tuple(np.broadcast_to(np.asarray(input_delay_steps), (2,)))
        super().__init__(a, b, x0, x0[:, :dims].copy(), (lag[0], lag[0], lag[1])[:dims])
        self.dims = dims
        self.down = starts[:, 2].copy()

    def positions(self) -> np.ndarray:
        p = self.x[:, : self.dims]
        return p if self.dims == 3 else np.column_stack([p, self.down])

    def velocities(self) -> np.ndarray:
        v = self.x[:, self.dims :]
        return v if self.dims == 3 else np.column_stack([v, np.zeros(len(v))])

    def fly(self, u: np.ndarray, steps: int) -> list[np.ndarray]:
        """Hold the position commands u (n, 3) for `steps` steps; returns the states after each."""
        out = super().fly(u[:, : self.dims], steps)
        if self.dims == 2:
            self.down = u[:, 2].copy()
        return out


@dataclass
class FleetRun:
    """Truth every sim_dt_s (t_s, positions, velocities) and what the planner did every step."""

    t_s: np.ndarray
    positions_ned_m: dict[str, np.ndarray]
    velocities_ned_mps: dict[str, np.ndarray]
    plan_t_s: np.ndarray
    commands_ned_m: dict[str, np.ndarray]  # (steps, 3) commanded position at each planner step
    infos: list = field(default_factory=list)  # PlannerStepInfo copies, one per planner step


def simulate_fleet(
    planner,
    reference_at: Callable[[float], FormationReference],
    initial_ned_m: dict[str, np.ndarray],
    duration_s: float,
    *,
    sim_dt_s: float = 0.02,
    horizontal: AxisLoop = PX4_HORIZONTAL,
    vertical: AxisLoop = PX4_VERTICAL,
    input_delay_s: float | Sequence[float] = 0.0,
    disturbance_m: float = 0.0,
    disturbance_period_s: float = 0.3,
    disturbance_channel: str = "position",
    seed: int = 0,
) -> FleetRun:
    """Fly `planner` over position-command quads starting at rest on initial_ned_m.

    input_delay_s: a command takes effect this much later (N, E, D, or one for all), a whole
    number of the integration steps (plan period / round(plan period / sim_dt_s)); a "command"
    disturbance is part of the command and is delayed with it.
    """
    if disturbance_channel not in ("position", "command"):
        raise ValueError("disturbance_channel must be 'position' or 'command'")
    if not (duration_s > 0 and sim_dt_s > 0 and disturbance_m >= 0):
        raise ValueError("duration_s, sim_dt_s must be > 0 and disturbance_m >= 0")
    plan_dt = 1.0 / planner.rate_hz
    sub = max(1, round(plan_dt / sim_dt_s))
    dt = plan_dt / sub
    dist_every = max(1, round(disturbance_period_s / plan_dt))
    a, b = zoh(*continuous_model([horizontal, horizontal, vertical]), dt)
    lag = delay_steps(input_delay_s, dt)
    ids = list(initial_ned_m)
    start = {i: np.asarray(initial_ned_m[i], dtype=float) for i in ids}
    fleet = {
        i: LinearVehicle(a, b, np.concatenate([start[i], np.zeros(3)]), input_delay_steps=lag, u0=start[i])
        for i in ids
    }
    held = {i: fleet[i].x[:3].copy() for i in ids}
    offset = {i: np.zeros(3) for i in ids}
    rng = np.random.default_rng(seed)
    n_plan = int(np.ceil(duration_s / plan_dt - 1e-9))
    t_hist, pos_hist, vel_hist = (
        [0.0],
        {i: [fleet[i].x[:3].copy()] for i in ids},
        {i: [fleet[i].x[3:].copy()] for i in ids},
    )
    cmd_hist: dict[str, list] = {i: [] for i in ids}
    plan_t, infos = [], []
    for k in range(n_plan):
        t = k * plan_dt
        if disturbance_m > 0 and k % dist_every == 0 and k > 0:
            for i in ids:
                w = np.zeros(3)
                w[:2] = rng.uniform(-disturbance_m, disturbance_m, size=2)
                if disturbance_channel == "position":
                    fleet[i].x[:3] += w
                else:
                    offset[i] = w
        obs = {i: VehicleObservation(fleet[i].x[:3].copy(), fleet[i].x[3:].copy(), 0.0) for i in ids}
        commands = planner.step(t, obs, reference_at(t))
        for i in ids:
            c = commands.get(i)
            if c is not None and c.position_ned_m is not None:
                p = np.asarray(c.position_ned_m, dtype=float)
                if p.shape == (3,) and np.all(np.isfinite(p)):
                    held[i] = p.copy()
            cmd_hist[i].append(held[i].copy())
        plan_t.append(t)
        infos.append(planner.last_info)
        for s in range(sub):
            for i in ids:
                fleet[i].step(held[i] + offset[i])
            t_hist.append(t + (s + 1) * dt)
            for i in ids:
                pos_hist[i].append(fleet[i].x[:3].copy())
                vel_hist[i].append(fleet[i].x[3:].copy())
    return FleetRun(
        np.array(t_hist),
        {i: np.array(v) for i, v in pos_hist.items()},
        {i: np.array(v) for i, v in vel_hist.items()},
        np.array(plan_t),
        {i: np.array(v) for i, v in cmd_hist.items()},
        infos,
    )
