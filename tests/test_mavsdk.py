"""MAVSDK (the native binding, no mavsdk_server) flies a SITL vehicle like it flies PX4."""

import asyncio
import math
import signal
import subprocess
import sys
import time

from conftest import free_udp_ports
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action.action import ActionAsync
from mavsdk.asyncio.plugins.offboard.offboard import OffboardAsync
from mavsdk.asyncio.plugins.telemetry.telemetry import TelemetryAsync
from mavsdk.plugins.offboard import PositionNedYaw
from mavsdk.plugins.telemetry import FlightMode


async def poll(fn, predicate, timeout_s: float, period_s: float = 0.1):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        value = await fn()
        if predicate(value):
            return value
        await asyncio.sleep(period_s)
    raise AssertionError(f"condition not met within {timeout_s} s (last value {value!r})")


def test_mavsdk_connects_arms_takes_off_and_flies_offboard():
    port = free_udp_ports(1)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sitl",
            "--ephemeral",
            "--sysid",
            "1",
            "--speedup",
            "1",
            "--out",
            f"127.0.0.1:{port}",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )

    async def fly():
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as mavsdk:
            await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = await mavsdk.first_autopilot(timeout_s=20)
            assert system is not None
            telemetry, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
            await poll(telemetry.health_all_ok, bool, 20.0)
            health = await telemetry.health()
            assert health.is_armable and health.is_global_position_ok and health.is_home_position_ok
            await action.set_takeoff_altitude(3.0)
            await action.arm()
            await poll(telemetry.armed, bool, 3.0)
            await action.takeoff()
            await poll(telemetry.position, lambda p: p.relative_altitude_m > 2.8, 15.0)
            await poll(telemetry.flight_mode, lambda m: m == FlightMode.HOLD, 5.0)
            assert await telemetry.in_air()

            target = (5.0, -2.0, -4.0)
            await offboard.set_position_ned(PositionNedYaw(*target, 90.0))
            await offboard.start()
            await poll(telemetry.flight_mode, lambda m: m == FlightMode.OFFBOARD, 3.0)

            def close_enough(pv):
                p = pv.position
                return math.dist((p.north_m, p.east_m, p.down_m), target) < 0.5

            await poll(telemetry.position_velocity_ned, close_enough, 15.0)
            heading = await poll(telemetry.heading, lambda h: abs(h.heading_deg - 90.0) < 3.0, 5.0)
            assert abs(heading.heading_deg - 90.0) < 3.0
            await offboard.stop()
            await action.land()
            await poll(telemetry.in_air, lambda a: not a, 20.0)

    try:
        asyncio.run(asyncio.wait_for(fly(), 90))
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
    assert proc.returncode == 0
