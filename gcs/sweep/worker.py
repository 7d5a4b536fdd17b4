"""One batch run in its own process: `python -m gcs.sweep.worker MISSION.yaml REPORT.json`, or
`run_in_child` forked from a server that has the simulator imported (gcs/sweep/execute.py).

Flies the mission in the in-process batch simulator (gcs/sim/batch.py) and writes a report of
the shape `gcs run --report` writes (ok, error, metrics, sim_duration_s), so the sweep reads
batch and SITL runs alike. Its own process so a hung run can be killed (gcs/sweep/execute.py).
"""

from __future__ import annotations

import os
import sys
import time
import traceback

from gcs.launcher import _die_with_parent
from gcs.mission.loader import load_mission
from gcs.report import criteria_held, write_report
from gcs.sim.batch import simulate


def main(argv: list[str]) -> int:
    mission_path, report_path = argv
    start = time.monotonic()
    try:
        mission = load_mission(mission_path)
        trace, metrics = simulate(mission)
    except Exception as exc:  # the run failed: its error goes in the report, the traceback to the log
        traceback.print_exc()
        write_report(
            report_path, {"ok": False, "error": f"{type(exc).__name__}: {exc}", "simulator": "batch"}
        )
        return 2
    ok = criteria_held(metrics) and not metrics["vehicles_lost"]
    report = {
        "ok": ok,
        "mission": mission.name,
        "error": None,
        "simulator": "batch",
        "sim_duration_s": trace.t_s[-1],
        "wall_duration_s": time.monotonic() - start,
        "metrics": metrics,
    }
    write_report(report_path, report)
    return 0 if ok else 1


def run_in_child(mission_path: str, report_path: str, output_path: str) -> None:
    """The run as a forked child: its own session (killed with whatever it starts), its output
    into output_path, its exit code that of main()."""
    os.setsid()
    _die_with_parent()  # the fork server's owner (a sweep, a Ray worker) killed: the run ends with it
    fd = os.open(output_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    sys.stdout = open(1, "w", buffering=1, closefd=False)
    sys.stderr = open(2, "w", buffering=1, closefd=False)
    code = main([mission_path, report_path])
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
