"""What common client scripts do beyond take off / goto / land (issue 17), driven by MAVSDK.

Each test is one flight of a real MAVSDK script against a SITL process, and checks that the
calls succeed and that the vehicle does what they ask: a late `telemetry.home()` subscription
yields (PX4 streams HOME_POSITION), HIGHRES_IMU streams at the rate asked with the vehicle's
acceleration in it, a fence with an invalid circle uploads and the circle is ignored with a
message, `action.do_orbit` circles at the radius, LAND slows near the ground, RTL near home
does not climb, and a joystick script flies POSCTL (and losing it triggers the RC-loss action).
"""

import asyncio
import math
import time

from conftest import running_vehicle
from mavsdk.asyncio.plugins.action.action import ActionAsync
from mavsdk.asyncio.plugins.manual_control.manual_control import ManualControlAsync
from mavsdk.asyncio.plugins.mission_raw.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry.telemetry import TelemetryAsync
from mavsdk.plugins import mission_raw as raw_types
from mavsdk.plugins.telemetry import FlightMode
from test_conformance_mavsdk import SPEEDUP, connect, poll, run, vehicles

from mavproto.codec import MAV

M_PER_DEG = 111_320.0
G = 9.81


async def take(agen, n: int, timeout_s: float) -> list:
    """The first n items of a MAVSDK subscription (fails after timeout_s of wall time)."""

    async def collect():
        out = []
        async for item in agen:
            out.append(item)
            if len(out) == n:
                return out
        return out

    return await asyncio.wait_for(collect(), timeout_s)


def _ne_m(pos, home) -> tuple[float, float]:
    north = (pos.latitude_deg - home.latitude_deg) * M_PER_DEG
    east = (pos.longitude_deg - home.longitude_deg) * M_PER_DEG * math.cos(math.radians(home.latitude_deg))
    return north, east


async def _watch_text(tel, texts: list) -> None:
    async for st in tel.subscribe_status_text():
        texts.append(st.text)


