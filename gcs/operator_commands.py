"""The operator's commands from the dashboard: fleet-wide Arm, Take off, Start, Hold, Resume,
Land, Return home, and per-vehicle Hold, Land, Return; every command gets an answer.

What each does (gcs/runner.py calls the hooks marked "runner hook"):
- Arm / Take off / Start release the run's operator gates (--operator); without --operator, or
  once the gate is passed, the command is answered as such and nothing is sent.
- Hold pauses the formation: the mission clock stops (the planner is not stepped, no trace
  sample is taken, so the metrics do not count the pause) and every vehicle still in the
  formation is sent a position setpoint at where it was when Hold came, in OFFBOARD, every
  0.1 simulated s; Resume goes on from the same mission time. (A plane cannot stop: given a
  position-only setpoint it loiters around the point at its loiter radius, sitl/autopilot/
  plane_airframe.py, as PX4 does; project choice, no paper covers holding a formation.)
- Land ends the flight (every vehicle lands, as before); Return home ends it with a
  RETURN_TO_LAUNCH to each armed vehicle instead, then waits until each has landed at home
  (a plane is left returning, as gcs/phases.land_all leaves ArduPlane).
- A vehicle's own Hold / Land / Return takes it out of the formation (gcs/degradation.py, for
  good: it does not rejoin by itself) and sends it DO_SET_MODE(HOLD) / NAV_LAND / NAV_RETURN.

Answers (`answers`, newest last) say "accepted", or the vehicle and the MAV_RESULT it was refused
with (VehicleLink.command's CommandFailed reason); a command while no vehicle is connected, or
the same one again while it is under way (a vehicle's own command: or once it has accepted
it), is answered at once and not sent.
"""

from __future__ import annotations

import asyncio
import time
from collections import deque
from dataclasses import dataclass

from gcs.link.vehicle_link import CommandFailed
from gcs.planners.base import SetpointCommand
from gcs.recovery import send_vehicle_action
from mavproto.codec import MAV

FLEET_COMMANDS = {
    "arm": "Arm",
    "takeoff": "Take off",
    "start": "Start",
    "hold": "Hold",
    "resume": "Resume",
    "land": "Land",
    "return": "Return home",
}
VEHICLE_COMMANDS = {"hold": "Hold", "land": "Land", "return": "Return"}
HOLD_STREAM_S = 0.1  # simulated; the same keep-alive as the formation's setpoint stream
ANSWER_LINES = 12
# What the run's phase is once a gate's phase has gone through (the gate's command is done).
_AFTER_GATE = {
    "arm": ("takeoff", "starting formation", "formation", "holding", "landing", "done"),
    "takeoff": ("starting formation", "formation", "holding", "landing", "done"),
    "start": ("formation", "holding", "landing", "done"),
}


@dataclass
class Answer:
    wall_time_s: float
    command: str  # "Hold", "uav3 Land"
    text: str  # "accepted", "refused: uav2 TEMPORARILY_REJECTED", "not sent: ..."


