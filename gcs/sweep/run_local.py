"""Runs on this machine: a pool of `workers` runs at a time (default: the cores), each run its
own process (gcs/sweep/execute.py), outcomes yielded as they finish."""

from __future__ import annotations

import os
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait

from gcs.sweep.execute import execute, kill_running
from gcs.sweep.expand import RunTask


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)))


def run_local(
    tasks: list[RunTask], out_dir: str, workers: int | None = None
) -> Iterator[tuple[RunTask, dict]]:
    """(task, outcome) for every task, in the order they finish."""
    # Threads only wait: each run is a child process, so a hung one is killed, not the pool.
    with ThreadPoolExecutor(max_workers=workers or default_workers()) as pool:
        pending: dict[Future, RunTask] = {pool.submit(execute, t, out_dir): t for t in tasks}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield pending.pop(fut), fut.result()
        finally:
            if pending:  # interrupted: nothing left running, nothing left to start
                for fut in pending:
                    fut.cancel()
                kill_running()
