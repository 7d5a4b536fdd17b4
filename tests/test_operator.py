"""Operator control: with --operator the run waits for Arm, Take off and Start, and Land ends
the flight at any time (what the dashboard's fleet buttons call)."""

import asyncio

import pytest
from conftest import free_udp_ports, vehicle_processes_streaming_to

from gcs.mission.loader import load_mission
from gcs.runner import MissionRunner, RunOptions

pytestmark = pytest.mark.integration


async def wait_for(predicate, timeout_wall_s: float, what: str) -> None:
    for _ in range(int(timeout_wall_s / 0.05)):
        if predicate():
            return
        await asyncio.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def test_operator_buttons_drive_the_phases_and_land_aborts(tmp_path):
    mission = load_mission("mission_files/liao2014_reconfiguration.yaml")
    base = free_udp_ports(3)
    options = RunOptions(speedup=10.0, base_port=base, log_dir=tmp_path / "logs", operator=True)

    async def scenario():
        runner = MissionRunner(mission, options)
        run = asyncio.ensure_future(runner.run())
        fleet = list(runner.fleet)
        await wait_for(lambda: any("press 'arm'" in e for e in runner.status.events), 60, "the arm prompt")
        await asyncio.sleep(0.5)  # 5 simulated seconds: nothing happens without the operator
        assert not any(v.armed for v in fleet)
        runner.request("arm")
        await wait_for(
            lambda: any("press 'takeoff'" in e for e in runner.status.events), 10, "the takeoff prompt"
        )
        await wait_for(lambda: all(v.armed for v in fleet), 2, "the heartbeats to show armed")
        assert all(v.landed_state == 1 for v in fleet)  # armed, still on the ground
        runner.request("takeoff")
        await wait_for(
            lambda: any("press 'start'" in e for e in runner.status.events), 20, "the start prompt"
        )
        await wait_for(lambda: all(v.landed_state == 2 for v in fleet), 2, "every vehicle in the air")
        runner.request("start")
        await wait_for(lambda: runner.status.phase == "formation", 10, "the formation phase")
        await wait_for(lambda: runner.status.mission_time_s > 20.0, 10, "20 s of formation")
        runner.request("land")
        return await asyncio.wait_for(run, 60)

    report = asyncio.run(scenario())
    assert report["error"] == "landing requested by the operator"
    assert not report["ok"]
    assert all(not v["armed"] for v in report["vehicles"])  # it landed them before returning
    assert 20.0 < report["sim_duration_s"] < 60.0
    assert vehicle_processes_streaming_to(base, 3) == []
