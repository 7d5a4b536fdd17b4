"""Failsafes on simulated time, as PX4 and ArduPilot do them: each says why and changes mode.

In-process (no sockets): the autopilot is ticked at 400 Hz, heartbeats are fed as the MAVLink
layer would feed them (tests/test_conformance_* do the same over UDP with real clients).
"""

import math

import pytest

from mavproto.modes import FlightMode
from sitl.autopilot import commander as cmdr
from sitl.autopilot.mission_items import MissionItem
from sitl.vehicle_process import VehicleConfig, build_autopilot
from vehicles.control.setpoint import Setpoint
from vehicles.frames import GeoPoint, ned_to_geodetic

HOME = GeoPoint(47.397742, 8.545594, 488.0)
GCS_TYPE = 6  # MAV_TYPE_GCS


def make(dialect="px4", **params):
    cfg = VehicleConfig(sysid=1, home=HOME, dialect=dialect, param_overrides=params)
    return build_autopilot(cfg)


def run(ap, seconds, setpoint=None, heartbeat_from=None):
    """Tick `seconds`; a 10 Hz setpoint stream and a 1 Hz GCS heartbeat if given."""
    for k in range(int(round(seconds * 400))):
        if setpoint is not None and k % 40 == 0:
            ap.set_offboard_setpoint(setpoint)
        if heartbeat_from is not None and k % 400 == 0:
            ap.note_heartbeat(*heartbeat_from)
        ap.tick()


def texts(ap):
    return [s.text for s in ap.status_texts]


def airborne(dialect="px4", height_m=5.0, heartbeat_from=None, **params):
    ap = make(dialect, **params)
    run(ap, 3.1, heartbeat_from=heartbeat_from)
    if dialect == "ardupilot":
        assert ap.request_mode(FlightMode.OFFBOARD) == cmdr.ACCEPTED  # GUIDED
    assert ap.arm() == cmdr.ACCEPTED
    assert ap.takeoff(HOME.alt_m + height_m) == cmdr.ACCEPTED
    run(ap, height_m / 1.5 + 4.0, heartbeat_from=heartbeat_from)
    assert not ap.landed
    return ap


@pytest.mark.parametrize(
    "action,mode",
    [(0, FlightMode.HOLD), (3, FlightMode.RTL), (4, FlightMode.LAND), (5, FlightMode.HOLD)],
)
def test_px4_offboard_loss_runs_com_obl_rc_act_after_com_of_loss_t(action, mode):
    ap = airborne(COM_OF_LOSS_T=2.0, COM_OBL_RC_ACT=action)
    sp = Setpoint(position_ned_m=(0.0, 0.0, -5.0))
    run(ap, 1.0, setpoint=sp)
    assert ap.request_mode(FlightMode.OFFBOARD) == cmdr.ACCEPTED
    run(ap, 1.0, setpoint=sp)
    lost_at = ap.t_s
    while ap.mode is FlightMode.OFFBOARD:
        run(ap, 0.05)
    assert ap.t_s - lost_at == pytest.approx(2.0 - 0.1, abs=0.06)  # the last setpoint came 0.1 s before
    assert ap.mode is mode
    assert any("offboard setpoints lost for 2.0 s" in t for t in texts(ap))


def test_px4_offboard_loss_disarm_action_disarms_even_in_the_air():
    # COM_OBL_RC_ACT 7 is "Disarm": PX4 does it even in the air (the vehicle falls).
    ap = airborne(COM_OBL_RC_ACT=7)
    run(ap, 0.5, setpoint=Setpoint(position_ned_m=(0.0, 0.0, -5.0)))
    ap.request_mode(FlightMode.OFFBOARD)
    run(ap, 2.0)
    assert not ap.armed


