"""The viser dashboard, seen the way a browser sees it: HTTP for the page, then viser's websocket
protocol. Fast: the fleet is fed real pymavlink messages in-process, no SITL processes."""

from __future__ import annotations

import asyncio
import contextlib
import math
import socket
import time
import urllib.request
from pathlib import Path

import msgspec
import numpy as np
import pytest
import viser
import websockets
import zstandard

from gcs.mission.loader import load_mission
from gcs.runner import MissionRunner, RunOptions
from gcs.web.dashboard import Dashboard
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


def make_runner() -> tuple[MissionRunner, Feeder]:
    runner = MissionRunner(load_mission(MISSION), RunOptions())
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
        elif "props" in m and "name" in m:
            self.node(m["name"]).update(m)
        elif "props" in m and "uuid" in m:
            self.gui[m["uuid"]] = m

    async def until(self, predicate, what: str) -> None:
        deadline = time.monotonic() + TIMEOUT_S
        while not predicate():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AssertionError(f"the dashboard never showed {what}")
            try:
                data = await asyncio.wait_for(self.ws.recv(), remaining)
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

    def table_row(self, vid: str) -> str:
        rows = [line for md in self.markdowns() for line in md.splitlines() if line.startswith(f"| {vid} |")]
        assert len(rows) == 1, f"expected one table row for {vid}, got {rows}"
        return rows[0]


@contextlib.asynccontextmanager
async def viewer(dashboard: Dashboard):
    """A connected client that has received the replay. It is closed before the test stops the
    server: both ends run in the test's thread, so an open socket would stall the close handshake."""
    url = dashboard.url.replace("http://", "ws://")
    async with websockets.connect(url, subprotocols=["viser-v" + viser.__version__], max_size=None) as ws:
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
    assert {"Arm", "Take off", "Start", "Land"} <= labels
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


def test_fleet_buttons_reach_the_runner_loop(fleet):
    runner, _ = fleet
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
                for label, event in events.items():
                    assert not event.is_set()
                    await client.click(label)
                    await asyncio.wait_for(event.wait(), TIMEOUT_S)
        finally:
            dashboard.stop()

    asyncio.run(scenario())


def test_without_a_loop_buttons_call_request_directly(fleet):
    runner, _ = fleet
    dashboard = Dashboard(runner, port=free_port())  # no running loop here: nothing to hand over to

    async def press_land() -> None:
        async with viewer(dashboard) as client:
            await client.announce_camera()
            await client.click("Land")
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
