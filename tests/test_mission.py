"""Mission files: schema, loader problems with field paths, timeline of the Liao 2014 scenario."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from gcs.launcher import sitl_argv
from gcs.mission.cli import schema_main, validate_main
from gcs.mission.loader import MissionError, load_mission, mission_json_schema, parse_mission
from gcs.mission.schema import Mission
from gcs.mission.timeline import MissionTimeline
from sitl.__main__ import build_parser

MISSIONS = Path(__file__).resolve().parents[1] / "mission_files"
RECONFIGURATION = MISSIONS / "liao2014_reconfiguration.yaml"
FLIGHT_TEST = MISSIONS / "liao2014_flight_test.yaml"

# Table II of Liao 2014 (docs/methods/liao2014_potential_field.md §4.1): (window start, window end, p_v NED).
TABLE_II = [
    (0.0, 20.0, (0.0, 0.0, -5.0)),
    (20.0, 90.0, (-56.3810, 20.5227, -5.0)),
    (90.0, 145.0, (-56.3810, 50.5227, -5.0)),
    (145.0, 200.0, (-26.3810, 50.5227, -5.0)),
    (200.0, 305.0, (-26.3810, 0.5227, -5.0)),
    (305.0, 400.0, (-26.3810, -49.4773, -5.0)),
]


def psi_v_paper(t: float) -> float:
    """The paper's psi_v(t) equation, written out independently of the mission file."""
    if t < 75:
        return 2.7925
    if t < 90:
        return 2.7925 - 0.0814 * (t - 75)
    if t < 130:
        return 1.5708
    if t < 145:
        return 1.5708 - 0.1047 * (t - 130)
    if t < 185:
        return 0.0
    if t < 200:
        return -0.1047 * (t - 185)
    return -1.5708


@pytest.fixture(scope="module")
def timeline() -> MissionTimeline:
    return MissionTimeline(load_mission(RECONFIGURATION))


def good_data() -> dict:
    return yaml.safe_load(RECONFIGURATION.read_text())


def write(tmp_path: Path, data_or_text, name: str = "mission.yaml") -> Path:
    path = tmp_path / name
    text = data_or_text if isinstance(data_or_text, str) else yaml.safe_dump(data_or_text, sort_keys=False)
    path.write_text(text)
    return path


def problems_of(path: Path) -> list[str]:
    with pytest.raises(MissionError) as info:
        load_mission(path)
    assert info.value.problems, "a MissionError must carry at least one problem"
    return info.value.problems


def has_problem(problems: list[str], field_path: str, *words: str) -> bool:
    return any(p.startswith(field_path + ": ") and all(w in p for w in words) for p in problems)


# ---------------------------------------------------------------------------------------------
# The shipped mission files


@pytest.mark.parametrize("path", [RECONFIGURATION, FLIGHT_TEST], ids=lambda p: p.stem)
def test_mission_files_load(path):
    mission = load_mission(path)
    assert mission.vehicle_ids == ["uav1", "uav2", "uav3"]
    assert (mission.origin.lat_deg, mission.origin.lon_deg, mission.origin.alt_m) == (1.2966, 103.7764, 15.0)
    assert mission.duration_s == 400 and mission.takeoff_alt_m == 5 and mission.seed == 1
    limits = mission.vehicles[0].limits
    assert (limits.max_speed_mps, limits.max_tilt_rad, limits.max_tilt_rate_radps) == (5, 0.3, 0.9)
    assert limits.max_yaw_rate_radps == 1.8
    planner = mission.planner
    assert (planner.k_f, planner.k_v, planner.k_psi, planner.eps_a) == (-0.1, -0.35, -0.5, 0.1)
    assert (planner.rho_a_m, planner.r_a_m, planner.rate_hz) == (4.5, 5.0, 10.0)
    assert planner.edge_list(mission.vehicle_ids) == [("uav1", "uav2"), ("uav1", "uav3"), ("uav2", "uav3")]
    assert planner.leader_weights(mission.vehicle_ids) == {"uav1": 1.0, "uav2": 1.0, "uav3": 1.0}
    assert mission.leader.slot_of == "uav2"
    assert [(e.t_s, e.formation) for e in mission.events] == [
        (0, "triangle"),
        (90, "extended_triangle"),
        (145, "alongside"),
        (200, "tandem"),
    ]


