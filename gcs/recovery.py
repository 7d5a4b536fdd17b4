"""What the runner does for a vehicle out of the formation (gcs/degradation.py keeps the books):
command its failsafe, and put it back in OFFBOARD when it may rejoin. Background tasks: a
vehicle out of reach must not hold up the rest of the fleet (a command to it retries for up to
half a minute, gcs/link/retry.py)."""

from __future__ import annotations

import asyncio
import math

from gcs import phases
from gcs.link.vehicle_link import CommandFailed
from gcs.planners.base import SetpointCommand
from mavproto.codec import MAV
from mavproto.modes import FlightMode


async def send_vehicle_action(runner, vid: str, action: str) -> None:
    """hold / land / return to one vehicle, in its dialect; CommandFailed if it refuses or
    cannot be reached (the failsafes here and the dashboard's vehicle buttons send these)."""
    link, v = runner.links[vid], runner.fleet[vid]
    if action == "land":
        await link.command(MAV.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, 0, 0, 0)
    elif action == "return":
        await link.command(MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    elif action == "hold":
        if v.codec is None:
            raise CommandFailed(vid, "hold", "no known autopilot in its heartbeat")
        p2, p3 = v.codec.set_mode_params(FlightMode.HOLD)
        base = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV.MAV_MODE_FLAG_SAFETY_ARMED
        await link.command(MAV.MAV_CMD_DO_SET_MODE, base, p2, p3)
    else:
        raise ValueError(f"unknown vehicle action {action!r}")


async def command_failsafe(runner, vid: str, action: str) -> None:
    """hold / land / return, as far as the vehicle can be reached; the outcome goes in the books."""
    try:
        await send_vehicle_action(runner, vid, action)
        result = "accepted"
    except CommandFailed as err:
        result = f"not accepted: {err.reason}"
        runner.degradation.error(runner.clock.now_s(), str(err))
    runner.degradation.failsafe_done(vid, runner.clock.now_s(), result)
    runner._log(f"{vid}: failsafe {action} {result}")


async def rejoin(runner, vid: str) -> None:
    """Stream a hold at where it is, switch it to OFFBOARD, and hand it back to the planner."""
    v = runner.fleet[vid]
    if v.position_ned_m is None or v.home_offset_ned_m is None:
        return
    hold = SetpointCommand(position_ned_m=v.position_ned_m.copy(), yaw_rad=v.yaw_rad)
    dialect = v.codec.dialect if v.codec else "px4"

    async def stream() -> None:
        while True:
            runner.links[vid].send_setpoint(hold, v.home_offset_ned_m, dialect=dialect)
            await runner.clock.sleep(0.1)

    streaming = asyncio.ensure_future(stream())
    try:
        await runner.clock.sleep(phases.PRE_OFFBOARD_STREAM_S)
        await phases.set_mode(runner, vid, FlightMode.OFFBOARD)
    except (CommandFailed, TimeoutError) as err:
        runner.degradation.error(runner.clock.now_s(), f"{vid}: could not rejoin: {err}")
        runner._log(f"{vid}: could not rejoin: {err}")
        return
    finally:
        streaming.cancel()
    runner.last_commands[vid] = hold
    runner.degradation.rejoin(vid, runner.clock.now_s())
    runner._log(f"{vid}: back in OFFBOARD, rejoined the formation")
