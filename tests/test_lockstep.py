"""The lockstep clock: a run's outcome is a function of its mission and seed, not of the machine.

End to end, as a user runs it (`python -m gcs run MISSION --headless`): the same mission flown
uncapped, capped at 1x and while two CPU-bound processes load the machine gives the same report
(every metric, and the digest of every vehicle's SIM_STATE trajectory). Then faults: a vehicle
killed mid-mission is dropped and the others finish; stray grants and garbage on a vehicle's
clock port are ignored and counted; a master that vanishes leaves its vehicles running on in
wall time, where their own failsafes take over. The protocol against a scripted master:
repeated and out-of-date grants are idempotent.
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from conftest import free_udp_ports, vehicle_processes_streaming_to
from pymavlink import mavutil

from gcs.mission.generated import grid_mission
from mavproto import lockstep as wire

pytestmark = pytest.mark.integration


def write_mission(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / f"{data['name']}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def gcs_run(mission: Path, tmp_path: Path, *args: str, label: str = "run", timeout_s: float = 600) -> dict:
    """`python -m gcs run MISSION --headless ...` on free ports; the report, with the exit code
    and the output under _exit and _output."""
    n = len(yaml.safe_load(mission.read_text())["vehicles"])
    base = free_udp_ports(n)
    report_path = tmp_path / f"{label}.json"
    cmd = [
        sys.executable, "-m", "gcs", "run", str(mission), "--headless", "--base-port", str(base),
        "--report", str(report_path), "--log-dir", str(tmp_path / f"{label}-logs"), *args,
    ]  # fmt: skip
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    assert report_path.exists(), run.stdout + run.stderr
    report = json.loads(report_path.read_text())
    report["_exit"] = run.returncode
    report["_output"] = run.stdout + run.stderr
    assert vehicle_processes_streaming_to(base, n) == [], "the GCS left vehicle processes behind"
    return report


def _spin(stop_at: float) -> None:
    x = 0
    while time.monotonic() < stop_at:
        x += 1


@contextlib.contextmanager
def two_busy_loops(seconds: float = 900.0):
    """Two CPU-bound processes (one per core of the 2-core test machine) for the duration."""
    ctx = multiprocessing.get_context("spawn")
    loops = [ctx.Process(target=_spin, args=(time.monotonic() + seconds,), daemon=True) for _ in range(2)]
    for p in loops:
        p.start()
    try:
        yield
    finally:
        for p in loops:
            p.terminate()
            p.join()


def outcome(report: dict) -> tuple:
    """What must be equal between runs of one mission and seed."""
    assert report["error"] is None, report["_output"]
    assert report["clock"]["mode"] == "lockstep" and report["clock"]["deterministic"], report["clock"]
    per_vehicle = [(v["id"], v["sim_state_samples"], v["trajectory_digest"]) for v in report["vehicles"]]
    return report["metrics"], report["trajectory_digest"], per_vehicle, report["sim_duration_s"]


def assert_same_outcome(a: dict, b: dict) -> None:
    ma, da, va, sa = outcome(a)
    mb, db, vb, sb = outcome(b)
    assert va == vb, "a vehicle's SIM_STATE trajectory differs"
    assert da == db
    assert sa == sb
    differing = sorted(k for k in set(ma) | set(mb) if ma.get(k) != mb.get(k))
    assert not differing, f"metrics differ: {differing}"


def test_a_three_quad_run_repeats_exactly_uncapped_capped_at_1x_and_on_a_loaded_machine(tmp_path):
    mission = write_mission(tmp_path, grid_mission(3, duration_s=20.0, seed=3, name="grid3"))
    uncapped = gcs_run(mission, tmp_path, label="uncapped")
    capped = gcs_run(mission, tmp_path, "--speedup", "1", label="capped")
    with two_busy_loops():
        loaded = gcs_run(mission, tmp_path, label="loaded")
    assert uncapped["ok"] and uncapped["_exit"] == 0, uncapped["_output"]
    assert_same_outcome(uncapped, capped)
    assert_same_outcome(uncapped, loaded)
    assert capped["clock"]["speedup_cap"] == 1.0 and uncapped["clock"]["speedup_cap"] is None
    # Capped at 1x the formation phase takes its simulated time on the wall clock; uncapped, less.
    assert capped["phases"]["formation"]["wall_s"] >= 0.95 * 20.0
    assert uncapped["phases"]["formation"]["wall_s"] < capped["phases"]["formation"]["wall_s"]
    for name in ("connect", "preflight", "takeoff", "formation", "landing"):
        assert uncapped["phases"][name]["sim_s"] > 0 and uncapped["phases"][name]["wall_s"] > 0, name


def test_a_ten_quad_run_repeats_exactly_uncapped_and_capped_at_1x_on_a_loaded_machine(tmp_path):
    mission = write_mission(tmp_path, grid_mission(10, duration_s=15.0, seed=10, name="grid10"))
    uncapped = gcs_run(mission, tmp_path, label="uncapped")
    with two_busy_loops():
        loaded = gcs_run(mission, tmp_path, "--speedup", "1", label="loaded")
    assert uncapped["ok"] and uncapped["_exit"] == 0, uncapped["_output"]
    assert_same_outcome(uncapped, loaded)
    assert uncapped["metrics"]["min_separation_m"] > 3.0


def test_a_different_seed_changes_the_trajectory_digest(tmp_path):
    # The digest is not a constant: GPS noise seeded differently gives another trajectory.
    runs = []
    for seed in (1, 2):
        data = grid_mission(2, duration_s=5.0, seed=seed, name=f"noisy{seed}")
        data["environment"] = {"gps_noise": {"horizontal_sigma_m": 0.5, "vertical_sigma_m": 0.5}}
        runs.append(gcs_run(write_mission(tmp_path, data), tmp_path, label=f"seed{seed}"))
    assert runs[0]["trajectory_digest"] != runs[1]["trajectory_digest"]


@pytest.mark.faults
def test_a_vehicle_killed_mid_mission_is_dropped_and_the_other_two_finish(tmp_path):
    data = grid_mission(3, duration_s=30.0, seed=5, name="kill_one")
    mission = write_mission(tmp_path, data)
    base = free_udp_ports(3)
    report_path = tmp_path / "kill.json"
    cmd = [
        sys.executable, "-m", "gcs", "run", str(mission), "--headless", "--speedup", "5",
        "--base-port", str(base), "--report", str(report_path), "--log-dir", str(tmp_path / "logs"),
    ]  # fmt: skip
    gcs = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    for line in gcs.stdout:
        lines.append(line)
        if "phase: formation" in line:
            break
    (victim,) = vehicle_processes_streaming_to(base + 1, 1)  # uav2
    os.kill(victim, signal.SIGKILL)
    out, _ = gcs.communicate(timeout=300)
    output = "".join(lines) + out
    report = json.loads(report_path.read_text())
    assert gcs.returncode == 1, output  # it flew, but a criterion (no vehicle lost) failed
    assert report["error"] is None, output
    assert [lost["id"] for lost in report["vehicles_lost"]] == ["uav2"]
    assert "no lockstep report" in report["vehicles_lost"][0]["reason"]
    assert "uav2 dropped from the clock" in output and "flying on without it" in output
    by_id = {v["id"]: v for v in report["vehicles"]}
    assert by_id["uav2"]["link_lost"]
    for vid in ("uav1", "uav3"):
        assert not by_id[vid]["armed"] and not by_id[vid]["link_lost"], vid  # landed and disarmed
    m = report["metrics"]
    assert report["sim_duration_s"] == pytest.approx(30.0)
    assert m["vehicles_lost"] == ["uav2"] and not m["criteria"]["no_vehicle_lost"]["held"]
    assert m["criteria"]["no_collisions"]["held"] and m["min_separation_m"] > 3.0
    # Per vehicle, how it ended: the killed one lost where and in which mode it was last heard,
    # its failsafe recorded (not accepted: nobody answers), the landing's error after it.
    ended = {o["id"]: o for o in report["vehicle_outcomes"]}
    killed = ended["uav2"]
    assert killed["ended"] == "lost (last heard armed in OFFBOARD)", killed
    assert killed["last_mode"] == "OFFBOARD" and killed["last_position_ned_m"][2] < -2.0, killed
    assert killed["failsafe"] == "land" and killed["failsafe_result"] != "accepted", killed
    assert report["not_landed"] == ["uav2"]
    for vid in ("uav1", "uav3"):
        assert ended[vid]["ended"] == "landed and disarmed" and not ended[vid]["history"], ended[vid]
    errors = [e["error"] for e in report["errors"]]
    assert errors[0].startswith("uav2: no lockstep report"), errors
    assert errors[-1].startswith("uav2: could not be landed: uav2: its process exited (code -9)"), errors
    assert vehicle_processes_streaming_to(base, 3) == []


@pytest.mark.faults
def test_on_vehicle_lost_abort_ends_the_run_and_lands_the_rest(tmp_path):
    data = grid_mission(2, duration_s=30.0, seed=5, name="abort_on_loss")
    data["on_vehicle_lost"] = "abort"
    mission = write_mission(tmp_path, data)
    base = free_udp_ports(2)
    report_path = tmp_path / "abort.json"
    cmd = [
        sys.executable, "-m", "gcs", "run", str(mission), "--headless", "--speedup", "5",
        "--base-port", str(base), "--report", str(report_path), "--log-dir", str(tmp_path / "logs"),
    ]  # fmt: skip
    gcs = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    for line in gcs.stdout:
        if "phase: formation" in line:
            break
    (victim,) = vehicle_processes_streaming_to(base + 1, 1)
    os.kill(victim, signal.SIGKILL)
    out, _ = gcs.communicate(timeout=300)
    report = json.loads(report_path.read_text())
    assert gcs.returncode == 2, out
    assert "on_vehicle_lost: abort" in report["error"]
    assert not {v["id"]: v for v in report["vehicles"]}["uav1"]["armed"]  # the other one landed


# ---------------------------------------------------------------------------------------------
# The vehicle's side against a scripted master


class ScriptedMaster:
    """One lockstep vehicle process and a master written out by hand: its clock socket, and a
    pymavlink connection on the vehicle's MAVLink output."""

    def __init__(self, extra: list[str] | None = None) -> None:
        self.mav_port = free_udp_ports(1)
        self.clock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.clock.bind(("127.0.0.1", wire.master_port_for(self.mav_port)))
        self.clock.settimeout(10.0)
        self.mav = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{self.mav_port}", source_system=255, source_component=190, dialect="common"
        )
        self.log = open(Path(os.environ.get("TMPDIR", "/tmp")) / f"lockstep-{self.mav_port}.log", "w+")
        argv = [sys.executable, "-m", "sitl", "--sysid", "1", "--out", f"127.0.0.1:{self.mav_port}",
                "--lockstep", "--ephemeral", *(extra or [])]  # fmt: skip
        self.proc = subprocess.Popen(argv, stdout=self.log, stderr=subprocess.STDOUT)
        hello, self.vehicle_addr = self.next_report()
        assert hello.run_id == 0 and hello.at_us == 0
        self.vehicle_mav_addr = (self.vehicle_addr[0], hello.mav_port)  # its MAVLink socket
        self.run_id = 0x5EED

    def next_report(self, timeout_s: float = 10.0):
        self.clock.settimeout(timeout_s)
        data, addr = self.clock.recvfrom(64)
        report = wire.decode(data)
        assert isinstance(report, wire.Report), data
        return report, addr

    def grant(self, until_us: int, sock: socket.socket | None = None, pace: float = 1.0) -> None:
        data = wire.encode_grant(wire.Grant(1, self.run_id, until_us, 0, 0, self.mav_port, pace))
        (sock or self.clock).sendto(data, self.vehicle_addr)

    def run_to(self, until_us: int) -> wire.Report:
        self.grant(until_us)
        while True:
            report, _ = self.next_report()
            if report.at_us >= until_us:
                return report

    def vehicle_time_s(self, window_s: float = 1.0) -> float | None:
        """The vehicle's simulated time: time_boot_ms of the newest ATTITUDE it sent within the
        next `window_s` wall seconds (None: it sent none)."""
        newest = None
        deadline = time.monotonic() + window_s
        while (left := deadline - time.monotonic()) > 0:
            msg = self.mav.recv_match(type="ATTITUDE", blocking=True, timeout=left)
            if msg is not None:
                newest = msg.time_boot_ms * 1e-3
        return newest

    def output(self) -> str:
        self.log.flush()
        self.log.seek(0)
        return self.log.read()

    def close(self) -> str:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        out = self.output()
        self.log.close()
        self.clock.close()
        self.mav.close()
        return out


