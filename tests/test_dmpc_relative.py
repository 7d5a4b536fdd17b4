"""dmpc_relative (seed 001: DMPC leader-follower formation from neighbour relative information, 2022).

The paper's testable claims 1-10 (docs/methods/dmpc_relative_sensing_2022.md section 6): unit tests of
the per-UAV QP (limits, warm start, the cost check, relative information only), the refusals of a bad
sensing graph, and batch-simulator flights of the five mission files (gcs/sim/batch.py: the low-order
plane and the Hummingbird quad with their onboard loops). Case 1 with quads also flies over MAVLink
(tests/test_integration_mpc.py).

The plane missions are written for planes that boot in flight and fly on for 10 s before t = 0
(`plane_start: airborne`, AIRBORNE_START_S), as both the batch simulator and the SITL start them:
the leader is then where its trajectory starts (each plane test checks it).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
import yaml

from gcs.mission.loader import MissionError, load_mission, parse_mission
from gcs.mission.schema import Mission
from gcs.mission.timeline import MissionTimeline
from gcs.mission.vehicle_config import planner_context
from gcs.planners import make_planner
from gcs.planners.base import FormationReference, VehicleObservation
from gcs.planners.dmpc_relative.agent import Agent
from gcs.planners.dmpc_relative.config import DmpcRelativeConfig
from gcs.planners.dmpc_relative.envelope import plane_envelope, quad_envelope
from gcs.planners.dmpc_relative.graph import default_graph, unreachable
from gcs.planners.dmpc_relative.model import continuous_poles, error_model, sampled_spectral_radius
from gcs.planners.dmpc_relative.vehicle_qp import VehicleQp
from gcs.sim import batch
from vehicles.fixed_wing import FixedWingParams

MISSIONS = Path(__file__).resolve().parents[1] / "mission_files"
CASES = ("case1_straight", "case2_turn", "case3_spiral", "case4_eight", "case1_straight_quads")
TOL = 1e-4  # OSQP's eps (1e-5) with polishing: limits hold to this


# ---------------------------------------------------------------------------------------------
# Helpers


class Recorder:
    """The planner the batch simulator builds, with every step's info and commands kept."""

    def __init__(self, planner) -> None:
        self.planner = planner
        self.steps: list = []  # (t_s, PlannerStepInfo, commands)

    def __getattr__(self, name):
        return getattr(self.planner, name)

    def step(self, t_s, observations, reference):
        commands = self.planner.step(t_s, observations, reference)
        self.steps.append((t_s, self.planner.last_info, commands))
        return commands


@dataclasses.dataclass
class Flight:
    mission: Mission
    trace: object
    metrics: dict
    recorder: Recorder

    @property
    def t(self) -> np.ndarray:
        return np.array(self.trace.t_s)

    @property
    def positions(self) -> np.ndarray:
        return np.stack(self.trace.truth_ned_m)

    @property
    def velocities(self) -> np.ndarray:
        return np.stack(self.trace.truth_velocity_ned_mps)

    def leader_error_m(self) -> np.ndarray:
        traj = self.mission.leader.trajectory
        ref = np.array([traj.position_ned_m(float(tk)) for tk in self.t])
        return np.linalg.norm(self.positions[:, 0] - ref, axis=1)


@functools.cache
def flight(case: str) -> Flight:
    """One batch flight of a mission file (cached: several tests read each)."""
    mission = load_mission(MISSIONS / f"dmpc2022_{case}.yaml")
    built: list[Recorder] = []

    def recording(context, config):
        built.append(Recorder(make_planner(context, config)))
        return built[-1]

    with mock.patch.object(batch, "make_planner", recording):
        trace, metrics = batch.simulate(mission)
    return Flight(mission, trace, metrics, built[0])


