"""Formation planners, selected by the mission's `planner.type`.

Each planner lives in its own module (one paper's method each); they are imported when a
mission asks for them, so a run pays only for the planner it flies.
"""

from __future__ import annotations

import importlib

PLANNERS = {
    "potential_field": "gcs.planners.potential_field:PotentialFieldPlanner",  # Liao 2014
    "pair_mpc": "gcs.planners.pair_mpc:PairMpcPlanner",  # Zhao 2012 ch. 3
    "mmpc": "gcs.planners.mmpc:MmpcPlanner",  # Zhao 2012 ch. 4
    "hold_mpc": "gcs.planners.hold_mpc:HoldMpcPlanner",  # Zhao 2012 ch. 5
    "central_mpc": "gcs.planners.central_mpc:CentralMpcPlanner",  # the centralized baseline
}


def planner_class(kind: str):
    try:
        module, name = PLANNERS[kind].split(":")
    except KeyError:
        raise ValueError(f"unknown planner type {kind!r}; known: {sorted(PLANNERS)}") from None
    return getattr(importlib.import_module(module), name)


def make_planner(vehicle_ids: list[str], planner_config, limits=None):
    """Build the planner named by planner_config.type from that config (and optional vehicle limits)."""
    return planner_class(planner_config.type).from_config(vehicle_ids, planner_config, limits=limits)
