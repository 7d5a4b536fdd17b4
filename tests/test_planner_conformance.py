"""Every planner in the registry keeps the planner interface's promises (gcs/planners/base.py).

Each registered planner is built from its config's defaults for a small mission of its kind
(the vehicles it flies, the leader it needs), through the same path the runner takes
(planner_context + make_planner + prepare), and stepped: from a good start, from an infeasible
one (every vehicle on one spot, a vehicle inside an obstacle), and with a vehicle gone silent.
A new planner added to PLANNERS gets these checks without writing a test.
"""

from __future__ import annotations

import math
import typing

import numpy as np
import pytest
from pydantic import ValidationError

from gcs.mission.schema import Mission
from gcs.mission.timeline import MissionTimeline
from gcs.mission.vehicle_config import planner_context
from gcs.planners import PLANNERS, make_planner, planner_class, planner_config
from gcs.planners.base import (
    FALLBACK_KINDS,
    Planner,
    PlannerConfig,
    PlannerStepInfo,
    SetpointCommand,
    VehicleObservation,
)

KINDS = sorted(PLANNERS)
IDS = ["uav1", "uav2", "uav3"]


def small_mission(kind: str, obstacle: bool = False) -> Mission:
    """Three vehicles of the kind the planner flies, led the way it needs, its config's defaults."""
    config = planner_config(kind)
    kind_flown = config.vehicle_types[0]
    plane = kind_flown == "plane"
    spacing_m = 15.0 if plane else 3.0
    alt_m = 40.0 if plane else 5.0
    slots = {vid: [-spacing_m * k, -spacing_m * k, 0.0] for k, vid in enumerate(IDS)}
    vehicles = [{"id": vid, "type": kind_flown, "spawn_ned_m": slots[vid]} for vid in IDS]
    if config.leader_type == "vehicle":
        leader = {"type": "vehicle", "vehicle": IDS[0]}
        if kind == "pair_mpc":
            leader |= {"heading": [{"t_s": 0, "yaw_rad": 0.0}], "speed_mps": 15.0}
        elif kind == "consensus":  # a path to follow (gcs/mission/route.py)
            route = [[0.0, 0.0, -alt_m], [2000.0, 0.0, -alt_m]]
            leader |= {"trajectory": {"type": "route", "speed_mps": 15.0, "waypoints_ned_m": route}}
        else:
            leader |= {"waypoints": [{"t_s": 0, "ned_m": [20.0, 0.0, -alt_m]}]}
    else:
        leader = {
            "type": "virtual",
            "waypoints": [{"t_s": 0, "ned_m": [10.0, 0.0, -alt_m]}],
            "yaw": [{"t_s": 0, "yaw_rad": 0.0}],
        }
    data = {
        "name": f"conformance_{kind}",
        "origin": {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 400.0},
        "duration_s": 10.0,
        "takeoff_alt_m": alt_m,
        "vehicles": vehicles,
        "formations": {"line": {"slots_m": slots}},
        "leader": leader,
        "planner": {"type": kind},
        "events": [{"type": "formation", "t_s": 0, "formation": "line"}],
    }
    if obstacle:  # a box half-way to the leader's target, clear of every spawn and takeoff
        data["obstacles"] = [
            {"id": "box", "type": "prism", "vertices_ne_m": [[4, -1], [6, -1], [6, 1], [4, 1]],
             "alt_range_m": [0.0, 50.0]}
        ]  # fmt: skip
    return Mission.model_validate(data)


def observations_at(positions: dict[str, np.ndarray]) -> dict[str, VehicleObservation]:
    return {vid: VehicleObservation(np.asarray(p, float), np.zeros(3), 0.0) for vid, p in positions.items()}


def hover_positions(mission: Mission) -> dict[str, np.ndarray]:
    """Every vehicle where the takeoff leaves it: above its spawn point."""
    out = {}
    for v in mission.vehicles:
        p = np.array(v.spawn_ned_m, float)
        p[2] = -mission.takeoff_alt_m
        out[v.id] = p
    return out


def built(kind: str, obstacle: bool = False):
    mission = small_mission(kind, obstacle)
    timeline = MissionTimeline(mission)
    planner = make_planner(planner_context(mission, timeline), mission.planner)
    planner.prepare()
    return mission, timeline, planner


