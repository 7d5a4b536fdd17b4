"""The ground station as the fleet's time master (the wire format is mavproto/lockstep.py).

One frame, from simulated time T to T':

1. Every vehicle has reported reaching T, and every MAVLink datagram it says it sent during
   the frame has arrived: they are delivered to the fleet state in vehicle order.
2. The clock's sleepers due by T wake (the planner's next step, polls, heartbeats), and the
   master waits until every task has run until it waits again and every busy() section (a
   planner step in a thread) is done: what the GCS does at T is complete, its setpoints sent.
3. T' is the next time anything waits for (at most MAX_FRAME_US ahead). With a speed-up cap
   the master waits for the wall clock; then it grants T' to every vehicle with the number of
   MAVLink datagrams it sent that vehicle since the last grant, which the vehicle processes at
   T + the uplink latency (the clock's, set from the mission's planner.latency_s).

Simulated time thus runs as fast as the slowest participant allows, and the outcome does not
depend on how fast that is. A vehicle that does not report for `lost_after_wall_s` is dropped
from the barrier (named in the log, its link marked lost) and the others go on. Grants are
re-sent to vehicles that have not answered (a lost datagram), and to all while the master is
busy for a long time (so they know it is alive).
"""

from __future__ import annotations

import asyncio
import functools
import secrets
import time
from collections.abc import Callable
from dataclasses import dataclass

from gcs.clock import LockstepClock
from gcs.link.vehicle_link import VehicleLink
from mavproto import lockstep as wire

MAX_FRAME_US = 100_000  # the longest grant: a vehicle reports at least every 0.1 simulated s
RESEND_WALL_S = 0.25  # a grant not answered this long is sent again
KEEPALIVE_WALL_S = 0.5  # while the master itself is busy, vehicles hear from it this often
LATE_DATAGRAM_WAIT_WALL_S = 0.5  # how long a frame waits for a datagram its vehicle counted
PACE_WINDOW_WALL_S = 2.0  # the achieved speed-up is measured over this window
RE_ANCHOR_BEHIND_WALL_S = 1.0  # capped and this far behind the wall clock: do not race to catch up
TAKEOVER_MEASURE_WALL_S = 3.0  # at most this long to measure a vehicle running on alone
TAKEOVER_MARGIN_WALL_S = 0.5  # start this far (its wall time) ahead of it
NO_REPORT = "no lockstep report"  # why a silent vehicle was dropped (it may be taken back)
FREE_RUNNING_WALL_S = 3.0  # MAVLink heard this long without a lockstep report: not a lockstep vehicle


@dataclass
class _VehicleClock:
    vehicle_id: str
    sysid: int
    port: int  # where its reports arrive
    addr: tuple[str, int] | None = None  # its clock socket
    mav_addr: tuple[str, int] | None = None  # its MAVLink socket
    at_us: int = -1  # the furthest time it has reported reaching
    expected: int = 0  # MAVLink datagrams it has reported sending us, in total
    lost: str = ""  # why it was dropped from the barrier ("" while in it)
    hello_run_id: int = 0  # the run it followed when it said hello (0: none; else a vanished master's)
    # Before start, a vehicle running on alone: its reports (wall s, at_us) and its pace (us per wall s).
    heard_wall_s: float = 0.0
    reports_alone: int = 0
    alone_rate: float = 0.0
    mav_port: int = 0  # the port of the GCS's MAVLink socket for it (what it hears us from)
    transport: asyncio.DatagramTransport | None = None
    last_grant: bytes = b""
    last_send_wall_s: float = 0.0


class _ClockEndpoint(asyncio.DatagramProtocol):
    def __init__(self, master: LockstepMaster, vehicle: _VehicleClock) -> None:
        self.master = master
        self.vehicle = vehicle

    def connection_made(self, transport) -> None:
        self.vehicle.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        self.master._on_datagram(self.vehicle, data, addr)

    def error_received(self, exc) -> None:  # ICMP unreachable: a vehicle that exited
        pass