@pytest.fixture
def master():
    m = ScriptedMaster()
    yield m
    m.close()


def test_the_vehicle_waits_for_its_master_and_says_so(master):
    assert master.vehicle_time_s(1.5) is None  # simulated time stands still: nothing is sent
    assert "waiting for the clock master at 127.0.0.1:" in master.output()
    report = master.run_to(1_000_000)
    assert report.at_us == 1_000_000 and report.run_id == master.run_id
    assert master.vehicle_time_s() == pytest.approx(0.975, abs=0.04)  # 20 Hz ATTITUDE up to t = 1 s
    assert "following the master" in master.output()


def test_repeated_and_out_of_date_grants_are_idempotent(master):
    master.run_to(500_000)
    for _ in range(3):
        master.grant(500_000)  # a re-sent grant: answered with the same report, no time granted
        report, _ = master.next_report()
        assert report.at_us == 500_000
    master.grant(250_000)  # an old one arriving late
    report, _ = master.next_report()
    assert report.at_us == 500_000
    assert master.run_to(750_000).at_us == 750_000  # and the clock goes on from where it was


def test_stray_grants_and_garbage_on_the_clock_port_are_ignored_and_counted(master):
    master.run_to(200_000)
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.1", 0))
    try:
        master.grant(5_000_000, sock=stranger)  # a well-formed grant, from the wrong address
        stranger.sendto(b"not a grant", master.vehicle_addr)
        stranger.sendto(b"\x00" * wire.SIZE, master.vehicle_addr)
        time.sleep(0.5)
        assert master.vehicle_time_s() < 0.25  # it did not run to 5 s
        assert "ignored a datagram from 127.0.0.1:" in master.output()
    finally:
        stranger.close()
    assert master.run_to(400_000).at_us == 400_000  # the real master still drives it


