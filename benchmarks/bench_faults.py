"""Faults a fleet meets, flown end to end: per fault, did the mission complete, how close did
the vehicles come, how well did the formation hold, and what did each vehicle do.

Run: .venv/bin/python benchmarks/bench_faults.py [SCENARIO ...] [--list] [--quick]
Every scenario flies 3 PX4 quads (gcs.mission.generated.grid_mission(3), 3 m take-off) at 1x
on the wall clock as a fleet launched by hand, `gcs run --attach --clock wall` through the lossy
UDP proxy (gcs/sim/fault_flight.py, gcs/sim/lossy_proxy.py), as tests/test_faults.py does.
A scenario is a row of SCENARIOS: its loss and delay, the formation's length, and what it does
when the GCS prints a line (cut a link, kill a vehicle, send a stranger's frames), whether the
fleet signs (MAVLink 2 signing, a key shared by the vehicles and the GCS), or its own flight
driver (the killed and resumed GCS: gcs.sim.fault_flight.fly_killed_and_resumed). To add one,
add a row. Per vehicle the table gives the report's `vehicle_outcomes`: how it ended, its
failsafe, its rejoins, its history; what a scenario's stranger heard back goes under the table.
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
from gcs.sim.fault_flight import OnLine, fly_killed_and_resumed, fly_through_proxy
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
    # Called once per run: returns what to do on each line the GCS prints (None: nothing); an
    # OnLine with a `notes` list says there what it saw (printed under the table).
    on_line: Callable[[], OnLine] | None = None
    signed: bool = False  # vehicles and GCS sign with one key (gcs run --signing-key-file)
    # Its own flight: (mission data, workdir, scenario) -> report; None: fly_through_proxy.
    flight: Callable[[dict, Path, Scenario], dict] | None = None


class AtFormation:
    """`action(proxy, vehicles, notes)` once, `after_s` wall seconds after the formation starts."""

    def __init__(self, action: Callable[..., None], after_s: float) -> None:
        self.action, self.after_s = action, after_s
        self.started = False
        self.notes: list[str] = []

    def __call__(self, line: str, proxy: LossyProxy, vehicles: list) -> None:
        if FORMATION_LINE in line and not self.started:
            self.started = True
            threading.Timer(self.after_s, self.action, (proxy, vehicles, self.notes)).start()


def at_formation(action: Callable[..., None], after_s: float = 0.0) -> Callable[[], OnLine]:
    return lambda: AtFormation(action, after_s)


def cut_link(index: int, seconds: float) -> Callable[[LossyProxy, list], None]:
    return lambda proxy, vehicles, notes: proxy.cut(index, seconds)


def kill_vehicle(index: int) -> Callable[[LossyProxy, list], None]:
    return lambda proxy, vehicles, notes: vehicles[index].kill()


def spoofed_heartbeats(index: int, seconds: float = 5.0) -> Callable[[LossyProxy, list], None]:
    """A stranger claims vehicle `index`'s sysid from a new address: PX4 quad heartbeats at
    1 Hz straight to the GCS's port for that vehicle."""

    def act(proxy: LossyProxy, vehicles: list, notes: list[str]) -> None:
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

    def act(proxy: LossyProxy, vehicles: list, notes: list[str]) -> None:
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


