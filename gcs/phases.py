"""The flight's phases, in order: connect, preflight, arm, take off, start the formation, and
the landing at the end (gcs/runner.py runs them and flies the formation between).

Each phase waits on the runner's clock (simulated time) and acts on every vehicle still flying
at once (`r._for_all`): one vehicle's refusal fails the phase unless that vehicle was lost
meanwhile, when the others go on without it (gcs/degradation.py).
"""

from __future__ import annotations

import asyncio
import gc
import math
import time
from typing import TYPE_CHECKING

from gcs.clock import LockstepClock
from gcs.link.retry import Backoff
from gcs.link.vehicle_link import CommandFailed
from gcs.link_health import HEARTBEAT_TIMEOUT_S
from gcs.mission.failsafe import put_failsafe_on_board
from gcs.mission.vehicle_config import (
    AIRBORNE_START_S,
    airborne_fleet,
    boots_in_flight,
    fly_on_command,
    limit_params,
    planner_context,
)
from gcs.planners import make_planner
from gcs.planners.base import SetpointCommand
from mavproto.codec import MAV
from mavproto.modes import FlightMode

if TYPE_CHECKING:
    from gcs.runner import MissionRunner

LANDED_STATE_IN_AIR = 2
TAKEOFF_TRIES = 4  # NAV_TAKEOFF exchanges, each after arming again (a vehicle that disarmed on the ground)
PRE_OFFBOARD_STREAM_S = 1.0  # PX4 wants a setpoint stream before it accepts OFFBOARD
HOME_TIMEOUT_S = 30.0  # simulated; the vehicles need a few seconds for their first fix
HEARD_TIMEOUT_S = 10.0  # simulated; lockstep: a vehicle sends its first heartbeat in its first frame
# Streams this GCS does not read, lowered in preflight as a MAVSDK client sets the rates it
# needs (cheaper for the vehicles and for us; left alone with --qgc, which reads them).
QUIET_STREAMS_HZ = {
    MAV.MAVLINK_MSG_ID_ATTITUDE: 10.0,  # the planners read the yaw (reach_mpc: roll, pitch too)
    MAV.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 1.0,
    MAV.MAVLINK_MSG_ID_VFR_HUD: 1.0,
    # Read by gcs/link/stranger_watch.py: at an interval (270 ms) no planner period divides, so
    # reports also fall between our setpoints, where a stranger's would show.
    MAV.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 3.7,
    MAV.MAVLINK_MSG_ID_NAMED_VALUE_INT: 1.0,
    MAV.MAVLINK_MSG_ID_DEBUG_VECT: 1.0,
    MAV.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 1.0,
}
# CTRL_SAT, PCH_HEDGE, NN_WNORM: left at the vehicles' 10 Hz for a planner with READS_CONTROLLER_REPORTS.
CONTROLLER_REPORT_STREAMS = (
    MAV.MAVLINK_MSG_ID_NAMED_VALUE_INT,
    MAV.MAVLINK_MSG_ID_DEBUG_VECT,
    MAV.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT,
)


class MissionAborted(Exception):
    pass


def _arduplane(v) -> bool:
    """The vehicle says it is an ArduPilot plane (its heartbeat)."""
    return v.codec is not None and v.codec.dialect == "ardupilot" and v.mav_type == MAV.MAV_TYPE_FIXED_WING


def check_processes(r: MissionRunner) -> None:
    """While connecting: a vehicle process that has exited fails the run with its log's tail."""
    if r.processes is None:
        return
    dead = r.processes.poll_dead()
    if dead:
        k, code = dead[0]
        tail = r.processes.log_tail(k)
        raise OSError(f"{r.ids[k]}: the vehicle process exited with code {code}: {tail}")


