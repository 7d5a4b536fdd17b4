"""The viser dashboard, seen the way a browser sees it: HTTP for the page, then viser's websocket
protocol. Fast: the fleet is fed real pymavlink messages in-process, no SITL processes."""

from __future__ import annotations

import asyncio
import contextlib
import html
import math
import re
import socket
import time
import urllib.request
from pathlib import Path

import msgspec
import numpy as np
import pytest
import viser
import websockets
import yaml
import zstandard

from gcs.mission.loader import load_mission, parse_mission
from gcs.obstacles import Prism
from gcs.planners.base import PlannerStepInfo
from gcs.runner import MissionRunner, RunOptions
from gcs.web.dashboard import DART_VERTICES_M, PLANE_VERTICES_M, Dashboard, prism_mesh_enu
from mavproto.codec import MAV, new_mavlink
from mavproto.modes import FlightMode, px4_custom_mode
from vehicles.frames import ned_to_geodetic, rotation_matrix_from_quat

MISSION = Path(__file__).resolve().parents[1] / "mission_files" / "liao2014_reconfiguration.yaml"
SENSOR_GPS = 32
TIMEOUT_S = 10.0

# vehicle id -> (mode, armed, landed state, GPS ok, shared-frame NED position, yaw)
FLEET = {
    "uav1": (FlightMode.OFFBOARD, True, MAV.MAV_LANDED_STATE_IN_AIR, True, (3.0, 4.0, -5.0), 0.0),
    "uav2": (FlightMode.HOLD, True, MAV.MAV_LANDED_STATE_TAKEOFF, True, (-4.0, 3.0, -2.5), math.pi / 2),
    "uav3": (FlightMode.POSCTL, False, MAV.MAV_LANDED_STATE_ON_GROUND, False, (2.0, -12.0, 0.0), -0.7),
}
MODE_NAMES = {FlightMode.OFFBOARD: "OFFBOARD", FlightMode.HOLD: "AUTO.LOITER", FlightMode.POSCTL: "POSCTL"}


class ManualClock:
    """Stands in for the GCS clock so heartbeat ages are exact."""

    def __init__(self) -> None:
        self.t_s = 100.0

    def now_s(self) -> float:
        return self.t_s


class Feeder:
    """Encodes MAVLink 2 like each vehicle would and folds the decoded messages into the fleet."""

    def __init__(self, runner: MissionRunner) -> None:
        self.runner = runner
        self.mavs = {vid: new_mavlink(k + 1, 1) for k, vid in enumerate(runner.ids)}

    def send(self, vid: str, msg) -> None:
        mav = self.mavs[vid]
        decoded = mav.decode(bytearray(msg.pack(mav)))  # bytearray: decode() appends the CRC extra
        self.runner.fleet.update(vid, decoded, self.runner.clock.now_s())

    def heartbeat(self, vid: str) -> None:
        mode, armed = FLEET[vid][:2]
        base = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        msg = self.mavs[vid].heartbeat_encode(
            MAV.MAV_TYPE_QUADROTOR, MAV.MAV_AUTOPILOT_PX4, base, px4_custom_mode(mode), MAV.MAV_STATE_ACTIVE
        )
        self.send(vid, msg)

    def boot(self, vid: str) -> None:
        """Everything a vehicle says at first: heartbeat, home (its spawn), health, landed state."""
        mav, runner = self.mavs[vid], self.runner
        _, _, landed, gps_ok, _, _ = FLEET[vid]
        self.heartbeat(vid)
        spawn = runner.mission.vehicles[runner.ids.index(vid)].spawn_ned_m
        home = ned_to_geodetic(spawn, runner.mission.origin.geo_point())
        lat, lon, alt = round(home.lat_deg * 1e7), round(home.lon_deg * 1e7), round(home.alt_m * 1e3)
        self.send(vid, mav.home_position_encode(lat, lon, alt, 0, 0, 0, (1, 0, 0, 0), 0, 0, 0))
        health = SENSOR_GPS if gps_ok else 0
        status = mav.sys_status_encode(SENSOR_GPS, SENSOR_GPS, health, 100, 12000, -1, 90, 0, 0, 0, 0, 0, 0)
        self.send(vid, status)
        self.send(vid, mav.extended_sys_state_encode(MAV.MAV_VTOL_STATE_MC, landed))

    def pose(self, vid: str, position_ned_m, yaw_rad: float) -> None:
        """LOCAL_POSITION_NED is relative to the vehicle's home: subtract the fleet's home offset."""
        v, mav = self.runner.fleet[vid], self.mavs[vid]
        boot_ms = int(self.runner.clock.now_s() * 1e3)
        x, y, z = np.asarray(position_ned_m, dtype=float) - v.home_offset_ned_m
        self.send(vid, mav.local_position_ned_encode(boot_ms, x, y, z, 0.0, 0.0, 0.0))
        self.send(vid, mav.attitude_encode(boot_ms, 0.0, 0.0, yaw_rad, 0.0, 0.0, 0.0))


