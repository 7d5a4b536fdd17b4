"""The linear fleets of gcs/sim/linear_fleet.py: the input delay, and the same numbers, bit for
bit, as the loops the planners' tests were measured with (their arithmetic copied here)."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.planners.base import PlannerStepInfo, SetpointCommand
from gcs.planners.quad_model import (
    PX4_HORIZONTAL,
    PX4_VERTICAL,
    continuous_model,
    position_command_model,
    zoh,
)
from gcs.sim.linear_fleet import (
    InputDelay,
    LinearVehicle,
    PositionCommandFleet,
    delay_steps,
    simulate_fleet,
)

SUBSTEPS = 20
CENTRAL_DELAY_SUBSTEPS = (13, 3)  # the central MPC's model_delay_s (0.13, 0.03) at 10 ms


class CentralMpcTestFleet:
    """tests/test_central_mpc.py's LinearFleet, verbatim arithmetic."""

    def __init__(self, starts_ned_m, sample_time_s: float, dims: int = 3) -> None:
        self.dims = dims
        self.a, self.b = position_command_model(sample_time_s / SUBSTEPS, dims)
        n = len(starts_ned_m)
        self.x = np.zeros((n, 2 * dims))
        self.x[:, :dims] = np.asarray(starts_ned_m, float)[:, :dims]
        self.down = np.asarray(starts_ned_m, float)[:, 2].copy()
        self.u_prev = self.x[:, :dims].copy()
        d = CENTRAL_DELAY_SUBSTEPS
        self.delay = np.array([d[0], d[0], d[1]][:dims])

    def positions(self) -> np.ndarray:
        p = self.x[:, : self.dims]
        return p if self.dims == 3 else np.column_stack([p, self.down])

    def velocities(self) -> np.ndarray:
        v = self.x[:, self.dims :]
        return v if self.dims == 3 else np.column_stack([v, np.zeros(len(v))])

    def fly(self, commands_ned_m: np.ndarray) -> list[np.ndarray]:
        u = commands_ned_m[:, : self.dims]
        out = []
        for k in range(SUBSTEPS):
            u_now = np.where(k < self.delay, self.u_prev, u)
            self.x = self.x @ self.a.T + u_now @ self.b.T
            out.append(self.x.copy())
        self.u_prev = u.copy()
        if self.dims == 2:
            self.down = commands_ned_m[:, 2].copy()
        return out


@pytest.mark.parametrize("dims", [3, 2])
def test_position_command_fleet_is_the_central_mpc_tests_fleet_bit_for_bit(dims):
    rng = np.random.default_rng(7)
    starts = np.column_stack([rng.uniform(-8, 0, 6), rng.uniform(-8, 8, 6), rng.uniform(-6, -4, 6)])
    theirs = CentralMpcTestFleet(starts, 0.2, dims)
    ours = PositionCommandFleet(starts, 0.2 / SUBSTEPS, dims, input_delay_steps=CENTRAL_DELAY_SUBSTEPS)
    assert np.array_equal(ours.x, theirs.x)
    for _ in range(25):
        u = starts + rng.uniform(-3.0, 3.0, starts.shape)
        for a, b in zip(ours.fly(u, SUBSTEPS), theirs.fly(u), strict=True):
            assert np.array_equal(a, b)
        assert np.array_equal(ours.positions(), theirs.positions())
        assert np.array_equal(ours.velocities(), theirs.velocities())


