"""The vehicle's side of the lockstep clock (mavproto/lockstep.py has the wire format).

A lockstepped vehicle advances only to the simulated time its master (the ground station) has
granted; when it gets there it reports, and waits. It serves external MAVLink clients on that
simulated time: what they send is processed at the next frame, as if it had arrived then.

This object owns the clock socket; the process loop (sitl/vehicle_process.py) asks it what it
may do. Everything here is about the network, so every timeout is on the wall clock.
"""

from __future__ import annotations

import socket
import sys
import time
from collections import deque

from mavproto import lockstep as wire

REPORT_RESEND_WALL_S = 0.5  # while waiting, the report is repeated this often (a lost report)
MASTER_LOST_WALL_S = 3.0  # no word from the master this long, once it has granted: it is gone
WAITING_NOTICE_WALL_S = 10.0  # before the first grant, say again that we are waiting


class LockstepClient:
    def __init__(self, sysid: int, master: tuple[str, int], bind_host: str = "127.0.0.1") -> None:
        self.sysid = sysid
        self.master = master
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((bind_host, 0))
        self.sock.setblocking(False)
        self.run_id = 0  # the master's run we follow; 0 until the first grant
        self.granted_us = 0  # the furthest simulated time granted
        # MAVLink datagrams from the master: how many its grants counted, how many of those are
        # due by now (each grant's come due at its apply_at_us), how many we have processed.
        self._counted = 0
        self._releases: deque[tuple[int, int]] = deque()  # (apply_at_us, counted up to then)
        self.master_datagrams_allowed = 0
        self.master_datagrams_received = 0
        self.now_us = 0  # where the vehicle is (kept by the process loop)
        self.master_mav_addr: tuple[str, int] | None = None
        self.pace = 1.0
        self.stray_datagrams = 0  # on the clock port, not a grant from our master
        self.stray_from: tuple[str, int] | None = None
        self._last_master_wall_s = -1.0
        self._last_report_wall_s = -1.0
        self._silence_from_wall_s = -1.0
        self._last_report: bytes | None = None
        self._reported_us = -1
        self.lost = False  # the master vanished; the process went on in wall time

    @property
    def local_port(self) -> int:
        return self.sock.getsockname()[1]

    def fileno(self) -> int:
        return self.sock.fileno()

    def report(self, at_us: int, mav_datagrams: int, mav_port: int) -> None:
        """Tell the master we are at `at_us` having sent it `mav_datagrams` since the last report."""
        self._last_report = wire.encode_report(
            wire.Report(self.sysid, self.run_id, at_us, mav_datagrams, mav_port)
        )
        self._reported_us = at_us
        self._silence_from_wall_s = time.monotonic()
        self._send_report()

    def resend_report_if_due(self, now_wall_s: float) -> None:
        if self._last_report is not None and now_wall_s - self._last_report_wall_s >= REPORT_RESEND_WALL_S:
            self._send_report()

    def _send_report(self) -> None:
        self._last_report_wall_s = time.monotonic()
        try:
            self.sock.sendto(self._last_report, self.master)
        except OSError:
            pass  # the master is not listening (yet): the next re-send tries again

    def poll(self) -> bool:
        """Read every pending datagram; True if a new grant arrived. A repeated grant (one we
        have already reached) is the master asking where we are: it is answered with the report."""
        new_grant = False
        while True:
            try:
                data, addr = self.sock.recvfrom(64)
            except (BlockingIOError, InterruptedError):
                return new_grant
            except ConnectionRefusedError:
                continue  # a report hit a closed port; not an input
            grant = wire.decode(data) if addr == self.master else None
            if not isinstance(grant, wire.Grant) or grant.sysid != self.sysid:
                self._stray(addr)
                continue
            self._last_master_wall_s = time.monotonic()
            if grant.run_id != self.run_id:
                self._adopt(grant, addr)
            elif self.lost:
                continue  # the master we gave up on: we have gone on without it
            if grant.until_us > self.granted_us:
                self.granted_us = grant.until_us
                self._counted += grant.mav_datagrams
                self._releases.append((max(grant.apply_at_us, self.now_us), self._counted))
                self.pace = grant.pace if grant.pace > 0 else self.pace
                new_grant = True
            elif self._reported_us >= grant.until_us:
                self._send_report()

    def release_due(self, now_us: int) -> int:
        """How many of the master's datagrams may be processed at `now_us` (in total)."""
        releases = self._releases
        while releases and releases[0][0] <= now_us:
            self.master_datagrams_allowed = releases.popleft()[1]
        return self.master_datagrams_allowed

    def next_release_us(self) -> int | None:
        """When the next counted datagrams come due (a frame must end there)."""
        return self._releases[0][0] if self._releases else None

    def _adopt(self, grant: wire.Grant, addr: tuple[str, int]) -> None:
        """A (new) master's first grant: from now on its MAVLink datagrams are counted."""
        self.run_id = grant.run_id
        self.master_mav_addr = (addr[0], grant.mav_port)
        self._counted = 0
        self._releases.clear()
        self.master_datagrams_allowed = 0
        self.master_datagrams_received = 0
        self.granted_us = self.now_us  # a master met after running on alone starts from here
        self.lost = False
        print(
            f"sitl[{self.sysid}] lockstep: following the master at {addr[0]}:{addr[1]} "
            f"(run {grant.run_id:08x})",
            file=sys.stderr,
            flush=True,
        )

    def _stray(self, addr: tuple[str, int]) -> None:
        self.stray_datagrams += 1
        if self.stray_from != addr:
            self.stray_from = addr
            print(
                f"sitl[{self.sysid}] lockstep: ignored a datagram from {addr[0]}:{addr[1]} on the clock "
                f"port (not a grant from the master {self.master[0]}:{self.master[1]}; "
                f"{self.stray_datagrams} so far)",
                file=sys.stderr,
                flush=True,
            )

    def master_silent_s(self, now_wall_s: float) -> float:
        """Wall seconds the master has left us waiting: since it last spoke or we last reported,
        whichever is later (0 before its first grant: it is not our master yet)."""
        if self._last_master_wall_s < 0:
            return 0.0
        return now_wall_s - max(self._last_master_wall_s, self._silence_from_wall_s)

    def close(self) -> None:
        self.sock.close()