def test_flight_test_environment_and_criteria():
    flight = load_mission(FLIGHT_TEST)
    wind = np.array(flight.environment.wind_ned_mps)
    assert np.linalg.norm(wind) == pytest.approx(4.0, abs=1e-3)
    assert wind[0] < 0 < wind[1]  # toward the south-east: blowing from the north-west
    noise = flight.environment.gps_noise
    assert (noise.horizontal_sigma_m, noise.vertical_sigma_m, noise.velocity_sigma_mps, noise.rate_hz) == (
        1.0,
        3.0,
        0.1,
        5.0,
    )
    assert flight.environment.turbulence == 4.0 and flight.environment.sensor_noise.preset == "typical"
    assert flight.criteria.steady_horizontal_distance_error_max_m == 2.5
    assert flight.criteria.steady_vertical_distance_error_max_m == 3.0
    nominal = load_mission(RECONFIGURATION)
    assert nominal.environment.gps_noise is None and nominal.environment.wind_ned_mps == (0, 0, 0)
    # Same scenario apart from environment, criteria and the texts.
    skip = {"name", "description", "environment", "criteria"}
    assert flight.model_dump(exclude=skip) == nominal.model_dump(exclude=skip)


# ---------------------------------------------------------------------------------------------
# Timeline: virtual leader of Table II and the psi_v equation


@pytest.mark.parametrize("start_s,end_s,p_v", TABLE_II)
def test_leader_position_is_table_ii(timeline, start_s, end_s, p_v):
    for t in (start_s, start_s + 0.001, (start_s + end_s) / 2, end_s - 0.001):
        assert timeline.leader_position_ned_m(t) == pytest.approx(p_v, abs=1e-9), t


@pytest.mark.parametrize(
    "t",
    [0, 10, 19.999, 20, 50, 74.9, 75, 82.5, 89.999, 90, 110, 129.999, 130, 137.5, 144.999, 145, 160]
    + [184.999, 185, 192.5, 199.999, 200, 250, 304.999, 305, 399.999, 400],
)
def test_leader_yaw_is_the_paper_equation(timeline, t):
    assert timeline.leader_yaw_rad(t) == pytest.approx(psi_v_paper(t), abs=1e-9)


def test_breakpoints_take_the_new_value(timeline):
    assert timeline.leader_position_ned_m(19.999)[0] == 0.0
    assert timeline.leader_position_ned_m(20.0)[0] == pytest.approx(-56.381)
    assert timeline.leader_yaw_rad(82.5) == pytest.approx(2.7925 - 0.0814 * 7.5)
    assert timeline.formation_name(89.999) == "triangle"
    assert timeline.formation_name(90.0) == "extended_triangle"
    assert timeline.formation_name(145.0) == "alongside"
    assert timeline.formation_name(200.0) == "tandem"
    assert timeline.formation_name(400.0) == "tandem"


def test_change_times(timeline):
    assert timeline.change_times() == [0, 20, 75, 90, 130, 145, 185, 200, 305]


def test_steady_windows_by_hand(timeline):
    # Constant stretches: [0,20) [20,75) ramp [90,130) ramp [145,185) ramp [200,305) [305,400).
    assert timeline.steady_windows(20.0) == [
        (40.0, 75.0, "triangle"),
        (110.0, 130.0, "extended_triangle"),
        (165.0, 185.0, "alongside"),
        (220.0, 305.0, "tandem"),
        (325.0, 400.0, "tandem"),
    ]
    assert timeline.steady_windows(40.0) == [
        (60.0, 75.0, "triangle"),
        (240.0, 305.0, "tandem"),
        (345.0, 400.0, "tandem"),
    ]
    assert timeline.steady_windows(0.0)[0] == (0.0, 20.0, "triangle")


def test_steady_windows_merge_identical_neighbours():
    data = good_data()
    # The same formation again and a yaw "segment" that keeps the heading: nothing changes at 50 s.
    data["events"].insert(1, {"type": "formation", "t_s": 50, "formation": "triangle"})
    data["leader"]["yaw"].insert(1, {"t_s": 50, "yaw_rad": 2.7925})
    windows = MissionTimeline(Mission.model_validate(data)).steady_windows(20.0)
    assert windows[0] == (40.0, 75.0, "triangle")


