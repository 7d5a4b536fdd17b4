"""The run's pictures (gcs/report_html.py puts them in report.html): matplotlib figures drawn
headless (the Agg canvas, no pyplot and no display) from the run's Trace and its Mission.

- top view (east right, north up) and altitude against time of every vehicle's true track, with
  the obstacles (a pop-up one dashed, with its time), the leader's path and its waypoints;
- each follower's slot error against time (as gcs/report.py defines it), with the mission's
  slot-error limits, the settling tolerance and the settle-by time;
- the closest pair distance against time with `criteria.min_separation_m` and the planner's
  `d_safe_m` where it has one;
- the planner's solve-time distribution.

Past MANY_VEHICLES the per-vehicle lines of the error plot are replaced by the median and the
largest (one line per vehicle would be unreadable), and tracks are thinned to MAX_POINTS.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from gcs.mission.schema import Mission
from gcs.mission.timeline import MissionTimeline
from gcs.report import Trace, slot_errors_at

MANY_VEHICLES = 12  # more than this: aggregate lines
MAX_POINTS = 2000  # samples drawn per line at most
OBSTACLE_LABEL = "obstacle"  # the label of each obstacle's patch (tests count them)


def _figure(width_in: float, height_in: float, bottom: float, top: float) -> Figure:
    """A figure on the Agg canvas with fixed margins (a layout engine would draw it twice)."""
    fig = Figure(figsize=(width_in, height_in), dpi=100)
    FigureCanvasAgg(fig)
    fig.subplots_adjust(left=0.1, right=0.97, bottom=bottom, top=top, hspace=0.3)
    return fig


def _thin(n: int) -> slice:
    return slice(None, None, max(1, math.ceil(n / MAX_POINTS)))


def _arrays(trace: Trace | None) -> tuple[np.ndarray, np.ndarray] | None:
    if trace is None or len(trace.t_s) < 2:
        return None
    return np.array(trace.t_s), np.stack(trace.truth_ned_m)


def top_view(trace: Trace | None, mission: Mission) -> Figure:
    """Every vehicle's track seen from above, with obstacles, the leader path and the spawns
    (drawn also when nothing flew: the mission's layout)."""
    timeline = MissionTimeline(mission)
    fig = _figure(7.0, 6.0, 0.09, 0.94)
    ax = fig.add_subplot()
    for ob in timeline.obstacles:
        ne = ob.shape.footprint_ne_m()
        popup = ob.appears_s > 0
        ax.add_patch(
            Polygon(
                ne[:, ::-1], closed=True, facecolor="0.6", alpha=0.5, edgecolor="0.2",
                linestyle="--" if popup else "-", label=OBSTACLE_LABEL,
            )
        )  # fmt: skip
        centre = ne.mean(axis=0)
        name = f"{ob.id} (t = {ob.appears_s:g} s)" if popup else ob.id
        ax.annotate(name, (centre[1], centre[0]), ha="center", va="center", fontsize=7)
    path = timeline.leader_path_ned_m()
    ax.plot(path[:, 1], path[:, 0], "k--", lw=1.2, label="leader path")
    if mission.leader.type == "virtual" and mission.leader.trajectory is None and mission.leader.waypoints:
        ax.plot(path[:, 1], path[:, 0], "kx", ms=7, label="waypoints")
    data = _arrays(trace)
    many = len(mission.vehicles) > MANY_VEHICLES
    spawns = np.array([v.spawn_ned_m for v in mission.vehicles], dtype=float)
    ax.plot(spawns[:, 1], spawns[:, 0], "^", color="0.4", ms=5, label="spawn")
    if data is not None:
        t, pos = data
        s = _thin(len(t))
        for i, vid in enumerate(mission.vehicle_ids):
            line = ax.plot(pos[s, i, 1], pos[s, i, 0], lw=0.8 if many else 1.2, label=None if many else vid)
            known = np.flatnonzero(np.isfinite(pos[:, i, 0]))
            if known.size:
                end = pos[known[-1], i]
                ax.plot(end[1], end[0], "o", color=line[0].get_color(), ms=4)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.set_title("Top view (tracks end at the dots)")
    _legend(ax)
    return fig


def altitude(trace: Trace, mission: Mission) -> Figure:
    """Every vehicle's altitude above the origin against mission time, and the leader's."""
    timeline = MissionTimeline(mission)
    t, pos = _arrays(trace) or (np.zeros(0), np.zeros((0, len(mission.vehicles), 3)))
    fig = _figure(7.0, 3.2, 0.15, 0.9)
    ax = fig.add_subplot()
    s = _thin(len(t))
    many = len(mission.vehicles) > MANY_VEHICLES
    for i, vid in enumerate(mission.vehicle_ids):
        ax.plot(t[s], -pos[s, i, 2], lw=0.8 if many else 1.2, label=None if many else vid)
    leader = np.array([timeline.leader_position_ned_m(float(tk)) for tk in t[s]])
    if leader.size:
        ax.plot(t[s], -leader[:, 2], "k--", lw=1.2, label="leader")
    lo, hi = ax.get_ylim()  # the tracks' range (at least 2 m): an obstacle's band must not squash them
    mid = 0.5 * (lo + hi)
    view = (min(lo, mid - 1.0), max(hi, mid + 1.0))
    for ob in timeline.obstacles:  # the obstacles' altitude ranges, from when they exist
        start = max(0.0, ob.appears_s / max(float(t[-1]), 1e-9)) if t.size else 0.0
        ax.axhspan(ob.shape.alt_min_m, ob.shape.alt_max_m, xmin=start, color="0.88", zorder=0)
    ax.set_ylim(view)
    ax.set_xlabel("mission time (s)")
    ax.set_ylabel("altitude (m)")
    ax.grid(True, alpha=0.3)
    ax.set_title("Altitude (grey: obstacles' altitude ranges)" if timeline.obstacles else "Altitude")
    _legend(ax)
    return fig


def slot_errors(trace: Trace, mission: Mission) -> tuple[np.ndarray, np.ndarray]:
    """Each vehicle's slot error at each sample, (T, n) (gcs/report.py's definition, at every
    sample instead of after settling): NaN for a group's leading vehicle and a lost one."""
    timeline = MissionTimeline(mission)
    t, pos = np.array(trace.t_s), np.stack(trace.truth_ned_m)
    vel = np.stack(trace.truth_velocity_ned_mps)
    ids = mission.vehicle_ids
    err = np.stack([slot_errors_at(timeline, ids, float(tk), pos[k], vel[k]) for k, tk in enumerate(t)])
    return t, err


def closest_pair(trace: Trace) -> tuple[np.ndarray, np.ndarray]:
    """The distance between the two closest vehicles at each sample (lost vehicles left out)."""
    t, pos = np.array(trace.t_s), np.stack(trace.truth_ned_m)
    n = pos.shape[1]
    if n < 2:
        return t, np.full(len(t), np.nan)
    i, j = np.triu_indices(n, 1)
    out = np.empty(len(t))
    for k in range(len(t)):
        d = np.linalg.norm(pos[k, i] - pos[k, j], axis=1)
        d = d[np.isfinite(d)]
        out[k] = d.min() if d.size else np.nan
    return t, out


def errors(trace: Trace, mission: Mission) -> Figure:
    """Slot error and closest-pair distance against time, with the criteria's lines."""
    c = mission.criteria
    fig = _figure(7.0, 5.6, 0.09, 0.94)
    ax, bx = fig.subplots(2, 1, sharex=True)
    t, err = slot_errors(trace, mission)
    s = _thin(len(t))
    followers = [i for i in range(err.shape[1]) if np.isfinite(err[:, i]).any()]
    if len(followers) > MANY_VEHICLES:
        with np.errstate(all="ignore"):
            ax.plot(t[s], np.nanmedian(err[s][:, followers], axis=1), lw=1.2, label="median")
            ax.plot(t[s], np.nanmax(err[s][:, followers], axis=1), lw=1.2, label="largest")
    else:
        for i in followers:
            ax.plot(t[s], err[s, i], lw=1.0, label=mission.vehicle_ids[i])
    for value, style, name in (
        (c.slot_error_max_m, "-", "slot_error_max_m"),
        (c.slot_error_rms_max_m, ":", "slot_error_rms_max_m"),
        (c.formation_error_tolerance_m, "--", "formation_error_tolerance_m"),
    ):
        if value is not None:
            ax.axhline(value, color="k", linestyle=style, lw=1.2, label=f"{name} = {value:g}")
    if c.formation_error_settle_max_s is not None:
        ax.axvline(c.formation_error_settle_max_s, color="k", lw=1.2, label="formation_error_settle_max_s")
    ax.axvline(c.steady_state_settle_s, color="0.5", lw=0.8, linestyle=":", label="steady_state_settle_s")
    ax.set_ylabel("slot error (m)")
    ax.set_ylim(bottom=0.0)
    ax.grid(True, alpha=0.3)
    ax.set_title("Followers' slot error (distance from their slot)")
    _legend(ax)
    t, closest = closest_pair(trace)
    bx.plot(t[s], closest[s], lw=1.2, label="closest pair")
    if c.min_separation_m is not None:
        bx.axhline(c.min_separation_m, color="k", lw=1.2, label=f"min_separation_m = {c.min_separation_m:g}")
    d_safe = getattr(mission.planner, "d_safe_m", None)
    if d_safe is not None:
        bx.axhline(d_safe, color="k", linestyle="--", lw=1.2, label=f"planner d_safe_m = {d_safe:g}")
    bx.set_xlabel("mission time (s)")
    bx.set_ylabel("distance (m)")
    bx.set_ylim(bottom=0.0)
    bx.grid(True, alpha=0.3)
    bx.set_title("Closest pair distance")
    _legend(bx)
    return fig


def solve_times(trace: Trace) -> Figure:
    """Histogram of the planner's solve times (ms), with the median and the 95th percentile."""
    fig = _figure(7.0, 2.8, 0.17, 0.88)
    ax = fig.add_subplot()
    values = np.array(trace.solve_ms, dtype=float)
    if values.size:
        lo, hi = max(float(values.min()), 1e-3), max(float(values.max()), 2e-3)
        bins = np.geomspace(lo, hi * 1.001, min(60, max(10, values.size // 20)))
        ax.hist(np.clip(values, lo, None), bins=bins.tolist(), color="tab:blue", alpha=0.8)
        ax.set_xscale("log")  # a long tail of slow solves stays readable
        for q, style in ((50, "-"), (95, "--")):
            v = float(np.percentile(values, q))
            ax.axvline(v, color="k", linestyle=style, lw=1.0, label=f"p{q} = {v:.2f} ms")
        _legend(ax)
    else:
        ax.text(0.5, 0.5, "no solve recorded", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("planner solve time per step (ms, this machine)")
    ax.set_ylabel("steps")
    ax.set_title(f"Planner solve time ({values.size} steps)")
    return fig


def _legend(ax) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="best", ncols=2)


def run_figures(trace: Trace | None, mission: Mission) -> dict[str, Figure]:
    """The report's figures by title: the top view always, the others once something flew."""
    out = {"Top view": top_view(trace, mission)}
    if _arrays(trace) is not None:
        assert trace is not None
        out["Altitude"] = altitude(trace, mission)
        out["Slot error and closest pair"] = errors(trace, mission)
        out["Planner solve time"] = solve_times(trace)
    return out