async def connect(r: MissionRunner) -> None:
    r._set_phase("connecting")
    if r.master is not None:
        await r.master.wait_for_vehicles(
            r.options.connect_timeout_wall_s,
            lambda vid: r.links[vid].peer_seen.is_set(),
            lambda: check_processes(r),
        )
        r.master.start()
        r._log(f"every vehicle is on the lockstep clock ({r._clock_description()})")
        await r._wait_until(
            "every vehicle's first heartbeat",
            lambda: all(link.peer_seen.is_set() for link in r.links.values()),
            HEARD_TIMEOUT_S,
        )
    deadline = time.monotonic() + r.options.connect_timeout_wall_s
    while not all(link.peer_seen.is_set() for link in r.links.values()):
        check_processes(r)
        if time.monotonic() > deadline:
            silent = [vid for vid, link in r.links.items() if not link.peer_seen.is_set()]
            ports = [r.options.base_port + r.ids.index(v) for v in silent]
            raise TimeoutError(
                f"no heartbeat from {', '.join(silent)} on UDP port(s) {ports} "
                f"within {r.options.connect_timeout_wall_s:g} s"
            )
        await asyncio.sleep(0.1)
    r._log("all vehicles heard; waiting for their position fix and home")

    async def home(vid: str) -> None:
        # Home is set with the first position fix; ask until it comes (MAVSDK does the same).
        v = r.fleet[vid]
        deadline = r.clock.now_s() + HOME_TIMEOUT_S
        while v.home is None:
            if r.clock.now_s() > deadline:
                raise TimeoutError(f"{vid}: no HOME_POSITION within {HOME_TIMEOUT_S:g} s (no fix?)")
            r.links[vid].request_message(MAV.MAVLINK_MSG_ID_HOME_POSITION)
            await r.clock.sleep(0.5)

    await r._for_all(home)


async def preflight(r: MissionRunner) -> None:
    r._set_phase("preflight")
    # Build the planner now, on the ground: an MPC sets up its solvers here (and imports its
    # numerics), which in the middle of the offboard stream would be a stall of the GCS loop
    # (at 10x, 0.3 wall s is 3 simulated s: longer than the vehicles' offboard timeout).
    async with r.clock.busy():  # in lockstep the fleet waits on the ground meanwhile
        # Lockstep with a fixed latency: no solver may stop on wall time (then it would
        # depend on the machine); on the wall clock, or charging the measured solve time, it may.
        real_time = not isinstance(r.clock, LockstepClock) or r._latency == "measured"
        context = planner_context(r.mission, r.timeline, real_time)
        r._planner = await asyncio.to_thread(make_planner, context, r.mission.planner)
        await asyncio.to_thread(r._planner.prepare)  # e.g. solvers for every obstacle

    async def params(vid: str) -> None:
        vehicle = r.mission.vehicles[r.ids.index(vid)]
        for name, value in limit_params(vehicle).items():
            await r.links[vid].set_param(name, value)
        await put_failsafe_on_board(r.links[vid], r.mission, vehicle)  # orphan safety
        if not r.options.gcs_link:
            # A planner reading the controllers' reports every step (reach_mpc) keeps them at 10 Hz.
            keep = CONTROLLER_REPORT_STREAMS if getattr(r._planner, "READS_CONTROLLER_REPORTS", False) else ()
            for msg_id, rate_hz in QUIET_STREAMS_HZ.items():
                if msg_id not in keep:
                    await r.links[vid].command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate_hz)

    await r._for_all(params)


def in_flight(r: MissionRunner, vid: str) -> bool:
    """The vehicle booted in the air (a plane of a `plane_start: airborne` mission)."""
    return boots_in_flight(r.mission, r.mission.vehicles[r.ids.index(vid)])


async def arm_all(r: MissionRunner) -> None:
    r._set_phase("arming")
    r._armed_by_us = True

    async def arm(vid: str) -> None:
        if in_flight(r, vid):  # booted armed, flying on: nothing to arm, nothing to take off
            v = r.fleet[vid]
            await r._wait_until(
                f"{vid} (booted in flight) to report itself armed in the air",
                lambda: v.armed and v.landed_state == LANDED_STATE_IN_AIR,
                timeout_s=5.0,
            )
            return
        await arm_one(r, vid)

    await r._for_all(arm)


