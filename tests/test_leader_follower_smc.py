"""leader_follower_smc (Chen & Deng 2023): the sliding mode at the formation loop.

What is checked (method note docs/methods/chen2023_leader_follower.md, section 9; the claims of
section 6):
- validation: a plane, a virtual leader, bad values are refused with the reason;
- the identified nominal model (the feature model) is what the airframe's physics says;
- the planner's commands: the leader along its trajectory, the followers acceleration setpoints,
  a far slot flown at the speed limit, a silent leader;
- the 5-node tanh gain network: bounded, grows with |s|;
- claims 5-8 on mission_files/chen2023_helix*.yaml in the batch simulator: settling into the
  0.2 m band and staying, the proposed law's chattering far below plain sign SMC's, its steady
  RMS no worse than the PID's, the switching gain growing with the disturbance;
- the wind mission flown headless over MAVLink (lockstep) meets its criteria.
Bounds were measured (benchmarks/bench_chen2023.py, benchmarks/README.md) and set with margin.
"""

from __future__ import annotations

import functools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import free_udp_ports, vehicle_processes_streaming_to

from gcs.mission.loader import MissionError, load_mission, parse_mission
from gcs.mission.timeline import MissionTimeline
from gcs.mission.vehicle_config import planner_context
from gcs.planners import make_planner
from gcs.planners.base import VehicleObservation
from gcs.planners.leader_follower_smc.config import LeaderFollowerSmcConfig
from gcs.planners.leader_follower_smc.gain_network import HIDDEN_NODES, Tanh5Gain
from gcs.planners.leader_follower_smc.laws import FollowerLimits, make_law
from gcs.planners.leader_follower_smc.model import AxisModel, airframe_models, identify_axis
from gcs.sim.law_comparison import fly_law
from vehicles.quad_airframes import load_quad_airframe

MISSIONS = Path(__file__).resolve().parents[1] / "mission_files"
CALM = MISSIONS / "chen2023_helix.yaml"
WIND = MISSIONS / "chen2023_helix_wind.yaml"


def problems(path: Path, change) -> list[str]:
    data = yaml.safe_load(path.read_text())
    change(data)
    with pytest.raises(MissionError) as info:
        parse_mission(yaml.safe_dump(data, sort_keys=False))
    return info.value.problems


@functools.cache
def figures(path: Path, **planner):
    return fly_law(load_mission(path), **planner)


# ---------------------------------------------------------------------------------------------
# Validation


def test_a_plane_is_refused_at_validation_with_the_reason():
    found = problems(WIND, lambda d: d["vehicles"][1].update(type="plane"))
    assert any(
        p.startswith("vehicles.1.type: planner leader_follower_smc flies quads, not planes") for p in found
    )


@pytest.mark.parametrize(
    "change, path, words",
    [
        ({"law": "lqr"}, "planner.law", ("'proposed', 'pid' or 'sign_smc'",)),
        ({"gain_network": "tanh7"}, "planner.gain_network", ("'pid3' or 'tanh5'",)),
        ({"rate_hz": 0}, "planner.rate_hz", ("greater than 0",)),
        ({"rate_hz": 2}, "planner", ("c_xy_per_s and k1_xy_per_s are too stiff for rate_hz 2",)),
        ({"initial_weights_mps2": [1.0, 0.0, 0.0]}, "planner", ("must not exceed max_weight_mps2",)),
        ({"law": "pid", "gain_network": "tanh5"}, "planner", ("belong to the proposed law, not law: pid",)),
        ({"tanh5_momentum": 1.0}, "planner.tanh5_momentum", ("less than 1",)),
        ({"c_xy_per_s": -1.0}, "planner.c_xy_per_s", ("greater than 0",)),
        ({"no_such_gain": 1.0}, "planner.no_such_gain", ("unknown field; allowed here", "law")),
    ],
)
def test_bad_planner_values_are_refused_naming_the_field(change, path, words):
    found = problems(CALM, lambda d: d["planner"].update(change))
    assert any(p.startswith(path + ": ") and all(w in p for w in words) for p in found), found


def test_the_leader_must_be_a_vehicle_with_a_path():
    virtual = problems(
        CALM, lambda d: d.update(leader={"type": "virtual", "trajectory": d["leader"]["trajectory"]})
    )
    assert any(
        p.startswith("leader.type: planner leader_follower_smc needs a vehicle leader") for p in virtual
    )
    pathless = problems(CALM, lambda d: d["leader"].pop("trajectory"))
    assert any(p.startswith("leader.waypoints: leader_follower_smc needs a target") for p in pathless)


# ---------------------------------------------------------------------------------------------
# The identified model


