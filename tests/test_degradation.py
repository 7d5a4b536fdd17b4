"""Per-vehicle degradation's books (gcs/degradation.py): who is out, which failsafe, when the
fleet must land, rejoining, and the report's per-vehicle ending with every error in order."""

from __future__ import annotations

import pytest
import yaml

from gcs.degradation import Degradation, DegradationPolicy
from gcs.mission.generated import grid_mission
from gcs.mission.loader import MissionError, parse_mission

IDS = ["uav1", "uav2", "uav3"]


def test_a_dropped_vehicle_gets_the_missions_failsafe_and_the_rest_fly_on():
    d = Degradation(IDS, DegradationPolicy(failsafe="return", min_vehicles=2))
    assert (
        d.drop("uav2", 12.5, "link lost (nothing heard for 3.1 s)", (1.0, 2.0, -5.0), "OFFBOARD") == "return"
    )
    assert d.drop("uav2", 13.0, "again") is None  # already out: no second failsafe
    assert d.in_formation() == ["uav1", "uav3"] and d.fleet_problem() == ""
    assert d.out == {"uav2": (12.5, "link lost (nothing heard for 3.1 s)")}


def test_below_min_vehicles_the_fleet_lands():
    d = Degradation(IDS, DegradationPolicy(min_vehicles=2))
    d.drop("uav1", 1.0, "left offboard control")
    d.drop("uav3", 2.0, "link lost")
    assert "fewer than min_vehicles = 2" in d.fleet_problem()


def test_on_vehicle_lost_abort_still_ends_the_run_on_the_first_loss():
    d = Degradation(IDS, DegradationPolicy(abort_on_loss=True))
    d.drop("uav3", 4.0, "link lost")
    assert d.fleet_problem() == "uav3: link lost; the mission says on_vehicle_lost: abort"


def test_a_vehicle_rejoins_only_if_the_mission_allows_and_it_still_flies():
    d = Degradation(IDS, DegradationPolicy(rejoin=True))
    d.drop("uav1", 10.0, "link lost")
    assert not d.may_rejoin("uav1", armed=False)  # landed by its failsafe: it stays down
    assert d.may_rejoin("uav1", armed=True)
    d.rejoin("uav1", 16.0)
    assert d.in_formation() == IDS and d.records["uav1"].rejoins == 1
    stay = Degradation(IDS, DegradationPolicy(rejoin=False))
    stay.drop("uav1", 10.0, "link lost")
    assert not stay.may_rejoin("uav1", armed=True)


def test_the_report_says_how_each_vehicle_ended_and_keeps_every_error_in_order():
    d = Degradation(IDS, DegradationPolicy())
    d.drop("uav2", 5.0, "link lost", (0.0, 6.0, -5.0), "OFFBOARD")
    d.failsafe_done("uav2", 33.0, "not accepted: no COMMAND_ACK after 16 tries (28.1 s)")
    d.error(40.0, "uav2: could not be landed")
    rows = {
        r["id"]: r
        for r in d.report({"uav1": "landed and disarmed", "uav2": "lost (last heard armed in OFFBOARD)"})
    }
    assert rows["uav2"]["last_position_ned_m"] == [0.0, 6.0, -5.0] and rows["uav2"]["last_mode"] == "OFFBOARD"
    assert rows["uav2"]["failsafe"] == "land" and rows["uav2"]["failsafe_result"].startswith("not accepted")
    assert [h["sim_time_s"] for h in rows["uav2"]["history"]] == [5.0, 33.0]
    assert rows["uav1"]["ended"] == "landed and disarmed" and rows["uav3"]["ended"] == "unknown"
    assert [t for t, _ in d.errors] == [5.0, 40.0]


def test_the_mission_fields_are_checked_with_their_path():
    data = grid_mission(3, duration_s=10.0)
    data["min_vehicles"] = 4
    with pytest.raises(MissionError, match="min_vehicles"):
        parse_mission(yaml.safe_dump(data))
    data["min_vehicles"], data["vehicle_failsafe"] = 2, "explode"
    with pytest.raises(MissionError, match="vehicle_failsafe"):
        parse_mission(yaml.safe_dump(data))
    with pytest.raises(ValueError, match="min_vehicles"):
        Degradation(IDS, DegradationPolicy(min_vehicles=4))
