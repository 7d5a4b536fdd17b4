"""The sweep's summary: per value of each axis, the success rate with its Wilson 95 % interval
and the median and 95th percentile of each metric, over the runs holding that value.

Success = the run flew and every criterion held (status ok); a failed run (raised, timed out)
counts as a failure. Metrics are summarised over the runs that produced them (NaN left out).
The Wilson score interval (Wilson 1927) stays inside [0, 1] and is honest at 0/n and n/n,
where the normal approximation collapses to a point.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile
SUMMARY_FILE = "summary.csv"


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (successes of n)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def _stats(values: list) -> tuple[float, float, int]:
    x = np.array([v for v in values if isinstance(v, int | float) and not isinstance(v, bool)], dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return (math.nan, math.nan, 0)
    return (float(np.median(x)), float(np.percentile(x, 95)), int(x.size))


def summarize(rows: list[dict], axes: list[str], metrics: list[str]) -> list[dict]:
    """One entry per (axis, value), and one "(all)" entry over every run."""
    groups: list[tuple[str, str, list[dict]]] = [("(all)", "", rows)]
    for axis in axes:
        col = f"axis:{axis}"
        values: dict[str, list[dict]] = {}
        for row in rows:
            values.setdefault(json.dumps(row.get(col)), []).append(row)
        groups += [(axis, value, members) for value, members in values.items()]
    out = []
    for axis, value, members in groups:
        n = len(members)
        ok = sum(1 for r in members if r.get("status") == "ok")
        lo, hi = wilson_interval(ok, n)
        entry = {
            "axis": axis, "value": value, "runs": n, "ok": ok,
            "failed": sum(1 for r in members if r.get("status") == "failed"),
            "success_rate": ok / n if n else math.nan, "success_lo95": lo, "success_hi95": hi,
        }  # fmt: skip
        for m in metrics:
            median, p95, _ = _stats([r.get(m) for r in members])
            entry[f"{m}:median"] = median
            entry[f"{m}:p95"] = p95
        out.append(entry)
    return out


def write_summary(out_dir: Path, summary: list[dict]) -> Path:
    import csv

    path = out_dir / SUMMARY_FILE
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(summary[0]))
        writer.writeheader()
        writer.writerows(summary)
    return path


def format_summary(summary: list[dict], metrics: list[str]) -> str:
    """The summary as a text table (printed at the end of a sweep)."""
    head = ["axis", "value", "runs", "ok", "failed", "success (95 % CI)"] + [f"{m} med/p95" for m in metrics]
    lines = [head]
    for e in summary:
        cells = [
            e["axis"], e["value"], str(e["runs"]), str(e["ok"]), str(e["failed"]),
            f"{e['success_rate']:.2f} [{e['success_lo95']:.2f}, {e['success_hi95']:.2f}]",
        ]  # fmt: skip
        for m in metrics:
            cells.append(f"{_num(e[f'{m}:median'])} / {_num(e[f'{m}:p95'])}")
        lines.append(cells)
    widths = [max(len(row[k]) for row in lines) for k in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in lines)


def _num(v: float) -> str:
    return "n/a" if not math.isfinite(v) else f"{v:.3g}"
