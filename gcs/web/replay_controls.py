"""The replay's own panel folder: Play / Pause, the speed and a scrubber over the run's GCS time
(gcs/replay.py's ReplaySource is moved by it; the dashboard shows whatever the source shows).

A thread advances the source by speed x the wall time passed, about 10 times a wall second, and
pauses at the end. Moving the slider seeks there (playing on if it was playing). The slider's own
updates from the thread are told apart from the user's (viser calls on_update for both).
"""

from __future__ import annotations

import threading
import time

SPEEDS = ("0.25", "0.5", "1", "2", "5", "10", "20", "50")
TICK_WALL_S = 0.1


class ReplayControls:
    def __init__(self, gui, source, speed: float = 1.0, playing: bool = True) -> None:
        self.source = source
        self.playing = playing
        self.speed = speed
        self._lock = threading.Lock()
        self._moving_slider = False
        with gui.add_folder("Replay", order=-1.0):
            self.info_md = gui.add_markdown(self._info())
            self.play_button = gui.add_button("Pause" if playing else "Play")
            self.play_button.on_click(lambda _e: self.toggle())
            initial = f"{speed:g}" if f"{speed:g}" in SPEEDS else "1"
            self.speed_dropdown = gui.add_dropdown("Speed", SPEEDS, initial_value=initial)
            self.speed_dropdown.on_update(lambda _e: self._set_speed(float(self.speed_dropdown.value)))
            self.slider = gui.add_slider(
                "GCS time (s)",
                min=round(source.start_s, 1),
                max=round(max(source.end_s, source.start_s + 0.1), 1),
                step=0.1,
                initial_value=round(source.start_s, 1),
            )
            self.slider.on_update(self._on_slider)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="replay", daemon=True)
        self._thread.start()

    def _info(self) -> str:
        s = self.source
        lines = [
            f"**Replay of** `{s.run_dir.name}`: GCS time {s.clock.t_s:.1f} s of "
            f"{s.start_s:.1f}-{s.end_s:.1f} s, {'playing' if self.playing else 'paused'} at {self.speed:g}x"
        ]
        lines += [f"**Warning:** {w}" for w in s.warnings]
        return "  \n".join(lines)

    def _set_speed(self, speed: float) -> None:
        self.speed = speed

    def toggle(self) -> None:
        with self._lock:
            if not self.playing and self.source.clock.t_s >= self.source.end_s:
                self.source.seek(self.source.start_s)  # Play at the end starts again
            self.playing = not self.playing
        self.play_button.label = "Pause" if self.playing else "Play"

    def _on_slider(self, _event) -> None:
        if self._moving_slider:
            return
        with self._lock:
            self.source.seek(float(self.slider.value))

    def seek(self, t_s: float) -> None:
        with self._lock:
            self.source.seek(t_s)
            self._show_time()

    def _show_time(self) -> None:
        self._moving_slider = True
        try:
            self.slider.value = round(self.source.clock.t_s, 1)
        finally:
            self._moving_slider = False
        text = self._info()
        if self.info_md.content != text:
            self.info_md.content = text

    def _run(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(TICK_WALL_S):
            now = time.monotonic()
            dt, last = now - last, now
            with self._lock:
                if self.playing:
                    self.source.seek(self.source.clock.t_s + self.speed * dt)
                    if self.source.clock.t_s >= self.source.end_s:
                        self.playing = False
                        self.play_button.label = "Play"
                self._show_time()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
