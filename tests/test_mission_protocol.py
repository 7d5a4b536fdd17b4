"""The vehicle's mission protocol, driven with real pymavlink messages from a GCS encoder."""

from __future__ import annotations

import math
import struct
from dataclasses import replace

import pytest

from mavproto.codec import DatagramParser, new_mavlink
from sitl.autopilot import mission_items as mi
from sitl.autopilot.geofence import Geofence
from sitl.autopilot.mission_items import MissionItem, validate
from sitl.autopilot.mission_store import MissionStore
from sitl.mavlink.mission_protocol import MissionServer
from vehicles.frames import GeoPoint

HOME = GeoPoint(47.397742, 8.545594, 488.0)
VEHICLE = (1, 1)
GCS = (245, 190)


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class Gcs:
    """One ground station: its encoder and the decoded replies the vehicle sent it."""

    def __init__(self, sysid: int, compid: int) -> None:
        self.mav = new_mavlink(sysid, compid)
        self.parser = DatagramParser(new_mavlink(sysid, compid))
        self.inbox: list = []

    def reply(self, data: bytes) -> None:
        self.inbox.extend(self.parser.parse(data))

    def take(self) -> list:
        out, self.inbox = self.inbox, []
        return out


class Harness:
    def __init__(self, dialect: str = "px4") -> None:
        self.clock = Clock()
        self.texts: list[tuple[int, str]] = []
        self.store = MissionStore(dialect)
        self.vmav = new_mavlink(*VEHICLE)
        self.vparser = DatagramParser(new_mavlink(*VEHICLE))
        self.server = MissionServer(
            self.vmav, self.store, lambda sev, text: self.texts.append((sev, text)), self.clock, dialect
        )
        self.gcs = Gcs(*GCS)

    def send(self, msg, gcs: Gcs | None = None) -> bool:
        gcs = gcs or self.gcs
        decoded = self.vparser.parse(msg.pack(gcs.mav))
        assert len(decoded) == 1
        return self.server.handle(decoded[0], gcs.reply)

    def take(self, gcs: Gcs | None = None) -> list:
        return (gcs or self.gcs).take()

    def take_one(self, gcs: Gcs | None = None):
        out = self.take(gcs)
        assert len(out) == 1, [m.get_type() for m in out]
        return out[0]

    def said(self, fragment: str) -> bool:
        return any(fragment in t for _, t in self.texts)

    # ------------------------------------------------------------------ a GCS's side
    def upload(self, items: list[MissionItem], mission_type: int = 0, legacy: bool = False, gcs=None):
        gcs = gcs or self.gcs
        self.send(gcs.mav.mission_count_encode(*VEHICLE, len(items), mission_type), gcs)
        requests = []
        while True:
            m = self.take_one(gcs)
            if m.get_type() == "MISSION_ACK":
                return m, requests
            assert m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST")
            assert (m.target_system, m.target_component) == (gcs.mav.srcSystem, gcs.mav.srcComponent)
            assert m.mission_type == mission_type
            requests.append(m)
            it = items[m.seq]
            self.send((it.to_item if legacy else it.to_item_int)(gcs.mav, *VEHICLE), gcs)

    def download(self, mission_type: int = 0, legacy: bool = False) -> list:
        g = self.gcs
        self.send(g.mav.mission_request_list_encode(*VEHICLE, mission_type))
        count = self.take_one()
        assert count.get_type() == "MISSION_COUNT"
        assert (count.target_system, count.target_component, count.mission_type) == (*GCS, mission_type)
        msgs = []
        for seq in range(count.count):
            encode = g.mav.mission_request_encode if legacy else g.mav.mission_request_int_encode
            self.send(encode(*VEHICLE, seq, mission_type))
            m = self.take_one()
            assert m.get_type() == ("MISSION_ITEM" if legacy else "MISSION_ITEM_INT")
            assert (m.target_system, m.target_component, m.mission_type, m.seq) == (*GCS, mission_type, seq)
            msgs.append(m)
        assert self.server.downloading
        self.send(g.mav.mission_ack_encode(*VEHICLE, mi.ACCEPTED, mission_type))
        assert self.take() == []
        assert not self.server.downloading
        return msgs


def e7(deg: float) -> int:
    return round(deg * 1e7)