def test_ardupilot_guided_velocity_target_stops_after_guid_timeout_but_position_targets_hold():
    ap = airborne("ardupilot", GUID_TIMEOUT=1.5)
    run(ap, 2.0, setpoint=Setpoint(velocity_ned_mps=(2.0, 0.0, 0.0), yaw_rad=0.0))
    assert ap.sim.state.velocity_ned_mps[0] > 1.5
    run(ap, 1.2)
    assert not any("stopping" in t for t in texts(ap))  # 1.3 s since the last target
    run(ap, 0.3)
    assert any("no velocity target for 1.5 s, stopping" in t for t in texts(ap))
    run(ap, 4.0)
    assert math.hypot(*ap.sim.state.velocity_ned_mps[:2]) < 0.3  # stopped, still GUIDED
    assert ap.mode is FlightMode.OFFBOARD
    target = (3.0, 2.0, -6.0)
    ap.set_offboard_setpoint(Setpoint(position_ned_m=target, yaw_rad=0.0))
    run(ap, 12.0)  # no more setpoints: a position target is held for ever
    assert ap.mode is FlightMode.OFFBOARD
    assert math.dist(ap.sim.state.position_ned_m, target) < 0.2


def test_px4_datalink_loss_counts_gcs_heartbeats_but_not_its_own_sysid():
    ap = airborne(COM_DL_LOSS_T=5, NAV_DLL_ACT=2, heartbeat_from=(255, GCS_TYPE))
    run(ap, 3.0, heartbeat_from=(1, GCS_TYPE))  # our own sysid: PX4 ignores it
    run(ap, 2.5, heartbeat_from=(7, 18))  # an onboard computer, not a GCS
    assert ap.mode is FlightMode.RTL
    assert any("data link lost for 5 s: return" in t for t in texts(ap))
    run(ap, 1.0, heartbeat_from=(245, GCS_TYPE))  # MAVSDK's sysid counts as a GCS
    assert any("Data link regained" in t for t in texts(ap))


def test_px4_datalink_loss_is_off_by_default_and_needs_a_gcs_first():
    ap = airborne(COM_DL_LOSS_T=5)  # NAV_DLL_ACT 0: disabled
    run(ap, 1.0, heartbeat_from=(255, GCS_TYPE))
    run(ap, 10.0)
    assert ap.mode is FlightMode.HOLD
    never_heard = airborne(COM_DL_LOSS_T=5, NAV_DLL_ACT=3)
    run(never_heard, 10.0)  # no GCS was ever seen: nothing was lost
    assert never_heard.mode is FlightMode.HOLD


def test_ardupilot_gcs_failsafe_counts_only_sysid_mygcs():
    hb = (255, GCS_TYPE)
    ap = airborne("ardupilot", FS_GCS_ENABLE=5, FS_GCS_TIMEOUT=3.0, heartbeat_from=hb)
    run(ap, 2.5, heartbeat_from=(245, GCS_TYPE))  # MAVSDK's default sysid is not SYSID_MYGCS
    run(ap, 1.0)
    assert ap.mode is FlightMode.LAND
    assert any("GCS heartbeat lost for 3 s: land" in t for t in texts(ap))
    # With SYSID_MYGCS = 245, MAVSDK's heartbeats keep the failsafe quiet.
    ok = airborne(
        "ardupilot", FS_GCS_ENABLE=1, FS_GCS_TIMEOUT=3.0, SYSID_MYGCS=245, heartbeat_from=(245, GCS_TYPE)
    )
    run(ok, 10.0, heartbeat_from=(245, GCS_TYPE))
    assert ok.mode is FlightMode.OFFBOARD


