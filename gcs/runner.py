"""The mission executor: connect, preflight, arm, take off, fly the formation, land, report.

Phases follow the Liao 2014 flight procedure (docs/methods/liao2014_potential_field.md §4.2):
the ground station commands takeoff, the vehicles climb and hover at their own positions,
then the "formation" command starts the mission clock (t = 0) and the planner streams
setpoints at its rate until
`duration_s`; then every vehicle lands. All waits run on the GCS clock (simulated time).

Failures are reported, never swallowed: a refused or unacknowledged command raises
CommandFailed naming the vehicle and the command; the run then lands whoever is flying and
writes a report with ok = false and the error.
"""

from __future__ import annotations

import asyncio
import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs.clock import GcsClock
from gcs.fleet import Fleet
from gcs.launcher import DEFAULT_BASE_PORT, FleetProcesses, start_fleet
from gcs.link.vehicle_link import CommandFailed, VehicleLink, open_link
from gcs.mission.schema import Mission
from gcs.mission.timeline import MissionTimeline
from gcs.mission.vehicle_config import fleet_limits, limit_params
from gcs.planners import make_planner
from gcs.planners.base import PlannerStepInfo, SetpointCommand, VehicleObservation
from gcs.report import Trace, compute_metrics, criteria_held
from mavproto.codec import MAV
from mavproto.modes import FlightMode
from mavproto.tlog import TlogWriter

LANDED_STATE_IN_AIR = 2
# MAVSDK's default: a vehicle silent this long has lost its link. Wall seconds, as for any GCS:
# on the simulated clock a 0.6 s hiccup of a loaded machine at 5x would read as 3 s of silence
# (the vehicles' own offboard-loss rules run on simulated time and show up in their mode).
HEARTBEAT_TIMEOUT_S = 3.0
PRE_OFFBOARD_STREAM_S = 1.0  # PX4 wants a setpoint stream before it accepts OFFBOARD
STREAM_KEEPALIVE_S = 0.1  # simulated; re-send the last setpoints this often while a planner step runs
HOME_TIMEOUT_S = 30.0  # simulated; the vehicles need a few seconds for their first fix


class MissionAborted(Exception):
    pass


@dataclass
class RunOptions:
    speedup: float = 1.0
    base_port: int = DEFAULT_BASE_PORT
    attach: bool = False  # fly vehicles that are already running instead of starting them
    log_dir: Path = Path("runs")
    gcs_link: bool = False  # launched vehicles also stream to 14550 (QGroundControl)
    operator: bool = False  # wait for the dashboard's buttons before arming, takeoff and start
    connect_timeout_wall_s: float = 30.0


@dataclass
class RunStatus:
    """What the dashboard shows about the run itself."""

    phase: str = "starting"
    mission_time_s: float = 0.0
    error: str = ""
    events: list[str] = field(default_factory=list)