def nominal(mission: Mission, steps: int = 200, reference_of=None, offsets=None):
    """The planner driven on its own model: every UAV an exact sampled double integrator flying
    the planned acceleration for one step, observed exactly (no vehicle, no noise). Starts at the
    spawn points at take-off height, planes at 15 m/s north, quads at rest (plus `offsets`)."""
    timeline = MissionTimeline(mission)
    planner = make_planner(planner_context(mission, timeline), mission.planner)
    a, b = planner.model.a, planner.model.b
    x = {}
    for v in mission.vehicles:
        p = np.array(v.spawn_ned_m, float) + np.array([0.0, 0.0, -mission.takeoff_alt_m])
        vel = np.array([15.0, 0.0, 0.0]) if v.type == "plane" else np.zeros(3)
        x[v.id] = np.concatenate([p, vel]) + (offsets or {}).get(v.id, np.zeros(6))
    infos = []
    for k in range(steps):
        t = k * planner.dt_s
        obs = {vid: VehicleObservation(s[:3].copy(), s[3:].copy(), 0.0) for vid, s in x.items()}
        ref = timeline.reference(t) if reference_of is None else reference_of(timeline.reference(t))
        planner.step(t, obs, ref)
        infos.append(planner.last_info)
        for vid in x:
            x[vid] = a @ x[vid] + b @ np.array(planner.last_info.extra[vid]["input_mps2"])
    return planner, infos, x


def small_mission(
    trajectory: dict, spawns: dict, planner: dict | None = None, kind: str = "plane"
) -> Mission:
    """A mission of case 1's diamond whose leader starts on `trajectory` (no fly-on shift: for the
    nominal runs)."""
    slots = {"uav1": [0, 0, 0], "uav2": [-20, -20, 0], "uav3": [-20, 20, 0], "uav4": [-40, 0, -5]}
    ids = list(spawns)
    return Mission.model_validate(
        {
            "name": "dmpc_unit",
            "origin": {"lat_deg": 36.65, "lon_deg": 117.12, "alt_m": 50.0},
            "duration_s": 20.0,
            "takeoff_alt_m": 50.0,
            "vehicles": [{"id": vid, "type": kind, "spawn_ned_m": spawns[vid]} for vid in ids],
            "formations": {"f": {"slots_m": {vid: slots[vid] for vid in ids}}},
            "leader": {"type": "vehicle", "vehicle": "uav1", "trajectory": trajectory},
            "planner": {"type": "dmpc_relative", **(planner or {})},
            "events": [{"type": "formation", "t_s": 0, "formation": "f"}],
        }
    )


LINE = {"type": "line", "start_ned_m": [0.0, 0.0, -50.0], "constant_velocity_ned_mps": [15.0, 0.0, 0.0]}
CIRCLE = {
    "type": "circle", "center_ned_m": [0.0, 100.0, -50.0], "radius_m": 100.0,
    "angular_rate_radps": 0.15, "phase_rad": -math.pi / 2,
}  # fmt: skip
ON_SLOTS = {"uav1": [0, 0, 0], "uav2": [-20, -20, 0], "uav3": [-20, 20, 0], "uav4": [-40, 0, 0]}
OFF_SLOTS = {"uav1": [0, 0, 0], "uav2": [-16, -26, 0], "uav3": [-26, 24, 0], "uav4": [-34, 4, 0]}


def increases(infos, vid: str) -> int:
    return sum(bool(info.extra[vid].get("cost_increase")) for info in infos)


# ---------------------------------------------------------------------------------------------
# Claim 9 (second half): the terminal law of Theorem 1


