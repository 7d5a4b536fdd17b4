"""MAVLink 2 signing (mavproto/signing.py, sitl/mavlink/signing_state.py) and stranger control:
a signed pymavlink client flies, a stranger's unsigned arm, setpoint and forced disarm are
refused and counted, a replayed signed frame is refused (also after the vehicle restarts from
its state dir), and broadcast arming is refused on a vehicle without signing."""

import hashlib
import time

import pytest
from conftest import running_vehicle
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from mavproto.signing import Verifier, key_from_text, now_timestamp

pytestmark = pytest.mark.faults  # the fault tier: ./scripts/test.sh -m faults

PASSPHRASE = "correct horse battery staple"
MAVPROXY_PASSPHRASE = "hunter2-fleet"  # MAVProxy's `signing key` takes one word (its args[0])
ARM = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
FORCE_DISARM_MAGIC = 21196


def _signed_mav(key, sysid=255, compid=190, ts=None):
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = now_timestamp() if ts is None else ts
    return mav


def test_verifier_takes_pymavlink_signed_frames_once_and_refuses_unsigned_forged_and_replayed():
    key = key_from_text(PASSPHRASE)
    assert key == hashlib.sha256(PASSPHRASE.encode()).digest()  # MAVProxy's passphrase_to_key
    assert key_from_text("ab" * 32) == bytes([0xAB] * 32)
    v = Verifier(key)
    mav = _signed_mav(key)
    frame = mav.command_long_encode(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav)
    assert v.check(frame) and not v.check(frame) and v.replays == 1
    newer = mav.heartbeat_encode(6, 8, 0, 0, 4, 3).pack(mav)
    assert v.check(newer)
    forged = bytearray(mav.heartbeat_encode(6, 8, 0, 0, 4, 3).pack(mav))
    forged[-1] ^= 1
    assert not v.check(bytes(forged)) and v.bad_signatures == 1
    wrong_key = _signed_mav(key_from_text("another passphrase"))
    assert not v.check(wrong_key.heartbeat_encode(6, 8, 0, 0, 4, 3).pack(wrong_key))
    plain = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    assert not v.check(plain.command_long_encode(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(plain))
    assert v.check(plain.radio_status_encode(200, 200, 100, 0, 0, 0, 0).pack(plain))  # allowed unsigned
    stale = _signed_mav(key, sysid=7, ts=now_timestamp() - 2 * 60 * 100_000)  # a new stream 2 min old
    assert not v.check(stale.heartbeat_encode(6, 8, 0, 0, 4, 3).pack(stale))
    assert (v.unsigned_refused, v.bad_signatures, v.replays) == (1, 2, 2)


def _stranger(v):
    """An unsigned ground station (sysid 254) talking straight to the vehicle's UDP port."""
    host, port = next(iter(v.conn.clients))
    return mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=254, source_component=190)


def _errors_count4(v):
    msg = v.recv("SYS_STATUS", 3.0)
    return msg.errors_count4


