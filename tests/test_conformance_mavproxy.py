"""MAVProxy, the ArduPilot console GCS, run non-interactively on our ArduPilot-dialect copter:
connect, mode, arm, `wp load` of a QGC WPL 110 file, and the mission it loaded flown in AUTO."""

import sys
from pathlib import Path

from clients.mavproxy_driver import MavproxyDriver
from conftest import free_udp_ports, running_vehicle

WAYPOINTS = Path(__file__).parent / "clients" / "copter_square.waypoints"


def test_mavproxy_connects_sets_modes_arms_and_loads_a_qgc_wpl_mission(tmp_path):
    port = free_udp_ports(1)
    # The vehicle streams to pymavlink's port (the fixture) and to MAVProxy's.
    with running_vehicle(speedup=4.0, extra=["--dialect", "ardupilot", "--out", f"127.0.0.1:{port}"]) as v:
        with MavproxyDriver(f"udpin:127.0.0.1:{port}", state_dir=tmp_path / "mavproxy") as mp:
            try:
                mp.wait_connected(timeout=30)
                mp.wait_mode("LOITER")
                # The vehicle says "Home position set" once, as ArduPilot does; when its fix came
                # before MAVProxy was listening, MAVProxy's own "GPS lock" (from GPS_RAW_INT) is
                # what shows the position is there.
                mp.expect(r"AP: Home position set|GPS lock at", timeout=20, since=0)
                assert mp.load_mission(WAYPOINTS) == "ACCEPTED"
                mp.command("wp list", expect=r"Saved 6 waypoints", timeout=15)
                assert mp.set_mode("GUIDED") == "ACCEPTED"
                mp.wait_mode("GUIDED")
                assert mp.arm() == "ACCEPTED"
                mp.command("takeoff 10", expect=r"Got COMMAND_ACK: NAV_TAKEOFF: ACCEPTED")
                mp.expect(r"Takeoff complete", timeout=30)
                assert mp.set_mode("AUTO") == "ACCEPTED"
                for seq in (2, 3, 4):  # the square's corners
                    mp.expect(rf"AP: Mission item {seq} reached", timeout=40)
                mp.expect(r"AP: Mission item 5 reached", timeout=60)  # RTL: back home and landed
                mp.expect(r"AP: Mission complete", timeout=5)
                mp.expect(r"DISARMED", timeout=30)
            except Exception:
                sys.stderr.write(mp.tail(60))
                raise
        assert v.alive()
