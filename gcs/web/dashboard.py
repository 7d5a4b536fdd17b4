"""Browser dashboard of a mission run, served by viser on this machine.

It shows a DashboardSource (gcs/web/source.py): the live MissionRunner, or a replay. The panel's
pieces are in their own modules: the command panel (control_panel.py, commands through
gcs/operator_commands.py), the live plots (plots.py), the mission timeline (timeline_bar.py).
Vehicle labels stand at LABEL_STAGGER heights (neighbours' labels do not overlap) and a
checkbox hides them; a fleet of more than LINES_MAX starts without them. Clicking a vehicle's
body selects it in the command panel.

The scene is drawn in ENU (+z up, viser's default); every NED quantity is converted here, once,
with vehicles.frames. A daemon thread pulls the runner's state about 10 times per wall second.
Every scene node and GUI element is created once and then updated in place inside
`server.atomic()`; viser drops assignments that do not change a value, so a quiet fleet costs
almost nothing to keep on screen.

Scene tree:
  /ground               grid sized to the mission (and its obstacles)
  /fleet/<id>           vehicle position (estimate); children: body (attitude, nose = heading: a
                        dart for a quad, a plane-shaped mesh for a plane), label
  /trails/<id>          last TRAIL_WINDOW_S simulated seconds of positions, as line segments
  /plans/<id>           the trajectory the planner predicts for the vehicle (runner.planner_info.
                        predicted_ned_m, shared NED frame like the fleet), assigned every refresh
                        (viser sends only a changed array); hidden while the vehicle has no
                        prediction (a planner without one, no step yet, a lost link); the panel's
                        vehicle table shows this step's fallback ("previous_plan", ...) or "ok"
  /slots/<id>           the vehicle's formation slot at the current mission time
  /leader/path          polyline through the virtual leader's waypoints (a vehicle leader's targets)
  /leader/position      where the virtual leader is now (a vehicle leader's current target)
  /obstacles/<id>       one per mission obstacle, hidden until mission time >= appears_s (a pop-up);
                        children: solid (the footprint extruded over [alt_min_m, alt_max_m], semi-
                        transparent), margin (shape.inflated(margin_m) at its bottom and top: thin
                        loops; the planners keep out of this, a cylinder through the circumscribed
                        8-gon of this circle), label
  /groups/<k>           group k's target (a wireframe cube) with a label naming its leader; one
                        node per possible group (at most one per vehicle), created at start and
                        shown while the mission has that many groups

Scale: the scene spans what the mission names (`scene_extent_ned_m`: the leader's path, the
spawns, the obstacles, where airborne planes fly before t = 0 and where a leader flown on
heading/speed commands goes), from a few metres to a 10 km route. The grid's cells and sections
are powers of ten of that span (sections about a fifth to a half of it, ten cells each), the
initial camera frames those points (`framing`: from the south, 50 degrees up, as near as keeps
every point inside 85 % of its 60 degree view, at least an 8 m box), and every marker (bodies,
slots, the leader, group targets, label offsets) is drawn `marker_scale(span)` times its size:
1 up to a 150 m scene, then span / 150, so a 2.4 m plane glyph is some 10 px across on an 800 px
view of a 10 km mission instead of a speck (the quads' scenes of tens of metres keep their true
size).

Colours: while the fleet flies as one group every vehicle has its own colour (PALETTE_RGB);
after a split each vehicle, its slot, trail and plan take its group's colour (GROUP_PALETTE_RGB),
so the groups are seen at a glance; a re-join gives the vehicles their own colours back.

Obstacle meshes: a footprint is convex (gcs.obstacles checks it), so each cap is a triangle fan
and each side a quad of two triangles; the faces wind outward and are drawn double-sided (the
inside of a semi-transparent obstacle is seen through its walls). A cylinder is drawn from its
32-point circle (Cylinder.footprint_ne_m), inside the true circle by r (1 - cos(pi/32)) = 0.5 %.
A prediction row that is not finite is dropped before drawing (a planner's NaN never reaches the
browser); fewer than two finite rows, or an array not shaped (T, 3), hide the plan.
"""

from __future__ import annotations

