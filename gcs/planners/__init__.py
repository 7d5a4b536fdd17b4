"""Formation planners, selected by the mission's `planner.type`."""

from __future__ import annotations

from gcs.planners.potential_field import PotentialFieldPlanner

PLANNERS = {"potential_field": PotentialFieldPlanner}


def make_planner(vehicle_ids: list[str], planner_config, limits=None):
    """Build the planner named by planner_config.type from that config (and optional vehicle limits)."""
    try:
        cls = PLANNERS[planner_config.type]
    except KeyError:
        raise ValueError(f"unknown planner type {planner_config.type!r}; known: {sorted(PLANNERS)}") from None
    return cls.from_config(vehicle_ids, planner_config, limits=limits)
