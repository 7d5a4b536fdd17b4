"""The GCS side of the command protocol: retries, acknowledgements, failures named by vehicle
and command. A scripted vehicle on a plain UDP socket answers as told."""

import asyncio
import socket

import pytest
from conftest import free_udp_ports

from gcs.clock import WallClock
from gcs.link.retry import FIXED_4_TRIES, Backoff
from gcs.link.vehicle_link import CommandFailed, open_link
from mavproto.codec import MAV, DatagramParser, new_mavlink


class ScriptedVehicle:
    """Sysid 1: sends a heartbeat, then answers commands with `results` (None = stay silent)."""

    def __init__(self, gcs_port: int, results: list) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.gcs = ("127.0.0.1", gcs_port)
        self.mav = new_mavlink(1, 1)
        self.parser = DatagramParser(new_mavlink(1, 1))
        self.results = list(results)
        self.confirmations: list[int] = []

    def heartbeat(self) -> None:
        hb = self.mav.heartbeat_encode(MAV.MAV_TYPE_QUADROTOR, MAV.MAV_AUTOPILOT_PX4, 1, 0, 3, 3)
        self.sock.sendto(hb.pack(self.mav), self.gcs)

    async def serve(self) -> None:
        while True:
            await asyncio.sleep(0.001)
            try:
                data, addr = self.sock.recvfrom(4096)
            except BlockingIOError:
                continue
            for msg in self.parser.parse(data):
                if msg.get_type() == "COMMAND_LONG":
                    self.confirmations.append(msg.confirmation)
                    result = self.results.pop(0) if self.results else None
                    if result is not None:
                        ack = self.mav.command_ack_encode(msg.command, result, 0, 0, 255, 190)
                        self.sock.sendto(ack.pack(self.mav), addr)
                elif msg.get_type() == "PARAM_SET":
                    # Refuse every value: echo the old one, as PX4 does.
                    echo = self.mav.param_value_encode(msg.param_id.encode(), 45.0, msg.param_type, 1, 0)
                    self.sock.sendto(echo.pack(self.mav), addr)


async def with_link(results, body):
    port = free_udp_ports(1)
    vehicle = ScriptedVehicle(port, results)
    link = await open_link("uav1", 1, port, WallClock(10.0), lambda vid, msg: None)
    server = asyncio.ensure_future(vehicle.serve())
    try:
        vehicle.heartbeat()
        await asyncio.wait_for(link.peer_seen.wait(), 2.0)
        await body(link)
    finally:
        server.cancel()
        link.transport.close()
        vehicle.sock.close()
    return vehicle


def test_a_lost_command_is_retried_and_the_retry_counts_up():
    async def body(link):
        await link.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)

    vehicle = asyncio.run(with_link([None, None, MAV.MAV_RESULT_ACCEPTED], body))
    assert vehicle.confirmations == [0, 1, 2]


def test_silence_and_refusals_raise_errors_naming_vehicle_and_command():
    async def silent(link):
        with pytest.raises(CommandFailed) as err:
            await link.command(MAV.MAV_CMD_NAV_TAKEOFF, backoff=FIXED_4_TRIES)
        assert str(err.value) == "uav1: MAV_CMD_NAV_TAKEOFF failed: no COMMAND_ACK after 4 tries (2.0 s)"

    asyncio.run(with_link([], silent))

    async def denied(link):
        with pytest.raises(CommandFailed) as err:
            await link.command(MAV.MAV_CMD_DO_SET_MODE, 1, 6, 0)
        assert err.value.vehicle == "uav1" and err.value.reason == "DENIED"
        assert "MAV_CMD_DO_SET_MODE" in str(err.value)

    vehicle = asyncio.run(with_link([MAV.MAV_RESULT_DENIED], denied))
    assert vehicle.confirmations == [0]  # a refusal is final: no retry


def test_a_rejected_parameter_is_reported():
    async def body(link):
        with pytest.raises(
            CommandFailed,
            match=r"uav1: PARAM_SET MPC_TILTMAX_AIR=17\.2 failed: rejected \(the vehicle kept 45\)",
        ):
            await link.set_param("MPC_TILTMAX_AIR", 17.2)

    asyncio.run(with_link([], body))