import asyncio
import functools
import html
import itertools
import math
import threading
import traceback
from collections import deque
from typing import Any

import numpy as np
import viser

from gcs.link_health import link_silence
from gcs.mission.vehicle_config import AIRBORNE_START_S, boots_in_flight, plane_params
from gcs.web.access import DashboardAccess, guarded_serve, is_loopback, new_token
from gcs.web.control_panel import ControlPanel
from gcs.web.plots import LINES_MAX, LivePlots
from gcs.web.source import DashboardSource
from gcs.web.timeline_bar import mission_events, timeline_html
from vehicles.frames import ned_to_enu, quat_from_euler, quat_ned_frd_to_enu_flu

REFRESH_PERIOD_WALL_S = 0.1
TRAIL_WINDOW_S = 60.0  # simulated
TRAIL_SAMPLE_S = 0.5  # simulated; so a trail holds TRAIL_MAX_POINTS at most
TRAIL_MAX_POINTS = int(TRAIL_WINDOW_S / TRAIL_SAMPLE_S) + 1
STATUS_TEXT_LINES = 8
EVENT_LINES = 6
TABLE_COLUMNS = ("vehicle", "mode", "armed", "link (s)", "landed", "GPS", "plan")
GRID_MARGIN_M = 20.0

LANDED_STATE_NAMES = {0: "unknown", 1: "on ground", 2: "in air", 3: "taking off", 4: "landing"}
SEVERITY_NAMES = ("EMERG", "ALERT", "CRIT", "ERROR", "WARN", "NOTICE", "INFO", "DEBUG")
# The initial view: vertical field of view, and how high above the horizon it looks down from.
CAMERA_FOV_RAD = math.radians(60.0)
CAMERA_ELEVATION_RAD = math.radians(50.0)
FRAME_RADIUS_MIN_M = 4.0  # a 2 m hover is framed as some 8 m across, not zoomed onto one vehicle
FRAME_FILL = 0.85  # the mission fills at most this much of the field of view (a border around it)
LABEL_STAGGER = 3  # labels of neighbouring vehicles sit at 3 heights, so a tight group's do not overlap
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
# Group colours: distinct from each other and strong on the white background (project choice;
# a split shows at most a handful of groups, more repeat the list).
GROUP_PALETTE_RGB = ((230, 25, 75), (0, 130, 200), (60, 180, 75), (245, 130, 48), (145, 30, 180))
OBSTACLE_RGB = (110, 110, 120)  # known a priori
SENSED_OBSTACLE_RGB = (240, 160, 30)  # sensed / pop-up (Zhao 2012 (4.20)): seen only near it
OBSTACLE_OPACITY = 0.35  # the vehicles and plans behind an obstacle stay visible
PLAN_THICKNESS_PX = 3.0  # a plan is drawn thicker than a trail (2 px): it is what happens next
GROUP_MARKER_M = 1.0

# A flat dart in the body frame (FLU: x forward, y left, z up), about a quad's size:
# the nose shows the heading, the raised tail shows which side is up.
DART_VERTICES_M = np.array(
    [(0.6, 0.0, 0.0), (-0.4, 0.35, 0.0), (-0.4, -0.35, 0.0), (-0.3, 0.0, 0.15)], dtype=np.float32
)
DART_FACES = np.array([(0, 1, 2), (0, 3, 1), (0, 2, 3), (1, 3, 2)], dtype=np.uint32)

