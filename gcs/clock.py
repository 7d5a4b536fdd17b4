"""The ground station's clock: simulated seconds = wall seconds x speed-up.

Vehicles run their own simulated time at the same factor, so every timeout the GCS waits on
(command acks, takeoff, the mission itself) is expressed in simulated seconds.
"""

from __future__ import annotations

import asyncio
import time


class GcsClock:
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
