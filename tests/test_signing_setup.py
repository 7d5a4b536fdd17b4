"""`gcs run --signing-key-file F --attach` sets up vehicles that have no key (started with
`--signing-setup`, a trusted link): it sends them SETUP_SIGNING (gcs/link/signing_setup.py), as
MAVProxy's `signing setup` does, flies them signed, and after it an unsigned stranger is refused
while a pymavlink client with the key is answered. Lockstep, 2 quads, 5 s of formation."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import time

import pytest
import yaml
from conftest import free_udp_ports, vehicle_processes_streaming_to
from pymavlink import mavutil
from test_fault_flights import vehicle_address

from gcs.launcher import sitl_argv
from gcs.mission.generated import grid_mission
from gcs.mission.loader import parse_mission

pytestmark = [pytest.mark.integration, pytest.mark.faults]


def ask_version(conn, sysid: int, timeout_s: float = 3.0, texts: list[str] | None = None):
    """REQUEST_MESSAGE(AUTOPILOT_VERSION) to `sysid`; its COMMAND_ACK, or None. The STATUSTEXTs
    heard meanwhile go into `texts` (a refusal's text may come before the wait ends)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        conn.mav.command_long_send(
            sysid, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
            mavutil.mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0,
        )  # fmt: skip
        msg = conn.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.5)
        if msg is not None and msg.get_type() == "STATUSTEXT":
            if texts is not None:
                texts.append(msg.text)
        elif msg is not None and msg.command == mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE:
            return msg
    return None


