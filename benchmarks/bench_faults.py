"""Faults a fleet meets, flown end to end: per fault, did the mission complete, how close did
the vehicles come, how well did the formation hold, and what did each vehicle do.

Run: .venv/bin/python benchmarks/bench_faults.py [SCENARIO ...] [--list] [--quick]
Every scenario flies 3 PX4 quads (gcs.mission.generated.grid_mission(3), 3 m take-off) at 1x
on the wall clock as a fleet launched by hand, `gcs run --attach --clock wall` through the lossy
UDP proxy (gcs/sim/fault_flight.py, gcs/sim/lossy_proxy.py), as tests/test_faults.py does.
A scenario is a row of SCENARIOS: its loss and delay, the formation's length, and what it does
when the GCS prints a line (cut a link, kill a vehicle, send a stranger's frames). To add one,
add a row (a killed-and-resumed GCS is the next). Per vehicle the table gives the report's
`vehicle_outcomes`: how it ended, its failsafe, its rejoins, its history.
"""

from __future__ import annotations

import argparse
import os
import platform
import socket
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from gcs.mission.generated import grid_mission
from gcs.sim.fault_flight import OnLine, fly_through_proxy
from gcs.sim.lossy_proxy import LossyProxy
from mavproto.codec import MAV, new_mavlink

FORMATION_LINE = "phase: formation"


@dataclass(frozen=True)
class Scenario:
    what: str
    duration_s: float = 10.0  # the formation phase (simulated = wall s at 1x)
    loss: float = 0.0
    delay_s: float = 0.0
    seed: int = 1
    # Called once per run: returns what to do on each line the GCS prints (None: nothing).
    on_line: Callable[[], OnLine] | None = None


def at_formation(action: Callable[[LossyProxy, list], None], after_s: float = 0.0) -> Callable[[], OnLine]:
    """`action(proxy, vehicles)` once, `after_s` wall seconds after the formation starts."""

    def make() -> OnLine:
        done = {"started": False}

        def on_line(line: str, proxy: LossyProxy, vehicles: list) -> None:
            if FORMATION_LINE in line and not done["started"]:
                done["started"] = True
                threading.Timer(after_s, action, (proxy, vehicles)).start()

        return on_line

    return make


def cut_link(index: int, seconds: float) -> Callable[[LossyProxy, list], None]:
    return lambda proxy, vehicles: proxy.cut(index, seconds)


def kill_vehicle(index: int) -> Callable[[LossyProxy, list], None]:
    return lambda proxy, vehicles: vehicles[index].kill()


def spoofed_heartbeats(index: int, seconds: float = 5.0) -> Callable[[LossyProxy, list], None]:
    """A stranger claims vehicle `index`'s sysid from a new address: PX4 quad heartbeats at
    1 Hz straight to the GCS's port for that vehicle."""

    def act(proxy: LossyProxy, vehicles: list) -> None:
        mav = new_mavlink(index + 1, 1)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            for _ in range(int(seconds)):
                hb = mav.heartbeat_encode(MAV.MAV_TYPE_QUADROTOR, MAV.MAV_AUTOPILOT_PX4, 0, 0, 4, 3)
                sock.sendto(hb.pack(mav), proxy.lanes[index].gcs_addr)
                time.sleep(1.0)

    return act


def stranger_setpoints(index: int, seconds: float = 2.0) -> Callable[[LossyProxy, list], None]:
    """A stranger (sysid 254) streams position setpoints to vehicle `index` at 50 Hz, straight to
    its address: 3 m east and 6 m up of the formation's frame origin."""

    def act(proxy: LossyProxy, vehicles: list) -> None:
        addr = proxy.lanes[index].vehicle_addr
        if addr is None:
            return
        mav = new_mavlink(254, 190)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            for _ in range(int(seconds * 50)):
                sp = mav.set_position_target_local_ned_encode(
                    0, index + 1, 1, MAV.MAV_FRAME_LOCAL_NED, 0b110111111000, 0, 3, -6, *[0] * 8
                )
                sock.sendto(sp.pack(mav), addr)
                time.sleep(0.02)

    return act


SCENARIOS: dict[str, Scenario] = {
    "loss 20 %": Scenario("20 % loss + 100 ms delay each way", loss=0.2, delay_s=0.1),
    "loss 40 %": Scenario("40 % loss + 100 ms delay each way", loss=0.4, delay_s=0.1),
    "cut 5 s": Scenario(
        "uav3's link cut both ways for 5 s at the formation's start (rejoin: true)",
        duration_s=30.0,
        on_line=at_formation(cut_link(2, 5.0)),
    ),
    "killed vehicle": Scenario(
        "uav3's process killed (SIGKILL) 3 s into the formation",
        duration_s=20.0,
        on_line=at_formation(kill_vehicle(2), after_s=3.0),
    ),
    "spoofed heartbeat": Scenario(
        "a stranger's heartbeats claim uav2's sysid from a new address, 1 Hz for 5 s",
        duration_s=15.0,
        on_line=at_formation(spoofed_heartbeats(1), after_s=2.0),
    ),
    "stranger setpoints": Scenario(
        "a stranger (sysid 254) streams setpoints to uav1 for 2 s at 50 Hz (3 m aside, 6 m up)",
        duration_s=15.0,
        on_line=at_formation(stranger_setpoints(0), after_s=2.0),
    ),
}