def test_px4_home_stream_imu_fence_circle_orbit_joystick_and_land_slowing():
    async def fly(url):
        mavsdk, system = await connect(url)
        tel, act = TelemetryAsync(system), ActionAsync(system)
        texts: list[str] = []
        watcher = asyncio.ensure_future(_watch_text(tel, texts))
        await poll(tel.health_all_ok, bool, 20.0)

        # HOME_POSITION streams (0.5 Hz of simulated time): a subscription started now yields twice.
        homes = await take(tel.subscribe_home(), 2, 3.0 * 2.0 / SPEEDUP + 5.0)
        home = homes[-1]
        assert abs(home.latitude_deg - 47.397742) < 1e-6

        # A fence with a circle of radius 0 (MAVSDK's Geofence plugin refuses to send one; a plan
        # file's raw items do): PX4 takes the upload and ignores the circle, saying so.
        lat, lon = int(home.latitude_deg * 1e7), int(home.longitude_deg * 1e7)
        bad = raw_types.MissionItem(
            0, 5, 5003, 0, 1, 0.0, 0, 0, 0, lat, lon, 0.0, 1
        )  # FENCE_CIRCLE_INCLUSION
        await MissionRawAsync(system).upload_geofence([bad])
        await poll(
            lambda: asyncio.sleep(0, texts), lambda t: any("radius 0.0 m ignored" in x for x in t), 5.0
        )

        # HIGHRES_IMU at the rate asked (of simulated time), gravity in it on the ground.
        await tel.set_rate_imu(20.0)
        t0 = time.monotonic()
        samples = await take(tel.subscribe_imu(), 60, 20.0)
        rate = len(samples) / (time.monotonic() - t0) / SPEEDUP
        assert 14.0 < rate < 26.0, rate
        down = sum(s.acceleration_frd.down_m_s2 for s in samples) / len(samples)
        assert abs(down + G) < 0.15, down

        await act.set_takeoff_altitude(12.0)
        await act.arm()  # the ignored circle does not keep it from arming
        await act.takeoff()
        await poll(tel.position, lambda p: p.relative_altitude_m > 11.8, 25.0)

        # Orbit home at 4 m, 3 m/s, clockwise, nose to the centre.
        pos = await tel.position()
        await act.do_orbit(4.0, 3.0, 0, home.latitude_deg, home.longitude_deg, pos.absolute_altitude_m)
        await poll(tel.position, lambda p: abs(math.hypot(*_ne_m(p, home)) - 4.0) < 0.5, 10.0)
        await asyncio.sleep(1.0)
        await poll(tel.position, lambda p: abs(math.hypot(*_ne_m(p, home)) - 4.0) < 0.25, 10.0)  # settled
        angles, radii, speeds = [], [], []
        for _ in range(12):
            p, v = await tel.position(), await tel.velocity_ned()
            n, e = _ne_m(p, home)
            radii.append(math.hypot(n, e))
            angles.append(math.atan2(e, n))
            speeds.append(math.hypot(v.north_m_s, v.east_m_s))
            await asyncio.sleep(0.1)
        speed = sum(speeds) / len(speeds)
        assert 2.6 < speed < 3.3, speeds  # the 3 m/s asked (below PX4's cap sqrt(a_max r) = 3.46)
        assert max(abs(r - 4.0) for r in radii) < 0.6, radii
        turned = sum(math.remainder(b - a, math.tau) for a, b in zip(angles, angles[1:]))
        assert turned > 1.0, turned  # clockwise (east of north), about 0.8 rad/s of simulated time
        # The accelerometer feels the centripetal acceleration: |f| = sqrt(g^2 + (v^2/r)^2).
        imu = await take(tel.subscribe_imu(), 40, 10.0)
        f = sum(
            math.sqrt(s.acceleration_frd.forward_m_s2**2 + s.acceleration_frd.right_m_s2**2
                      + s.acceleration_frd.down_m_s2**2)
            for s in imu
        ) / len(imu)  # fmt: skip
        centripetal = speed**2 / (sum(radii) / len(radii))
        assert abs(f - math.hypot(G, centripetal)) < 0.08 and f > G + 0.1, (f, centripetal)

        # A joystick script: MANUAL_CONTROL at 20 Hz, POSCTL, stick half forward: the vehicle flies
        # along its heading at (0.5 - MPC_HOLD_DZ) / (1 - MPC_HOLD_DZ) x MPC_VEL_MANUAL = 4.4 m/s.
        manual = ManualControlAsync(system)
        stick = [0.5]

        async def joystick():
            while True:
                await manual.set_manual_control_input(stick[0], 0.0, 0.5, 0.0)
                await asyncio.sleep(0.05)

        sender = asyncio.ensure_future(joystick())
        await asyncio.sleep(0.2)
        await manual.start_position_control()
        await poll(tel.flight_mode, lambda m: m == FlightMode.POSCTL, 3.0)

        async def along_heading():
            v, h = await tel.velocity_ned(), (await tel.heading()).heading_deg
            return v.north_m_s * math.cos(math.radians(h)) + v.east_m_s * math.sin(math.radians(h))

        await poll(along_heading, lambda u: 3.9 < u < 4.9, 8.0)
        height = (await tel.position()).relative_altitude_m
        assert abs(height - 12.0) < 0.5, height  # throttle centred: the height holds
        stick[0] = 0.0  # centred: it stops and holds
        await poll(tel.velocity_ned, lambda v: math.hypot(v.north_m_s, v.east_m_s) < 0.2, 8.0)
        # The script dies: after COM_RC_LOSS_T the manual-control-loss action, NAV_RCL_ACT (Return).
        sender.cancel()
        await poll(tel.flight_mode, lambda m: m == FlightMode.RETURN_TO_LAUNCH, 5.0)
        assert any("manual control lost" in t for t in texts), texts

        # LAND from 12 m: the maximum descent speed high up, MPC_LAND_SPEED near the ground.
        await act.land()
        await poll(tel.flight_mode, lambda m: m == FlightMode.LAND, 3.0)
        start_m = (await tel.position()).relative_altitude_m
        high, low = [], []
        while await tel.in_air():
            p, v = await tel.position(), await tel.velocity_ned()
            if p.relative_altitude_m > 8.5:  # 1.26 m/s or more on PX4's ramp (ALT2 5 m, ALT1 10 m)
                high.append(v.down_m_s)
            elif 0.5 < p.relative_altitude_m < 4.0:
                low.append(v.down_m_s)
            await asyncio.sleep(0.05)
        assert high and max(high) > 1.15, (start_m, high)  # towards MPC_Z_VEL_MAX_DN 1.5 m/s higher up
        assert low and max(low) < 0.85, low  # MPC_LAND_SPEED 0.7 m/s below MPC_LAND_ALT2
        watcher.cancel()

    with vehicles("px4") as (url,):
        run(fly(url))


