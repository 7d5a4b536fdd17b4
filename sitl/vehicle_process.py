"""One simulated vehicle: physics + autopilot at 400 Hz on simulated time, MAVLink over UDP.

A vehicle works in frames of up to 10 ms simulated time: read every pending datagram, run up to
four physics/control ticks, send the telemetry that is due. When the next frame may start is
the run loop's business (sitl/run_loop.py): on the wall clock at a speed-up, or when the
lockstep master grants it.
"""

from __future__ import annotations

import math
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from mavproto import fastcodec
from mavproto.codec import MAV, DatagramParser, new_mavlink
from mavproto.lockstep import TICK_US
from mavproto.modes import codec_for
from mavproto.tlog import TlogWriter, sim_time_clock_us
from sitl.autopilot.airframes import QuadAirframe
from sitl.autopilot.commander import SEV_ERROR, SEV_INFO, SEV_WARNING, Autopilot
from sitl.autopilot.mission_store import MissionStore
from sitl.autopilot.param_sets import battery_defaults, param_definitions, plane_envelope_defaults
from sitl.autopilot.params import BYTEWISE, C_CAST, ParamTable
from sitl.clock import SpeedupClock
from sitl.lockstep import LockstepClient
from sitl.mavlink.handlers import MessageHandler
from sitl.mavlink.link import UdpLink
from sitl.mavlink.mission_protocol import MissionServer
from sitl.mavlink.signing_state import VehicleSigning
from sitl.mavlink.telemetry import StreamScheduler, TelemetryEncoder, default_rates_hz
from vehicles.control.fixed_wing_guidance import min_loiter_radius_m
from vehicles.environment import DiscreteGust, GpsSpec, build_wind
from vehicles.frames import GeoPoint
from vehicles.quad_airframes import QuadAirframeSpec, load_quad_airframe
from vehicles.quadcopter import level_state_on_ground
from vehicles.sensors import SensorSpec
from vehicles.simulated_quad import PHYSICS_RATE_HZ, SimulatedQuad

TICKS_PER_FRAME = 4
MAX_MERGED_FRAMES = 25  # lockstep: at most 0.25 s of ticks between two looks at the output
LATE_DATAGRAM_WAIT_WALL_S = 0.5  # lockstep: how long a frame waits for a counted datagram
PX4_DEFAULT_HOME = GeoPoint(47.397742, 8.545594, 488.0)  # PX4 SITL's default home (Zurich)
STEPPED_BOOT_UNIX_US = 1_767_225_600_000_000  # 2026-01-01T00:00Z: a stepped run's fixed wall clock


@dataclass
class VehicleConfig:
    sysid: int
    speedup: float = 1.0
    home: GeoPoint = PX4_DEFAULT_HOME
    outputs: list[tuple[str, int]] = field(default_factory=list)
    bind: tuple[str, int] = ("127.0.0.1", 0)
    yaw_rad: float = 0.0
    wind_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gps: GpsSpec = field(default_factory=GpsSpec)
    seed: int = 0
    param_overrides: dict[str, float] = field(default_factory=dict)
    vehicle: str = "quad"  # "quad" | "plane"
    dialect: str = "px4"  # "px4" | "ardupilot"
    param_file: Path | None = None  # where parameters persist (None: not kept)
    tlog: Path | None = None  # telemetry log of everything sent and received
    controller: str = "pid"  # a multicopter's onboard controller (vehicles/control/registry.py)
    airframe: str = "hummingbird"  # a multicopter's airframe: a name in vehicles/airframes/ or a YAML path
    plane_model: str = "low_order"  # a plane's: low_order (Zhao 2012 ch. 3) or 6dof (Aerosonde + NDI)
    airborne_alt_m: float | None = None  # a plane boots in flight this high above home (None: on the ground)
    turbulence: float | str | None = None  # Dryden: W20 m/s or light/moderate/severe (None: none)
    gusts: tuple[DiscreteGust, ...] = ()
    sensors: SensorSpec = field(default_factory=SensorSpec)  # IMU, barometer, AHRS (default ideal)
    lockstep_master: tuple[str, int] | None = None  # the clock master's report port (None: wall clock)
    signing_key: bytes | None = None  # MAVLink 2 signing key (sitl/mavlink/signing_state.py)
    signing_setup: bool = False  # accept SETUP_SIGNING while unsigned (a trusted link)
    signing_state: Path | None = None  # where the key and timestamps persist (None: not kept)


