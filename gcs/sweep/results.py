"""The sweep's results: one row per run, kept as runs finish, resumable.

`runs.jsonl` in the sweep's directory gets a line per finished run (appended and flushed at
once: an interrupted sweep loses nothing finished), keyed by gcs/sweep/expand.py's run key;
a re-run of the same sweep skips the keys it holds. `results.csv` (always) and
`results.parquet` (when pyarrow is installed) are the table: the axes' values, seed, status,
ok, error, every scalar report metric, each criterion held, attempts, wall time, log directory.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

from gcs.sweep.expand import RunTask

RUNS_FILE = "runs.jsonl"
CSV_FILE = "results.csv"
PARQUET_FILE = "results.parquet"
FIXED = ["run", "key", "status", "ok", "error", "attempts", "wall_s", "log_dir"]


def make_row(task: RunTask, outcome: dict) -> dict:
    """A run's row: its combination, its outcome and every scalar metric of its report."""
    row: dict[str, Any] = {"run": task.index, "key": task.key}
    row.update({f"axis:{k}": _cell(v) for k, v in task.values.items()})
    for name in ("status", "ok", "error", "attempts", "wall_s", "log_dir"):
        row[name] = outcome.get(name)
    report = outcome.get("report") or {}
    metrics = report.get("metrics") or {}
    for name, value in metrics.items():
        if isinstance(value, bool | int | float) or value is None:
            row[name] = value
    for name, entry in (metrics.get("criteria") or {}).items():
        row[f"held:{name}"] = entry.get("held")
    return row


def _cell(value: Any) -> Any:
    return value if isinstance(value, bool | int | float | str) else json.dumps(value)


class ResultStore:
    """runs.jsonl of one sweep directory: what is done, and a line appended per run."""

    def __init__(self, out_dir: Path):
        self.out_dir = out_dir
        out_dir.mkdir(parents=True, exist_ok=True)
        self.path = out_dir / RUNS_FILE
        self.rows: dict[str, dict] = {}
        if self.path.exists():
            for line in self.path.read_text().splitlines():
                if line.strip():
                    try:
                        row = json.loads(line)
                    except json.JSONDecodeError:
                        continue  # a line cut short by an interruption: that run flies again
                    self.rows[row["key"]] = row

    def done(self, key: str) -> bool:
        return key in self.rows

    def add(self, row: dict) -> None:
        self.rows[row["key"]] = row
        with self.path.open("a") as f:
            f.write(json.dumps(row, default=_plain) + "\n")
            f.flush()

    def table(self, tasks: list[RunTask]) -> list[dict]:
        """The rows of this sweep's runs, in run order (a row of another sweep is left out)."""
        return [self.rows[t.key] for t in tasks if t.key in self.rows]


def _plain(value: Any) -> Any:
    return None if isinstance(value, float) and not math.isfinite(value) else str(value)


def columns(rows: list[dict]) -> list[str]:
    seen: dict[str, None] = {}
    for row in rows:
        seen.update(dict.fromkeys(row))
    axes = [c for c in seen if c.startswith("axis:")]
    held = sorted(c for c in seen if c.startswith("held:"))
    metrics = sorted(c for c in seen if c not in FIXED and c not in axes and c not in held)
    return ["run", "key", *axes, *FIXED[2:], *metrics, *held]


def write_tables(out_dir: Path, rows: list[dict]) -> list[Path]:
    """results.csv, and results.parquet when pyarrow is there; the files written."""
    cols = columns(rows)
    written = [out_dir / CSV_FILE]
    with written[0].open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=cols)
        writer.writeheader()
        for row in rows:
            writer.writerow({c: row.get(c) for c in cols})
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    table = pa.Table.from_pylist([{c: row.get(c) for c in cols} for row in rows])
    pq.write_table(table, out_dir / PARQUET_FILE)
    return [*written, out_dir / PARQUET_FILE]
