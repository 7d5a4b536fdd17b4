"""A vehicle on a stepping clock: the whole SITL (MAVLink in and out included) run frame by
frame in-process, with scripted input at exact simulated times and no wall clock anywhere.

With a fixed seed the same script gives the same bytes out, every run: the physics, the GPS
noise, the autopilot and the MAVLink encoding are deterministic once time is. Used to replay a
scenario exactly (tests/test_determinism.py) and to debug one frame at a time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from sitl.vehicle_process import TICKS_PER_FRAME, VehicleConfig, VehicleProcess
from vehicles.simulated_quad import PHYSICS_RATE_HZ

FRAME_S = TICKS_PER_FRAME / PHYSICS_RATE_HZ
PEER = ("127.0.0.1", 14550)  # the scripted ground station's (fictitious) address


@dataclass
class SteppedLink:
    """Stands in for sitl.mavlink.link.UdpLink: input from a queue, output into a list."""

    inbox: list[bytes] = field(default_factory=list)
    sent: list[tuple[float, bytes]] = field(default_factory=list)
    now_s: Callable[[], float] = lambda: 0.0

    def receive(self):
        out, self.inbox = [(d, PEER) for d in self.inbox], []
        return out

    def broadcast(self, data: bytes) -> None:
        self.sent.append((self.now_s(), data))

    def send_to(self, data: bytes, addr) -> None:
        self.sent.append((self.now_s(), data))

    def wait(self, timeout_s: float) -> None:
        pass

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass


def run_script(
    cfg: VehicleConfig, script: Callable[[float], list[bytes]], duration_s: float
) -> list[tuple[float, bytes]]:
    """Run `duration_s` of simulated time; before each frame `script(t_s)` returns the datagrams
    the ground station sends then. Returns every datagram the vehicle sent, with its time."""
    link = SteppedLink()
    proc = VehicleProcess(cfg, link=link)
    link.now_s = lambda: proc.autopilot.t_s
    for frame in range(int(round(duration_s / FRAME_S))):
        link.inbox.extend(script(frame * FRAME_S))
        proc.step_frame()
    return link.sent
