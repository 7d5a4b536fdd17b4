"""Fixed-wing fleets end to end: the mission's `plane_model` and `plane_start`, the SITL command
line, the planner's view of a plane, the batch simulator's planes (gcs/sim/plane.py)."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from gcs.launcher import sitl_argv
from gcs.mission.loader import MissionError, parse_mission
from gcs.mission.schema import Environment
from gcs.mission.vehicle_config import planner_context
from gcs.sim.plane import SimPlaneVehicle
from mavproto.modes import FlightMode
from sitl.__main__ import build_parser, config_from_args
from sitl.autopilot.commander import LandedState
from sitl.vehicle_process import VehicleConfig, build_autopilot

MISSIONS = Path(__file__).resolve().parents[1] / "mission_files"


def heading_step(**changes) -> dict:
    """zhao_ch3_heading_step.yaml as data, with top-level `changes`."""
    data = yaml.safe_load((MISSIONS / "zhao_ch3_heading_step.yaml").read_text())
    data.update(changes)
    return data


def problems(data: dict) -> list[str]:
    try:
        parse_mission(yaml.safe_dump(data, sort_keys=False))
    except MissionError as err:
        return err.problems
    return []


def test_plane_model_on_a_quad_or_an_unknown_model_is_refused_with_its_field_path():
    data = yaml.safe_load((MISSIONS / "zhao_ch4_case1.yaml").read_text())
    data["vehicles"][1]["plane_model"] = "6dof"
    found = problems(data)
    assert len(found) == 1 and "vehicles.1.plane_model: plane_model is for planes (type: plane)" in found[0]
    data = heading_step()
    data["vehicles"][0]["plane_model"] = "7dof"
    found = problems(data)
    assert len(found) == 1 and found[0].startswith("vehicles.0.plane_model:") and "'6dof'" in found[0]
    assert "plane_start" in problems(heading_step(plane_start="catapult"))[0]


def test_plane_model_reaches_the_sitl_and_the_planner():
    data = heading_step()
    data["vehicles"][1]["plane_model"] = "6dof"
    mission = parse_mission(yaml.safe_dump(data, sort_keys=False))
    argv = [sitl_argv(mission, k, 14540, None) for k in range(2)]
    assert argv[0][argv[0].index("--plane-model") + 1] == "low_order"
    assert argv[1][argv[1].index("--plane-model") + 1] == "6dof"
    lead, wing = planner_context(mission).vehicles
    assert (lead.airframe, wing.airframe) == ("low_order", "aerosonde")
    assert lead.model.cruise_airspeed_mps == 15.0
    assert wing.model.cruise_airspeed_mps == 39.0  # Zhu 2017's V_ref
    assert wing.model.max_airspeed_mps == 47.0 and wing.model.mass_kg == pytest.approx(13.5)


@pytest.mark.parametrize("model, cruise_mps", [("low_order", 15.0), ("6dof", 39.0)])
def test_batch_plane_of_either_model_starts_airborne_and_flies_on(model, cruise_mps):
    """In flight at takeoff_alt_m above its spawn, straight and level at its model's cruise
    airspeed on its spawn heading; 10 s later still on that course, speed and altitude."""
    mission = SimpleNamespace(seed=0, takeoff_alt_m=100.0, environment=Environment())
    vehicle = SimpleNamespace(id="p", spawn_ned_m=(5.0, -3.0, 0.0), spawn_yaw_rad=0.4, plane_model=model)
    plane = SimPlaneVehicle(vehicle, mission, 0)
    p0, v0 = plane.truth()
    assert p0 == pytest.approx([5.0, -3.0, -100.0])
    assert v0[:2] == pytest.approx([cruise_mps * math.cos(0.4), cruise_mps * math.sin(0.4)], abs=1e-6)
    assert plane.plane.model.kind == model
    for _ in range(4000):
        plane.tick(1.0 / 400.0)
    p1, v1 = plane.truth()
    assert p1[2] == pytest.approx(-100.0, abs=0.05)  # the 6-DOF trimmed: measured 0.0 m
    assert math.atan2(v1[1], v1[0]) == pytest.approx(0.4, abs=1e-3)
    assert math.hypot(v1[0], v1[1]) == pytest.approx(cruise_mps, abs=0.05)
    travelled = np.linalg.norm((p1 - p0)[:2])
    assert travelled == pytest.approx(10.0 * cruise_mps, rel=0.01)


# ---------------------------------------------------------------------------------------------
# The SITL's airborne boot (`python -m sitl --airborne ALT_M`): the batch simulator's start


def _airborne_autopilot(model: str, dialect: str, wind=(0.0, 0.0, 0.0), yaw_rad: float = 0.4):
    cfg = VehicleConfig(
        sysid=1,
        vehicle="plane",
        dialect=dialect,
        plane_model=model,
        airborne_alt_m=40.0,
        yaw_rad=yaw_rad,
        wind_ned_mps=wind,
    )
    return build_autopilot(cfg)


@pytest.mark.parametrize("model", ["low_order", "6dof"])
@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
def test_a_plane_booted_in_flight_flies_exactly_the_batch_simulators_start(model, dialect):
    """Armed, in POSCTL (ArduPlane: CRUISE), flying on: 10 s later bit for bit where the batch
    simulator's plane of the same model, seed and wind is (both built by new_plane, both flying
    cruise_setpoint through the same guidance)."""
    wind = (2.0, 1.0, 0.0)
    ap = _airborne_autopilot(model, dialect, wind)
    mission = SimpleNamespace(seed=0, takeoff_alt_m=40.0, environment=Environment(wind_ned_mps=wind))
    vehicle = SimpleNamespace(id="p", spawn_ned_m=(0.0, 0.0, 0.0), spawn_yaw_rad=0.4, plane_model=model)
    batch = SimPlaneVehicle(vehicle, mission, 0)
    assert ap.armed and not ap.landed and ap.landed_state is LandedState.IN_AIR
    assert ap.mode_name() == ("POSCTL" if dialect == "px4" else "CRUISE")
    for _ in range(4000):
        ap.tick()
        batch.tick(1.0 / 400.0)
    np.testing.assert_array_equal(ap.sim.state.position_ned_m, batch.plane.state.position_ned_m)
    np.testing.assert_array_equal(ap.sim.state.velocity_ned_mps, batch.plane.state.velocity_ned_mps)
    n, e, d = ap.sim.state.position_ned_m
    vn, ve, _ = ap.sim.state.velocity_ned_mps
    assert d == pytest.approx(-40.0, abs=0.05) and math.atan2(ve, vn) == pytest.approx(0.4, abs=1e-3)
    assert math.hypot(n, e) > 10.0 * ap.sim.params.cruise_airspeed_mps  # flew on, with the wind
    assert ap.armed and ap.mode_name() == ("POSCTL" if dialect == "px4" else "CRUISE")


def test_posctl_on_a_plane_holds_its_course_and_altitude_instead_of_loitering():
    """PX4's fixed-wing position mode without sticks (ArduPlane's CRUISE): a plane circling in
    HOLD, switched to POSCTL, flies straight on along the ground track it had, at its altitude."""
    ap = _airborne_autopilot("low_order", "px4")
    assert ap.request_mode(FlightMode.HOLD) == 0
    for _ in range(400 * 6):  # circling: the course turns
        ap.tick()
    vn, ve, _ = ap.sim.state.velocity_ned_mps
    course0, alt0 = math.atan2(ve, vn), -ap.sim.state.position_ned_m[2]
    assert abs(course0 - 0.4) > 0.3
    assert ap.request_mode(FlightMode.POSCTL) == 0
    courses = []
    for k in range(400 * 20):
        ap.tick()
        if k % 400 == 399:
            vn, ve, _ = ap.sim.state.velocity_ned_mps
            courses.append(math.atan2(ve, vn))
    assert np.abs(np.array(courses[2:]) - course0).max() < 0.05  # a loiter turns 360 deg in ~20 s
    assert -ap.sim.state.position_ned_m[2] == pytest.approx(alt0, abs=1.0)


def test_airborne_boot_is_for_planes_and_follows_plane_start():
    parser = build_parser()
    for argv, problem in (
        (["--sysid", "1", "--airborne", "40"], "--airborne is for planes"),
        (["--sysid", "1", "--vehicle", "plane", "--airborne", "-5"], "altitude above home > 0"),
    ):
        with pytest.raises(ValueError, match=problem):
            config_from_args(parser.parse_args(argv))
    airborne = parse_mission(yaml.safe_dump(heading_step()))
    argv = sitl_argv(airborne, 0, 14540, None)
    assert argv[argv.index("--airborne") + 1] == "40"
    runway = parse_mission(yaml.safe_dump(heading_step(plane_start="runway")))
    assert "--airborne" not in sitl_argv(runway, 0, 14540, None)


# ---------------------------------------------------------------------------------------------
# 6-DOF planes in formation in the batch simulator


def six_dof_pair(dialect: str = "px4", **changes) -> dict:
    """zhao_ch3_heading_step.yaml flown by two 6-DOF Aerosondes (Zhu 2017's airframe), at 100 m.

    Scaled as the mission file scales the thesis, now from 15 m/s to the Aerosonde's 39 m/s
    cruise (x 2.6): separations 39 m, bounds 19.5 m, speed moves 3.9 m/s per step; the MPC's
    first-order time constants are the NDI plane's, measured as the mission file measures the
    trainer's (in-process, speed 39 -> 40 / 38 m/s: tau_v = 2.0 s; course 5 - 20 deg: 63 % at
    0.80 - 1.18 s, a lag then a 0.46 s rise: tau_psi = 0.8 s); heading moves at most 0.05 rad per
    0.2 s (0.25 rad/s: g tan 45 deg / 39 m/s, its bank limit); speeds kept within [30, 45] m/s,
    inside its 22 - 47 m/s envelope. Criteria: the thesis's 0.1 m x 19.5 (2 m -> 39 m) = 1.95 m,
    at least half the nominal 55 m apart. All project choices but the thesis's geometry."""
    data = heading_step(takeoff_alt_m=100.0, **changes)
    data["vehicles"] = [
        {"id": vid, "type": "plane", "plane_model": "6dof", "dialect": dialect, "spawn_ned_m": spawn}
        for vid, spawn in (("lead", [0.0, 0.0, 0.0]), ("wing", [-39.0, -39.0, 0.0]))
    ]
    data["formations"] = {"pair": {"slots_m": {"lead": [0.0, 0.0, 0.0], "wing": [-39.0, -39.0, 0.0]}}}
    data["leader"]["speed_mps"] = 39.0
    data["planner"].update(
        tau_v_s=2.0,
        tau_psi_s=0.8,
        max_delta_speed_mps=3.9,
        max_delta_heading_rad=0.05,
        min_separation_x_m=19.5,
        min_separation_y_m=19.5,
        max_speed_mps=45.0,
        min_speed_mps=30.0,
    )
    data["criteria"].update(min_separation_m=27.5, slot_error_max_m=1.95, slot_error_rms_max_m=1.3)
    return data


