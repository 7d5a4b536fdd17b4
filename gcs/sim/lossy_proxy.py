"""A lossy UDP link between the GCS and its vehicles, for the fault tests (tests/test_faults.py) and
benchmarks/bench_faults.py.

Vehicle k sends its MAVLink to `vehicle_base + k` (the proxy); the proxy forwards from a socket
of its own to the GCS's port `gcs_base + k`, and what the GCS sends back there goes to the
vehicle's address. Each datagram, either way, is dropped with probability `loss` (one seeded
random stream per vehicle and direction) and otherwise delivered `delay_s` wall seconds later.
`cut(k, seconds)` drops everything of vehicle k both ways for a while (a link cut).

Only the MAVLink link goes through the proxy: that is the link users meet losing packets. The
lockstep clock's side channel (grants and reports) is the simulator's own time base, not a
radio, and a lockstep master counts the MAVLink datagrams of each frame, so MAVLink loss under
lockstep is a protocol fault, not a lossy radio: these runs use the wall clock, as the issue
measured (PX4 SITL at 1x).
"""

from __future__ import annotations

import heapq
import random
import selectors
import socket
import threading
import time
from dataclasses import dataclass, field


@dataclass
class _Lane:
    """One vehicle's two sockets and what goes through them."""

    outer: socket.socket  # the vehicle talks to this
    inner: socket.socket  # this talks to the GCS
    gcs_addr: tuple[str, int]
    up_rng: random.Random  # GCS -> vehicle
    down_rng: random.Random  # vehicle -> GCS
    vehicle_addr: tuple[str, int] | None = None
    cut_until: float = 0.0
    counts: dict[str, int] = field(
        default_factory=lambda: {"down": 0, "down_dropped": 0, "up": 0, "up_dropped": 0}
    )


class LossyProxy:
    def __init__(
        self,
        vehicle_base: int,
        gcs_base: int,
        count: int,
        loss: float = 0.0,
        delay_s: float = 0.0,
        seed: int = 0,
    ) -> None:
        if not (0.0 <= loss < 1.0 and delay_s >= 0.0):
            raise ValueError(f"loss must be in [0, 1) and delay_s >= 0, got {loss}, {delay_s}")
        self.loss, self.delay_s = loss, delay_s
        self.lanes: list[_Lane] = []
        self._sel = selectors.DefaultSelector()
        for k in range(count):
            outer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            outer.bind(("127.0.0.1", vehicle_base + k))
            inner = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            inner.bind(("127.0.0.1", 0))
            for s in (outer, inner):
                s.setblocking(False)
            lane = _Lane(
                outer,
                inner,
                ("127.0.0.1", gcs_base + k),
                random.Random(seed * 1000 + 2 * k),
                random.Random(seed * 1000 + 2 * k + 1),
            )
            self.lanes.append(lane)
            self._sel.register(outer, selectors.EVENT_READ, (lane, "down"))
            self._sel.register(inner, selectors.EVENT_READ, (lane, "up"))
        self._queue: list[tuple[float, int, socket.socket, bytes, tuple[str, int]]] = []
        self._seq = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lossy-proxy", daemon=True)

    def __enter__(self) -> LossyProxy:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        for lane in self.lanes:
            lane.outer.close()
            lane.inner.close()
        self._sel.close()

    def cut(self, index: int, seconds: float) -> None:
        """Drop everything of vehicle `index`, both ways, for `seconds` (wall) from now."""
        with self._lock:
            self.lanes[index].cut_until = time.monotonic() + seconds

    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            timeout = 0.05
            if self._queue:
                timeout = min(timeout, max(0.0, self._queue[0][0] - now))
            for key, _ in self._sel.select(timeout):
                lane, direction = key.data
                self._read(lane, direction)
            now = time.monotonic()
            while self._queue and self._queue[0][0] <= now:
                _, _, sock, data, addr = heapq.heappop(self._queue)
                try:
                    sock.sendto(data, addr)
                except OSError:
                    pass  # nobody listening (a vehicle killed, the GCS gone): a lost datagram

    def _read(self, lane: _Lane, direction: str) -> None:
        sock = lane.outer if direction == "down" else lane.inner
        while True:
            try:
                data, addr = sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP unreachable from an earlier send
                continue
            if direction == "down":
                lane.vehicle_addr = addr
                out_sock, dest, rng = lane.inner, lane.gcs_addr, lane.down_rng
            else:
                if lane.vehicle_addr is None:
                    continue
                out_sock, dest, rng = lane.outer, lane.vehicle_addr, lane.up_rng
            lane.counts[direction] += 1
            drop = rng.random() < self.loss  # drawn for every datagram: the stream stays seeded
            with self._lock:
                cut = time.monotonic() < lane.cut_until
            if drop or cut:
                lane.counts[direction + "_dropped"] += 1
                continue
            self._seq += 1
            heapq.heappush(self._queue, (time.monotonic() + self.delay_s, self._seq, out_sock, data, dest))
