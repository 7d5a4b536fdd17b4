"""Telemetry logs (.tlog) as MAVProxy, QGroundControl and Mission Planner write them.

A .tlog is a plain sequence of records, each an 8-byte big-endian unsigned timestamp
(microseconds since the Unix epoch) followed by one raw MAVLink frame, exactly the bytes sent
or received. No header, no index: pymavlink's `mavutil.mavlink_connection(path)`, its
`mavlogdump.py`, MAVExplorer and QGroundControl replay read it as is, and appending records
to an existing log keeps it valid.

Readers find the frame boundaries from the frame headers (pymavlink reads a timestamp, then
exactly the length the frame's header announces), so every record must hold one whole frame:
`write_datagram` splits datagrams carrying several frames and drops bytes that form no frame.
"""

from __future__ import annotations

import os
import queue
import struct
import threading
import time
from collections.abc import Callable

from pymavlink.generator.mavcrc import x25crc

from mavproto.codec import MAV

try:  # the C CRC pymavlink itself uses when it is there (a declared dependency)
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except ImportError:  # pragma: no cover - fastcrc ships wheels for every platform we run on
    _mcrf4xx = None


def _mavlink_crc(data: bytes, extra: int) -> int:
    """CRC-16/MCRF4XX of a frame's bytes after the magic, then its message's CRC_EXTRA."""
    if _mcrf4xx is not None:
        return _mcrf4xx(bytes((extra,)), _mcrf4xx(data, 0xFFFF))
    crc = x25crc(data)
    crc.accumulate(bytes((extra,)))
    return crc.crc


_TIMESTAMP = struct.Struct(">Q")
_FLUSH_INTERVAL_S = 1.0
_BUFFER_BYTES = 64 * 1024

_MAGIC_V1 = 0xFE
_MAGIC_V2 = 0xFD
_IFLAG_SIGNED = 0x01
_SIGNATURE_LEN = 13
# CRC_EXTRA of every message the project's dialect knows (pymavlink's common MAVLink 2 dialect).
_CRC_EXTRA: dict[int, int] = {msgid: cls.crc_extra for msgid, cls in MAV.mavlink_map.items()}


_monotonic_s = time.monotonic  # wall-clock source of the flush interval (a test hook)


def _wall_clock_us() -> int:
    return time.time_ns() // 1000


def sim_time_clock_us(start_unix_us: int, sim_time_s: Callable[[], float]) -> Callable[[], int]:
    """A clock for `TlogWriter`: the run's wall-clock start plus the simulated time.

    Log tools take message rates, durations and plots from the record timestamps. With wall
    time, a vehicle run at speed-up 20 would log a 400 s flight as 20 s with every stream 20
    times too fast; with this clock the log reads like the same flight in real time at any
    speed-up (and never goes backwards while simulated time does not), and the wall-clock start
    keeps the dates meaningful.
    """
    if not 0 <= start_unix_us < 2**64:
        raise ValueError(f"start_unix_us must be an integer in [0, 2**64), got {start_unix_us!r}")
    start = int(start_unix_us)

    def clock_us() -> int:
        return start + round(sim_time_s() * 1e6)

    return clock_us


def _frame_length(data, i: int, n: int) -> int:
    """Length of the valid MAVLink frame starting at data[i], or 0 if none starts there.

    Valid: a whole v1 or v2 frame, no unknown incompatibility flag (only signing, which adds
    13 signature bytes), and the right checksum if the message id is one the dialect knows.
    Frames of unknown ids are kept on their length alone (another reader's dialect may know them).
    """
    magic = data[i]
    if magic == _MAGIC_V2:
        if i + 10 > n:
            return 0
        payload_len = data[i + 1]
        flags = data[i + 2]
        if flags & ~_IFLAG_SIGNED:
            return 0
        crc_at = i + 10 + payload_len
        length = 12 + payload_len + (_SIGNATURE_LEN if flags & _IFLAG_SIGNED else 0)
        msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
    elif magic == _MAGIC_V1:
        if i + 6 > n:
            return 0
        payload_len = data[i + 1]
        crc_at = i + 6 + payload_len
        length = 8 + payload_len
        msgid = data[i + 5]
    else:
        return 0
    if i + length > n:
        return 0
    extra = _CRC_EXTRA.get(msgid)
    if extra is not None and _mavlink_crc(bytes(data[i + 1 : crc_at]), extra) != data[crc_at] | (
        data[crc_at + 1] << 8
    ):
        return 0
    return length