def mission_5(dialect: str = "px4") -> list[MissionItem]:
    """Five items; NaN yaw where the dialect takes it (ArduPilot: not for LOITER_TIME)."""
    lat, lon = HOME.lat_deg, HOME.lon_deg
    loiter_yaw = 0.0 if dialect == "ardupilot" else math.nan
    rel, amsl = mi.FRAME_GLOBAL_RELATIVE_ALT_INT, mi.FRAME_GLOBAL_INT
    north, east = e7(lat + 0.0005), e7(lon + 0.0007)
    return [
        MissionItem(0, rel, mi.NAV_TAKEOFF, current=1, param4=math.nan, x=e7(lat), y=e7(lon), z=10),
        MissionItem(1, rel, mi.NAV_WAYPOINT, param1=2.5, param2=1.0, param4=90.0, x=north, y=e7(lon), z=15.5),
        MissionItem(2, mi.FRAME_MISSION, mi.DO_CHANGE_SPEED, param1=1, param2=4.0, param3=-1),
        MissionItem(3, amsl, mi.NAV_LOITER_TIME, param1=5.0, param4=loiter_yaw, x=north, y=east, z=505.25),
        MissionItem(4, rel, mi.NAV_LAND, param4=math.nan, x=e7(lat), y=east, z=0),
    ]


def key(item: MissionItem) -> tuple:
    """Every field, with NaN comparable to NaN."""
    return tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in _fields(item))


def _fields(item: MissionItem) -> tuple:
    return tuple(getattr(item, f) for f in item.__dataclass_fields__)


def f32(x: float) -> float:
    return struct.unpack("f", struct.pack("f", x))[0]


# ---------------------------------------------------------------------- upload / download
def test_upload_then_download_returns_every_field():
    h = Harness()
    items = mission_5()
    ack, requests = h.upload(items)
    assert ack.type == mi.ACCEPTED and ack.mission_type == 0
    assert (ack.target_system, ack.target_component) == GCS
    assert [r.seq for r in requests] == [0, 1, 2, 3, 4]
    assert all(r.get_type() == "MISSION_REQUEST_INT" for r in requests)
    assert h.said("Mission uploaded: 5 items")
    assert h.store.version(0) == 1 and h.store.current_seq == 0
    assert [key(i) for i in h.store.items(0)] == [key(i) for i in items]

    down = h.download()
    assert [key(MissionItem.from_item_int(m)) for m in down] == [key(i) for i in items]
    assert [m.current for m in down] == [1, 0, 0, 0, 0]


def test_legacy_mission_item_upload_and_mission_request_download():
    h = Harness()
    items = mission_5()
    # A legacy GCS sends float degrees: what arrives is the float32 of each coordinate.
    ack, requests = h.upload(items, legacy=True)
    assert ack.type == mi.ACCEPTED
    # The first request is MISSION_REQUEST_INT; after a legacy item the vehicle asks in kind.
    assert [r.get_type() for r in requests] == ["MISSION_REQUEST_INT"] + ["MISSION_REQUEST"] * 4
    stored = h.store.items(0)
    for sent, got in zip(items, stored):
        assert got.x == round(f32(sent.x / 1e7) * 1e7) and got.y == round(f32(sent.y / 1e7) * 1e7)
        assert abs(got.x - sent.x) <= 20 and abs(got.y - sent.y) <= 20  # float32 degrees: ~0.2 m
        assert (got.command, got.frame, got.z) == (sent.command, sent.frame, f32(sent.z))

    down = h.download(legacy=True)
    for sent, m in zip(items, down):
        assert m.x == f32(sent.x / 1e7) and m.y == f32(sent.y / 1e7)  # the same float32 back
        assert (m.command, m.frame, m.param1, m.param2) == (
            sent.command,
            sent.frame,
            sent.param1,
            sent.param2,
        )


def test_local_frame_scaling_of_legacy_items():
    gmav = new_mavlink(*GCS)
    item = MissionItem(0, mi.FRAME_LOCAL_NED, mi.NAV_WAYPOINT, x=15000, y=-25000, z=-3.0)
    legacy = item.to_item(gmav, *VEHICLE)
    assert (legacy.x, legacy.y) == (1.5, -2.5)  # metres; MISSION_ITEM_INT carries metres * 1e4
    assert MissionItem.from_item(legacy) == item
    assert validate([item], 0)[0] == mi.UNSUPPORTED_FRAME