def test_the_terminal_law_is_stable_for_any_positive_gains_and_its_cost_is_the_terminal_cost():
    for k1 in (0.1, 0.5, 1.0, 1.5, 3.0, 8.0):
        for k2 in (0.1, 0.5, 1.5, 4.0):
            assert np.all(continuous_poles(k1, k2).real < 0), (k1, k2)  # (40)-(43)
    # A gain of zero (or below) is not stable: s^2 + k2 s + 1 with k1 = 0 still is, k1 = k2 = 0 is not.
    assert not np.all(continuous_poles(0.0, 0.0).real < 0)
    defaults = DmpcRelativeConfig(type="dmpc_relative")
    assert sampled_spectral_radius(defaults.terminal_k1, defaults.terminal_k2, 0.1) < 1.0
    m = error_model(0.1, 10.0, 4.0, 2.0, 1.5, 1.5)
    closed = m.a + m.b @ m.k
    # P is the terminal law's cost to go: P = closed' P closed + Q + K'RK.
    np.testing.assert_allclose(closed.T @ m.p @ closed + m.q + m.k.T @ m.r @ m.k, m.p, rtol=1e-9)
    x = np.array([3.0, -2.0, 1.0, 0.5, 0.0, -1.0])
    tail = 0.0
    for _ in range(2000):
        tail += m.stage_cost(x, m.k @ x)
        x = closed @ x
    assert tail == pytest.approx(m.terminal_cost(np.array([3.0, -2.0, 1.0, 0.5, 0.0, -1.0])), rel=1e-9)


def test_gains_whose_sampled_terminal_law_is_unstable_are_refused():
    with pytest.raises(ValueError, match="terminal law is unstable"):
        DmpcRelativeConfig(type="dmpc_relative", terminal_k1=15.0, terminal_k2=15.0)
    DmpcRelativeConfig(type="dmpc_relative", terminal_k1=15.0, terminal_k2=15.0, rate_hz=100.0)


# ---------------------------------------------------------------------------------------------
# Claim 4 and 1 at the QP: the limits, built once, warm-started


def _hard_starts(rng, n, kind):
    """Flyable starts far from references that run away, so that the limits bind: a plane at
    11-19 m/s on any course climbing or sinking up to 4 m/s, a quad at up to 8 m/s."""
    for _ in range(n):
        course, speed = rng.uniform(-math.pi, math.pi), rng.uniform(11.0, 19.0)
        if kind == "quad":
            speed = rng.uniform(0.0, 8.0)
        v = [speed * math.cos(course), speed * math.sin(course), rng.uniform(-1.4, 1.4)]
        if kind == "plane":
            v[2] = rng.uniform(-4.0, 4.0)
        x0 = np.concatenate([rng.uniform(-30, 30, 3), v])
        ref0 = np.concatenate([rng.uniform(-30, 30, 3), rng.uniform(-19, 19, 2), [rng.uniform(-3, 3)]])
        yield x0, ref0, rng.uniform(-12, 12, 3), course


