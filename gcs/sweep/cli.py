"""`python -m gcs sweep SWEEP.yaml [--workers N] [--ray auto|local|ADDRESS] [--out DIR]`.

Plans every run (refusing a bad sweep with every problem before anything runs), skips the runs
already recorded in --out (resume), flies the rest on the local pool or on Ray, printing
progress (finished/failed/ETA) as runs finish, then writes results.csv (and .parquet), the
summary (printed and summary.csv) and sweep.html. Exit 0 when every run was ok, 1 when some
run was not ok or failed, 2 when the sweep was refused.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from gcs.sweep.expand import RunTask, plan_runs
from gcs.sweep.report import write_sweep_html
from gcs.sweep.results import ResultStore, make_row, write_tables
from gcs.sweep.spec import SweepError, SweepSpec, load_sweep
from gcs.sweep.summary import format_summary, summarize, write_summary


def add_parser(sub) -> None:
    sw = sub.add_parser(
        "sweep", help="fly a mission over seeds and parameter axes; a table, a summary, a report"
    )
    sw.add_argument("sweep", metavar="SWEEP.yaml")
    sw.add_argument(
        "--workers", type=_positive, default=None, help="runs at a time on this machine (default: its cores)"
    )
    sw.add_argument(
        "--ray", metavar="auto|local|ADDRESS",
        help="run each run as a Ray task: auto (RAY_ADDRESS or the cluster on this machine, else a new one), "
        "local (a private one on this machine), or the head node's HOST:PORT (pip install '.[cluster]')",
    )  # fmt: skip
    sw.add_argument(
        "--out", type=Path, help="the sweep's directory (default sweeps/out/<name>); resumes there"
    )


@dataclass
class SweepResult:
    tasks: list[RunTask]
    rows: list[dict]
    skipped: int
    summary: list[dict]
    out_dir: Path


def run_sweep(
    spec: SweepSpec, base_dir: Path, out_dir: Path, workers: int | None = None, ray: str | None = None,
    log=print,
) -> SweepResult:  # fmt: skip
    """Plan, resume, fly, write: the whole sweep (SweepError or RayUnavailable before any run)."""
    tasks = plan_runs(spec, base_dir)
    if ray is not None:
        from gcs.sweep.run_ray import connect

        connect(ray, workers)  # refused here, before anything runs, if it does not answer
    store = ResultStore(out_dir)
    todo = [t for t in tasks if not store.done(t.key)]
    skipped = len(tasks) - len(todo)
    log(f"sweep {spec.name}: {len(tasks)} runs ({spec.simulator}), {skipped} already done in {out_dir}")
    if todo:
        if ray is not None:
            from gcs.sweep.run_ray import run_ray

            stream = run_ray(todo, str(out_dir), ray, workers)
        else:
            from gcs.sweep.run_local import run_local

            stream = run_local(todo, str(out_dir), workers)
        progress = _Progress(len(todo), log)
        for task, outcome in stream:
            row = make_row(task, outcome)
            store.add(row)
            progress.finished(task, row)
    rows = store.table(tasks)
    axes = list(tasks[0].values) if tasks else []
    summary = summarize(rows, axes, spec.metrics)
    missing = [m for m in spec.metrics if not any(m in r for r in rows)]
    if missing:
        log(f"sweep: no run's report has the metric(s) {', '.join(missing)}")
    for path in write_tables(out_dir, rows):
        log(f"sweep: results in {path}")
    log(f"sweep: summary in {write_summary(out_dir, summary)}")
    log(format_summary(summary, spec.metrics))
    log(f"sweep: report in {write_sweep_html(out_dir, spec.name, rows, summary, axes, spec.metrics)}")
    return SweepResult(tasks, rows, skipped, summary, out_dir)


class _Progress:
    def __init__(self, total: int, log):
        self.total, self.log = total, log
        self.done = self.failed = 0
        self.start = time.monotonic()

    def finished(self, task: RunTask, row: dict) -> None:
        self.done += 1
        self.failed += row["status"] == "failed"
        elapsed = time.monotonic() - self.start
        eta = elapsed / self.done * (self.total - self.done)
        what = row["status"] if row["status"] != "failed" else f"FAILED ({row['error']})"
        self.log(
            f"sweep: [{self.done}/{self.total}] {self.failed} failed, ETA {_duration(eta)}: "
            f"run {task.index} {json.dumps(task.values)} {what} in {row['wall_s']:.1f} s"
        )


def _duration(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def sweep_main(args) -> int:
    from gcs.sweep.run_ray import RayUnavailable

    def interrupted(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, interrupted)  # a scheduler's stop: as Ctrl-C, the runs ended
    try:
        spec, base_dir = load_sweep(args.sweep)
        out = args.out or Path("sweeps") / "out" / spec.name
        result = run_sweep(spec, base_dir, out, args.workers, args.ray, log=lambda m: print(m, flush=True))
    except SweepError as err:
        for problem in err.problems:
            print(f"{args.sweep}: {problem}", file=sys.stderr)
        print(f"{args.sweep}: {len(err.problems)} problem(s); nothing runs", file=sys.stderr)
        return 2
    except RayUnavailable as err:
        print(f"gcs sweep: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("gcs sweep: interrupted; run it again with the same --out to continue", file=sys.stderr)
        return 2
    return 0 if all(r["status"] == "ok" for r in result.rows) else 1


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError("give a whole number >= 1")
    return value