def test_unsupported_command_is_refused_and_the_previous_mission_kept():
    h = Harness()
    h.upload(mission_5())
    before = [key(i) for i in h.store.items(0)]
    bad = mission_5()
    bad[4] = MissionItem(4, mi.FRAME_MISSION, 2000)
    ack, requests = h.upload(bad)
    assert ack.type == mi.UNSUPPORTED
    assert len(requests) == 5
    assert h.said("item 4: command 2000 (IMAGE_START_CAPTURE) is not supported")
    assert h.texts[-1][0] == 3
    assert [key(i) for i in h.store.items(0)] == before and h.store.version(0) == 1
    assert [key(MissionItem.from_item_int(m)) for m in h.download()] == before


def test_whole_list_validation_runs_after_the_last_item():
    h = Harness()
    items = [
        MissionItem(0, mi.FRAME_MISSION, mi.DO_JUMP, param1=5, param2=1),  # jumps past the end
        MissionItem(1, mi.FRAME_GLOBAL_RELATIVE_ALT, mi.NAV_WAYPOINT, x=e7(47.4), y=e7(8.5), z=10),
    ]
    ack, requests = h.upload(items)
    assert ack.type == mi.INVALID_PARAM1 and len(requests) == 2
    assert h.said("item 0: DO_JUMP target param1 5") and h.store.count(0) == 0


def test_stalled_upload_rerequests_five_times_then_aborts_keeping_the_old_mission():
    h = Harness()
    h.upload(mission_5())
    items = mission_5()[:3]
    h.send(h.gcs.mav.mission_count_encode(*VEHICLE, 3, 0))
    assert h.take_one().seq == 0
    h.send(items[0].to_item_int(h.gcs.mav, *VEHICLE))
    assert h.take_one().seq == 1
    assert h.server.uploading
    t0 = h.clock.t
    h.clock.t = t0 + 0.49
    h.server.tick()
    assert h.take() == []
    for k in range(1, 6):
        h.clock.t = t0 + 0.5 * k + 0.001
        h.server.tick()
        h.server.tick()  # twice in the same instant: one re-request only
        m = h.take_one()
        assert (m.get_type(), m.seq, m.mission_type) == ("MISSION_REQUEST_INT", 1, 0)
        assert (m.target_system, m.target_component) == GCS
    h.clock.t = t0 + 3.002
    h.server.tick()
    ack = h.take_one()
    assert (ack.get_type(), ack.type) == ("MISSION_ACK", mi.OPERATION_CANCELLED)
    assert not h.server.uploading
    assert h.said("timed out waiting for item 1 of 3")
    assert [key(i) for i in h.store.items(0)] == [key(i) for i in mission_5()]
    h.clock.t += 10
    h.server.tick()
    assert h.take() == []
    # A late item is refused: there is no upload any more.
    h.send(items[1].to_item_int(h.gcs.mav, *VEHICLE))
    assert h.take_one().type == mi.ERROR


def test_an_answered_request_resets_the_retry_count():
    h = Harness()
    items = mission_5()
    h.send(h.gcs.mav.mission_count_encode(*VEHICLE, 5, 0))
    h.take()
    for seq in range(5):
        for _ in range(4):  # four re-requests of each item, under the limit of five
            h.clock.t += 0.6
            h.server.tick()
            assert h.take_one().seq == seq
        h.send(items[seq].to_item_int(h.gcs.mav, *VEHICLE))
        answer = h.take_one()
        assert answer.get_type() == ("MISSION_ACK" if seq == 4 else "MISSION_REQUEST_INT")
    assert answer.type == mi.ACCEPTED and h.store.count(0) == 5


def test_count_zero_clears():
    h = Harness()
    h.upload(mission_5())
    h.send(h.gcs.mav.mission_count_encode(*VEHICLE, 0, 0))
    ack = h.take_one()
    assert (ack.get_type(), ack.type, ack.mission_type) == ("MISSION_ACK", mi.ACCEPTED, 0)
    assert h.store.count(0) == 0 and h.store.version(0) == 2
    assert h.download() == []
    assert h.said("Mission cleared")


def test_clear_all_by_type_and_for_all_types():
    h = Harness()
    h.upload(mission_5())
    h.upload(rally_2(), mission_type=2)
    h.send(h.gcs.mav.mission_clear_all_encode(*VEHICLE, 2))
    assert h.take_one().type == mi.ACCEPTED
    assert h.store.count(2) == 0 and h.store.count(0) == 5
    h.send(h.gcs.mav.mission_clear_all_encode(*VEHICLE, mi.ALL_TYPES))
    ack = h.take_one()
    assert (ack.type, ack.mission_type) == (mi.ACCEPTED, mi.ALL_TYPES)
    assert h.store.count(0) == 0


