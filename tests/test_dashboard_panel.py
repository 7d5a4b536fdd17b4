"""The dashboard's framing, plots, timeline and command answers, seen through viser's websocket
protocol (tests/test_dashboard.py's headless client); the fleet is fed in-process, no SITL."""

from __future__ import annotations

import asyncio
import itertools
import math
import re

import numpy as np
import yaml
from test_dashboard import (
    CAMERA,
    MISSION,
    answers,
    enu,
    free_port,
    issue5_mission,
    make_runner,
    viewer,
    zhu_route_mission,
)

from gcs.mission.generated import grid_mission
from gcs.mission.loader import load_mission, parse_mission
from gcs.runner import MissionRunner, RunOptions
from gcs.web.dashboard import Dashboard, scene_extent_ned_m


def frame_check(camera: dict, points_enu_m: np.ndarray) -> float:
    """Every point inside the view (the vertical field of view, the horizontal one of the
    CAMERA's 800 x 600 image, between near and far); returns the fraction of the vertical field
    of view that the points' extent fills (up or across, whichever is larger)."""
    position, look_at = np.asarray(camera["position"]), np.asarray(camera["look_at"])
    fov = camera["fov"]
    aspect = CAMERA["image_width"] / CAMERA["image_height"]
    forward = (look_at - position) / np.linalg.norm(look_at - position)
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    v = points_enu_m - position
    depth = v @ forward
    assert np.all(depth > camera["near"]) and np.all(np.linalg.norm(v, axis=1) < camera["far"])
    vertical = np.arctan2(v @ up, depth)
    horizontal = np.arctan2(v @ right, depth)
    half_h = math.atan(math.tan(fov / 2) * aspect)
    assert np.all(np.abs(vertical) <= fov / 2 + 1e-9), np.degrees(vertical)
    assert np.all(np.abs(horizontal) <= half_h + 1e-9), np.degrees(horizontal)
    return max(np.ptp(vertical), np.ptp(horizontal)) / fov


def hover_mission():
    """One quad hovering 2 m up over its spawn (the smallest mission there is)."""
    data = yaml.safe_load(MISSION.read_text())
    data["takeoff_alt_m"] = 2.0
    data["vehicles"] = [data["vehicles"][0] | {"spawn_ned_m": [0.0, 0.0, 0.0]}]
    vid = data["vehicles"][0]["id"]
    data["formations"] = {"one": {"slots_m": {vid: [0, 0, 0]}}}
    data["events"] = [{"type": "formation", "t_s": 0, "formation": "one"}]
    data["leader"] = {"type": "virtual", "waypoints": [{"t_s": 0, "ned_m": [0.0, 0.0, -2.0]}]}
    data["planner"]["leader_access"] = {vid: 1.0}
    data.pop("criteria", None)
    return parse_mission(yaml.safe_dump(data), "hover test mission")


def test_the_first_view_frames_a_2_m_hover_a_quad_mission_and_a_10_km_route():
    async def scenario(mission) -> tuple[float, float]:
        runner = MissionRunner(mission, RunOptions())  # the view depends on the mission only
        dashboard = Dashboard(runner, port=free_port())
        try:
            async with viewer(dashboard) as client:
                camera = client.camera
                distance_m = float(np.linalg.norm(np.subtract(camera["position"], camera["look_at"])))
                return frame_check(camera, enu_points(scene_extent_ned_m(runner))), distance_m
        finally:
            dashboard.stop()

    # The mission is the view's subject, not a speck in it.
    for mission in (load_mission(MISSION), zhu_route_mission()):
        filled, _ = asyncio.run(scenario(mission))
        assert filled > 0.5, filled
    # A 2 m hover: the view stands some metres off (a floor of 8 m across), not at a quad scene's.
    _, distance_m = asyncio.run(scenario(hover_mission()))
    assert 5.0 < distance_m < 20.0


def enu_points(ned: np.ndarray) -> np.ndarray:
    return np.array([enu(p) for p in ned])


def uplots(client) -> dict[str, dict]:
    return {g["props"]["title"]: g["props"] for g in client.gui.values() if g["type"] == "GuiUplotMessage"}


