"""`gcs run --attach --resume`: take an airborne fleet over where an interrupted mission stood
(its state: gcs/run_state.py), instead of arming and taking off.

After its GCS died each vehicle ran the mission's data-link-loss failsafe (gcs/mission/failsafe.py:
by default return after 10 s without GCS heartbeats), or its offboard-loss hold before that, or
is still in OFFBOARD if the resume is quick. The resumed GCS streams a hold at where each one is
now, switches it back to OFFBOARD (as PX4 demands: a setpoint stream first), and the formation
goes on at the saved mission time. A vehicle that landed and disarmed meanwhile stays out (a
landed vehicle is not taken off again) and the report says so; vehicles that were out of the
formation when the GCS stopped are out again, and rejoin by the mission's `rejoin` rule.

Choice: the formation continues at the *saved* mission time, not at saved time + the time the
GCS was away. The vehicles did not fly the formation meanwhile (they held or returned), so
jumping the reference ahead would skip part of the mission (formation changes, waypoints) that
no vehicle flew; continuing at the saved time flies every second of the mission once, from where
the vehicles are now (the planners re-converge from there, as from their start).
"""

from __future__ import annotations

import asyncio
from typing import TYPE_CHECKING

from gcs import phases
from gcs.planners.base import SetpointCommand
from mavproto.modes import FlightMode

if TYPE_CHECKING:
    from gcs.run_state import ResumePoint
    from gcs.runner import MissionRunner

LANDED_STATE_ON_GROUND = 1  # MAV_LANDED_STATE; 2 in air, 3 taking off, 4 landing
STATE_WAIT_S = 5.0  # simulated; EXTENDED_SYS_STATE (landed or in the air) comes at 1 Hz or more


async def take_over(r: MissionRunner, point: ResumePoint) -> None:
    r._set_phase("resuming")
    r._armed_by_us = True  # from now on this run lands whatever flies
    now = r.clock.now_s()
    r._log(
        f"resuming {r.mission.name} at mission time {point.mission_time_s:.1f} s "
        f"(state of {point.run_dir}; vehicles found: "
        + ", ".join(f"{vid} {r.fleet[vid].mode}{' armed' if r.fleet[vid].armed else ''}" for vid in r.ids)
        + ")"
    )
    for vid, (_, why) in point.out.items():
        if vid in r.fleet.vehicles:
            _drop_quietly(r, vid, now, f"out of the formation when the GCS stopped ({why})")
    await r._wait_until(
        "every vehicle's landed state",
        lambda: all(r.fleet[v].landed_state != 0 for v in r.flying_ids),
        STATE_WAIT_S,
    )
    for vid in r.flying_ids:
        v = r.fleet[vid]
        if not v.armed or v.landed_state == LANDED_STATE_ON_GROUND:  # in the air, climbing or landing: ours
            _drop_quietly(
                r,
                vid,
                now,
                f"{'landed and disarmed' if not v.armed else 'on the ground'} ({v.mode}) "
                "while the GCS was away; it stays out",
            )
    if not r.flying_ids:
        raise phases.MissionAborted("no vehicle of the fleet is still flying: nothing to resume")
    problem = r.degradation.fleet_problem()
    if problem:
        raise phases.MissionAborted(problem)
    holds = {}
    for vid in r.flying_ids:
        v = r.fleet[vid]
        assert v.position_ned_m is not None, "connected vehicles have a position"
        holds[vid] = SetpointCommand(position_ned_m=v.position_ned_m.copy(), yaw_rad=v.yaw_rad)
    stream = asyncio.ensure_future(phases.keep_streaming(r, holds))
    try:
        await r.clock.sleep(phases.PRE_OFFBOARD_STREAM_S)

        async def offboard(vid: str) -> None:
            if not r.fleet[vid].mode_is(FlightMode.OFFBOARD):
                await phases.set_mode(r, vid, FlightMode.OFFBOARD)

        await r._for_all(offboard)
    finally:
        stream.cancel()
    r.resumed = {
        "run_dir": str(point.run_dir),
        "mission_time_s": point.mission_time_s,
        "interrupted_sim_time_s": point.sim_time_s,
        "resumed_sim_time_s": r.clock.now_s(),
        "out_at_interruption": sorted(point.out),
        "out_at_resume": sorted(r.lost),
    }
    r._log(f"took over {', '.join(r.flying_ids)} in OFFBOARD; out: {', '.join(sorted(r.lost)) or 'none'}")


def _drop_quietly(r: MissionRunner, vid: str, t_s: float, why: str) -> None:
    """Out of the formation without a failsafe command (it already took its own, or landed)."""
    v = r.fleet[vid]
    if r.degradation.drop(vid, t_s, why, v.position_ned_m, v.mode) is not None:
        r.degradation.failsafe_done(vid, t_s, "not commanded (found so on resume)")
        r._log(f"{vid}: {why}")
