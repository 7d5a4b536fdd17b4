"""A finished run shown again: the dashboard (gcs/web/dashboard.py) served from the run directory's
logs, with no vehicle process started.

What is read (the run directory that `gcs run` writes):
- gcs_replay.jsonl (gcs/replay_log.py): the mission, the GCS clock against the wall clock, phases,
  event lines, each planner tick's mission time, solve time, fallbacks and predicted paths
- gcs.tlog: every MAVLink frame the GCS heard (and sent), wall-clock stamped; the frames of the
  mission's vehicles (system id k + 1 for vehicle k) are folded into a gcs.fleet.Fleet in order,
  each at its GCS-clock time (the wall stamp mapped through the replay log's (wall, GCS) pairs),
  as the live runner folded them
- trace.npz (gcs/report_html.py, written when the run ended): the truth samples the metrics used,
  for the plots; a run that never reached its report has none, and the replay log's steps carry
  the same samples (to the millimetre) but the last

`ReplaySource` is a DashboardSource (gcs/web/source.py) at a chosen GCS time: `seek(t_s)` moves it
(forward: the frames since the last time; back: the fleet is rebuilt from the start). `operator` is
None: the panel answers every command with "a replay has nothing to command".

Bad input: a missing directory or file, a file that is not what it should be (another format,
another mission's vehicles) is refused with ReplayRefused(file, reason); a file cut short (a
killed run) or damaged part-way is replayed up to the damage, with the warning in `warnings`.
"""

from __future__ import annotations

import bisect
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs.fleet import Fleet
from gcs.mission.loader import MissionError, parse_mission
from gcs.mission.timeline import MissionTimeline
from gcs.planners.base import PlannerStepInfo
from gcs.replay_log import REPLAY_LOG_FILE, ReplayLogError, read_replay_log
from gcs.report import Trace
from mavproto.codec import new_mavlink
from mavproto.tlog import _frame_length

TLOG_FILE = "gcs.tlog"
TRACE_FILE = "trace.npz"
_STAMP = struct.Struct(">Q")