def test_messages_from_another_sysid_on_the_port_are_not_taken_for_the_vehicle():
    async def body(link):
        other = new_mavlink(7, 1)
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        hb = other.heartbeat_encode(MAV.MAV_TYPE_QUADROTOR, MAV.MAV_AUTOPILOT_PX4, 1, 0, 3, 3)
        s.sendto(hb.pack(other), ("127.0.0.1", link.transport.get_extra_info("sockname")[1]))
        await asyncio.sleep(0.1)
        s.close()
        assert link.foreign_messages == 1 and link.conflict is None

    asyncio.run(with_link([], body))


def test_setpoint_masks_are_the_ones_mavsdk_sends():
    from mavproto import setpoints as sp

    # (position, velocity, acceleration, yaw, yaw rate) -> MAVSDK's offboard type_masks.
    assert sp.type_mask_for(True, False, False, True, False) == sp.MASK_POSITION_YAW == 2552
    assert sp.type_mask_for(False, True, False, True, False) == sp.MASK_VELOCITY_YAW == 2503
    assert sp.type_mask_for(True, True, False, True, False) == sp.MASK_POSITION_VELOCITY_YAW == 2496
    full = sp.MASK_POSITION_VELOCITY_ACCELERATION_YAW
    assert sp.type_mask_for(True, True, True, True, False) == full == 2048
    # What the potential-field planner sends: velocity + acceleration + yaw rate.
    assert sp.type_mask_for(False, True, True, False, True) == sp.MASK_VELOCITY_ACCELERATION_YAW_RATE == 1031


def test_a_position_estimate_is_moved_to_now_at_its_velocity_up_to_half_a_second():
    import numpy as np

    from gcs.fleet import ESTIMATE_EXTRAPOLATION_MAX_S, VehicleState

    v = VehicleState("uav1", 1)
    v.position_ned_m, v.velocity_ned_mps, v.position_time_s = (
        np.array([1.0, 2.0, -5.0]),
        np.array([2.0, 0, -1]),
        10.0,
    )
    assert np.allclose(v.estimate_at(10.1), [1.2, 2.0, -5.1])  # 0.1 s old: one LOCAL_POSITION_NED period
    assert np.allclose(v.estimate_at(9.0), [1.0, 2.0, -5.0])  # never backwards
    stale = v.estimate_at(13.0)  # a stalled stream is not extrapolated for ever
    assert np.allclose(
        stale, [1.0 + 2.0 * ESTIMATE_EXTRAPOLATION_MAX_S, 2.0, -5.0 - ESTIMATE_EXTRAPOLATION_MAX_S]
    )


@pytest.mark.faults
def test_an_exchange_goes_on_past_its_tries_while_the_vehicle_is_still_heard(monkeypatch):
    # A lossy link: the vehicle streams (here its heartbeat, every 10 ms) but five commands in a
    # row get no answer. With 3 tries for a quiet vehicle, the exchange still goes on (up to 8)
    # because the vehicle is heard; once it is quiet, it stops at 3.
    from gcs.link import vehicle_link

    quick = Backoff(first_s=0.05, factor=1.0, max_s=0.05, tries=3, tries_while_heard=8)
    monkeypatch.setattr(vehicle_link, "HEARD_RECENTLY_WALL_S", 0.03)

    def chatty(vehicle):
        async def body(link):
            async def chatter():
                while True:
                    vehicle.heartbeat()
                    await asyncio.sleep(0.01)

            task = asyncio.ensure_future(chatter())
            try:
                await link.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, backoff=quick)
            finally:
                task.cancel()

        return body

    results = [None] * 5 + [MAV.MAV_RESULT_ACCEPTED]
    port = free_udp_ports(1)
    vehicle = ScriptedVehicle(port, results)

    async def run(body):
        link = await open_link("uav1", 1, port, WallClock(10.0), lambda vid, msg: None)
        server = asyncio.ensure_future(vehicle.serve())
        try:
            vehicle.heartbeat()
            await asyncio.wait_for(link.peer_seen.wait(), 2.0)
            await body(link)
        finally:
            server.cancel()
            link.transport.close()

    asyncio.run(run(chatty(vehicle)))
    assert vehicle.confirmations == [0, 1, 2, 3, 4, 5]
    vehicle.sock.close()

    async def quiet(link):
        await asyncio.sleep(0.1)  # nothing heard for longer than HEARD_RECENTLY_WALL_S
        with pytest.raises(CommandFailed, match="no COMMAND_ACK after 3 tries"):
            await link.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, backoff=quick)

    silent = asyncio.run(with_link([None] * 5 + [MAV.MAV_RESULT_ACCEPTED], quiet))
    assert silent.confirmations == [0, 1, 2]
