"""The mission timeline in the dashboard's panel: the mission's events (formation changes,
splits, re-joins, pop-up obstacles) as ticks on a bar from 0 to duration_s, a "now" marker on
the mission clock, and the current event named ("now: split into 2 groups (since 6 s); next:
rejoin 'triangle' at 20 s").

Drawn as an HTML element (viser's add_html): the bar and its ticks are <div>s placed by
percentage of the mission, so the browser lays them out at any panel width. Each tick carries
data-t-s (its time) for tests and tools; the now marker data-now-s.
"""

from __future__ import annotations

import html
from dataclasses import dataclass

BAR_HEIGHT_PX = 18
KIND_COLORS = {"formation": "#1f77b4", "split": "#d62728", "rejoin": "#2ca02c", "pop-up": "#ff7f0e"}


@dataclass(frozen=True)
class TimelineEvent:
    t_s: float
    kind: str  # formation | split | rejoin | pop-up
    text: str


def mission_events(mission) -> list[TimelineEvent]:
    """The mission's events in time order (a pop-up is an obstacle that appears after t = 0)."""
    events = []
    for e in mission.events:
        if e.type == "formation":
            events.append(TimelineEvent(float(e.t_s), "formation", f"formation '{e.formation}'"))
        elif e.type == "split":
            events.append(TimelineEvent(float(e.t_s), "split", f"split into {len(e.groups)} groups"))
        else:
            events.append(TimelineEvent(float(e.t_s), "rejoin", f"rejoin '{e.formation}'"))
    for o in mission.obstacles:
        if o.appears_s > 0.0:
            events.append(TimelineEvent(float(o.appears_s), "pop-up", f"pop-up obstacle {o.id}"))
    return sorted(events, key=lambda e: e.t_s)


def current_and_next(
    events: list[TimelineEvent], t_s: float
) -> tuple[TimelineEvent | None, TimelineEvent | None]:
    past = [e for e in events if e.t_s <= t_s]
    future = [e for e in events if e.t_s > t_s]
    return (past[-1] if past else None), (future[0] if future else None)


def timeline_html(events: list[TimelineEvent], duration_s: float, t_s: float) -> str:
    span = max(duration_s, 1e-9)

    def pct(t: float) -> float:
        return 100.0 * min(max(t / span, 0.0), 1.0)

    ticks = "".join(
        f'<div class="tl-event" data-t-s="{e.t_s:g}" data-kind="{e.kind}" '
        f'title="{html.escape(e.text)} at {e.t_s:g} s" '
        f'style="position:absolute;left:{pct(e.t_s):.2f}%;top:0;width:3px;height:{BAR_HEIGHT_PX}px;'
        f'background:{KIND_COLORS[e.kind]};"></div>'
        for e in events
    )
    now = (
        f'<div class="tl-now" data-now-s="{t_s:.1f}" style="position:absolute;left:{pct(t_s):.2f}%;top:-3px;'
        f'width:2px;height:{BAR_HEIGHT_PX + 6}px;background:#000;"></div>'
    )
    current, upcoming = current_and_next(events, t_s)
    now_text = f"now: {current.text} (since {current.t_s:g} s)" if current else "now: before the first event"
    next_text = f"; next: {upcoming.text} at {upcoming.t_s:g} s" if upcoming else ""
    legend = " ".join(f'<span style="color:{c}">&#9632; {k}</span>' for k, c in KIND_COLORS.items())
    return (
        '<div class="mission-timeline" style="font-size:0.8em;padding:4px 2px;">'
        f'<div style="position:relative;height:{BAR_HEIGHT_PX}px;background:#e8e8e8;border-radius:3px;'
        f'margin:4px 0;">{ticks}{now}</div>'
        f'<div style="display:flex;justify-content:space-between;"><span>0 s</span>'
        f"<span>t = {t_s:.1f} s</span><span>{duration_s:g} s</span></div>"
        f'<div class="tl-current">{html.escape(now_text + next_text)}</div>'
        f"<div>{legend}</div></div>"
    )