async def arm_one(r: MissionRunner, vid: str) -> None:
    deadline = r.clock.now_s() + 20.0
    while True:
        try:
            await r.links[vid].command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
            return
        except CommandFailed as err:
            # Pre-arm checks still running (position fix): try again, like a pilot would.
            if err.reason != "TEMPORARILY_REJECTED" or r.clock.now_s() > deadline:
                raise
            await r.clock.sleep(0.5)


def takeoff_refusal_may_pass(err: CommandFailed, v) -> bool:
    """A takeoff refusal that arming again may cure: the vehicle says it is disarmed (a recent
    STATUSTEXT, or its heartbeat), or it refused for now (TEMPORARILY_REJECTED: PX4's answer
    when disarmed, whose STATUSTEXT a lossy link may have lost). ArduPilot's FAILED counts only
    with such evidence (it also means "not in GUIDED")."""
    said = " ".join(text for _, _, text in list(v.status_texts)[-3:]).lower()
    return "disarmed" in said or not v.armed or err.reason == "TEMPORARILY_REJECTED"


async def take_off_all(r: MissionRunner) -> None:
    r._set_phase("takeoff")
    alt = r.mission.takeoff_alt_m

    async def takeoff(vid: str) -> None:
        v = r.fleet[vid]
        link = r.links[vid]
        if in_flight(r, vid):
            return
        if _arduplane(v):
            # ArduPlane: NAV_TAKEOFF (param7 m above home) flies its TAKEOFF mode, then LOITER.
            done = FlightMode.HOLD
            param7 = alt
        elif v.codec is not None and v.codec.dialect == "ardupilot":
            # ArduCopter takes off inside GUIDED, with param7 in metres above home.
            await set_mode(r, vid, FlightMode.OFFBOARD)
            done, param7 = FlightMode.OFFBOARD, alt
        else:
            # PX4: param7 is AMSL; the vehicle holds (TAKEOFF -> HOLD) when done.
            assert v.home is not None, "takeoff follows the home wait"
            done, param7 = FlightMode.HOLD, v.home.alt_m + alt
        for attempt in range(TAKEOFF_TRIES):
            try:
                await link.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, param7)
                break
            except CommandFailed as err:
                # On the ground a vehicle disarms itself after a while (COM_DISARM_PRFLT),
                # which a lossy link's slow arming of the others can outlast. Its refusal says
                # so (PX4 TEMPORARILY_REJECTED, ArduPilot FAILED, with "Takeoff denied: disarmed"
                # in a STATUSTEXT that a lossy link may lose too, as it may the heartbeat that
                # shows it disarmed): arm it again (a no-op on an armed vehicle) and retry.
                # DENIED (a bad altitude) is final.
                if attempt == TAKEOFF_TRIES - 1 or not takeoff_refusal_may_pass(err, v):
                    raise
                r._log(f"{vid}: takeoff refused ({err.reason}); arming it again and retrying")
                await arm_one(r, vid)
        # EXTENDED_SYS_STATE says TAKEOFF until the vehicle itself decides the climb is over,
        # so a stale mode in an earlier heartbeat cannot fool us.
        await r._wait_until(
            f"{vid} to finish its takeoff to {alt:g} m",
            lambda: v.mode_is(done) and v.landed_state == LANDED_STATE_IN_AIR,
            timeout_s=alt / 0.5 + 20.0,
        )

    await r._for_all(takeoff)


async def start_offboard(r: MissionRunner) -> None:
    r._set_phase("starting formation")
    # What exists now is never garbage: keep collector pauses out of the 10 Hz loop. Done
    # while the vehicles still hold on their own: a full collection in a big process (a
    # test run, a notebook) takes long enough to starve an offboard stream.
    gc.collect()
    gc.freeze()
    holds = {}
    for vid in r.flying_ids:
        v = r.fleet[vid]
        here = v.position_ned_m
        assert here is not None and v.home_offset_ned_m is not None, "every flying vehicle has a position"
        if in_flight(r, vid):  # it flies on as it booted (a loiter would break the formation)
            vehicle = r.mission.vehicles[r.ids.index(vid)]
            holds[vid] = fly_on_command(r.mission, vehicle, v.home_offset_ned_m)
        else:
            holds[vid] = SetpointCommand(position_ned_m=here.copy(), yaw_rad=v.yaw_rad)
    end = r.clock.now_s() + PRE_OFFBOARD_STREAM_S
    while r.clock.now_s() < end:
        r._send_setpoints(holds)
        await r.clock.sleep(0.1)

    async def offboard(vid: str) -> None:
        await set_mode(r, vid, FlightMode.OFFBOARD)

    stream = asyncio.ensure_future(keep_streaming(r, holds))
    try:
        await r._for_all(offboard)
        if airborne_fleet(r.mission):
            await airborne_start(r)
    finally:
        stream.cancel()


