"""Browser dashboard of a mission run, served by viser on this machine.

The scene is drawn in ENU (+z up, viser's default); every NED quantity is converted here, once,
with vehicles.frames. A daemon thread pulls the runner's state about 10 times per wall second.
Every scene node and GUI element is created once and then updated in place inside
`server.atomic()`; viser drops assignments that do not change a value, so a quiet fleet costs
almost nothing to keep on screen.

Scene tree:
  /ground               grid sized to the mission
  /fleet/<id>           vehicle position (estimate); children: body (attitude, nose = heading), label
  /trails/<id>          last TRAIL_WINDOW_S simulated seconds of positions, as line segments
  /slots/<id>           the vehicle's formation slot at the current mission time
  /leader/path          polyline through the virtual leader's waypoints
  /leader/position      where the virtual leader is now
"""

from __future__ import annotations

import asyncio
import math
import threading
import traceback
from collections import deque

import numpy as np
import viser

from gcs.runner import HEARTBEAT_TIMEOUT_S, MissionRunner
from vehicles.frames import ned_to_enu, quat_from_euler, quat_ned_frd_to_enu_flu

REFRESH_PERIOD_WALL_S = 0.1
TRAIL_WINDOW_S = 60.0  # simulated
TRAIL_SAMPLE_S = 0.5  # simulated; so a trail holds TRAIL_MAX_POINTS at most
TRAIL_MAX_POINTS = int(TRAIL_WINDOW_S / TRAIL_SAMPLE_S) + 1
STATUS_TEXT_LINES = 8
EVENT_LINES = 6
GRID_MARGIN_M = 20.0

LANDED_STATE_NAMES = {0: "unknown", 1: "on ground", 2: "in air", 3: "taking off", 4: "landing"}
SEVERITY_NAMES = ("EMERG", "ALERT", "CRIT", "ERROR", "WARN", "NOTICE", "INFO", "DEBUG")
# (button label, runner.request action)
FLEET_ACTIONS = (("Arm", "arm"), ("Take off", "takeoff"), ("Start", "start"), ("Land", "land"))
PALETTE_RGB = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (23, 190, 207),
    (188, 189, 34),
    (127, 127, 127),
)
LEADER_RGB = (20, 20, 20)

# A flat dart in the body frame (FLU: x forward, y left, z up), about a quad's size:
# the nose shows the heading, the raised tail shows which side is up.
DART_VERTICES_M = np.array(
    [(0.6, 0.0, 0.0), (-0.4, 0.35, 0.0), (-0.4, -0.35, 0.0), (-0.3, 0.0, 0.15)], dtype=np.float32
)
DART_FACES = np.array([(0, 1, 2), (0, 3, 1), (0, 2, 3), (1, 3, 2)], dtype=np.uint32)


def _segments(points_enu_m: np.ndarray) -> np.ndarray:
    """A polyline (N, 3) as line segments (max(N-1, 1), 2, 3); one point gives a zero-length one."""
    if len(points_enu_m) < 2:
        points_enu_m = np.repeat(points_enu_m.reshape(-1, 3)[:1], 2, axis=0)
    return np.stack([points_enu_m[:-1], points_enu_m[1:]], axis=1)


def _cell(value: object) -> str:
    return str(value).replace("|", "\\|")