@pytest.mark.parametrize("airframe", ["chen2023_follower", "chen2023_leader"])
def test_identified_model_is_the_airframes_unit_mass_and_drag_with_a_short_lag(airframe):
    params = load_quad_airframe(airframe).params
    xy_physics, _ = airframe_models(params)
    fit = identify_axis(params, "pid", 0)
    assert fit.mn == pytest.approx(1.0, abs=0.1)  # a setpoint in m/s^2 buys that acceleration
    assert fit.kd_per_s == pytest.approx(xy_physics.kd_per_s, rel=0.15)  # the linear drag / mass
    assert 0.05 < fit.lag_s < 0.3  # the attitude loop: in rho, it bounds the law's stiffness
    assert fit.residual_rms_mps2 < 0.3


# ---------------------------------------------------------------------------------------------
# The planner's commands


def _planner(path: Path = CALM, **planner):
    mission = load_mission(path)
    data = mission.model_dump()
    data["planner"] |= planner
    mission = type(mission).model_validate(data)
    timeline = MissionTimeline(mission)
    planner_obj = make_planner(planner_context(mission, timeline), mission.planner)
    planner_obj.prepare()
    return mission, timeline, planner_obj


def test_the_leader_flies_its_trajectory_and_the_follower_gets_acceleration_setpoints():
    mission, timeline, planner = _planner()
    ref = timeline.reference(1.0)
    obs = {
        "leader": VehicleObservation(ref.leader_position_ned_m, ref.leader_velocity_ned_mps, 0.0),
        "follower": VehicleObservation(
            ref.leader_position_ned_m + [1.0, 1.2, 0.0], ref.leader_velocity_ned_mps, 0.0
        ),
    }
    out = planner.step(1.0, obs, ref)
    lead, follow = out["leader"], out["follower"]
    np.testing.assert_allclose(lead.position_ned_m, [3 * math.cos(1.0), 3 * math.sin(1.0), -2.5])
    np.testing.assert_allclose(lead.velocity_ned_mps, [-3 * math.sin(1.0), 3 * math.cos(1.0), -0.5])
    np.testing.assert_allclose(lead.acceleration_ned_mps2, [-3 * math.cos(1.0), -3 * math.sin(1.0), 0.0])
    assert follow.position_ned_m is None and follow.velocity_ned_mps is None and follow.yaw_rad == 0.0
    # On its slot and moving with the leader: the equivalent control, the leader's acceleration
    # plus the nominal drag k_d v, and a small switching term.
    kd_xy, kd_z = (m.kd_per_s for m in planner._model_of("follower"))
    mn = planner._model_of("follower")[0].mn
    expected = (
        mn * ref.leader_acceleration_ned_mps2 + np.array([kd_xy, kd_xy, kd_z]) * ref.leader_velocity_ned_mps
    )
    np.testing.assert_allclose(follow.acceleration_ned_mps2, expected, atol=0.2)
    # A silent leader: its reference stands in, the follower is still flown.
    del obs["leader"]
    assert set(planner.step(1.05, obs, timeline.reference(1.05))) == {"follower"}


@pytest.mark.parametrize("law", ["proposed", "pid", "sign_smc"])
def test_a_far_slot_is_flown_to_at_the_speed_limit_and_reached(law):
    """A point mass 50 m from its slot under each law: never above the limits, arrives."""
    config = LeaderFollowerSmcConfig(type="leader_follower_smc", law=law)
    limits = FollowerLimits(
        max_speed_xy_mps=4.0, max_speed_z_mps=2.0, max_accel_xy_mps2=3.0, max_accel_z_mps2=3.0
    )
    model = AxisModel(1.0, 0.0)
    law_obj = make_law(config, (model, model), limits)
    p, v, dt = np.array([50.0, -30.0, 10.0]), np.zeros(3), 0.05
    top_speed = 0.0
    for _ in range(int(40 / dt)):
        u = law_obj.command(p, v, np.zeros(3), np.zeros(3), dt)
        assert math.hypot(u[0], u[1]) <= 3.0 + 1e-9 and abs(u[2]) <= 3.0 + 1e-9
        v = v + u * dt
        p = p + v * dt
        top_speed = max(top_speed, math.hypot(v[0], v[1]))
    assert top_speed < 4.0 * 1.1
    assert np.linalg.norm(p) < 0.05 and np.linalg.norm(v) < 0.05


def test_the_tanh5_network_is_bounded_and_its_gain_grows_with_the_error():
    net = Tanh5Gain(1.5, 0.05, 0.5, 0.1, np.full(HIDDEN_NODES, 0.05), 0.18, 5.0, 0.2, momentum=0.1)
    small = [net.update(0.01, 0.0, 0.015, 0.05) for _ in range(200)][-1]
    net.reset()
    large = [net.update(0.1, 0.05, 0.2, 0.05) for _ in range(200)][-1]
    assert 0.1 <= small < large <= 0.1 + HIDDEN_NODES * 0.18 + 1e-12
    assert np.all((net.v >= 0) & (net.v <= 0.18)) and net.finite
    with pytest.raises(ValueError, match="momentum"):
        Tanh5Gain(1.5, 0.05, 0.5, 0.1, np.zeros(HIDDEN_NODES), 0.18, 5.0, 0.2, momentum=1.0)


