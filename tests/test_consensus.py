"""Zhu 2017's consensus formation keeping (gcs/planners/consensus/): claims 1-9 of the method note.

docs/methods/zhu2017_consensus.md section 6 lists the claims; the mission is
mission_files/zhu2017_consensus.yaml. The flight here is the whole 1000 s mission in-process: the
mission's planner on three 6-DOF Aerosondes with Zhu's NDI flight control (SimulatedPlane +
SixDofPlaneModel, flown through vehicles/plane_flight.py exactly as the plane SITL flies them),
airborne from the start at the mission's spawn points, no sockets (about 35 s). Over MAVLink the
mission flies in benchmarks/bench_paper_missions.py.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcs.mission.loader import MissionError, load_mission, parse_mission
from gcs.mission.schema import Mission
from gcs.mission.timeline import MissionTimeline
from gcs.mission.vehicle_config import gps_spec, planner_context, sensor_spec
from gcs.planners import make_planner
from gcs.planners.base import PlannerContext, SetpointCommand, VehicleObservation
from gcs.planners.consensus.config import ConsensusConfig
from gcs.planners.consensus.consensus import rates_from_acceleration
from gcs.planners.consensus.graph import (
    adjacency,
    consensus_eigenvalues,
    consensus_matrix,
    converges,
    laplacian,
)
from gcs.report import Trace, compute_metrics
from gcs.sim.plane import cruise_setpoint
from gcs.sim.vehicle import SimVehicle
from vehicles import fixed_wing_6dof
from vehicles.environment import SteadyWind
from vehicles.fixed_wing_airframe import load_airframe, performance_params
from vehicles.plane_flight import PlaneFlight
from vehicles.simulated_plane import PHYSICS_RATE_HZ, SimulatedPlane, SixDofPlaneModel

MISSION_FILE = Path(__file__).resolve().parents[1] / "mission_files" / "zhu2017_consensus.yaml"
IDS = ["uav1", "uav2", "uav3"]
V_REF = 39.0


# ---------------------------------------------------------------------------------------------
# An in-process flight on the 6-DOF


class SixDofPlane(SimVehicle):
    """One Aerosonde on Zhu's NDI, airborne at the mission's take-off altitude above its spawn
    point (trimmed, straight and level at cruise on its spawn heading)."""

    def __init__(self, vehicle, mission: Mission, index: int) -> None:
        self.id = vehicle.id
        self.home_ned_m = np.array(vehicle.spawn_ned_m, dtype=float)
        airframe = load_airframe()
        params = performance_params(airframe)
        heading, alt = float(vehicle.spawn_yaw_rad), float(mission.takeoff_alt_m)
        state = fixed_wing_6dof.state_in_flight(
            (0.0, 0.0, -alt), heading, params.cruise_airspeed_mps, airframe
        )
        seed = mission.seed * 1000 + index + 1
        self.plane = SimulatedPlane(
            params, state, SteadyWind(), gps_spec(mission), seed,
            model=SixDofPlaneModel(airframe), sensors=sensor_spec(mission),
        )  # fmt: skip
        self.sim = self.plane
        self.flight = PlaneFlight(self.plane)
        self.setpoint = cruise_setpoint(heading, params.cruise_airspeed_mps, alt)

    def tick(self, dt_s: float) -> None:
        self.plane.advance(self.flight.command(self.setpoint, dt_s), dt_s)


class Flight:
    """A mission flown on the 6-DOF: the trace (10 Hz), true airspeeds, planner steps, metrics."""

    def __init__(self, mission: Mission, record_hz: float = 10.0) -> None:
        timeline = MissionTimeline(mission)
        planner = make_planner(planner_context(mission, timeline), mission.planner)
        planes = [SixDofPlane(v, mission, k) for k, v in enumerate(mission.vehicles)]
        dt = 1.0 / PHYSICS_RATE_HZ
        per_plan = round(PHYSICS_RATE_HZ / planner.rate_hz)
        per_record = round(PHYSICS_RATE_HZ / record_hz)
        self.trace = Trace(mission.vehicle_ids)
        airspeeds, self.steps = [], []
        n = round(mission.duration_s / dt)
        for k in range(n + 1):
            t = k * dt
            if k % per_record == 0:
                truth = [p.truth() for p in planes]
                self.trace.add(t, np.stack([x for x, _ in truth]), np.stack([u for _, u in truth]))
                airspeeds.append([p.plane.airspeed_mps for p in planes])
            if k == n:
                break
            if k % per_plan == 0:
                commands = planner.step(t, {p.id: p.observation() for p in planes}, timeline.reference(t))
                self.trace.add_planner_step(planner.last_info)
                self.steps.append((t, commands, planner.last_info.extra))
                for p in planes:
                    p.send(commands[p.id])
            for p in planes:
                p.tick(dt)
        self.t = np.array(self.trace.t_s)
        self.pos = np.stack(self.trace.truth_ned_m)
        self.airspeed = np.array(airspeeds)
        self.metrics = compute_metrics(self.trace, mission)
        self.mission = mission

    def window(self, t0: float, t1: float) -> np.ndarray:
        return (self.t >= t0) & (self.t <= t1)

    def pair_distance_errors(self) -> np.ndarray:
        """(T, 3): |d_ij - d*_ij| of uav1-uav2, uav1-uav3, uav2-uav3."""
        slots = {vid: np.array(s) for vid, s in self.mission.formations["triangle"].slots_m.items()}
        out = []
        for a, b in ((0, 1), (0, 2), (1, 2)):
            want = np.linalg.norm(slots[IDS[a]] - slots[IDS[b]])
            out.append(np.abs(np.linalg.norm(self.pos[:, a] - self.pos[:, b], axis=1) - want))
        return np.stack(out, axis=1)


@pytest.fixture(scope="module")
def mission() -> Mission:
    return load_mission(MISSION_FILE)


@pytest.fixture(scope="module")
def paper_flight(mission) -> Flight:
    """The whole mission file: the scattered start, the triangle forming, the turns at B (about
    255 s) and C (about 475 s), the circle from about 645 s (its second lap from about 806 s)."""
    return Flight(mission)


# ---------------------------------------------------------------------------------------------
# Claims 1-9 (method note section 6)


def test_claim4_the_mission_is_the_papers_scenario(mission):
    assert mission.vehicle_ids == IDS and all(v.type == "plane" for v in mission.vehicles)
    assert mission.duration_s == 1000.0 and mission.planner.rate_hz == 5.0  # 1000 s, 0.2 s step
    assert mission.planner.reference_speed_mps == V_REF and mission.planner.max_airspeed_mps == 47.0
    route = mission.leader.trajectory
    assert [tuple(w) for w in route.waypoints_ned_m[:3]] == [
        (0, 0, -100),
        (9600, 6400, -500),
        (0, 6400, -400),
    ]
    assert route.circle.center_ned_m == (0, 0, -100) and route.circle.radius_m == 1000.0
    assert not route.circle.clockwise
    slots = {vid: np.array(s) for vid, s in mission.formations["triangle"].slots_m.items()}
    for a, b in (("uav1", "uav2"), ("uav1", "uav3"), ("uav2", "uav3")):  # the 4 m horizontal triangle
        assert np.linalg.norm((slots[a] - slots[b])[:2]) == pytest.approx(4.0, abs=1e-3)
    assert slots["uav2"][2] - slots["uav1"][2] == slots["uav3"][2] - slots["uav1"][2] == 4.0  # 4 m lower
    spawns = np.array([v.spawn_ned_m for v in mission.vehicles])
    assert min(np.linalg.norm(spawns[a] - spawns[b]) for a, b in ((0, 1), (0, 2), (1, 2))) > 20.0  # scattered


def test_claim2_the_planner_orders_pitch_heading_and_airspeed_only(paper_flight):
    for _, commands, _ in paper_flight.steps[::50]:
        for cmd in commands.values():
            assert cmd.is_attitude_order and cmd.position_ned_m is None and cmd.velocity_ned_mps is None
            assert all(math.isfinite(x) for x in (cmd.pitch_rad, cmd.yaw_rad, cmd.airspeed_mps))


def test_claim5_the_formation_holds_by_600_s_and_through_the_turns(paper_flight):
    m = paper_flight.metrics
    held = {k: v["held"] for k, v in m["criteria"].items()}
    assert all(held.values()), m["criteria"]
    # "Formation keeping within 600 s" (paper); ours settles much earlier (measured 118 s / 125 s).
    assert m["pair_distance_settle_s"] <= 600.0 and m["formation_error_settle_s"] <= 600.0
    # From there on, through the turns at B and C: every pair within 0.5 m of its distance and
    # the paper's error measure (7) of both followers near 0.
    errors = paper_flight.pair_distance_errors()
    assert errors[paper_flight.t >= 200.0].max() < 0.5  # measured 0.12 m (the turn at C)
    assert errors[paper_flight.t >= 600.0].max() < 0.2  # into and round the circle
    for t, _, extra in paper_flight.steps:
        if t >= 300.0:
            assert extra["uav2"]["errors"]["position_m"] < 1.0 and extra["uav3"]["errors"]["position_m"] < 1.0
    assert m["min_separation_m"] > 3.5


def test_claim6_the_laggard_chases_faster_than_v_ref_early_but_never_above_47(paper_flight):
    early = paper_flight.window(0.0, 300.0)
    u3 = paper_flight.airspeed[early, 2]
    assert u3.max() > V_REF + 2.0  # U3 starts 80 m behind (measured 42.8 m/s)
    assert u3.mean() > V_REF  # and flies faster than V_ref on the whole
    assert paper_flight.airspeed.max() <= 47.0  # V_max (claim 1)
    assert paper_flight.airspeed[:, 0].max() < V_REF + 0.5  # U1, the root, keeps V_ref


def test_claim8_every_turn_shows_a_transient_that_decays(paper_flight):
    errors = paper_flight.pair_distance_errors().max(axis=1)
    # When U1's guidance moves onto the arcs at B (piece 1) and C (3) and onto the circle (5).
    entered = {}
    for t, _, extra in paper_flight.steps:
        entered.setdefault(extra["uav1"]["segment"], t)
    for piece in (1, 3, 5):
        t_turn = entered[piece]
        during = errors[paper_flight.window(t_turn - 5.0, t_turn + 45.0)].max()
        after = errors[paper_flight.window(t_turn + 60.0, t_turn + 70.0)].max()
        assert during < 0.5 and after < 0.05, (piece, t_turn, during, after)  # measured 0.10 / 0.04 at most
    # Where the formation had settled before the turn (C), the turn's transient stands out.
    t_c = entered[3]
    before = errors[paper_flight.window(t_c - 30.0, t_c - 5.0)].max()
    during = errors[paper_flight.window(t_c - 5.0, t_c + 45.0)].max()
    assert during > 5.0 * before and during > 0.02, (before, during)  # measured 0.001 -> 0.10 m


SECOND_LAP = (820.0, 1000.0)  # the circle is entered at 645 s; one lap is 2 pi 1000 m / 39 m/s = 161 s


def test_claim7_on_the_circle_the_outer_plane_flies_faster(paper_flight):
    # Counter-clockwise: uav3 (right of U1) is outside, uav2 inside. V_i -> 39 R_i / 1000 with
    # R_i = 1000 -+ 2 m: 38.922 / 39.000 / 39.078 m/s.
    lap = paper_flight.window(*SECOND_LAP)
    mean = paper_flight.airspeed[lap].mean(axis=0)
    assert mean == pytest.approx([39.0, 39.0 * 998 / 1000, 39.0 * 1002 / 1000], abs=0.01)
    assert mean[2] > mean[0] > mean[1]


def test_claim9_in_the_second_lap_the_formation_tracks_the_circle(paper_flight):
    lap = paper_flight.window(*SECOND_LAP)
    radius = np.linalg.norm(paper_flight.pos[lap, :, :2], axis=2)  # about A = the origin
    assert np.abs(radius[:, 0] - 1000.0).max() < 1.0  # U1, the formation's reference, on the circle
    assert np.abs(radius[:, 1] - 998.0).max() < 1.0 and np.abs(radius[:, 2] - 1002.0).max() < 1.0
    assert np.abs(-paper_flight.pos[lap, :, 2] - [100.0, 96.0, 96.0]).max() < 0.5
    assert paper_flight.pair_distance_errors()[lap].max() < 0.05


# ---------------------------------------------------------------------------------------------
# Claim 3: the consensus matrix and the graph


def test_claim3_the_missions_graph_converges_for_its_gamma(mission):
    cfg = mission.planner
    a = adjacency(IDS, cfg.edge_list(IDS), cfg.adjacency_weight_per_s2)
    assert np.allclose(a, 0.02 * np.array([[0, 0, 0], [1, 0, 1], [1, 1, 0]]))  # U1 the root
    assert np.allclose(np.sort(np.linalg.eigvals(laplacian(a)).real), [0.0, 0.02, 0.06])
    eig = consensus_eigenvalues(a, cfg.gamma_s)
    # They are Gamma = [[0, I], [-L, -gamma L]]'s (this Gamma has no Jordan block but at 0).
    gamma_matrix = consensus_matrix(a, cfg.gamma_s)
    assert np.sort_complex(eig) == pytest.approx(np.sort_complex(np.linalg.eigvals(gamma_matrix)), abs=1e-6)
    zero = np.abs(eig) < 1e-12
    assert zero.sum() == 2  # the common position and velocity
    assert eig[~zero].real.max() < 0.0
    assert converges(a, cfg.gamma_s)[0]


def test_claim3_a_directed_cycle_needs_a_large_enough_gamma():
    # The note's check: a directed 3-cycle (eig(L) = {0, 1.5 +- 0.866j} with unit weights)
    # converges only for gamma > 0.408; with a_ij = w the bound scales as 1 / sqrt(w).
    cycle = [("uav1", "uav2"), ("uav2", "uav3"), ("uav3", "uav1")]
    a = adjacency(IDS, cycle)
    assert np.allclose(
        np.sort_complex(np.linalg.eigvals(laplacian(a))), [0, 1.5 - 0.866j, 1.5 + 0.866j], atol=1e-3
    )
    assert not converges(a, 0.38)[0] and converges(a, 0.43)[0]
    assert not converges(adjacency(IDS, [("uav1", "uav2")]), 2.0)[0]  # uav3 hears nobody: no tree
    assert not converges(0.02 * a, 2.0)[0] and converges(0.02 * a, 3.0)[0]  # 0.408 / sqrt(0.02) = 2.89
    tree = [("uav1", "uav2"), ("uav1", "uav3")]  # a rooted tree: any gamma > 0
    assert converges(adjacency(IDS, tree), 0.01)[0]


MISSION_TEXT = MISSION_FILE.read_text()


def refusals(old: str, new: str) -> str:
    assert old in MISSION_TEXT
    with pytest.raises(MissionError) as err:
        parse_mission(MISSION_TEXT.replace(old, new, 1), "zhu2017_consensus.yaml")
    return str(err.value)


EDGES = "edges: [[uav1, uav2], [uav1, uav3], [uav2, uav3], [uav3, uav2]]"


def test_a_graph_without_a_path_from_the_root_is_refused_naming_the_vehicle():
    text = refusals(EDGES, "edges: [[uav1, uav2], [uav3, uav2]]")
    assert "uav3 hears nothing of uav1" in text and "directed spanning tree" in text
    # Two vehicles nobody reaches from the best root are both named.
    text = refusals(EDGES, "edges: [[uav2, uav1]]")
    assert "uav1 hears nothing" not in text
    assert "uav3 hears nothing of uav2" in text


def test_unknown_vehicles_self_loops_and_non_converging_gammas_are_refused():
    text = refusals(EDGES, "edges: [[uav1, uav2], [uav1, uav9], [uav2, uav3]]")
    assert "planner.graph.edges.1.1: unknown vehicle 'uav9'" in text
    text = refusals(EDGES, "edges: [[uav1, uav2], [uav3, uav3], [uav2, uav3]]")
    assert "planner.graph.edges.1: a self-loop: an edge joins two vehicles, not uav3 to itself" in text
    text = refusals(EDGES, "edges: [[uav1, uav2], [uav2, uav3], [uav3, uav1]]")  # a cycle, gamma 2, a_ij 0.02
    assert "planner.gamma_s: the consensus (9) does not converge on this graph with gamma_s = 2" in text
    assert "gamma_s" in refusals("gamma_s: 2.0 ", "gamma_s: 0.9 ")  # the paper's gamma > 1


def test_quads_and_a_leader_without_a_route_are_refused():
    text = refusals("- {id: uav2, type: plane,", "- {id: uav2, type: quad,")
    assert "vehicles.1.type: planner consensus flies planes, not quads" in text
    text = refusals("  trajectory:\n    type: route", "  trajectory:\n    type: routes")
    assert "leader" in text
    text = refusals("      - [987.72, 156.25, -100.0]", "      - [987.72, 256.25, -100.0]")
    assert "the last waypoint must lie on the circle" in text


# ---------------------------------------------------------------------------------------------
# Pieces


def test_orders_from_an_acceleration_are_the_exact_inversion_of_the_point_mass():
    rng = np.random.default_rng(4)
    for _ in range(20):
        speed, course, gamma = rng.uniform(25, 47), rng.uniform(-math.pi, math.pi), rng.uniform(-0.3, 0.3)
        accel = rng.normal(size=3)
        v_dot, gamma_dot, course_dot = rates_from_acceleration(accel, speed, course, gamma)
        cg, sg, cc, sc = math.cos(gamma), math.sin(gamma), math.cos(course), math.sin(course)
        # d/dt of V (cg cc, cg sc, -sg) in NED
        rebuilt = (
            v_dot * np.array([cg * cc, cg * sc, -sg])
            + speed * gamma_dot * np.array([-sg * cc, -sg * sc, -cg])
            + speed * cg * course_dot * np.array([-sc, cc, 0.0])
        )
        assert rebuilt == pytest.approx(accel, abs=1e-9)


def test_a_silent_neighbour_drops_out_and_the_others_fly_on(mission):
    timeline = MissionTimeline(mission)
    planner = make_planner(planner_context(mission, timeline), mission.planner)
    ref = timeline.reference(0.0)
    obs = {
        vid: VehicleObservation(np.array([-10.0 * k, 0.0, -100.0]), np.array([39.0, 0.0, 0.0]), 0.0)
        for k, vid in enumerate(IDS)
    }
    full = planner.step(0.0, obs, ref)
    del obs["uav3"]
    alone = planner.step(0.2, obs, timeline.reference(0.2))
    assert set(full) == set(IDS) and set(alone) == {"uav1", "uav2"}
    assert isinstance(alone["uav2"], SetpointCommand) and math.isfinite(alone["uav2"].airspeed_mps)


def test_the_planner_needs_the_route():
    with pytest.raises(ValueError, match="route"):
        make_planner(PlannerContext.for_vehicles(IDS, kind="plane"), ConsensusConfig(type="consensus"))
