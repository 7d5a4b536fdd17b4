"""One run of a sweep, wherever it executes (a local pool thread or a Ray task).

The run is a child process in its own session: for a batch run gcs/sweep/worker.py forked from
a server process that has the simulator imported (multiprocessing's forkserver), for an SITL run
`python -m gcs run --headless --clock lockstep --speedup max` for an SITL run (its vehicle
processes are its children), with the run's own UDP ports drawn where it runs
(gcs/sim/ports.py), so runs on one node never collide. A run that exits without a report, or
with an error in it, or outlives `timeout_s` (its whole process group is killed) is retried
`retries` times, then recorded as failed with its error. The outcome is a plain dict
(gcs/sweep/results.py makes it a row).
"""

from __future__ import annotations

import functools
import json
import multiprocessing
import multiprocessing.context
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from gcs.launcher import _die_with_parent
from gcs.sim.ports import free_udp_ports
from gcs.sweep.expand import RunTask

KILL_GRACE_S = 5.0
STDERR_TAIL = 600  # characters of a failed run's output kept as its error


def code_root() -> str:
    """The directory the gcs package is imported from: the run's processes import the same code."""
    return str(Path(__file__).resolve().parents[2])


def execute(task: RunTask, out_dir: str) -> dict:
    """Fly the run (retrying a failure); its outcome: status, ok, error, report, attempts, wall_s."""
    run_dir = Path(out_dir) / "runs" / f"{task.index:05d}-{task.key}"
    start = time.monotonic()
    outcome: dict = {}
    for attempt in range(1, task.retries + 2):
        if _STOPPING.is_set():  # the sweep was interrupted: no new attempt
            outcome = {"status": "failed", "ok": False, "error": "the sweep was interrupted"}
            break
        outcome = _attempt(task, run_dir / f"attempt{attempt}")
        outcome["attempts"] = attempt
        if outcome["status"] != "failed":
            break
    outcome["wall_s"] = time.monotonic() - start
    outcome["log_dir"] = str(run_dir.relative_to(out_dir))
    return outcome


def _attempt(task: RunTask, run_dir: Path) -> dict:
    run_dir.mkdir(parents=True, exist_ok=True)
    mission_path = run_dir / "mission.yaml"
    mission_path.write_text(task.mission_yaml)
    report_path = run_dir / "report.json"
    report_path.unlink(missing_ok=True)
    if task.simulator == "batch":
        failed = _run_forked(task, mission_path, report_path, run_dir / "output.txt")
        if failed is not None:
            return failed
        returncode: int | None = None
    else:
        base = free_udp_ports(task.n_vehicles)
        cmd = [
            sys.executable, "-m", "gcs", "run", str(mission_path), "--headless", "--clock", "lockstep",
            "--speedup", "max", "--base-port", str(base), "--report", str(report_path),
            "--log-dir", str(run_dir / "logs"),
        ]  # fmt: skip
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (code_root(), env.get("PYTHONPATH")) if p)
        with open(run_dir / "output.txt", "wb") as output:
            proc = subprocess.Popen(
                cmd, stdout=output, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                start_new_session=True, preexec_fn=_die_with_parent,  # a killed Ray worker: the run ends
            )  # fmt: skip
            _LIVE.add(proc.pid)
            try:
                proc.wait(timeout=task.timeout_s)
            except subprocess.TimeoutExpired:
                _kill_group(proc.pid, proc.wait)
                return _timed_out(task)
            finally:
                if proc.poll() is None:  # interrupted (Ctrl-C, a cancelled task): leave nothing behind
                    _kill_group(proc.pid, proc.wait)
                _LIVE.discard(proc.pid)
        returncode = proc.returncode
    if not report_path.exists():
        lines = (run_dir / "output.txt").read_text(errors="replace").strip().splitlines()
        last = lines[-1][-STDERR_TAIL:] if lines else "no output"
        return {"status": "failed", "ok": False, "error": f"exit {returncode} without a report: {last}"}
    report = json.loads(report_path.read_text())
    if report.get("error"):
        return {"status": "failed", "ok": False, "error": str(report["error"]), "report": report}
    return {
        "status": "ok" if report["ok"] else "not_ok",
        "ok": bool(report["ok"]),
        "error": None,
        "report": report,
    }


def _timed_out(task: RunTask) -> dict:
    return {"status": "failed", "ok": False, "error": f"timed out after {task.timeout_s:g} s"}


@functools.cache
def _forkserver() -> multiprocessing.context.ForkServerContext:
    """A process that has the batch simulator imported, from which each batch run is forked: a
    run starts in milliseconds instead of a new Python's second of imports."""
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["gcs.sweep.worker"])
    return context


def _run_forked(task: RunTask, mission_path: Path, report_path: Path, output_path: Path) -> dict | None:
    """The batch run in a forked child; a failed outcome if it timed out, else None."""
    from gcs.sweep.worker import run_in_child

    child = _forkserver().Process(
        target=run_in_child, args=(str(mission_path), str(report_path), str(output_path)), daemon=False
    )
    child.start()
    assert child.pid is not None
    _LIVE.add(child.pid)
    try:
        child.join(task.timeout_s)
        if child.exitcode is None:
            _kill_group(child.pid, lambda timeout=None: child.join(timeout))
            return _timed_out(task)
    finally:
        if child.exitcode is None:
            _kill_group(child.pid, lambda timeout=None: child.join(timeout))
        _LIVE.discard(child.pid)
    return None


_LIVE: set[int] = set()  # the process groups of the runs flying in this process right now
_STOPPING = threading.Event()


def kill_running() -> None:
    """End every run this process is flying (the sweep was interrupted): their threads then
    return at once instead of waiting for runs nobody will record."""
    _STOPPING.set()
    for pid in list(_LIVE):
        try:
            os.killpg(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _kill_group(pid: int | None, wait) -> None:
    """End the run and every process it started (SITL vehicles): TERM, then KILL what is left."""
    if pid is None:
        return
    try:
        os.killpg(pid, signal.SIGTERM)
        wait(timeout=KILL_GRACE_S)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        pass
    try:
        os.killpg(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    wait()