def make_runner(mission=None) -> tuple[MissionRunner, Feeder]:
    runner = MissionRunner(mission or load_mission(MISSION), RunOptions())
    runner.clock = ManualClock()
    feeder = Feeder(runner)
    for vid, (*_, position_ned_m, yaw_rad) in FLEET.items():
        feeder.boot(vid)
        feeder.pose(vid, position_ned_m, yaw_rad)
    feeder.send("uav2", feeder.mavs["uav2"].statustext_encode(MAV.MAV_SEVERITY_WARNING, b"Takeoff detected"))
    return runner, feeder


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_of(url: str) -> int:
    return int(url.rsplit(":", 1)[1])


def can_listen(port: int) -> bool:
    """Whether a new server could bind the port (SO_REUSEADDR, as asyncio servers set it)."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
            s.listen()
        except OSError:
            return False
        return True


def enu(position_ned_m) -> np.ndarray:
    """Written out here, independently of vehicles.frames: ENU = (east, north, up)."""
    n, e, d = position_ned_m
    return np.array([e, n, -d])


# ---------------------------------------------------------------------------------------------
# A headless viser client. Server -> client frames (viser/infra/_infra.py, _message_producer):
#   [8 B msgpack length][8 B compressed length][zstd(msgpack)][pad to 8][binary buffers, 8-aligned]
# where numpy arrays in the msgpack are placeholders {"__binary_index": i, "dtype": ...}.
# Client -> server frames are plain msgpack of {"type": MessageClassName, **fields}.


CAMERA = {
    "wxyz": (1.0, 0.0, 0.0, 0.0),
    "position": (0.0, 0.0, 30.0),
    "fov": 1.0,
    "near": 0.01,
    "far": 1000.0,
    "image_height": 600,
    "image_width": 800,
    "look_at": (0.0, 0.0, 0.0),
    "up_direction": (0.0, 0.0, 1.0),
}


def decode_frame(data: bytes) -> list[dict]:
    inner_len = int.from_bytes(data[:8], "little")
    compressed_len = int.from_bytes(data[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[16 : 16 + compressed_len], max_output_size=inner_len)
    payload = msgspec.msgpack.decode(inner)
    buffers, offset = [], 16 + compressed_len
    for length in payload["binaryBufferLengths"]:
        offset += -offset % 8
        buffers.append(data[offset : offset + length])
        offset += length

    def resolve(value):
        if isinstance(value, dict):
            if "__binary_index" in value and "dtype" in value:
                return np.frombuffer(buffers[value["__binary_index"]], dtype=value["dtype"])
            return {k: resolve(v) for k, v in value.items()}
        if isinstance(value, list):
            return [resolve(v) for v in value]
        return value

    return [resolve(m) for m in payload["messages"]]


class HeadlessClient:
    """Applies what the server sends to a scene tree and a GUI, like the browser does."""

    def __init__(self, ws) -> None:
        self.ws = ws
        self.scene: dict[str, dict] = {}
        self.gui: dict[str, dict] = {}
        self.camera: dict[str, object] = {}  # the initial view the server asks for (position, far, ...)
        self.replayed = False

    def node(self, name: str) -> dict:
        # The root "" exists without a create message (viser orients it for +z up).
        blank = {"type": None, "props": {}, "position": np.zeros(3), "wxyz": np.array([1.0, 0, 0, 0])}
        return self.scene.setdefault(name, {**blank, "visible": True})

    def apply(self, m: dict) -> None:
        kind = m["type"]
        if kind == "ReplayDoneMessage":
            self.replayed = True
        elif kind == "SetPositionMessage":
            self.node(m["name"])["position"] = np.array(m["position"])
        elif kind == "SetOrientationMessage":
            self.node(m["name"])["wxyz"] = np.array(m["wxyz"])
        elif kind == "SetSceneNodeVisibilityMessage":
            self.node(m["name"])["visible"] = m["visible"]
        elif kind == "SceneNodeUpdateMessage":
            self.node(m["name"])["props"].update(m["updates"])
        elif kind == "RemoveSceneNodeMessage":
            self.scene.pop(m["name"], None)
        elif kind == "GuiUpdateMessage":
            node = self.gui[m["uuid"]]
            for key, value in m["updates"].items():
                (node["props"] if key in node["props"] else node)[key] = value
        elif kind == "GuiRemoveMessage":
            self.gui.pop(m["uuid"], None)
        elif kind.startswith("SetCamera") and m.get("initial"):
            self.camera.update({k: v for k, v in m.items() if k not in ("type", "initial")})
        elif "props" in m and "name" in m:
            self.node(m["name"]).update(m)
        elif "props" in m and "uuid" in m:
            self.gui[m["uuid"]] = m

    async def until(self, predicate, what: str, timeout_s: float = TIMEOUT_S) -> None:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AssertionError(f"the dashboard never showed {what}")
            try:  # look again at least every 0.2 s (the predicate may watch the runner)
                data = await asyncio.wait_for(self.ws.recv(), min(remaining, 0.2))
            except TimeoutError:
                continue
            for m in decode_frame(data):
                self.apply(m)

    async def send(self, kind: str, **fields) -> None:
        await self.ws.send(msgspec.msgpack.encode({"type": kind, **fields}))

    async def announce_camera(self) -> None:
        """viser counts a client as connected (and runs GUI callbacks for it) after its first camera."""
        await self.send("ViewerCameraMessage", **CAMERA)

    async def click(self, label: str) -> None:
        (uuid,) = [
            u for u, g in self.gui.items() if g["type"] == "GuiButtonMessage" and g["props"]["label"] == label
        ]
        await self.send("GuiUpdateMessage", uuid=uuid, updates={"value": True})

    def markdowns(self) -> list[str]:
        return [g["props"]["_markdown"] for g in self.gui.values() if g["type"] == "GuiMarkdownMessage"]

    def htmls(self) -> list[str]:
        return [g["props"]["content"] for g in self.gui.values() if g["type"] == "GuiHtmlMessage"]

    def table_row(self, vid: str) -> str:
        """The vehicle's row of the table (an HTML table in a scrolling box), as "| a | b | ... |"."""
        rows = [
            m.group(1)
            for h in self.htmls()
            for m in re.finditer(rf'<tr data-vehicle="{re.escape(vid)}">(.*?)</tr>', h)
        ]
        assert len(rows) == 1, f"expected one table row for {vid}, got {rows}"
        cells = [html.unescape(c) for c in re.findall(r"<td>(.*?)</td>", rows[0])]
        return "| " + " | ".join(cells) + " |"