# A plane in the body frame (FLU), 2 m long and 2.4 m across the wing (the trainer's size, the
# Aerosonde's within a few tens of cm): fuselage (a double cone about a ring at 0.2 m), the wing,
# the tailplane and the fin (which shows which side is up). Flat parts are single triangles pairs,
# drawn double-sided.
PLANE_VERTICES_M = np.array(
    [
        (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0),  # 0 nose, 1 tail
        (0.2, 0.09, 0.0), (0.2, 0.0, 0.09), (0.2, -0.09, 0.0), (0.2, 0.0, -0.09),  # 2-5 the ring
        (0.35, 0.0, 0.0), (-0.05, 0.0, 0.0),  # 6, 7 wing root: leading, trailing edge
        (0.15, 1.2, 0.0), (-0.1, 1.2, 0.0), (0.15, -1.2, 0.0), (-0.1, -1.2, 0.0),  # 8-11 wing tips
        (-0.75, 0.0, 0.0), (-0.85, 0.45, 0.0), (-1.0, 0.45, 0.0),  # 12-14 tailplane, left
        (-0.85, -0.45, 0.0), (-1.0, -0.45, 0.0),  # 15, 16 tailplane, right
        (-0.9, 0.0, 0.4), (-1.0, 0.0, 0.4),  # 17, 18 fin top
    ],
    dtype=np.float32,
)  # fmt: skip
PLANE_FACES = np.array(
    [
        (0, 2, 3), (0, 3, 4), (0, 4, 5), (0, 5, 2),  # fuselage, front cone
        (1, 3, 2), (1, 4, 3), (1, 5, 4), (1, 2, 5),  # rear cone
        (6, 8, 9), (6, 9, 7), (6, 11, 10), (6, 7, 11),  # wing
        (12, 13, 14), (12, 14, 1), (12, 16, 15), (12, 1, 16),  # tailplane
        (12, 17, 18), (12, 18, 1),  # fin
    ],
    dtype=np.uint32,
)  # fmt: skip
MARKER_TRUE_SIZE_SPAN_M = 150.0  # scenes up to this span draw markers at their true size


def _segments(points_enu_m: np.ndarray) -> np.ndarray:
    """A polyline (N, 3) as line segments (max(N-1, 1), 2, 3); one point gives a zero-length one."""
    if len(points_enu_m) < 2:
        points_enu_m = np.repeat(points_enu_m.reshape(-1, 3)[:1], 2, axis=0)
    return np.stack([points_enu_m[:-1], points_enu_m[1:]], axis=1)


def _loop_segments(points_enu_m: np.ndarray) -> np.ndarray:
    """A closed polygon (k, 3) as its k edges, (k, 2, 3)."""
    return np.stack([points_enu_m, np.roll(points_enu_m, -1, axis=0)], axis=1)


def prism_mesh_enu(footprint_ne_m, alt_min_m: float, alt_max_m: float) -> tuple[np.ndarray, np.ndarray]:
    """A convex (north, east) footprint extruded from alt_min_m to alt_max_m, as a triangle mesh in ENU.

    Returns (vertices (2k, 3) float32: the bottom ring then the top ring, faces (4k - 4, 3) uint32):
    2k side triangles and a (k - 2)-triangle fan per cap, every face wound counter-clockwise seen
    from outside. ValueError on fewer than 3 vertices, non-finite numbers or alt_max_m <= alt_min_m.
    """
    ne = np.asarray(footprint_ne_m, dtype=float)
    if ne.ndim != 2 or ne.shape[1] != 2 or len(ne) < 3 or not np.all(np.isfinite(ne)):
        raise ValueError(f"a footprint needs at least 3 finite [north, east] vertices, got {ne!r}")
    if not (math.isfinite(alt_min_m) and math.isfinite(alt_max_m)) or alt_max_m <= alt_min_m:
        raise ValueError(f"need alt_min_m < alt_max_m, got [{alt_min_m}, {alt_max_m}]")
    xy = ne[:, ::-1]  # ENU x = east, y = north
    x, y = xy[:, 0], xy[:, 1]
    if np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) < 0:
        xy = xy[::-1]  # counter-clockwise seen from above (+z)
    k = len(xy)
    vertices = np.vstack(
        [np.column_stack([xy, np.full(k, alt_min_m)]), np.column_stack([xy, np.full(k, alt_max_m)])]
    )
    i = np.arange(k)
    j = (i + 1) % k
    sides = np.concatenate([np.column_stack([i, j, k + j]), np.column_stack([i, k + j, k + i])])
    fan = np.arange(1, k - 1)
    bottom = np.column_stack([np.zeros(k - 2, dtype=int), fan + 1, fan])  # seen from below: CCW
    top = np.column_stack([np.full(k - 2, k), k + fan, k + fan + 1])
    return vertices.astype(np.float32), np.vstack([sides, bottom, top]).astype(np.uint32)


