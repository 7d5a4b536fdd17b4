"""A vehicle process held off the CPU for a moment (as a busy machine does) catches up without
tripping its offboard-loss failsafe, and the formation flight goes on.

Without the catch-up limit of sitl/vehicle_process.py the vehicle ran flat out (about 100x)
after a stall, so the GCS's 10 Hz setpoints, sent on the GCS clock, reached it 2 simulated
seconds apart at 5x and it left OFFBOARD: this test failed that way, and CI once did at 10x."""

import asyncio
import os
import signal

import pytest
import yaml
from conftest import free_udp_ports

from gcs.mission.loader import parse_mission
from gcs.runner import MissionRunner, RunOptions

pytestmark = pytest.mark.integration


def test_a_stalled_vehicle_catches_up_and_stays_in_formation(tmp_path):
    data = yaml.safe_load(open("mission_files/liao2014_reconfiguration.yaml"))
    data["duration_s"] = 60.0
    data["events"] = [e for e in data["events"] if e["t_s"] <= 60.0]
    data["criteria"].pop("leader_path_error_max_m")
    mission = parse_mission(yaml.safe_dump(data))
    base = free_udp_ports(3)
    options = RunOptions(speedup=5.0, base_port=base, log_dir=tmp_path / "logs")

    async def scenario():
        runner = MissionRunner(mission, options)
        run = asyncio.ensure_future(runner.run())
        while runner.status.mission_time_s < 30.0 and not run.done():
            await asyncio.sleep(0.05)
        pid = runner.processes.processes[0].pid
        for _ in range(3):  # three stalls of 0.25 s wall = 1.25 simulated seconds each
            os.kill(pid, signal.SIGSTOP)
            await asyncio.sleep(0.25)
            os.kill(pid, signal.SIGCONT)
            await asyncio.sleep(1.0)
        return await run

    report = asyncio.run(scenario())
    assert report["error"] is None, report["events"]
    m = report["metrics"]
    # The stalled vehicle lags its neighbours while it catches up: the shape suffers a little,
    # nothing else does.
    assert m["shapes_reached"] == ["triangle"]
    assert m["min_separation_m"] >= 3.5 and m["collisions"] == 0
    assert m["steady_distance_error_max_m"] < 1.0
