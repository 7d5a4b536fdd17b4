"""The mission executor: connect, preflight, arm, take off, fly the formation, land, report
(the phases around the formation are in gcs/phases.py).

Phases follow the Liao 2014 flight procedure (docs/methods/liao2014_potential_field.md §4.2):
the ground station commands takeoff, the vehicles climb and hover at their own positions,
then the "formation" command starts the mission clock (t = 0) and the planner streams
setpoints at its rate until
`duration_s`; then every vehicle lands. Flight waits run on the GCS clock (simulated time);
command retries and link loss are about the network and run on the wall clock.

Two clocks (gcs/clock.py): `lockstep` (the default) makes the GCS the fleet's time master
(gcs/link/lockstep_master.py), so a run is a function of its mission and seed; `wall` paces
everyone by the wall clock at a speed-up, for tools that cannot take part in lockstep, and
warns when someone falls behind (the run is then not faithful to the mission).

Failures are reported, never swallowed: a refused or unacknowledged command raises
CommandFailed naming the vehicle and the command; the run then lands whoever is flying and
writes a report with ok = false and the error. A vehicle whose link is lost, whose process died
or which left OFFBOARD is dropped from the formation with its own failsafe and may rejoin
(gcs/degradation.py, gcs/recovery.py); the others fly on while `min_vehicles` remain.
"""

from __future__ import annotations

import asyncio
import hashlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs import phases
from gcs.clock import ClockFailed, LockstepClock, WallClock
from gcs.clock_report import clock_report
from gcs.degradation import Degradation, DegradationPolicy, how_it_ended
from gcs.fleet import Fleet
from gcs.launcher import DEFAULT_BASE_PORT, FleetProcesses, start_fleet
from gcs.link.lockstep_master import LockstepMaster
from gcs.link.stranger_watch import StrangerWatch
from gcs.link.vehicle_link import CommandFailed, VehicleLink, open_link
from gcs.link_health import link_silence
from gcs.mission.schema import Mission
from gcs.mission.timeline import MissionTimeline
from gcs.mission.vehicle_config import (
    AIRBORNE_START_S,
    airborne_fleet,
)
from gcs.operator_commands import OperatorCommands
from gcs.phases import LandingIncomplete, MissionAborted
from gcs.planners.base import Planner, PlannerStepInfo, SetpointCommand, VehicleObservation
from gcs.recovery import command_failsafe, rejoin
from gcs.replay_log import ReplayLogWriter, start_replay_log
from gcs.report import Trace, compute_metrics, criteria_held, timing_metrics
from gcs.resume import take_over
from gcs.run_state import ResumePoint, RunStateWriter
from mavproto.lockstep import master_port_for
from mavproto.modes import FlightMode
from mavproto.signing import load_key_file
from mavproto.tlog import TlogWriter

STREAM_KEEPALIVE_S = 0.1  # simulated; re-send the last setpoints this often while a planner step runs
# Wall mode: warn when a vehicle's simulated time lags the GCS's by more than this, or a
# planner tick runs later than one planner period (then the run is not what the mission says).
WALL_LAG_WARN_S = 0.5
WALL_WARN_EVERY_WALL_S = 10.0
# The report's phases: each runner phase counts towards one of these.
PHASE_OF = {
    "connecting": "connect",
    "preflight": "preflight",
    "arming": "preflight",
    "takeoff": "takeoff",
    "starting formation": "takeoff",
    "formation": "formation",
    "resuming": "resume",
    "landing": "landing",
}