# ---------------------------------------------------------------------------------------------
# Claims 5-8 in the batch simulator (the wind mission is the paper's "under interference")


@pytest.mark.parametrize("path", [CALM, WIND], ids=["calm", "wind"])
def test_claim_7_the_follower_settles_into_the_0_2_m_band_and_stays(path):
    f, metrics = figures(path)
    assert f.settle_s < 6.0  # measured 3.0 s (calm) and 3.2 s (wind) from 5.5 m away
    assert f.max_m < 0.2 and f.rms_m < (
        0.06 if path == CALM else 0.1
    )  # measured 0.040 / 0.037, 0.106 / 0.065
    assert all(c["held"] for c in metrics["criteria"].values()), metrics["criteria"]


def test_claim_5_the_proposed_law_chatters_far_less_than_plain_sign_smc():
    proposed, _ = figures(WIND)
    sign, _ = figures(WIND, law="sign_smc")
    # Measured 0.46 against 14.0 m/s^3: the sign law flips its full gain at the setpoint rate.
    assert proposed.chattering_mps3 < 0.2 * sign.chattering_mps3
    assert sign.max_m < 0.2  # the plain SMC tracks too: what it costs is the chattering


def test_claim_6_the_proposed_law_tracks_no_worse_than_the_pid_in_wind():
    proposed, _ = figures(WIND)
    pid, _ = figures(WIND, law="pid")
    assert proposed.rms_m <= pid.rms_m  # measured 0.065 against 0.094 m
    assert proposed.settle_s <= pid.settle_s  # 3.2 against 8.0 s


def test_claim_4_the_switching_gain_adapts_grows_with_the_disturbance_and_stays_bounded():
    calm, _ = figures(CALM)
    wind, _ = figures(WIND)
    frozen, _ = figures(WIND, adapt_gain=False)  # the network's weights held at their start
    config = LeaderFollowerSmcConfig(type="leader_follower_smc")
    bound = config.rho_min_mps2 + 3 * config.max_weight_mps2
    assert config.rho_min_mps2 < calm.mean_gain_mps2 < wind.mean_gain_mps2 <= bound  # 0.26 < 0.30 <= 1.0
    # The online adaptation is what raises the gain in wind, and it pays: measured 0.30 against
    # 0.18 m/s^2, 0.065 against 0.086 m RMS.
    assert wind.mean_gain_mps2 > 1.3 * frozen.mean_gain_mps2
    assert wind.rms_m < 0.9 * frozen.rms_m


def test_the_tanh5_network_flies_the_wind_mission_in_the_band_without_chattering():
    tanh5, metrics = figures(WIND, gain_network="tanh5")
    sign, _ = figures(WIND, law="sign_smc")
    assert tanh5.settle_s < 6.0 and tanh5.max_m < 0.2 and tanh5.rms_m < 0.1  # measured 3.2 s, 0.091, 0.055 m
    assert tanh5.chattering_mps3 < 0.2 * sign.chattering_mps3  # 0.60 against 14.0 m/s^3


# ---------------------------------------------------------------------------------------------
# Over MAVLink


@pytest.mark.integration
def test_the_wind_mission_flies_headless_over_mavlink_and_meets_its_criteria(tmp_path):
    base = free_udp_ports(2)
    report_path = tmp_path / "report.json"
    cmd = [
        sys.executable, "-m", "gcs", "run", str(WIND), "--headless", "--base-port", str(base),
        "--report", str(report_path), "--log-dir", str(tmp_path / "logs"),
    ]  # fmt: skip
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert report_path.exists(), run.stdout + run.stderr
    report = json.loads(report_path.read_text())
    assert vehicle_processes_streaming_to(base, 2) == [], "the GCS left vehicle processes behind"
    assert report["error"] is None, run.stdout + run.stderr
    assert report["clock"]["mode"] == "lockstep" and report["clock"]["deterministic"]
    m = report["metrics"]
    # Over MAVLink the follower sees 20 Hz estimates and its setpoints land 20 ms later: its error
    # is about 1.5x the batch run's (measured 0.098 m RMS, 0.147 m max, in the band at 3.4 s).
    assert m["formation_error_settle_s"] < 6.0 and m["slot_error_max_m"] < 0.2
    assert m["min_separation_m"] > 1.0
    assert report["ok"] and run.returncode == 0, run.stdout + run.stderr