class ReplayRefused(Exception):
    def __init__(self, path: Path, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path, self.reason = path, reason


@dataclass
class ReplayStatus:
    phase: str = "connecting"
    mission_time_s: float = 0.0
    error: str = ""
    events: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


class ReplayClock:
    """The GCS clock of the replay: wherever it was last moved to."""

    def __init__(self, t_s: float) -> None:
        self.t_s = t_s

    def now_s(self) -> float:
        return self.t_s


def read_tlog(path: Path, sysids: dict[int, str]) -> tuple[list[tuple[int, str, object]], str | None]:
    """The frames of the mission's vehicles in a tlog, as (wall_us, vehicle id, message) in order,
    and where reading stopped early (None: the whole file). ReplayRefused when it is not a tlog of
    these vehicles."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ReplayRefused(path, "missing (the GCS writes it as soon as a run starts)") from None
    except OSError as err:
        raise ReplayRefused(path, f"cannot read it: {err.strerror or err}") from None
    mav = new_mavlink(255, 0)
    out: list[tuple[int, str, object]] = []
    n, i, records, damage = len(data), 0, 0, None
    while i < n:
        j = i + _STAMP.size
        length = _frame_length(data, j, n) if j < n else 0
        if not length:
            whole = j < n and data[j] in (0xFD, 0xFE) and _announced_end(data, j) > n
            damage = (
                f"cut short at byte {i} of {n}" if whole or j >= n else f"byte {j} starts no MAVLink frame"
            )
            break
        (wall_us,) = _STAMP.unpack_from(data, i)
        try:
            msg = mav.decode(bytearray(data[j : j + length]))
        except Exception as err:  # pymavlink raises its own MAVError and more on a bad payload
            damage = f"record at byte {i} does not decode ({err})"
            break
        records += 1
        vid = sysids.get(msg.get_srcSystem())
        if vid is not None:
            out.append((wall_us, vid, msg))
        i = j + length
    if records == 0:
        raise ReplayRefused(path, f"not a telemetry log (.tlog): {damage or 'it is empty'}")
    if not out:
        raise ReplayRefused(
            path,
            f"no frame from the mission's vehicles (system ids {sorted(sysids)}): the log of another run?",
        )
    if any(b[0] < a[0] for a, b in zip(out, out[1:])):
        raise ReplayRefused(path, "its timestamps go back in time: not one run's GCS log")
    return out, damage


def _announced_end(data: bytes, j: int) -> int:
    """Where the frame whose header starts at j says it ends (v2 or v1)."""
    if j + 3 > len(data):
        return len(data) + 1
    if data[j] == 0xFD:
        return j + 12 + data[j + 1] + (13 if data[j + 2] & 1 else 0)
    return j + 8 + data[j + 1]


class ReplaySource:
    """A finished run as a DashboardSource (module docstring); `load_replay(run_dir)` builds one."""

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = d = Path(run_dir)
        if not d.is_dir():
            raise ReplayRefused(d, "no such run directory")
        self.warnings: list[str] = []
        log_path = d / REPLAY_LOG_FILE
        if not log_path.is_file():
            raise ReplayRefused(log_path, "missing: `gcs run` writes it from the start of every run")
        try:
            log = read_replay_log(log_path)
        except ReplayLogError as err:
            raise ReplayRefused(log_path, str(err)) from None
        if log.damage:
            self.warnings.append(f"{log_path}: {log.damage}; replayed up to there")
        try:
            self.mission = parse_mission(log.header["mission_yaml"], str(log_path))
        except MissionError as err:
            raise ReplayRefused(log_path, "its mission does not load: " + "; ".join(err.problems)) from None
        self.ids = list(self.mission.vehicle_ids)
        if list(log.header["ids"]) != self.ids:
            raise ReplayRefused(
                log_path, f"its vehicles {log.header['ids']} are not its mission's {self.ids}"
            )
        if not log.records:
            raise ReplayRefused(log_path, "it holds no record after its header: the run never started")
        self.timeline = MissionTimeline(self.mission)
        self.sysids = {vid: k + 1 for k, vid in enumerate(self.ids)}  # as gcs/runner.py numbers them
        records = log.records
        self.start_s = float(log.header["t_s"])
        self.end_s = float(records[-1]["t_s"])
        wall = np.array([log.header["wall_us"]] + [r["wall_us"] for r in records], dtype=float)
        gcs_t = np.array([self.start_s] + [r["t_s"] for r in records], dtype=float)
        self._wall_us, self._gcs_t = np.maximum.accumulate(wall), gcs_t
        tlog_path = d / TLOG_FILE
        frames, damage = read_tlog(tlog_path, {k: vid for vid, k in self.sysids.items()})
        if damage:
            self.warnings.append(f"{tlog_path}: {damage}; replayed up to there")
        self._frames = [(self.gcs_time_s(w), w, vid, msg) for w, vid, msg in frames]
        self._frames = [f for f in self._frames if f[0] <= self.end_s + 1e-9]
        self._frame_t = [f[0] for f in self._frames]
        self._phases = [(r["t_s"], r["phase"]) for r in records if r["kind"] == "phase"]
        self._phase_t = [t for t, _ in self._phases]
        self._events = [(r["t_s"], f"[{r['t_s']:8.2f}s] {r['text']}") for r in records if r["kind"] == "log"]
        self._event_t = [t for t, _ in self._events]
        self._steps = [r for r in records if r["kind"] == "step"]
        self._step_t = [r["t_s"] for r in self._steps]
        self._infos: dict[int, PlannerStepInfo] = {}
        # how many steps up to each one solved anything (the trace keeps only their solve times)
        self._solved = [0, *np.cumsum([st["solve_ms"] > 0 for st in self._steps]).tolist()]
        self.full_trace = self._load_trace()
        # The DashboardSource attributes
        self.operator = None
        self.last_commands: dict = {}
        self.on_update: Callable[[], None] | None = None
        self.status = ReplayStatus(warnings=self.warnings)
        self.clock = ReplayClock(self.start_s)
        self.trace = Trace(self.ids)
        self.planner_info: PlannerStepInfo | None = None
        self._lost: dict[str, tuple[float, str]] = {}
        self._reset_fleet()
        self.seek(self.start_s)

    # ------------------------------------------------------------------ loading
    def gcs_time_s(self, wall_us: float) -> float:
        """The GCS clock when the wall clock read wall_us (linear between the replay log's records)."""
        return float(np.interp(wall_us, self._wall_us, self._gcs_t))

    def _wall_us_at(self, t_s: float) -> float:
        return float(np.interp(t_s, self._gcs_t, self._wall_us))

    def _load_trace(self) -> Trace:
        path = self.run_dir / TRACE_FILE
        if path.is_file():
            from gcs.report_html import load_trace

            try:
                trace = load_trace(path)
            except Exception as err:  # a damaged archive: numpy and zipfile raise many kinds
                self.warnings.append(
                    f"{path}: unreadable ({type(err).__name__}: {err}); plots from the replay log"
                )
            else:
                if trace.vehicle_ids == self.ids:
                    return trace
                self.warnings.append(
                    f"{path}: of other vehicles {trace.vehicle_ids}; plots from the replay log"
                )
        else:
            self.warnings.append(
                f"{path}: missing (the run did not reach its report); plots from the replay log"
            )
        return self._trace_from_steps()

    def _trace_from_steps(self) -> Trace:
        """The truth samples the replay log's steps carry (all but the run's last one)."""
        trace = Trace(self.ids)
        for step in self._steps:
            try:
                pos = np.array(step["truth_ned_m"], dtype=float).reshape(len(self.ids), 3)  # null: NaN
                vel = np.array(step["truth_velocity_ned_mps"], dtype=float).reshape(len(self.ids), 3)
            except (TypeError, ValueError):
                raise ReplayRefused(
                    self.run_dir / REPLAY_LOG_FILE,
                    f"the step at GCS time {step['t_s']} s holds no truth of {len(self.ids)} vehicles",
                ) from None
            trace.add(step["t_mission_s"], pos, vel)
            if step["solve_ms"] > 0:
                trace.solve_ms.append(step["solve_ms"])
        return trace

    # ------------------------------------------------------------------ DashboardSource
    @property
    def lost(self) -> dict[str, tuple[float, str]]:
        return self._lost

    def _reset_fleet(self) -> None:
        self.fleet = Fleet(self.mission.origin.geo_point(), self.sysids)
        self._applied = 0  # frames folded in
        self._last_wall: dict[str, int] = {}

    def seek(self, t_s: float) -> None:
        """Show the run as it stood at GCS time t_s (clamped to the replay's span)."""
        t_s = min(max(float(t_s), self.start_s), self.end_s)
        if t_s < self.clock.t_s:
            self._reset_fleet()
        frames, k = self._frames, self._applied
        fleet = self.fleet
        while k < len(frames) and frames[k][0] <= t_s:
            t, wall, vid, msg = frames[k]
            fleet.update(vid, msg, t)
            self._last_wall[vid] = wall
            k += 1
        self._applied = k
        wall_now_us = self._wall_us_at(t_s)
        for vid, wall in self._last_wall.items():  # link age in wall seconds as the run saw it
            fleet[vid].last_heard_wall_s = time.monotonic() - (wall_now_us - wall) * 1e-6
        self.clock.t_s = t_s
        p = bisect.bisect_right(self._phase_t, t_s)
        self.status.phase = self._phases[p - 1][1] if p else "connecting"
        self.status.events = [e for _, e in self._events[: bisect.bisect_right(self._event_t, t_s)]]
        s = bisect.bisect_right(self._step_t, t_s) - 1
        if s >= 0:
            step = self._steps[s]
            self.status.mission_time_s = float(step["t_mission_s"])
            self._lost = {vid: (float(v[0]), str(v[1])) for vid, v in step["lost"].items()}
            self.planner_info = self._info(s)
            n = None if t_s >= self.end_s else int(step["trace_n"])  # the end: the last sample too
        else:
            self.status.mission_time_s, self._lost, self.planner_info, n = 0.0, {}, None, 0
        self._show_trace(len(self.full_trace.t_s) if n is None else min(n, len(self.full_trace.t_s)))
        if self.on_update is not None:
            self.on_update()

    def _info(self, s: int) -> PlannerStepInfo:
        info = self._infos.get(s)
        if info is None:
            step = self._steps[s]
            predicted = {vid: np.array(rows, dtype=float) for vid, rows in step["predicted"].items()}
            info = PlannerStepInfo(
                solve_ms=step["solve_ms"], predicted_ned_m=predicted, fallbacks=step["fallbacks"]
            )
            self._infos[s] = info
        return info

    def _show_trace(self, n: int) -> None:
        full, trace = self.full_trace, Trace(self.ids)
        trace.t_s, trace.truth_ned_m = full.t_s[:n], full.truth_ned_m[:n]
        trace.truth_velocity_ned_mps = full.truth_velocity_ned_mps[:n]
        solved = self._solved[bisect.bisect_right(self._step_t, self.clock.t_s)]
        trace.solve_ms = full.solve_ms[: min(solved, len(full.solve_ms))]
        self.trace = trace


def load_replay(run_dir: str | Path) -> ReplaySource:
    return ReplaySource(Path(run_dir))


def start_replay(
    run_dir: str | Path,
    port: int = 8080,
    host: str = "127.0.0.1",
    token: str | None = None,
    speed: float = 1.0,
    playing: bool = True,
):
    """The replay served: (source, dashboard, controls). ReplayRefused on a directory it cannot show."""
    from gcs.web.dashboard import Dashboard
    from gcs.web.replay_controls import ReplayControls

    source = load_replay(run_dir)
    dashboard = Dashboard(source, port=port, host=host, token=token)
    controls = ReplayControls(dashboard.server.gui, source, speed, playing)
    return source, dashboard, controls


def replay_main(run_dir: str, port: int, host: str, token: str | None, speed: float, paused: bool) -> int:
    """`python -m gcs replay RUN_DIR`: serve the run's dashboard until Ctrl-C."""
    import sys

    try:
        source, dashboard, controls = start_replay(run_dir, port, host, token, speed, not paused)
    except ReplayRefused as err:
        print(f"gcs replay: refused: {err.path}: {err.reason}", file=sys.stderr)
        return 2
    for warning in source.warnings:
        print(f"gcs replay: warning: {warning}", file=sys.stderr)
    print(
        f"gcs replay: {source.mission.name}, {len(source.ids)} vehicles, GCS time "
        f"{source.start_s:.1f}-{source.end_s:.1f} s; dashboard at {dashboard.url} (Ctrl-C stops)",
        flush=True,
    )
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        controls.stop()
        dashboard.stop()
    return 0