def test_six_dof_planes_start_airborne_and_hold_the_pair_through_the_60_degree_turn_in_the_batch():
    from gcs.sim.batch import simulate

    mission = parse_mission(yaml.safe_dump(six_dof_pair(), sort_keys=False))
    trace, metrics = simulate(mission)
    crit = metrics["criteria"]
    assert all(c["held"] for c in crit.values()), crit
    assert crit["slot_error_max_m"]["value"] < 0.5  # measured 0.26 m (0.16 m RMS) after 35 s
    assert crit["min_separation_m"]["value"] > 50.0  # measured 55.0 m: the turn opens the pair
    assert metrics["planner_fallbacks"]["total"] == 0
    # t = 0: 10 s after their airborne boot, 390 m on at 39 m/s, 100 m up: the 6-DOF's cruise.
    np.testing.assert_allclose(
        trace.truth_ned_m[0], [[390.0, 0.0, -100.0], [351.0, -39.0, -100.0]], atol=1e-6
    )
    np.testing.assert_allclose(trace.truth_velocity_ned_mps[0][:, 0], 39.0, atol=1e-6)
    lead_vn, lead_ve, _ = trace.truth_velocity_ned_mps[-1][0]
    assert math.degrees(math.atan2(lead_ve, lead_vn)) == pytest.approx(60.0, abs=1.0)  # the turn flown
    assert max(metrics["max_speed_mps"].values()) < 47.0  # within the Aerosonde's envelope