def test_slots_rotate_with_leader_yaw(timeline):
    # At t = 100 s psi_v = 1.5708 (east): forward is east, right is south.
    ref = timeline.reference(100.0)
    assert ref.formation_name == "extended_triangle"
    assert ref.leader_yaw_rad == pytest.approx(1.5708)
    # uav1 at [-17.321, -10, 0] (behind, left) -> 10 m north (left of east), 17.321 m west.
    assert ref.slots_ned_m["uav1"] == pytest.approx([10.0, -17.321, 0.0], abs=1e-3)
    assert ref.slots_ned_m["uav3"] == pytest.approx([-10.0, -17.321, 0.0], abs=1e-3)
    assert ref.leader_slot_ned_m == pytest.approx([0, 0, 0])
    assert ref.leader_position_ned_m == pytest.approx([-56.381, 50.5227, -5.0])
    # At t = 0 (160 deg): rotate the triangle slot by hand.
    c, s = math.cos(2.7925), math.sin(2.7925)
    x, y = -8.660, -5.0
    ref0 = timeline.reference(0.0)
    assert ref0.slots_ned_m["uav1"] == pytest.approx([c * x - s * y, s * x + c * y, 0.0])


def test_targets_are_leader_plus_slot_offsets(timeline):
    # Tandem at t = 300 s, heading west (-1.5708): uav3 (10 m forward) is 10 m west of p_v.
    targets = timeline.targets_ned_m(300.0)
    p_v = np.array([-26.3810, 0.5227, -5.0])
    assert targets["uav2"] == pytest.approx(p_v)
    assert targets["uav3"] == pytest.approx(p_v + [0.0, -10.0, 0.0], abs=1e-3)
    assert targets["uav1"] == pytest.approx(p_v + [0.0, 10.0, 0.0], abs=1e-3)


# ---------------------------------------------------------------------------------------------
# Broken files: every problem, each with its field path


def test_wrong_types(tmp_path):
    data = good_data()
    data["duration_s"] = "long"
    data["vehicles"][1]["spawn_ned_m"] = [1.0, 2.0]
    data["vehicles"][2]["spawn_yaw_rad"] = "north"
    problems = problems_of(write(tmp_path, data))
    assert has_problem(problems, "duration_s", "number")
    assert has_problem(problems, "vehicles.1.spawn_ned_m", "3 numbers")
    assert has_problem(problems, "vehicles.2.spawn_yaw_rad")


def test_unknown_vehicle_in_formation(tmp_path):
    data = good_data()
    data["formations"]["triangle"]["slots_m"]["uav4"] = [-20.0, 0.0, 0.0]
    problems = problems_of(write(tmp_path, data))
    assert has_problem(problems, "formations.triangle.slots_m.uav4", "unknown vehicle")


def test_missing_slot(tmp_path):
    data = good_data()
    del data["formations"]["alongside"]["slots_m"]["uav3"]
    problems = problems_of(write(tmp_path, data))
    assert problems == [
        p for p in problems if p.startswith("formations.alongside.slots_m.uav3: missing slot")
    ]


def test_event_naming_unknown_formation(tmp_path):
    data = good_data()
    data["events"][2]["formation"] = "diamond"
    problems = problems_of(write(tmp_path, data))
    assert has_problem(problems, "events.2.formation", "unknown formation 'diamond'")


def test_non_increasing_times(tmp_path):
    data = good_data()
    data["leader"]["waypoints"][3]["t_s"] = 90
    data["leader"]["yaw"][0]["t_s"] = 1
    data["events"][3]["t_s"] = 100
    problems = problems_of(write(tmp_path, data))
    assert has_problem(problems, "leader.waypoints.3.t_s", "strictly increase")
    assert has_problem(problems, "leader.yaw.0.t_s", "t_s = 0")
    assert has_problem(problems, "events.3.t_s", "time order")


def test_unknown_top_level_key(tmp_path):
    data = good_data()
    data["durration_s"] = 10
    problems = problems_of(write(tmp_path, data))
    assert problems == [p for p in problems if p.startswith("durration_s: unknown field")]
    assert "duration_s" in problems[0]  # a spelling suggestion


def test_a_planner_refuses_vehicles_it_cannot_fly(tmp_path):
    data = good_data()
    data["vehicles"][0]["type"] = "plane"
    data["vehicles"][1]["dialect"] = "ardupilot"  # implemented: no problem
    data["vehicles"][2]["controller"] = "ndi"
    data["vehicles"][1]["controller"] = "nn_adaptive"  # implemented: no problem
    problems = problems_of(write(tmp_path, data))
    # The potential field drives multicopter velocity/acceleration loops; planes fly pair_mpc.
    assert has_problem(problems, "vehicles.0.type", "planner potential_field flies quads, not planes")
    assert not [p for p in problems if "vehicles.1" in p]
    assert has_problem(
        problems,
        "vehicles.2.controller",
        "unknown onboard controller ndi; available: pid, rfl, nn_adaptive, smc",
    )


def test_yaml_syntax_error_gives_line_and_column(tmp_path):
    path = write(tmp_path, "name: x\nvehicles:\n  - id: uav1\n   type: quad\n")
    (problem,) = problems_of(path)
    assert "YAML syntax error at line 4, column 4" in problem


