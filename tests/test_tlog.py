"""Telemetry logs (mavproto/tlog.py), read back by pymavlink and its mavlogdump.py."""

import os
import struct
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil  # MAVLink 2 parsing: conftest sets MAVLINK20=1 before this import

from mavproto import tlog
from mavproto.codec import MAV, new_mavlink
from mavproto.tlog import TlogWriter, sim_time_clock_us, split_frames

T0_US = 1_700_000_000_000_000  # 2023-11-14, any plausible wall-clock start


def heartbeat(mav) -> bytes:
    return MAV.MAVLink_heartbeat_message(
        MAV.MAV_TYPE_QUADROTOR, MAV.MAV_AUTOPILOT_PX4, 0, 0, MAV.MAV_STATE_STANDBY, 3
    ).pack(mav)


def global_position(mav, lat_e7=473977420, lon_e7=85455940) -> bytes:
    return MAV.MAVLink_global_position_int_message(1234, lat_e7, lon_e7, 498000, 10000, 1, -2, 3, 9000).pack(
        mav
    )


def statustext(mav, text: str) -> bytes:
    return MAV.MAVLink_statustext_message(MAV.MAV_SEVERITY_INFO, text.encode()).pack(mav)


def read_all(path) -> list:
    log = mavutil.mavlink_connection(str(path))
    out = []
    try:
        while True:
            msg = log.recv_match(blocking=False)
            if msg is None:
                return out
            out.append(msg)
    finally:
        log.close()


def test_frames_read_back_by_pymavlink_with_their_types_fields_and_timestamps(tmp_path):
    mav = new_mavlink(1, 1)
    frames = [heartbeat(mav), global_position(mav), statustext(mav, "Takeoff detected"), heartbeat(mav)]
    times_us = [T0_US + k * 250_000 for k in range(len(frames))]
    path = tmp_path / "logs" / "nested" / "vehicle1.tlog"  # parent directories are created
    with TlogWriter(path) as log:
        for frame, t_us in zip(frames, times_us):
            log.write(frame, time_us=t_us)
        assert log.records_written == 4
    assert path.stat().st_size == sum(8 + len(f) for f in frames)

    msgs = read_all(path)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "GLOBAL_POSITION_INT", "STATUSTEXT", "HEARTBEAT"]
    for msg, t_us in zip(msgs, times_us):
        assert msg._timestamp == pytest.approx(t_us / 1e6, abs=1e-6)
        assert msg.get_srcSystem() == 1 and msg.get_msgbuf() in frames
    assert msgs[0].autopilot == MAV.MAV_AUTOPILOT_PX4 and msgs[0].system_status == MAV.MAV_STATE_STANDBY
    gpi = msgs[1]
    assert (gpi.lat, gpi.lon, gpi.alt, gpi.relative_alt, gpi.vz, gpi.hdg) == (
        473977420,
        85455940,
        498000,
        10000,
        3,
        9000,
    )
    assert msgs[2].text == "Takeoff detected"


def mavlogdump_command() -> list[str]:
    """pymavlink's mavlogdump, run as the module it ships as (always there with pymavlink)."""
    return [sys.executable, "-m", "pymavlink.tools.mavlogdump"]


def test_mavlogdump_lists_the_logged_messages(tmp_path):
    mav = new_mavlink(3, 1)
    path = tmp_path / "v3.tlog"
    with TlogWriter(path, clock_us=iter(range(T0_US, T0_US + 10**9, 100_000)).__next__) as log:
        for _ in range(3):
            log.write(heartbeat(mav))
            log.write(global_position(mav))
        log.write(statustext(mav, "Landed"))
    env = dict(os.environ, MAVLINK20="1")
    done = subprocess.run(
        [*mavlogdump_command(), "--types", "HEARTBEAT", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        check=True,
    )
    lines = [ln for ln in done.stdout.splitlines() if ln.strip()]
    assert len(lines) == 3, done.stdout
    assert all("HEARTBEAT" in ln and "autopilot : 12" in ln for ln in lines)
    assert "GLOBAL_POSITION_INT" not in done.stdout and "STATUSTEXT" not in done.stdout
    everything = subprocess.run(
        [*mavlogdump_command(), str(path)], capture_output=True, text=True, timeout=60, env=env, check=True
    ).stdout
    assert everything.count("GLOBAL_POSITION_INT") == 3 and "Landed" in everything


def test_a_datagram_of_two_frames_becomes_two_records(tmp_path):
    mav = new_mavlink(1, 1)
    hb, gpi = heartbeat(mav), global_position(mav)
    path = tmp_path / "d.tlog"
    with TlogWriter(path) as log:
        assert log.write_datagram(hb + gpi, time_us=T0_US) == 2
        assert log.write_datagram(hb, time_us=T0_US + 1000) == 1
        assert log.records_written == 3 and log.dropped_bytes == 0
    raw = path.read_bytes()
    assert (
        raw
        == struct.pack(">Q", T0_US)
        + hb
        + struct.pack(">Q", T0_US)
        + gpi
        + struct.pack(">Q", T0_US + 1000)
        + hb
    )
    assert [m.get_type() for m in read_all(path)] == ["HEARTBEAT", "GLOBAL_POSITION_INT", "HEARTBEAT"]


def test_junk_bytes_are_dropped_and_counted_so_the_log_stays_readable(tmp_path):
    mav = new_mavlink(1, 1)
    hb, gpi = heartbeat(mav), global_position(mav)
    corrupt = bytearray(gpi)
    corrupt[12] ^= 0xFF  # payload byte flipped: the checksum no longer matches
    junk_head = b"\x00\x01garbage"
    fake_header = b"\xfe\x02\x00"  # a v1 magic whose frame would run past the datagram end
    datagram = junk_head + hb + bytes(corrupt) + gpi + fake_header
    path = tmp_path / "j.tlog"
    with TlogWriter(path) as log:
        assert log.write_datagram(datagram, time_us=T0_US) == 2
        assert log.dropped_bytes == len(junk_head) + len(corrupt) + len(fake_header)
        assert log.write_datagram(b"\xfd\xfd\xfe junk", time_us=T0_US) == 0
        assert log.records_written == 2
    assert path.stat().st_size == 16 + len(hb) + len(gpi)
    msgs = read_all(path)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "GLOBAL_POSITION_INT"]