class LockstepMaster:
    def __init__(
        self,
        clock: LockstepClock,
        links: dict[str, VehicleLink],
        report_ports: dict[str, int],
        log: Callable[[str], None],
        on_lost: Callable[[str, str], None],
        lost_after_wall_s: float = 3.0,
        host: str = "127.0.0.1",
    ) -> None:
        self.clock = clock
        self.links = links
        self.log = log
        self.on_lost = on_lost
        self.lost_after_wall_s = lost_after_wall_s
        self.host = host
        self.run_id = secrets.randbits(32) | 1
        self.vehicles = {
            vid: _VehicleClock(vid, links[vid].sysid, port) for vid, port in report_ports.items()
        }
        self.frames = 0
        self.stray_datagrams = 0
        self.late_datagrams = 0  # counted by a vehicle, never arrived in time: the run may differ
        self.grant_resends = 0
        self.readmitted = 0  # vehicles taken back into the barrier after a drop
        self._reported = asyncio.Event()
        self._task: asyncio.Task | None = None
        self._keepalive_task: asyncio.Task | None = None
        self._pace_samples: list[tuple[float, int]] = []
        self._anchor: tuple[float, int] | None = None
        self.error: BaseException | None = None
        self._live: list[_VehicleClock] = []  # in the barrier, in mission order
        self._missing: set[str] = set()  # the reports this frame still waits for
        self._awaited_us = 0
        self._all_in: asyncio.Future | None = None

    # ------------------------------------------------------------------ setup
    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        for v in self.vehicles.values():
            try:
                await loop.create_datagram_endpoint(
                    functools.partial(_ClockEndpoint, self, v), local_addr=(self.host, v.port)
                )
            except OSError as err:
                raise OSError(
                    f"{v.vehicle_id}: cannot listen for lockstep reports on UDP {self.host}:{v.port}: "
                    f"{err.strerror or err}"
                ) from None

    async def wait_for_vehicles(
        self,
        timeout_wall_s: float,
        heard: Callable[[str], bool],
        check_alive: Callable[[], None] = lambda: None,
    ) -> None:
        """Until every vehicle has said where it is; TimeoutError names the silent ones. One that
        speaks MAVLink but not the clock for FREE_RUNNING_WALL_S runs on its own wall clock: that
        is said at once."""
        start = time.monotonic()
        heard_since: dict[str, float] = {}
        while True:
            silent = [v for v in self.vehicles.values() if v.addr is None]
            # Vehicles left by a vanished master (a killed GCS) run on alone, or wait: one more
            # report each tells how fast they go, so start() can begin ahead of them all.
            unmeasured = [v for v in self.vehicles.values() if v.hello_run_id != 0 and v.reports_alone < 1]
            if not silent and (not unmeasured or time.monotonic() - start > TAKEOVER_MEASURE_WALL_S):
                return
            check_alive()  # raises if a vehicle process has exited (its log says why)
            now = time.monotonic()
            for v in silent:
                if heard(v.vehicle_id):
                    heard_since.setdefault(v.vehicle_id, now)
            free = [v for v in silent if now - heard_since.get(v.vehicle_id, now) > FREE_RUNNING_WALL_S]
            if free:
                raise TimeoutError(
                    f"{', '.join(v.vehicle_id for v in free)}: MAVLink heard but no lockstep report on UDP "
                    f"port(s) {[v.port for v in free]}: the vehicle(s) run on their own wall clock; start "
                    "them with --lockstep (scripts/launch_fleet.sh does, with a mission) or fly them with "
                    "--clock wall"
                )
            if now - start > timeout_wall_s:
                raise TimeoutError(
                    f"no lockstep report from {', '.join(v.vehicle_id for v in silent)} on UDP port(s) "
                    f"{[v.port for v in silent]} within {timeout_wall_s:g} s"
                )
            self._reported.clear()
            try:
                await asyncio.wait_for(self._reported.wait(), 0.2)
            except TimeoutError:
                pass

    def start(self) -> None:
        """Begin granting, from where the furthest vehicle is (0 for a fleet just booted). A fleet
        running on alone (its old master died) is taken over ahead of where its fastest vehicle
        will be when our first grant reaches it: a vehicle ahead of its grants would ignore them,
        and with them the count of our MAVLink datagrams (mavproto/lockstep.py), for good; one
        behind runs its first grant through to catch up."""
        now = time.monotonic()
        start_us = max(
            v.at_us + int(v.alone_rate * (now - v.heard_wall_s + TAKEOVER_MARGIN_WALL_S))
            for v in self.vehicles.values()
        )
        start_us = -(-start_us // wire.TICK_US) * wire.TICK_US
        for v in self.vehicles.values():
            assert v.mav_addr is not None, "started once every vehicle has reported"
            self.links[v.vehicle_id].start_counting(v.mav_addr)
            v.expected = 0
            v.mav_port = link_port(self.links[v.vehicle_id])
        self._live = list(self.vehicles.values())
        self.clock.set_now(start_us)
        self._task = asyncio.ensure_future(self._run(start_us))
        self._keepalive_task = asyncio.ensure_future(self._keepalive())

    async def stop(self) -> None:
        for task in (self._task, self._keepalive_task):
            if task is not None:
                task.cancel()
                try:
                    await task
                except (asyncio.CancelledError, Exception):
                    pass
        for v in self.vehicles.values():
            if v.transport is not None:
                v.transport.close()

    def heard_ids(self) -> set[str]:
        """Vehicles whose clock reports have arrived (before any was started: a stale fleet)."""
        return {v.vehicle_id for v in self.vehicles.values() if v.addr is not None}

    @property
    def live(self) -> list[_VehicleClock]:
        return list(self._live)

    # ------------------------------------------------------------------ reports
    def _on_datagram(self, v: _VehicleClock, data: bytes, addr) -> None:
        msg = wire.decode(data)
        if (
            not isinstance(msg, wire.Report)
            or msg.sysid != v.sysid
            or (v.addr is not None and addr != v.addr)
        ):
            self.stray_datagrams += 1
            if self.stray_datagrams == 1:
                self.log(
                    f"lockstep: ignored a datagram on {v.vehicle_id}'s clock port from {addr[0]}:{addr[1]} "
                    "(not a report from that vehicle)"
                )
            return
        if v.addr is None:  # hello
            v.addr = addr
            v.mav_addr = (addr[0], msg.mav_port)
            v.at_us = msg.at_us
            v.hello_run_id = msg.run_id
            v.heard_wall_s = time.monotonic()
            self._reported.set()
            return
        if msg.run_id == v.hello_run_id and msg.run_id != self.run_id:
            # Running on alone since its old master (a killed GCS) vanished, it reports that
            # master's run until our first grant reaches it: not a rival, where it is now.
            if self._task is None:  # not started yet: where it is by now, and how fast it goes
                now = time.monotonic()
                if now > v.heard_wall_s and msg.at_us >= v.at_us:
                    v.alone_rate = (msg.at_us - v.at_us) / (now - v.heard_wall_s)
                v.at_us, v.heard_wall_s = max(v.at_us, msg.at_us), now
                v.reports_alone += 1
            return
        if msg.run_id not in (0, self.run_id):
            self._drop(v, f"it follows another clock master (run {msg.run_id:08x})")
            return
        if v.lost.startswith(NO_REPORT) and msg.run_id == self.run_id and self._task is not None:
            self._readmit(v, msg.at_us)
            return
        if msg.run_id == self.run_id and msg.at_us > v.at_us:
            v.at_us = msg.at_us
            v.expected += msg.mav_datagrams
            if msg.at_us >= self._awaited_us and v.vehicle_id in self._missing:
                self._missing.discard(v.vehicle_id)
                if not self._missing and self._all_in is not None and not self._all_in.done():
                    self._all_in.set_result(None)

    def _drop(self, v: _VehicleClock, why: str) -> None:
        if v.lost:
            return
        v.lost = why
        self._live = [u for u in self._live if u is not v]
        self._missing.discard(v.vehicle_id)
        if not self._missing and self._all_in is not None and not self._all_in.done():
            self._all_in.set_result(None)
        self.links[v.vehicle_id].stop_counting()
        self.log(f"lockstep: {v.vehicle_id} dropped from the clock ({why}); the fleet goes on without it")
        self.on_lost(v.vehicle_id, why)
        self._reported.set()

    def _readmit(self, v: _VehicleClock, at_us: int) -> None:
        """A vehicle dropped for silence reports again while still following this run (it was
        paused, or its reports were lost, for less than its own MASTER_LOST_WALL_S after our
        last grant reached it): back in the barrier, its datagrams counted afresh; the next
        grant takes it from where it is to the fleet's time (or, ahead, it waits for the fleet)."""
        v.lost = ""
        v.at_us = max(v.at_us, at_us)
        v.expected = 0
        assert v.mav_addr is not None, "dropped after it had reported"
        self.links[v.vehicle_id].start_counting(v.mav_addr)
        order = list(self.vehicles)
        self._live = sorted([*self._live, v], key=lambda u: order.index(u.vehicle_id))
        self.readmitted += 1
        self.log(f"lockstep: {v.vehicle_id} reports again; back on the clock at t = {at_us * 1e-6:.2f} s")
        self._reported.set()

    # ------------------------------------------------------------------ frames
    async def _run(self, t_us: int) -> None:
        clock = self.clock
        try:
            while True:
                clock.set_now(t_us)
                for v in self._live:
                    self.links[v.vehicle_id].deliver(v.expected)
                clock.fire_due()
                await clock.settle()
                due = clock.next_due_us()
                nxt = (
                    t_us + MAX_FRAME_US
                    if due is None
                    else min(max(due, t_us + wire.TICK_US), t_us + MAX_FRAME_US)
                )
                await self._pace(nxt)
                self._grant(nxt)
                await self._collect(nxt)
                t_us = nxt
                self.frames += 1
        except asyncio.CancelledError:
            raise
        except Exception as err:  # a bug here would freeze the fleet: make it loud, stop the run
            self.error = err
            self.log(f"lockstep: the clock master failed: {err!r}")
            self.clock.fail(err)
            raise

    async def _pace(self, next_us: int) -> None:
        now = time.monotonic()
        self._pace_samples.append((now, next_us))
        while len(self._pace_samples) > 2 and now - self._pace_samples[0][0] > PACE_WINDOW_WALL_S:
            self._pace_samples.pop(0)
        cap = self.clock.speedup_cap
        if cap is None:
            return
        if self._anchor is None:
            self._anchor = (now, self.clock.now_us)
        wall0, sim0 = self._anchor
        target = wall0 + (next_us - sim0) * 1e-6 / cap
        if now - target > RE_ANCHOR_BEHIND_WALL_S:
            self._anchor = (now, self.clock.now_us)  # fell behind (a busy machine): do not race
            return
        if target > now:
            await asyncio.sleep(target - now)

    @property
    def pace(self) -> float:
        """Simulated seconds per wall second lately (the cap when there is one)."""
        if self.clock.speedup_cap is not None:
            return self.clock.speedup_cap
        if len(self._pace_samples) < 2:
            return 1.0
        (w0, s0), (w1, s1) = self._pace_samples[0], self._pace_samples[-1]
        return max(0.05, min(1000.0, (s1 - s0) * 1e-6 / (w1 - w0))) if w1 > w0 else 1.0

    def _grant(self, until_us: int) -> None:
        pace = self.pace
        now = time.monotonic()
        apply_at_us = self.clock.now_us + self.clock.uplink_latency_us
        for v in self._live:
            link = self.links[v.vehicle_id]
            sent = link.take_sent_count()
            v.last_grant = wire.pack_grant(
                v.sysid, self.run_id, until_us, apply_at_us, sent, v.mav_port, pace
            )
            v.last_send_wall_s = now
            assert v.transport is not None, "the endpoint is open"
            v.transport.sendto(v.last_grant, v.addr)

    def _send(self, v: _VehicleClock) -> None:
        v.last_send_wall_s = time.monotonic()
        if v.transport is not None and v.addr is not None:
            v.transport.sendto(v.last_grant, v.addr)

    async def _collect(self, until_us: int) -> None:
        """Until every live vehicle has reported `until_us` and its datagrams are in."""
        self._awaited_us = until_us
        self._missing = {v.vehicle_id for v in self._live if v.at_us < until_us}
        start = time.monotonic()
        while self._missing:
            fut = self._all_in = asyncio.get_running_loop().create_future()
            done, _ = await asyncio.wait({fut}, timeout=RESEND_WALL_S)
            self._all_in = None
            if done or not self._missing:
                break
            missing = [self.vehicles[vid] for vid in self._missing]
            if time.monotonic() - start > self.lost_after_wall_s:
                for v in missing:
                    self._drop(v, f"{NO_REPORT} for {self.lost_after_wall_s:g} s")
                break
            for v in missing:  # a grant or its report was lost, or the vehicle is slow: ask again
                self.grant_resends += 1
                self._send(v)
        self._missing = set()
        for v in self._live:
            link = self.links[v.vehicle_id]
            if not await link.wait_received(v.expected, LATE_DATAGRAM_WAIT_WALL_S):
                late = v.expected - link.received_counted
                self.late_datagrams += late
                self.log(
                    f"lockstep: {late} datagram(s) {v.vehicle_id} sent did not arrive within "
                    f"{LATE_DATAGRAM_WAIT_WALL_S:g} s; this run may not repeat exactly"
                )
                v.expected = link.received_counted

    async def _keepalive(self) -> None:
        """While the master waits on itself (a long planner step, a slow pace), the vehicles
        hear the current grant again, so they never take it for gone."""
        while True:
            await asyncio.sleep(KEEPALIVE_WALL_S / 2)
            now = time.monotonic()
            for v in self._live:
                if v.last_grant and now - v.last_send_wall_s >= KEEPALIVE_WALL_S:
                    self._send(v)


def link_port(link: VehicleLink) -> int:
    """The local port of the GCS's MAVLink socket for a vehicle (what the vehicle hears us from)."""
    assert link.transport is not None, "the link is open"
    return link.transport.get_extra_info("sockname")[1]