class Dashboard:
    """Serves the dashboard of `runner` on http://host:port (the next free port if that one is taken).

    Create it inside the running asyncio loop that runs the mission: the fleet buttons hand
    their requests to that loop. `refresh()` may be called from any thread.
    """

    def __init__(self, runner: MissionRunner, port: int = 8080, host: str = "127.0.0.1") -> None:
        self.runner = runner
        try:
            self._loop: asyncio.AbstractEventLoop | None = asyncio.get_running_loop()
        except RuntimeError:
            self._loop = None  # no loop (tests): buttons call runner.request directly
        self.server = viser.ViserServer(host=host, port=port, label="formation GCS", verbose=False)
        self.url = f"http://{host}:{self.server.get_port()}"
        self._lock = threading.Lock()  # refresh() runs from the thread and from callers
        self._trails: dict[str, deque] = {vid: deque(maxlen=TRAIL_MAX_POINTS) for vid in runner.ids}
        self._last_error = ""
        try:
            with self.server.atomic():
                self._build_scene()
                self._build_gui()
            self.refresh()
        except BaseException:
            self.server.stop()  # do not leave the port bound behind a failed construction
            raise
        self._stop = threading.Event()
        self._wake = threading.Event()
        runner.on_update = self._wake.set  # phase changes show up at once, not on the next tick
        self._thread = threading.Thread(target=self._refresh_loop, name="dashboard", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ construction
    def _color(self, vehicle_id: str) -> tuple[int, int, int]:
        return PALETTE_RGB[self.runner.ids.index(vehicle_id) % len(PALETTE_RGB)]

    def _build_scene(self) -> None:
        scene, mission = self.server.scene, self.runner.mission
        waypoints_enu_m = ned_to_enu([w.ned_m for w in mission.leader.waypoints])
        spawns_enu_m = ned_to_enu([v.spawn_ned_m for v in mission.vehicles])
        known = np.vstack([waypoints_enu_m, spawns_enu_m])
        low, high = known.min(axis=0) - GRID_MARGIN_M, known.max(axis=0) + GRID_MARGIN_M
        center = (low + high) / 2
        scene.add_grid(
            "/ground",
            width=float(high[0] - low[0]),
            height=float(high[1] - low[1]),
            cell_size=1.0,
            section_size=10.0,
            position=(float(center[0]), float(center[1]), 0.0),
        )
        # Start the view above and south of the mission area, looking at its middle.
        span = float(max(high[0] - low[0], high[1] - low[1]))
        self.server.initial_camera.look_at = (float(center[0]), float(center[1]), 0.0)
        self.server.initial_camera.position = (float(center[0]), float(center[1]) - 0.6 * span, 0.5 * span)
        scene.add_line_segments(
            "/leader/path", _segments(waypoints_enu_m), LEADER_RGB, thickness=2.0, thickness_units="screen"
        )
        self._leader = scene.add_icosphere("/leader/position", radius=0.4, color=LEADER_RGB)
        scene.add_label("/leader/position/label", "leader", position=(0.0, 0.0, 0.6))
        self._vehicles, self._bodies, self._trail_lines, self._slots = {}, {}, {}, {}
        for vid in self.runner.ids:
            color = self._color(vid)
            self._vehicles[vid] = scene.add_frame(f"/fleet/{vid}", show_axes=False, visible=False)
            self._bodies[vid] = scene.add_mesh_simple(
                f"/fleet/{vid}/body", DART_VERTICES_M, DART_FACES, color=color, side="double"
            )
            scene.add_label(f"/fleet/{vid}/label", vid, position=(0.0, 0.0, 0.7))
            self._trail_lines[vid] = scene.add_line_segments(
                f"/trails/{vid}",
                np.zeros((1, 2, 3)),
                color,
                thickness=2.0,
                thickness_units="screen",
                visible=False,
            )
            # Wireframe: a slot is a place to be, not a thing; same colour as its vehicle.
            self._slots[vid] = scene.add_icosphere(
                f"/slots/{vid}", radius=0.5, color=color, subdivisions=1, wireframe=True
            )

    def _build_gui(self) -> None:
        gui = self.server.gui
        with gui.add_folder("Run"):
            self._run_md = gui.add_markdown("")
            self.buttons = {}
            for label, action in FLEET_ACTIONS:
                button = gui.add_button(label, color="red" if action == "land" else None)
                button.on_click(lambda _event, action=action: self._request(action))
                self.buttons[action] = button
        with gui.add_folder("Vehicles"):
            self._table_md = gui.add_markdown("")
        with gui.add_folder("Status texts"):
            self._texts_md = gui.add_markdown("")
        with gui.add_folder("Events", expand_by_default=False):
            self._events_md = gui.add_markdown("")

    # ------------------------------------------------------------------ operator
    def _request(self, action: str) -> None:
        """Runs on viser's callback threads; runner.request must run on the runner's loop."""
        if self._loop is None:
            self.runner.request(action)
            return
        try:
            self._loop.call_soon_threadsafe(self.runner.request, action)
        except RuntimeError:  # the loop is closed: the run is over, nothing is left to command
            print(f"gcs dashboard: '{action}' ignored, the run is over", flush=True)

    # ------------------------------------------------------------------ refresh
    def _refresh_loop(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(REFRESH_PERIOD_WALL_S)
            self._wake.clear()
            if self._stop.is_set():
                return
            try:
                self.refresh()
            except Exception:  # keep serving; report each distinct failure once
                text = traceback.format_exc()
                if text != self._last_error:
                    print(f"gcs dashboard: refresh failed:\n{text}", flush=True)
                    self._last_error = text

    def refresh(self) -> None:
        """Pull the runner's current state into the scene and the GUI."""
        runner = self.runner
        now_s = runner.clock.now_s()
        t_mission_s = runner.status.mission_time_s
        with self._lock, self.server.atomic():
            for v in runner.fleet:
                self._refresh_vehicle(v, now_s)
            for vid, target_ned_m in runner.timeline.targets_ned_m(t_mission_s).items():
                self._slots[vid].position = ned_to_enu(target_ned_m)
            self._leader.position = ned_to_enu(runner.timeline.leader_position_ned_m(t_mission_s))
            self._set_markdown(self._run_md, self._run_text(now_s, t_mission_s))
            self._set_markdown(self._table_md, self._table_text(now_s))
            self._set_markdown(self._texts_md, self._status_texts())
            events = runner.status.events[-EVENT_LINES:]
            self._set_markdown(self._events_md, "```\n" + "\n".join(events) + "\n```" if events else "none")

    def _refresh_vehicle(self, v, now_s: float) -> None:
        node = self._vehicles[v.id]
        if v.position_ned_m is None:
            node.visible = False
            return
        position_enu_m = ned_to_enu(v.position_ned_m)
        node.position = position_enu_m
        node.visible = True
        self._bodies[v.id].wxyz = quat_ned_frd_to_enu_flu(quat_from_euler(*v.attitude_rpy_rad))
        trail = self._trails[v.id]
        changed = False
        if not trail or v.position_time_s - trail[-1][0] >= TRAIL_SAMPLE_S:
            trail.append((v.position_time_s, position_enu_m))
            changed = True
        while trail and now_s - trail[0][0] > TRAIL_WINDOW_S:
            trail.popleft()
            changed = True
        if changed:
            line = self._trail_lines[v.id]
            if trail:
                line.points = _segments(np.array([p for _, p in trail]))
            line.visible = len(trail) >= 2

    @staticmethod
    def _set_markdown(handle, text: str) -> None:
        if handle.content != text:  # re-sending an unchanged panel would still cost a message
            handle.content = text

    def _run_text(self, now_s: float, t_mission_s: float) -> str:
        status = self.runner.status
        lines = [
            f"**Phase:** {status.phase}",
            f"**Mission time:** {t_mission_s:.1f} s of {self.runner.mission.duration_s:g} s",
            f"**Formation:** {self.runner.timeline.formation_name(t_mission_s)}",
            f"**GCS clock:** {now_s:.1f} s",
        ]
        if status.error:
            lines.append(f"**Error:** {status.error}")
        return "  \n".join(lines)

    def _table_text(self, now_s: float) -> str:
        rows = ["| vehicle | mode | armed | link | landed | GPS |", "|---|---|---|---|---|---|"]
        for v in self.runner.fleet:
            age_s = now_s - v.last_heartbeat_s
            if math.isinf(age_s):
                link = "none"
            else:
                link = f"{'lost' if age_s > HEARTBEAT_TIMEOUT_S else 'ok'} ({age_s:.1f} s)"
            landed = LANDED_STATE_NAMES.get(v.landed_state, f"? {v.landed_state}")
            cells = (v.id, v.mode, "yes" if v.armed else "no", link, landed, "ok" if v.gps_ok else "no")
            rows.append("| " + " | ".join(_cell(c) for c in cells) + " |")
        return "\n".join(rows)

    def _status_texts(self) -> str:
        texts = [(t_s, v.id, sev, text) for v in self.runner.fleet for t_s, sev, text in list(v.status_texts)]
        texts.sort(key=lambda item: item[0])
        if not texts:
            return "none yet"
        lines = [
            f"{t_s:7.1f}s {vid} {SEVERITY_NAMES[sev] if 0 <= sev < 8 else sev}: {text}"
            for t_s, vid, sev, text in texts[-STATUS_TEXT_LINES:]
        ]
        # A code block: vehicle text is shown as sent, never read as markdown.
        return "```\n" + "\n".join(lines) + "\n```"

    # ------------------------------------------------------------------ shutdown
    def stop(self) -> None:
        """Stop refreshing and serving; the port is free when this returns."""
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=2.0)
        if self.runner.on_update == self._wake.set:
            self.runner.on_update = None
        self.server.stop()