def test_a_master_that_vanishes_leaves_its_vehicle_on_wall_time_at_the_masters_pace(master):
    master.grant(1_000_000, pace=2.0)
    while master.next_report()[0].at_us < 1_000_000:
        pass
    # The master says nothing more: after 3 s of silence the vehicle goes on by itself at 2x.
    time.sleep(4.5)
    out = master.output()
    assert "has been silent for 3 s; going on in wall time at 2x" in out, out
    t0 = master.vehicle_time_s(0.3)
    t1 = master.vehicle_time_s(2.0)
    assert t0 > 1.0 and 2.5 < t1 - t0 < 6.0  # its simulated time runs again, at about 2x the wall clock


def test_gcs_refuses_a_fleet_that_is_not_in_lockstep_naming_it(tmp_path):
    mission = write_mission(tmp_path, grid_mission(1, duration_s=5.0, name="wall_vehicle"))
    base = free_udp_ports(1)
    free = subprocess.Popen(
        [sys.executable, "-m", "sitl", "--sysid", "1", "--out", f"127.0.0.1:{base}", "--ephemeral"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        run = subprocess.run(
            [
                sys.executable,
                "-m",
                "gcs",
                "run",
                str(mission),
                "--attach",
                "--headless",
                "--base-port",
                str(base),
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        free.terminate()
        free.wait()
    assert run.returncode == 2
    assert "uav1: MAVLink heard but no lockstep report" in run.stdout
    assert "--clock wall" in run.stdout


def test_a_failed_clock_master_ends_the_run_with_its_error_instead_of_a_hang(tmp_path, monkeypatch):
    # A bug in the master would stop simulated time: every wait on the clock must then fail
    # (ClockFailed), so the run ends, reports why and stops the vehicles.
    import asyncio

    from gcs.link.lockstep_master import LockstepMaster
    from gcs.mission.loader import load_mission
    from gcs.runner import MissionRunner, RunOptions

    frames = {"n": 0}
    real_pace = LockstepMaster._pace

    async def failing_pace(self, next_us):
        frames["n"] += 1
        if frames["n"] == 30:
            raise RuntimeError("injected master fault")
        await real_pace(self, next_us)

    monkeypatch.setattr(LockstepMaster, "_pace", failing_pace)
    mission = load_mission(write_mission(tmp_path, grid_mission(1, duration_s=10.0, name="master_fault")))
    base = free_udp_ports(1)
    options = RunOptions(speedup=None, base_port=base, log_dir=tmp_path / "logs")
    report = asyncio.run(asyncio.wait_for(MissionRunner(mission, options).run(), 120))
    assert "injected master fault" in report["error"]
    assert any("the clock master failed" in e for e in report["events"])
    assert not report["ok"]
    assert vehicle_processes_streaming_to(base, 1) == []


def test_the_wall_clock_says_while_running_and_in_the_report_when_the_machine_falls_behind(tmp_path):
    # Three quads asked to fly at 80x on the wall clock: a 2-core machine cannot; the run says so.
    mission = write_mission(tmp_path, grid_mission(3, duration_s=10.0, name="too_fast"))
    report = gcs_run(mission, tmp_path, "--clock", "wall", "--speedup", "80", label="wall80")
    assert "WARNING: the machine does not keep up at 80x" in report["_output"]
    assert "NOT FAITHFUL to the mission" in report["_output"] and "use --clock lockstep" in report["_output"]
    clock = report["clock"]
    assert clock["mode"] == "wall" and not clock["faithful"] and not clock["deterministic"]
    assert clock["behind"] and "behind the GCS" in clock["behind"][0]


def test_an_external_client_is_served_on_the_vehicles_simulated_time(master):
    # A pymavlink script talking to a lockstepped vehicle from its own port: its request is read,
    # and answered in the next granted frame, at that frame's simulated time; while no time is
    # granted, nothing is answered (the vehicle's time stands still).
    master.run_to(300_000)
    host, port = master.vehicle_mav_addr
    client = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=200, dialect="common")
    try:
        client.mav.param_request_read_send(1, 1, b"MPC_XY_VEL_MAX", -1)
        assert client.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0) is None
        master.run_to(400_000)
        reply = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=5.0)
        assert reply is not None and reply.param_id == "MPC_XY_VEL_MAX"
        status = client.recv_match(type="ATTITUDE", blocking=True, timeout=5.0)  # it streams to its peer
        assert status is not None and 0.3 <= status.time_boot_ms * 1e-3 <= 0.4
    finally:
        client.close()