def test_too_many_items_is_no_space():
    h = Harness()
    h.send(h.gcs.mav.mission_count_encode(*VEHICLE, 501, 0))
    assert h.take_one().type == mi.NO_SPACE
    assert not h.server.uploading and h.said("501 items exceed the capacity of 500")


# ---------------------------------------------------------------------- fence and rally
def fence_5() -> list[MissionItem]:
    """A 4-vertex inclusion square of +-0.001 deg about home, and a 15 m exclusion circle."""
    lat, lon, d = HOME.lat_deg, HOME.lon_deg, 0.001
    corners = [(lat - d, lon - d), (lat - d, lon + d), (lat + d, lon + d), (lat + d, lon - d)]
    vertex = mi.FENCE_POLYGON_VERTEX_INCLUSION
    items = [
        MissionItem(k, mi.FRAME_GLOBAL_INT, vertex, param1=4, x=e7(a), y=e7(b), mission_type=1)
        for k, (a, b) in enumerate(corners)
    ]
    circle = mi.FENCE_CIRCLE_EXCLUSION
    centre = dict(x=e7(lat + 0.0005), y=e7(lon))
    items.append(MissionItem(4, mi.FRAME_GLOBAL_INT, circle, param1=15.0, **centre, mission_type=1))
    return items


def rally_2() -> list[MissionItem]:
    lat, lon = HOME.lat_deg, HOME.lon_deg
    rel, amsl, rally = mi.FRAME_GLOBAL_RELATIVE_ALT_INT, mi.FRAME_GLOBAL_INT, mi.NAV_RALLY_POINT
    return [
        MissionItem(0, rel, rally, x=e7(lat + 0.0008), y=e7(lon), z=20, mission_type=2),
        MissionItem(1, amsl, rally, x=e7(lat), y=e7(lon + 0.0008), z=510, mission_type=2),
    ]


def test_fence_and_rally_upload_and_download_by_mission_type():
    h = Harness()
    ack, _ = h.upload(fence_5(), mission_type=1)
    assert (ack.type, ack.mission_type) == (mi.ACCEPTED, 1) and h.said("Fence uploaded: 5 items")
    ack, _ = h.upload(rally_2(), mission_type=2)
    assert (ack.type, ack.mission_type) == (mi.ACCEPTED, 2) and h.said("Rally points uploaded: 2 items")
    h.upload(mission_5())
    assert h.store.count(0) == 5 and h.store.version(1) == 1 and h.store.version(2) == 1

    fence = [MissionItem.from_item_int(m) for m in h.download(1)]
    assert [key(i) for i in fence] == [key(i) for i in fence_5()]
    assert all(m.current == 0 for m in h.download(1))
    rally = [MissionItem.from_item_int(m) for m in h.download(2)]
    assert [key(i) for i in rally] == [key(i) for i in rally_2()]
    assert [key(MissionItem.from_item_int(m)) for m in h.download(0)] == [key(i) for i in mission_5()]

    gf = Geofence.from_items(h.store.items(1), HOME)
    assert gf.breach((0, 0, -10)) is None
    assert gf.breach((55.6, 0, -10)) == "inside exclusion circle 1"


def test_bad_fence_polygon_is_invalid():
    h = Harness()
    short = fence_5()[:3] + fence_5()[4:]  # a 4-vertex polygon with 3 vertices, then a circle
    ack, _ = h.upload([MissionItem(k, *_fields(i)[1:]) for k, i in enumerate(short)], mission_type=1)
    assert ack.type == mi.INVALID and h.said("item 3: vertex 4 of the 4-vertex")
    exclusion = mi.FENCE_POLYGON_VERTEX_EXCLUSION
    two = [
        MissionItem(
            k, mi.FRAME_GLOBAL_INT, exclusion, param1=2, x=e7(47.4), y=e7(8.5 + k * 1e-3), mission_type=1
        )
        for k in range(2)
    ]
    ack, requests = h.upload(two, mission_type=1)
    assert ack.type == mi.INVALID and len(requests) == 1  # refused at its first vertex
    assert h.said("at least 3 vertices")
    assert h.store.count(1) == 0


