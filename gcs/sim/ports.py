"""Free UDP ports on the loopback for a fleet run by the tests and benchmarks."""

from __future__ import annotations

import random
import socket

from mavproto.lockstep import LOCKSTEP_PORT_OFFSET


def free_udp_ports(count: int) -> int:
    """A base port such that base..base+count-1 and their lockstep ports (+1000) are free on
    127.0.0.1 right now. Drawn below the kernel's ephemeral range (32768 on): the vehicles bind
    ephemeral ports, and a fleet of another test (another worker) must not hold our block."""
    draw = random.SystemRandom()
    for _ in range(200):
        base = draw.randrange(20000, 32768 - LOCKSTEP_PORT_OFFSET - count)
        socks = []
        try:
            for port in [
                *range(base, base + count),
                *range(base + LOCKSTEP_PORT_OFFSET, base + LOCKSTEP_PORT_OFFSET + count),
            ]:
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", port))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free block of UDP ports")