@pytest.mark.parametrize("kind", ["plane", "quad"])
def test_every_plan_keeps_the_papers_limits_and_the_vehicles_envelope(kind):
    c = DmpcRelativeConfig(type="dmpc_relative")
    if kind == "plane":
        env = plane_envelope(FixedWingParams(), 12.0, 20.0, 10.0, c.plane_min_speed_margin_mps)
    else:
        env = quad_envelope(12.0, 20.0, 10.0)
    m = error_model(0.1, c.position_weight, c.velocity_weight, c.input_weight, c.terminal_k1, c.terminal_k2)
    qp = VehicleQp(m, c.horizon_steps, env, c.bound_recovery_mps2)
    checked = 0
    for x0, ref0, acc, course in _hard_starts(np.random.default_rng(7), 20, kind):
        u_prev = np.zeros(3)
        for k in range(5):  # a few closed-loop steps on the model from each start
            s = (k + np.arange(c.horizon_steps + 1)[:, None]) * 0.1
            refs = np.hstack([ref0[:3] + ref0[3:] * s + 0.5 * acc * s * s, ref0[3:] + acc * s])
            sol = qp.solve(x0, refs, np.tile(acc, (c.horizon_steps, 1)), u_prev, course)
            assert sol.ok, sol.status
            u, v = sol.inputs, sol.states[1:, 3:]
            assert np.all(np.abs(u) <= 12.0 + TOL)  # paper: |u| <= 12 per axis
            assert np.all(u >= env.input_low_mps2 - TOL) and np.all(u <= env.input_high_mps2 + TOL)
            du = np.diff(np.vstack([u_prev, u]), axis=0)
            assert np.all(np.abs(du) <= 10.0 + TOL)  # paper: acceleration change <= 10 per step
            assert np.all(np.abs(v) <= 20.0 + TOL)  # paper: |v| <= 20 m/s per axis
            if kind == "quad":
                assert np.all(np.abs(v[:, :2]) <= 12.0 + TOL)  # PX4 MPC_XY_VEL_MAX
                assert np.all(v[:, 2] >= -3.0 - TOL) and np.all(v[:, 2] <= 1.5 + TOL)  # PX4 climb/descent
            else:
                pe = env.plane
                vel0 = x0[3:]
                t = np.array([vel0[0], vel0[1], 0.0]) / math.hypot(vel0[0], vel0[1])
                n = np.array([-t[1], t[0], 0.0])
                assert np.all(v @ t >= pe.min_speed_mps - TOL)  # minimum airspeed (linearised)
                assert np.all(v @ t <= pe.max_speed_mps + TOL)
                assert np.all(np.abs(u @ n) <= pe.max_lateral_accel_mps2 + TOL)  # turn-rate limit
                v_from = np.vstack([vel0, v])[:-1]  # the velocity each input starts from
                airspeed_command = v_from @ t + pe.tau_airspeed_s * (u @ t)
                assert np.all(airspeed_command >= pe.min_speed_mps - 10 * TOL)
                assert np.all(airspeed_command <= pe.max_speed_mps + 10 * TOL)
                climb_command = -v_from[:, 2] - pe.tau_climb_s * u[:, 2]
                assert np.all(np.abs(climb_command) <= 5.0 + 10 * TOL)
            checked += 1
            u_prev = u[0]
            x0 = m.a @ x0 + m.b @ u[0]
            course = math.atan2(x0[4], x0[3])
    assert checked == 100


def test_each_uav_has_one_qp_built_once_and_kept():
    mission = small_mission(LINE, OFF_SLOTS)
    timeline = MissionTimeline(mission)
    planner = make_planner(planner_context(mission, timeline), mission.planner)
    solvers = {vid: agent.qp.qp._solver for vid, agent in planner.agents.items()}
    assert len({id(s) for s in solvers.values()}) == 4  # one QP per UAV
    for k in range(20):
        obs = {
            vid: VehicleObservation(
                np.array([1.5 * k + 3 * i, 2.0 * i, -50.0]), np.array([15.0, 0.0, 0.0]), 0.0
            )
            for i, vid in enumerate(planner.agents)
        }
        planner.step(k * 0.1, obs, timeline.reference(k * 0.1))
        assert all(
            info["status"] == "solved" for vid, info in planner.last_info.extra.items() if vid in solvers
        )
    assert all(agent.qp.qp._solver is solvers[vid] for vid, agent in planner.agents.items())  # never rebuilt


@pytest.mark.parametrize("kind", ["plane", "quad"])
def test_warm_starting_from_the_shifted_plan_needs_fewer_iterations_than_a_cold_start(kind):
    """The agent's warm start (its previous plan and multipliers shifted one step, one terminal-law
    step appended) against a cold start of the same problem on a fresh QP, along a closed loop."""
    m = error_model(0.1, 10.0, 4.0, 2.0, 1.5, 1.5)
    env = plane_envelope(FixedWingParams(), 12, 20, 10, 0.5) if kind == "plane" else quad_envelope(12, 20, 10)
    agent = Agent("uav2", m, VehicleQp(m, 10, env, 1.0), 1e-3)
    speed = 15.0 if kind == "plane" else 5.0
    x0 = np.array([-4.0, 6.0, -50.0, speed if kind == "plane" else 0.0, 0.0, 0.0])
    warm, cold = [], []
    for k in range(40):
        s = (k + np.arange(11)[:, None]) * 0.1
        refs = np.hstack([np.array([0.0, 0.0, -50.0]) + np.array([speed, 0.0, 0.0]) * s,
                          np.tile([speed, 0.0, 0.0], (11, 1))])  # fmt: skip
        accels = np.zeros((10, 3))
        fresh = VehicleQp(m, 10, env, 1.0).solve(x0, refs, accels, agent.u_prev.copy(), 0.0)
        step = agent.step(x0, 0.0, refs, accels)
        np.testing.assert_allclose(step.input_mps2, fresh.inputs[0], atol=2e-3)  # the same optimum
        warm.append(step.info["iterations"])
        cold.append(fresh.iterations)
        x0 = m.a @ x0 + m.b @ step.input_mps2
    assert sum(warm) < (0.85 if kind == "plane" else 0.6) * sum(cold), (warm, cold)


