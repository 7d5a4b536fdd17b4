"""Every shipped MPC mission file meets its own success criteria in the batch simulator.

The batch simulator (gcs/sim/batch.py) flies the mission's planner on the real vehicle models
(quads with their onboard controller at its rate, the low-order plane) with no sockets, so a
mission file that no longer flies, or whose criteria drifted from what the planner achieves,
is caught here in seconds. tests/test_integration_mpc.py flies the same files over MAVLink.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.mission.loader import load_mission
from gcs.sim.batch import simulate

MISSIONS = Path(__file__).resolve().parents[1] / "mission_files"
FILES = sorted(MISSIONS.glob("zhao_*.yaml")) + [MISSIONS / "central_mpc_vee10.yaml"]


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_mission_meets_its_criteria_in_the_batch_simulator(path):
    mission = load_mission(path)
    _trace, metrics = simulate(mission)
    failed = {k: v for k, v in metrics["criteria"].items() if not v["held"]}
    assert not failed, failed
    # Never a collision or an obstacle touched, whatever the file's own criteria say.
    assert metrics["collisions"] == 0
    assert metrics["obstacle_violations"] == 0