class MissionRunner:
    def __init__(self, mission: Mission, options: RunOptions) -> None:
        self.mission = mission
        self.options = options
        self.clock = GcsClock(options.speedup)
        self.timeline = MissionTimeline(mission)
        self.ids = mission.vehicle_ids
        self.fleet = Fleet(mission.origin.geo_point(), {vid: k + 1 for k, vid in enumerate(self.ids)})
        self.links: dict[str, VehicleLink] = {}
        self.tlog: TlogWriter | None = None
        self.status = RunStatus()
        self.trace = Trace(self.ids)
        self.truth_source = "SIM_STATE"
        self.processes: FleetProcesses | None = None
        self.last_commands: dict[str, SetpointCommand] = {}
        self._operator_go = {name: asyncio.Event() for name in ("arm", "takeoff", "start")}
        self._land_now = asyncio.Event()
        self._armed_by_us = False
        self.planner_tick_late_max_s = 0.0
        self._planner = None  # built in preflight
        self.planner_info: PlannerStepInfo | None = None  # the last step's plans and fallbacks (dashboard)
        self._fallbacks_logged: dict[str, int] = {}
        self.on_update: Callable[[], None] | None = None

    # ------------------------------------------------------------------ operator hooks
    def request(self, action: str) -> None:
        """Dashboard buttons: 'arm', 'takeoff', 'start' release the phases; 'land' ends the flight."""
        if action == "land":
            self._land_now.set()
        elif action in self._operator_go:
            self._operator_go[action].set()
        else:
            raise ValueError(f"unknown action {action!r}")

    async def _operator_gate(self, action: str) -> None:
        if self.options.operator:
            self._log(f"waiting for the operator: press '{action}'")
            await self._wait_event_or_land(self._operator_go[action])

    async def _wait_event_or_land(self, event: asyncio.Event) -> None:
        waiter = asyncio.ensure_future(event.wait())
        lander = asyncio.ensure_future(self._land_now.wait())
        done, pending = await asyncio.wait({waiter, lander}, return_when=asyncio.FIRST_COMPLETED)
        for p in pending:
            p.cancel()
        if lander in done:
            raise MissionAborted("landing requested by the operator")

    def _log(self, text: str) -> None:
        stamp = f"[{self.clock.now_s():8.2f}s]"
        self.status.events.append(f"{stamp} {text}")
        print(f"gcs {stamp} {text}", flush=True)

    # ------------------------------------------------------------------ run
    async def run(self) -> dict:
        wall0 = time.monotonic()
        error = ""
        flown = False
        heartbeat_task = None
        try:
            await self._open_links()
            if not self.options.attach:
                await self._refuse_stale_fleet()
                self.processes = start_fleet(
                    self.mission,
                    self.options.base_port,
                    self.options.speedup,
                    self.options.log_dir,
                    self.options.gcs_link,
                )
                self._log(f"started {len(self.ids)} SITL vehicles (logs in {self.options.log_dir})")
            self._start_tlog()
            heartbeat_task = asyncio.ensure_future(self._heartbeats())
            await self._connect()
            await self._preflight()
            await self._operator_gate("arm")
            await self._arm()
            await self._operator_gate("takeoff")
            await self._takeoff()
            await self._operator_gate("start")
            await self._start_offboard()
            flown = True
            await self._fly_formation()
        except MissionAborted as err:
            error = str(err)
            self._log(f"aborted: {error}")
        except (CommandFailed, TimeoutError, OSError) as err:
            error = str(err)
            if isinstance(err, CommandFailed) and err.vehicle in self.fleet.vehicles:
                texts = self.fleet[err.vehicle].status_texts
                if texts:  # the vehicle usually says why it refused
                    error += f" (vehicle says: {texts[-1][2]!r})"
            self._log(f"FAILED: {error}")
        finally:
            try:
                # Land only what this run armed: never command vehicles it refused to fly.
                if self._armed_by_us and any(self.fleet[v].armed for v in self.ids):
                    await self._land()
            except (CommandFailed, TimeoutError, MissionAborted) as err:
                error = error or str(err)
                self._log(f"FAILED while landing: {err}")
            self.status.error = error
            if heartbeat_task is not None:
                heartbeat_task.cancel()
            self.status.phase = "done"
            self._notify()
            if self.processes is not None:
                self.processes.stop()
            for link in self.links.values():
                if link.transport is not None:
                    link.transport.close()
            if self.tlog is not None:
                self.tlog.close()
        return self._report(error, flown, time.monotonic() - wall0)

    def _notify(self) -> None:
        if self.on_update is not None:
            self.on_update()

    def _set_phase(self, phase: str) -> None:
        self.status.phase = phase
        self._log(f"phase: {phase}")
        self._notify()

    async def _open_links(self) -> None:
        for k, vid in enumerate(self.ids):
            self.links[vid] = await open_link(
                vid,
                k + 1,
                self.options.base_port + k,
                self.clock,
                lambda v, msg: self.fleet.update(v, msg, self.clock.now_s()),
            )

    def _start_tlog(self) -> None:
        """One telemetry log of everything the GCS sends and hears, as MAVProxy keeps (started
        once the run is going ahead, so a refused run leaves no files)."""
        self.tlog = TlogWriter(self.options.log_dir / "gcs.tlog", append=False)
        for link in self.links.values():
            link.tlog = self.tlog

    async def _refuse_stale_fleet(self) -> None:
        """Before starting vehicles: nobody may be talking on our ports already (a fleet left
        running from an earlier session would be flown instead of, or with, ours)."""
        await asyncio.sleep(0.3)
        busy = [vid for vid, link in self.links.items() if link.peer_seen.is_set()]
        if busy:
            ports = [self.options.base_port + self.ids.index(v) for v in busy]
            raise OSError(
                f"vehicles are already talking on UDP port(s) {ports} ({', '.join(busy)}): another fleet is "
                "running; fly it with --attach, stop it (scripts/launch_fleet.sh --stop), or use --base-port"
            )

    def _check_conflicts(self) -> None:
        for vid, link in self.links.items():
            if link.conflict is not None:
                port = self.options.base_port + self.ids.index(vid)
                a, b = link.peer, link.conflict
                raise MissionAborted(
                    f"{vid}: two vehicles with sysid {link.sysid} talk to port {port} "
                    f"({a[0]}:{a[1]} and {b[0]}:{b[1]}); stop the stale one"
                )

    async def _heartbeats(self) -> None:
        """1 Hz GCS heartbeat on simulated time, like any ground station."""
        while True:
            for link in self.links.values():
                link.send_heartbeat()
            await self.clock.sleep(1.0)

    async def _for_all(self, fn) -> None:
        """Run fn(vehicle_id) for every vehicle concurrently; the first failure wins."""
        await asyncio.gather(*(fn(v) for v in self.ids))

    async def _wait_until(
        self, what: str, predicate: Callable[[], bool], timeout_s: float, poll_s: float = 0.1
    ) -> None:
        """Wait on simulated time; TimeoutError names what did not happen."""
        deadline = self.clock.now_s() + timeout_s
        while not predicate():
            self._check_conflicts()
            if self.clock.now_s() > deadline:
                raise TimeoutError(f"timed out after {timeout_s:g} s waiting for {what}")
            if self._land_now.is_set():
                raise MissionAborted("landing requested by the operator")
            await self.clock.sleep(poll_s)

    # ------------------------------------------------------------------ phases
    async def _connect(self) -> None:
        self._set_phase("connecting")
        deadline = time.monotonic() + self.options.connect_timeout_wall_s
        while not all(link.peer_seen.is_set() for link in self.links.values()):
            dead = self.processes.poll_dead() if self.processes else []
            if dead:
                k, code = dead[0]
                tail = self.processes.log_tail(k)
                raise OSError(f"{self.ids[k]}: the vehicle process exited with code {code}: {tail}")
            if time.monotonic() > deadline:
                silent = [vid for vid, link in self.links.items() if not link.peer_seen.is_set()]
                ports = [self.options.base_port + self.ids.index(v) for v in silent]
                raise TimeoutError(
                    f"no heartbeat from {', '.join(silent)} on UDP port(s) {ports} "
                    f"within {self.options.connect_timeout_wall_s:g} s"
                )
            await asyncio.sleep(0.1)
        self._log("all vehicles heard; waiting for their position fix and home")

        async def home(vid: str) -> None:
            # Home is set with the first position fix; ask until it comes (MAVSDK does the same).
            v = self.fleet[vid]
            deadline = self.clock.now_s() + HOME_TIMEOUT_S
            while v.home is None:
                if self.clock.now_s() > deadline:
                    raise TimeoutError(f"{vid}: no HOME_POSITION within {HOME_TIMEOUT_S:g} s (no fix?)")
                self.links[vid].request_message(MAV.MAVLINK_MSG_ID_HOME_POSITION)
                await self.clock.sleep(0.5)

        await self._for_all(home)

    async def _preflight(self) -> None:
        self._set_phase("preflight")
        # Build the planner now, on the ground: an MPC sets up its solvers here (and imports its
        # numerics), which in the middle of the offboard stream would be a stall of the GCS loop
        # (at 10x, 0.3 wall s is 3 simulated s: longer than the vehicles' offboard timeout).
        self._planner = make_planner(self.ids, self.mission.planner, limits=fleet_limits(self.mission))
        prepare = getattr(self._planner, "prepare", None)
        if prepare is not None:  # a planner that sets up per-obstacle solvers does it now
            prepare(len(self.mission.obstacles))

        async def params(vid: str) -> None:
            vehicle = self.mission.vehicles[self.ids.index(vid)]
            for name, value in limit_params(vehicle).items():
                await self.links[vid].set_param(name, value)

        await self._for_all(params)

    async def _arm(self) -> None:
        self._set_phase("arming")
        self._armed_by_us = True

        async def arm(vid: str) -> None:
            deadline = self.clock.now_s() + 20.0
            while True:
                try:
                    await self.links[vid].command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
                    return
                except CommandFailed as err:
                    # Pre-arm checks still running (position fix): try again, like a pilot would.
                    if err.reason != "TEMPORARILY_REJECTED" or self.clock.now_s() > deadline:
                        raise
                    await self.clock.sleep(0.5)

        await self._for_all(arm)

    async def _takeoff(self) -> None:
        self._set_phase("takeoff")
        alt = self.mission.takeoff_alt_m

        async def takeoff(vid: str) -> None:
            v = self.fleet[vid]
            link = self.links[vid]
            if v.codec is not None and v.codec.dialect == "ardupilot":
                # ArduCopter takes off inside GUIDED, with param7 in metres above home.
                await self._set_mode(vid, FlightMode.OFFBOARD)
                await link.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, alt)
                done = FlightMode.OFFBOARD
            else:
                # PX4: param7 is AMSL; the vehicle holds (TAKEOFF -> HOLD) when done.
                await link.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, v.home.alt_m + alt)
                done = FlightMode.HOLD
            # EXTENDED_SYS_STATE says TAKEOFF until the vehicle itself decides the climb is over,
            # so a stale mode in an earlier heartbeat cannot fool us.
            await self._wait_until(
                f"{vid} to finish its takeoff to {alt:g} m",
                lambda: v.mode_is(done) and v.landed_state == LANDED_STATE_IN_AIR,
                timeout_s=alt / 0.5 + 20.0,
            )

        await self._for_all(takeoff)

    async def _start_offboard(self) -> None:
        self._set_phase("starting formation")
        # What exists now is never garbage: keep collector pauses out of the 10 Hz loop. Done
        # while the vehicles still hold on their own: a full collection in a big process (a
        # test run, a notebook) takes long enough to starve an offboard stream.
        gc.collect()
        gc.freeze()
        holds = {
            vid: SetpointCommand(
                position_ned_m=self.fleet[vid].position_ned_m.copy(), yaw_rad=self.fleet[vid].yaw_rad
            )
            for vid in self.ids
        }
        end = self.clock.now_s() + PRE_OFFBOARD_STREAM_S
        while self.clock.now_s() < end:
            self._send_setpoints(holds)
            await self.clock.sleep(0.1)

        async def offboard(vid: str) -> None:
            await self._set_mode(vid, FlightMode.OFFBOARD)

        stream = asyncio.ensure_future(self._keep_streaming(holds))
        try:
            await self._for_all(offboard)
        finally:
            stream.cancel()

    async def _set_mode(self, vid: str, mode: FlightMode) -> None:
        """DO_SET_MODE in the vehicle's dialect, then wait for its heartbeat to show the mode."""
        v = self.fleet[vid]
        if v.codec is None:
            raise MissionAborted(f"{vid} announces no known autopilot (PX4 or ArduPilot) in its heartbeat")
        p2, p3 = v.codec.set_mode_params(mode)
        base = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV.MAV_MODE_FLAG_SAFETY_ARMED
        await self.links[vid].command(MAV.MAV_CMD_DO_SET_MODE, base, p2, p3)
        name = v.codec.name(v.codec.custom_mode(mode))
        await self._wait_until(f"{vid}'s heartbeat to show {name}", lambda: v.mode_is(mode), timeout_s=3.0)

    async def _keep_streaming(self, commands: dict[str, SetpointCommand]) -> None:
        while True:
            self._send_setpoints(commands)
            await self.clock.sleep(0.1)

    def _send_setpoints(self, commands: dict[str, SetpointCommand]) -> None:
        for vid, cmd in commands.items():
            v = self.fleet[vid]
            self.links[vid].send_setpoint(cmd, v.home_offset_ned_m)
        self.last_commands = dict(commands)

    def _observations(self, now_s: float) -> dict[str, VehicleObservation]:
        obs = {}
        for v in self.fleet:
            if v.position_ned_m is None or time.monotonic() - v.last_heartbeat_wall_s > HEARTBEAT_TIMEOUT_S:
                continue  # the planner plans without a vehicle it cannot hear
            obs[v.id] = VehicleObservation(
                v.estimate_at(now_s),
                v.velocity_ned_mps.copy(),
                v.yaw_rad,
                v.controller_saturated_axes,
                v.controller_hedge_radps2,
            )
        return obs

    def _record(self, t_mission_s: float, now_s: float) -> None:
        pos, vel = [], []
        for v in self.fleet:
            truth = v.truth_at(now_s)
            if truth is None:
                self.truth_source = "estimate (vehicles send no SIM_STATE)"
                truth = (v.position_ned_m, v.velocity_ned_mps)
            pos.append(truth[0])
            vel.append(truth[1])
        self.trace.add(t_mission_s, np.stack(pos), np.stack(vel))

    async def _fly_formation(self) -> None:
        self._set_phase("formation")
        planner = self._planner
        period_s = 1.0 / planner.rate_hz
        duration = self.mission.duration_s
        t0 = self.clock.now_s()
        steps = int(round(duration * planner.rate_hz))
        for k in range(steps + 1):
            t_mission = k * period_s
            await self.clock.sleep_until(t0 + t_mission)
            now = self.clock.now_s()
            # How late this tick runs (simulated s): at speed-up K a stall of d wall seconds is
            # K d here, and the vehicles fail over after COM_OF_LOSS_T without setpoints.
            self.planner_tick_late_max_s = max(self.planner_tick_late_max_s, now - (t0 + t_mission))
            self.status.mission_time_s = t_mission
            self._record(t_mission, now)
            self._check_vehicles(now)
            if k == steps:
                break
            obs = self._observations(now)
            commands = await self._planner_step(planner, t_mission, obs)
            self.planner_info = planner.last_info
            self.trace.add_planner_step(planner.last_info)
            for vid, kind in planner.last_info.fallbacks.items():
                self._log_fallback(vid, kind)
            self._send_setpoints(commands)
            if k % max(1, int(planner.rate_hz)) == 0:
                self._notify()
        self._log(f"formation phase complete (t = {duration:g} s)")

    async def _planner_step(self, planner, t_mission: float, obs) -> dict[str, SetpointCommand]:
        """One planner step in a worker thread (OSQP and numpy release the GIL), so that a long
        solve (an MPC's horizon search, a hard QP) does not freeze the loop: telemetry keeps
        being read, heartbeats keep going, and the last setpoints are re-sent every 0.1
        simulated s, as the vehicles' offboard rules demand, until the new ones are ready."""
        reference = self.timeline.reference(t_mission)
        step = asyncio.ensure_future(asyncio.to_thread(planner.step, t_mission, obs, reference))
        keepalive_wall_s = STREAM_KEEPALIVE_S / self.clock.speedup
        while True:
            done, _ = await asyncio.wait({step}, timeout=keepalive_wall_s)
            if done:
                return step.result()
            self._send_setpoints(self.last_commands)

    def _log_fallback(self, vid: str, kind: str) -> None:
        """Say when a vehicle's plan falls back (the first few times, then every 50th: a solver
        that keeps failing must be visible without flooding the log)."""
        n = self._fallbacks_logged.get(vid, 0) + 1
        self._fallbacks_logged[vid] = n
        if n <= 3 or n % 50 == 0:
            self._log(f"{vid}: planner fell back to {kind.replace('_', ' ')} (fallback {n} for {vid})")

    def _check_vehicles(self, now_s: float) -> None:
        if self._land_now.is_set():
            raise MissionAborted("landing requested by the operator")
        self._check_conflicts()
        for v in self.fleet:
            if not v.mode_is(FlightMode.OFFBOARD):
                last = v.status_texts[-1][2] if v.status_texts else ""
                raise MissionAborted(f"{v.id} left offboard control (now {v.mode}; vehicle says: {last!r})")
            silent_s = time.monotonic() - v.last_heartbeat_wall_s
            if silent_s > HEARTBEAT_TIMEOUT_S:
                raise MissionAborted(f"{v.id}: link lost (no heartbeat for {silent_s:.1f} s)")

    async def _land(self) -> None:
        self._set_phase("landing")
        airborne = [vid for vid in self.ids if self.fleet[vid].armed]

        async def land(vid: str) -> None:
            v = self.fleet[vid]
            await self.links[vid].command(MAV.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, 0, 0, 0)
            await self._wait_until(
                f"{vid} to land and disarm",
                lambda: not v.armed,
                timeout_s=self.mission.takeoff_alt_m / 0.5 + 30.0,
            )

        self._land_now.clear()
        await asyncio.gather(*(land(v) for v in airborne))
        self._log("all vehicles landed and disarmed")

    # ------------------------------------------------------------------ report
    def _report(self, error: str, flown: bool, wall_s: float) -> dict:
        metrics = None
        if flown and len(self.trace.t_s) >= 2:
            metrics = compute_metrics(self.trace, self.mission)
            metrics["truth_source"] = self.truth_source
            metrics["vehicle_clock_lag_max_s"] = max(abs(v.clock_lag_s) for v in self.fleet)
            metrics["planner_tick_late_max_s"] = self.planner_tick_late_max_s
        ok = not error and metrics is not None and criteria_held(metrics)
        return {
            "ok": ok,
            "mission": self.mission.name,
            "error": error or None,
            "sim_duration_s": self.trace.t_s[-1] if self.trace.t_s else 0.0,
            "wall_duration_s": wall_s,
            "speedup": self.options.speedup,
            "vehicles": [
                {
                    "id": v.id,
                    "sysid": v.sysid,
                    "port": self.options.base_port + k,
                    "mode": v.mode,
                    "armed": v.armed,
                    "clock_lag_s": v.clock_lag_s,
                    "load_permille": v.load_permille,  # the vehicle's own CPU use (SYS_STATUS load)
                    "status_texts": [t for _, _, t in v.status_texts],
                }
                for k, v in enumerate(self.fleet)
            ],
            "events": self.status.events,
            "metrics": metrics,
        }
