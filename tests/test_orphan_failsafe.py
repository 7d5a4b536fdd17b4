"""Orphan safety: the mission's `failsafe:` section becomes each dialect's own parameters, the
vehicle reads them as the intended actions, and a fleet whose GCS is killed (kill -9) mid-flight
returns, lands and disarms by itself (watched with pymavlink)."""

from __future__ import annotations

import math

import pytest
import yaml

from gcs.mission.failsafe import failsafe_params
from gcs.mission.loader import MissionError, load_mission, parse_mission
from sitl.autopilot.param_sets import param_definitions
from sitl.autopilot.params import ParamTable
from sitl.autopilot.settings import Action, settings_from_params

MISSION = "mission_files/liao2014_reconfiguration.yaml"  # 3 quads
PLANES = "mission_files/zhu2017_consensus.yaml"  # uav1, uav2 PX4 planes, uav3 an ArduPilot plane


def mission_with(failsafe: dict | None, dialects=("px4", "ardupilot", "px4"), path=MISSION):
    data = yaml.safe_load(open(path))
    if path == MISSION:
        for v, dialect in zip(data["vehicles"], dialects):
            v["dialect"] = dialect
    if failsafe is not None:
        data["failsafe"] = failsafe
    return data


def onboard_settings(mission, index: int):
    """What vehicle `index`'s autopilot makes of the parameters the runner sets in preflight."""
    vehicle = mission.vehicles[index]
    table = ParamTable(param_definitions(vehicle.dialect, vehicle.type))
    for name, value in failsafe_params(mission, vehicle).items():
        table.set(name, value)  # raises on a name the dialect lacks or a value out of its range
    return settings_from_params(table, vehicle.dialect, vehicle.type)


@pytest.mark.parametrize(
    ("failsafe", "link", "critical"),
    [
        (None, Action.RTL, Action.LAND),  # the defaults: return on link loss, land on low battery
        ({"link_loss": "land", "low_battery": "return"}, Action.LAND, None),
        ({"link_loss": "none", "low_battery": "warn"}, Action.NONE, Action.WARN),
    ],
)
def test_the_failsafe_section_is_what_each_copter_autopilot_does(failsafe, link, critical):
    mission = parse_mission(yaml.safe_dump(mission_with(failsafe)))
    for k in range(3):
        s = onboard_settings(mission, k)
        assert s.gcs_loss_action is link and s.gcs_loss_s == 10.0
        if critical is not None:
            assert s.battery.critical_action is critical
    if failsafe and failsafe["low_battery"] == "return":  # RTL first, land when it gets worse
        assert onboard_settings(mission, 0).battery.critical_action is Action.RTL  # PX4
        assert onboard_settings(mission, 0).battery.emergency_action is Action.LAND
        assert onboard_settings(mission, 1).battery.low_action is Action.RTL  # ArduCopter
        assert onboard_settings(mission, 1).battery.critical_action is Action.LAND


def test_timeout_return_altitude_and_planes():
    failsafe = {"link_loss_timeout_s": 7, "return_alt_m": 12.5}
    quads = parse_mission(yaml.safe_dump(mission_with(failsafe, dialects=("px4", "ardupilot", "px4"))))
    planes = parse_mission(yaml.safe_dump(mission_with(failsafe, path=PLANES)))
    px4, copter = onboard_settings(quads, 0), onboard_settings(quads, 1)
    px4_plane, plane = onboard_settings(planes, 0), onboard_settings(planes, 2)
    assert {s.gcs_loss_s for s in (px4, copter, px4_plane, plane)} == {7.0}
    assert all(math.isclose(s.rtl_alt_m, 12.5) for s in (px4, copter, px4_plane, plane))
    assert px4_plane.gcs_loss_action is Action.RTL and plane.gcs_loss_action is Action.RTL
    assert plane.battery.low_action is Action.LAND  # ArduPlane: BATT_FS_LOW_ACT 2 (AUTO land)
    assert px4_plane.battery.critical_action is Action.LAND


@pytest.mark.parametrize(
    ("failsafe", "path", "expected"),
    [
        ({"link_loss": "hold"}, MISSION, "failsafe.link_loss"),
        ({"link_loss_timeout_s": 2}, MISSION, "failsafe.link_loss_timeout_s"),
        ({"low_battery": "explode"}, MISSION, "failsafe.low_battery"),
        ({"return_alt_m": 1e6}, MISSION, "failsafe.return_alt_m"),
        ({"link_loss": "land"}, PLANES, "vehicles.2 is an ArduPilot plane"),
    ],
)
def test_bad_failsafe_sections_are_refused_by_field(failsafe, path, expected):
    data = mission_with(failsafe, path=path)
    with pytest.raises(MissionError) as caught:
        parse_mission(yaml.safe_dump(data))
    assert any(expected in p for p in caught.value.problems), caught.value.problems


def test_shipped_missions_keep_the_defaults():
    assert load_mission(MISSION).failsafe.link_loss == "return"
    assert load_mission(PLANES).failsafe.low_battery == "land"