async def airborne_start(r: MissionRunner) -> None:
    """A fleet booted in flight starts its mission clock AIRBORNE_START_S after the boot, as the
    batch simulator does (gcs/sim/batch.py): both fly the formation from the same state."""
    now = r.clock.now_s()
    lag = max(now - r.fleet[vid].vehicle_time_s(now) for vid in r.flying_ids)
    if isinstance(r.clock, LockstepClock) and abs(lag) < 0.01:
        lag = 0.0  # the vehicles run on our clock (their time stamps are whole milliseconds)
    start = AIRBORNE_START_S + lag
    if now > start + 1e-6:
        r._log(
            f"the formation starts {now - lag:.2f} s after the planes booted, later than the batch "
            f"simulator's {AIRBORNE_START_S:g} s: its start differs"
        )
    else:
        await r.clock.sleep_until(start)
    r.formation_after_boot_s = r.clock.now_s() - lag


async def set_mode(r: MissionRunner, vid: str, mode: FlightMode) -> None:
    """DO_SET_MODE in the vehicle's dialect, then wait for its heartbeat to show the mode."""
    v = r.fleet[vid]
    if v.codec is None:
        raise MissionAborted(f"{vid} announces no known autopilot (PX4 or ArduPilot) in its heartbeat")
    p2, p3 = v.codec.set_mode_params(mode)
    base = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV.MAV_MODE_FLAG_SAFETY_ARMED
    await r.links[vid].command(MAV.MAV_CMD_DO_SET_MODE, base, p2, p3)
    name = v.codec.name(v.codec.custom_mode(mode))
    # The heartbeat says; on a lossy link several in a row may be lost (gcs/link_health.py).
    await r._wait_until(f"{vid}'s heartbeat to show {name}", lambda: v.mode_is(mode), HEARTBEAT_TIMEOUT_S)


async def keep_streaming(r: MissionRunner, commands: dict[str, SetpointCommand]) -> None:
    while True:
        r._send_setpoints(commands)
        await r.clock.sleep(0.1)


# The landing never abandons a vehicle (issue 14). One that does not answer is asked again
# until LAND_REACH_DEADLINE_S (simulated) after the landing began: longer than a vehicle's own
# data-link-loss failsafe (PX4 COM_DL_LOSS_T 10 s by default, our failsafe.link_loss_timeout_s)
# plus its own landing from a few metres (PX4 MPC_LAND_SPEED 0.7 m/s), so a vehicle whose link
# comes back in that time is landed by us, and one that took its own failsafe is seen disarmed.
# Each try is short (LAND_TRY, ~4 wall s: tries go on until the deadline, so a lossy link loses
# nothing by it) so that a link back after a long cut is noticed soon.
LAND_REACH_DEADLINE_S = 60.0
LAND_TRY = Backoff(first_s=0.5, factor=1.5, max_s=2.0, tries=4)


def _process_exit(r: MissionRunner, vid: str) -> int | None:
    """The exit code of a launched vehicle's process that has exited (None: running, or attached)."""
    if r.processes is None:
        return None
    k = r.ids.index(vid)
    return next((code for i, code in r.processes.poll_dead() if i == k), None)