@pytest.mark.parametrize(
    "text,expected",
    [
        ("", "empty"),
        ("# only a comment\n", "empty"),
        ("- a\n- b\n", "mapping"),
        ("name: a\nname: b\n", "duplicate"),
    ],
)
def test_file_level_problems(tmp_path, text, expected):
    (problem,) = problems_of(write(tmp_path, text))
    assert expected in problem


def test_missing_file(tmp_path):
    (problem,) = problems_of(tmp_path / "nope.yaml")
    assert "no such file" in problem


def test_cross_field_checks(tmp_path):
    data = good_data()
    data["vehicles"][2]["spawn_ned_m"] = [14.3, 6.0, 0.0]  # 0.3 m from uav1
    data["vehicles"][1]["id"] = "uav1"
    data["formations"]["tandem"]["slots_m"]["uav3"] = [-10.5, 0.0, 0.0]  # 0.5 m from uav1
    data["leader"]["slot_of"] = "uav7"
    data["planner"]["r_a_m"] = 4.0
    data["planner"]["graph"] = {"edges": [["uav1", "uav2"], ["uav2", "uav9"]]}
    data["planner"]["leader_access"] = {"uav1": 0.0, "uav3": 0.0, "ghost": 1.0}
    data["events"][0]["t_s"] = 5
    data["events"].append({"type": "formation", "t_s": 401, "formation": "triangle"})
    problems = problems_of(write(tmp_path, data))
    for path, words in [
        ("vehicles.2.spawn_ned_m", ["0.30 m", "uav1 (vehicles.0)"]),
        ("vehicles.1.id", ["duplicate"]),
        ("formations.tandem.slots_m.uav3", ["0.50 m", "uav1"]),
        ("leader.slot_of", ["unknown vehicle 'uav7'"]),
        ("planner.r_a_m", ["rho_a_m"]),
        ("planner.graph.edges.1.1", ["unknown vehicle 'uav9'"]),
        ("planner.leader_access.ghost", ["unknown vehicle"]),
        ("events", ["t_s = 0"]),
        ("events.4.t_s", ["after the end"]),
    ]:
        assert has_problem(problems, path, *words), (path, problems)


def test_disconnected_graph_and_nobody_hears_leader(tmp_path):
    data = good_data()
    data["planner"]["graph"] = {"edges": [["uav1", "uav2"]]}
    data["planner"]["leader_access"] = {"uav2": 0.0}
    problems = problems_of(write(tmp_path, data))
    assert has_problem(problems, "planner.graph.edges", "not connected", "uav3")
    assert has_problem(problems, "planner.leader_access", "sum of c_i")


def test_every_problem_at_once(tmp_path):
    # Field errors and cross-field errors in one file: all reported, each at its path and line.
    data = good_data()
    data["duration_s"] = -3
    data["colour"] = "red"
    data["vehicles"][0]["type"] = "plane"
    data["vehicles"][1]["spawn_ned_m"] = [1, 2, 3, 4]
    data["formations"]["triangle"]["slots_m"]["uav4"] = [5.0, 5.0, 0.0]
    del data["formations"]["tandem"]["slots_m"]["uav1"]
    data["leader"]["waypoints"][2]["t_s"] = 10
    data["planner"]["k_psi"] = 0.5
    data["planner"]["kv"] = -1
    data["events"][1]["formation"] = "extended"
    problems = problems_of(write(tmp_path, data))
    expected = [
        "duration_s",
        "colour",
        "vehicles.0.type",
        "vehicles.1.spawn_ned_m",
        "formations.triangle.slots_m.uav4",
        "formations.tandem.slots_m.uav1",
        "leader.waypoints.2.t_s",
        "planner.k_psi",
        "planner.kv",
        "events.1.formation",
    ]
    for path in expected:
        assert has_problem(problems, path), (path, problems)
    assert len(problems) == len(expected), problems
    assert all("(line " in p for p in problems)


def test_nested_unknown_keys_have_paths(tmp_path):
    data = good_data()
    data["planner"]["graph"] = {"edges": [["uav1", "uav2"], ["uav2", "uav3"]], "weights": [1, 1]}
    data["events"][1]["at"] = 3
    data["leader"]["yaw"][1]["rate"] = 0.1
    problems = problems_of(write(tmp_path, data))
    assert has_problem(problems, "planner.graph.weights", "unknown field")
    assert has_problem(problems, "events.1.at", "unknown field")
    assert has_problem(problems, "leader.yaw.1.rate", "rate_radps")


