"""The report's `clock` section: which clock ran the run, and whether its outcome is a
function of mission and seed (moved out of gcs/runner.py to keep it small)."""

from __future__ import annotations

from gcs.clock import WallClock


def clock_report(runner) -> dict:
    """Which clock ran the run, and whether its outcome is a function of mission and seed."""
    if isinstance(runner.clock, WallClock):
        return {
            "mode": "wall",
            "speedup": runner.clock.speedup,
            "deterministic": False,
            "faithful": not runner.unfaithful,
            "behind": runner.unfaithful,
            "vehicle_lag_max_s": runner.wall_lag_max_s,
            "note": "on the wall clock the outcome depends on how busy the machine was; "
            "use --clock lockstep for a run that repeats",
        }
    m = runner.master
    latency = (
        {"model": "measured", "note": "each step's real solve time: depends on the machine"}
        if runner._latency == "measured"
        else {"model": "fixed", "latency_s": float(runner._latency)}
    )
    # Any vehicle that left the formation, even one that came back (its time off the clock
    # depended on the wall clock).
    lost_by_timeout = bool(runner.lost) or any(r.history for r in runner.degradation.records.values())
    anomalies = {
        "late_datagrams": m.late_datagrams if m else 0,
        "stray_clock_datagrams": m.stray_datagrams if m else 0,
        "grant_resends": m.grant_resends if m else 0,
        "readmitted": m.readmitted if m else 0,  # vehicles taken back on the clock after a drop
        "runaway_settles": runner.clock.runaway_settles,
    }
    return {
        "mode": "lockstep",
        "speedup_cap": runner.clock.speedup_cap,
        "frames": m.frames if m else 0,
        "planner_latency": latency,
        "deterministic": (
            runner._latency != "measured"
            and not lost_by_timeout
            and not runner.options.operator
            and anomalies["late_datagrams"] == 0
            and anomalies["runaway_settles"] == 0
        ),
        "faithful": True,
        **anomalies,
    }