def test_linear_vehicle_is_the_hold_mpc_tests_loop_bit_for_bit():
    """tests/test_hold_mpc.py's linear_loop: u = u_plan + K (x - x_plan) at every fine step,
    x = A x + B u, then a disturbance x = x + E w (any A, B, E, K of its shapes)."""
    rng = np.random.default_rng(3)
    nx, nu = 12, 4
    a = np.eye(nx) + 0.04 * rng.normal(size=(nx, nx))
    b, e = 0.04 * rng.normal(size=(nx, nu)), 0.04 * rng.normal(size=(nx, 3))
    k_tight = rng.normal(size=(nu, nx))
    x0 = rng.normal(size=nx)
    plan_inputs, plan_states = rng.normal(size=(8, nu)), rng.normal(size=(40, nx))
    draws = rng.uniform(-0.5, 0.5, (40, 3))

    x, theirs = x0.copy(), []
    for j in range(40):
        u = plan_inputs[j // 5] + k_tight @ (x - plan_states[j])
        x = a @ x + b @ u
        x = x + e @ draws[j]
        theirs.append(x.copy())

    vehicle, ours = LinearVehicle(a, b, x0, e=e), []
    for j in range(40):
        u = plan_inputs[j // 5] + k_tight @ (vehicle.x - plan_states[j])
        ours.append(vehicle.step(u, draws[j]).copy())
    assert np.array_equal(np.array(ours), np.array(theirs))


def test_input_delay_per_channel():
    delay = InputDelay((0, 2), initial=np.array([10.0, 20.0]))
    applied = [delay.apply(np.array([float(k), -float(k)])) for k in range(5)]
    assert [tuple(u) for u in applied] == [(0.0, 20.0), (1.0, 20.0), (2.0, -0.0), (3.0, -1.0), (4.0, -2.0)]
    fleet_delay = InputDelay(1, initial=np.zeros((2, 3)))
    assert np.array_equal(fleet_delay.apply(np.ones((2, 3))), np.zeros((2, 3)))
    assert np.array_equal(fleet_delay.apply(np.full((2, 3), 2.0)), np.ones((2, 3)))
    with pytest.raises(ValueError):
        InputDelay(1.5, np.zeros(3))
    with pytest.raises(ValueError):
        InputDelay(-1, np.zeros(3))
    assert delay_steps((0.13, 0.13, 0.03), 0.01) == (13, 13, 3)
    assert delay_steps(0.0, 0.02) == (0,)
    with pytest.raises(ValueError, match="whole number"):
        delay_steps(0.13, 0.02)


class StepPlanner:
    """Holds the start for 1 s, then commands 2 m north, 1 m east and 0.5 m up of it."""

    rate_hz = 5.0

    def __init__(self) -> None:
        self.last_info = PlannerStepInfo()

    def step(self, t_s, observations, reference):
        self.last_info = PlannerStepInfo()
        return {
            i: SetpointCommand(position_ned_m=START[i] + (np.array([2.0, 1.0, -0.5]) if t_s >= 1.0 else 0.0))
            for i in observations
        }


START = {"a": np.array([0.0, 0.0, -5.0]), "b": np.array([3.0, -2.0, -6.0])}


def old_simulate_fleet_positions(duration_s: float, sim_dt_s: float = 0.02) -> dict[str, np.ndarray]:
    """The fleet loop before the input delay (no disturbance), its arithmetic verbatim."""
    planner = StepPlanner()
    plan_dt = 1.0 / planner.rate_hz
    sub = max(1, round(plan_dt / sim_dt_s))
    dt = plan_dt / sub
    a, b = zoh(*continuous_model([PX4_HORIZONTAL, PX4_HORIZONTAL, PX4_VERTICAL]), dt)
    x = {i: np.concatenate([START[i], np.zeros(3)]) for i in START}
    held = {i: x[i][:3].copy() for i in START}
    offset = {i: np.zeros(3) for i in START}
    pos = {i: [x[i][:3].copy()] for i in START}
    for k in range(int(np.ceil(duration_s / plan_dt - 1e-9))):
        commands = planner.step(k * plan_dt, dict.fromkeys(START), None)
        for i in START:
            held[i] = np.asarray(commands[i].position_ned_m, dtype=float).copy()
        for _ in range(sub):
            for i in START:
                x[i] = a @ x[i] + b @ (held[i] + offset[i])
                pos[i].append(x[i][:3].copy())
    return {i: np.array(p) for i, p in pos.items()}


def test_simulate_fleet_without_delay_is_the_old_loop_bit_for_bit():
    run = simulate_fleet(StepPlanner(), lambda t: None, START, 4.0)
    old = old_simulate_fleet_positions(4.0)
    for i in START:
        assert np.array_equal(run.positions_ned_m[i], old[i])


def test_simulate_fleet_input_delay_shifts_the_response():
    """A command acts input_delay_s later: the delayed run is the prompt run, that much later
    (the vehicles hover on their starts meanwhile, to rounding)."""
    prompt = simulate_fleet(StepPlanner(), lambda t: None, START, 4.0, sim_dt_s=0.01)
    late = simulate_fleet(StepPlanner(), lambda t: None, START, 4.0, sim_dt_s=0.01, input_delay_s=0.13)
    for i in START:
        p, q = prompt.positions_ned_m[i], late.positions_ned_m[i]
        np.testing.assert_allclose(q[13:], p[:-13], atol=1e-9)
        np.testing.assert_allclose(q[:14], np.broadcast_to(START[i], (14, 3)), atol=1e-9)
    # Per axis: horizontal 0.13 s, vertical 0.03 s (the central MPC's model).
    mixed = simulate_fleet(
        StepPlanner(), lambda t: None, START, 4.0, sim_dt_s=0.01, input_delay_s=(0.13, 0.13, 0.03)
    )
    p, q = prompt.positions_ned_m["a"], mixed.positions_ned_m["a"]
    np.testing.assert_allclose(q[13:, :2], p[:-13, :2], atol=1e-9)
    np.testing.assert_allclose(q[3:, 2], p[:-3, 2], atol=1e-9)
    with pytest.raises(ValueError, match="whole number"):
        simulate_fleet(StepPlanner(), lambda t: None, START, 1.0, input_delay_s=0.13)  # 20 ms steps