def split_frames(data: bytes | bytearray | memoryview) -> tuple[list[tuple[int, int]], int]:
    """The (start, end) offsets of the MAVLink frames in `data`, and how many bytes form none.

    Scans like a resynchronising parser: where no valid frame starts, skip to the next magic
    byte (0xFE or 0xFD). A truncated frame at the end is counted as dropped bytes.
    """
    n = len(data)
    frames: list[tuple[int, int]] = []
    dropped = 0
    i = 0
    while i < n:
        length = _frame_length(data, i, n)
        if length:
            frames.append((i, i + length))
            i += length
            continue
        j = i + 1
        while j < n and data[j] != _MAGIC_V2 and data[j] != _MAGIC_V1:
            j += 1
        dropped += j - i
        i = j
    return frames, dropped


class TlogWriter:
    """Appends timestamped MAVLink frames to a .tlog file.

    `path`'s parent directories are created. An existing file is appended to (`append=False`
    truncates it). MAVProxy truncates unless given --append-log; appending is the default here
    so that a vehicle restarted on the same log path never erases the earlier flight, and the
    result is still one valid log.

    Cheap to write: a buffered binary file, no flush per record; the buffer is flushed when a
    write comes at least about one second (wall time) after the last flush, and on `flush()` /
    `close()`, so a log read while the vehicle runs lags by about a second. Not thread-safe.

    `clock_us` gives the timestamp of records written without `time_us`; the default is wall
    time, `time.time_ns() // 1000`. See `sim_time_clock_us` for logs on simulated time.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        clock_us: Callable[[], int] | None = None,
        *,
        append: bool = True,
    ) -> None:
        self.path = os.fspath(path)
        parent = os.path.dirname(self.path)
        if parent:
            os.makedirs(parent, exist_ok=True)
        self._file = open(self.path, "ab" if append else "wb")
        self._clock_us = clock_us if clock_us is not None else _wall_clock_us
        self._last_flush_s = _monotonic_s()
        self.records_written = 0
        self.dropped_bytes = 0
        # Records collect in memory; a writer thread puts them on disk about once a second.
        # A disk that stalls (page-cache writeback on a busy machine takes tens of ms) then
        # stalls that thread, never the caller's 10 Hz planner loop or 400 Hz physics.
        self._pending = bytearray()
        self._chunks: queue.Queue[bytes | None] = queue.Queue()
        self._writer = threading.Thread(target=self._write_chunks, name=f"tlog {self.path}", daemon=True)
        self._writer.start()
        self._closed = False

    def _write_chunks(self) -> None:
        while (chunk := self._chunks.get()) is not None:
            self._file.write(chunk)
            self._file.flush()
            self._chunks.task_done()
        self._chunks.task_done()

    def write(self, frame: bytes | bytearray | memoryview, time_us: int | None = None) -> None:
        """Write one record holding `frame`, which must be exactly one MAVLink frame (not checked:
        this is the fast path for frames this process packed; use `write_datagram` for bytes
        from elsewhere)."""
        self._write(frame, self._clock_us() if time_us is None else time_us)

    def write_datagram(self, data: bytes | bytearray | memoryview, time_us: int | None = None) -> int:
        """Write the frames of one datagram, one record each, all with the same timestamp.

        Bytes that form no valid frame are dropped and counted in `dropped_bytes`. Returns the
        number of records written.
        """
        frames, dropped = split_frames(data)
        self.dropped_bytes += dropped
        if not frames:
            return 0
        t_us = self._clock_us() if time_us is None else time_us
        if len(frames) == 1 and dropped == 0:
            self._write(data, t_us)
            return 1
        view = memoryview(data)
        for start, end in frames:
            self._write(view[start:end], t_us)
        return len(frames)

    def _write(self, frame, time_us: int) -> None:
        if self._closed:
            raise ValueError(f"write to a closed tlog ({self.path})")
        try:
            stamp = _TIMESTAMP.pack(time_us)
        except struct.error:
            raise ValueError(f"time_us must be an integer in [0, 2**64), got {time_us!r}") from None
        pending = self._pending
        pending += stamp
        pending += frame
        self.records_written += 1
        now = _monotonic_s()
        if now - self._last_flush_s >= _FLUSH_INTERVAL_S or len(pending) >= _BUFFER_BYTES:
            self._hand_over()
            self._last_flush_s = now

    def _hand_over(self) -> None:
        if self._pending:
            self._chunks.put(bytes(self._pending))
            self._pending = bytearray()

    def flush(self) -> None:
        """Everything written so far is on disk when this returns."""
        if self._closed:
            return
        self._hand_over()
        self._chunks.join()
        self._last_flush_s = _monotonic_s()

    def close(self) -> None:
        """Flush and close; closing twice is harmless, writing after close raises ValueError."""
        if self._closed:
            return
        self.flush()
        self._closed = True
        self._chunks.put(None)
        self._writer.join()
        self._file.close()

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
