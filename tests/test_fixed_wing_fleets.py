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