def own_origin(dashboard: Dashboard) -> str:
    """The Origin a browser showing the dashboard's page sends."""
    return dashboard.url.split("/")[0] + "//" + dashboard.url.split("/")[2]


def connect(url: str, origin: str | None, **kwargs):
    return websockets.connect(
        url, subprotocols=["viser-v" + viser.__version__], max_size=None, origin=origin, **kwargs
    )


@contextlib.asynccontextmanager
async def viewer(dashboard: Dashboard):
    """A connected client that has received the replay. It is closed before the test stops the
    server: both ends run in the test's thread, so an open socket would stall the close handshake."""
    url = dashboard.url.replace("http://", "ws://")
    async with connect(url, origin=own_origin(dashboard)) as ws:
        client = HeadlessClient(ws)
        await client.until(lambda: client.replayed, "the end of its replay")
        yield client


@pytest.fixture
def fleet():
    return make_runner()


# ---------------------------------------------------------------------------------------------


def test_serves_the_page_on_the_port_it_bound_and_stop_frees_it(fleet):
    runner, _ = fleet
    asked = free_port()
    with socket.socket() as squatter:  # the asked port is taken: viser moves on, url must say where
        squatter.bind(("127.0.0.1", asked))
        squatter.listen()
        dashboard = Dashboard(runner, port=asked)
    try:
        port = port_of(dashboard.url)
        assert dashboard.url.startswith("http://127.0.0.1:") and port != asked
        with urllib.request.urlopen(dashboard.url, timeout=TIMEOUT_S) as response:
            assert response.status == 200
            assert "text/html" in response.headers["Content-Type"]
            assert b"<html" in response.read().lower()
        assert not can_listen(port)
    finally:
        dashboard.stop()
    assert can_listen(port)
    assert not dashboard._thread.is_alive()


def test_scene_and_panel_show_the_fleet(fleet):
    runner, feeder = fleet

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port())
        try:
            # A short flight for the trail: uav1 moves east 1 m per simulated second.
            for k in range(1, 4):
                runner.clock.t_s += 1.0
                for vid in FLEET:
                    feeder.heartbeat(vid)
                feeder.pose("uav1", (3.0, 4.0 + k, -5.0), 0.0)
                dashboard.refresh()
            runner.status.phase = "formation"
            runner.status.mission_time_s = 30.0
            dashboard.refresh()
            async with viewer(dashboard) as client:
                await client.until(lambda: any("formation" in md for md in client.markdowns()), "the phase")
                check_scene(client, runner)
                check_panel(client)
        finally:
            dashboard.stop()

    asyncio.run(scenario())