def heard_text(conn, texts: list[str], needle: str, timeout_s: float = 3.0) -> bool:
    """`needle` in a STATUSTEXT heard already (`texts`) or within `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while not any(needle in t for t in texts) and time.monotonic() < deadline:
        msg = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5)
        if msg is not None:
            texts.append(msg.text)
    return any(needle in t for t in texts)


def test_a_signing_gcs_sets_up_keyless_vehicles_which_then_refuse_unsigned_strangers(tmp_path):
    key_file = tmp_path / "fleet.key"
    key_file.write_text("a fleet passphrase\n")
    key = hashlib.sha256(b"a fleet passphrase").digest()  # MAVProxy's passphrase convention
    data = grid_mission(2, duration_s=5.0, seed=3, name="setup_signing")
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    mission = parse_mission(path.read_text())
    base = free_udp_ports(2)
    vehicles, logs = [], []
    try:
        for k in range(2):
            log = tmp_path / f"uav{k + 1}.log"
            logs.append(log)
            argv = sitl_argv(mission, k, base, None, state_dir=tmp_path / f"state{k}", lockstep=True)
            vehicles.append(
                subprocess.Popen([*argv, "--signing-setup"], stdout=log.open("w"), stderr=subprocess.STDOUT)
            )
        run = subprocess.run(
            [
                sys.executable,
                "-m",
                "gcs",
                "run",
                str(path),
                "--attach",
                "--headless",
                "--base-port",
                str(base),
                "--signing-key-file",
                str(key_file),
                "--report",
                str(tmp_path / "report.json"),
                "--log-dir",
                str(tmp_path / "logs"),
            ],  # fmt: skip
            capture_output=True,
            text=True,
            timeout=300,
        )
        output = run.stdout + run.stderr
        report = json.loads((tmp_path / "report.json").read_text())
        assert report["error"] is None and run.returncode == 0, output
        assert report["sim_duration_s"] == pytest.approx(5.0)
        for k in range(2):
            texts = {v["id"]: v for v in report["vehicles"]}[f"uav{k + 1}"]["status_texts"]
            assert "Signing enabled: unsigned MAVLink is refused from " in texts, texts  # 50-char chunks
            state = json.loads((tmp_path / f"state{k}" / "signing.json").read_text())
            assert state["key"] == key.hex(), "the vehicle keeps the GCS's key"
        # After the flight (the vehicles run on, on wall time): a stranger without the key is
        # refused, a client with it is answered.
        host, port = vehicle_address(logs[0])
        stranger = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=254)
        friend = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=253)
        try:
            # pymavlink starts in MAVLink 1 unless told and switches on the first MAVLink 2 frame
            # it hears, dropping its signing state: hear the vehicle first, then take the key.
            mav = mavutil.mavlink
            friend.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 4)
            assert friend.recv_match(type="HEARTBEAT", blocking=True, timeout=5) is not None
            friend.setup_signing(key, sign_outgoing=True)
            assert ask_version(stranger, 1, timeout_s=2.0) is None, "an unsigned stranger was answered"
            ack = ask_version(friend, 1)
            assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED, ack
        finally:
            stranger.close()
            friend.close()
    finally:
        for p in vehicles:
            p.terminate()
        for p in vehicles:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


def test_only_an_unsigned_mavlink2_heartbeat_of_the_vehicles_sysid_gets_the_key():
    from gcs.link.signing_setup import SigningSetup, unsigned_heartbeat_from
    from mavproto.codec import new_mavlink
    from mavproto.signing import enable_signing

    key = bytes(range(32))

    def frames(sysid: int, signed: bool = False, status_first: bool = False) -> bytes:
        mav = new_mavlink(sysid, 1)
        if signed:
            enable_signing(mav, key)
        out = mav.sys_status_encode(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav) if status_first else b""
        return out + mav.heartbeat_encode(2, 12, 0, 0, 4, 3).pack(mav)

    assert unsigned_heartbeat_from(frames(3), 3)
    assert unsigned_heartbeat_from(frames(3, status_first=True), 3)  # found behind another frame
    assert not unsigned_heartbeat_from(frames(4), 3)  # another vehicle's
    assert not unsigned_heartbeat_from(frames(3, signed=True), 3)  # it has a key already
    setup = SigningSetup(key, 3)
    reply = setup.reply_to(frames(3))
    assert reply is not None and reply[0] == 0xFD and not reply[2] & 1  # SETUP_SIGNING, unsigned
    assert setup.reply_to(frames(3)) is None  # at most every RESEND_WALL_S


def test_launch_fleet_with_a_signing_key_file_gives_a_fleet_only_the_keyed_gcs_flies(tmp_path):
    """scripts/launch_fleet.sh MISSION --signing-key-file F: the vehicles sign and refuse
    unsigned frames; `gcs run --attach --signing-key-file F` flies them; afterwards an unsigned
    stranger is refused (the vehicles run on, on wall time, until --stop)."""
    key_file = tmp_path / "fleet.key"
    key_file.write_text("a fleet passphrase\n")
    path = tmp_path / "m.yaml"
    data = grid_mission(2, duration_s=5.0, seed=3, name="fleet_signed")
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    base = free_udp_ports(2)
    env = dict(os.environ, FLEET_DIR=str(tmp_path / "fleet"))
    started = subprocess.run(
        ["scripts/launch_fleet.sh", str(path), "--base-port", str(base), "--signing-key-file", str(key_file)],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert started.returncode == 0, started.stderr
    try:
        run = subprocess.run(
            [
                sys.executable,
                "-m",
                "gcs",
                "run",
                str(path),
                "--attach",
                "--headless",
                "--base-port",
                str(base),
                "--signing-key-file",
                str(key_file),
                "--report",
                str(tmp_path / "report.json"),
                "--log-dir",
                str(tmp_path / "logs"),
            ],  # fmt: skip
            capture_output=True,
            text=True,
            timeout=300,
        )
        output = run.stdout + run.stderr
        report = json.loads((tmp_path / "report.json").read_text())
        assert report["error"] is None and run.returncode == 0, output
        assert report["sim_duration_s"] == pytest.approx(5.0)
        assert all(not v["armed"] for v in report["vehicles"]), "every vehicle landed and disarmed"
        texts = report["vehicles"][0]["status_texts"]
        assert not any(t.startswith("Signing enabled") for t in texts), "keyed from the start, no setup"
        host, port = vehicle_address(tmp_path / "fleet" / "uav1.log")
        stranger = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=254)
        try:
            texts_heard: list[str] = []
            assert ask_version(stranger, 1, 2.0, texts_heard) is None, "an unsigned stranger was answered"
            assert heard_text(stranger, texts_heard, "unsigned frame refused"), texts_heard
        finally:
            stranger.close()
    finally:
        subprocess.run(["scripts/launch_fleet.sh", "--stop"], capture_output=True, text=True, env=env)
    assert vehicle_processes_streaming_to(base, 2) == []
