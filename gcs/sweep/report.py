"""The sweep's HTML page (sweep.html): the summary table, the failed runs with their errors, and
figures drawn headless with matplotlib (the Agg canvas, as gcs/report_figures.py), embedded as
base64 PNG (no URL, no JavaScript): per axis, each metric against the axis value (every run a
dot, the median a line) and the success rate with its Wilson 95 % interval; over seeds alone,
each metric's distribution."""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

from matplotlib.figure import Figure

from gcs.report_figures import _figure
from gcs.report_html import _STYLE, _png
from gcs.sweep.expand import SEED

REPORT_FILE = "sweep.html"


def _num(row: dict, metric: str) -> float:
    v = row.get(metric)
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else math.nan


def _axis_positions(rows: list[dict], axis: str) -> tuple[list[str], dict[str, int]]:
    labels = sorted({json.dumps(r.get(f"axis:{axis}")) for r in rows}, key=_order)
    return labels, {v: k for k, v in enumerate(labels)}


def _order(label: str):
    value = json.loads(label)
    return (0, value, "") if isinstance(value, int | float) else (1, 0, label)


def axis_figure(rows: list[dict], summary: list[dict], axis: str, metrics: list[str]) -> Figure:
    """Each metric against the axis value, and the success rate with its interval."""
    labels, pos = _axis_positions(rows, axis)
    fig = _figure(7.0, 2.2 * (len(metrics) + 1), 0.08, 0.95)
    by_value = {e["value"]: e for e in summary if e["axis"] == axis}
    fig.subplots_adjust(left=0.15)  # room for the metric names
    xs = list(range(len(labels)))
    for k, metric in enumerate(metrics):
        ax = fig.add_subplot(len(metrics) + 1, 1, k + 1)
        if not any(math.isfinite(_num(r, metric)) for r in rows):
            ax.text(0.5, 0.5, f"no run reported {metric}", ha="center", va="center", transform=ax.transAxes)
        ax.plot(
            [pos[json.dumps(r.get(f"axis:{axis}"))] for r in rows], [_num(r, metric) for r in rows],
            "o", alpha=0.4, color="tab:blue",
        )  # fmt: skip
        ax.plot(xs, [by_value[v][f"{metric}:median"] for v in labels], "-", color="black", label="median")
        ax.plot(xs, [by_value[v][f"{metric}:p95"] for v in labels], "--", color="tab:red", label="p95")
        ax.set_ylabel(metric, fontsize=8)
        ax.set_xticks(xs, labels)
        ax.legend(fontsize=7, loc="best")
        if k == 0:
            ax.set_title(f"against {axis}")
    ax = fig.add_subplot(len(metrics) + 1, 1, len(metrics) + 1)
    rate = [by_value[v]["success_rate"] for v in labels]
    lo = [r - by_value[v]["success_lo95"] for r, v in zip(rate, labels)]
    hi = [by_value[v]["success_hi95"] - r for r, v in zip(rate, labels)]
    ax.errorbar(xs, rate, yerr=[lo, hi], fmt="o-", capsize=4)
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("success rate (Wilson 95 %)", fontsize=8)
    ax.set_xticks(xs, labels)
    ax.set_xlabel(axis)
    return fig


def distribution_figure(rows: list[dict], metrics: list[str]) -> Figure:
    """Each metric's distribution over the runs (a sweep of seeds alone)."""
    fig = _figure(7.0, 2.2 * len(metrics), 0.1, 0.95)
    fig.subplots_adjust(hspace=0.6)
    for k, metric in enumerate(metrics):
        ax = fig.add_subplot(len(metrics), 1, k + 1)
        x = [v for r in rows if math.isfinite(v := _num(r, metric))]
        if not x:
            ax.text(0.5, 0.5, f"no run reported {metric}", ha="center", va="center", transform=ax.transAxes)
        ax.hist(x, bins=max(5, min(30, len(x) // 2 or 1)))
        ax.set_xlabel(metric, fontsize=8)
        ax.set_ylabel("runs", fontsize=8)
    return fig


def render_sweep_html(
    name: str, rows: list[dict], summary: list[dict], axes: list[str], metrics: list[str]
) -> str:
    esc = html.escape
    body = [f"<h1>Sweep {esc(name)}</h1>"]
    total = next(e for e in summary if e["axis"] == "(all)")
    body.append(
        f"<p>{total['runs']} runs: {total['ok']} ok, {total['failed']} failed; success rate "
        f"{total['success_rate']:.3f} (Wilson 95 % "
        f"[{total['success_lo95']:.3f}, {total['success_hi95']:.3f}])</p>"
    )
    cols = list(summary[0])
    body.append("<h2>Summary per axis value</h2><table><tr>" + "".join(f"<th>{esc(c)}</th>" for c in cols))
    for e in summary:
        cells = (f"{v:.3g}" if isinstance(v, float) and math.isfinite(v) else str(v) for v in e.values())
        body.append("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in cells) + "</tr>")
    body.append("</table>")
    failed = [r for r in rows if r.get("status") == "failed"]
    if failed:
        body.append(
            "<h2>Failed runs</h2><table><tr><th>run</th><th>values</th><th>error</th><th>log</th></tr>"
        )
        for r in failed:
            values = {k[5:]: v for k, v in r.items() if k.startswith("axis:")}
            body.append(
                f"<tr><td>{r['run']}</td><td>{esc(json.dumps(values))}</td>"
                f"<td class='failed'>{esc(str(r.get('error')))}</td>"
                f"<td>{esc(str(r.get('log_dir')))}</td></tr>"
            )
        body.append("</table>")
    body.append("<h2>Figures</h2>")
    plotted = [a for a in axes if a != SEED]
    figures = [(f"against {a}", axis_figure(rows, summary, a, metrics)) for a in plotted]
    if not plotted:
        figures.append(("distributions", distribution_figure(rows, metrics)))
    for title, fig in figures:
        body.append(f'<img alt="{esc(title)}" src="data:image/png;base64,{_png(fig)}">')
    return (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>Sweep {esc(name)}</title>"
        f"<style>{_STYLE}</style></head><body>{''.join(body)}</body></html>"
    )


def write_sweep_html(
    out_dir: Path, name: str, rows: list[dict], summary: list[dict], axes: list[str], metrics: list[str]
) -> Path:
    path = out_dir / REPORT_FILE
    path.write_text(render_sweep_html(name, rows, summary, axes, metrics))
    return path
