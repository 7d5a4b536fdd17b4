"""When each vehicle of a process may run its next frame: the wall clock or the lockstep master.

`run_vehicles` runs one or more vehicles (`python -m sitl --count N` puts several in one
process) until they are stopped:

- Wall clock: each vehicle runs a frame when its SpeedupClock allows; between frames it sleeps
  in select, and what arrives meanwhile is answered at once. A vehicle that fell behind
  catches up at CATCH_UP_FACTOR times its speed-up at most: flat out, the ground station's
  setpoints (sent on its clock) would arrive seconds of our simulated time apart and trip the
  offboard-loss failsafe although none was lost.
- Lockstep: a vehicle runs frames only up to the time its master granted, reports, and waits;
  what arrives while it waits is read and kept for the next frame (it happens, for the vehicle,
  at that frame's simulated time). A master silent for MASTER_LOST_WALL_S after it has granted
  is gone: the vehicles say so and go on in wall time at the master's pace, so their own
  failsafes take over as on a real vehicle whose ground station died; a new master's grant
  takes them back.
"""

from __future__ import annotations

import math
import select
import sys
import time
import traceback

from mavproto.lockstep import TICK_US
from sitl.clock import SpeedupClock
from sitl.lockstep import MASTER_LOST_WALL_S, REPORT_RESEND_WALL_S, WAITING_NOTICE_WALL_S
from sitl.vehicle_process import TICKS_PER_FRAME, VehicleProcess

CATCH_UP_FACTOR = 4.0
FREE_RUNNING_REPORT_WALL_S = 1.0  # after the master vanished: where we are, for a new master


def run_vehicles(procs: list[VehicleProcess], until_sim_s: float = math.inf) -> None:
    mode = "lockstep" if procs[0].lockstep is not None else "wall"
    try:
        while mode is not None:
            mode = _run_lockstep(procs) if mode == "lockstep" else _run_wall(procs, until_sim_s)
    finally:
        for p in procs:
            p.close()


def _frame(p: VehicleProcess, ticks: int = TICKS_PER_FRAME, merge: bool = False) -> bool:
    """One frame of one vehicle; a vehicle whose frame raises is stopped, loudly, and the others
    of its process fly on (a bug in one must not take its process-mates down)."""
    try:
        p.step_frame(ticks, merge)
        return True
    except Exception:
        print(f"sitl[{p.sysid}] internal error: this vehicle stops", file=sys.stderr, flush=True)
        traceback.print_exc(file=sys.stderr)
        p.stop()
        return False


def _say(p: VehicleProcess, text: str) -> None:
    print(f"sitl[{p.sysid}] lockstep: {text}", file=sys.stderr, flush=True)


def _report(p: VehicleProcess) -> None:
    p.link.flush()  # the grant's MAVLink leaves before the report that counts it
    ls = p.lockstep
    ls.now_us = p.ticks * TICK_US
    ls.report(ls.now_us, p.link.take_counted_sends(), p.link.local_address[1])


def _run_lockstep(procs: list[VehicleProcess]) -> str | None:
    """Frames up to each vehicle's grant. Returns "wall" when the master has vanished, None once
    every vehicle is stopped."""
    for p in procs:
        p.flush_each_frame = False
        _report(p)  # hello (or, after a spell on our own, where we are now)
        if p.lockstep.run_id == 0:
            host, port = p.lockstep.master
            _say(
                p,
                f"waiting for the clock master at {host}:{port} (simulated time stands still meanwhile)",
            )
    sockets = [s for p in procs for s in (p.lockstep.sock, p.link.sock)]
    notice_wall_s = time.monotonic()
    while True:
        live = [p for p in procs if not p.stopped]
        if not live:
            return None
        progressed = False
        for p in live:
            # One vehicle's whole grant, then the next's: its report (and its telemetry) leave
            # while the others still compute, so the master reads them meanwhile.
            while _lockstep_frame(p):
                progressed = True
        if progressed:
            continue
        readable, _, _ = select.select(sockets, [], [], REPORT_RESEND_WALL_S)
        now = time.monotonic()
        for p in live:
            ls = p.lockstep
            if ls.sock in readable:
                ls.poll()
            if p.link.sock in readable:
                p.buffer_input()
            ls.resend_report_if_due(now)
        silent = [p for p in live if p.lockstep.master_silent_s(now) > MASTER_LOST_WALL_S]
        if silent:
            for p in live:
                ls = p.lockstep
                ls.lost = True
                p.link.counted_addr = None
                _say(
                    p,
                    f"the master {ls.master[0]}:{ls.master[1]} has been silent for {MASTER_LOST_WALL_S:g} s; "
                    f"going on in wall time at {ls.pace:g}x from t = {p.ticks * TICK_US * 1e-6:.2f} s",
                )
            return "wall"
        if now - notice_wall_s > WAITING_NOTICE_WALL_S and all(p.lockstep.run_id == 0 for p in live):
            notice_wall_s = now
            _say(live[0], "still waiting for the clock master")