def forced_disarm(index: int, tries: int = 3) -> Callable[[LossyProxy, list, list[str]], None]:
    """A stranger (sysid 254, unsigned, as a pymavlink script would) sends vehicle `index`
    MAV_CMD_COMPONENT_ARM_DISARM(0, 21196), the forced disarm, addressed to it (target sysid
    index + 1, component 1), straight to its address, `tries` times 0.3 s apart; notes the
    COMMAND_ACKs it hears back (none: refused without a word, as a signing vehicle does)."""

    def act(proxy: LossyProxy, vehicles: list, notes: list[str]) -> None:
        addr = proxy.lanes[index].vehicle_addr
        if addr is None:
            notes.append("the stranger found no vehicle address")
            return
        mav = new_mavlink(254, 190)
        acks: list[str] = []
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.settimeout(0.05)
            start = time.monotonic()
            sent = 0
            while time.monotonic() < start + tries * 0.3 + 1.0:  # 1 s more for the answers
                if sent < tries and time.monotonic() >= start + sent * 0.3:
                    cmd = mav.command_long_encode(
                        index + 1, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, sent, 0, 21196, 0, 0, 0, 0, 0
                    )
                    sock.sendto(cmd.pack(mav), addr)
                    sent += 1
                try:
                    data = sock.recv(4096)
                except TimeoutError:
                    continue
                for msg in mav.parse_buffer(data) or []:
                    if msg.get_type() == "COMMAND_ACK" and msg.command == MAV.MAV_CMD_COMPONENT_ARM_DISARM:
                        acks.append(MAV.enums["MAV_RESULT"][msg.result].name)
        notes.append(
            f"the stranger sent uav{index + 1} {tries} forced disarms (21196); heard back: "
            + (", ".join(acks) if acks else "nothing")
        )

    return act


def killed_and_resumed(kill_at_mission_s: float, orphan_s: float) -> Callable[[dict, Path, Scenario], dict]:
    """The GCS killed (SIGKILL) once the mission time it writes in its run directory reaches
    `kill_at_mission_s`, the fleet left alone `orphan_s` wall s (its modes heard meanwhile), then
    `gcs run --attach --resume RUN_DIR` takes it over and finishes."""

    def flight(data: dict, workdir: Path, sc: Scenario) -> dict:
        report = fly_killed_and_resumed(
            data, workdir, kill_at_mission_s, orphan_s, loss=sc.loss, delay_s=sc.delay_s, seed=sc.seed
        )
        killed = report["_killed_state"]
        orphans = "; ".join(f"{vid} {' -> '.join(m)}" for vid, m in sorted(report["_orphan_modes"].items()))
        found = next((ln for ln in report["_output"].splitlines() if "resuming " in ln), "")
        report["_notes"] = [
            f"killed at mission time {killed['mission_time_s']:.1f} s (the state it last wrote); "
            f"modes heard in the {orphan_s:g} s alone: {orphans or 'none'}",
            f"resumed: mission_time_start_s {report['mission_time_start_s']}, "
            f"resumed {report['resumed']}; {found.strip()}",
        ]
        return report

    return flight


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
    "killed GCS resumed": Scenario(
        "the GCS killed (SIGKILL) 5 s into a 20 s formation, the fleet alone 4 s, then "
        "`gcs run --attach --resume RUN_DIR`",
        duration_s=20.0,
        flight=killed_and_resumed(kill_at_mission_s=5.0, orphan_s=4.0),
    ),
    "stranger disarm": Scenario(
        "a stranger (sysid 254, unsigned) sends uav2 a forced disarm (21196) 3 s into the formation",
        duration_s=15.0,
        on_line=at_formation(forced_disarm(1), after_s=3.0),
    ),
    "stranger disarm, signed": Scenario(
        "the same forced disarm, the fleet signing (gcs run --signing-key-file, vehicles with the key)",
        duration_s=15.0,
        signed=True,
        on_line=at_formation(forced_disarm(1), after_s=3.0),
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
    data = mission(name, sc.duration_s)
    if sc.flight is not None:
        report = sc.flight(data, workdir, sc)
    else:
        key_file = None
        if sc.signed:
            key_file = workdir / "fleet.key"
            key_file.write_text("a fleet passphrase for the fault bench\n")
        on_line = sc.on_line() if sc.on_line else None
        report = fly_through_proxy(
            data,
            workdir,
            loss=sc.loss,
            delay_s=sc.delay_s,
            seed=sc.seed,
            on_line=on_line,
            signing_key_file=key_file,
        )
        report["_notes"] = list(getattr(on_line, "notes", []))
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
    notes = (
        ([f"error: {report['error']}"] if report["error"] else [])
        + [f"warning: {w}" for w in report.get("warnings", [])]
        + report.get("_notes", [])
    )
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