def test_mission_items_in_a_fence_upload_are_refused():
    h = Harness()
    wrong = [
        MissionItem(0, mi.FRAME_GLOBAL_INT, mi.NAV_WAYPOINT, x=e7(47.4), y=e7(8.5), z=500, mission_type=1)
    ]
    ack, _ = h.upload(wrong, mission_type=1)
    assert ack.type == mi.UNSUPPORTED and h.said("does not belong in a fence list")


# ---------------------------------------------------------------------- refusals
def test_out_of_range_download_seq_is_invalid_sequence():
    h = Harness()
    h.upload(mission_5())
    h.send(h.gcs.mav.mission_request_int_encode(*VEHICLE, 5, 0))
    ack = h.take_one()
    assert (ack.get_type(), ack.type, ack.mission_type) == ("MISSION_ACK", mi.INVALID_SEQUENCE, 0)
    assert h.said("item 5 requested, the mission has 5 items")
    h.send(h.gcs.mav.mission_request_encode(*VEHICLE, 0, 2))  # empty rally list
    assert h.take_one().type == mi.INVALID_SEQUENCE


def test_unknown_mission_type_is_unsupported():
    h = Harness()
    for msg in (
        h.gcs.mav.mission_request_list_encode(*VEHICLE, 7),
        h.gcs.mav.mission_count_encode(*VEHICLE, 3, 7),
        h.gcs.mav.mission_request_int_encode(*VEHICLE, 0, 7),
        h.gcs.mav.mission_clear_all_encode(*VEHICLE, 7),
    ):
        assert h.send(msg)
        ack = h.take_one()
        assert (ack.get_type(), ack.type, ack.mission_type) == ("MISSION_ACK", mi.UNSUPPORTED, 7)
    assert not h.server.uploading and h.said("mission_type 7 is not supported")


def test_duplicate_of_the_previous_item_rerequests_the_expected_one():
    h = Harness()
    items = mission_5()
    h.send(h.gcs.mav.mission_count_encode(*VEHICLE, 5, 0))
    h.take()
    h.send(items[0].to_item_int(h.gcs.mav, *VEHICLE))
    assert h.take_one().seq == 1
    h.send(items[0].to_item_int(h.gcs.mav, *VEHICLE))  # our request for 1 crossed a resend of 0
    assert h.take_one().seq == 1
    h.send(items[3].to_item_int(h.gcs.mav, *VEHICLE))  # out of order: PX4 ignores it
    assert h.take() == []
    for it in items[1:]:
        h.send(it.to_item_int(h.gcs.mav, *VEHICLE))
    assert h.take()[-1].type == mi.ACCEPTED
    assert [key(i) for i in h.store.items(0)] == [key(i) for i in items]


def test_lost_final_ack_is_sent_again_for_a_resent_last_item():
    h = Harness()
    items = mission_5()
    h.upload(items)
    h.send(items[4].to_item_int(h.gcs.mav, *VEHICLE))
    assert h.take_one().type == mi.ACCEPTED
    assert h.store.version(0) == 1


@pytest.mark.parametrize("dialect, refusal", [("px4", mi.ERROR), ("ardupilot", mi.DENIED)])
def test_another_system_is_refused_during_an_upload(dialect, refusal):
    h = Harness(dialect)
    other = Gcs(250, 190)
    items = mission_5(dialect)
    h.send(h.gcs.mav.mission_count_encode(*VEHICLE, 5, 0))
    h.take()
    h.send(other.mav.mission_count_encode(*VEHICLE, 2, 0), other)
    ack = h.take_one(other)
    assert (ack.get_type(), ack.type, ack.target_system) == ("MISSION_ACK", refusal, 250)
    h.send(items[0].to_item_int(other.mav, *VEHICLE), other)
    assert h.take_one(other).type == refusal
    assert h.take() == []  # the uploader hears nothing of it
    assert h.said("busy with an upload from 245/190")
    for it in items:
        h.send(it.to_item_int(h.gcs.mav, *VEHICLE))
    assert h.take()[-1].type == mi.ACCEPTED and h.store.count(0) == 5


def test_a_new_count_from_the_uploader_restarts_the_upload():
    h = Harness()
    items = mission_5()
    h.send(h.gcs.mav.mission_count_encode(*VEHICLE, 5, 0))
    h.take()
    h.send(items[0].to_item_int(h.gcs.mav, *VEHICLE))
    h.take()
    ack, requests = h.upload(items[:2])
    assert ack.type == mi.ACCEPTED and [r.seq for r in requests] == [0, 1]
    assert h.store.count(0) == 2


