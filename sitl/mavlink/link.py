"""The vehicle's UDP link: the one place the SITL touches sockets.

One socket bound to a local port; telemetry goes to every configured output (the GCS and API
ports, like PX4 SITL's -o) and to every peer that has talked to us; replies go to the sender.

Messages are bundled: what one frame (or, in lockstep, one grant) sends to a destination leaves
in as few datagrams as fit BUNDLE_MAX_BYTES, as PX4 packs its UDP link, instead of one datagram
per message. A datagram costs a system call and a wake-up at each end; a MAVLink parser reads
several frames from one datagram (pymavlink, MAVSDK, QGroundControl, MAVProxy all do).
"""

from __future__ import annotations

import select
import socket
from collections.abc import Callable

from mavproto.codec import BUNDLE_MAX_BYTES

MAX_PEERS = 16
MAX_DATAGRAM = 65535


def parse_endpoint(text: str) -> tuple[str, int]:
    """'HOST:PORT' -> (host, port); raises ValueError naming what is wrong."""
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise ValueError(f"endpoint {text!r} must look like HOST:PORT")
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"endpoint {text!r}: port must be 1..65535")
    return host, int(port)


class UdpLink:
    def __init__(
        self,
        bind: tuple[str, int],
        outputs: list[tuple[str, int]],
        on_send: Callable[[bytes], None] | None = None,
    ) -> None:
        self.on_send = on_send  # sees every datagram sent once (the telemetry log)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.outputs = list(outputs)
        self.peers: list[tuple[str, int]] = []
        # Lockstep: datagrams sent to the clock master's MAVLink socket are counted (the report
        # tells the master how many to expect before it treats our frame as done).
        self.counted_addr: tuple[str, int] | None = None
        self.counted_sends = 0
        self._pending: dict[tuple[str, int], bytearray] = {}  # what waits for flush(), per destination

    @property
    def local_address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def _destinations(self):
        seen = set()
        for addr in self.outputs + self.peers:
            if addr not in seen:
                seen.add(addr)
                yield addr

    def broadcast(self, data: bytes) -> None:
        if self.on_send is not None:
            self.on_send(data)
        for addr in self._destinations():
            self._queue(data, addr)

    def send_to(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.on_send is not None:
            self.on_send(data)
        self._queue(data, addr)

    def _queue(self, data: bytes, addr: tuple[str, int]) -> None:
        buf = self._pending.get(addr)
        if buf is None:
            self._pending[addr] = bytearray(data)
            return
        if len(buf) + len(data) > BUNDLE_MAX_BYTES:
            self._send(bytes(buf), addr)
            buf.clear()
        buf += data

    def flush(self) -> None:
        """Send everything queued (end of a frame, or of a lockstep grant)."""
        if self._pending:
            for addr, buf in self._pending.items():
                if buf:
                    self._send(bytes(buf), addr)
            self._pending.clear()

    def _send(self, data: bytes, addr: tuple[str, int]) -> None:
        if addr == self.counted_addr:
            self.counted_sends += 1
        try:
            self.sock.sendto(data, addr)
        except OSError:
            # Nobody listening (ICMP port unreachable) or buffer full: like a radio, drop it.
            pass

    def take_counted_sends(self) -> int:
        n, self.counted_sends = self.counted_sends, 0
        return n

    def wait(self, timeout_s: float) -> None:
        """Block until a datagram arrives or the timeout passes."""
        select.select([self.sock], [], [], max(0.0, timeout_s))

    def fileno(self) -> int:
        return self.sock.fileno()

    def receive(self) -> list[tuple[bytes, tuple[str, int]]]:
        out = []
        while True:
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return out
            except ConnectionRefusedError:
                continue  # an earlier send hit a closed port; not an input
            if addr not in self.peers and addr not in self.outputs:
                if len(self.peers) >= MAX_PEERS:
                    self.peers.pop(0)
                self.peers.append(addr)
            out.append((data, addr))

    def close(self) -> None:
        self.flush()
        self.sock.close()
