"""Simulated time against wall time, for a vehicle on the wall clock.

Every rate and timeout inside a vehicle runs on simulated time; the clock only decides how
fast simulated time may advance: `speedup` times the wall clock. A vehicle that cannot keep
up runs as fast as it can and reports the lag (it never skips physics). In lockstep the master
decides instead (sitl/lockstep.py), and this clock is only used if the master vanishes.
"""

from __future__ import annotations

import time


class SpeedupClock:
    def __init__(self, speedup: float, sim_time_s: float = 0.0) -> None:
        """`sim_time_s`: the simulated time now (a vehicle that leaves lockstep mid-flight)."""
        if not speedup > 0:
            raise ValueError(f"speedup must be > 0, got {speedup}")
        self.speedup = speedup
        self._wall0 = time.monotonic() - sim_time_s / speedup

    def allowed_sim_time_s(self) -> float:
        """How far simulated time may have advanced by now."""
        return (time.monotonic() - self._wall0) * self.speedup

    def wall_seconds_until(self, sim_time_s: float) -> float:
        return (sim_time_s - self.allowed_sim_time_s()) / self.speedup
