"""The headless run's progress display: mission time, phase and the wall seconds still to go.

On a terminal it is one line that rewrites itself (the log lines the runner prints scroll above
it: the stream is wrapped so that each write first clears the line and then draws it again);
otherwise (a pipe, a file, a test reading the output) a plain line every PLAIN_EVERY_WALL_S,
starting with "gcs progress:" so that nothing reading the log for its own lines ("phase: ...")
mistakes it for one. The ETA is the formation time left over the rate the mission clock has
advanced in wall time since the formation started (unknown before that).
"""

from __future__ import annotations

import asyncio
import sys
import time
from typing import TextIO

POLL_WALL_S = 0.5
PLAIN_EVERY_WALL_S = 10.0
_CLEAR = "\r\x1b[K"


class _StatusLineStream:
    """A text stream whose last line is a status line: every write clears it, writes, and
    draws it again after a complete line."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.status = ""
        self._drawn = False  # the status line is on screen, the cursor at its end

    def write(self, text: str) -> int:
        if self._drawn:
            self.stream.write(_CLEAR)
            self._drawn = False
        self.stream.write(text)
        if self.status and text.endswith("\n"):
            self.stream.write(self.status)
            self._drawn = True
        return len(text)

    def show(self, status: str) -> None:
        self.status = status
        self.stream.write(_CLEAR + status)
        self._drawn = True
        self.stream.flush()

    def clear(self) -> None:
        if self._drawn:
            self.stream.write(_CLEAR)
        self.status, self._drawn = "", False
        self.stream.flush()

    def flush(self) -> None:
        self.stream.flush()

    def isatty(self) -> bool:
        return True

    def __getattr__(self, name: str):
        return getattr(self.stream, name)


class Progress:
    """Says where the run is (see the module docstring); `line()` is the text of one update."""

    def __init__(self, duration_s: float, clock=time.monotonic) -> None:
        self.duration_s = duration_s
        self._clock = clock
        self._formation_start: tuple[float, float] | None = None  # (wall s, mission s)

    def line(self, phase: str, mission_time_s: float) -> str:
        now = self._clock()
        eta = "?"
        if phase == "formation":
            if self._formation_start is None:
                self._formation_start = (now, mission_time_s)
            wall0, t0 = self._formation_start
            if now > wall0 and mission_time_s > t0:
                rate = (mission_time_s - t0) / (now - wall0)
                eta = f"{max(0.0, self.duration_s - mission_time_s) / rate:.0f} s"
        elif phase in ("landing", "done"):
            eta = "landing" if phase == "landing" else "0 s"
        return (
            f"gcs progress: t = {mission_time_s:.1f} / {self.duration_s:g} s, phase {phase}, ETA {eta} (wall)"
        )


async def show_progress(runner, stream: TextIO | None = None) -> None:
    """Until cancelled: the display of `runner` (a MissionRunner: its status' phase and mission
    time) on `stream` (default sys.stdout, wrapped there while it runs on a terminal)."""
    out = stream if stream is not None else sys.stdout
    tty = out.isatty()
    progress = Progress(runner.mission.duration_s)
    wrapped = _StatusLineStream(out) if tty else None
    if wrapped is not None and stream is None:
        sys.stdout = wrapped
    try:
        last_plain = time.monotonic()
        while True:
            text = progress.line(runner.status.phase, runner.status.mission_time_s)
            if wrapped is not None:
                wrapped.show(text)
            elif time.monotonic() - last_plain >= PLAIN_EVERY_WALL_S:  # short runs stay quiet
                last_plain = time.monotonic()
                print(text, file=out, flush=True)
            await asyncio.sleep(POLL_WALL_S)
    finally:
        if wrapped is not None:
            wrapped.clear()
            if stream is None:
                sys.stdout = out