def build_airframe(cfg: VehicleConfig, spec: QuadAirframeSpec | None = None):
    """The vehicle's body, sensors and onboard control; `spec`: a quad's airframe data (loaded
    from cfg.airframe when not given; AirframeError names the file and the key)."""
    seed = cfg.seed * 1000 + cfg.sysid
    wind = build_wind(cfg.wind_ned_mps, cfg.turbulence, cfg.gusts, seed)
    if cfg.vehicle == "plane":
        from sitl.autopilot.plane_airframe import PlaneAirframe

        return PlaneAirframe.create(
            cfg.yaw_rad,
            wind,
            cfg.gps,
            seed,
            model=cfg.plane_model,
            sensors=cfg.sensors,
            airborne_alt_m=cfg.airborne_alt_m,
            wind_ned_mps=cfg.wind_ned_mps,
        )
    spec = spec or load_quad_airframe(cfg.airframe)
    quad = SimulatedQuad(
        spec.params,
        level_state_on_ground((0.0, 0.0, 0.0), cfg.yaw_rad),
        wind=wind,
        gps=cfg.gps,
        seed=seed,
        sensors=cfg.sensors,
    )
    return QuadAirframe(quad, controller=cfg.controller)


def airframe_param_defaults(cfg: VehicleConfig, airframe, spec: QuadAirframeSpec | None) -> dict[str, float]:
    """What the airframe brings to the parameter defaults: a quad its battery, the 6-DOF plane
    its flight envelope (the low-order plane is the trainer the tables' defaults describe)."""
    if spec is not None:
        return battery_defaults(cfg.dialect, spec.battery_cells, spec.battery_capacity_mah)
    if cfg.vehicle == "plane" and cfg.plane_model == "6dof":
        perf = airframe.sim.params
        return plane_envelope_defaults(cfg.dialect, perf, round(min_loiter_radius_m(perf)))
    return {}


def build_params(cfg: VehicleConfig, defaults: dict[str, float] | None = None) -> ParamTable:
    """The dialect's table (with `defaults` from the airframe), then the persisted file, then
    --param overrides (which persist)."""
    table = ParamTable(
        param_definitions(cfg.dialect, cfg.vehicle, defaults),
        BYTEWISE if cfg.dialect == "px4" else C_CAST,
        cfg.param_file,
    )
    if "SYSID_THISMAV" in table:
        table.set("SYSID_THISMAV", cfg.sysid)  # --sysid wins, as with ArduPilot SITL's --sysid
    for name, value in cfg.param_overrides.items():
        table.set(name, value)
    return table


def build_autopilot(cfg: VehicleConfig, missions: MissionStore | None = None) -> Autopilot:
    """The whole simulated vehicle without its link: airframe, parameters, autopilot."""
    missions = missions or MissionStore(cfg.dialect)
    missions.set_home(cfg.home)
    spec = load_quad_airframe(cfg.airframe) if cfg.vehicle == "quad" else None
    airframe = build_airframe(cfg, spec)
    autopilot = Autopilot(
        airframe,
        build_params(cfg, airframe_param_defaults(cfg, airframe, spec)),
        cfg.home,
        1.0 / PHYSICS_RATE_HZ,
        codec_for(cfg.dialect, cfg.vehicle),
        missions,
        cfg.sysid,
    )
    if cfg.airborne_alt_m is not None:  # a plane booted in flight (gcs/sim/plane.py's start)
        autopilot.boot_in_flight(cfg.yaw_rad)
    return autopilot


