"""MAVSDK (native binding >= 4, no mavsdk_server) flies our vehicles in both dialects.

What a user's MAVSDK script does: connect, health, arm, take off, offboard, goto, missions,
RTL, land, parameters, message rates, and several vehicles on one Mavsdk instance.
"""

import asyncio
import gc
import math
import signal
import subprocess
import sys
import time
import traceback
from contextlib import contextmanager

import pytest
from conftest import free_udp_ports
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action.action import ActionAsync
from mavsdk.asyncio.plugins.mission.mission import MissionAsync
from mavsdk.asyncio.plugins.mission_raw.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.offboard.offboard import OffboardAsync
from mavsdk.asyncio.plugins.param.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry.telemetry import TelemetryAsync
from mavsdk.plugins import mission as mission_types
from mavsdk.plugins import mission_raw as raw_types
from mavsdk.plugins.offboard import Attitude, PositionNedYaw, VelocityNedYaw
from mavsdk.plugins.telemetry import FlightMode

SPEEDUP = 4.0
DIALECTS = ["px4", "ardupilot"]
NAN = float("nan")


@contextmanager
def vehicles(*dialects, speedup=SPEEDUP, params=(), extra=()):
    """Start one vehicle per dialect (sysid 1, 2, ...), each streaming to its own port; `extra`:
    more sitl arguments for every vehicle."""
    ports = free_udp_ports(len(dialects))
    procs = []
    for k, dialect in enumerate(dialects):
        argv = [sys.executable, "-m", "sitl", "--ephemeral", "--dialect", dialect, "--sysid", str(k + 1)]
        argv += ["--speedup", str(speedup), "--out", f"127.0.0.1:{ports + k}"]
        argv += [f"--param={p}" for p in params] + list(extra)
        procs.append(subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
    try:
        yield [f"udpin://127.0.0.1:{ports + k}" for k in range(len(dialects))]
    finally:
        for p in procs:
            p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
    assert [p.returncode for p in procs] == [0] * len(procs), [p.stderr.read()[-2000:] for p in procs]


async def poll(fn, predicate, timeout_s: float, period_s: float = 0.1):
    end = time.monotonic() + timeout_s
    value = None
    while time.monotonic() < end:
        value = await fn()
        if predicate(value):
            return value
        await asyncio.sleep(period_s)
    raise AssertionError(f"condition not met within {timeout_s} s (last value {value!r})")


_OPEN: list = []  # Mavsdk instances of the running test; closed after every plugin is gone


async def connect(url: str):
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    mavsdk = Mavsdk(config)
    await mavsdk.__aenter__()
    _OPEN.append(mavsdk)
    await mavsdk.add_any_connection(url)
    system = await mavsdk.first_autopilot(timeout_s=20)
    assert system is not None
    return mavsdk, system


def near(position_ned, target, tolerance_m):
    p = position_ned.position
    return math.dist((p.north_m, p.east_m, p.down_m), target) < tolerance_m


def run(coro, timeout_s=150):
    """Run a MAVSDK scenario. MAVSDK aborts the process if a Mavsdk instance dies while a plugin
    still holds its System, which a failing test's traceback would make happen: so the frames
    are cleared first (plugins die), then the instances are closed, then the failure is raised."""

    async def main():
        failure = None
        try:
            await asyncio.wait_for(coro, timeout_s)
        except BaseException as exc:  # noqa: BLE001 - reported below, after the cleanup
            failure = "".join(traceback.format_exception(exc))
            traceback.clear_frames(exc.__traceback__)
        gc.collect()
        while _OPEN:
            await _OPEN.pop().__aexit__(None, None, None)
        return failure

    failure = asyncio.run(main())
    if failure:
        pytest.fail(failure, pytrace=False)


@pytest.mark.parametrize("dialect", DIALECTS)
def test_action_offboard_goto_rtl_and_land(dialect):
    # Low RTL altitude and no loiter, so the return is short.
    params = (
        ["RTL_RETURN_ALT=6", "RTL_LAND_DELAY=0"] if dialect == "px4" else ["RTL_ALT=600", "RTL_LOIT_TIME=0"]
    )

    async def fly(url):
        mavsdk, system = await connect(url)
        tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        await poll(tel.health_all_ok, bool, 20.0)
        assert (await tel.health()).is_armable
        await act.set_takeoff_altitude(4.0)
        assert await act.get_takeoff_altitude() == pytest.approx(4.0)
        await act.arm()
        await poll(tel.armed, bool, 3.0)
        await act.takeoff()
        await poll(tel.position, lambda p: p.relative_altitude_m > 3.8, 15.0)
        hover = FlightMode.HOLD if dialect == "px4" else FlightMode.OFFBOARD  # ArduCopter stays GUIDED
        await poll(tel.flight_mode, lambda m: m == hover, 5.0)
        assert await tel.in_air()

        # Offboard: position, then velocity, then position + velocity.
        await off.set_position_ned(PositionNedYaw(4.0, -2.0, -5.0, 90.0))
        await off.start()
        await poll(tel.flight_mode, lambda m: m == FlightMode.OFFBOARD, 3.0)
        await poll(tel.position_velocity_ned, lambda pv: near(pv, (4.0, -2.0, -5.0), 0.5), 15.0)
        await poll(tel.heading, lambda h: abs(h.heading_deg - 90.0) < 3.0, 5.0)
        await off.set_velocity_ned(VelocityNedYaw(0.0, 1.5, 0.0, 90.0))
        await poll(tel.velocity_ned, lambda v: abs(v.east_m_s - 1.5) < 0.2 and abs(v.north_m_s) < 0.3, 8.0)
        await off.set_position_velocity_ned(
            PositionNedYaw(0.0, 3.0, -4.0, 0.0), VelocityNedYaw(0.0, 0.0, 0.0, 0.0)
        )
        await poll(tel.position_velocity_ned, lambda pv: near(pv, (0.0, 3.0, -4.0), 0.5), 15.0)
        await off.stop()  # PX4: HOLD; ArduCopter: BRAKE
        await poll(tel.flight_mode, lambda m: m == FlightMode.HOLD, 3.0)

        # goto_location: DO_REPOSITION (PX4 in HOLD, ArduCopter in GUIDED).
        pos = await tel.position()
        north = 6.0 / 111_320.0
        await act.goto_location(
            pos.latitude_deg + north, pos.longitude_deg, pos.absolute_altitude_m + 1.0, 0.0
        )
        target_lat = pos.latitude_deg + north
        await poll(
            tel.position,
            lambda p: (
                abs(p.latitude_deg - target_lat) * 111_320 < 0.6
                and abs(p.absolute_altitude_m - pos.absolute_altitude_m - 1.0) < 0.6
            ),
            15.0,
        )

        await act.return_to_launch()
        await poll(tel.flight_mode, lambda m: m == FlightMode.RETURN_TO_LAUNCH, 3.0)
        await poll(tel.in_air, lambda a: not a, 60.0)
        home = await tel.home()
        final = await tel.position()
        assert abs(final.latitude_deg - home.latitude_deg) * 111_320 < 1.0

    with vehicles(dialect, params=params) as (url,):
        run(fly(url))


def _square(lat0, lon0, alt, side_m=8.0):
    dlat = side_m / 111_320.0
    dlon = side_m / (111_320.0 * math.cos(math.radians(lat0)))
    return [(lat0 + dlat, lon0), (lat0 + dlat, lon0 + dlon), (lat0, lon0 + dlon)], alt


@pytest.mark.parametrize("dialect", DIALECTS)
def test_mission_upload_download_equal_start_progress_and_land(dialect):
    async def fly(url):
        mavsdk, system = await connect(url)
        tel, act = TelemetryAsync(system), ActionAsync(system)
        await poll(tel.health_all_ok, bool, 20.0)
        home = await tel.home()
        corners, alt = _square(home.latitude_deg, home.longitude_deg, 5.0)
        if dialect == "px4":
            # The Mission plugin (PX4): upload -> download equal -> start -> finished -> RTL -> land.
            mission = MissionAsync(system)
            items = [
                mission_types.MissionItem(
                    lat,
                    lon,
                    alt,
                    3.0,
                    True,
                    NAN,
                    NAN,
                    mission_types.MissionItem.CameraAction.NONE,
                    NAN,
                    NAN,
                    1.0,
                    NAN,
                    NAN,
                    mission_types.MissionItem.VehicleAction.NONE,
                )  # fmt: skip
                for lat, lon in corners
            ]
            await mission.set_return_to_launch_after_mission(True)
            await mission.upload_mission(mission_types.MissionPlan(items))
            down = (await mission.download_mission()).mission_items
            assert [
                (round(i.latitude_deg, 7), round(i.longitude_deg, 7), i.relative_altitude_m) for i in down
            ] == [(round(i.latitude_deg, 7), round(i.longitude_deg, 7), i.relative_altitude_m) for i in items]
            assert [i.speed_m_s for i in down] == [3.0] * 3
            finished = mission.is_mission_finished
            progress = mission.mission_progress
        else:
            # ArduPilot: MAVSDK's Mission plugin does not support it (download answers UNSUPPORTED,
            # mavlink/MAVSDK#2023); MissionRaw with ArduPilot's home-at-0 convention is what works.
            mission = MissionRawAsync(system)
            lat0, lon0 = int(home.latitude_deg * 1e7), int(home.longitude_deg * 1e7)
            rel = 6  # GLOBAL_RELATIVE_ALT_INT
            items = [raw_types.MissionItem(0, 0, 16, 1, 1, 0, 0, 0, 0, lat0, lon0, 0.0, 0)]  # home, current
            items.append(raw_types.MissionItem(1, rel, 22, 0, 1, 0, 0, 0, 0, 0, 0, alt, 0))  # takeoff
            items.append(raw_types.MissionItem(2, 2, 178, 0, 1, 1, 3.0, -1, 0, 0, 0, 0.0, 0))  # speed 3
            for k, (lat, lon) in enumerate(corners):
                x, y = int(lat * 1e7), int(lon * 1e7)
                items.append(raw_types.MissionItem(3 + k, rel, 16, 0, 1, 0, 0, 0, 0, x, y, alt, 0))
            items.append(raw_types.MissionItem(6, rel, 20, 0, 1, 0, 0, 0, 0, 0, 0, 0.0, 0))  # RTL
            await mission.upload_mission(items)
            down = await mission.download_mission()
            fields = ("seq", "frame", "command", "param1", "param2", "x", "y", "z", "mission_type")
            assert [tuple(getattr(i, f) for f in fields) for i in down[1:]] == [
                tuple(getattr(i, f) for f in fields) for i in items[1:]
            ]
            finished = mission.is_mission_finished
            progress = mission.mission_progress
            await ActionAsync(system).set_return_to_launch_altitude(5.0)
        await act.arm()
        await mission.start_mission()
        seen = set()

        async def advanced():
            p = await progress()
            seen.add(p.current)
            return await finished()

        await poll(advanced, bool, 90.0, period_s=0.2)
        p = await progress()
        assert p.current == p.total
        assert len(seen) >= 3  # progress moved item by item
        await poll(tel.in_air, lambda a: not a, 90.0)
        final = await tel.position()
        assert abs(final.latitude_deg - home.latitude_deg) * 111_320 < 1.5

    params = (
        ["RTL_RETURN_ALT=5", "RTL_LAND_DELAY=0"] if dialect == "px4" else ["RTL_ALT=500", "RTL_LOIT_TIME=0"]
    )
    with vehicles(dialect, params=params) as (url,):
        run(fly(url), 200)


@pytest.mark.parametrize("dialect", DIALECTS)
def test_params_and_message_rates(dialect):
    async def check(url):
        mavsdk, system = await connect(url)
        par, tel, act = ParamAsync(system), TelemetryAsync(system), ActionAsync(system)
        if dialect == "px4":
            assert await par.get_param_int("NAV_DLL_ACT") == 0  # INT32 bytes in the float
            await par.set_param_int("NAV_DLL_ACT", 2)
            assert await par.get_param_int("NAV_DLL_ACT") == 2
            await par.set_param_float("MPC_XY_CRUISE", 7.5)
            assert await par.get_param_float("MPC_XY_CRUISE") == pytest.approx(7.5)
            await act.set_return_to_launch_altitude(25.0)
            assert await par.get_param_float("RTL_RETURN_ALT") == pytest.approx(25.0)
        else:
            assert await par.get_param_int("SYSID_MYGCS") == 255  # cast to float
            await par.set_param_int("FS_GCS_ENABLE", 5)
            assert await par.get_param_int("FS_GCS_ENABLE") == 5
            await par.set_param_int("RTL_ALT", 2500)  # an INT32 in cm, as in ArduCopter
            assert await act.get_return_to_launch_altitude() == pytest.approx(25.0)
        everything = await par.get_all_params()
        assert len(everything.int_params) + len(everything.float_params) >= 25

        # set_rate_position: GLOBAL_POSITION_INT at 2 Hz (of simulated time) instead of 10.
        count = 0

        async def counter():
            nonlocal count
            async for _ in tel.subscribe_position():
                count += 1

        await tel.set_rate_position(2.0)
        await asyncio.sleep(1.0)
        task = asyncio.ensure_future(counter())
        await asyncio.sleep(3.0)
        task.cancel()
        assert count / 3.0 / SPEEDUP == pytest.approx(2.0, rel=0.3)

    with vehicles(dialect) as (url,):
        run(check(url), 90)


def test_several_vehicles_of_both_dialects_on_one_mavsdk_instance():
    async def fleet(urls):
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        mavsdk = Mavsdk(config)
        await mavsdk.__aenter__()
        _OPEN.append(mavsdk)
        for url in urls:
            await mavsdk.add_any_connection(url)
        end = time.monotonic() + 20.0
        while len(await mavsdk.get_systems()) < 3 and time.monotonic() < end:
            await asyncio.sleep(0.2)
        systems = await mavsdk.get_systems()
        assert sorted([await s.get_system_id() for s in systems]) == [1, 2, 3]
        for s in systems:
            tel = TelemetryAsync(s)
            await poll(tel.health_all_ok, bool, 20.0)
            await ActionAsync(s).arm()
            await poll(tel.armed, bool, 3.0)
        for s in systems:
            await ActionAsync(s).disarm()

    with vehicles("px4", "ardupilot", "px4") as urls:
        run(fleet(urls), 90)


def test_offboard_set_attitude_flies_an_nn_adaptive_px4_quad():
    """MAVSDK's offboard.set_attitude (SET_ATTITUDE_TARGET, q + normalised thrust) against a PX4
    quad flown by nn_adaptive (sitl/autopilot/quad_attitude.py): it banks to the roll asked
    and drifts east; with the tilt-compensated hover thrust it keeps its height."""
    hover = 1.0 / 2.23  # the Hummingbird's weight over its maximum thrust (airframe yaml)

    async def fly(url):
        mavsdk, system = await connect(url)
        tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        await poll(tel.health_all_ok, bool, 20.0)
        await act.set_takeoff_altitude(4.0)
        await act.arm()
        await act.takeoff()
        await poll(tel.position, lambda p: p.relative_altitude_m > 3.8, 15.0)
        roll_deg = 12.0
        thrust = hover / math.cos(math.radians(roll_deg))
        await off.set_attitude(Attitude(roll_deg, 0.0, 0.0, thrust))
        await off.start()
        await poll(tel.flight_mode, lambda m: m == FlightMode.OFFBOARD, 3.0)
        await poll(tel.attitude_euler, lambda a: abs(a.roll_deg - roll_deg) < 2.0, 5.0)
        await poll(tel.velocity_ned, lambda v: v.east_m_s > 1.0, 8.0)
        assert (await tel.position()).relative_altitude_m > 3.0
        await off.set_attitude(Attitude(0.0, -8.0, 0.0, hover / math.cos(math.radians(8.0))))
        await poll(tel.attitude_euler, lambda a: abs(a.pitch_deg + 8.0) < 2.0 and abs(a.roll_deg) < 2.0, 5.0)
        await poll(tel.velocity_ned, lambda v: v.north_m_s > 0.5, 8.0)
        assert (await tel.position()).relative_altitude_m > 3.0

    with vehicles("px4", extra=["--controller", "nn_adaptive"]) as (url,):
        run(fly(url))