# ---------------------------------------------------------------------------------------------
# Claim 9 (first half): each UAV's optimal cost does not increase


@pytest.mark.parametrize("horizon_steps", [3, 10])
@pytest.mark.parametrize("path", ["line", "circle"])
def test_the_leaders_optimal_cost_never_increases_on_its_model(path, horizon_steps):
    """The leader knows its reference exactly over the horizon: on the model (no mismatch) the
    terminal cost of the terminal law makes J* a Lyapunov function, from a 13 m offset, on a line
    and in a turn. (Without that terminal cost a 3-step horizon sees J* rise: checked by hand.)"""
    trajectory = LINE if path == "line" else CIRCLE
    spawns = {"uav1": [-8.0, 10.0, 0.0], "uav2": [-20.0, -20.0, 0.0]}
    mission = small_mission(trajectory, spawns, {"horizon_steps": horizon_steps})
    planner, infos, _ = nominal(mission)
    costs = [info.extra["uav1"]["cost"] for info in infos]
    assert increases(infos, "uav1") == 0
    assert sum("cost_increase" in info.extra["uav1"] for info in infos) == 199  # every step checked
    assert costs[0] > 1e3 and costs[-1] < 1e-3 * costs[0]  # and it converges


def test_a_followers_optimal_cost_never_increases_while_its_neighbours_move_as_it_predicts():
    """Followers of a leader flying its line (constant acceleration: zero) predict it exactly; the
    follower of a converging follower does not, and the check sees that too."""
    planner, infos, _ = nominal(small_mission(LINE, OFF_SLOTS))
    assert increases(infos, "uav1") == 0
    assert increases(infos, "uav2") == 0 and increases(infos, "uav3") == 0
    for vid in ("uav2", "uav3", "uav4"):
        assert infos[-1].extra[vid]["cost"] < 1e-6 * infos[0].extra[vid]["cost"]
    # The leader starting off its line accelerates: uav2/uav3's constant-acceleration prediction
    # is wrong while it does, and their optimal costs rise now and then: counted.
    _, infos, _ = nominal(small_mission(LINE, {**OFF_SLOTS, "uav1": [-8.0, 10.0, 0.0]}))
    assert increases(infos, "uav1") == 0
    assert increases(infos, "uav2") + increases(infos, "uav3") > 0
    counted = sum(info.extra["_counters"]["cost_increases"] for info in infos)
    assert counted == sum(increases(infos, vid) for vid in ("uav1", "uav2", "uav3", "uav4"))


# ---------------------------------------------------------------------------------------------
# Claims 2 and 3: only the leader has the reference; a follower uses its own state and its
# in-neighbours' relative states


def _fresh_planner(mission: Mission):
    timeline = MissionTimeline(mission)
    return make_planner(planner_context(mission, timeline), mission.planner), timeline


def _observations(positions: dict, velocity=(15.0, 0.0, 0.0)) -> dict:
    return {
        vid: VehicleObservation(np.asarray(p, float), np.asarray(velocity, float), 0.0)
        for vid, p in positions.items()
    }


def _run(mission, history, reference_of=lambda ref: ref):
    """Step a fresh planner through `history` (a list of position dicts); the last commands."""
    planner, timeline = _fresh_planner(mission)
    for k, positions in enumerate(history):
        commands = planner.step(0.1 * k, _observations(positions), reference_of(timeline.reference(0.1 * k)))
    return commands


def _same(a, b) -> bool:
    return np.array_equal(a.velocity_ned_mps, b.velocity_ned_mps)