def _lockstep_frame(p: VehicleProcess) -> bool:
    """One frame within the vehicle's grant (ending where the master's datagrams come due);
    the report when the grant is done. False when there is nothing granted to run."""
    ls = p.lockstep
    room = ls.granted_us // TICK_US - p.ticks
    if room <= 0 or p.stopped:
        return False
    release_us = ls.next_release_us()
    if release_us is not None and release_us > p.ticks * TICK_US:
        room = min(room, (release_us - p.ticks * TICK_US) // TICK_US)
    p.link.counted_addr = ls.master_mav_addr
    start = time.monotonic()
    if not _frame(p, room, merge=True):
        return False
    p.account_load(start)
    if p.ticks * TICK_US >= ls.granted_us:
        _report(p)
    return True


def _run_wall(procs: list[VehicleProcess], until_sim_s: float) -> str | None:
    """Frames on each vehicle's wall clock. Returns "lockstep" when a new master takes a
    lockstep-capable vehicle back, None once every vehicle is stopped (or at `until_sim_s`)."""
    frame_s = TICKS_PER_FRAME / 400.0
    clocks, next_frame, min_frame = {}, {}, {}
    for p in procs:
        p.flush_each_frame = True
        ls = p.lockstep
        speedup = ls.pace if ls is not None else p.cfg.speedup
        clocks[p] = p.clock if ls is None else SpeedupClock(speedup, p.autopilot.t_s)
        next_frame[p] = time.monotonic()
        min_frame[p] = frame_s / (speedup * CATCH_UP_FACTOR)
    sockets = [s for p in procs for s in ([p.link.sock] + ([p.lockstep.sock] if p.lockstep else []))]
    last_report_wall_s = -math.inf
    while True:
        live = [p for p in procs if not p.stopped and p.autopilot.t_s < until_sim_s]
        if not live:
            return None
        now = time.monotonic()
        for p in live:
            if now < next_frame[p] or not _frame(p):
                continue
            p.account_load(now)
            wait = clocks[p].wall_seconds_until(p.autopilot.t_s)
            after = time.monotonic()
            next_frame[p] = max(after + wait, now + min_frame[p]) if wait <= 0 else after + wait
        now = time.monotonic()
        timeout = max(0.0, min(next_frame[p] for p in live) - now)
        if timeout > 0:
            readable, _, _ = select.select(sockets, [], [], timeout)
            if readable:
                # Input that arrives while we wait is answered at once, but the clock still
                # waits: a burst of datagrams must not run simulated time ahead.
                for p in live:
                    p.service_input_now()
        lockstepped = [p for p in live if p.lockstep is not None]
        if lockstepped:
            now = time.monotonic()
            back = False
            for p in lockstepped:
                p.lockstep.now_us = p.ticks * TICK_US
                back |= p.lockstep.poll() and not p.lockstep.lost
            if back:
                return "lockstep"
            if now - last_report_wall_s > FREE_RUNNING_REPORT_WALL_S:
                last_report_wall_s = now
                for p in lockstepped:
                    _report(p)