@dataclass
class RunOptions:
    # Wall clock: simulated seconds per wall second. Lockstep: at most that many (None: as fast
    # as the slowest participant allows).
    speedup: float | None = 1.0
    clock: str = "lockstep"  # "lockstep" | "wall"
    base_port: int = DEFAULT_BASE_PORT
    attach: bool = False  # fly vehicles that are already running instead of starting them
    log_dir: Path = Path("runs")
    gcs_link: bool = False  # launched vehicles also stream to 14550 (QGroundControl)
    operator: bool = False  # wait for the dashboard's buttons before arming, takeoff and start
    connect_timeout_wall_s: float = 30.0
    vehicle_lost_wall_s: float = 3.0  # lockstep: a vehicle silent this long leaves the barrier
    vehicles_per_process: int | None = None  # None: gcs.launcher.process_groups decides
    signing_key_file: Path | None = None  # MAVLink 2 signing (mavproto/signing.py), passed to vehicles
    resume: ResumePoint | None = None  # take an interrupted mission over (gcs/resume.py; with attach)

    def __post_init__(self) -> None:
        if self.clock not in ("lockstep", "wall"):
            raise ValueError(f"clock must be 'lockstep' or 'wall', got {self.clock!r}")
        if self.speedup is None and self.clock == "wall":
            raise ValueError("the wall clock needs a speed-up (a number > 0); 'max' is for lockstep")
        if self.speedup is not None and not (self.speedup > 0 and math.isfinite(self.speedup)):
            raise ValueError(f"speedup must be a number > 0, got {self.speedup}")
        if self.resume is not None and not self.attach:
            raise ValueError("resume takes over a fleet in the air: it needs attach (--attach)")


@dataclass
class RunStatus:
    """What the dashboard shows about the run itself."""

    phase: str = "starting"
    mission_time_s: float = 0.0
    error: str = ""
    events: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)  # strangers on a vehicle's link (see the log)


def _floats(xs) -> list[float] | None:
    return None if xs is None else [float(x) for x in xs]


