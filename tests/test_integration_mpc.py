"""End to end over UDP loopback: Zhao 2012's MPC missions flown by SITL processes and the GCS.

`python -m gcs run MISSION --headless --report FILE` as a user runs it, in lockstep, on the
shipped mission files (shortened where the whole file would take minutes). The batch
simulator flies the same files in tests/test_zhao_missions.py; here the point is that the
planners hold up over real MAVLink: estimates instead of truth, latency, the vehicles' own
offboard rules, planes booted in flight.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import free_udp_ports, vehicle_processes_streaming_to

pytestmark = pytest.mark.integration
MISSIONS = Path(__file__).resolve().parents[1] / "mission_files"


def fly(mission: Path, tmp_path: Path, **changes) -> dict:
    """Fly a mission file (with top-level `changes`, e.g. a shorter duration_s) and return its report."""
    data = yaml.safe_load(mission.read_text())
    data.update(changes)
    return fly_data(data, tmp_path, mission.name)


def fly_data(data: dict, tmp_path: Path, name: str = "mission.yaml", landed: bool = True) -> dict:
    """Fly a mission given as data and return its report (`landed`: every vehicle must end landed
    and disarmed; ArduPlanes end in RTL instead)."""
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    n = len(data["vehicles"])
    base = free_udp_ports(n)
    report_path = tmp_path / "report.json"
    cmd = [
        sys.executable, "-m", "gcs", "run", str(path), "--headless", "--base-port", str(base),
        "--report", str(report_path), "--log-dir", str(tmp_path / "logs"),
    ]  # fmt: skip
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert report_path.exists(), run.stdout + run.stderr
    report = json.loads(report_path.read_text())
    assert vehicle_processes_streaming_to(base, n) == [], "the GCS left vehicle processes behind"
    assert report["error"] is None, run.stdout + run.stderr
    if landed:
        assert all(not v["armed"] for v in report["vehicles"]), "every vehicle landed and disarmed"
    report["_exit"] = run.returncode
    report["_output"] = run.stdout + run.stderr
    return report


def test_pair_mpc_wingman_holds_its_plane_leader_through_the_60_degree_turn(tmp_path):
    report = fly(MISSIONS / "zhao_ch3_heading_step.yaml", tmp_path)
    m = report["metrics"]
    assert m["truth_source"] == "SIM_STATE"
    # The output bounds x >= 7.5 m, y >= 7.5 m keep the planes at least 10.6 m apart.
    assert m["min_separation_m"] > 10.6
    assert m["slot_error_max_m"] < 0.75 and m["slot_error_rms_m"] < 0.5  # measured 0.011 / 0.006 m
    # Batch: no fallback. Over MAVLink a noisy estimate now and then leaves a QP unsolved (0-2
    # per run measured): the wingman flies its previous plan's next move then.
    assert m["planner_fallbacks"]["total"] <= 5
    assert report["timing"]["planner_solve_ms"]["median"] < 1.0
    assert report["ok"] and report["_exit"] == 0, report["_output"]


def test_hold_mpc_follower_keeps_its_slot_by_the_wand_and_never_touches_the_obstacle(tmp_path):
    # The first two minutes of the ten-minute flight (three laps of the wand round the box), on
    # the rfl controller, in 1 m/s gusts; the whole file flew at 5x with 0.35 m RMS, 1.32 m max
    # (beside the box, where the slot runs through it), clearance 0.36 m from the box; the
    # 2-minute slice 0.32 m RMS, 1.41 m max, clearance 0.52 m.
    report = fly(MISSIONS / "zhao_ch5_wand_obstacle.yaml", tmp_path, duration_s=120)
    m = report["metrics"]
    assert m["obstacle_violations"] == 0
    assert m["obstacle_clearance_min_m"] > 0.27  # the airframe's radius: it never touches the box
    assert m["slot_error_rms_m"] < 0.45 and m["slot_error_max_m"] < 2.0
    assert m["max_speed_fleet_mps"] < 2.0 * 1.1  # |v_h| <= 2 m/s (Table 5.1), plus tracking overshoot
    assert report["ok"] and report["_exit"] == 0, report["_output"]


def test_mmpc_fleet_splits_into_two_groups_reaches_both_targets_and_rejoins(tmp_path):
    # Zhao's case 2 over MAVLink: five quads in a V to (15, 0), split into {uav1-3} -> (50, 0) and
    # {uav4, uav5} -> (50, -15) under their own leaders, then re-join into the V.
    report = fly(MISSIONS / "zhao_ch4_case2.yaml", tmp_path)
    m = report["metrics"]
    assert m["min_separation_m"] >= 0.6 and m["collisions"] == 0  # d_safe (inf-norm <= Euclidean)
    assert m["waypoint_miss_max_m"] < 0.3  # both group leaders reached their targets
    assert m["slot_error_max_m"] < 0.3  # every follower in its group's slot once settled
    assert m["obstacle_violations"] == 0
    assert report["timing"]["planner_solve_ms"]["median"] < 1.0  # per-vehicle solve (issue budget: 1 ms)
    assert report["ok"] and report["_exit"] == 0, report["_output"]


def test_mmpc_case4_popup_pole_over_mavlink_keeps_d_safe_under_motion_capture_noise(tmp_path):
    """Zhao's case 4 over MAVLink: the line of three to (25, 0), the pole popping up on the leader's
    path and seen within 5 m. One seed with 3 mm position noise (the thesis flew under Vicon); the
    20-seed sweep is benchmarks/bench_case4_mavlink.py. Cut to 12 s: the pole is passed by ~5 s."""
    data = yaml.safe_load((MISSIONS / "zhao_ch4_case4.yaml").read_text())
    data["duration_s"] = 12
    del data["criteria"]["slot_error_rms_max_m"]  # measured after the 20 s settling: not in 12 s
    data["seed"] = 7
    data["environment"]["gps_noise"] = {
        "horizontal_sigma_m": 0.003, "vertical_sigma_m": 0.003, "velocity_sigma_mps": 0.01, "rate_hz": 50.0,
    }  # fmt: skip
    report = fly_data(data, tmp_path, "zhao_ch4_case4.yaml")
    m = report["metrics"]
    assert m["min_separation_m"] >= data["planner"]["d_safe_m"]  # d_safe (inf-norm <= Euclidean)
    assert m["collisions"] == 0 and m["obstacle_violations"] == 0  # the pole never touched
    assert m["waypoint_miss_max_m"] < 0.3  # the leader reached (25, 0)
    assert m["planner_fallbacks"]["total"] <= 5
    assert report["ok"] and report["_exit"] == 0, report["_output"]


def test_three_planes_booted_in_flight_start_as_in_the_batch_simulator_and_hold_the_echelon(tmp_path):
    # zhao_ch3_heading_step.yaml with a second wingman 15 m further back and left (an echelon:
    # pair_mpc keeps every wingman on its slot behind-left of the leader), airborne (the default):
    # the three planes boot at 40 m, 15 m/s, heading north, and t = 0 is 10 s later in both.
    data = yaml.safe_load((MISSIONS / "zhao_ch3_heading_step.yaml").read_text())
    data["vehicles"].append({"id": "wing2", "type": "plane", "spawn_ned_m": [-30.0, -30.0, 0.0]})
    data["formations"]["pair"]["slots_m"]["wing2"] = [-30.0, -30.0, 0.0]
    report = fly_data(data, tmp_path)
    m = report["metrics"]
    assert m["min_separation_m"] > 10.6 and m["collisions"] == 0
    assert m["slot_error_max_m"] < 0.75 and m["slot_error_rms_m"] < 0.5  # claim 3 (x 7.5)
    assert report["ok"] and report["_exit"] == 0, report["_output"]
    start = report["plane_start"]
    assert start["mode"] == "airborne" and start["formation_after_boot_s"] == 10.0
    # The batch simulator's t = 0 (gcs/sim/batch.py): the same airborne boot, the same 10 s.
    from gcs.mission.loader import parse_mission
    from gcs.sim.batch import simulate

    trace, _ = simulate(parse_mission(yaml.safe_dump(data, sort_keys=False)), duration_s=0.2)
    for k, vid in enumerate(("lead", "wing", "wing2")):
        p, v = start["at_t0"][vid]["position_ned_m"], start["at_t0"][vid]["velocity_ned_mps"]
        np.testing.assert_allclose(p, trace.truth_ned_m[0][k], atol=0.05)  # measured < 4 mm
        np.testing.assert_allclose(v, trace.truth_velocity_ned_mps[0][k], atol=0.01)


def test_arduplanes_take_off_from_the_runway_fly_the_pair_and_are_handed_back_to_rtl(tmp_path):
    # plane_start: runway in the ArduPilot dialect: NAV_TAKEOFF flies ArduPlane's TAKEOFF mode,
    # which ends in LOITER; then GUIDED, the formation, and RTL at the end (ArduPlane lands only
    # from a mission). 30 s of the heading step: the turn at 10 s and the pair held through it.
    data = yaml.safe_load((MISSIONS / "zhao_ch3_heading_step.yaml").read_text())
    data.update(plane_start="runway", duration_s=30.0)
    data["criteria"] = {"min_separation_m": 10.0}
    for v in data["vehicles"]:
        v["dialect"] = "ardupilot"
    report = fly_data(data, tmp_path, landed=False)
    assert report["ok"] and report["_exit"] == 0, report["_output"]
    assert report["phases"]["takeoff"]["sim_s"] > 10.0  # a ground roll and a climb to 40 m
    assert report["plane_start"]["handed_back_to_rtl"] == ["lead", "wing"]
    assert [v["mode"] for v in report["vehicles"]] == ["RTL", "RTL"]
    texts = report["vehicles"][0]["status_texts"]
    assert any("TAKEOFF" in t for t in texts) and any("GUIDED" in t for t in texts)
    assert report["metrics"]["min_separation_m"] > 10.6


def test_dmpc_relative_quads_form_the_case1_diamond_on_relative_measurements(tmp_path):
    # Seed 001 (DMPC from relative information, 2022) Case 1 flown by four quads over MAVLink: the
    # leader on its line, each follower on the relative states of its sensing-graph neighbours.
    # Measured 4.9 s to settle (batch simulator: 3.7 s; the paper: about 4.3 s, +- 1 s here).
    report = fly(MISSIONS / "dmpc2022_case1_straight_quads.yaml", tmp_path)
    m = report["metrics"]
    assert m["truth_source"] == "SIM_STATE"
    assert 3.3 <= m["pair_distance_settle_s"] <= 5.3
    assert m["planner_fallbacks"]["total"] == 0
    assert m["planner_counters"]["cost_checks"] == 4 * 199  # the per-UAV cost check, every step
    assert report["ok"] and report["_exit"] == 0, report["_output"]


def test_dmpc_relative_planes_form_the_case1_diamond_over_mavlink(tmp_path):
    # Seed 001's own UAVs are fixed-wing: Case 1 on four low-order planes booted in flight
    # (plane_start: airborne, as in the batch simulator), 200 steps of 0.1 s over MAVLink in
    # lockstep. Measured 4.5 s to settle (batch 4.4 s; the paper: about 4.3 s, +- 1 s here), the
    # leader's optimal cost never increasing.
    report = fly(MISSIONS / "dmpc2022_case1_straight.yaml", tmp_path)
    m = report["metrics"]
    assert report["plane_start"]["mode"] == "airborne"
    assert 3.3 <= m["pair_distance_settle_s"] <= 5.3
    assert max(m["max_speed_mps"].values()) <= 20.0  # |v| <= 20 m/s
    assert m["planner_fallbacks"]["total"] == 0
    assert report["ok"] and report["_exit"] == 0, report["_output"]


def test_reach_mpc_flies_the_chapter6_dash_over_mavlink_with_attitude_targets(tmp_path):
    """zhao_ch6_reach.yaml in lockstep: reach_mpc's SET_ATTITUDE_TARGET (q + thrust) flown by the
    PX4-dialect quad's nn_adaptive loop keeps the slot through the > 3 m/s dash; the report
    carries the saturation windows the vehicle reported (measured: none, in the reach and the
    no-reach run alike: docs/methods/zhao2012_ch6_reach.md, "Open")."""
    report = fly(MISSIONS / "zhao_ch6_reach.yaml", tmp_path)
    m = report["metrics"]
    assert m["vehicles_lost"] == [] and m["planner_fallbacks"]["total"] == 0
    assert m["max_speed_mps"]["uav1"] > 3.0  # it kept up with the leader (5.8 m/s measured)
    assert m["formation_error_final_m"] < 0.5  # measured 0.30 m at 8 s (batch 0.01 m)
    windows = m["saturation_windows_s"]["uav1"]
    assert set(windows) == {"thrust", "pitch_moment"}
    assert all(t1 >= t0 for t0, t1 in windows["thrust"])
    assert 0.0 < m["nn_weight_norm"]["uav1"]["max"] < 2.0  # NN_WNORM over MAVLink (batch: 1.03)
    assert report["ok"] and report["_exit"] == 0, report["_output"]