def mission(name: str, duration_s: float) -> dict:
    data = grid_mission(3, duration_s=duration_s, seed=3, name=name.replace(" ", "_").replace("%", "pct"))
    data["takeoff_alt_m"] = 3.0
    for wp in data["leader"]["waypoints"]:
        wp["ned_m"][2] = -3.0
    return data


def fly(name: str, sc: Scenario, workdir: Path) -> dict:
    start = time.monotonic()
    report = fly_through_proxy(
        mission(name, sc.duration_s),
        workdir,
        loss=sc.loss,
        delay_s=sc.delay_s,
        seed=sc.seed,
        on_line=sc.on_line() if sc.on_line else None,
    )
    report["_wall_s"] = time.monotonic() - start
    report["_duration_s"] = sc.duration_s
    return report


def _m(value) -> str:
    return "-" if value is None else f"{value:.2f}"


def vehicle_line(o: dict) -> str:
    parts = [o["ended"]]
    if o["failsafe"]:
        parts.append(f"failsafe {o['failsafe']} ({o['failsafe_result'] or 'no answer'})")
    if o["rejoins"]:
        parts.append(f"rejoined {o['rejoins']}x")
    events = "; ".join(f"t {h['sim_time_s']:.1f} {h['event']}" for h in o["history"])
    return ", ".join(parts) + (f" [{events}]" if events else "")


def vehicles_cell(report: dict) -> str:
    """What each vehicle did, vehicles that did the same grouped: "uav1, uav2: landed ..."."""
    groups: dict[str, list[str]] = {}
    for o in report["vehicle_outcomes"]:
        groups.setdefault(vehicle_line(o), []).append(o["id"])
    return "; ".join(f"{', '.join(ids)}: {line}" for line, ids in groups.items())


def print_row(name: str, report: dict) -> None:
    m = report["metrics"]
    completed = report["error"] is None and abs(report["sim_duration_s"] - report["_duration_s"]) < 1e-6
    print(
        f"| {name} | {'yes' if completed else 'no'} | {'yes' if report['ok'] else 'no'} "
        f"| {_m(m.get('min_separation_m'))} | {_m(m.get('formation_error_final_m'))} "
        f"| {report['_wall_s']:.0f} | {vehicles_cell(report)} |"
    )


def print_notes(name: str, report: dict) -> None:
    """The error and the warnings of a run, under the table."""
    notes = ([f"error: {report['error']}"] if report["error"] else []) + [
        f"warning: {w}" for w in report.get("warnings", [])
    ]
    failed = [k for k, c in report["metrics"]["criteria"].items() if not c["held"]]
    if failed:
        notes.append(f"criteria not met: {', '.join(failed)}")
    phases = report.get("phases", {})
    if phases:
        notes.append("wall s by phase: " + ", ".join(f"{k} {v['wall_s']:.0f}" for k, v in phases.items()))
    for note in notes:
        print(f"- {name}: {note}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", help=f"of: {', '.join(SCENARIOS)} (default: all)")
    parser.add_argument("--list", action="store_true", help="list the scenarios and exit")
    parser.add_argument("--quick", action="store_true", help="only the first scenario (checks the script)")
    args = parser.parse_args()
    if args.list:
        for name, sc in SCENARIOS.items():
            print(f"{name}: {sc.what}")
        return
    unknown = [s for s in args.scenarios if s not in SCENARIOS]
    if unknown:
        parser.error(f"unknown scenario(s) {unknown}; known: {list(SCENARIOS)}")
    names = args.scenarios or list(SCENARIOS)[: 1 if args.quick else None]
    print(
        f"python {platform.python_version()}, nproc {os.cpu_count()}, "
        f"load average {os.getloadavg()[0]:.2f}; 3 PX4 quads at 1x (wall clock), 3 m take-off"
    )
    for name in names:
        print(f"{name}: {SCENARIOS[name].what}")
    print()
    print(
        "| fault | completed | criteria met | min separation m | formation error at end m "
        "| wall s | what each vehicle did (t: simulated s of the run) |"
    )
    print("|---|---|---|---|---|---|---|")
    reports: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for k, name in enumerate(names):
            workdir = Path(tmp) / f"run{k}"
            workdir.mkdir()
            reports[name] = report = fly(name, SCENARIOS[name], workdir)
            print_row(name, report)
    print()
    for name, report in reports.items():
        print_notes(name, report)
    done, completed = len(reports), sum(r["error"] is None for r in reports.values())
    print(f"\nload average at the end {os.getloadavg()[0]:.2f}")
    print(f"faults {done} completed {completed}")


if __name__ == "__main__":
    main()