class VehicleProcess:
    def __init__(self, cfg: VehicleConfig, link=None) -> None:
        """`link`: a stand-in for the UDP link (sitl.stepped.SteppedLink), which also makes every
        clock the simulated one, so a scripted scenario replays bit for bit."""
        self.cfg = cfg
        self.dt_s = 1.0 / PHYSICS_RATE_HZ
        self.missions = MissionStore(cfg.dialect)
        self.autopilot = build_autopilot(cfg, self.missions)
        self.params = self.autopilot.params
        for problem in self.params.load_problems:
            self.autopilot.say(SEV_WARNING, f"Parameter file: {problem}")
        self.mav = new_mavlink(cfg.sysid, 1)
        self.parser = DatagramParser(new_mavlink(cfg.sysid, 1))
        self.streams = StreamScheduler(default_rates_hz(cfg.dialect))
        self.telemetry = TelemetryEncoder(self.mav, self.autopilot)
        self.mission_server = MissionServer(
            self.mav,
            self.missions,
            self.autopilot.say,
            time.monotonic if link is None else (lambda: self.autopilot.t_s),
            cfg.dialect,
        )
        self.telemetry.mission_server = self.mission_server
        self.autopilot.on_item_reached = self._announce_item_reached
        self.autopilot.on_current_changed = lambda seq: self._broadcast(self.telemetry.mission_current())
        self.handler = MessageHandler(
            self.mav, self.autopilot, self.params, self.telemetry, self.streams, missions=self.mission_server,
        )  # fmt: skip
        self.signing = VehicleSigning(
            self.mav, self.parser, self.autopilot.say, cfg.signing_key, cfg.signing_state, cfg.signing_setup
        )
        if self.signing.load_problem:
            self.autopilot.say(SEV_WARNING, self.signing.load_problem)
        self.handler.signing = self.signing
        self.boot_unix_us = time.time_ns() // 1000 if link is None else STEPPED_BOOT_UNIX_US
        self.telemetry.boot_unix_us = self.boot_unix_us
        self.tlog = None
        if cfg.tlog is not None:
            self.tlog = TlogWriter(cfg.tlog, sim_time_clock_us(self.boot_unix_us, lambda: self.autopilot.t_s))
        self.link = link if link is not None else UdpLink(cfg.bind, cfg.outputs, on_send=self._log_sent)
        self.lockstep: LockstepClient | None = None
        if cfg.lockstep_master is not None and link is None:
            self.lockstep = LockstepClient(cfg.sysid, cfg.lockstep_master, cfg.bind[0])
        self.clock = SpeedupClock(cfg.speedup)
        self.ticks = 0  # physics ticks since boot: simulated time as an integer
        self._stop = False
        self._statustext_id = 0
        self._home_sent = False
        self._busy_s = 0.0
        self._load_window_start = time.monotonic()
        # Lockstep: datagrams read but not processed yet (the master's beyond what its grants
        # cover wait for the grant that covers them; while waiting for a grant, everything waits).
        self._held: list[tuple[bytes, tuple[str, int]]] = []
        self.late_master_datagrams = 0
        # Wall clock: what a frame sends leaves at its end. Lockstep: at the end of the grant
        # (the run loop flushes before it reports), and input is read only when the loop's
        # select says it has come, not polled every frame.
        self.flush_each_frame = True

    @property
    def sysid(self) -> int:
        return self.cfg.sysid

    @property
    def stopped(self) -> bool:
        return self._stop

    def _log_sent(self, data: bytes) -> None:
        if self.tlog is not None:
            self.tlog.write(data)

    def _broadcast(self, msg) -> None:
        if msg is not None:
            self.link.broadcast(fastcodec.pack(self.mav, msg))

    def _announce_item_reached(self, seq: int) -> None:
        self._broadcast(self.mission_server.item_reached_msg(seq))

    def stop(self) -> None:
        self._stop = True

    def close(self) -> None:
        self.signing.close()
        self.link.close()
        if self.lockstep is not None:
            self.lockstep.close()
        if self.tlog is not None:
            self.tlog.close()

    def step_frame(self, ticks: int = TICKS_PER_FRAME, merge: bool = False) -> None:
        """One frame of simulated time: pending input, `ticks` physics ticks, due output.
        `merge` (lockstep): at most `ticks`, fewer if output falls due sooner (ticks_until_output,
        judged after the input, which may change the streams)."""
        self._service_input(self._take_input())
        ap = self.autopilot
        tick = ap.tick
        if merge:
            # Frame by frame, but without looking at the output in between unless something
            # was said (a status text, home set): it leaves at the frame end it would have.
            remaining = min(ticks, self.ticks_until_output())
            while remaining > 0:
                n = TICKS_PER_FRAME if remaining > TICKS_PER_FRAME else remaining
                for _ in range(n):
                    tick()
                self.ticks += n
                remaining -= n
                if ap.status_texts or (not self._home_sent and ap.position_valid):
                    break
        else:
            for _ in range(ticks):
                tick()
            self.ticks += ticks
        self._send_due()
        if self.flush_each_frame:
            self.link.flush()

    def ticks_until_output(self) -> int:
        """Lockstep: how many ticks the next frame may run before anything is due out (whole
        frames, at least one): in a grant nothing comes in, so frames in which nothing would be
        sent are merged, and telemetry still leaves at the same frame ends as frame by frame."""
        ap = self.autopilot
        if ap.status_texts or (not self._home_sent and ap.position_valid):
            return TICKS_PER_FRAME
        frame_s = TICKS_PER_FRAME * self.dt_s
        frames = math.ceil((self.streams.next_due_s() - ap.t_s) / frame_s - 1e-6)
        return TICKS_PER_FRAME * max(1, min(frames, MAX_MERGED_FRAMES))

    def run(self, until_sim_s: float = math.inf) -> None:
        """Run until stopped (or `until_sim_s`), on the wall clock or in lockstep."""
        from sitl.run_loop import run_vehicles

        run_vehicles([self], until_sim_s)

    def account_load(self, frame_start: float) -> None:
        now = time.monotonic()
        self._busy_s += now - frame_start
        window = now - self._load_window_start
        if window >= 1.0:
            self.telemetry.load_permille = min(1000, int(1000.0 * self._busy_s / window))
            self._busy_s = 0.0
            self._load_window_start = now

    # ------------------------------------------------------------------ input
    def buffer_input(self) -> None:
        """Lockstep, between frames: read what has arrived without acting on it yet."""
        self._held.extend(self.link.receive())

    def _take_input(self) -> list[tuple[bytes, tuple[str, int]]]:
        """The datagrams to process now. In lockstep the master's only as far as its grants
        cover them, waiting briefly for one still in flight (the grant and the MAVLink travel
        on different sockets, so either may be read first)."""
        ls = self.lockstep
        if ls is None or ls.lost or ls.master_mav_addr is None:
            incoming = self._held + self.link.receive() if self._held else self.link.receive()
            self._held = []
            return incoming
        master = ls.master_mav_addr
        allowed = ls.release_due(self.ticks * TICK_US)
        missing = allowed - ls.master_datagrams_received
        missing -= sum(1 for _, addr in self._held if addr == master)
        if missing > 0:
            deadline = time.monotonic() + LATE_DATAGRAM_WAIT_WALL_S
            while missing > 0 and (left := deadline - time.monotonic()) > 0:
                self.link.wait(left)
                for item in self.link.receive():
                    self._held.append(item)
                    missing -= item[1] == master
            if missing > 0:
                self.late_master_datagrams += missing
                ls.master_datagrams_received += missing  # go on as if they had come; say so once
                if self.late_master_datagrams == missing:
                    print(
                        f"sitl[{self.sysid}] lockstep: {missing} datagram(s) the master counted did not "
                        f"arrive within {LATE_DATAGRAM_WAIT_WALL_S:g} s; going on without them",
                        file=sys.stderr,
                        flush=True,
                    )
        out, keep = [], []
        for item in self._held:
            if item[1] == master:
                if ls.master_datagrams_received >= allowed:
                    keep.append(item)
                    continue
                ls.master_datagrams_received += 1
            out.append(item)
        self._held = keep
        return out

    def service_input_now(self) -> None:
        """Wall clock, between frames: answer what has arrived at once."""
        self._service_input(self._take_input())
        self._send_due()
        self.link.flush()

    def _service_input(self, datagrams) -> None:
        counts = self.telemetry.error_counts
        for data, addr in datagrams:
            if self.tlog is not None:
                self.tlog.write_datagram(data)
            for msg in self.parser.parse(data):
                try:
                    self.handler.handle(msg, lambda out, a=addr: self.link.send_to(out, a))
                except Exception:  # a bug must not take the vehicle down mid-flight: say it loudly
                    counts.internal_errors += 1
                    traceback.print_exc(file=sys.stderr)
                    self.autopilot.say(SEV_ERROR, f"Internal error handling {msg.get_type()} (see the log)")
        counts.invalid_frames = self.parser.bad_frames
        counts.signing_refused = self.parser.refused
        self.signing.after_input()
        self.mission_server.tick()

    def _send_due(self) -> None:
        ap = self.autopilot
        if not self._home_sent and ap.position_valid:
            self._home_sent = True
            ap.say(SEV_INFO, "Home position set")
            self.link.broadcast(self.telemetry.encode(MAV.MAVLINK_MSG_ID_HOME_POSITION))
        for msg_id in self.streams.due(ap.t_s):
            data = self.telemetry.encode(msg_id)
            if data is not None:
                self.link.broadcast(data)
        while ap.status_texts:
            st = ap.status_texts.popleft()
            self._statustext_id = self._statustext_id % 65535 + 1
            for frame in self.telemetry.statustext(st.severity, st.text, self._statustext_id):
                self.link.broadcast(frame)
            print(f"sitl[{ap.sysid}] t={ap.t_s:8.2f}s {st.text}", file=sys.stderr, flush=True)
