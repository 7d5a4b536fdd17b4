"""The ground station's clocks: what "now" and "sleep" mean on simulated time.

- `WallClock`: simulated seconds = wall seconds x speed-up. Vehicles pace themselves the same
  way, each on its own wall clock; when the machine cannot keep up, the flight changes.
- `LockstepClock`: simulated time is whatever the lockstep master (gcs/link/lockstep_master.py)
  has brought the whole fleet to. Sleepers wake when it gets there; the master advances it only
  once every task woken at the current time has run until it waits again (and every `busy()`
  section, such as a planner step in a worker thread, has finished), so what the ground station
  does at a simulated time never depends on how fast the machine is.

Both have the same interface, so the mission runner is written once: `now_s()`, `sleep(s)`,
`sleep_until(t)` and `busy()`.
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import time
from contextlib import asynccontextmanager

from mavproto.lockstep import ticks_ceil_us

SETTLE_MAX_YIELDS = 100_000  # a task that never waits on the clock would otherwise stop time


class ClockFailed(RuntimeError):
    """Simulated time can no longer advance (the lockstep master failed): every wait on the
    clock raises this instead of waiting for ever."""


class WallClock:
    lockstep = False

    def __init__(self, speedup: float = 1.0) -> None:
        if not speedup > 0:
            raise ValueError(f"speedup must be > 0, got {speedup}")
        self.speedup = speedup
        self._wall0 = time.monotonic()

    def now_s(self) -> float:
        return (time.monotonic() - self._wall0) * self.speedup

    async def sleep(self, sim_s: float) -> None:
        await asyncio.sleep(max(0.0, sim_s) / self.speedup)

    async def sleep_until(self, sim_t_s: float) -> None:
        await asyncio.sleep(max(0.0, sim_t_s - self.now_s()) / self.speedup)

    @asynccontextmanager
    async def busy(self):
        yield


class LockstepClock:
    lockstep = True

    def __init__(self, speedup_cap: float | None = None) -> None:
        """`speedup_cap`: at most this many simulated seconds per wall second (None: as fast as
        the slowest participant allows). The master paces itself by it."""
        if speedup_cap is not None and not speedup_cap > 0:
            raise ValueError(f"speedup cap must be > 0, got {speedup_cap}")
        self.speedup_cap = speedup_cap
        self._now_us = 0
        self._queue: list[tuple[int, int, asyncio.Future]] = []
        self._seq = itertools.count()
        self._busy = 0
        self._idle: asyncio.Event | None = None
        self._failed: BaseException | None = None
        self.uplink_latency_us = 0
        self.runaway_settles = 0  # settles cut short because a task never waited (logged by the master)

    # ------------------------------------------------------------------ the runner's side
    def now_s(self) -> float:
        return self._now_us * 1e-6

    @property
    def now_us(self) -> int:
        return self._now_us

    async def sleep(self, sim_s: float) -> None:
        await self.sleep_until(self.now_s() + sim_s)

    async def sleep_until(self, sim_t_s: float) -> None:
        if self._failed is not None:
            raise ClockFailed(f"the lockstep clock stopped: {self._failed!r}")
        when = ticks_ceil_us(sim_t_s)
        if when <= self._now_us:
            await asyncio.sleep(0)
            return
        fut = asyncio.get_running_loop().create_future()
        heapq.heappush(self._queue, (when, next(self._seq), fut))
        await fut

    def set_uplink_latency(self, latency_s: float) -> None:
        """What the GCS sends from now on reaches the vehicles `latency_s` later (simulated;
        rounded up to the physics tick): the master tells them in each grant."""
        self.uplink_latency_us = ticks_ceil_us(latency_s)

    @asynccontextmanager
    async def busy(self):
        """Time does not advance while this is open (a planner step computing in a thread)."""
        self._busy += 1
        try:
            yield
        finally:
            self._busy -= 1
            if self._busy == 0 and self._idle is not None:
                self._idle.set()

    # ------------------------------------------------------------------ the master's side
    def next_due_us(self) -> int | None:
        """When the earliest sleeper is due (None: nobody waits on the clock)."""
        while self._queue:
            when, _, item = self._queue[0]
            if item.cancelled():
                heapq.heappop(self._queue)  # a cancelled sleeper (a task that was stopped)
                continue
            return when
        return None

    def set_now(self, t_us: int) -> None:
        self._now_us = t_us

    def fail(self, err: BaseException) -> None:
        """The master cannot go on: wake every sleeper with ClockFailed."""
        self._failed = err
        for _, _, item in self._queue:
            if not item.done():
                item.set_exception(ClockFailed(f"the lockstep clock stopped: {err!r}"))
        self._queue.clear()

    def fire_due(self) -> None:
        """Wake the sleepers due by now, in time order (then in the order they went to sleep)."""
        queue = self._queue
        while queue and queue[0][0] <= self._now_us:
            fut = heapq.heappop(queue)[2]
            if not fut.done():
                fut.set_result(None)

    async def settle(self) -> None:
        """Return once every task that can run at this simulated time has run until it waits on
        the clock, the network or an event, and no busy() section is open."""
        loop = asyncio.get_running_loop()
        ready = getattr(loop, "_ready", None)  # CPython's run queue (asyncio.BaseEventLoop)
        for _ in range(SETTLE_MAX_YIELDS):
            if self._busy:
                if self._idle is None:
                    self._idle = asyncio.Event()
                self._idle.clear()
                await self._idle.wait()
                continue
            await asyncio.sleep(0)
            if ready is not None and not ready and not self._busy:
                return
            if ready is None:  # another event loop: yield generously instead
                for _ in range(64):
                    await asyncio.sleep(0)
                return
        self.runaway_settles += 1


Clock = WallClock | LockstepClock