def check_scene(client: HeadlessClient, runner: MissionRunner) -> None:
    scene = client.scene
    for vid, (*_, yaw_rad) in FLEET.items():
        node = scene[f"/fleet/{vid}"]
        estimate_ned_m = runner.fleet[vid].position_ned_m
        np.testing.assert_allclose(node["position"], enu(estimate_ned_m), atol=1e-3)
        assert node["visible"]
        # The body's nose (+x) points along the heading: NED (cos yaw, sin yaw, 0).
        nose_enu = rotation_matrix_from_quat(scene[f"/fleet/{vid}/body"]["wxyz"]) @ (1.0, 0.0, 0.0)
        np.testing.assert_allclose(nose_enu, enu((math.cos(yaw_rad), math.sin(yaw_rad), 0.0)), atol=1e-6)
        assert scene[f"/fleet/{vid}/label"]["props"]["text"] == vid
    np.testing.assert_allclose(runner.fleet["uav1"].position_ned_m, (3.0, 7.0, -5.0), atol=0.02)

    # uav1's trail runs through the four positions it reported; the others have one point.
    trail = scene["/trails/uav1"]
    segments = np.asarray(trail["props"]["points"]).reshape(-1, 2, 3)
    assert trail["visible"] and len(segments) == 3
    np.testing.assert_allclose(segments[:, 1, 0] - segments[:, 0, 0], 1.0, atol=1e-3)  # 1 m east each
    np.testing.assert_allclose(segments[-1, 1], enu(runner.fleet["uav1"].position_ned_m), atol=1e-3)
    assert not scene["/trails/uav2"]["visible"]

    waypoints = [w.ned_m for w in runner.mission.leader.waypoints]
    path = np.asarray(scene["/leader/path"]["props"]["points"]).reshape(-1, 2, 3)
    np.testing.assert_allclose(path[:, 0], [enu(w) for w in waypoints[:-1]], atol=1e-3)
    np.testing.assert_allclose(path[:, 1], [enu(w) for w in waypoints[1:]], atol=1e-3)
    leader_ned_m = runner.timeline.leader_position_ned_m(30.0)
    np.testing.assert_allclose(scene["/leader/position"]["position"], enu(leader_ned_m), atol=1e-3)

    targets = runner.timeline.targets_ned_m(30.0)
    colors = set()
    for vid, target_ned_m in targets.items():
        slot = scene[f"/slots/{vid}"]
        np.testing.assert_allclose(slot["position"], enu(target_ned_m), atol=1e-3)
        colors.add(tuple(slot["props"]["color"]))
        assert tuple(slot["props"]["color"]) == tuple(scene[f"/fleet/{vid}/body"]["props"]["color"])
    assert len(colors) == len(targets)
    assert any(node["type"] == "GridMessage" for node in scene.values())


def check_panel(client: HeadlessClient) -> None:
    labels = {g["props"]["label"] for g in client.gui.values() if g["type"] == "GuiButtonMessage"}
    assert {"Arm", "Take off", "Start", "Hold", "Resume", "Land", "Return home"} <= labels
    assert {"Vehicle Hold", "Vehicle Land", "Vehicle Return"} <= labels
    text = "\n".join(client.markdowns())
    assert "formation" in text and "30.0 s" in text
    for vid, (mode, armed, landed, gps_ok, _, _) in FLEET.items():
        cells = [c.strip() for c in client.table_row(vid).strip("|").split("|")]
        assert cells[1] == MODE_NAMES[mode]
        assert cells[2] == ("yes" if armed else "no")
        assert cells[3].startswith("ok")
        assert cells[4] == {1: "on ground", 2: "in air", 3: "taking off"}[landed]
        assert cells[5] == ("ok" if gps_ok else "no")
    assert "uav2 WARN: Takeoff detected" in text


def answers(client: HeadlessClient) -> str:
    return "\n".join(md for md in client.markdowns() if "no command yet" in md or "```" in md)


def test_fleet_buttons_ask_for_confirmation_then_reach_the_runner_loop(fleet):
    runner, _ = fleet
    runner.options.operator = True  # the run waits for the operator's Arm, Take off, Start
    events = {
        "Arm": runner._operator_go["arm"],
        "Take off": runner._operator_go["takeoff"],
        "Start": runner._operator_go["start"],
        "Land": runner._land_now,
    }

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port())  # created inside this loop, like gcs run
        try:
            async with viewer(dashboard) as client:
                await client.announce_camera()
                await client.click("Land")  # asked, then cancelled: nothing is sent
                await client.until(
                    lambda: any("Confirm to send" in md for md in client.markdowns()), "the ask"
                )
                await client.click("Cancel")
                await asyncio.sleep(0.3)
                assert not runner._land_now.is_set()
                for label, event in events.items():
                    assert not event.is_set()
                    await client.click(label)
                    await client.until(
                        lambda label=label: any(
                            f"**{label}** acts on all 3" in md for md in client.markdowns()
                        ),
                        f"the confirmation asked for {label}",
                    )
                    await asyncio.sleep(0.3)
                    assert not event.is_set()  # a fleet-wide command waits for Confirm
                    await client.click("Confirm")
                    await asyncio.wait_for(event.wait(), TIMEOUT_S)
                # Twice in a row: answered in the panel, not sent again.
                await client.click("Arm")
                await client.click("Confirm")
                await client.until(
                    lambda: "Arm: not sent: requested already" in answers(client), "the answer"
                )
        finally:
            dashboard.stop()

    asyncio.run(scenario())


def test_without_a_loop_buttons_act_directly(fleet):
    runner, _ = fleet
    dashboard = Dashboard(runner, port=free_port())  # no running loop here: nothing to hand over to

    async def press_land() -> None:
        async with viewer(dashboard) as client:
            await client.announce_camera()
            await client.click("Land")
            await client.until(lambda: any("Confirm to send" in md for md in client.markdowns()), "the ask")
            await client.click("Confirm")
            deadline = time.monotonic() + TIMEOUT_S
            while not runner._land_now.is_set() and time.monotonic() < deadline:
                await asyncio.sleep(0.01)

    try:
        asyncio.run(press_land())
        assert runner._land_now.is_set()
    finally:
        dashboard.stop()