def test_download_of_a_list_being_uploaded_is_denied():
    h = Harness()
    h.send(h.gcs.mav.mission_count_encode(*VEHICLE, 5, 1))
    h.take()
    other = Gcs(250, 190)
    h.send(other.mav.mission_request_list_encode(*VEHICLE, 1), other)
    assert h.take_one(other).type == mi.DENIED
    h.send(other.mav.mission_request_list_encode(*VEHICLE, 0), other)  # another type is fine
    assert h.take_one(other).get_type() == "MISSION_COUNT"


def test_gcs_cancelling_an_upload_keeps_the_old_mission():
    h = Harness()
    h.upload(mission_5())
    h.send(h.gcs.mav.mission_count_encode(*VEHICLE, 3, 0))
    h.take()
    h.send(h.gcs.mav.mission_ack_encode(*VEHICLE, mi.OPERATION_CANCELLED, 0))
    assert not h.server.uploading and h.store.count(0) == 5 and h.take() == []


def test_messages_for_other_systems_and_other_types():
    h = Harness()
    assert not h.server.handle(new_mavlink(*GCS).heartbeat_encode(6, 8, 0, 0, 0), h.gcs.reply)
    assert h.send(h.gcs.mav.mission_request_list_encode(7, 1, 0))  # for system 7: consumed, silent
    assert h.take() == []


# ---------------------------------------------------------------------- current item
def test_mission_set_current_and_mission_current():
    h = Harness()
    h.upload(mission_5())
    h.send(h.gcs.mav.mission_set_current_encode(*VEHICLE, 3))
    cur = h.take_one()
    assert (cur.get_type(), cur.seq, cur.total, cur.mission_state) == ("MISSION_CURRENT", 3, 5, 2)
    assert h.store.current_seq == 3
    assert [m.current for m in h.download()] == [0, 0, 0, 1, 0]
    h.send(h.gcs.mav.mission_set_current_encode(*VEHICLE, 9))
    assert h.take() == [] and h.store.current_seq == 3
    assert h.texts[-1] == (3, "MISSION_SET_CURRENT rejected: item 9 is not in the mission (5 items)")

    msg = h.server.mission_current_msg(mission_state=3, mission_mode=1)
    assert (msg.seq, msg.total, msg.mission_state, msg.mission_mode) == (3, 5, 3, 1)
    reached = h.server.item_reached_msg(2)
    assert (reached.get_type(), reached.seq) == ("MISSION_ITEM_REACHED", 2)
    h.store.clear(0)
    empty = h.server.mission_current_msg()
    assert (empty.seq, empty.total, empty.mission_state) == (0, 65535, 0)


# ---------------------------------------------------------------------- ArduPilot
def test_ardupilot_keeps_home_at_seq_0():
    h = Harness("ardupilot")
    h.store.set_home(HOME)
    items = mission_5("ardupilot")
    items[0] = MissionItem(0, mi.FRAME_GLOBAL, mi.NAV_WAYPOINT)  # the GCS's home placeholder
    ack, _ = h.upload(items)
    assert ack.type == mi.ACCEPTED
    assert h.store.current_seq == 1 and h.store.first_seq == 1 and h.store.flyable_count == 4
    down = [MissionItem.from_item_int(m) for m in h.download()]
    home = down[0]
    assert (home.command, home.frame, home.x, home.y, home.z) == (
        mi.NAV_WAYPOINT,
        mi.FRAME_GLOBAL,
        e7(HOME.lat_deg),
        e7(HOME.lon_deg),
        HOME.alt_m,
    )
    assert home.params == (0, 0, 0, 0)
    assert [i.current for i in down] == [0, 1, 0, 0, 0]  # the mission starts at 1
    assert [key(replace(i, current=0)) for i in down[1:]] == [key(i) for i in items[1:]]
    # Home read at download time: a new home shows up at seq 0.
    h.store.set_home(GeoPoint(47.4, 8.55, 500.0))
    assert h.download()[0].x == e7(47.4)
    cur = h.server.mission_current_msg()
    assert (cur.seq, cur.total, cur.mission_state) == (1, 4, 2)  # total excludes home
    assert h.store.set_current(0) and h.store.current_seq == 1  # home is never flown
    h.store.clear(0)
    assert h.server.mission_current_msg().mission_state == 1  # NO_MISSION
    h.send(h.gcs.mav.mission_request_int_encode(*VEHICLE, 0, 0))  # home can always be read
    assert h.take_one().x == e7(47.4)


