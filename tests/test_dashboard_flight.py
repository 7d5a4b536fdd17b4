"""The dashboard's commands on a real fleet: three SITL quads fly the Liao mission over MAVLink
(lockstep), and every command goes through the page the way a browser sends it (viser's
websocket protocol, tests/test_dashboard.py's headless client): fleet Hold pauses the mission
clock with every vehicle holding where it was, Resume goes on, a vehicle's own Land lands that
one only, a refused command shows the vehicle and its MAV_RESULT, and the fleet's Land lands all."""

import asyncio

import numpy as np
import pytest
from conftest import free_udp_ports, vehicle_processes_streaming_to
from test_dashboard import free_port, viewer

from gcs.mission.loader import load_mission
from gcs.runner import MissionRunner, RunOptions
from gcs.web.dashboard import Dashboard

pytestmark = pytest.mark.integration

HOLD_SIM_S = 12.0  # simulated seconds the fleet is held
HOLD_TOLERANCE_M = 1.0  # each vehicle within this of where it was when Hold came, at the end


def answers(client) -> str:
    return "\n".join(md for md in client.markdowns() if "```" in md)


async def fleet_command(client, label: str) -> None:
    await client.click(label)
    await client.until(
        lambda: any(f"**{label}** acts on all" in md for md in client.markdowns()), f"{label}'s confirmation"
    )
    await client.click("Confirm")


def test_hold_resume_vehicle_land_refusal_and_fleet_land_from_the_page(tmp_path):
    mission = load_mission("mission_files/liao2014_reconfiguration.yaml")
    base = free_udp_ports(3)
    options = RunOptions(speedup=None, base_port=base, log_dir=tmp_path / "logs")

    async def scenario():
        runner = MissionRunner(mission, options)
        run = asyncio.ensure_future(runner.run())
        dashboard = Dashboard(runner, port=free_port())
        fleet = {v.id: v for v in runner.fleet}
        try:
            async with viewer(dashboard) as client:
                await client.announce_camera()
                await client.until(
                    lambda: runner.status.phase == "formation" and runner.status.mission_time_s > 8.0,
                    "8 s of formation",
                    timeout_s=120.0,
                )
                # Hold: the mission clock stops, every vehicle stays where it was.
                await fleet_command(client, "Hold")
                await client.until(lambda: runner.status.phase == "holding", "the hold")
                held_at_s, start_s = runner.status.mission_time_s, runner.clock.now_s()
                where = {vid: v.position_ned_m.copy() for vid, v in fleet.items()}
                await client.until(lambda: runner.clock.now_s() > start_s + HOLD_SIM_S, "the hold's seconds")
                assert runner.status.mission_time_s == held_at_s
                assert runner.status.phase == "holding"
                for vid, v in fleet.items():
                    assert np.linalg.norm(v.position_ned_m - where[vid]) < HOLD_TOLERANCE_M, vid
                    assert v.armed and v.mode == "OFFBOARD"
                await client.until(lambda: "Hold: accepted" in answers(client), "Hold's answer")
                # Twice in a row: answered, not sent.
                await fleet_command(client, "Hold")
                await client.until(lambda: "Hold: not sent" in answers(client), "the second Hold's answer")
                # Resume: the mission clock goes on from where it stood.
                await fleet_command(client, "Resume")
                await client.until(
                    lambda: runner.status.mission_time_s > held_at_s + 2.0, "the mission clock again"
                )
                assert runner.status.phase == "formation"
                # uav3's own Land: selected by a click in the scene; it lands, the others fly on.
                await client.send(
                    "SceneNodeClickMessage",
                    name="/fleet/uav3/body",
                    instance_index=None,
                    ray_origin=(0.0, 0.0, 30.0),
                    ray_direction=(0.0, 0.0, -1.0),
                    screen_pos=(0.5, 0.5),
                    modifier=None,
                )
                await client.until(
                    lambda: any("**uav3**" in md for md in client.markdowns()), "uav3's details"
                )
                details = next(md for md in client.markdowns() if "**uav3**" in md)
                for word in (
                    "**Mode:** OFFBOARD",
                    "**armed:** yes",
                    "**Battery:**",
                    "**GPS:** ok",
                    "wall s ago",
                ):
                    assert word in details
                await client.click("Vehicle Land")
                await client.until(lambda: not fleet["uav3"].armed, "uav3 landed", timeout_s=60.0)
                assert "uav3 Land: accepted" in answers(client)
                await client.click("Vehicle Land")  # twice in a row: answered, not sent
                await client.until(
                    lambda: "uav3 Land: not sent: uav3 accepted it already" in answers(client), "the answer"
                )
                assert fleet["uav1"].armed and fleet["uav2"].armed and runner.status.phase == "formation"
                assert fleet["uav1"].mode == "OFFBOARD" and fleet["uav2"].mode == "OFFBOARD"
                # A refused command: uav3 is on the ground, PX4 refuses RTL.
                await client.click("Vehicle Return")
                await client.until(
                    lambda: "uav3 Return: refused: uav3 TEMPORARILY_REJECTED" in answers(client),
                    "the refusal with its MAV_RESULT",
                )
                # uav2's own Hold, picked in the dropdown: it loiters where it is, uav1 flies on.
                (dropdown,) = [u for u, g in client.gui.items() if g["type"] == "GuiDropdownMessage"]
                await client.send("GuiUpdateMessage", uuid=dropdown, updates={"value": "uav2"})
                await client.until(
                    lambda: any("**uav2**" in md for md in client.markdowns()), "uav2's details"
                )
                await client.click("Vehicle Hold")
                await client.until(lambda: "uav2 Hold: accepted" in answers(client), "uav2 Hold's answer")
                await client.until(lambda: fleet["uav2"].mode == "AUTO.LOITER", "uav2 in hold")
                since_s = runner.clock.now_s()  # it brakes (a few metres), then stays
                await client.until(lambda: runner.clock.now_s() > since_s + 4.0, "uav2 to stop")
                there, since_s = fleet["uav2"].position_ned_m.copy(), runner.clock.now_s()
                await client.until(lambda: runner.clock.now_s() > since_s + 5.0, "5 s of uav2's hold")
                assert np.linalg.norm(fleet["uav2"].position_ned_m - there) < HOLD_TOLERANCE_M
                assert fleet["uav2"].mode == "AUTO.LOITER" and fleet["uav1"].mode == "OFFBOARD"
                assert runner.status.phase == "formation"
                await fleet_command(client, "Land")
                report = await asyncio.wait_for(run, 90)
                await client.until(lambda: "Land: every vehicle landed" in answers(client), "Land's outcome")
        finally:
            dashboard.stop()
            if not run.done():
                run.cancel()
        return report

    report = asyncio.run(scenario())
    assert report["error"] == "landing requested by the operator"
    assert all(not v["armed"] for v in report["vehicles"])
    assert vehicle_processes_streaming_to(base, 3) == []