class MissionRunner:
    def __init__(self, mission: Mission, options: RunOptions) -> None:
        self.mission = mission
        self.options = options
        self.lockstep = options.clock == "lockstep"
        self.clock: LockstepClock | WallClock
        if self.lockstep:
            self.clock = LockstepClock(options.speedup)
        else:
            assert options.speedup is not None, "the wall clock needs a speed-up (the CLI refuses 'max')"
            self.clock = WallClock(options.speedup)
        if isinstance(self.clock, LockstepClock) and mission.planner.latency_s != "measured":
            # Lockstep: what the GCS sends reaches the vehicles this much later (simulated), the
            # planner's setpoints included: a fixed link and solve delay, the same in every run.
            self.clock.set_uplink_latency(float(mission.planner.latency_s))
        self.master: LockstepMaster | None = None
        self.timeline = MissionTimeline(mission)
        self.ids = mission.vehicle_ids
        self.fleet = Fleet(mission.origin.geo_point(), {vid: k + 1 for k, vid in enumerate(self.ids)})
        self.links: dict[str, VehicleLink] = {}
        self.tlog: TlogWriter | None = None
        self.replay_log: ReplayLogWriter | None = None  # what a replay needs besides the tlog
        self.status = RunStatus()
        self.trace = Trace(self.ids)
        self.truth_source = "SIM_STATE"
        self.processes: FleetProcesses | None = None
        self.last_commands: dict[str, SetpointCommand] = {}
        self._operator_go = {name: asyncio.Event() for name in ("arm", "takeoff", "start")}
        self._land_now = asyncio.Event()
        self.operator = OperatorCommands(self)  # the dashboard's commands (gcs/operator_commands.py)
        self._armed_by_us = False
        self.planner_tick_late_max_s = 0.0
        self._planner: Planner | None = None  # built in preflight
        self.planner_info: PlannerStepInfo | None = None  # the last step's plans and fallbacks (dashboard)
        self._fallbacks_logged: dict[str, int] = {}
        self.on_update: Callable[[], None] | None = None
        m = mission
        policy = DegradationPolicy(m.vehicle_failsafe, m.rejoin, m.min_vehicles, m.on_vehicle_lost == "abort")
        self.degradation = Degradation(self.ids, policy)
        self._recovering: dict[str, asyncio.Future] = {}  # failsafe or rejoin under way, per vehicle
        self._phase_marks: list[tuple[str, float, float, float]] = []  # (phase, sim s, wall s, GCS CPU s)
        self._latency = mission.planner.latency_s  # seconds, or "measured"
        self.unfaithful: list[str] = []  # wall clock: what fell behind, when
        self.wall_lag_max_s = 0.0
        self._last_wall_warning = -math.inf
        self._conflicts_told: set[tuple[str, int]] = set()
        self.formation_after_boot_s: float | None = None  # a fleet booted in flight: when t = 0 came
        self.not_landed: list[str] = []  # vehicles the landing could not bring down (phases.land_all)
        self.handed_back: list[str] = []  # planes left in RTL at the end instead of landed (ArduPlane)
        # The run's state for a later --resume (gcs/run_state.py), from the first phase on.
        self.state = RunStateWriter(options.log_dir, mission, options.clock)
        self._state_started = False
        self.resumed: dict | None = None  # what a resumed run took over (gcs/resume.py)
        self._mission_time_s: float | None = None if options.resume is None else options.resume.mission_time_s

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

    def _in_offboard(self, vid: str) -> Callable[[], bool]:
        return lambda: self.fleet[vid].mode_is(FlightMode.OFFBOARD)

    def _warn(self, text: str) -> None:
        """A stranger on a link: logged and in the report's `warnings`, the mission goes on."""
        self.status.warnings.append(text)
        self._log(f"WARNING {text}")

    def _log(self, text: str) -> None:
        stamp = f"[{self.clock.now_s():8.2f}s]"
        self.status.events.append(f"{stamp} {text}")
        print(f"gcs {stamp} {text}", flush=True)
        if self.replay_log is not None:
            self.replay_log.log(self.clock.now_s(), text)

    # ------------------------------------------------------------------ run
    async def run(self) -> dict:
        wall0 = time.monotonic()
        error = ""
        flown = False
        heartbeat_task = None
        try:
            await self._open_links()
            if isinstance(self.clock, LockstepClock):
                self.master = LockstepMaster(
                    self.clock,
                    self.links,
                    {vid: master_port_for(self.options.base_port + k) for k, vid in enumerate(self.ids)},
                    self._log,
                    self._on_vehicle_lost,
                    self.options.vehicle_lost_wall_s,
                )
                await self.master.open()
            if not self.options.attach:
                await self._refuse_stale_fleet()
                self.processes = start_fleet(
                    self.mission,
                    self.options.base_port,
                    self.options.speedup,
                    self.options.log_dir,
                    self.options.gcs_link,
                    lockstep=self.lockstep,
                    per_process=self.options.vehicles_per_process,
                    signing_key_file=self.options.signing_key_file,
                )
                self._log(f"started {len(self.ids)} SITL vehicles (logs in {self.options.log_dir})")
            self._start_tlog()
            heartbeat_task = asyncio.ensure_future(self._heartbeats())
            await phases.connect(self)
            await phases.preflight(self)
            if self.options.resume is not None:
                await take_over(self, self.options.resume)
            else:
                await self._operator_gate("arm")
                await phases.arm_all(self)
                await self._operator_gate("takeoff")
                await phases.take_off_all(self)
                await self._operator_gate("start")
                await phases.start_offboard(self)
            flown = True
            await self._fly_formation(self._mission_time_s or 0.0)
        except MissionAborted as err:
            error = str(err)
            self._log(f"aborted: {error}")
        except (CommandFailed, TimeoutError, OSError, ClockFailed) as err:
            error = str(err)
            if isinstance(err, CommandFailed) and err.vehicle in self.fleet.vehicles:
                texts = self.fleet[err.vehicle].status_texts
                if texts:  # the vehicle usually says why it refused
                    error += f" (vehicle says: {texts[-1][2]!r})"
            self._log(f"FAILED: {error}")
        finally:
            try:
                # Land only what this run armed: never command vehicles it refused to fly.
                if self._armed_by_us and any(self.fleet[v].armed for v in self.flying_ids):
                    if self.operator.fleet_return:
                        await self.operator.return_all()
                    else:
                        await phases.land_all(self)
            except (CommandFailed, TimeoutError, MissionAborted, ClockFailed, LandingIncomplete) as err:
                error = error or str(err)
                self._log(f"FAILED while landing: {err}")
            self.status.error = error
            if error:
                self.degradation.error(self.clock.now_s(), error)
            if self._armed_by_us:  # this run flew the fleet and landed it: nothing left to resume
                self._write_state(ended=f"aborted: {error}" if error else "completed")
            if heartbeat_task is not None:
                heartbeat_task.cancel()
            self._mark_phase("done")
            self.status.phase = "done"
            self._notify()
            if self.master is not None:
                await self.master.stop()
            if self.processes is not None:
                self.processes.stop()
            for link in self.links.values():
                if link.transport is not None:
                    link.transport.close()
            if self.tlog is not None:
                self.tlog.close()
            if self.replay_log is not None:
                self.replay_log.phase(self.clock.now_s(), "done")
                self.replay_log.close()
        return self._report(error, flown, time.monotonic() - wall0)

    def _notify(self) -> None:
        if self.on_update is not None:
            self.on_update()

    def _set_phase(self, phase: str) -> None:
        self.status.phase = phase
        self._state_started = True
        self._write_state()
        self._mark_phase(phase)
        if self.replay_log is not None:
            self.replay_log.phase(self.clock.now_s(), phase)
        self._log(f"phase: {phase}")
        self._notify()

    def _write_state(self, ended: str | None = None) -> None:
        """The run's state for a later --resume (atomic; gcs/run_state.py)."""
        if self._state_started:
            self.state.write(self.status.phase, self.clock.now_s(), self._mission_time_s, self.lost, ended)

    def _mark_phase(self, phase: str) -> None:
        self._phase_marks.append((phase, self.clock.now_s(), time.monotonic(), time.process_time()))

    def _phases(self) -> dict[str, dict[str, float]]:
        """Simulated and wall seconds spent in each phase of the report (PHASE_OF), and the CPU
        seconds the GCS process used meanwhile."""
        out: dict[str, dict[str, float]] = {}
        for (phase, sim0, wall0, cpu0), (_, sim1, wall1, cpu1) in zip(
            self._phase_marks, self._phase_marks[1:]
        ):
            name = PHASE_OF.get(phase)
            if name is not None:
                entry = out.setdefault(name, {"sim_s": 0.0, "wall_s": 0.0, "gcs_cpu_s": 0.0})
                entry["sim_s"] += sim1 - sim0
                entry["wall_s"] += wall1 - wall0
                entry["gcs_cpu_s"] += cpu1 - cpu0
        return out

    # ------------------------------------------------------------------ lost vehicles
    @property
    def lost(self) -> dict[str, tuple[float, str]]:
        """Vehicles out of the formation now: id -> (simulated time, why)."""
        return self.degradation.out

    def _on_vehicle_lost(self, vid: str, why: str) -> None:
        """One vehicle is out: its failsafe (in the background), the rest fly on (or abort)."""
        v = self.fleet[vid]
        landing = self.status.phase == "landing"  # then the landing is its action (phases.land_vehicle)
        action = self.degradation.drop(vid, self.clock.now_s(), why, v.position_ned_m, v.mode, not landing)
        if landing:
            self._log(f"{vid}: {why}")
            self._notify()
            return
        if action is None:
            return
        self._log(f"{vid}: {why}; out of the formation, failsafe {action}; flying on without it")
        if self._armed_by_us and vid not in self._recovering:
            self._recovering[vid] = asyncio.ensure_future(command_failsafe(self, vid, action))
        self._notify()

    def _link_silence(self, v, raw: bool = False) -> str:
        """Why a vehicle's link counts as lost, or "" (gcs/link_health.py: anything heard, and
        the heartbeat at a longer timeout; wall seconds, or simulated ones in lockstep)."""
        if v.id in self.lost and not raw:
            return self.lost[v.id][1]
        if not v.connected or (raw and self.master is not None and bool(self.master.vehicles[v.id].lost)):
            return ""
        if isinstance(self.clock, LockstepClock):
            return link_silence(self.clock.now_s(), v.last_heard_s, v.last_heartbeat_s, "simulated s")
        return link_silence(time.monotonic(), v.last_heard_wall_s, v.last_heartbeat_wall_s)

    def _check_links(self) -> None:
        for v in self.fleet:
            if v.id not in self.lost:
                why = self._link_silence(v)
                if why:
                    self._on_vehicle_lost(v.id, f"link lost ({why})")
        problem = self.degradation.fleet_problem()
        if problem and self.status.phase != "landing":
            raise MissionAborted(problem)

    @property
    def flying_ids(self) -> list[str]:
        return [vid for vid in self.ids if vid not in self.lost]

    async def _open_links(self) -> None:
        key = None if self.options.signing_key_file is None else load_key_file(self.options.signing_key_file)
        for k, vid in enumerate(self.ids):
            self.links[vid] = await open_link(
                vid,
                k + 1,
                self.options.base_port + k,
                self.clock,
                lambda v, msg: self.fleet.update(v, msg, self.clock.now_s()),
                signing_key=key,
                watch=StrangerWatch(vid, self._warn, self._in_offboard(vid)),
            )

    def _start_tlog(self) -> None:
        """One telemetry log of everything the GCS sends and hears, as MAVProxy keeps (started
        once the run is going ahead, so a refused run leaves no files; a resumed run appends)."""
        resuming = self.options.resume is not None
        self.tlog = TlogWriter(self.options.log_dir / "gcs.tlog", append=resuming)
        for link in self.links.values():
            link.tlog = self.tlog
        self.replay_log = start_replay_log(self)

    async def _refuse_stale_fleet(self) -> None:
        """Before starting vehicles: nobody may be talking on our ports already (a fleet left
        running from an earlier session would be flown instead of, or with, ours). Lockstep
        vehicles waiting for a master repeat their hello every 0.5 s on the clock ports."""
        await asyncio.sleep(0.6 if self.master is not None else 0.3)
        waiting = self.master.heard_ids() if self.master is not None else set()
        busy = [vid for vid, link in self.links.items() if link.peer_seen.is_set() or vid in waiting]
        if busy:
            ports = [self.options.base_port + self.ids.index(v) for v in busy]
            raise OSError(
                f"vehicles are already talking on UDP port(s) {ports} ({', '.join(busy)}): another fleet is "
                "running; fly it with --attach, stop it (scripts/launch_fleet.sh --stop), or use --base-port"
            )

    def _check_conflicts(self) -> None:
        """A second address speaking with a vehicle's sysid (a stale vehicle, or a spoofed
        heartbeat) is logged once per address and ignored: the link keeps its live peer (the
        link refuses the other address), and one stranger's frame is no reason to abort."""
        for vid, link in self.links.items():
            if link.conflict is not None:
                a, b = link.peer or ("?", 0), link.conflict
                link.conflict = None
                if b in self._conflicts_told:
                    continue
                self._conflicts_told.add(b)
                port = self.options.base_port + self.ids.index(vid)
                self._warn(
                    f"{vid}: a second address claims sysid {link.sysid} on port {port} "
                    f"({b[0]}:{b[1]}, flying {a[0]}:{a[1]}); ignored (a stale vehicle or a spoofer?)"
                )

    async def _heartbeats(self) -> None:
        """1 Hz GCS heartbeat on simulated time, like any ground station."""
        while True:
            for link in self.links.values():
                link.send_heartbeat()
            if self.replay_log is not None:
                self.replay_log.clock(self.clock.now_s())
            await self.clock.sleep(1.0)

    async def _for_all(self, fn) -> None:
        """Run fn(vehicle_id) for every vehicle still flying, concurrently; the first failure wins,
        except a failure of a vehicle whose link was lost meanwhile (it is flown on without)."""
        ids = self.flying_ids
        results = await asyncio.gather(*(fn(v) for v in ids), return_exceptions=True)
        for vid, result in zip(ids, results):
            if isinstance(result, BaseException):
                self._check_links()
                if vid in self.lost and not self.degradation.fleet_problem():
                    continue
                raise result

    async def _wait_until(
        self, what: str, predicate: Callable[[], bool], timeout_s: float, poll_s: float = 0.1
    ) -> None:
        """Wait on simulated time; TimeoutError names what did not happen."""
        deadline = self.clock.now_s() + timeout_s
        while not predicate():
            self._check_conflicts()
            self._check_links()
            if self.clock.now_s() > deadline:
                raise TimeoutError(f"timed out after {timeout_s:g} s waiting for {what}")
            if self._land_now.is_set():
                raise MissionAborted("landing requested by the operator")
            await self.clock.sleep(poll_s)

    def _send_setpoints(self, commands: dict[str, SetpointCommand]) -> None:
        for vid, cmd in commands.items():
            if vid in self.lost:
                continue
            v = self.fleet[vid]
            home = v.home_offset_ned_m
            assert home is not None, "setpoints follow the home wait"
            self.links[vid].send_setpoint(cmd, home, dialect=v.codec.dialect if v.codec else "px4")
        self.last_commands = dict(commands)

    def _observations(self, now_s: float) -> dict[str, VehicleObservation]:
        obs = {}
        for v in self.fleet:
            if v.position_ned_m is None or self._link_silence(v):
                continue  # the planner plans without a vehicle it cannot hear
            obs[v.id] = VehicleObservation(
                v.estimate_at(now_s),
                v.velocity_ned_mps.copy(),
                v.yaw_rad,
                v.controller_saturated_axes,
                v.controller_hedge_radps2,
                (v.attitude_rpy_rad[0], v.attitude_rpy_rad[1]),
                v.controller_nn_weight_norm,
            )
        return obs

    def _record(self, t_mission_s: float, now_s: float) -> None:
        pos, vel = [], []
        for v in self.fleet:
            if v.id in self.lost:  # what a lost vehicle does is unknown: out of the metrics
                pos.append(np.full(3, np.nan))
                vel.append(np.full(3, np.nan))
                continue
            truth = v.truth_at(now_s)
            if truth is None:
                self.truth_source = "estimate (vehicles send no SIM_STATE)"
                truth = (v.position_ned_m, v.velocity_ned_mps)
            pos.append(truth[0])
            vel.append(truth[1])
        self.trace.add(t_mission_s, np.stack(pos), np.stack(vel))

    async def _fly_formation(self, start_s: float = 0.0) -> None:
        """The formation from mission time start_s (0, or where a resumed mission stood)."""
        self._set_phase("formation")
        planner = self._planner
        assert planner is not None, "the planner is built in preflight"
        period_s = 1.0 / planner.rate_hz
        duration = self.mission.duration_s
        k0 = int(round(start_s * planner.rate_hz))
        t0 = self.clock.now_s() - k0 * period_s
        steps = int(round(duration * planner.rate_hz))
        for k in range(k0, steps + 1):
            t_mission = k * period_s
            await self.clock.sleep_until(t0 + t_mission)
            t0 += await self.operator.hold_while_held()  # Hold: the mission clock stands still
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
            if self.replay_log is not None:
                self.replay_log.step(now, t_mission, self.trace, planner.last_info, self.lost)
            for vid, kind in planner.last_info.fallbacks.items():
                self._log_fallback(vid, kind)
            if isinstance(self.clock, LockstepClock) and self._latency == "measured":
                self.clock.set_uplink_latency(max(planner.last_info.solve_ms, 0.0) * 1e-3)
            self._send_setpoints(commands)
            if isinstance(self.clock, WallClock):
                self._watch_wall_clock(now - (t0 + t_mission), period_s)
            if k % max(1, int(planner.rate_hz)) == 0:
                self._mission_time_s = t_mission
                self._write_state()
                self._notify()
        self._write_state(ended="formation completed")
        self._log(f"formation phase complete (t = {duration:g} s)")

    async def _planner_step(self, planner, t_mission: float, obs) -> dict[str, SetpointCommand]:
        """One planner step in a worker thread (OSQP and numpy release the GIL), so that a long
        solve (an MPC's horizon search, a hard QP) does not freeze the loop: telemetry keeps
        being read and heartbeats keep going. On the wall clock the last setpoints are re-sent
        every 0.1 simulated s, as the vehicles' offboard rules demand, until the new ones are
        ready; in lockstep simulated time waits for the step instead."""
        reference = self.timeline.reference(t_mission)
        if isinstance(self.clock, LockstepClock):
            async with self.clock.busy():
                return await asyncio.to_thread(planner.step, t_mission, obs, reference)
        step = asyncio.ensure_future(asyncio.to_thread(planner.step, t_mission, obs, reference))
        keepalive_wall_s = STREAM_KEEPALIVE_S / self.clock.speedup
        while True:
            done, _ = await asyncio.wait({step}, timeout=keepalive_wall_s)
            if done:
                return step.result()
            self._send_setpoints(self.last_commands)

    def _watch_wall_clock(self, tick_late_s: float, period_s: float) -> None:
        """Wall clock: say so, while running, when the vehicles or the planner fall behind."""
        assert isinstance(self.clock, WallClock)
        lag_s = max((v.clock_lag_s for v in self.fleet if v.id not in self.lost), default=0.0)
        self.wall_lag_max_s = max(self.wall_lag_max_s, lag_s)
        problems = []
        if lag_s > WALL_LAG_WARN_S:
            slowest = max((v for v in self.fleet if v.id not in self.lost), key=lambda v: v.clock_lag_s)
            problems.append(f"{slowest.id} is {lag_s:.2f} simulated s behind the GCS")
        if tick_late_s > period_s:
            problems.append(f"a planner tick ran {tick_late_s:.2f} simulated s late")
        if not problems:
            return
        text = "; ".join(problems)
        if not self.unfaithful or len(self.unfaithful) < 20:
            self.unfaithful.append(f"t = {self.status.mission_time_s:.1f} s: {text}")
        now = time.monotonic()
        if now - self._last_wall_warning > WALL_WARN_EVERY_WALL_S:
            self._last_wall_warning = now
            self._log(
                f"WARNING: the machine does not keep up at {self.clock.speedup:g}x ({text}): this run is not "
                "faithful to the mission; lower --speedup or use --clock lockstep"
            )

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
        self._check_links()
        for v in self.fleet:
            task = self._recovering.get(v.id)
            if task is not None and task.done():
                del self._recovering[v.id]
            if v.id in self.lost:
                if (
                    task is None
                    and not self._link_silence(v, raw=True)
                    and self.degradation.may_rejoin(v.id, v.armed)
                ):
                    self._recovering[v.id] = asyncio.ensure_future(rejoin(self, v.id))
            elif not v.mode_is(FlightMode.OFFBOARD) and task is None:
                last = v.status_texts[-1][2] if v.status_texts else ""
                self._on_vehicle_lost(v.id, f"left offboard control (now {v.mode}; vehicle says: {last!r})")
        problem = self.degradation.fleet_problem()
        if problem:
            raise MissionAborted(problem)

    # ------------------------------------------------------------------ report
    def _report(self, error: str, flown: bool, wall_s: float) -> dict:
        metrics = None
        if flown and len(self.trace.t_s) >= 2:
            metrics = compute_metrics(self.trace, self.mission)
            metrics["truth_source"] = self.truth_source
        # A vehicle left in the air is never a good run, however well the formation flew.
        ok = not error and metrics is not None and criteria_held(metrics) and not self.not_landed
        digests = {v.id: v.sim_state_digest.hexdigest() for v in self.fleet}
        fleet_digest = hashlib.sha256("".join(digests[vid] for vid in self.ids).encode()).hexdigest()
        return {
            "ok": ok,
            "mission": self.mission.name,
            "error": error or None,
            "sim_duration_s": self.trace.t_s[-1] if self.trace.t_s else 0.0,
            "mission_time_start_s": self.trace.t_s[0] if self.trace.t_s else None,
            "resumed": self.resumed,
            "wall_duration_s": wall_s,
            "speedup": self.options.speedup,
            "clock": self._clock_report(),
            "trajectory_digest": fleet_digest,
            "phases": self._phases(),
            "not_landed": self.not_landed,
            "vehicles_lost": [
                {"id": vid, "sim_time_s": t_s, "reason": why} for vid, (t_s, why) in self.lost.items()
            ],
            "vehicles": [
                {
                    "id": v.id,
                    "sysid": v.sysid,
                    "port": self.options.base_port + k,
                    "mode": v.mode,
                    "armed": v.armed,
                    # last heard, in the mission's frame, and its home there
                    "position_ned_m": _floats(v.position_ned_m),
                    "home_ned_m": _floats(v.home_offset_ned_m),
                    "link_lost": v.id in self.lost,
                    "clock_lag_s": v.clock_lag_s,
                    "load_permille": v.load_permille,  # the vehicle's own CPU use (SYS_STATUS load)
                    "sim_state_samples": v.sim_state_samples,
                    "trajectory_digest": digests[v.id],
                    "status_texts": [t for _, _, t in v.status_texts],
                }
                for k, v in enumerate(self.fleet)
            ],
            "events": self.status.events,
            "vehicle_outcomes": self.degradation.report(
                {v.id: how_it_ended(v, v.id in self.lost, v.id in self.handed_back) for v in self.fleet}
            ),
            "errors": [{"sim_time_s": t, "error": e} for t, e in self.degradation.errors],
            "warnings": self.status.warnings,
            "plane_start": self._plane_start_report(),
            "metrics": metrics,
            "timing": {
                **timing_metrics(self.trace),
                "planner_tick_late_max_s": self.planner_tick_late_max_s,
                "vehicle_clock_lag_max_s": max(abs(v.clock_lag_s) for v in self.fleet),
            },
        }

    def _plane_start_report(self) -> dict | None:
        """How the planes started, and (a fleet booted in flight) when the formation began."""
        if not any(v.type == "plane" for v in self.mission.vehicles):
            return None
        out: dict = {"mode": self.mission.plane_start, "handed_back_to_rtl": self.handed_back}
        if airborne_fleet(self.mission):
            out["formation_after_boot_s"] = self.formation_after_boot_s
            out["batch_formation_after_boot_s"] = AIRBORNE_START_S
        if self.trace.t_s:  # where each vehicle was at t = 0 (truth), to compare with the batch simulator
            pos, vel = self.trace.truth_ned_m[0], self.trace.truth_velocity_ned_mps[0]
            out["at_t0"] = {
                vid: {"position_ned_m": p.tolist(), "velocity_ned_mps": u.tolist()}
                for vid, p, u in zip(self.ids, pos, vel)
            }
        return out

    def _clock_description(self) -> str:
        if isinstance(self.clock, WallClock):
            return f"wall clock at {self.clock.speedup:g}x"
        cap = self.clock.speedup_cap
        return "lockstep, uncapped" if cap is None else f"lockstep, at most {cap:g}x"

    def _clock_report(self) -> dict:
        return clock_report(self)