def test_battery_low_then_critical_actions_px4():
    # A small pack drains in flight: warn at BAT_LOW_THR, act at BAT_CRIT_THR (COM_LOW_BAT_ACT 2 = Land).
    ap = airborne(BAT1_CAPACITY=60, COM_LOW_BAT_ACT=2, BAT_LOW_THR=0.3, BAT_CRIT_THR=0.2)
    while ap.battery.remaining > 0.29:
        run(ap, 1.0)
    run(ap, 0.2)
    assert any(t.startswith("Battery low:") for t in texts(ap))
    assert ap.mode is FlightMode.HOLD
    while ap.battery.remaining > 0.19:
        run(ap, 1.0)
    run(ap, 0.2)
    assert any(t.startswith("Battery critical:") and t.endswith("land") for t in texts(ap))
    assert ap.mode is FlightMode.LAND
    assert ap.arm() == cmdr.ACCEPTED  # already armed: fine
    run(ap, 15.0)
    assert ap.landed


def test_battery_voltage_failsafe_ardupilot_waits_batt_low_timer_and_refuses_arming():
    ap = airborne("ardupilot", BATT_CAPACITY=60, BATT_LOW_VOLT=11.4, BATT_FS_LOW_ACT=2, BATT_LOW_TIMER=3)
    below = None
    while ap.mode is not FlightMode.RTL and ap.t_s < 400:
        run(ap, 0.1)
        if below is None and ap.battery.voltage_v < 11.4:
            below = ap.t_s
    assert ap.mode is FlightMode.RTL
    assert ap.t_s - below == pytest.approx(3.0, abs=0.25)
    run(ap, 60.0)
    assert ap.landed
    run(ap, 12.0)  # DISARM_DELAY
    assert not ap.armed
    assert ap.arm() == cmdr.FAILED
    assert any("PreArm: battery low" in t for t in texts(ap))


def _fence_polygon(corners_ne_m):
    items = []
    for k, (n, e) in enumerate(corners_ne_m):
        geo = ned_to_geodetic((n, e, 0.0), HOME)
        items.append(
            MissionItem(
                seq=k,
                frame=0,
                command=5001,
                param1=float(len(corners_ne_m)),
                x=int(round(geo.lat_deg * 1e7)),
                y=int(round(geo.lon_deg * 1e7)),
                mission_type=1,
            )
        )
    return items


def test_geofence_breach_returns_home_and_arming_outside_is_refused():
    ap = airborne(GF_ACTION=3, RTL_RETURN_ALT=5.0)
    ap.missions.replace(1, _fence_polygon([(-20, -20), (20, -20), (20, 20), (-20, 20)]))
    run(ap, 0.5, setpoint=Setpoint(position_ned_m=(0.0, 0.0, -5.0)))
    ap.request_mode(FlightMode.OFFBOARD)
    run(ap, 12.0, setpoint=Setpoint(velocity_ned_mps=(4.0, 0.0, 0.0)))
    assert ap.mode is FlightMode.RTL
    assert any(
        "Geofence breached: outside inclusion polygon" in t and t.endswith("return") for t in texts(ap)
    )
    assert ap.sim.state.position_ned_m[0] < 25.0
    run(ap, 40.0)
    assert ap.landed and math.hypot(*ap.sim.state.position_ned_m[:2]) < 1.0

    outside = make()
    outside.missions.replace(1, _fence_polygon([(10, 10), (30, 10), (30, 30), (10, 30)]))
    run(outside, 3.1)
    assert outside.arm() == cmdr.TEMPORARILY_REJECTED
    assert any("outside the geofence" in t for t in texts(outside))


def test_ardupilot_fence_altitude_limit_needs_fence_enable():
    ap = airborne("ardupilot", height_m=5.0, FENCE_ALT_MAX=10.0, FENCE_ACTION=2)
    ap.set_offboard_setpoint(Setpoint(position_ned_m=(0.0, 0.0, -14.0), yaw_rad=0.0))
    run(ap, 8.0)
    assert ap.mode is FlightMode.OFFBOARD  # FENCE_ENABLE 0: the limit is not enforced
    ap.params.set("FENCE_ENABLE", 1)
    run(ap, 1.0)
    assert ap.mode is FlightMode.LAND
    assert any("altitude" in t and "above the 10.0 m limit" in t for t in texts(ap))