async def land_vehicle(r: MissionRunner, vid: str, deadline_s: float) -> None:
    """NAV_LAND until it is accepted or the deadline passes (a refusal is final), then wait for
    the vehicle to disarm. A vehicle that disarms meanwhile (its own failsafe) is done."""
    v, link = r.fleet[vid], r.links[vid]
    # From where it is (a plane's route may have climbed far above the take-off height).
    height_m = r.mission.takeoff_alt_m
    if v.position_ned_m is not None and v.home_offset_ned_m is not None:
        height_m = max(height_m, float(v.home_offset_ned_m[2] - v.position_ned_m[2]))
    told = False
    while v.armed:
        code = _process_exit(r, vid)
        if code is not None:
            raise OSError(f"{vid}: its process exited (code {code}); it cannot be landed")
        try:
            await link.command(MAV.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, 0, 0, 0, backoff=LAND_TRY)
            break
        except CommandFailed as err:
            if not err.reason.startswith("no COMMAND_ACK"):
                raise
            if r.clock.now_s() > deadline_s:
                # Out of reach: lost (its outcome says where it was last heard), not a failure
                # of the run, whether or not its silence was noticed already.
                r._on_vehicle_lost(vid, f"out of reach during the landing ({err.reason})")
                raise
            if not told:
                told = True
                r._log(f"{vid}: out of reach; asking it to land again until t = {deadline_s:.0f} s")
    await r._wait_until(f"{vid} to land and disarm", lambda: not v.armed, timeout_s=height_m / 0.5 + 30.0)


async def land_all(r: MissionRunner) -> None:
    r._set_phase("landing")
    # Every vehicle last heard armed, those out of reach too (land_vehicle); the reachable ones
    # must disarm.
    airborne = [vid for vid in r.ids if r.fleet[vid].armed]
    deadline_s = r.clock.now_s() + LAND_REACH_DEADLINE_S
    for vid in airborne:
        r.degradation.at_landing(vid, r.clock.now_s(), r.fleet[vid].position_ned_m, r.fleet[vid].mode)

    async def land(vid: str) -> None:
        v = r.fleet[vid]
        if _arduplane(v):
            # ArduPlane lands only from a mission (NAV_LAND, DO_LAND_START): hand it back to
            # RTL, which flies home and loiters there at RTL_ALTITUDE, as a pilot would.
            await r.links[vid].command(MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH)
            await r._wait_until(f"{vid} to return to launch", lambda: v.mode_is(FlightMode.RTL), 5.0)
            r.handed_back.append(vid)
            return
        await land_vehicle(r, vid, deadline_s)

    r._land_now.clear()
    results = await asyncio.gather(*(land(v) for v in airborne), return_exceptions=True)
    failed = [(vid, r) for vid, r in zip(airborne, results) if isinstance(r, BaseException)]
    # A vehicle lost before (out of the formation, its failsafe taken) not landed is in its
    # outcome; one that was still with us and could not be landed fails the run too.
    unexpected = [(vid, err) for vid, err in failed if vid not in r.lost]
    r.not_landed = [vid for vid, _ in failed]
    for vid, err in failed:
        r._log(f"{vid}: could not be landed: {err}")
        r.degradation.error(r.clock.now_s(), f"{vid}: could not be landed: {err}")
        if vid not in r.lost:  # what we last knew of it goes in its outcome
            v = r.fleet[vid]
            r.degradation.drop(
                vid, r.clock.now_s(), f"could not be landed: {err}", v.position_ned_m, v.mode, failsafe=False
            )
    if r.handed_back:
        landed = [vid for vid in airborne if vid not in r.handed_back]
        r._log(
            f"{', '.join(r.handed_back)} returning to launch (ArduPlane has no land command)"
            + (f"; {', '.join(landed)} landed and disarmed" if landed else "")
        )
    elif not failed:
        r._log("all vehicles landed and disarmed")
    else:
        down = [vid for vid in airborne if not r.fleet[vid].armed]
        r._log(
            f"landed and disarmed: {', '.join(down) or 'none'}; "
            f"not landed: {', '.join(vid for vid, _ in failed)} (see the report's vehicle_outcomes)"
        )
    if unexpected:
        raise LandingIncomplete(
            f"{', '.join(vid for vid, _ in unexpected)} could not be landed: {unexpected[0][1]}"
        )


class LandingIncomplete(Exception):
    """Some vehicle could not be landed (each one's error is in the report, in order)."""
