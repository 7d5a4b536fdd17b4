"""Faults a user meets, over real MAVLink: a lossy link between the GCS and three PX4 quads
(gcs/sim/lossy_proxy.py: each datagram dropped with probability p, seeded, and delayed, both
ways), flown as a fleet launched by hand and `gcs run --attach --clock wall` (the issue
measured at 1x wall time, where a lost heartbeat costs a real second).

What they guard: link health from everything heard (gcs/link_health.py; a 3 s heartbeat rule
dropped a vehicle at 20 % loss) and the lossy-link backoff of commands and parameters
(gcs/link/retry.py; 4 x 0.5 s failed the preflight at 40 % loss), and per-vehicle degradation
(gcs/degradation.py, gcs/recovery.py: a cut vehicle's own failsafe and its rejoin). At 40 % loss
an exchange goes on while the vehicle is still heard (gcs/link/retry.py), and a quad that disarmed
itself on the ground (COM_DISARM_PRFLT) while the others' arming crawled through is armed again
when it refuses its takeoff (gcs/phases.py).
"""

from __future__ import annotations

import pytest

from gcs.mission.generated import grid_mission
from gcs.sim.fault_flight import fly_through_proxy

pytestmark = [pytest.mark.integration, pytest.mark.faults]


def short_grid(name: str) -> dict:
    """grid_mission(3) cut short: 3 m take-off, 10 s of formation (the leader waits 3.3 s, then
    walks north at 2 m/s): the take-off, preflight and landing exchanges are what loss hits."""
    data = grid_mission(3, duration_s=10.0, seed=3, name=name)
    data["takeoff_alt_m"] = 3.0
    for wp in data["leader"]["waypoints"]:
        wp["ned_m"][2] = -3.0
    return data


def assert_landed_and_complete(report: dict, duration_s: float = 10.0) -> None:
    assert report["error"] is None, report["_output"]
    assert report["sim_duration_s"] == pytest.approx(duration_s)
    assert report["vehicles_lost"] == [], report["_output"]
    assert all(not v["armed"] for v in report["vehicles"]), "every vehicle landed and disarmed"


def dropped_share(report: dict) -> float:
    sent = sum(c["down"] + c["up"] for c in report["_proxy_counts"])
    return sum(c["down_dropped"] + c["up_dropped"] for c in report["_proxy_counts"]) / sent


def test_three_quads_meet_their_criteria_through_20_percent_loss_and_100_ms_delay_at_1x(tmp_path):
    report = fly_through_proxy(short_grid("loss20"), tmp_path, loss=0.2, delay_s=0.1, seed=1)
    assert 0.17 < dropped_share(report) < 0.23  # the proxy did lose a fifth of everything
    assert_landed_and_complete(report)
    assert report["metrics"]["min_separation_m"] > 3.0
    assert report["ok"] and report["_exit"] == 0, report["_output"]


def test_a_vehicle_whose_link_is_cut_for_5_s_takes_its_failsafe_and_rejoins_while_the_others_fly_on(tmp_path):
    # 30 s of formation at 1x; at its start uav3's link is cut both ways for 5 s. Measured: it is
    # out after 3 s of silence (its failsafe, land, is accepted once the link is back), then put
    # back in OFFBOARD and into the formation; the other two never leave it.
    data = short_grid("cut5")
    data["duration_s"] = 30.0
    cut = {"done": False}

    def on_line(line, proxy, vehicles) -> None:
        if "phase: formation" in line and not cut["done"]:
            cut["done"] = True
            proxy.cut(2, 5.0)

    report = fly_through_proxy(data, tmp_path, on_line=on_line)
    outcomes = {o["id"]: o for o in report["vehicle_outcomes"]}
    cut_one = outcomes["uav3"]
    events = [h["event"] for h in cut_one["history"]]
    assert events[0].startswith("out of the formation: link lost"), events
    assert cut_one["failsafe"] == "land" and cut_one["rejoins"] == 1, cut_one
    assert any(e.startswith("rejoined the formation") for e in events), events
    assert not cut_one["out_of_formation"]  # in the formation again at the end
    assert all(not outcomes[v]["history"] for v in ("uav1", "uav2")), "the others never left it"
    # Its own land target and the rejoin's hold stream are no stranger's (gcs/link/stranger_watch.py).
    assert report["warnings"] == [], report["warnings"]
    assert_landed_and_complete(report, 30.0)
    assert report["metrics"]["min_separation_m"] > 3.0
    assert report["metrics"]["formation_error_final_m"] < 0.5, report["metrics"]["formation_error_final_m"]
    assert report["ok"] and report["_exit"] == 0, report["_output"]


def test_three_quads_complete_the_mission_through_40_percent_loss_and_100_ms_delay_at_1x(tmp_path):
    # Measured (loaded machine): ~65 s wall, of which the preflight's ~15 exchanges per vehicle
    # take 20-30 s. Formation cut to 6 s for the suite's time (benchmarks/bench_faults.py flies 10).
    data = short_grid("loss40")
    data["duration_s"] = 6.0
    report = fly_through_proxy(data, tmp_path, loss=0.4, delay_s=0.1, seed=1)
    assert 0.36 < dropped_share(report) < 0.44  # two datagrams in five lost, both ways
    assert_landed_and_complete(report, 6.0)
    outcomes = {o["id"]: o["ended"] for o in report["vehicle_outcomes"]}
    assert outcomes == dict.fromkeys(("uav1", "uav2", "uav3"), "landed and disarmed"), outcomes
    # Completing is the claim; the formation error may be degraded, and the report says how much.
    assert report["metrics"]["formation_error_final_m"] is not None
    print(f"40 % loss: formation error at the end {report['metrics']['formation_error_final_m']:.3f} m")
    assert report["_exit"] == 0, report["_output"]
