"""report.html, the run's pictures: what `gcs run` leaves in its run directory for a person to open.

A short lockstep run over MAVLink writes a page that parses, embeds its figures (no URL, no
script: it opens offline) and lists every criterion as held or failed; `gcs report RUN_DIR`
draws it again from the run's files. A mission's obstacles are drawn in the top view (counted
as patches, not pixels). A run that failed before flying still writes a page saying why. The
headless progress line rewrites itself on a terminal and never mixes into the log lines.
"""

from __future__ import annotations

import asyncio
import base64
import html.parser
import io
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import free_udp_ports

from gcs import runner as runner_module
from gcs.__main__ import main
from gcs.mission.generated import grid_mission
from gcs.mission.loader import load_mission, parse_mission
from gcs.progress import Progress, show_progress
from gcs.report_figures import OBSTACLE_LABEL, top_view
from gcs.report_html import report_main

ROOT = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


class Page(html.parser.HTMLParser):
    """What a browser would find: the images' sources, the criteria table's rows, the text."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.images: list[str] = []
        self.scripts = 0
        self.rows: list[list[str]] = []
        self.text: list[str] = []
        self._row: list[str] | None = None
        self._cell: list[str] | None = None
        self.feed(text)
        self.close()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.append(a.get("src") or "")
        elif tag == "script":
            self.scripts += 1
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._row is not None and self._cell is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.rows.append(self._row)
            self._row = None

    def handle_data(self, data):
        self.text.append(data)
        if self._cell is not None:
            self._cell.append(data)


def assert_self_contained(text: str) -> Page:
    page = Page(text)
    assert not re.search(r"https?://", text), "an external URL: the page would not open offline"
    assert page.scripts == 0
    for src in page.images:
        assert src.startswith("data:image/png;base64,"), src[:60]
        assert base64.b64decode(src.split(",", 1)[1]).startswith(PNG_MAGIC)
    return page


def test_a_lockstep_run_writes_a_self_contained_report_with_every_criterion_and_it_can_be_redrawn(tmp_path):
    data = grid_mission(3, duration_s=5.0, name="html3")
    mission_path = tmp_path / "html3.yaml"
    mission_path.write_text(yaml.safe_dump(data, sort_keys=False))
    run_dir, extra = tmp_path / "run", tmp_path / "elsewhere.html"
    cmd = [
        sys.executable, "-m", "gcs", "run", str(mission_path), "--headless", "--base-port",
        str(free_udp_ports(3)), "--log-dir", str(run_dir), "--report-html", str(extra),
    ]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "gcs progress:" not in r.stdout  # a run shorter than one plain period stays quiet
    page = assert_self_contained((run_dir / "report.html").read_text())
    assert len(page.images) == 4  # top view, altitude, slot error + closest pair, solve times
    criteria = {row[0]: row[1] for row in page.rows if len(row) == 4 and row[1] in ("held", "failed")}
    expected = {"min_separation_m", "all_formations_reached", "no_collisions", "no_vehicle_lost"}
    assert set(criteria) == expected and set(criteria.values()) == {"held"}, page.rows
    assert extra.read_text().count("<img") == 4
    # Drawn again from the run directory alone (mission.yaml, report.json, trace.npz).
    again = tmp_path / "again.html"
    assert report_main(str(run_dir), str(again)) == 0
    assert Page(again.read_text()).rows == page.rows
    assert load_mission(run_dir / "mission.yaml") == parse_mission(mission_path.read_text())
    # A criterion that failed says so (the same page from a report where one did not hold).
    report = json.loads((run_dir / "report.json").read_text())
    report["metrics"]["criteria"]["min_separation_m"]["held"] = False
    (run_dir / "report.json").write_text(json.dumps(report))
    assert report_main(str(run_dir), str(again)) == 0
    rows = {row[0]: row[1] for row in Page(again.read_text()).rows if len(row) == 4}
    assert rows["min_separation_m"] == "failed" and rows["no_collisions"] == "held"


def test_obstacles_and_the_leader_path_are_drawn_in_the_top_view():
    mission = load_mission(ROOT / "mission_files" / "zhao_ch4_case2.yaml")
    assert mission.obstacles
    fig = top_view(None, mission)
    ax = fig.axes[0]
    assert sum(p.get_label() == OBSTACLE_LABEL for p in ax.patches) == len(mission.obstacles)
    assert "leader path" in [line.get_label() for line in ax.lines]
    bare = top_view(None, mission.model_copy(update={"obstacles": []}))
    assert not [p for p in bare.axes[0].patches if p.get_label() == OBSTACLE_LABEL]


def test_a_run_that_failed_before_flying_still_writes_a_report_saying_why(tmp_path, monkeypatch):
    # --attach to a fleet that is not there: nobody answers within the (shortened) connect timeout.
    class QuickOptions(runner_module.RunOptions):
        def __init__(self, **kw):
            super().__init__(**kw)
            self.connect_timeout_wall_s = 0.5

    monkeypatch.setattr(runner_module, "RunOptions", QuickOptions)
    mission_path = tmp_path / "nobody.yaml"
    mission_path.write_text(yaml.safe_dump(grid_mission(2, duration_s=5.0, name="nobody"), sort_keys=False))
    run_dir = tmp_path / "run"
    argv = ["run", str(mission_path), "--headless", "--attach", "--base-port", str(free_udp_ports(2))]
    assert main([*argv, "--log-dir", str(run_dir)]) == 2
    text = (run_dir / "report.html").read_text()
    page = assert_self_contained(text)
    assert "The run failed:" in text and "uav1" in text
    assert "Not evaluated" in text
    assert len(page.images) == 1  # the mission's layout; nothing flew


def test_the_progress_line_rewrites_itself_on_a_terminal_and_log_lines_scroll_above_it():
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    wall = iter([100.0, 102.0])
    p = Progress(60.0, clock=lambda: next(wall))
    assert p.line("formation", 0.0).endswith("ETA ? (wall)")
    assert "t = 10.0 / 60 s, phase formation, ETA 10 s" in p.line("formation", 10.0)  # 5x: 50 s in 10 s

    class Runner:
        mission = parse_mission((ROOT / "mission_files" / "zhao_ch4_case2.yaml").read_text())
        status = type("S", (), {"phase": "takeoff", "mission_time_s": 0.0})()

    async def go():
        task = asyncio.ensure_future(show_progress(Runner(), None))
        await asyncio.sleep(0.05)
        print("gcs [   1.00s] phase: takeoff")  # a log line while the status line shows
        await asyncio.sleep(0.05)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    term = Terminal()
    saved = sys.stdout
    sys.stdout = term
    try:
        asyncio.run(go())
    finally:
        sys.stdout = saved
    out = term.getvalue()
    assert "\r\x1b[Kgcs progress: t = 0.0" in out
    # The log line starts on a cleared line and ends whole; the status line is drawn after it.
    assert "\r\x1b[Kgcs [   1.00s] phase: takeoff\ngcs progress: t = 0.0" in out
    assert out.endswith("\r\x1b[K")  # cleared when the run ends: the summary starts clean


def test_off_a_terminal_progress_comes_as_plain_lines(monkeypatch):
    monkeypatch.setattr("gcs.progress.PLAIN_EVERY_WALL_S", 0.02)
    monkeypatch.setattr("gcs.progress.POLL_WALL_S", 0.01)
    out = io.StringIO()

    class Runner:
        mission = parse_mission((ROOT / "mission_files" / "zhao_ch4_case2.yaml").read_text())
        status = type("S", (), {"phase": "formation", "mission_time_s": 3.0})()

    async def go():
        task = asyncio.ensure_future(show_progress(Runner(), out))
        await asyncio.sleep(0.2)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    asyncio.run(go())
    lines = out.getvalue().splitlines()
    assert len(lines) >= 2 and "\r" not in out.getvalue() and "\x1b" not in out.getvalue()
    assert all(line.startswith("gcs progress: t = 3.0 / ") and "phase formation" in line for line in lines)


def test_a_lost_vehicle_is_named_with_why_and_how_it_ended_and_warnings_are_listed():
    from gcs.degradation import Degradation, DegradationPolicy
    from gcs.report_html import render_report_html

    mission = load_mission(ROOT / "mission_files" / "zhao_ch4_case2.yaml")
    d = Degradation(mission.vehicle_ids, DegradationPolicy("land", True, 1, False))
    d.drop("uav3", 12.5, "link lost (no heartbeat for 3 s)", None, "OFFBOARD")
    report = {
        "mission": mission.name, "ok": False, "error": None, "metrics": None,
        "vehicles_lost": [{"id": "uav3", "sim_time_s": 12.5, "reason": "link lost (no heartbeat for 3 s)"}],
        "vehicle_outcomes": d.report({"uav3": "lost (last heard armed in OFFBOARD)"}),
        "warnings": ["uav2: a second address claims sysid 2 on port 14542"],
    }  # fmt: skip
    page = assert_self_contained(render_report_html(report, None, mission))
    lost = [row for row in page.rows if row and row[0] == "uav3"]
    assert lost == [["uav3", "12.5", "link lost (no heartbeat for 3 s)", "land (pending)", "0",
                     "lost (last heard armed in OFFBOARD)"]], page.rows  # fmt: skip
    assert "uav2: a second address claims sysid 2 on port 14542" in "".join(page.text)
