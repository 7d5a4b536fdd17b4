"""The obstacle method every MPC planner with obstacles offers (its config fields, pydantic only).

`convexified` (default): the faces are fixed from the shifted previous plan before each QP
(gcs.planners.obstacle_constraints). `miqp`: Zhao 2012's big-M face binaries, solved exactly by
branch and bound (gcs.planners.miqp), starting from the convexified plan. Method note:
docs/methods/zhao2012_mpc_ch1-4.md "Exact mixed-integer obstacles".
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from gcs.mission.fields import Positive, Strict


class ObstacleMethodFields(Strict):
    """Mixed into an MPC planner's config: `class XConfig(PlannerConfig, ObstacleMethodFields)`."""

    obstacle_method: Literal["convexified", "miqp"] = Field(
        "convexified",
        description="'convexified': faces fixed from the shifted plan (project default, one QP); "
        "'miqp': the thesis's big-M face binaries (Zhao 2012 §4.5, §5.4), exact",
    )
    miqp_max_nodes: int = Field(
        400,
        ge=1,
        le=1_000_000,
        description="branch-and-bound relaxations per solve (project choice): the deterministic limit, "
        "the only one in lockstep flights; past it the best plan found so far flies",
    )
    miqp_time_limit_s: Positive = Field(
        0.05,
        description="wall-time limit of one MIQP in real-time flights only (project choice: half the "
        "shortest update period of the chapter-4/5 planners)",
    )