def test_a_follower_plans_from_its_own_state_and_its_neighbours_relative_states_only():
    mission = small_mission(LINE, OFF_SLOTS)  # graph 1 -> 2, 1 -> 3, 2 -> 4
    base = {vid: np.array(p, float) + np.array([0.0, 0.0, -50.0]) for vid, p in OFF_SLOTS.items()}
    history = [{vid: p + np.array([1.5 * k, 0.0, 0.0]) for vid, p in base.items()} for k in range(4)]
    ref = _run(mission, history)
    # uav3 is no neighbour of uav4: moving it changes nothing of uav4's plan.
    moved = [{**h, "uav3": h["uav3"] + np.array([7.0, -3.0, 2.0])} for h in history]
    assert _same(_run(mission, moved)["uav4"], ref["uav4"])
    assert not _same(_run(mission, moved)["uav3"], ref["uav3"])
    # The reference line (the leader's) is not a follower's: garbling it changes no follower.
    garbled = _run(
        mission,
        history,
        lambda r: dataclasses.replace(
            r, leader_position_ned_m=r.leader_position_ned_m + 50.0,
            leader_velocity_ned_mps=np.full(3, np.nan), leader_acceleration_ned_mps2=np.full(3, 9.0),
        ),
    )  # fmt: skip
    for vid in ("uav2", "uav3", "uav4"):
        assert _same(garbled[vid], ref[vid])
    # Only relative states count: uav4 and its neighbour uav2 moved together, same command.
    together = [{**h, "uav2": h["uav2"] + 5.0, "uav4": h["uav4"] + 5.0} for h in history]
    np.testing.assert_allclose(
        _run(mission, together)["uav4"].velocity_ned_mps, ref["uav4"].velocity_ned_mps, atol=1e-4
    )
    # ... while its neighbour alone moved changes it (the check can fail).
    neighbour = [{**h, "uav2": h["uav2"] + 5.0} for h in history]
    assert not _same(_run(mission, neighbour)["uav4"], ref["uav4"])


def test_the_followers_converge_without_the_reference_line():
    """The leader keeps its trajectory (its own); the reference the planner is handed carries no
    leader position, velocity or acceleration at all: the formation still forms."""

    def no_leader(ref: FormationReference) -> FormationReference:
        nan = np.full(3, np.nan)
        return dataclasses.replace(
            ref, leader_position_ned_m=nan, leader_velocity_ned_mps=nan, leader_acceleration_ned_mps2=nan
        )

    planner, infos, x = nominal(small_mission(LINE, OFF_SLOTS), reference_of=no_leader)
    slots = {"uav2": [-20, -20, 0], "uav3": [-20, 20, 0], "uav4": [-40, 0, -5]}
    for vid, slot in slots.items():
        assert np.linalg.norm(x[vid][:3] - x["uav1"][:3] - np.array(slot)) < 0.01
    assert not any(info.fallbacks for info in infos)


def test_relative_sensing_noise_is_drawn_from_the_mission_seed():
    def states(seed: int, sigma: float, noise_seed=None, steps: int = 10):
        data = small_mission(LINE, OFF_SLOTS).model_dump()
        data["seed"] = seed
        data["planner"].update(
            relative_position_noise_m=sigma, relative_velocity_noise_mps=sigma, noise_seed=noise_seed
        )
        return nominal(Mission.model_validate(data), steps=steps)[2]

    a, b = states(3, 0.5), states(3, 0.5)
    assert all(np.array_equal(a[vid], b[vid]) for vid in a)  # deterministic
    assert not np.array_equal(a["uav4"], states(4, 0.5)["uav4"])  # another mission seed, other draws
    assert all(np.array_equal(states(4, 0.5, noise_seed=3)[vid], a[vid]) for vid in a)  # noise_seed wins
    clean = states(3, 0.0)
    assert np.array_equal(a["uav1"], clean["uav1"])  # the leader senses nobody
    assert not np.array_equal(a["uav2"], clean["uav2"])
    # The noisy formation still forms (0.5 m / 0.5 m/s sigma): within a metre of its slots.
    x = states(3, 0.5, steps=60)
    for vid, slot in {"uav2": [-20, -20, 0], "uav3": [-20, 20, 0], "uav4": [-40, 0, -5]}.items():
        assert np.linalg.norm(x[vid][:3] - x["uav1"][:3] - np.array(slot)) < 1.0


