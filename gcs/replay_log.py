"""gcs_replay.jsonl: what the GCS knew besides the MAVLink it sent and heard (gcs.tlog), so that a
finished run can be shown again (`python -m gcs replay RUN_DIR`, gcs/replay.py).

One JSON object a line, each with `kind`, `t_s` (the GCS clock) and `wall_us` (the wall clock the
tlog stamps its records with: it maps every tlog record onto the GCS clock):
- header: format, version, the mission's name, vehicle ids and the mission file's text (so a run
  that never reached its report still replays)
- clock: once a simulated second (the GCS heartbeat), for the wall-to-GCS-clock map
- log: one of the runner's event lines; phase: a phase change
- step: one planner tick: mission time, how many trace samples there are by now and the last one
  (each vehicle's true position and velocity, to the millimetre; null for a vehicle out of the
  formation), solve time, fallbacks, the vehicles out of the formation and each vehicle's
  predicted path (shared NED, to the centimetre)

Written line-buffered by the runner's loop (a few hundred bytes a tick); a run that is killed leaves
at worst a cut last line, which the reader reports and stops before. A resumed run appends (a
second header; the reader stops there).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPLAY_LOG_FILE = "gcs_replay.jsonl"
FORMAT = "gcs-replay"
VERSION = 1


def _wall_us() -> int:
    return time.time_ns() // 1000  # the clock mavproto.tlog.TlogWriter stamps the GCS's records with


class ReplayLogWriter:
    def __init__(
        self, path: Path, mission_name: str, ids: list[str], mission_text: str, t_s: float, append: bool
    ):
        self.path = Path(path)
        self._file = open(self.path, "a" if append else "w", encoding="utf-8", buffering=1)
        self._write(
            "header",
            t_s,
            format=FORMAT,
            version=VERSION,
            mission=mission_name,
            ids=list(ids),
            mission_yaml=mission_text,
        )

    def _write(self, kind: str, t_s: float, **fields: Any) -> None:
        if self._file.closed:
            return
        record = {"kind": kind, "t_s": round(float(t_s), 6), "wall_us": _wall_us(), **fields}
        self._file.write(json.dumps(record, separators=(",", ":"), allow_nan=False) + "\n")

    def clock(self, t_s: float) -> None:
        self._write("clock", t_s)

    def log(self, t_s: float, text: str) -> None:
        self._write("log", t_s, text=text)

    def phase(self, t_s: float, phase: str) -> None:
        self._write("phase", t_s, phase=phase)

    def step(self, t_s: float, t_mission_s: float, trace, info, lost: dict) -> None:
        """One planner tick, with the trace's last sample (this tick's truth, NaN: null)."""
        predicted = {}
        for vid, plan in (info.predicted_ned_m or {}).items():
            rows = [[round(float(x), 2) for x in row] for row in plan if all(map(_finite, row))]
            if rows:
                predicted[vid] = rows
        self._write(
            "step",
            t_s,
            t_mission_s=float(t_mission_s),
            trace_n=len(trace.t_s),
            truth_ned_m=_rows(trace.truth_ned_m[-1], 3),
            truth_velocity_ned_mps=_rows(trace.truth_velocity_ned_mps[-1], 3),
            solve_ms=float(info.solve_ms),
            fallbacks=dict(info.fallbacks),
            lost={vid: [float(t), str(why)] for vid, (t, why) in lost.items()},
            predicted=predicted,
        )

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()


def _rows(a, digits: int) -> list[list[float | None]]:
    return [[round(float(x), digits) if _finite(x) else None for x in row] for row in a]


def _finite(x) -> bool:
    try:
        return abs(float(x)) < float("inf")
    except (TypeError, ValueError):
        return False


_REQUIRED = {
    "step": ("t_mission_s", "trace_n", "solve_ms", "fallbacks", "lost", "predicted", "truth_ned_m",
             "truth_velocity_ned_mps"),
    "phase": ("phase",),
    "log": ("text",),
}  # fmt: skip


class ReplayLogError(ValueError):
    """The file is not a replay log, or not readable at all."""


@dataclass
class ReplayLog:
    header: dict
    records: list[dict] = field(default_factory=list)  # every record after the header, in order
    damage: str | None = None  # where and why reading stopped early (the rest was left out)


def read_replay_log(path: Path) -> ReplayLog:
    """The records of `path`, up to the first damaged line (named in `damage`). ReplayLogError when
    the file does not start with this format's header."""
    try:
        raw = Path(path).read_bytes()
    except OSError as err:
        raise ReplayLogError(f"cannot read it: {err.strerror or err}") from None
    lines = raw.split(b"\n")
    if lines and lines[-1] == b"":
        lines.pop()
    if not lines:
        raise ReplayLogError("it is empty")
    try:
        header = json.loads(lines[0])
    except (ValueError, UnicodeDecodeError):
        raise ReplayLogError("its first line is not JSON: not a GCS replay log") from None
    if not isinstance(header, dict) or header.get("kind") != "header" or header.get("format") != FORMAT:
        raise ReplayLogError(f"its first line is not a {FORMAT} header: not a GCS replay log")
    if header.get("version") != VERSION:
        raise ReplayLogError(f"format version {header.get('version')!r}, this GCS reads version {VERSION}")
    if not isinstance(header.get("ids"), list) or not isinstance(header.get("mission_yaml"), str):
        raise ReplayLogError("its header lacks the vehicle ids or the mission")
    log = ReplayLog(header)
    last_t = -float("inf")
    for number, line in enumerate(lines[1:], start=2):
        try:
            record = json.loads(line)
            ok = (
                isinstance(record, dict)
                and isinstance(record.get("kind"), str)
                and isinstance(record.get("t_s"), int | float)
                and isinstance(record.get("wall_us"), int)
            )
        except (ValueError, UnicodeDecodeError):
            ok = False
        if not ok:
            cut = number == len(lines) and not raw.endswith(b"\n")
            log.damage = f"line {number} is {'cut short' if cut else 'not a replay record'}"
            break
        missing = [k for k in _REQUIRED.get(record["kind"], ()) if k not in record]
        if missing:
            log.damage = f"line {number}: a {record['kind']} record without {', '.join(missing)}"
            break
        if record["kind"] == "header":  # a resumed run (its own GCS clock): shown up to the resume
            log.damage = f"line {number}: the run was resumed here; the replay stops at the resume"
            break
        if record["t_s"] < last_t - 1e-6:
            log.damage = f"line {number} goes back in time ({record['t_s']} s after {last_t} s)"
            break
        last_t = record["t_s"]
        log.records.append(record)
    return log


def start_replay_log(runner) -> ReplayLogWriter:
    """The runner's replay log in its run directory (appended to by a resumed run)."""
    from gcs.report_html import mission_yaml  # matplotlib is loaded only once a run starts

    return ReplayLogWriter(
        runner.options.log_dir / REPLAY_LOG_FILE,
        runner.mission.name,
        runner.ids,
        mission_yaml(runner.mission),
        runner.clock.now_s(),
        append=runner.options.resume is not None,
    )