def test_plots_follow_the_trace_on_the_mission_clock():
    data = yaml.safe_load(MISSION.read_text())
    data.setdefault("criteria", {})["min_separation_m"] = 1.5
    runner, _ = make_runner(parse_mission(yaml.safe_dump(data), "plots test mission"))
    ids = runner.ids
    offset_ned_m = np.array([1.0, 0.0, 0.0])  # uav3 flies 1 m north of its slot

    def sample(t_s: float) -> None:
        targets = runner.timeline.targets_ned_m(t_s)
        pos = np.array([targets[vid] + (offset_ned_m if vid == "uav3" else 0.0) for vid in ids])
        vel = np.array([[k + 1.0, 0.0, 0.0] for k in range(len(ids))])
        runner.trace.add(t_s, pos, vel)
        runner.trace.solve_ms.append(2.5)
        runner.status.mission_time_s = t_s

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port())
        try:
            async with viewer(dashboard) as client:
                step_s = dashboard.plots.sample_s  # the charts keep a point every step_s (bounded)
                for k in range(11):
                    sample(step_s * k)
                dashboard.refresh()
                await client.until(lambda: len(uplots(client)["slot error (m)"]["data"][0]) > 0, "points")
                charts = uplots(client)
                assert set(charts) == {
                    "slot error (m)",
                    "closest pair distance (m)",
                    "planner solve time (ms)",
                    "speed (m/s)",
                }
                slot = charts["slot error (m)"]["data"]
                t = np.asarray(slot[0])
                assert len(t) == 11 and t[-1] == 10 * step_s
                np.testing.assert_allclose(slot[1 + ids.index("uav3")], 1.0, atol=1e-9)
                np.testing.assert_allclose(slot[1 + ids.index("uav1")], 0.0, atol=1e-9)
                pair = charts["closest pair distance (m)"]["data"]
                pos = np.array(runner.trace.truth_ned_m[-1])
                closest = min(np.linalg.norm(a - b) for a, b in itertools.combinations(pos, 2))
                assert abs(pair[1][-1] - closest) < 1e-9
                np.testing.assert_allclose(pair[2], 1.5)  # the min_separation_m line
                np.testing.assert_allclose(charts["planner solve time (ms)"]["data"][1], 2.5)
                speed = charts["speed (m/s)"]["data"]
                np.testing.assert_allclose([speed[1 + k][-1] for k in range(len(ids))], [1.0, 2.0, 3.0])
                # The mission goes on: the charts grow (at their bounded rate).
                for k in range(11, 21):
                    sample(step_s * k)
                await asyncio.sleep(0.6)
                dashboard.refresh()
                await client.until(lambda: len(uplots(client)["speed (m/s)"]["data"][0]) == 21, "more points")
                assert uplots(client)["speed (m/s)"]["scales"]["x"]["range"][1] >= 20 * step_s
        finally:
            dashboard.stop()

    asyncio.run(scenario())


def timeline_of(client) -> str:
    (bar,) = [h for h in client.htmls() if "mission-timeline" in h]
    return bar


def test_the_timeline_marks_every_event_and_names_the_current_one():
    runner, _ = make_runner(issue5_mission())
    duration_s = runner.mission.duration_s

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port())
        try:
            async with viewer(dashboard) as client:
                bar = timeline_of(client)
                ticks = re.findall(r'data-t-s="([\d.]+)" data-kind="([a-z-]+)"[^>]*left:([\d.]+)%', bar)
                assert [(float(t), kind) for t, kind, _ in ticks] == [
                    (0.0, "formation"),
                    (4.0, "pop-up"),
                    (6.0, "split"),
                    (20.0, "rejoin"),
                ]
                for t, _, left in ticks:
                    assert abs(float(left) - 100.0 * float(t) / duration_s) < 0.01
                assert (
                    "now: formation &#x27;triangle&#x27; (since 0 s); next: pop-up obstacle pole at 4 s"
                    in bar
                )
                runner.status.mission_time_s = 10.0
                dashboard.refresh()
                await client.until(lambda: 'data-now-s="10.0"' in timeline_of(client), "now at 10 s")
                bar = timeline_of(client)
                left = float(re.search(r'class="tl-now"[^>]*left:([\d.]+)%', bar).group(1))
                assert abs(left - 100.0 * 10.0 / duration_s) < 0.01
                assert (
                    "now: split into 2 groups (since 6 s); next: rejoin &#x27;triangle&#x27; at 20 s" in bar
                )
        finally:
            dashboard.stop()

    asyncio.run(scenario())