def test_ardupilot_rc_override_loiter_alt_hold_then_rtl_near_home_no_climb_land_slows():
    """pymavlink, ArduCopter: RC_CHANNELS_OVERRIDE pitch forward in LOITER moves it, centred it
    holds; in ALT_HOLD the throttle climbs; RTL 3 m from home returns at its height
    (RTL_CONE_SLOPE caps RTL_ALT 15 m at 3 x 3 m, never below the current height), then lands at
    WPNAV_SPEED_DN above LAND_ALT_LOW (10 m) and at LAND_SPEED (0.5 m/s) below."""
    with running_vehicle(speedup=SPEEDUP, extra=["--dialect", "ardupilot"]) as v:
        m = v.conn.mav
        v.wait_fix()
        assert v.command(MAV.MAV_CMD_DO_SET_MODE, 1, 4).result == 0  # GUIDED
        assert v.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert v.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 12.0).result == 0
        assert v.recv("GLOBAL_POSITION_INT", v.wall(30), lambda g: g.relative_alt > 11_800) is not None
        assert v.command(MAV.MAV_CMD_DO_SET_MODE, 1, 5).result == 0  # LOITER

        def fly_sticks(pitch_us: int, sim_s: float, throttle_us: int = 1500):
            """Send the sticks for sim_s of simulated time (a loaded machine runs slower than
            the speed-up); the last LOCAL_POSITION_NED."""
            first = last = None
            give_up = time.monotonic() + 10.0 * v.wall(sim_s) + 5.0
            while time.monotonic() < give_up:
                m.rc_channels_override_send(v.sysid, 1, 1500, pitch_us, throttle_us, 1500, 0, 0, 0, 0)
                last = v.recv("LOCAL_POSITION_NED", 0.05) or last
                first = first or last
                if last is not None and last.time_boot_ms - first.time_boot_ms >= sim_s * 1000.0:
                    return last
            raise AssertionError("the vehicle's clock stopped")

        # 1300 us: 0.4 forward, less THR_DZ's 0.2, rescaled: 0.25 x LOIT_SPEED 12.5 m/s = 3.1 m/s.
        fwd = fly_sticks(1300, 1.6)
        att = v.recv("ATTITUDE", 1.0)
        heading = (math.cos(att.yaw), math.sin(att.yaw))
        assert 2.5 < fwd.vx * heading[0] + fwd.vy * heading[1] < 3.6, fwd
        held = fly_sticks(1500, 3.0)
        assert math.hypot(held.vx, held.vy) < 0.3, held
        back = fly_sticks(1700, 1.6)  # stick back: it flies back towards home
        assert -3.6 < back.vx * heading[0] + back.vy * heading[1] < -2.5, back
        held = fly_sticks(1500, 3.0)
        distance = math.hypot(held.x, held.y)
        assert distance < 3.9, distance  # the cone at 3.9 m: 11.7 m, below the 12 m flown

        # ALT_HOLD: throttle 1700 us climbs at (0.4 - 0.2) / 0.8 x PILOT_SPEED_UP 2.5 = 0.6 m/s.
        assert v.command(MAV.MAV_CMD_DO_SET_MODE, 1, 2).result == 0
        climb = fly_sticks(1500, 2.0, throttle_us=1700)
        assert 0.4 < -climb.vz < 0.8, climb
        level = fly_sticks(1500, 1.5)
        assert abs(level.vz) < 0.15, level
        start_m = -level.z

        assert v.command(MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == 0
        top, high, low = 0.0, [], []
        deadline = time.monotonic() + v.wall(80.0)
        landed = lambda m: m.get_type() == "EXTENDED_SYS_STATE" and m.landed_state == 1  # noqa: E731
        while time.monotonic() < deadline:
            g = v.recv(["GLOBAL_POSITION_INT", "EXTENDED_SYS_STATE"], 5.0)
            assert g is not None, "telemetry stopped"
            if landed(g) and top > 5.0:
                break
            if g.get_type() != "GLOBAL_POSITION_INT":
                continue
            h = g.relative_alt / 1000.0
            top = max(top, h)
            if h > 10.5:
                high.append(g.vz / 100.0)
            elif 0.5 < h < 8.0:
                low.append(g.vz / 100.0)
        else:
            raise AssertionError(f"not landed after RTL (top {top:.1f} m)")
        assert top < start_m + 0.4, (top, start_m)  # no climb to RTL_ALT 15 m
        assert high and max(high) > 1.2, high  # WPNAV_SPEED_DN 1.5 m/s above LAND_ALT_LOW
        assert low and max(low) < 0.65, low  # LAND_SPEED 0.5 m/s below


def test_px4_plane_takes_off_to_its_airframes_takeoff_altitude():
    """MAVSDK `action.takeoff()` with no altitude set: a PX4 plane climbs to MIS_TAKEOFF_ALT of a
    fixed-wing airframe (30 m, PX4's rc_cessna SITL airframe), not the multicopter's 2.5 m."""

    async def fly(url):
        mavsdk, system = await connect(url)
        tel, act = TelemetryAsync(system), ActionAsync(system)
        await poll(tel.health_all_ok, bool, 20.0)
        assert await act.get_takeoff_altitude() == 30.0
        await act.arm()
        await act.takeoff()
        await poll(tel.position, lambda p: p.relative_altitude_m > 27.0, 30.0)
        await poll(tel.flight_mode, lambda m: m == FlightMode.HOLD, 10.0)  # takeoff done: it loiters
        assert (await tel.position()).relative_altitude_m < 34.0

    with vehicles("px4", extra=["--vehicle", "plane"]) as (url,):
        run(fly(url))
