"""Formation planners, selected by the mission's `planner.type`: the registry.

Each planner is a package gcs/planners/<name>/ (one paper's method each) with `config.py` (its
PlannerConfig, light: pydantic only) and the planner class (gcs.planners.base.Planner). The
mission schema imports every config to build its `planner:` union; a planner's solvers are
imported only when a mission flies it. A new planner: a package, one line here (the template:
docs/architecture.md); tests/test_planner_conformance.py then checks it.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gcs.planners.base import Planner, PlannerConfig, PlannerContext

# type -> (its config class, its planner class)
PLANNERS = {
    "potential_field": (  # Liao 2014
        "gcs.planners.potential_field.config:PotentialFieldConfig",
        "gcs.planners.potential_field.planner:PotentialFieldPlanner",
    ),
    "pair_mpc": (  # Zhao 2012 ch. 3
        "gcs.planners.pair_mpc.config:PairMpcConfig",
        "gcs.planners.pair_mpc.planner:PairMpcPlanner",
    ),
    "mmpc": (  # Zhao 2012 ch. 4
        "gcs.planners.mmpc.config:MmpcConfig",
        "gcs.planners.mmpc.planner:MmpcPlanner",
    ),
    "hold_mpc": (  # Zhao 2012 ch. 5
        "gcs.planners.hold_mpc.config:HoldMpcConfig",
        "gcs.planners.hold_mpc.planner:HoldMpcPlanner",
    ),
    "central_mpc": (  # the centralized baseline
        "gcs.planners.central_mpc.config:CentralMpcConfig",
        "gcs.planners.central_mpc.planner:CentralMpcPlanner",
    ),
    "leader_follower_smc": (  # Chen & Deng 2023
        "gcs.planners.leader_follower_smc.config:LeaderFollowerSmcConfig",
        "gcs.planners.leader_follower_smc.planner:LeaderFollowerSmcPlanner",
    ),
    "dmpc_relative": (  # DMPC from relative information (seed 001, 2022)
        "gcs.planners.dmpc_relative.config:DmpcRelativeConfig",
        "gcs.planners.dmpc_relative.planner:DmpcRelativePlanner",
    ),
    "reach_mpc": (  # Zhao 2012 ch. 6
        "gcs.planners.reach_mpc.config:ReachMpcConfig",
        "gcs.planners.reach_mpc.planner:ReachMpcPlanner",
    ),
    "consensus": (  # Zhu 2017
        "gcs.planners.consensus.config:ConsensusConfig",
        "gcs.planners.consensus.planner:ConsensusPlanner",
    ),
}


def _load(path: str):
    module, name = path.split(":")
    return getattr(importlib.import_module(module), name)


def _entry(kind: str) -> tuple[str, str]:
    try:
        return PLANNERS[kind]
    except KeyError:
        raise ValueError(f"unknown planner type {kind!r}; known: {sorted(PLANNERS)}") from None


def planner_configs() -> tuple[type, ...]:
    """Every planner's config class, in registry order (the schema's `planner:` union)."""
    return tuple(_load(config) for config, _ in PLANNERS.values())


def planner_config(kind: str):
    return _load(_entry(kind)[0])


def planner_class(kind: str):
    return _load(_entry(kind)[1])


def make_planner(context: PlannerContext, config: PlannerConfig) -> Planner:
    """The planner named by config.type, built for `context` (gcs.planners.base.PlannerContext)."""
    cls: type[Planner] = planner_class(config.type)
    return cls(context, config)