def test_commands_without_a_connected_vehicle_are_answered_not_queued():
    runner = MissionRunner(load_mission(MISSION), RunOptions())  # nothing heard from any vehicle

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port())
        try:
            async with viewer(dashboard) as client:
                await client.announce_camera()
                await client.click("Vehicle Land")
                await client.until(lambda: "Land: not sent: select a vehicle first" in answers(client), "ask")
                for label in ("Hold", "Land", "Return home"):
                    await client.click(label)
                    await client.until(
                        lambda label=label: any(f"**{label}** acts" in md for md in client.markdowns()), label
                    )
                    await client.click("Confirm")
                    await client.until(
                        lambda label=label: f"{label}: not sent: no vehicle is connected" in answers(client),
                        label,
                    )
                (dropdown,) = [u for u, g in client.gui.items() if g["type"] == "GuiDropdownMessage"]
                await client.send("GuiUpdateMessage", uuid=dropdown, updates={"value": "uav2"})
                await client.click("Vehicle Return")
                await client.until(
                    lambda: "uav2 Return: not sent: uav2 is not connected" in answers(client), "the answer"
                )
                assert not runner._land_now.is_set() and not runner.operator.held
        finally:
            dashboard.stop()

    asyncio.run(scenario())


def test_labels_stand_at_staggered_heights_and_can_be_hidden():
    runner, _ = make_runner()

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port())
        try:
            async with viewer(dashboard) as client:
                await client.announce_camera()
                assert all(client.scene[f"/fleet/{vid}/label"]["visible"] for vid in runner.ids)
                heights = {float(client.scene[f"/fleet/{vid}/label"]["position"][2]) for vid in runner.ids}
                assert len(heights) == 3  # neighbours' labels at different heights
                (box,) = [u for u, g in client.gui.items() if g["type"] == "GuiCheckboxMessage"]
                await client.send("GuiUpdateMessage", uuid=box, updates={"value": False})
                await client.until(
                    lambda: not any(client.scene[f"/fleet/{vid}/label"]["visible"] for vid in runner.ids),
                    "the labels hidden",
                )
        finally:
            dashboard.stop()

    asyncio.run(scenario())


def test_a_100_vehicle_fleet_gets_median_and_max_bands_and_starts_without_labels():
    mission = parse_mission(yaml.safe_dump(grid_mission(100)), "100 vehicles")
    runner = MissionRunner(mission, RunOptions())
    n = len(runner.ids)
    offsets_m = 0.01 * np.arange(n)  # vehicle k flies 0.01 k m north of its slot, at 0.02 k m/s

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port())
        try:
            async with viewer(dashboard) as client:
                assert not any(client.scene[f"/fleet/{vid}/label"]["visible"] for vid in runner.ids)
                for k in range(30):
                    t_s = k * dashboard.plots.sample_s
                    targets = runner.timeline.targets_ned_m(t_s)
                    pos = np.array([targets[vid] for vid in runner.ids]) + np.outer(
                        offsets_m, (1.0, 0.0, 0.0)
                    )
                    vel = np.outer(2.0 * offsets_m, (1.0, 0.0, 0.0))
                    runner.trace.add(t_s, pos, vel)
                dashboard.refresh()
                await client.until(lambda: len(uplots(client)["speed (m/s)"]["data"][0]) == 30, "30 points")
                for title, scale in (("slot error (m)", 1.0), ("speed (m/s)", 2.0)):
                    chart = uplots(client)[title]
                    x, median, top = chart["data"]  # one median and one max line, not 100 lines
                    assert [s["label"] for s in chart["series"]] == ["mission time (s)", "median", "max"]
                    assert chart["bands"] == [{"series": [2, 1], "fill": "rgba(214, 39, 40, 0.15)"}]
                    np.testing.assert_allclose(median, scale * np.median(offsets_m), atol=1e-9)
                    np.testing.assert_allclose(top, scale * offsets_m.max(), atol=1e-9)
        finally:
            dashboard.stop()

    asyncio.run(scenario())