def test_return_home_from_the_page_brings_every_vehicle_down_at_its_home(tmp_path):
    mission = load_mission("mission_files/liao2014_reconfiguration.yaml")
    base = free_udp_ports(3)
    options = RunOptions(speedup=None, base_port=base, log_dir=tmp_path / "logs")

    async def scenario():
        runner = MissionRunner(mission, options)
        run = asyncio.ensure_future(runner.run())
        dashboard = Dashboard(runner, port=free_port())
        try:
            async with viewer(dashboard) as client:
                await client.announce_camera()
                await client.until(
                    lambda: runner.status.phase == "formation" and runner.status.mission_time_s > 8.0,
                    "8 s of formation",
                    timeout_s=120.0,
                )
                away = {v.id: v.position_ned_m.copy() for v in runner.fleet}
                await fleet_command(client, "Return home")
                report = await asyncio.wait_for(run, 120)
                await client.until(
                    lambda: "Return home: every vehicle is home" in answers(client), "Return home's outcome"
                )
                return report, away, {v.id: v.position_ned_m.copy() for v in runner.fleet}
        finally:
            dashboard.stop()
            if not run.done():
                run.cancel()

    report, away, end = asyncio.run(scenario())
    assert all(not v["armed"] for v in report["vehicles"])
    for v in mission.vehicles:
        spawn = np.asarray(v.spawn_ned_m)
        assert np.linalg.norm(away[v.id][:2] - spawn[:2]) > 3.0  # it had flown off
        assert np.linalg.norm(end[v.id][:2] - spawn[:2]) < 1.5, v.id  # and landed back at home
        assert abs(end[v.id][2] - spawn[2]) < 0.3
    assert vehicle_processes_streaming_to(base, 3) == []