def test_mavlink1_frames_and_unknown_incompat_flags():
    mav = new_mavlink(1, 1)
    v1 = MAV.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(mav, force_mavlink1=True)
    assert v1[0] == 0xFE
    assert split_frames(v1) == ([(0, len(v1))], 0)
    bad_flags = bytearray(heartbeat(mav))
    bad_flags[2] = 0x02  # an incompatibility flag nobody knows: not a frame a reader can take
    assert split_frames(bytes(bad_flags)) == ([], len(bad_flags))


def test_a_signed_mavlink2_frame_is_kept_whole(tmp_path):
    mav = new_mavlink(1, 1)
    mav.signing.secret_key = bytes(range(32))
    mav.signing.link_id = 1
    mav.signing.timestamp = 1
    mav.signing.sign_outgoing = True
    signed = heartbeat(mav)
    assert signed[2] & 0x01 and len(signed) == 12 + 9 + 13
    unsigned = heartbeat(new_mavlink(2, 1))
    path = tmp_path / "s.tlog"
    with TlogWriter(path) as log:
        assert log.write_datagram(signed + unsigned, time_us=T0_US) == 2
        assert log.dropped_bytes == 0
    assert path.read_bytes() == struct.pack(">Q", T0_US) + signed + struct.pack(">Q", T0_US) + unsigned
    msgs = read_all(path)
    assert [(m.get_type(), m.get_srcSystem()) for m in msgs] == [("HEARTBEAT", 1), ("HEARTBEAT", 2)]


def test_sim_time_clock_stamps_simulated_intervals(tmp_path):
    sim_t = [0.0]
    clock = sim_time_clock_us(T0_US, lambda: sim_t[0])
    mav = new_mavlink(1, 1)
    path = tmp_path / "sim.tlog"
    with TlogWriter(path, clock_us=clock) as log:
        for k in range(5):
            sim_t[0] = 0.5 * k  # however fast the wall clock ran meanwhile
            log.write(heartbeat(mav))
    stamps = [m._timestamp for m in read_all(path)]
    assert stamps == pytest.approx([T0_US / 1e6 + 0.5 * k for k in range(5)], abs=1e-6)
    with pytest.raises(ValueError, match="start_unix_us"):
        sim_time_clock_us(-1, lambda: 0.0)


def test_append_by_default_truncate_on_request_and_default_wall_clock(tmp_path):
    mav = new_mavlink(1, 1)
    hb = heartbeat(mav)
    path = tmp_path / "a.tlog"
    with TlogWriter(path) as log:
        log.write(hb)
    with TlogWriter(path) as log:
        log.write(hb)
    msgs = read_all(path)
    assert len(msgs) == 2
    assert abs(msgs[0]._timestamp - time.time()) < 60.0
    with TlogWriter(path, append=False) as log:
        log.write(hb)
    assert len(read_all(path)) == 1


def test_flush_close_and_bad_timestamps(tmp_path):
    path = tmp_path / "f.tlog"
    hb = heartbeat(new_mavlink(1, 1))
    log = TlogWriter(path)
    log.write(hb, time_us=T0_US)
    log.flush()
    assert path.stat().st_size == 8 + len(hb)  # on disk after flush, before close
    with pytest.raises(ValueError, match="time_us"):
        log.write(hb, time_us=-1)
    with pytest.raises(ValueError, match="time_us"):
        log.write(hb, time_us=1.5)
    assert log.records_written == 1
    log.close()
    log.close()
    assert log.closed
    with pytest.raises(ValueError):
        log.write(hb, time_us=T0_US)


def test_no_flush_per_write_but_about_once_a_second_of_wall_time(tmp_path, monkeypatch):
    now_s = [100.0]
    monkeypatch.setattr(tlog, "_monotonic_s", lambda: now_s[0])
    path = tmp_path / "b.tlog"
    hb = heartbeat(new_mavlink(1, 1))
    log = TlogWriter(path)
    for _ in range(50):
        log.write(hb, time_us=T0_US)
        now_s[0] += 0.01
    assert path.stat().st_size == 0  # all 50 records still in the buffer after 0.5 s
    now_s[0] += 0.6
    log.write(hb, time_us=T0_US)
    log._chunks.join()  # the writer thread has put the handed-over records on disk
    assert path.stat().st_size == 51 * (8 + len(hb))
    log.write(hb, time_us=T0_US)
    assert path.stat().st_size == 51 * (8 + len(hb))
    log.close()
    assert path.stat().st_size == 52 * (8 + len(hb))