def test_ardupilot_refuses_nan_params_px4_accepts_them_as_defaults():
    wp = MissionItem(
        0, mi.FRAME_GLOBAL_RELATIVE_ALT, mi.NAV_WAYPOINT, param1=math.nan, x=e7(47.4), y=e7(8.5), z=5
    )
    assert validate([wp], 0, "px4") is None
    assert validate([wp], 0, "ardupilot")[0] == mi.INVALID_PARAM1
    yaw_nan = MissionItem(
        0, mi.FRAME_GLOBAL_RELATIVE_ALT, mi.NAV_WAYPOINT, param4=math.nan, x=e7(47.4), y=e7(8.5)
    )
    assert validate([yaw_nan], 0, "ardupilot") is None


# ---------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "item, code, fragment",
    [
        (MissionItem(0, 5, 16, x=910_000_000, y=0, z=5), mi.INVALID_PARAM5_X, "latitude"),
        (MissionItem(0, 5, 16, x=0, y=-1_800_000_001, z=5), mi.INVALID_PARAM6_Y, "longitude"),
        (MissionItem(0, 6, 16, x=e7(47.4), y=e7(8.5), z=math.nan), mi.INVALID_PARAM7, "altitude z"),
        (MissionItem(0, 10, 16, x=e7(47.4), y=e7(8.5), z=5), mi.UNSUPPORTED_FRAME, "frame 10"),
        (MissionItem(0, 2, 177, param1=math.nan, param2=1), mi.INVALID_PARAM1, "param1 is NaN"),
        (MissionItem(0, 2, 178, param2=math.inf), mi.INVALID_PARAM2, "param2 is infinite"),
        (MissionItem(0, 6, 16, param1=-1, x=e7(47.4), y=e7(8.5)), mi.INVALID_PARAM1, "hold time"),
        (
            MissionItem(0, 2, 2000),
            mi.UNSUPPORTED,
            "item 0: command 2000 (IMAGE_START_CAPTURE) is not supported",
        ),
        (MissionItem(0, 2, 16, mission_type=1), mi.ERROR, "mission_type 1"),
    ],
)
def test_validate_names_item_and_field(item, code, fragment):
    problem = validate([item], 0)
    assert problem is not None and problem[0] == code and fragment in problem[1], problem


def test_validate_accepts_do_items_in_any_frame_and_checks_sequence_and_capacity():
    for frame in (0, 2, 3, 6):
        assert validate([MissionItem(0, frame, mi.DO_CHANGE_SPEED, param1=1, param2=5, param3=-1)], 0) is None
    assert validate([MissionItem(0, 0, mi.NAV_RETURN_TO_LAUNCH, z=math.nan)], 0) is None
    assert validate([MissionItem(1, 2, mi.DO_CHANGE_SPEED, param2=5)], 0)[0] == mi.INVALID_SEQUENCE
    many = [MissionItem(k, 2, mi.DO_CHANGE_SPEED, param2=5) for k in range(501)]
    assert validate(many, 0)[0] == mi.NO_SPACE
    assert validate(many[:500], 0) is None
    jump = [
        MissionItem(0, 2, mi.DO_CHANGE_SPEED, param2=5),
        MissionItem(1, 2, mi.DO_JUMP, param1=0, param2=-1),
    ]
    assert validate(jump, 0, "px4") is None
    assert validate(jump, 0, "ardupilot")[0] == mi.INVALID_PARAM1  # ArduPilot cannot jump to home


def test_ardupilot_answers_an_out_of_order_item_with_invalid_sequence():
    h = Harness("ardupilot")
    items = mission_5("ardupilot")
    h.send(h.gcs.mav.mission_count_encode(*VEHICLE, 5, 0))
    h.take()
    h.send(items[2].to_item_int(h.gcs.mav, *VEHICLE))
    ack = h.take_one()
    assert (ack.get_type(), ack.type) == ("MISSION_ACK", mi.INVALID_SEQUENCE)
    assert h.server.uploading and h.said("item 2 ignored: expected item 0")
    for it in items:
        h.send(it.to_item_int(h.gcs.mav, *VEHICLE))
    assert h.take()[-1].type == mi.ACCEPTED