def check_commands(planner, commands, expected_ids) -> None:
    assert isinstance(commands, dict)
    assert set(commands) == set(expected_ids), (
        f"setpoints for {sorted(commands)}, flies {sorted(expected_ids)}"
    )
    for vid, cmd in commands.items():
        assert isinstance(cmd, SetpointCommand), f"{vid}: {type(cmd).__name__} is not a SetpointCommand"
        vectors = [cmd.position_ned_m, cmd.velocity_ned_mps, cmd.acceleration_ned_mps2]
        scalars = [cmd.yaw_rad, cmd.yaw_rate_radps, cmd.pitch_rad, cmd.airspeed_mps]
        assert any(v is not None for v in vectors) or cmd.is_attitude_order, (
            f"{vid}: commands no position, velocity, acceleration or attitude orders"
        )
        for v in vectors:
            if v is not None:
                assert np.shape(v) == (3,) and np.all(np.isfinite(v)), f"{vid}: {v!r}"
        for s in scalars:
            assert s is None or math.isfinite(s), f"{vid}: {s!r}"
    info = planner.last_info
    assert isinstance(info, PlannerStepInfo)
    declared = type(planner).FALLBACKS
    assert set(info.fallbacks.values()) <= set(declared), f"undeclared fallbacks {info.fallbacks}"
    assert set(info.fallbacks) <= set(expected_ids)


def same_setpoint(a: SetpointCommand, b: SetpointCommand) -> bool:
    fields = (
        "position_ned_m", "velocity_ned_mps", "acceleration_ned_mps2", "yaw_rad", "yaw_rate_radps",
        "pitch_rad", "airspeed_mps",
    )  # fmt: skip
    for name in fields:
        x, y = getattr(a, name), getattr(b, name)
        if (x is None) != (y is None) or (x is not None and not np.array_equal(x, y)):
            return False
    return True


@pytest.mark.parametrize("kind", KINDS)
def test_the_registry_entry_is_a_planner_with_its_own_config(kind):
    cls = planner_class(kind)
    config_cls = planner_config(kind)
    assert issubclass(cls, Planner), f"{cls.__name__} does not implement gcs.planners.base.Planner"
    assert cls.Config is config_cls
    assert issubclass(config_cls, PlannerConfig)
    assert typing.get_args(config_cls.model_fields["type"].annotation) == (kind,)
    assert set(cls.FALLBACKS) <= set(FALLBACK_KINDS)
    assert not hasattr(cls, "from_config"), "construction is the one constructor Planner(context, config)"
    defaults = config_cls(type=kind)  # every parameter has the paper's default
    assert defaults.rate_hz > 0
    with pytest.raises(ValidationError, match="Extra inputs are not permitted"):
        config_cls(type=kind, no_such_parameter=1.0)


@pytest.mark.parametrize("kind", KINDS)
def test_a_step_from_hover_gives_every_vehicle_a_setpoint(kind):
    mission, timeline, planner = built(kind)
    assert planner.rate_hz == pytest.approx(mission.planner.rate_hz)
    positions = hover_positions(mission)
    for k in range(5):
        t_s = k / planner.rate_hz
        commands = planner.step(t_s, observations_at(positions), timeline.reference(t_s))
        check_commands(planner, commands, IDS)


@pytest.mark.parametrize("kind", KINDS)
def test_an_infeasible_start_raises_nothing(kind):
    """Every vehicle on one spot: no separation constraint can hold at t = 0."""
    mission, timeline, planner = built(kind)
    spot = hover_positions(mission)[IDS[0]]
    positions = {vid: spot.copy() for vid in IDS}
    for k in range(3):
        t_s = k / planner.rate_hz
        commands = planner.step(t_s, observations_at(positions), timeline.reference(t_s))
        check_commands(planner, commands, IDS)


@pytest.mark.parametrize("kind", [k for k in KINDS if "quad" in planner_config(k).vehicle_types])
def test_a_vehicle_inside_an_obstacle_raises_nothing(kind):
    mission, timeline, planner = built(kind, obstacle=True)
    positions = hover_positions(mission)
    positions[IDS[1]] = np.array([5.0, 0.0, -mission.takeoff_alt_m])  # inside the box
    for k in range(3):
        t_s = k / planner.rate_hz
        commands = planner.step(t_s, observations_at(positions), timeline.reference(t_s))
        check_commands(planner, commands, IDS)


@pytest.mark.parametrize("kind", KINDS)
def test_a_silent_vehicle_gets_no_setpoint_and_the_others_fly_on(kind):
    mission, timeline, planner = built(kind)
    positions = hover_positions(mission)
    before = planner.step(0.0, observations_at(positions), timeline.reference(0.0))
    silent = IDS[-1]  # a follower: a vehicle leader's loss is the runner's business
    del positions[silent]
    t_s = 1.0 / planner.rate_hz
    commands = planner.step(t_s, observations_at(positions), timeline.reference(t_s))
    heard = [vid for vid in IDS if vid != silent]
    if silent in commands:  # its last setpoint held, or its last plan flown on as a declared fallback
        held = same_setpoint(commands[silent], before[silent])
        assert held or silent in planner.last_info.fallbacks, f"{silent} is re-planned blind, unsaid"
        heard.append(silent)
    check_commands(planner, commands, heard)
