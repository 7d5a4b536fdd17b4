"""report.html: one self-contained page of a run (opens offline: its figures are embedded as
base64 PNG, no external URL, no JavaScript).

`render_report_html(report, trace, mission)` is pure: the report dict of gcs/runner.py (or of a
batch run: only `mission`, `ok`, `metrics` are needed), the run's Trace (None when nothing flew)
and the Mission -> the HTML text. It shows the run's summary (mission, ok, error, vehicles lost
with their outcomes, warnings), the criteria table (held / failed, limit, value) and the figures
of gcs/report_figures.py. `write_run_files` keeps in the run directory what `python -m gcs report
RUN_DIR` needs to draw it again: the mission file, report.json and trace.npz.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import sys
from pathlib import Path

import numpy as np
import yaml

from gcs.mission.loader import load_mission
from gcs.mission.schema import Mission
from gcs.report import Trace, write_report
from gcs.report_figures import run_figures

MISSION_FILE = "mission.yaml"  # the validated mission (paths resolved), without its defaults
REPORT_FILE = "report.json"
TRACE_FILE = "trace.npz"
HTML_FILE = "report.html"

_STYLE = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 60em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #eee; }
.held { color: #176117; font-weight: bold; }
.failed { color: #b00000; font-weight: bold; }
.error { background: #fde8e8; border: 1px solid #b00000; padding: 0.6em; }
img { max-width: 100%; }
"""


def _esc(value) -> str:
    return html.escape(str(value))


def _shown(value) -> str:
    if isinstance(value, float):
        return "n/a" if not math.isfinite(value) else f"{value:.3f}"
    if value is None:
        return "n/a"
    return json.dumps(value)


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _summary(report: dict) -> list[str]:
    ok = bool(report.get("ok"))
    rows = [
        ("mission", _esc(report.get("mission", "?"))),
        ("ok", f'<span class="{"held" if ok else "failed"}">{"yes" if ok else "NO"}</span>'),
        ("error", _esc(report.get("error") or "none")),
    ]
    for key, label in (("sim_duration_s", "simulated (s)"), ("wall_duration_s", "wall (s)")):
        if isinstance(report.get(key), int | float):
            rows.append((label, f"{report[key]:.1f}"))
    clock = report.get("clock")
    if isinstance(clock, dict) and "mode" in clock:
        rows.append(("clock", _esc(clock["mode"])))
    metrics = report.get("metrics") or {}
    if metrics.get("truth_source"):
        rows.append(("positions from", _esc(metrics["truth_source"])))
    out = ["<h2>Summary</h2>", "<table>"]
    out += [f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows]
    out.append("</table>")
    if report.get("error"):
        out.append(f'<p class="error">The run failed: {_esc(report["error"])}</p>')
    return out


def _vehicles_lost(report: dict) -> list[str]:
    lost = report.get("vehicles_lost") or []
    if not lost:
        return []
    outcomes = {o["id"]: o for o in report.get("vehicle_outcomes") or []}
    out = ["<h2>Vehicles lost</h2>", "<table>",
           "<tr><th>vehicle</th><th>lost at (s)</th><th>why</th><th>failsafe</th><th>rejoins</th>"
           "<th>how it ended</th></tr>"]  # fmt: skip
    for entry in lost:
        o = outcomes.get(entry["id"], {})
        failsafe = o.get("failsafe") or ""
        if o.get("failsafe_result"):
            failsafe += f" ({o['failsafe_result']})"
        out.append(
            f"<tr><td>{_esc(entry['id'])}</td><td>{entry['sim_time_s']:.1f}</td><td>{_esc(entry['reason'])}"
            f"</td><td>{_esc(failsafe)}</td><td>{_esc(o.get('rejoins', ''))}</td>"
            f"<td>{_esc(o.get('ended', ''))}</td></tr>"
        )
    out.append("</table>")
    return out


def _warnings(report: dict) -> list[str]:
    warnings = list(report.get("warnings") or [])
    clock = report.get("clock")
    if isinstance(clock, dict) and clock.get("mode") == "wall" and not clock.get("faithful", True):
        warnings.append(f"the wall clock fell behind: {clock.get('behind')}")
    if not warnings:
        return []
    return ["<h2>Warnings</h2>", "<ul>", *(f"<li>{_esc(w)}</li>" for w in warnings), "</ul>"]


def _criteria(report: dict) -> list[str]:
    metrics = report.get("metrics")
    if not metrics:
        return ["<h2>Criteria</h2>", "<p>Not evaluated: the formation phase did not fly.</p>"]
    out = ["<h2>Criteria</h2>", "<table>",
           "<tr><th>criterion</th><th>result</th><th>limit</th><th>value</th></tr>"]  # fmt: skip
    for name, c in metrics["criteria"].items():
        word = "held" if c["held"] else "failed"
        out.append(
            f'<tr><td>{_esc(name)}</td><td class="{word}">{word}</td><td>{_esc(_shown(c["limit"]))}</td>'
            f"<td>{_esc(_shown(c['value']))}</td></tr>"
        )
    out.append("</table>")
    return out