def test_table_shows_a_lost_link(fleet):
    runner, feeder = fleet

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port())
        try:
            async with viewer(dashboard) as client:
                assert client.table_row("uav2").split("|")[4].strip().startswith("ok")
                runner.clock.t_s += 3.5  # only uav1 and uav3 keep talking
                feeder.heartbeat("uav1")
                feeder.heartbeat("uav3")
                dashboard.refresh()
                await client.until(lambda: "lost" in client.table_row("uav2"), "uav2's link as lost")
                assert "lost (3.5 s)" in client.table_row("uav2")
                assert "lost" not in client.table_row("uav1") + client.table_row("uav3")
        finally:
            dashboard.stop()

    asyncio.run(scenario())


# ---------------------------------------------------------------------------------------------
# Issue 5: predicted trajectories, obstacles and groups. The same fleet, flying the Liao mission
# turned into a Zhao 2012 ch. 4 one: uav2 leads (a vehicle leader), an obstacle known a priori,
# a sensed pop-up, and a split of {uav1 leading uav2} and {uav3 alone} from SPLIT_S to REJOIN_S.

SPLIT_S, REJOIN_S, POP_UP_S = 6.0, 20.0, 4.0
TARGET_A_NED_M, TARGET_B_NED_M = (50.0, 0.0, -5.0), (50.0, -15.0, -5.0)
# North of everything in the Liao mission (waypoints and spawns end at 14 m north): the grid
# must grow to cover it.
TOWER_NE_M = ((40.0, -3.0), (44.0, -3.0), (42.0, 1.5))  # area 9 m^2


def issue5_mission():
    data = yaml.safe_load(MISSION.read_text())
    data["planner"] = {"type": "mmpc"}
    data["leader"] = {
        "type": "vehicle",
        "vehicle": "uav2",
        "waypoints": [{"t_s": 0, "ned_m": [0.0, 0.0, -5.0]}, {"t_s": 3, "ned_m": [-20.0, 5.0, -5.0]}],
    }
    data["events"] = [
        {"type": "formation", "t_s": 0, "formation": "triangle"},
        {
            "type": "split",
            "t_s": SPLIT_S,
            "groups": [
                {
                    "leader": "uav1",
                    "target_ned_m": list(TARGET_A_NED_M),
                    "slots_m": {"uav1": [0, 0, 0], "uav2": [-2, 2, 0]},
                },
                {"leader": "uav3", "target_ned_m": list(TARGET_B_NED_M), "slots_m": {"uav3": [0, 0, 0]}},
            ],
        },
        {"type": "rejoin", "t_s": REJOIN_S, "formation": "triangle"},
    ]
    data["obstacles"] = [
        {
            "id": "tower",
            "type": "prism",
            "vertices_ne_m": [list(v) for v in TOWER_NE_M],
            "alt_range_m": [0, 30],
        },
        {
            "id": "pole",
            "type": "cylinder",
            "center_ne_m": [12.0, 0.0],
            "radius_m": 0.4,
            "alt_range_m": [0, 8],
            "appears_s": POP_UP_S,
            "sensed": True,
            "margin_m": 0.2,
        },
    ]
    return parse_mission(yaml.safe_dump(data), "issue5 test mission")


def issue5_runner() -> tuple[MissionRunner, Feeder]:
    return make_runner(issue5_mission())


def mesh_of(node: dict) -> tuple[np.ndarray, np.ndarray]:
    return (
        np.asarray(node["props"]["vertices"]).reshape(-1, 3),
        np.asarray(node["props"]["faces"]).reshape(-1, 3).astype(int),
    )