def _ne_to_enu(points_ne_m, up_m: float) -> np.ndarray:
    """(north, east) points at one altitude as ENU (k, 3)."""
    ne = np.asarray(points_ne_m, dtype=float)
    return np.column_stack([ne[:, 1], ne[:, 0], np.full(len(ne), up_m)])


def _finite_rows(points) -> np.ndarray:
    """The finite rows of a (T, 3) prediction; anything not shaped (T, 3) gives none."""
    a = np.asarray(points, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3:
        return np.zeros((0, 3))
    return a[np.all(np.isfinite(a), axis=1)]


def scene_extent_ned_m(runner: DashboardSource) -> np.ndarray:
    """The points the scene must hold, (K, 3) NED: the leader's path, the spawns, the obstacles'
    footprints; for planes booted in flight their straight flight before t = 0 (AIRBORNE_START_S
    at cruise on the spawn heading); for a leader flown on heading/speed commands (pair_mpc) its
    commanded courses at its speed over the mission, from where it is at t = 0."""
    mission, timeline = runner.mission, runner.timeline
    points = [np.asarray(timeline.leader_path_ned_m(), dtype=float).reshape(-1, 3)]
    points.append(np.array([v.spawn_ned_m for v in mission.vehicles], dtype=float))
    for o in timeline.obstacles:
        ne = np.asarray(o.shape.footprint_ne_m(), dtype=float)
        points.append(np.column_stack([ne, np.full(len(ne), -o.shape.alt_max_m)]))
    starts = {}
    for v in mission.vehicles:
        start = np.array(v.spawn_ned_m, dtype=float)
        if boots_in_flight(mission, v):
            run_m = AIRBORNE_START_S * plane_params(v).cruise_airspeed_mps
            start += (
                run_m * math.cos(v.spawn_yaw_rad),
                run_m * math.sin(v.spawn_yaw_rad),
                -mission.takeoff_alt_m,
            )
            points.append(start.reshape(1, 3))
        starts[v.id] = start
    leader = mission.leader
    if leader.type == "vehicle" and leader.heading and leader.speed_mps is not None:
        times = [h.t_s for h in leader.heading] + [mission.duration_s]
        p = starts[leader.vehicle].copy()
        path = [p.copy()]
        for h, t0, t1 in zip(leader.heading, times[:-1], times[1:], strict=True):
            run_m = leader.speed_mps * max(0.0, min(t1, mission.duration_s) - t0)
            p += (run_m * math.cos(h.yaw_rad), run_m * math.sin(h.yaw_rad), 0.0)
            path.append(p.copy())
        points.append(np.array(path))
    return np.vstack(points)


def nice_grid(span_m: float) -> tuple[float, float]:
    """(cell, section) sizes for a grid over `span_m`: the section the power of ten at most half
    the span (at least 10 m), ten cells to a section."""
    section = 10.0 ** max(1, math.floor(math.log10(max(span_m, 1.0) / 2.0)))
    return section / 10.0, section


def marker_scale(span_m: float) -> float:
    """How many times its true size a marker is drawn in a scene of `span_m` (module docstring)."""
    return max(1.0, span_m / MARKER_TRUE_SIZE_SPAN_M)


def _group_key(groups) -> tuple:
    return tuple((g.leader_id, tuple(g.member_ids)) for g in groups)


def _cell(value: object) -> str:
    return str(value).replace("|", "\\|")


def framing(points_enu_m: np.ndarray) -> dict[str, Any]:
    """The initial camera that frames `points_enu_m` (K, 3): it looks at the middle of their box
    from the south, CAMERA_ELEVATION_RAD above the horizon, from the nearest distance at which
    every point is inside FRAME_FILL of the vertical field of view, up and across (so any
    window at least as wide as tall shows them all); a box of FRAME_RADIUS_MIN_M is the least it
    frames. Near and far planes in proportion."""
    low, high = points_enu_m.min(axis=0), points_enu_m.max(axis=0)
    center = (low + high) / 2
    r = FRAME_RADIUS_MIN_M
    cube = center + r * np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
    points = np.vstack([points_enu_m, cube])
    radius = float(np.max(np.linalg.norm(points - center, axis=1)))
    el = CAMERA_ELEVATION_RAD
    back = np.array([0.0, -math.cos(el), math.sin(el)])  # from the middle towards the camera
    forward = -back
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    limit = math.tan(FRAME_FILL * CAMERA_FOV_RAD / 2)

    def fits(distance: float) -> bool:
        v = points - (center + distance * back)
        depth = v @ forward
        if np.any(depth <= 0):
            return False
        return bool(np.all(np.abs(v @ up) <= limit * depth) and np.all(np.abs(v @ right) <= limit * depth))

    lo, hi = 0.0, radius / math.sin(FRAME_FILL * CAMERA_FOV_RAD / 2)  # the sphere fits at hi
    for _ in range(40):
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if fits(mid) else (mid, hi)
    distance = hi
    position = center + distance * back
    far = max(1000.0, 2.0 * (distance + radius))
    return {
        "look_at": tuple(float(x) for x in center),
        "position": tuple(float(x) for x in position),
        "fov": CAMERA_FOV_RAD,
        "far": far,
        "near": max(0.01, 1e-5 * far),
    }


class Dashboard:
    """Serves the dashboard of `runner` on http://host:port (the next free port if that one is taken).

    Create it inside the running asyncio loop that runs the mission: the fleet buttons hand
    their requests to that loop. `refresh()` may be called from any thread.
    Access (gcs.web.access): only the page's own Origin may open the websocket; beyond loopback a
    token is required (`token`, or a random one), and `url` carries it (http://host:port/<token>/).
    """

    def __init__(
        self, runner: DashboardSource, port: int = 8080, host: str = "127.0.0.1", token: str | None = None
    ) -> None:
        self.runner = runner
        try:
            self._loop: asyncio.AbstractEventLoop | None = asyncio.get_running_loop()
        except RuntimeError:
            self._loop = None  # no loop (tests): commands run in viser's callback thread
        if token is None and not is_loopback(host):
            token = new_token()
        self.access = DashboardAccess(host, token)
        with guarded_serve(self.access):
            self.server = viser.ViserServer(host=host, port=port, label="formation GCS", verbose=False)
        self.access.port = self.server.get_port()
        self.url = f"http://{host}:{self.access.port}" + (self.access.page_path() if token else "")
        self._lock = threading.Lock()  # refresh() runs from the thread and from callers
        self._trails: dict[str, deque] = {vid: deque(maxlen=TRAIL_MAX_POINTS) for vid in runner.ids}
        self._last_error = ""
        self._groups_key: tuple | None = None  # the group split the colours were set for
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
        waypoints_enu_m = ned_to_enu(self.runner.timeline.leader_path_ned_m())
        known = ned_to_enu(scene_extent_ned_m(self.runner))
        extent = known.max(axis=0) - known.min(axis=0)
        margin = max(GRID_MARGIN_M, 0.05 * float(max(extent[0], extent[1])))
        low, high = known.min(axis=0) - margin, known.max(axis=0) + margin
        center = (low + high) / 2
        span = float(max(high[0] - low[0], high[1] - low[1]))
        cell_m, section_m = nice_grid(span)
        self.span_m, self.scale = span, marker_scale(span)
        k = self.scale
        scene.add_grid(
            "/ground",
            width=float(high[0] - low[0]),
            height=float(high[1] - low[1]),
            cell_size=cell_m,
            section_size=section_m,
            fade_distance=3.0 * span,  # the grid stays drawn out to the far side of the mission
            position=(float(center[0]), float(center[1]), 0.0),
        )
        # Start the view above and south of the mission, framing what it names (framing()).
        camera, view = self.server.initial_camera, framing(known)
        camera.far, camera.near, camera.fov = view["far"], view["near"], view["fov"]
        camera.look_at, camera.position = view["look_at"], view["position"]
        self.initial_view = view
        scene.add_line_segments(
            "/leader/path", _segments(waypoints_enu_m), LEADER_RGB, thickness=2.0, thickness_units="screen"
        )
        self._leader = scene.add_icosphere("/leader/position", radius=0.4 * k, color=LEADER_RGB)
        leader_vehicle = self.runner.timeline.leader_vehicle  # None: a virtual leader
        leader_text = "leader" if leader_vehicle is None else f"{leader_vehicle} target"
        scene.add_label("/leader/position/label", leader_text, position=(0.0, 0.0, 0.6 * k))
        self._vehicles, self._bodies, self._trail_lines, self._slots, self._plans = {}, {}, {}, {}, {}
        self._labels: dict = {}
        self.labels_shown = len(self.runner.ids) <= LINES_MAX  # a big fleet starts without labels
        for vid, vehicle in zip(self.runner.ids, mission.vehicles, strict=True):
            color = self._color(vid)
            self._vehicles[vid] = scene.add_frame(f"/fleet/{vid}", show_axes=False, visible=False)
            vertices, faces = (
                (PLANE_VERTICES_M, PLANE_FACES) if vehicle.type == "plane" else (DART_VERTICES_M, DART_FACES)
            )
            self._bodies[vid] = scene.add_mesh_simple(
                f"/fleet/{vid}/body", vertices, faces, color=color, side="double", scale=k
            )
            stagger = 0.7 + 0.6 * (self.runner.ids.index(vid) % LABEL_STAGGER)
            self._labels[vid] = scene.add_label(
                f"/fleet/{vid}/label", vid, position=(0.0, 0.0, stagger * k), visible=self.labels_shown
            )
            self._bodies[vid].on_click(functools.partial(self._on_vehicle_click, vid))
            self._trail_lines[vid] = scene.add_line_segments(
                f"/trails/{vid}",
                np.zeros((1, 2, 3)),
                color,
                thickness=2.0,
                thickness_units="screen",
                visible=False,
            )
            self._plans[vid] = scene.add_line_segments(
                f"/plans/{vid}",
                np.zeros((1, 2, 3)),
                np.array(color, dtype=np.uint8),
                thickness=PLAN_THICKNESS_PX,
                thickness_units="screen",
                visible=False,
            )
            # Wireframe: a slot is a place to be, not a thing; same colour as its vehicle.
            self._slots[vid] = scene.add_icosphere(
                f"/slots/{vid}", radius=0.5 * k, color=color, subdivisions=1, wireframe=True
            )
        self._obstacle_nodes = [self._add_obstacle(o) for o in self.runner.timeline.obstacles]
        # At most one group per vehicle: every marker exists from the start, unused ones hidden.
        self._group_markers, self._group_labels = [], []
        for g in range(len(self.runner.ids)):
            color = GROUP_PALETTE_RGB[g % len(GROUP_PALETTE_RGB)]
            self._group_markers.append(
                scene.add_box(
                    f"/groups/{g}",
                    color=color,
                    dimensions=(GROUP_MARKER_M * k,) * 3,
                    wireframe=True,
                    visible=False,
                )
            )
            self._group_labels.append(
                scene.add_label(
                    f"/groups/{g}/label", f"group {g + 1}", position=(0.0, 0.0, GROUP_MARKER_M * k)
                )
            )

    def _add_obstacle(self, obstacle):
        """The obstacle's nodes under /obstacles/<id>; returns the parent (its visibility = existence)."""
        scene, shape, name = self.server.scene, obstacle.shape, f"/obstacles/{obstacle.id}"
        node = scene.add_frame(name, show_axes=False, visible=obstacle.appears_s <= 0.0)
        vertices, faces = prism_mesh_enu(shape.footprint_ne_m(), shape.alt_min_m, shape.alt_max_m)
        scene.add_mesh_simple(
            f"{name}/solid",
            vertices,
            faces,
            color=SENSED_OBSTACLE_RGB if obstacle.sensed else OBSTACLE_RGB,
            opacity=OBSTACLE_OPACITY,
            flat_shading=True,
            side="double",
        )
        grown = shape.inflated(obstacle.margin_m)
        outline_ne_m = grown.footprint_ne_m()
        loops = np.concatenate(
            [_loop_segments(_ne_to_enu(outline_ne_m, alt_m)) for alt_m in (grown.alt_min_m, grown.alt_max_m)]
        )
        scene.add_line_segments(
            f"{name}/margin",
            loops,
            np.array(OBSTACLE_RGB, dtype=np.uint8),
            thickness=1.0,
            thickness_units="screen",
        )
        center_ne_m = np.mean(shape.footprint_ne_m(), axis=0)
        text = (
            obstacle.id
            if obstacle.appears_s <= 0.0
            else f"{obstacle.id} (pop-up at {obstacle.appears_s:g} s)"
        )
        scene.add_label(
            f"{name}/label", text, position=tuple(_ne_to_enu([center_ne_m], shape.alt_max_m + 0.5)[0])
        )
        return node

    def _build_gui(self) -> None:
        gui = self.server.gui
        with gui.add_folder("Run"):
            self._run_md = gui.add_markdown("")
            self._events_bar = mission_events(self.runner.mission)
            self._timeline_html = gui.add_html("")
        self.control = ControlPanel(gui, self.runner, self._dispatch)
        with gui.add_folder("Plots"):
            self.plots = LivePlots(gui, self.runner, PALETTE_RGB)
        with gui.add_folder("Vehicles"):
            self._labels_box = gui.add_checkbox("Labels in the scene", initial_value=self.labels_shown)
            self._labels_box.on_update(lambda _event: self._show_labels(self._labels_box.value))
            self._table_html = gui.add_html("")
        with gui.add_folder("Status texts", expand_by_default=False):
            self._texts_md = gui.add_markdown("")
        with gui.add_folder("Events", expand_by_default=False):
            self._events_md = gui.add_markdown("")

    def _on_vehicle_click(self, vehicle_id: str, _event: object) -> None:
        self.control.select(vehicle_id)
        self._wake.set()

    def _show_labels(self, shown: bool) -> None:
        self.labels_shown = shown
        with self.server.atomic():
            for label in self._labels.values():
                label.visible = shown

    # ------------------------------------------------------------------ operator
    def _dispatch(self, fn, *args) -> bool:
        """Run fn(*args) on the runner's loop (viser's callbacks run on other threads); without a
        loop (tests), here. False when the loop is closed: the run is over."""
        if self._loop is None:
            fn(*args)
        else:
            try:
                self._loop.call_soon_threadsafe(fn, *args)
            except RuntimeError:
                return False
        self._wake.set()
        return True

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
        info = runner.planner_info  # None until the planner's first step
        groups = tuple(runner.timeline.reference(t_mission_s).groups)
        with self._lock, self.server.atomic():
            self._refresh_groups(groups)
            for v in runner.fleet:
                self._refresh_vehicle(v, now_s)
            self._refresh_plans(info)
            for vid, target_ned_m in runner.timeline.targets_ned_m(t_mission_s).items():
                self._slots[vid].position = ned_to_enu(target_ned_m)
            self._leader.position = ned_to_enu(runner.timeline.leader_position_ned_m(t_mission_s))
            for node, obstacle in zip(self._obstacle_nodes, runner.timeline.obstacles, strict=True):
                node.visible = t_mission_s >= obstacle.appears_s  # a pop-up exists from its time on
            self._set_markdown(self._run_md, self._run_text(now_s, t_mission_s, groups, info))
            self._set_html(self._table_html, self._table_html_text(info))
            self._set_html(
                self._timeline_html, timeline_html(self._events_bar, runner.mission.duration_s, t_mission_s)
            )
            self.plots.update(runner)
            self.control.refresh(now_s)
            self._set_markdown(self._texts_md, self._status_texts())
            events = runner.status.events[-EVENT_LINES:]
            self._set_markdown(self._events_md, "```\n" + "\n".join(events) + "\n```" if events else "none")

    def _refresh_groups(self, groups: tuple) -> None:
        """Recolour the fleet when the split changes; move each group's target marker."""
        key = _group_key(groups)
        if key != self._groups_key:
            self._groups_key = key
            colors = {vid: self._color(vid) for vid in self.runner.ids}
            if len(groups) > 1:
                for k, group in enumerate(groups):
                    for vid in group.member_ids:
                        if vid in colors:
                            colors[vid] = GROUP_PALETTE_RGB[k % len(GROUP_PALETTE_RGB)]
            for vid, color in colors.items():
                self._bodies[vid].color = color
                self._slots[vid].color = color
                self._trail_lines[vid].colors = np.array(color, dtype=np.uint8)
                self._plans[vid].colors = np.array(color, dtype=np.uint8)
            for k, (marker, label) in enumerate(zip(self._group_markers, self._group_labels, strict=True)):
                marker.visible = k < len(groups)
                if k < len(groups):
                    leader = groups[k].leader_id or "virtual leader"
                    label.text = f"group {k + 1} target ({leader})"
        for marker, group in zip(self._group_markers, groups, strict=False):
            marker.position = ned_to_enu(group.target_ned_m)

    def _refresh_plans(self, info) -> None:
        """Each vehicle's predicted path; viser drops an assignment of an unchanged array."""
        predicted = info.predicted_ned_m if info is not None else {}
        for vid, line in self._plans.items():
            plan = predicted.get(vid)  # one look-up: a planner may replace its dict meanwhile
            points = _finite_rows(plan) if plan is not None else np.zeros((0, 3))
            if len(points) >= 2:
                line.points = _segments(ned_to_enu(points))
            line.visible = len(points) >= 2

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
        if trail and v.position_time_s < trail[-1][0]:  # time went back (a replay's scrubber)
            trail.clear()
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
    def _set_html(handle, text: str) -> None:
        if handle.content != text:
            handle.content = text

    @staticmethod
    def _set_markdown(handle, text: str) -> None:
        if handle.content != text:  # re-sending an unchanged panel would still cost a message
            handle.content = text

    def _run_text(self, now_s: float, t_mission_s: float, groups: tuple, info) -> str:
        status = self.runner.status
        lines = [
            f"**Phase:** {status.phase}",
            f"**Mission time:** {t_mission_s:.1f} s of {self.runner.mission.duration_s:g} s",
            f"**Formation:** {self.runner.timeline.formation_name(t_mission_s)}",
            f"**GCS clock:** {now_s:.1f} s",
        ]
        if groups:
            listed = "; ".join(
                f"{g.leader_id or 'virtual leader'}: {', '.join(g.member_ids)}" for g in groups
            )
            lines.append(f"**Groups ({len(groups)}):** {_cell(listed)}")
        if info is not None:
            lines.append(f"**Planner solve:** {info.solve_ms:.2f} ms")
        if status.error:
            lines.append(f"**Error:** {status.error}")
        return "  \n".join(lines)

    def _table_html_text(self, info) -> str:
        """One row per vehicle, in a box that scrolls (both ways) inside the panel, so no column
        is cut off. link: GCS-clock seconds since anything was heard (gcs/link_health.py); plan: this
        step's planner fallback ("previous_plan", "terminal_law", "hold") or ok."""
        fallbacks = info.fallbacks if info is not None else {}
        now_s = self.runner.clock.now_s()
        head = "".join(f"<th>{h}</th>" for h in TABLE_COLUMNS)
        rows = []
        for v in self.runner.fleet:
            age_s = now_s - v.last_heard_s  # GCS clock (simulated s in lockstep); wall s: the details
            if math.isinf(age_s):
                link = "none"
            elif v.id in self.runner.lost or link_silence(now_s, v.last_heard_s, v.last_heartbeat_s):
                link = f"lost ({age_s:.1f} s)"
            else:
                link = f"ok ({age_s:.1f} s)"
            landed = LANDED_STATE_NAMES.get(v.landed_state, f"? {v.landed_state}")
            plan = fallbacks.get(v.id, "ok") if info is not None else "-"
            cells = (v.id, v.mode, "yes" if v.armed else "no", link, landed, "ok" if v.gps_ok else "no", plan)
            rows.append(
                f'<tr data-vehicle="{html.escape(v.id)}">'
                + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells)
                + "</tr>"
            )
        return (
            '<div style="overflow:auto;max-height:320px;max-width:100%;">'
            '<table style="font-size:0.75em;border-collapse:collapse;white-space:nowrap;">'
            f"<thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table></div>"
        )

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
