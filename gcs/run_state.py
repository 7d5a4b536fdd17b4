"""The run's own state in its run directory (`gcs_state.json`), so `gcs run --attach --resume`
can take an interrupted mission over where it stood (gcs/resume.py).

Written atomically (a temporary file beside it, then os.replace) at every phase change and every
mission second of the formation: a GCS killed at any instant (kill -9) leaves either the old
file or the new one, never half of one. What it holds is what the rest of the mission depends
on: the mission's digest (a resume must fly the same mission), the clock (lockstep or wall),
the mission time the formation had reached, the vehicles out of the formation then (and why),
and whether the run has ended (nothing to resume then). The planners' references are functions
of mission time (gcs/mission/timeline.py), so the mission time is their state that matters;
their warm starts are rebuilt.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gcs.mission.schema import Mission

STATE_FILE = "gcs_state.json"
FORMAT = 1


class ResumeRefused(Exception):
    """Why this run directory cannot be resumed (said to the user, nothing flies)."""


def mission_digest(mission: Mission) -> str:
    """SHA-256 of the validated mission (every field, defaults included): an edited file, or
    another mission under the same name, has another digest."""
    return hashlib.sha256(mission.model_dump_json().encode()).hexdigest()


@dataclass(frozen=True)
class ResumePoint:
    """Where an interrupted mission stood when its last state was written."""

    run_dir: Path
    mission_time_s: float
    sim_time_s: float  # the GCS clock then (the vehicles' simulated time in lockstep)
    out: dict[str, tuple[float, str]]  # vehicles out of the formation: id -> (simulated s, why)
    written_unix_s: float


class RunStateWriter:
    def __init__(self, run_dir: Path, mission: Mission, clock: str) -> None:
        self.path = Path(run_dir) / STATE_FILE
        self._base = {
            "format": FORMAT,
            "mission": mission.name,
            "mission_digest": mission_digest(mission),
            "clock": clock,
        }

    def write(
        self,
        phase: str,
        sim_time_s: float,
        mission_time_s: float | None,
        out: dict[str, tuple[float, str]],
        ended: str | None = None,
    ) -> None:
        """ended: None while the mission can go on; else why it cannot (completed, aborted ...)."""
        state = {
            **self._base,
            "phase": phase,
            "sim_time_s": sim_time_s,
            "mission_time_s": mission_time_s,
            "vehicles_out": {vid: {"sim_time_s": t, "why": why} for vid, (t, why) in out.items()},
            "ended": ended,
            "written_unix_s": time.time(),
        }
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(json.dumps(state, indent=1))
        os.replace(tmp, self.path)  # atomic: a reader sees the old state or the new one


def newest_run_dir(mission: Mission, root: Path = Path("runs")) -> Path:
    """The default RUN_DIR: the newest runs/<mission name>-* holding a state file."""
    candidates = [p.parent for p in root.glob(f"{mission.name}-*/{STATE_FILE}")]
    if not candidates:
        raise ResumeRefused(
            f"no interrupted run of {mission.name!r} under {root}/ "
            f"(no {root}/{mission.name}-*/{STATE_FILE}); give the run directory: --resume RUN_DIR"
        )
    return max(candidates, key=lambda d: (d / STATE_FILE).stat().st_mtime)


def load_resume_point(run_dir: Path, mission: Mission, clock: str) -> ResumePoint:
    """The point to resume from, or ResumeRefused saying why not."""
    path = Path(run_dir) / STATE_FILE
    try:
        state = json.loads(path.read_text())
    except FileNotFoundError:
        raise ResumeRefused(
            f"{path}: no such file: {run_dir} holds no state of an interrupted run "
            "(is it the run's --log-dir?)"
        ) from None
    except (OSError, ValueError) as err:
        raise ResumeRefused(f"{path}: not a readable run state ({err})") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise ResumeRefused(f"{path}: not a run state of this GCS (format {FORMAT})")
    if state.get("mission_digest") != mission_digest(mission):
        raise ResumeRefused(
            f"{path}: the interrupted run flew mission {state.get('mission')!r} with another content "
            f"than this {mission.name!r} (digest {str(state.get('mission_digest'))[:12]} vs "
            f"{mission_digest(mission)[:12]}): resume it with the same mission file, unchanged"
        )
    if state.get("ended"):
        raise ResumeRefused(f"{path}: the run has ended ({state['ended']}): nothing to resume")
    if state.get("mission_time_s") is None:
        raise ResumeRefused(
            f"{path}: the run stopped in phase {state.get('phase')!r}, before its formation started: "
            "nothing to resume (land the vehicles, or let their link-loss failsafe do it, and fly it again)"
        )
    if state.get("clock") != clock:
        raise ResumeRefused(
            f"{path}: the interrupted run flew on the {state.get('clock')} clock: resume it with "
            f"--clock {state.get('clock')}"
        )
    out = {vid: (float(o["sim_time_s"]), str(o["why"])) for vid, o in state["vehicles_out"].items()}
    return ResumePoint(
        Path(run_dir),
        float(state["mission_time_s"]),
        float(state["sim_time_s"]),
        out,
        float(state["written_unix_s"]),
    )