def check_closed_outward_mesh(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Every edge shared by exactly two faces walking it in opposite directions (watertight and
    consistently wound); returns the enclosed volume (divergence theorem), > 0 iff wound outward."""
    edges = [(int(f[i]), int(f[(i + 1) % 3])) for f in faces for i in range(3)]
    assert len(set(edges)) == len(edges)
    assert all((b, a) in set(edges) for a, b in edges)
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    return float(np.sum(np.einsum("ij,ij->i", a, np.cross(b, c))) / 6.0)


def test_prism_mesh_is_closed_and_outward_for_either_winding():
    triangle_ne_m = np.array([[40.0, -3.0], [44.0, -3.0], [42.0, 1.5]])  # area 9 m^2
    for footprint in (triangle_ne_m, triangle_ne_m[::-1]):
        vertices, faces = prism_mesh_enu(footprint, -2.0, 8.0)
        assert vertices.shape == (6, 3) and faces.shape == (8, 3)
        assert check_closed_outward_mesh(vertices.astype(float), faces.astype(int)) == pytest.approx(90.0)
        # ENU: x = east, y = north, z = altitude.
        assert {tuple(v) for v in vertices[:, :2].tolist()} == {(-3.0, 40.0), (-3.0, 44.0), (1.5, 42.0)}
        assert sorted(set(vertices[:, 2].tolist())) == [-2.0, 8.0]
    for bad in (
        (triangle_ne_m, 5.0, 5.0),
        (triangle_ne_m[:2], 0.0, 1.0),
        ([[0, 0], [1, 0], [0, math.nan]], 0, 1),
    ):
        with pytest.raises(ValueError):
            prism_mesh_enu(*bad)


def test_obstacles_are_extruded_meshes_and_a_pop_up_appears_at_its_time():
    runner, _ = issue5_runner()
    tower = Prism(np.array(TOWER_NE_M), 0.0, 30.0)

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port())
        try:
            async with viewer(dashboard) as client:
                scene = client.scene
                assert scene["/obstacles/tower"]["visible"] and not scene["/obstacles/pole"]["visible"]

                vertices, faces = mesh_of(scene["/obstacles/tower/solid"])
                tower_enu = {tuple(enu((n, e, 0.0))[:2]) for n, e in TOWER_NE_M}
                assert {tuple(v) for v in vertices[:, :2].tolist()} == tower_enu
                assert sorted(set(vertices[:, 2].tolist())) == [0.0, 30.0]
                assert check_closed_outward_mesh(vertices, faces) == pytest.approx(9.0 * 30.0, rel=1e-5)
                assert 0.0 < scene["/obstacles/tower/solid"]["props"]["opacity"] < 1.0

                vertices, faces = mesh_of(scene["/obstacles/pole/solid"])
                radii = np.hypot(vertices[:, 0] - 0.0, vertices[:, 1] - 12.0)  # centre: 12 m north
                np.testing.assert_allclose(radii, 0.4, rtol=1e-5)
                volume = check_closed_outward_mesh(vertices, faces)
                assert volume == pytest.approx(math.pi * 0.4**2 * 8.0, rel=0.01)  # a 32-gon
                sensed_color = scene["/obstacles/pole/solid"]["props"]["color"]
                assert tuple(sensed_color) != tuple(scene["/obstacles/tower/solid"]["props"]["color"])
                assert "pop-up at 4 s" in scene["/obstacles/pole/label"]["props"]["text"]

                # The planners' margin: a loop at the grown bottom and top, 0.3 m out of every face.
                loops = np.asarray(scene["/obstacles/tower/margin"]["props"]["points"]).reshape(-1, 3)
                assert sorted(set(np.round(loops[:, 2].astype(float), 4).tolist())) == [-0.3, 30.3]
                distances = [tower.horizontal_distance_m((p[1], p[0], -p[2])) for p in loops]
                assert min(distances) >= 0.3 - 1e-6

                (grid,) = [node for node in scene.values() if node["type"] == "GridMessage"]
                north_max = grid["position"][1] + grid["props"]["height"] / 2
                assert north_max >= 44.0

                runner.status.mission_time_s = POP_UP_S
                dashboard.refresh()
                await client.until(lambda: scene["/obstacles/pole"]["visible"], "the pop-up obstacle")
                assert scene["/obstacles/tower"]["visible"]
        finally:
            dashboard.stop()

    asyncio.run(scenario())


def test_a_pop_up_stays_hidden_before_its_time():
    runner, _ = issue5_runner()
    runner.status.mission_time_s = POP_UP_S - 0.1

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port())
        try:
            async with viewer(dashboard) as client:
                assert not client.scene["/obstacles/pole"]["visible"]
                runner.status.mission_time_s = POP_UP_S
                dashboard.refresh()
                await client.until(lambda: client.scene["/obstacles/pole"]["visible"], "the pop-up obstacle")
        finally:
            dashboard.stop()

    asyncio.run(scenario())


def test_predicted_paths_follow_the_planner():
    runner, _ = issue5_runner()
    steps = np.arange(6)[:, None] * 0.5
    plan1 = np.array([3.0, 4.0, -5.0]) + steps * np.array([1.0, 0.5, 0.0])
    plan2 = np.array([-4.0, 3.0, -2.5]) + steps * np.array([0.0, 0.0, -0.4])

    def segments_of(client, vid) -> np.ndarray:
        return np.asarray(client.scene[f"/plans/{vid}"]["props"]["points"]).reshape(-1, 2, 3)

    def plan_cell(client, vid) -> str:
        return client.table_row(vid).strip("|").split("|")[6].strip()

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port())
        try:
            async with viewer(dashboard) as client:
                assert runner.planner_info is None  # before the planner's first step
                assert not any(client.scene[f"/plans/{vid}"]["visible"] for vid in FLEET)
                assert plan_cell(client, "uav1") == "-"

                runner.planner_info = PlannerStepInfo(
                    solve_ms=0.8,
                    predicted_ned_m={"uav1": plan1, "uav2": plan2},
                    fallbacks={"uav2": "previous_plan"},
                )
                dashboard.refresh()
                await client.until(lambda: client.scene["/plans/uav1"]["visible"], "uav1's plan")
                for vid, plan in (("uav1", plan1), ("uav2", plan2)):
                    segments = segments_of(client, vid)
                    np.testing.assert_allclose(segments[:, 0], [enu(p) for p in plan[:-1]], atol=1e-5)
                    np.testing.assert_allclose(segments[:, 1], [enu(p) for p in plan[1:]], atol=1e-5)
                assert not client.scene["/plans/uav3"]["visible"]
                assert plan_cell(client, "uav2") == "previous_plan" and plan_cell(client, "uav1") == "ok"
                assert any("0.80 ms" in md for md in client.markdowns())

                # The next step: a longer plan for uav1, a NaN row in uav2's (dropped), uav3 holds.
                longer = np.vstack([plan1 + 1.0, plan1[-1] + 2.0])
                broken = plan2.copy()
                broken[2] = math.nan
                runner.planner_info = PlannerStepInfo(
                    solve_ms=1.1,
                    predicted_ned_m={"uav1": longer, "uav2": broken, "uav3": np.array([[2.0, -12.0, -5.0]])},
                    fallbacks={"uav3": "hold"},
                )
                dashboard.refresh()
                await client.until(lambda: len(segments_of(client, "uav1")) == 6, "uav1's new plan")
                np.testing.assert_allclose(
                    segments_of(client, "uav1")[-1, 1], enu(plan1[-1] + 2.0), atol=1e-5
                )
                uav2 = segments_of(client, "uav2")
                assert len(uav2) == 4 and np.all(np.isfinite(uav2))
                np.testing.assert_allclose(uav2[1], [enu(plan2[1]), enu(plan2[3])], atol=1e-5)
                assert not client.scene["/plans/uav3"]["visible"]  # one point is no path
                assert plan_cell(client, "uav3") == "hold" and plan_cell(client, "uav2") == "ok"

                # A planner's malformed prediction (N-E only) hides that plan, the rest stay.
                runner.planner_info = PlannerStepInfo(predicted_ned_m={"uav1": plan1[:, :2], "uav2": plan2})
                dashboard.refresh()
                await client.until(lambda: not client.scene["/plans/uav1"]["visible"], "uav1's plan hidden")
                assert client.scene["/plans/uav2"]["visible"] and len(segments_of(client, "uav2")) == 5
        finally:
            dashboard.stop()

    asyncio.run(scenario())


def test_groups_after_a_split_recolour_the_fleet_and_mark_their_targets():
    runner, _ = issue5_runner()
    runner.planner_info = PlannerStepInfo(
        predicted_ned_m={vid: np.zeros((3, 3)) + k for k, vid in enumerate(FLEET)}
    )

    def color(client, name: str, key: str = "color") -> tuple:
        return tuple(np.asarray(client.scene[name]["props"][key]).tolist())

    def colors(client, vid: str) -> set:
        names = (f"/fleet/{vid}/body", f"/slots/{vid}")
        return {color(client, n) for n in names} | {color(client, f"/plans/{vid}", "colors")}

    def groups_line(client) -> str:
        (line,) = [ln for md in client.markdowns() for ln in md.split("  \n") if ln.startswith("**Groups")]
        return line

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port())
        try:
            async with viewer(dashboard) as client:
                own = {vid: colors(client, vid) for vid in FLEET}
                assert all(len(c) == 1 for c in own.values()) and len(set.union(*own.values())) == 3
                assert groups_line(client) == "**Groups (1):** uav2: uav1, uav2, uav3"
                assert client.scene["/groups/0"]["visible"] and not client.scene["/groups/1"]["visible"]
                assert client.scene["/groups/0/label"]["props"]["text"] == "group 1 target (uav2)"
                assert client.scene["/leader/position/label"]["props"]["text"] == "uav2 target"

                runner.status.mission_time_s = 10.0
                dashboard.refresh()
                await client.until(lambda: "(2)" in groups_line(client), "the split")
                assert groups_line(client) == "**Groups (2):** uav1: uav1, uav2; uav3: uav3"
                split = {vid: colors(client, vid) for vid in FLEET}
                assert all(len(c) == 1 for c in split.values())
                assert split["uav1"] == split["uav2"] != split["uav3"]
                assert split["uav1"] != own["uav1"] or split["uav3"] != own["uav3"]
                trail = color(client, "/trails/uav2", "colors")
                assert {trail} == split["uav2"]
                for k, (leader, target) in enumerate((("uav1", TARGET_A_NED_M), ("uav3", TARGET_B_NED_M))):
                    marker = client.scene[f"/groups/{k}"]
                    assert marker["visible"]
                    np.testing.assert_allclose(marker["position"], enu(target), atol=1e-5)
                    assert (
                        client.scene[f"/groups/{k}/label"]["props"]["text"]
                        == f"group {k + 1} target ({leader})"
                    )
                assert not client.scene["/groups/2"]["visible"]
                # uav2 flies its slot in uav1's group: 2 m behind and 2 m right of uav1's target.
                np.testing.assert_allclose(
                    client.scene["/slots/uav2"]["position"], enu((48.0, 2.0, -5.0)), atol=1e-5
                )

                runner.status.mission_time_s = REJOIN_S
                dashboard.refresh()
                await client.until(lambda: "(1)" in groups_line(client), "the re-join")
                assert {vid: colors(client, vid) for vid in FLEET} == own
                assert not client.scene["/groups/1"]["visible"]
                leader_ned_m = runner.timeline.leader_position_ned_m(REJOIN_S)
                np.testing.assert_allclose(
                    client.scene["/groups/0"]["position"], enu(leader_ned_m), atol=1e-5
                )
        finally:
            dashboard.stop()

    asyncio.run(scenario())


# ---------------------------------------------------------------------------------------------
# A plane fleet on a 10 km route (Zhu 2017's waypoints A, B, C): plane glyphs, a scene to scale


def zhu_route_mission():
    """Three 6-DOF planes (uav1 leads) over Zhu 2017's route A(0, 0, 100) B(9600, 6400, 500)
    C(0, 6400, 400), flown here by pair_mpc (any planner that flies planes draws the same): the
    leader's headings are the legs' courses at 39 m/s (A-B 11.5 km in 296 s, B-C 9.6 km)."""
    data = yaml.safe_load((MISSION.parent / "zhao_ch3_heading_step.yaml").read_text())
    data["takeoff_alt_m"] = 100.0
    data["duration_s"] = 540.0
    data["vehicles"] = [
        {"id": vid, "type": "plane", "plane_model": "6dof", "spawn_ned_m": spawn}
        for vid, spawn in (
            ("uav1", [0.0, 0.0, 0.0]),
            ("uav2", [-40.0, -40.0, 0.0]),
            ("uav3", [-40.0, 40.0, 0.0]),
        )
    ]
    data["formations"] = {
        "vee": {"slots_m": {"uav1": [0, 0, 0], "uav2": [-40, -40, 0], "uav3": [-40, 40, 0]}}
    }
    data["events"] = [{"type": "formation", "t_s": 0, "formation": "vee"}]
    data["leader"] = {
        "type": "vehicle",
        "vehicle": "uav1",
        "waypoints": [
            {"t_s": 0, "ned_m": [0.0, 0.0, -100.0]},
            {"t_s": 296, "ned_m": [9600.0, 6400.0, -500.0]},
            {"t_s": 540, "ned_m": [0.0, 6400.0, -400.0]},
        ],
        "heading": [{"t_s": 0, "yaw_rad": math.atan2(6400.0, 9600.0)}, {"t_s": 296, "yaw_rad": math.pi}],
        "speed_mps": 39.0,
    }
    data["planner"].update(max_speed_mps=45.0, min_speed_mps=30.0)
    return parse_mission(yaml.safe_dump(data), "zhu route test mission")


def test_a_plane_fleet_is_drawn_as_planes_in_a_scene_scaled_to_its_10_km_route():
    runner, _ = make_runner(zhu_route_mission())

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port())
        try:
            async with viewer(dashboard) as client:
                scene = client.scene
                assert scene["/fleet/uav1"]["visible"]
                for vid in runner.ids:
                    vertices, faces = mesh_of(scene[f"/fleet/{vid}/body"])
                    np.testing.assert_allclose(vertices, PLANE_VERTICES_M)  # a plane, not the quads' dart
                    span_m, length_m = np.ptp(vertices[:, 1]), np.ptp(vertices[:, 0])
                    assert span_m > length_m > 1.5  # wings across, nose to tail along x (forward)
                    scale = scene[f"/fleet/{vid}/body"]["props"]["scale"]
                    assert np.min(scale) > 50.0  # 74x: the 2.4 m wing drawn 177 m across over 11 km
                grid = next(node for node in scene.values() if node["type"] == "GridMessage")["props"]
                # The route spans 9.6 km north and 6.4 km east: the grid covers it, in 100 m cells.
                assert grid["width"] >= 6400.0 and grid["height"] >= 9600.0
                center = np.asarray(next(n for n in scene.values() if n["type"] == "GridMessage")["position"])
                for corner in ([0.0, 0.0], [9600.0, 6400.0], [0.0, 6400.0]):  # (north, east)
                    e, n = corner[1] - center[0], corner[0] - center[1]
                    assert abs(e) <= grid["width"] / 2 and abs(n) <= grid["height"] / 2
                assert (grid["cell_size"], grid["section_size"]) == (100.0, 1000.0)
                # The view starts kilometres off, looking at the route's middle, with the whole
                # route inside its far plane (viser's default far plane is 1 km).
                position, look_at = (
                    np.asarray(client.camera["position"]),
                    np.asarray(client.camera["look_at"]),
                )
                assert np.linalg.norm(position - look_at) > 5000.0
                assert np.linalg.norm(look_at[:2] - (3200.0, 4800.0)) < 800.0
                for corner_enu in ((0.0, 0.0, 100.0), (6400.0, 9600.0, 500.0), (6400.0, 0.0, 400.0)):
                    assert np.linalg.norm(np.asarray(corner_enu) - position) < client.camera["far"]
                assert client.camera["near"] < 0.01 * client.camera["far"]
        finally:
            dashboard.stop()

    asyncio.run(scenario())


def test_a_quad_scene_of_tens_of_metres_keeps_metre_cells_and_true_sizes(fleet):
    runner, _ = fleet

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port())
        try:
            async with viewer(dashboard) as client:
                scene = client.scene
                grid = next(node for node in scene.values() if node["type"] == "GridMessage")["props"]
                assert (grid["cell_size"], grid["section_size"]) == (1.0, 10.0)
                vertices, _ = mesh_of(scene["/fleet/uav1/body"])
                np.testing.assert_allclose(vertices, DART_VERTICES_M)
                assert np.max(scene["/fleet/uav1/body"]["props"]["scale"]) == 1.0
        finally:
            dashboard.stop()

    asyncio.run(scenario())