# ---------------------------------------------------------------------------------------------
# Bad input: the sensing graph


def _problems_with_graph(graph) -> list[str]:
    data = yaml.safe_load((MISSIONS / "dmpc2022_case1_straight.yaml").read_text())
    data["planner"]["sensing_graph"] = graph
    with pytest.raises(MissionError) as info:
        parse_mission(yaml.safe_dump(data, sort_keys=False))
    return info.value.problems


@pytest.mark.parametrize(
    ("graph", "where", "words"),
    [
        ([["uav1", "uav2"], ["uav1", "uav3"]], "planner.sensing_graph", ["no sensing path", "uav1 to uav4"]),
        ([["uav1", "uav2"], ["uav1", "uav3"], ["uav4", "uav2"]], "planner.sensing_graph", ["to uav4"]),
        (
            [["uav1", "uav2"], ["uav1", "uav3"], ["uav2", "uav9"]],
            "planner.sensing_graph.2.1",
            ["unknown vehicle 'uav9'"],
        ),
        (
            [["uav1", "uav2"], ["uav1", "uav3"], ["uav2", "uav4"], ["uav4", "uav4"]],
            "planner.sensing_graph.3",
            ["self-loop"],
        ),
        (
            [["uav1", "uav2"], ["uav1", "uav3"], ["uav2", "uav4"], ["uav2", "uav1"]],
            "planner.sensing_graph.3",
            ["leader uav1"],
        ),
        (
            [["uav1", "uav2"], ["uav1", "uav3"], ["uav2", "uav4"], ["uav1", "uav2"]],
            "planner.sensing_graph.3",
            ["repeats edge 0"],
        ),
    ],
    ids=["unreachable", "reached_only_backwards", "unknown_id", "self_loop", "into_the_leader", "repeated"],
)
def test_a_bad_sensing_graph_is_refused_with_the_reason(graph, where, words):
    problems = _problems_with_graph(graph)
    assert any(p.startswith(where + ":") and all(w in p for w in words) for p in problems), problems


def test_the_default_graph_is_the_notes_tree_and_reaches_everyone():
    ids = [f"uav{k}" for k in range(1, 9)]
    assert default_graph(ids[:4], "uav1") == [("uav1", "uav2"), ("uav1", "uav3"), ("uav2", "uav4")]
    assert unreachable(default_graph(ids, "uav3"), ids, "uav3") == []


# ---------------------------------------------------------------------------------------------
# The paper's cases in the batch simulator (claims 1, 4-8, 10)


def _check_plane_start(f: Flight) -> None:
    """The plane missions' premise (module docstring): the leader starts on its trajectory."""
    if f.mission.vehicles[0].type == "plane":
        assert f.leader_error_m()[0] < 0.5, "the leader does not start on its line (the airborne start)"


def _failed(f: Flight) -> dict:
    return {k: v for k, v in f.metrics["criteria"].items() if not v["held"]}


def test_case1_distances_converge_after_about_the_papers_4_3_s():
    f = flight("case1_straight")
    _check_plane_start(f)
    assert not _failed(f), _failed(f)
    assert 3.3 <= f.metrics["pair_distance_settle_s"] <= 5.3  # paper: "after about 4.3 s" (+- 1 s)
    assert f.leader_error_m().max() < 0.1  # the leader tracks its line
    counters = f.metrics["planner_counters"]
    assert counters["cost_checks"] == 4 * 199 and counters["cost_increases"] <= 4  # the check, reported