def test_signed_vehicle_obeys_a_keyed_client_and_refuses_strangers_and_replays(tmp_path):
    key_file = tmp_path / "key"
    key_file.write_text(PASSPHRASE + "\n")
    key = key_from_text(PASSPHRASE)
    state = tmp_path / "state"
    extra = ["--signing-key-file", str(key_file), "--state-dir", str(state)]
    with running_vehicle(speedup=4.0, extra=extra) as v:
        hb = v.recv("HEARTBEAT", 3.0)
        assert hb.get_header().incompat_flags & 1  # the vehicle signs what it sends
        v.conn.setup_signing(key, sign_outgoing=True)
        v.wait_fix()
        stranger = _stranger(v)
        try:
            stranger.mav.command_long_send(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
            text = v.recv("STATUSTEXT", 3.0, lambda m: "unsigned frame refused" in m.text)
            assert text is not None and "sysid 254" in text.text
            assert v.recv("HEARTBEAT", 2.0).base_mode & 128 == 0  # the stranger's arm did nothing
            # A keyed client: parameter, arm, setpoint.
            v.conn.mav.param_set_send(1, 1, b"MPC_XY_VEL_MAX", 7.0, mavlink2.MAV_PARAM_TYPE_REAL32)
            assert v.recv("PARAM_VALUE", 3.0, lambda m: m.param_id == "MPC_XY_VEL_MAX").param_value == 7.0
            assert v.command(ARM, 1).result == mavlink2.MAV_RESULT_ACCEPTED
            # The stranger's forced disarm and setpoints are refused; the vehicle stays armed.
            stranger.mav.command_long_send(1, 1, ARM, 0, 0, FORCE_DISARM_MAGIC, 0, 0, 0, 0, 0)
            stranger.mav.set_position_target_local_ned_send(0, 1, 1, 1, 0b110111111000, 50, 0, -5, *[0] * 8)
            time.sleep(0.5)
            assert v.recv("HEARTBEAT", 2.0).base_mode & 128
            refused = _errors_count4(v)
            assert refused >= 3
            # A signed frame sent again (a recording replayed) is refused.
            replay = v.conn.mav.command_long_encode(1, 1, ARM, 0, 0, FORCE_DISARM_MAGIC, 0, 0, 0, 0, 0)
            frame = replay.pack(v.conn.mav)
            v.conn.mav.signing.timestamp += 1
            v.conn.write(frame)
            assert (
                v.recv("COMMAND_ACK", 2.0, lambda m: m.command == ARM) is not None
            )  # the original: disarmed
            v.conn.write(frame)
            time.sleep(0.3)
            assert v.command(ARM, 1).result == mavlink2.MAV_RESULT_ACCEPTED
            v.conn.write(frame)  # the recorded force-disarm again
            time.sleep(0.5)
            assert v.recv("HEARTBEAT", 2.0).base_mode & 128  # still armed: the replay was refused
            assert _errors_count4(v) > refused
        finally:
            stranger.close()
    saved = (state / "signing.json").read_text()
    assert key.hex() in saved and (state / "signing.json").stat().st_mode & 0o077 == 0
    # Restarted from its state dir without the key file: still signing, the recording still old.
    with running_vehicle(speedup=4.0, extra=["--state-dir", str(state)]) as v:
        assert v.recv("HEARTBEAT", 3.0).get_header().incompat_flags & 1
        before = _errors_count4(v)
        v.conn.write(frame)
        time.sleep(0.5)
        assert _errors_count4(v) == before + 1


def test_broadcast_arm_is_refused_and_an_addressed_one_accepted(vehicle):
    vehicle.wait_fix()
    # SETUP_SIGNING from an untrusted link (no --signing-setup) changes nothing.
    vehicle.conn.mav.setup_signing_send(1, 1, list(key_from_text(PASSPHRASE)), now_timestamp())
    assert vehicle.recv("STATUSTEXT", 3.0, lambda m: "SETUP_SIGNING refused" in m.text) is not None
    ack = vehicle.command(ARM, 1, target=0)
    assert ack.result == mavlink2.MAV_RESULT_DENIED
    assert vehicle.recv("STATUSTEXT", 3.0, lambda m: "Broadcast COMMAND_LONG" in m.text) is not None
    assert vehicle.recv("HEARTBEAT", 2.0).base_mode & 128 == 0
    assert vehicle.command(ARM, 1).result == mavlink2.MAV_RESULT_ACCEPTED


def test_mavproxy_with_the_passphrase_flies_a_signed_vehicle_and_without_it_is_refused(tmp_path):
    from clients.mavproxy_driver import MavproxyDriver, MavproxyTimeout
    from conftest import free_udp_ports

    key_file = tmp_path / "key"
    key_file.write_text(MAVPROXY_PASSPHRASE + "\n")
    port = free_udp_ports(1)
    extra = ["--dialect", "ardupilot", "--out", f"127.0.0.1:{port}", "--signing-key-file", str(key_file)]
    with running_vehicle(speedup=4.0, extra=extra) as v:
        with MavproxyDriver(f"udpin:127.0.0.1:{port}", state_dir=tmp_path / "mavproxy") as mp:
            try:
                mp.wait_connected(timeout=30)  # the vehicle's signed telemetry reads without a key
                mp.expect(r"AP: Home position set|GPS lock at", timeout=20, since=0)
                # Without the key its frames are refused (the vehicle says so once) and unanswered.
                mp.expect(r"AP: Signing: unsigned frame refused, sysid 255", timeout=10, since=0)
                with pytest.raises(MavproxyTimeout):
                    mp.set_mode("GUIDED", timeout=3.0)
                mp.command(f"signing key {MAVPROXY_PASSPHRASE}")
                assert mp.set_mode("GUIDED") == "ACCEPTED"
                assert mp.arm() == "ACCEPTED"
                mp.expect(r"ARMED", timeout=10)
            except Exception:
                import sys

                sys.stderr.write(mp.tail(60))
                raise
        assert v.alive()


def test_setup_signing_from_a_trusted_link_turns_signing_on_and_a_stranger_cannot_change_the_key():
    key = key_from_text(PASSPHRASE)
    with running_vehicle(speedup=4.0, extra=["--signing-setup"]) as v:
        v.wait_fix()
        v.conn.mav.setup_signing_send(1, 1, list(key), now_timestamp())
        assert v.recv("STATUSTEXT", 3.0, lambda m: "Signing enabled" in m.text) is not None
        assert v.recv("HEARTBEAT", 3.0).get_header().incompat_flags & 1
        stranger = _stranger(v)
        try:  # a new key, unsigned: refused like any unsigned frame
            stranger.mav.setup_signing_send(1, 1, [7] * 32, now_timestamp())
            stranger.mav.command_long_send(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
            assert v.recv("STATUSTEXT", 3.0, lambda m: "unsigned frame refused, sysid 254" in m.text)
        finally:
            stranger.close()
        assert v.recv("HEARTBEAT", 2.0).base_mode & 128 == 0
        v.conn.setup_signing(key, sign_outgoing=True)
        assert v.command(ARM, 1).result == mavlink2.MAV_RESULT_ACCEPTED  # the old key still works


def test_a_signing_gcs_link_acts_only_on_signed_frames_and_signs_what_it_sends():
    import asyncio

    from gcs.clock import WallClock
    from gcs.link.vehicle_link import VehicleLink

    key = key_from_text(PASSPHRASE)
    heard = []
    link = VehicleLink("uav1", 1, WallClock(), lambda vid, msg: heard.append(msg.get_type()), signing_key=key)
    plain = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    signed = _signed_mav(key, sysid=1, compid=1)
    addr = ("127.0.0.1", 40000)

    async def body():
        link.datagram_received(plain.heartbeat_encode(2, 12, 0, 0, 4, 3).pack(plain), addr)  # a spoofer
        assert heard == [] and link.parser.refused == 1 and link.peer is None
        link.datagram_received(signed.heartbeat_encode(2, 12, 0, 0, 4, 3).pack(signed), addr)
        assert heard == ["HEARTBEAT"] and link.peer == addr
        sent = []
        link.transport = type("T", (), {"sendto": lambda self, data, to: sent.append(data)})()
        link.send_heartbeat()
        link.flush()
        assert Verifier(key).check(sent[0])  # the GCS's frames carry a good signature

    asyncio.run(body())