class OperatorCommands:
    """The runner's command desk; create it with the runner, use it on the runner's loop."""

    def __init__(self, runner) -> None:
        self.runner = runner
        self.answers: deque[Answer] = deque(maxlen=ANSWER_LINES)
        self.held = False
        self.fleet_return = False
        self._resume = asyncio.Event()
        self._pending: set[str] = set()  # commands under way ("hold", "uav3 land", ...)
        self._accepted: dict[str, str] = {}  # vehicle -> its last accepted command

    # ------------------------------------------------------------------ answers
    def answer(self, command: str, text: str) -> None:
        self.answers.append(Answer(time.monotonic(), command, text))
        self.runner._log(f"operator: {command}: {text}")

    def _connected(self) -> list[str]:
        return [v.id for v in self.runner.fleet if v.connected]

    # ------------------------------------------------------------------ entry point
    def submit(self, action: str, vehicle_id: str | None = None) -> None:
        """One command from the page (on the runner's loop, or without one in tests)."""
        if vehicle_id is not None:
            self._vehicle(action, vehicle_id)
            return
        label = FLEET_COMMANDS.get(action)
        if label is None:
            raise ValueError(f"unknown fleet command {action!r}")
        r = self.runner
        if r.status.phase == "done":
            self.answer(label, "not sent: the run is over")
            return
        if not self._connected():
            self.answer(label, "not sent: no vehicle is connected")
            return
        if action in _AFTER_GATE:
            self._gate(action, label)
        elif action == "hold":
            if r.status.phase != "formation" or self.held:
                why = "the formation is held already" if self.held else f"the run is in {r.status.phase}"
                self.answer(label, f"not sent: Hold pauses the formation phase; {why}")
                return
            self.held = True
            self._resume.clear()
            self.answer(label, f"accepted: holding at mission time {r.status.mission_time_s:.1f} s")
        elif action == "resume":
            if not self.held:
                self.answer(label, "not sent: the formation is not held")
                return
            self.held = False
            self._resume.set()
            self.answer(label, f"accepted: the formation goes on from {r.status.mission_time_s:.1f} s")
        else:  # land, return
            if r._land_now.is_set() or r.status.phase == "landing":
                self.answer(label, "not sent: the fleet is landing already")
                return
            self.fleet_return = action == "return"
            r._land_now.set()
            self._resume.set()
            home = ", every vehicle returns home" if self.fleet_return else ", every vehicle lands"
            self.answer(label, "accepted: ending the flight" + home)
            if not self.fleet_return and _has_loop():
                asyncio.ensure_future(self._watch_landing(label))

    def _gate(self, action: str, label: str) -> None:
        r = self.runner
        if not r.options.operator:
            self.answer(label, "not sent: this run does that by itself (started without --operator)")
            return
        if r._operator_go[action].is_set() or r.status.phase in _AFTER_GATE[action]:
            self.answer(label, "not sent: requested already")
            return
        r._operator_go[action].set()
        self.answer(label, "requested")
        if _has_loop():
            asyncio.ensure_future(self._watch_gate(action, label))

    async def _watch_gate(self, action: str, label: str) -> None:
        """The gate's phase succeeds (the next phase comes) or the run fails with the vehicle and why."""
        r = self.runner
        while r.status.phase not in _AFTER_GATE[action] or r.status.phase == "done":
            if r.status.phase == "done" or r.status.error:
                self.answer(label, f"refused: {r.status.error or 'the run ended'}")
                return
            await asyncio.sleep(0.1)
        if r.status.phase in ("landing", "done") and r.status.error:
            self.answer(label, f"refused: {r.status.error}")
        else:
            self.answer(label, "accepted by every vehicle")

    async def _watch_landing(self, label: str) -> None:
        """The fleet's Land: once the run is over, say who could not be landed and why."""
        r = self.runner
        while r.status.phase != "done":
            await asyncio.sleep(0.1)
        failed = [text for _, text in r.degradation.errors if "could not be landed" in text]
        self.answer(label, f"refused: {'; '.join(failed)}" if failed else "every vehicle landed")

    # ------------------------------------------------------------------ per vehicle
    def _vehicle(self, action: str, vid: str) -> None:
        label = f"{vid} {VEHICLE_COMMANDS.get(action, action)}"
        r = self.runner
        if action not in VEHICLE_COMMANDS:
            raise ValueError(f"unknown vehicle command {action!r}")
        if vid not in r.ids:
            self.answer(label, f"not sent: no vehicle {vid!r} in this mission")
            return
        v = r.fleet[vid]
        if not v.connected or vid not in r.links:
            self.answer(label, f"not sent: {vid} is not connected")
            return
        key = f"{vid} {action}"
        if key in self._pending:
            self.answer(label, "not sent: the same command is under way")
            return
        if self._accepted.get(vid) == action:
            self.answer(label, f"not sent: {vid} accepted it already")
            return
        self._pending.add(key)
        asyncio.ensure_future(self._send_vehicle(action, vid, label, key))

    async def _send_vehicle(self, action: str, vid: str, label: str, key: str) -> None:
        r = self.runner
        v = r.fleet[vid]
        try:
            if vid not in r.lost and r.status.phase in ("formation", "holding"):
                r.degradation.no_rejoin.add(vid)
                r.degradation.drop(vid, r.clock.now_s(), f"operator: {action}", v.position_ned_m, v.mode)
                r.degradation.records[vid].failsafe = action
            await send_vehicle_action(r, vid, action)
            self._accepted[vid] = action
            self.answer(label, "accepted")
        except CommandFailed as err:
            self.answer(label, f"refused: {vid} {err.reason}")
        finally:
            self._pending.discard(key)
            r._notify()

    # ------------------------------------------------------------------ runner hooks
    async def hold_while_held(self) -> float:
        """Runner hook, at each formation tick: while held, keep every vehicle in the formation
        where it was and return the simulated seconds the hold lasted (0.0 when not held)."""
        r = self.runner
        if not self.held:
            return 0.0
        start_s = r.clock.now_s()
        r._set_phase("holding")
        hold = {
            v.id: SetpointCommand(position_ned_m=v.position_ned_m.copy(), yaw_rad=v.yaw_rad)
            for v in r.fleet
            if v.id not in r.lost and v.position_ned_m is not None
        }
        while self.held:
            r._check_vehicles(r.clock.now_s())  # Land, a lost link, a fleet problem: as in flight
            r._send_setpoints({vid: c for vid, c in hold.items() if vid not in r.lost})
            await r.clock.sleep(HOLD_STREAM_S)
        r._check_vehicles(r.clock.now_s())
        r._set_phase("formation")
        return r.clock.now_s() - start_s

    async def return_all(self) -> None:
        """Runner hook, instead of landing: RETURN_TO_LAUNCH to every armed vehicle, then wait for
        the quads to land at home; refusals name the vehicle and the MAV_RESULT."""
        r = self.runner
        r._set_phase("landing")
        airborne = [vid for vid in r.ids if r.fleet[vid].armed]

        async def back(vid: str) -> None:
            v = r.fleet[vid]
            await r.links[vid].command(MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH)
            if r.mission.vehicles[r.ids.index(vid)].type == "plane":
                r.handed_back.append(vid)
                return
            await r._wait_until(f"{vid} to return home and land", lambda: not v.armed, timeout_s=600.0)

        r._land_now.clear()
        results = await asyncio.gather(*(back(vid) for vid in airborne), return_exceptions=True)
        refused = [f"{vid} {e.reason}" for vid, e in zip(airborne, results) if isinstance(e, CommandFailed)]
        self.answer("Return home", f"refused: {'; '.join(refused)}" if refused else "every vehicle is home")
        for result in results:
            if isinstance(result, BaseException):
                raise result


def _has_loop() -> bool:
    try:
        asyncio.get_running_loop()
    except RuntimeError:
        return False
    return True
