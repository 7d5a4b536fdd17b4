"""Live plots in the dashboard's panel (viser's uPlot element), on the mission clock.

Four charts: each follower's slot error, the closest pair distance with the mission's
criteria.min_separation_m and the planner's d_safe_m lines, the planner's solve time, each
vehicle's speed. Their samples come from the source's Trace (the truth the metrics use, one
sample per planner tick), read incrementally; so they show what the report will.

Bounded, for 100 vehicles: a sample is kept at most every `duration_s / MAX_POINTS` mission
seconds (at least MIN_SAMPLE_S), so a chart holds at most MAX_POINTS points over the whole
mission, and the charts are sent at most every PUSH_PERIOD_WALL_S. Above LINES_MAX vehicles
one line per vehicle would be unreadable: the slot error and speed charts then show the
fleet's median and maximum with the band between them.

The slot error is gcs/report.py's definition (distance from the slot relative to the group's
leader, report_figures.slot_errors), per sample; a group's leader and a lost vehicle have none
(NaN, drawn as a gap). Both axes' ranges are set here (uPlot's auto range would take a NaN in).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from gcs.report import slot_errors_at

MAX_POINTS = 1000
MIN_SAMPLE_S = 0.2  # mission seconds
PUSH_PERIOD_WALL_S = 0.5
LINES_MAX = 12
CHART_HEIGHT_PX = 170


def _hex(rgb) -> str:
    r, g, b = rgb
    return f"#{r:02x}{g:02x}{b:02x}"


def closest_pair_m(pos: np.ndarray) -> float:
    """The distance between the two closest vehicles (NaN positions left out)."""
    pos = pos[np.all(np.isfinite(pos), axis=1)]
    if len(pos) < 2:
        return math.nan
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2)
    return float(d[np.triu_indices(len(pos), 1)].min())


class LivePlots:
    """The four charts; `update(source)` from the dashboard's refresh (any thread, one at a time)."""

    def __init__(self, gui, source, palette) -> None:
        mission = source.mission
        self.ids = list(source.ids)
        self.aggregate = len(self.ids) > LINES_MAX
        self.sample_s = max(MIN_SAMPLE_S, mission.duration_s / MAX_POINTS)
        self.min_separation_m = mission.criteria.min_separation_m
        self.d_safe_m = getattr(mission.planner, "d_safe_m", None)
        self._read = 0  # trace samples consumed
        self._last_t = -math.inf
        self._last_push = -math.inf
        self._dirty = False
        self.t: list[float] = []
        self.slot: list[np.ndarray] = []
        self.closest: list[float] = []
        self.solve: list[float] = []
        self.speed: list[np.ndarray] = []
        colors = [_hex(palette[k % len(palette)]) for k in range(len(self.ids))]
        x: dict[str, Any] = {"label": "mission time (s)"}
        per_vehicle: tuple[dict[str, Any], ...]
        if self.aggregate:
            per_vehicle = (
                {"label": "median", "stroke": "#1f77b4", "width": 2},
                {"label": "max", "stroke": "#d62728", "width": 1},
            )
            bands = ({"series": (2, 1), "fill": "rgba(214, 39, 40, 0.15)"},)
        else:
            per_vehicle = tuple({"label": vid, "stroke": c, "width": 1.5} for vid, c in zip(self.ids, colors))
            bands = None
        pair = [{"label": "closest pair (m)", "stroke": "#1f1f1f", "width": 2}]
        if self.min_separation_m is not None:
            pair.append({"label": "min_separation_m", "stroke": "#d62728", "width": 1, "dash": (6, 4)})
        if self.d_safe_m is not None:
            pair.append({"label": "planner d_safe_m", "stroke": "#ff7f0e", "width": 1, "dash": (2, 3)})
        empty = np.zeros(0)

        def chart(title: str, series: tuple, bands=None):
            return gui.add_uplot(
                (empty,) * (len(series) + 1),
                ({**x},) + series,
                title=title,
                bands=bands,
                height=CHART_HEIGHT_PX,
                scales={
                    "x": {"time": False, "auto": False, "range": (0.0, 1.0)},  # seconds, not dates
                    "y": {"auto": False, "range": (0.0, 1.0)},
                },
            )

        self.slot_chart = chart("slot error (m)", per_vehicle, bands)
        self.pair_chart = chart("closest pair distance (m)", tuple(pair))
        self.solve_chart = chart("planner solve time (ms)", ({"label": "solve", "stroke": "#2ca02c"},))
        self.speed_chart = chart("speed (m/s)", per_vehicle, bands)

    def _consume(self, source) -> None:
        trace = source.trace
        n = len(trace.t_s)
        if n < self._read:  # the trace got shorter: a replay went back; draw again from its start
            self._read, self._last_t = 0, -math.inf
            self.t, self.slot, self.closest, self.solve, self.speed = [], [], [], [], []
            self._dirty = True
        solve_ms = trace.solve_ms[-1] if trace.solve_ms else math.nan
        for k in range(self._read, n):
            t_s = trace.t_s[k]
            if t_s < self._last_t + self.sample_s - 1e-9:
                continue
            pos, vel = trace.truth_ned_m[k], trace.truth_velocity_ned_mps[k]
            self._last_t = t_s
            self.t.append(t_s)
            self.slot.append(slot_errors_at(source.timeline, self.ids, t_s, pos, vel))
            self.closest.append(closest_pair_m(pos))
            self.solve.append(solve_ms)
            self.speed.append(np.linalg.norm(vel, axis=1))
            self._dirty = True
        self._read = n

    def _columns(self, rows: list[np.ndarray]) -> tuple[np.ndarray, ...]:
        a = np.array(rows, dtype=float).reshape(len(rows), len(self.ids))
        if not self.aggregate:
            return tuple(a[:, k].copy() for k in range(a.shape[1]))
        with np.errstate(all="ignore"):
            finite = np.isfinite(a).any(axis=1)
            median = np.full(len(a), np.nan)
            top = np.full(len(a), np.nan)
            median[finite] = np.nanmedian(a[finite], axis=1)
            top[finite] = np.nanmax(a[finite], axis=1)
        return median, top

    @staticmethod
    def _push(handle, t: np.ndarray, columns: tuple[np.ndarray, ...], floor: float = 0.0) -> None:
        values = np.concatenate([c[np.isfinite(c)] for c in columns] + [np.array([floor])])
        top = float(values.max()) if values.size else 1.0
        low = min(0.0, float(values.min()))
        handle.scales = {
            "x": {"time": False, "auto": False, "range": (float(t[0]), float(max(t[-1], t[0] + 1.0)))},
            "y": {"auto": False, "range": (low, max(top * 1.1, low + 1e-3))},
        }
        handle.data = (t, *columns)

    def update(self, source, force: bool = False) -> None:
        self._consume(source)
        now = time.monotonic()
        if not self._dirty or (not force and now - self._last_push < PUSH_PERIOD_WALL_S):
            return
        self._last_push, self._dirty = now, False
        t = np.array(self.t)
        if not len(t):  # emptied by a replay going back before the formation
            for chart in (self.slot_chart, self.pair_chart, self.solve_chart, self.speed_chart):
                chart.data = tuple(np.zeros(0) for _ in chart.data)
            return
        self._push(self.slot_chart, t, self._columns(self.slot))
        pair = [np.array(self.closest)]
        lines = [v for v in (self.min_separation_m, self.d_safe_m) if v is not None]
        pair += [np.full(len(t), float(v)) for v in lines]
        self._push(self.pair_chart, t, tuple(pair), max(lines, default=0.0))
        self._push(self.solve_chart, t, (np.array(self.solve),))
        self._push(self.speed_chart, t, self._columns(self.speed))