def render_report_html(report: dict, trace: Trace | None, mission: Mission) -> str:
    """The whole page (see the module docstring)."""
    title = f"Run report: {report.get('mission', mission.name)}"
    body = [f"<h1>{_esc(title)}</h1>"]
    if mission.description:
        body.append(f"<p>{_esc(mission.description)}</p>")
    body += _summary(report) + _vehicles_lost(report) + _warnings(report) + _criteria(report)
    body.append("<h2>Figures</h2>")
    if trace is None or len(trace.t_s) < 2:
        body.append("<p>Nothing flew in formation: the top view shows the mission's layout only.</p>")
    for name, fig in run_figures(trace, mission).items():
        body.append(f"<h3>{_esc(name)}</h3>")
        body.append(f'<img alt="{_esc(name)}" src="data:image/png;base64,{_png(fig)}">')
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{_esc(title)}</title>\n<style>{_STYLE}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + "\n</body>\n</html>\n"
    )


def write_report_html(path: Path, report: dict, trace: Trace | None, mission: Mission) -> None:
    Path(path).write_text(render_report_html(report, trace, mission), encoding="utf-8")


# ---------------------------------------------------------------------------------------------
# What the run directory keeps so that `python -m gcs report RUN_DIR` can draw the page again.
def save_trace(path: Path, trace: Trace) -> None:
    n = len(trace.vehicle_ids)
    np.savez_compressed(
        path,
        vehicle_ids=np.array(trace.vehicle_ids),
        t_s=np.array(trace.t_s, dtype=float),
        truth_ned_m=np.stack(trace.truth_ned_m) if trace.t_s else np.zeros((0, n, 3)),
        truth_velocity_ned_mps=np.stack(trace.truth_velocity_ned_mps) if trace.t_s else np.zeros((0, n, 3)),
        solve_ms=np.array(trace.solve_ms, dtype=float),
    )


def load_trace(path: Path) -> Trace:
    with np.load(path, allow_pickle=False) as data:
        trace = Trace([str(v) for v in data["vehicle_ids"]])
        for t, p, v in zip(data["t_s"], data["truth_ned_m"], data["truth_velocity_ned_mps"]):
            trace.add(float(t), p, v)
        trace.solve_ms = [float(x) for x in data["solve_ms"]]
    return trace


def mission_yaml(mission: Mission) -> str:
    """The mission as a file that loads to the same Mission: what differs from the defaults (an
    airframe file by its resolved path), so a default the file format cannot hold (inf) stays out."""

    def plain(v):
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [plain(x) for x in v]
        return v

    return yaml.safe_dump(plain(mission.model_dump(exclude_defaults=True)), sort_keys=False)


def write_run_files(run_dir: Path, report: dict, trace: Trace, mission: Mission) -> Path:
    """report.html, with the mission file, report.json and trace.npz it is drawn from."""
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / MISSION_FILE).write_text(mission_yaml(mission), encoding="utf-8")
    write_report(str(run_dir / REPORT_FILE), report)
    save_trace(run_dir / TRACE_FILE, trace)
    write_report_html(run_dir / HTML_FILE, report, trace, mission)
    return run_dir / HTML_FILE


def report_main(run_dir: str, out: str | None = None) -> int:
    """`python -m gcs report RUN_DIR [--out FILE]`: draw report.html again from the run's files."""
    d = Path(run_dir)
    missing = [name for name in (MISSION_FILE, REPORT_FILE, TRACE_FILE) if not (d / name).is_file()]
    if missing:
        print(f"gcs report: {d} lacks {', '.join(missing)} (written by `gcs run` since report.html "
              "exists; an older or refused run has none)", file=sys.stderr)  # fmt: skip
        return 2
    try:
        mission = load_mission(str(d / MISSION_FILE))
        report = json.loads((d / REPORT_FILE).read_text(encoding="utf-8"))
        trace = load_trace(d / TRACE_FILE)
    except Exception as err:  # a damaged file is named, never a traceback
        print(f"gcs report: {d}: cannot read the run's files: {type(err).__name__}: {err}", file=sys.stderr)
        return 2
    if trace.vehicle_ids != mission.vehicle_ids:
        print(f"gcs report: {d / TRACE_FILE} is not of {d / MISSION_FILE} (other vehicles)", file=sys.stderr)
        return 2
    target = Path(out) if out else d / HTML_FILE
    write_report_html(target, report, trace, mission)
    print(f"gcs: report written to {target}")
    return 0
