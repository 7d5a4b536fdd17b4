"""The dashboard's command panel: fleet buttons with a confirmation step, the selected vehicle's
details and its own buttons, and every command's answer (gcs/operator_commands.py).

Fleet-wide commands act on every vehicle, so a press only asks: "Confirm" (or "Cancel") below
the buttons sends it, within CONFIRM_WINDOW_WALL_S; a vehicle's own Hold / Land / Return are sent
at once. A vehicle is selected in the "Vehicle" dropdown or by clicking it in the scene.
Commands are handed to the source's loop (`dispatch`); a source without an operator (a replay)
answers every press with "nothing to command".
"""

from __future__ import annotations

import functools
import math
import time
from collections import deque

import numpy as np

from gcs.operator_commands import FLEET_COMMANDS, VEHICLE_COMMANDS, Answer

CONFIRM_WINDOW_WALL_S = 15.0
NO_VEHICLE = "(none)"
DETAIL_TEXT_LINES = 4
SEVERITY_NAMES = ("EMERG", "ALERT", "CRIT", "ERROR", "WARN", "NOTICE", "INFO", "DEBUG")


def _md_code(lines: list[str]) -> str:
    return "```\n" + "\n".join(lines) + "\n```"


class ControlPanel:
    def __init__(self, gui, source, dispatch) -> None:
        self.source = source
        self.dispatch = dispatch  # dispatch(fn, *args): run fn on the source's loop
        self._local: deque[Answer] = deque(maxlen=12)  # answers given here (no operator)
        self._confirm: tuple[str, float] | None = None  # (action, wall time asked)
        self.buttons = {}
        with gui.add_folder("Fleet commands"):
            for action, label in FLEET_COMMANDS.items():
                color = "red" if action in ("land", "return") else ("yellow" if action == "hold" else None)
                button = gui.add_button(label, color=color)
                button.on_click(functools.partial(self._ask, action))
                self.buttons[action] = button
            self._confirm_md = gui.add_markdown("", visible=False)
            self._confirm_button = gui.add_button("Confirm", color="green", visible=False)
            self._cancel_button = gui.add_button("Cancel", visible=False)
            self._confirm_button.on_click(self._on_confirm)
            self._cancel_button.on_click(lambda _e: self._close_confirm())
            self.answers_md = gui.add_markdown("no command yet")
        with gui.add_folder("Vehicle"):
            self.selector = gui.add_dropdown("Vehicle", (NO_VEHICLE, *source.ids), initial_value=NO_VEHICLE)
            self.details_md = gui.add_markdown("select a vehicle (here or click it in the scene)")
            self.vehicle_buttons = {}
            for action, label in VEHICLE_COMMANDS.items():
                button = gui.add_button(f"Vehicle {label}", color="red" if action != "hold" else "yellow")
                button.on_click(functools.partial(self._on_vehicle, action))
                self.vehicle_buttons[action] = button

    # ------------------------------------------------------------------ commands
    def select(self, vehicle_id: str) -> None:
        self.selector.value = vehicle_id

    def _answer_here(self, command: str, text: str) -> None:
        self._local.append(Answer(time.monotonic(), command, text))

    def _ask(self, action: str, _event: object = None) -> None:
        label = FLEET_COMMANDS[action]
        n = len(self.source.ids)
        self._confirm = (action, time.monotonic())
        self._confirm_md.content = f"**{label}** acts on all {n} vehicles: press Confirm to send it."
        for handle in (self._confirm_md, self._confirm_button, self._cancel_button):
            handle.visible = True

    def _close_confirm(self) -> None:
        self._confirm = None
        for handle in (self._confirm_md, self._confirm_button, self._cancel_button):
            handle.visible = False

    def _on_confirm(self, _event: object = None) -> None:
        asked = self._confirm
        self._close_confirm()
        if asked is None:
            self._answer_here("Confirm", "nothing to confirm")
            return
        action, t_wall = asked
        if time.monotonic() - t_wall > CONFIRM_WINDOW_WALL_S:
            self._answer_here(
                FLEET_COMMANDS[action], "not sent: the confirmation came too late; press it again"
            )
            return
        self._send(FLEET_COMMANDS[action], action, None)

    def _on_vehicle(self, action: str, _event: object = None) -> None:
        vid = self.selector.value
        label = VEHICLE_COMMANDS[action]
        if vid == NO_VEHICLE:
            self._answer_here(label, "not sent: select a vehicle first")
            return
        self._send(f"{vid} {label}", action, vid)

    def _send(self, label: str, action: str, vid: str | None) -> None:
        operator = getattr(self.source, "operator", None)
        if operator is None:
            self._answer_here(label, "not sent: a replay has nothing to command")
            return
        if not self.dispatch(operator.submit, action, vid):
            self._answer_here(label, "not sent: the run is over")

    # ------------------------------------------------------------------ refresh
    def refresh(self, now_s: float) -> None:
        if self._confirm is not None and time.monotonic() - self._confirm[1] > CONFIRM_WINDOW_WALL_S:
            self._close_confirm()
        operator = getattr(self.source, "operator", None)
        answers = sorted(
            [*(operator.answers if operator is not None else ()), *self._local], key=lambda a: a.wall_time_s
        )
        now_wall = time.monotonic()
        lines = [f"{now_wall - a.wall_time_s:5.0f} s ago  {a.command}: {a.text}" for a in answers[-8:]]
        _set(self.answers_md, _md_code(lines) if lines else "no command yet")
        _set(self.details_md, self._details(now_s))

    def _details(self, now_s: float) -> str:
        vid = self.selector.value
        if vid == NO_VEHICLE or vid not in self.source.ids:
            return "select a vehicle (here or click it in the scene)"
        v = self.source.fleet[vid]
        link_age_wall_s = time.monotonic() - v.last_heard_wall_s
        link = "never heard" if math.isinf(link_age_wall_s) else f"{link_age_wall_s:.1f} wall s ago"
        battery = "unknown" if v.battery_remaining_pct < 0 else f"{v.battery_remaining_pct} %"
        if math.isfinite(v.battery_voltage_v):
            battery += f", {v.battery_voltage_v:.2f} V"
        lines = [
            f"**{vid}**"
            + (f" (out of the formation: {self.source.lost[vid][1]})" if vid in self.source.lost else ""),
            f"**Mode:** {v.mode}, **armed:** {'yes' if v.armed else 'no'}",
            f"**Battery:** {battery}, **GPS:** {'ok' if v.gps_ok else 'no fix'}",
            f"**Link:** heard {link}",
        ]
        command = self.source.last_commands.get(vid)
        position = v.position_ned_m
        if position is not None:
            lines.append("**Position NED:** " + ", ".join(f"{x:.1f}" for x in position) + " m")
        if command is not None and command.position_ned_m is not None:
            sp = np.asarray(command.position_ned_m, dtype=float)
            off = f" ({np.linalg.norm(sp - position):.2f} m away)" if position is not None else ""
            lines.append("**Setpoint NED:** " + ", ".join(f"{x:.1f}" for x in sp) + f" m{off}")
        texts = [
            f"{t_s:6.1f}s {SEVERITY_NAMES[sev] if 0 <= sev < 8 else sev}: {text}"
            for t_s, sev, text in list(v.status_texts)[-DETAIL_TEXT_LINES:]
        ]
        return "  \n".join(lines) + "\n\n" + (_md_code(texts) if texts else "no status text yet")


def _set(handle, text: str) -> None:
    if handle.content != text:
        handle.content = text
