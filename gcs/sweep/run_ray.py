"""Runs on a Ray cluster (`pip install .[cluster]`): each run a Ray task calling the same
gcs/sweep/execute.py as the local pool (its processes inside the task, its ports drawn on its
node), outcomes streamed back as they finish (ray.wait). An address that does not answer is
refused within CONNECT_TIMEOUT_S, naming it, before Ray is asked (its own wait is a minute).

--ray auto: the cluster RAY_ADDRESS or `ray start` on this machine names, else a new one here;
--ray local: a private cluster for this sweep only, listening on 127.0.0.1 only;
--ray HOST:PORT (or ray://HOST:PORT for Ray Client): that cluster's head node.
The nodes need the project installed (`pip install .[cluster]` on each) and the sweep's
output directory on a path every node can write (a shared file system) to keep the run logs.
"""

from __future__ import annotations

import os
import socket
import threading
from collections.abc import Iterator
from typing import Any

from gcs.sweep.execute import execute
from gcs.sweep.expand import RunTask

CONNECT_TIMEOUT_S = 3.0
INSTALL_HINT = "Ray is not installed: pip install '.[cluster]' (or pip install ray)"


class RayUnavailable(Exception):
    """Ray is not installed or the cluster cannot be reached; the message says which and how."""


def _ray(address: str | None = None) -> Any:
    if address == "local":
        # Ray swaps a 127.0.0.1 node address for the machine's outside one (read when ray is
        # imported) unless told this is a one-machine cluster; then every Ray server listens on
        # the loopback only.
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    try:
        import ray
    except ImportError:
        raise RayUnavailable(INSTALL_HINT) from None
    return ray


def check_address(address: str) -> None:
    """Refuse, within about CONNECT_TIMEOUT_S, an address where no Ray cluster answers: nothing
    listens (TCP), or what answers is not a Ray head (its GCS gives no cluster id in time)."""
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit() or not host:
        raise RayUnavailable(f"--ray {address}: give auto, local, HOST:PORT or ray://HOST:PORT")
    try:
        with socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S):
            pass
    except OSError as exc:
        raise RayUnavailable(
            f"no Ray cluster answers at {address} ({exc.strerror or exc} within {CONNECT_TIMEOUT_S:g} s)"
        ) from None
    if address.startswith("ray://"):
        return  # Ray Client speaks its own protocol: ray.init tells
    gcs_client = _ray()._raylet.GcsClient  # what ray.init connects with, called once here

    outcome: list[BaseException | None] = []

    def probe() -> None:
        try:
            gcs_client(address=hostport)
            outcome.append(None)
        except Exception as exc:  # a refusal of any kind: the address is not a Ray head
            outcome.append(exc)

    thread = threading.Thread(target=probe, daemon=True)  # abandoned if it never returns
    thread.start()
    thread.join(CONNECT_TIMEOUT_S)
    if not outcome:
        raise RayUnavailable(f"no Ray cluster answers at {address} (no reply within {CONNECT_TIMEOUT_S:g} s)")
    if outcome[0] is not None:
        raise RayUnavailable(f"no Ray cluster answers at {address} (what answers says: {outcome[0]})")


def connect(address: str, workers: int | None = None) -> None:
    ray = _ray(address)
    if ray.is_initialized():
        return
    if address == "local":
        kwargs: dict = {"num_cpus": workers} if workers else {}
        ray.init(
            address="local", include_dashboard=False, _node_ip_address="127.0.0.1",
            logging_level="WARNING", log_to_driver=False, **kwargs,
        )  # fmt: skip
        return
    if address == "auto":
        ray.init(include_dashboard=False, logging_level="WARNING", log_to_driver=False)
        return
    check_address(address)
    ray.init(address=address, logging_level="WARNING", log_to_driver=False)


def run_ray(
    tasks: list[RunTask], out_dir: str, address: str, workers: int | None = None
) -> Iterator[tuple[RunTask, dict]]:
    """(task, outcome) for every task, in the order they finish on the cluster."""
    ray = _ray()
    connect(address, workers)
    remote = ray.remote(num_cpus=1, max_retries=1)(execute)
    pending = {remote.remote(t, out_dir): t for t in tasks}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                task = pending.pop(ref)
                try:
                    outcome = ray.get(ref)
                except Exception as exc:  # the task's worker died twice (Ray retried it once)
                    outcome = {
                        "status": "failed",
                        "ok": False,
                        "error": f"Ray task failed: {exc}",
                        "attempts": 2,
                    }
                yield task, outcome
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
