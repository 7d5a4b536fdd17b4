"""What the dashboard shows, whoever supplies it: the live runner (gcs/runner.MissionRunner is one)
or a replay of a finished run's logs (to come: it builds the same pieces from the tlogs).

The dashboard (gcs/web/dashboard.py) reads only these attributes, at most 10 times a wall second:
- mission, timeline, ids: the mission, its gcs.mission.timeline.MissionTimeline, the vehicle ids
- fleet: gcs.fleet.Fleet (iterable of VehicleState, fleet[vid]); clock.now_s(): the GCS clock
- status: phase, mission_time_s (the mission clock), error, events (log lines)
- trace: gcs.report.Trace, the truth the metrics use, one sample per planner tick (the plots)
- planner_info: the last PlannerStepInfo or None; last_commands: vid -> SetpointCommand
- lost: vid -> (time, why) for vehicles out of the formation
- operator: a gcs.operator_commands.OperatorCommands to send commands through, or None (a
  replay commands nothing: the panel says so)
- on_update: set by the dashboard; the source calls it when something changed (may stay unused)
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol


class DashboardSource(Protocol):
    mission: Any
    timeline: Any
    ids: list[str]
    fleet: Any
    clock: Any
    status: Any
    trace: Any
    planner_info: Any
    last_commands: dict
    operator: Any
    on_update: Callable[[], None] | None

    @property
    def lost(self) -> dict[str, tuple[float, str]]: ...