def test_missing_required_fields(tmp_path):
    problems = problems_of(write(tmp_path, "name: only a name\n"))
    for field in ("origin", "duration_s", "vehicles", "formations", "leader", "planner", "events"):
        assert has_problem(problems, field, "missing"), field


def test_programmatic_validation_enforces_cross_field_checks():
    data = good_data()
    data["leader"]["slot_of"] = "uav9"
    with pytest.raises(ValueError, match="leader.slot_of"):
        Mission.model_validate(data)
    with pytest.raises(MissionError):
        parse_mission(yaml.safe_dump(data))


# ---------------------------------------------------------------------------------------------
# Command-line entry points and schema


def test_validate_main_prints_paths(tmp_path, capsys):
    data = good_data()
    data["formations"]["triangle"]["slots_m"]["uav4"] = [5.0, 5.0, 0.0]
    data["vehicles"][0]["type"] = "plane"
    path = write(tmp_path, data, "broken.yaml")
    assert validate_main(str(path)) == 1
    err_lines = capsys.readouterr().err.splitlines()
    assert len(err_lines) == 2
    assert all(line.startswith(f"{path}: ") for line in err_lines)
    assert any("formations.triangle.slots_m.uav4" in line for line in err_lines)
    assert any("vehicles.0.type" in line for line in err_lines)


@pytest.mark.parametrize("path", [RECONFIGURATION, FLIGHT_TEST], ids=lambda p: p.stem)
def test_validate_main_ok(path, capsys):
    assert validate_main(str(path)) == 0
    out = capsys.readouterr()
    assert out.out.strip() == "ok" and out.err == ""


def test_json_schema(capsys):
    schema = mission_json_schema()
    assert isinstance(schema, dict) and "vehicles" in schema["properties"]
    assert schema["additionalProperties"] is False
    assert schema_main() == 0
    assert '"vehicles"' in capsys.readouterr().out


def test_airframe_names_and_own_files_relative_to_the_mission(tmp_path):
    data = good_data()
    data["vehicles"][0]["airframe"] = "chen2023_leader"
    data["vehicles"][1]["airframe"] = "frames/mine.yaml"  # relative to the mission file
    data["vehicles"][2]["airframe"] = "zeppelin"
    (tmp_path / "frames").mkdir()
    leader = Path(__file__).resolve().parents[1] / "vehicles" / "airframes" / "chen2023_follower.yaml"
    (tmp_path / "frames" / "mine.yaml").write_text(leader.read_text().replace("chen2023_follower", "mine"))
    problems = problems_of(write(tmp_path, data))
    assert has_problem(problems, "vehicles.2.airframe", "unknown airframe; available: chen2023_follower")
    assert not [p for p in problems if "vehicles.0" in p or "vehicles.1" in p], problems

    data["vehicles"][2]["airframe"] = "hummingbird"
    mission = load_mission(write(tmp_path, data))
    assert mission.vehicles[1].airframe == str(tmp_path / "frames" / "mine.yaml")
    argv = sitl_argv(mission, 1, 14540, 10.0)
    assert argv[argv.index("--airframe") + 1] == str(tmp_path / "frames" / "mine.yaml")


def test_turbulence_gusts_and_sensor_noise_reach_every_vehicle(tmp_path):
    data = good_data()
    data["environment"] = {
        "wind_ned_mps": [1.0, 0.0, 0.0],
        "turbulence": "light",
        "gusts": [{"start_s": 30, "duration_s": 2, "peak_ned_mps": [0, 1, 0], "period_s": 10}],
        "sensor_noise": {"preset": "typical", "baro_sigma_m": 0.5},
    }
    mission = load_mission(write(tmp_path, data))
    argv = sitl_argv(mission, 0, 14540, 10.0)
    assert argv[argv.index("--turbulence") + 1] == "light"
    assert "--gust=30,2,0,1,0,10" in argv
    assert argv[argv.index("--sensor-noise") + 1] == "typical"
    assert "--baro-noise=0.5,1" in argv  # the typical drift kept, the noise overridden
    args = build_parser().parse_args(argv[3:])  # what the vehicle process reads
    assert args.turbulence == "light" and args.gust[0].period_s == 10.0

    data["environment"]["gusts"][0]["period_s"] = 1.0  # shorter than the gust
    data["environment"]["turbulence"] = -3
    problems = problems_of(write(tmp_path, data))
    assert has_problem(problems, "environment.gusts.0", "period_s (1.0) must be at least duration_s (2.0)")
    assert has_problem(problems, "environment.turbulence")