def test_case2_converges_slower_than_case1_at_the_speed_its_radius_sets():
    f1, f2 = flight("case1_straight"), flight("case2_turn")
    _check_plane_start(f2)
    assert not _failed(f2), _failed(f2)
    assert f2.metrics["pair_distance_settle_s"] > f1.metrics["pair_distance_settle_s"]  # paper: slower
    speeds = np.linalg.norm(f2.velocities[f2.t >= 10.0], axis=2)
    assert np.all(np.abs(speeds - 0.15 * 100.0) < 0.3)  # every UAV at omega R = 15 m/s
    # The inputs settle to a curve that does not decay (the turn's 2.25 m/s^2 toward the centre).
    late = [np.linalg.norm(info.extra["uav1"]["input_mps2"]) for t, info, _ in f2.recorder.steps if t >= 10.0]
    assert np.allclose(late, 15.0**2 / 100.0, atol=0.2)


def test_case3_saturates_at_20_mps_its_tracking_error_grows_and_the_distances_still_converge():
    f = flight("case3_spiral")
    _check_plane_start(f)
    assert not _failed(f), _failed(f)
    traj = f.mission.leader.trajectory
    demanded = np.array([np.linalg.norm(traj.velocity_ned_mps(float(tk))) for tk in f.t])
    assert demanded[0] == pytest.approx(15.0, abs=0.01) and demanded[-1] > 21.0
    assert 10.0 < f.t[np.argmax(demanded > 20.0)] < 20.0  # crosses 20 m/s in the second half
    speed = np.linalg.norm(f.velocities[:, 0], axis=1)
    assert speed.max() <= 20.0 + 1e-6 and speed[-1] > 19.5  # saturated at the limit
    err = f.leader_error_m()
    assert err[f.t <= 10.0].max() < 0.1  # tracked while the radius is small
    assert err[-1] > 5.0 and err[-1] > 3.0 * err[np.searchsorted(f.t, 15.0)]  # then a growing error
    assert np.all(np.diff(err[f.t >= 14.0]) > 0)
    settle = f.metrics["pair_distance_settle_s"]
    assert math.isfinite(settle) and settle > flight("case1_straight").metrics["pair_distance_settle_s"]


def test_case4_the_same_algorithm_flies_eight_uavs():
    f = flight("case4_eight")
    _check_plane_start(f)
    assert len(f.mission.vehicles) == 8 and not _failed(f), _failed(f)
    assert math.isfinite(f.metrics["pair_distance_settle_s"])
    planner = f.recorder.planner
    assert planner.neighbours["uav7"] == ("uav2", "uav4") and planner.neighbours["uav8"] == ("uav3", "uav4")


def test_case1_with_quads_meets_its_criteria():
    f = flight("case1_straight_quads")
    assert not _failed(f), _failed(f)
    assert 3.3 <= f.metrics["pair_distance_settle_s"] <= 5.3


@pytest.mark.parametrize("case", CASES)
def test_one_qp_per_uav_every_step_for_200_steps_within_every_limit(case):
    f = flight(case)
    steps = f.recorder.steps
    ids = f.mission.vehicle_ids
    assert len(steps) == 200 and steps[-1][0] == pytest.approx(19.9)  # claim 10: 200 steps of 0.1 s
    inputs = np.array([[info.extra[vid]["input_mps2"] for vid in ids] for _, info, _ in steps])
    for _, info, _ in steps:  # claim 1: every UAV solved its own QP at every step
        assert all(info.extra[vid]["status"] == "solved" for vid in ids) and not info.fallbacks
    assert np.abs(inputs).max() <= 12.0 + TOL  # claim 4: |u| <= 12 per axis
    assert np.abs(np.diff(inputs, axis=0)).max() <= 10.0 + TOL  # |delta u| <= 10 per step
    assert np.abs(f.velocities).max() <= 20.0 + 1e-6  # |v| <= 20 m/s per axis (true velocity)
    if f.mission.vehicles[0].type == "plane":
        speeds = np.linalg.norm(f.velocities, axis=2)
        assert speeds.min() >= 10.0 and speeds.max() <= 20.0 + 1e-6  # the plane's envelope
