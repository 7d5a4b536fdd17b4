"""The vehicle's side of the MAVLink mission protocol (https://mavlink.io/en/services/mission.html).

Mission types 0 (mission), 1 (fence) and 2 (rally), MISSION_ITEM_INT and the legacy float
MISSION_ITEM both ways. Pure logic: `handle(msg, reply)` acts on one decoded message (`reply`
sends to its sender), `tick()` runs the upload timeout on `now_s` (wall-clock monotonic in the
vehicle: protocol timeouts are network timeouts, not simulated time).

Upload: MISSION_COUNT -> MISSION_REQUEST_INT seq 0 -> MISSION_ITEM(_INT) -> ... -> MISSION_ACK.
Each item is checked as it arrives (a bad one ends the upload at once with its error, as PX4
and ArduPilot do), the whole list after the last one; only then does it replace the stored
list, so a failed or abandoned upload loses nothing. Requests and the final ACK go to the
uploader's address (the `reply` of its MISSION_COUNT). A request unanswered for 0.5 s is sent
again, 5 times at most; then the upload is abandoned with a STATUSTEXT and a MISSION_ACK
OPERATION_CANCELLED (as ArduPilot sends). Download: MISSION_REQUEST_LIST -> MISSION_COUNT,
MISSION_REQUEST(_INT) -> MISSION_ITEM(_INT), the GCS's MISSION_ACK ends it. Every refusal
also says why in a STATUSTEXT.

Choices and dialect differences (from PX4's MavlinkMissionManager and ArduPilot's
MissionItemProtocol):
- A MISSION_COUNT or item from another system during an upload is refused: PX4 answers
  MAV_MISSION_ERROR, ArduPilot MAV_MISSION_DENIED; the upload goes on. A new MISSION_COUNT
  from the uploader restarts the upload (ArduPilot; PX4 only re-requests item 0).
- A duplicate of the previous item re-requests the expected one; an item from further away
  is ignored on PX4 (the retry timer asks again) and answered MAV_MISSION_INVALID_SEQUENCE on
  ArduPilot, which also goes on (a STATUSTEXT warning either way).
- After a legacy MISSION_ITEM the vehicle asks with legacy MISSION_REQUEST, and a
  MISSION_ACK UNSUPPORTED from the uploader toggles the request form (both as PX4).
- Downloads are not tied to a MISSION_REQUEST_LIST; a request out of range gets MISSION_ACK
  MAV_MISSION_INVALID_SEQUENCE (the autopilots answer MAV_MISSION_ERROR there). A download of
  a list that is being uploaded is denied (ArduPilot).
- ArduPilot: mission item 0 is home (see mission_store); downloaded items carry
  autocontinue 1; MISSION_CURRENT.total excludes home.
- MISSION_CURRENT.total is UINT16_MAX for no mission on PX4 (the message's definition), 0 on
  ArduPilot; mission_state NO_MISSION is ArduPilot's, PX4 says UNKNOWN then.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

from mavproto import fastcodec
from sitl.autopilot.mission_items import (
    ACCEPTED,
    ALL_TYPES,
    DENIED,
    ERROR,
    FENCE,
    INVALID_SEQUENCE,
    MISSION,
    MISSION_TYPES,
    NO_SPACE,
    OPERATION_CANCELLED,
    RALLY,
    UNSUPPORTED,
    MissionItem,
    validate,
    validate_item,
)
from sitl.autopilot.mission_store import MissionStore

Reply = Callable[[bytes], None]
Partner = tuple[int, int]

SEV_ERROR, SEV_WARNING, SEV_INFO = 3, 4, 6
UINT16_MAX = 65535
MAV_COMP_ID_MISSIONPLANNER = 190
# MISSION_STATE
MISSION_STATE_UNKNOWN = 0
MISSION_STATE_NO_MISSION = 1
MISSION_STATE_NOT_STARTED = 2
MISSION_STATE_ACTIVE = 3
MISSION_STATE_PAUSED = 4
MISSION_STATE_COMPLETE = 5

_TITLE = {MISSION: "Mission", FENCE: "Fence", RALLY: "Rally points"}
_NOUN = {MISSION: "mission", FENCE: "fence", RALLY: "rally points"}


@dataclass
class _Upload:
    mission_type: int
    count: int
    partner: Partner
    reply: Reply
    items: list[MissionItem] = field(default_factory=list)
    int_mode: bool = True
    last_request_s: float = 0.0
    retries: int = 0

    @property
    def expected(self) -> int:
        return len(self.items)


@dataclass(frozen=True)
class _Finished:
    """The last upload's outcome: a GCS that missed our final ACK resends its last item."""

    partner: Partner
    mission_type: int
    last_seq: int
    result: int


@dataclass(frozen=True)
class _Download:
    partner: Partner
    mission_type: int
    count: int


def _partner_name(p: Partner) -> str:
    return f"{p[0]}/{p[1]}"


class MissionServer:
    RETRY_TIMEOUT_S = 0.5
    MAX_RETRIES = 5

    def __init__(
        self,
        mav,
        store: MissionStore,
        say: Callable[[int, str], None],
        now_s: Callable[[], float],
        dialect: str = "px4",
        validate: Callable[[list[MissionItem], int, str], tuple[int, str] | None] = validate,
        validate_item: Callable[[MissionItem, int, str], tuple[int, str] | None] = validate_item,
    ) -> None:
        self.mav = mav
        self.store = store
        self.say = say
        self.now_s = now_s
        self.dialect = dialect
        self._validate = validate
        self._validate_item = validate_item
        self.compid = mav.srcComponent
        self._upload: _Upload | None = None
        self._finished: _Finished | None = None
        self._download: _Download | None = None
        self._dispatch = {
            "MISSION_REQUEST_LIST": self._request_list,
            "MISSION_REQUEST_INT": self._request_int,
            "MISSION_REQUEST": self._request_legacy,
            "MISSION_ACK": self._ack_from_gcs,
            "MISSION_COUNT": self._count,
            "MISSION_ITEM_INT": self._item_int,
            "MISSION_ITEM": self._item_legacy,
            "MISSION_CLEAR_ALL": self._clear_all,
            "MISSION_SET_CURRENT": self._set_current,
        }

    @property
    def sysid(self) -> int:
        return self.mav.srcSystem  # the vehicle's id, SYSID_THISMAV changes included

    # ------------------------------------------------------------------ entry
    def handle(self, msg, reply: Reply) -> bool:
        """Act on one mission-protocol message. True if it was one (even if not for us)."""
        fn = self._dispatch.get(msg.get_type())
        if fn is None:
            return False
        if getattr(msg, "target_system", 0) not in (0, self.sysid):
            return True
        if getattr(msg, "target_component", 0) not in (0, self.compid, MAV_COMP_ID_MISSIONPLANNER):
            return True
        fn(msg, reply)
        return True

    @property
    def uploading(self) -> bool:
        return self._upload is not None

    @property
    def downloading(self) -> bool:
        return self._download is not None

    def tick(self) -> None:
        """Call every ~10 ms: re-requests a late item, abandons an upload that stays silent."""
        up = self._upload
        if up is None or self.now_s() - up.last_request_s < self.RETRY_TIMEOUT_S:
            return
        if up.retries >= self.MAX_RETRIES:
            self._upload = None
            self._send_ack(up.reply, up.partner, OPERATION_CANCELLED, up.mission_type)
            self.say(
                SEV_ERROR,
                f"{_TITLE[up.mission_type]} upload timed out waiting for item {up.expected} of {up.count}; "
                f"the previous {_NOUN[up.mission_type]} is kept",
            )
            return
        up.retries += 1
        self._send_request(up)

    # ------------------------------------------------------------------ messages to the vehicle's peers
    def mission_current_msg(self, mission_state: int | None = None, mission_mode: int = 0):
        """MISSION_CURRENT (encoded, not packed): seq = the item AUTO flies next.

        `mission_state` is a MISSION_STATE the autopilot knows (ACTIVE, PAUSED, COMPLETE); by
        default NOT_STARTED with a mission, else NO_MISSION (ArduPilot) / UNKNOWN (PX4).
        `mission_mode` is 1 while the vehicle is in a mode that flies the mission (AUTO).
        """
        n = self.store.count(MISSION)
        if self.store.home_at_seq0:
            total = max(0, n - 1)
            present = n > 1
            empty_state = MISSION_STATE_NO_MISSION
        else:
            total = n if n > 0 else UINT16_MAX
            present = n > 0
            empty_state = MISSION_STATE_UNKNOWN
        if mission_state is None:
            mission_state = MISSION_STATE_NOT_STARTED if present else empty_state
        return self.mav.mission_current_encode(self.store.current_seq, total, mission_state, mission_mode)

    def item_reached_msg(self, seq: int):
        """MISSION_ITEM_REACHED (encoded, not packed)."""
        return self.mav.mission_item_reached_encode(seq)

    # ------------------------------------------------------------------ helpers
    def _send(self, reply: Reply, msg) -> None:
        reply(fastcodec.pack(self.mav, msg))

    def _send_ack(self, reply: Reply, to: Partner, result: int, mission_type: int) -> None:
        self._send(reply, self.mav.mission_ack_encode(to[0], to[1], result, mission_type))

    def _send_request(self, up: _Upload) -> None:
        encode = self.mav.mission_request_int_encode if up.int_mode else self.mav.mission_request_encode
        self._send(up.reply, encode(up.partner[0], up.partner[1], up.expected, up.mission_type))
        up.last_request_s = self.now_s()

    def _busy_result(self) -> int:
        return DENIED if self.dialect == "ardupilot" else ERROR

    def _type_supported(self, msg, reply: Reply, partner: Partner, allow_all: bool = False) -> bool:
        mt = getattr(msg, "mission_type", MISSION)
        if mt in MISSION_TYPES or (allow_all and mt == ALL_TYPES):
            return True
        self._send_ack(reply, partner, UNSUPPORTED, mt)
        self.say(
            SEV_ERROR,
            f"{msg.get_type()} refused: mission_type {mt} is not supported (0 mission, 1 fence, 2 rally)",
        )
        return False

    @staticmethod
    def _partner(msg) -> Partner:
        return (msg.get_srcSystem(), msg.get_srcComponent())

    # ------------------------------------------------------------------ download
    def _upload_blocks(self, mission_type: int, what: str, reply: Reply, partner: Partner) -> bool:
        up = self._upload
        if up is None or up.mission_type != mission_type:
            return False
        self._send_ack(reply, partner, DENIED, mission_type)
        self.say(SEV_WARNING, f"{what} denied: the {_NOUN[mission_type]} is being uploaded")
        return True

    def _request_list(self, msg, reply: Reply) -> None:
        partner = self._partner(msg)
        if not self._type_supported(msg, reply, partner):
            return
        mt = msg.mission_type
        if self._upload_blocks(mt, f"{_TITLE[mt]} download", reply, partner):
            return
        count = self.store.count(mt)
        self._send(reply, self.mav.mission_count_encode(partner[0], partner[1], count, mt))
        self._download = _Download(partner, mt, count)

    def _request_int(self, msg, reply: Reply) -> None:
        self._send_item(msg, reply, int_mode=True)

    def _request_legacy(self, msg, reply: Reply) -> None:
        self._send_item(msg, reply, int_mode=False)

    def _send_item(self, msg, reply: Reply, int_mode: bool) -> None:
        partner = self._partner(msg)
        if not self._type_supported(msg, reply, partner):
            return
        mt, seq = msg.mission_type, msg.seq
        if self._upload_blocks(mt, f"{_TITLE[mt]} download", reply, partner):
            return
        item = self.store.item(mt, seq)
        if item is None:
            self._send_ack(reply, partner, INVALID_SEQUENCE, mt)
            n = self.store.count(mt)
            self.say(
                SEV_ERROR,
                f"{_TITLE[mt]} download: item {seq} requested, the {_NOUN[mt]} has {n} item"
                f"{'' if n == 1 else 's'}",
            )
            return
        current = int(seq == self.store.current_seq) if mt == MISSION else 0
        if self.dialect == "ardupilot" and item.autocontinue != 1:
            item = _with_autocontinue(item)
        encode = item.to_item_int if int_mode else item.to_item
        self._send(reply, encode(self.mav, partner[0], partner[1], current=current))

    def _ack_from_gcs(self, msg, reply: Reply) -> None:
        partner = self._partner(msg)
        mt = getattr(msg, "mission_type", MISSION)
        up = self._upload
        if up is not None and partner == up.partner and mt == up.mission_type:
            if msg.type == UNSUPPORTED:  # the uploader does not know this request form
                up.int_mode = not up.int_mode
                self._send_request(up)
            elif msg.type == OPERATION_CANCELLED:
                self._upload = None
                self.say(
                    SEV_INFO,
                    f"{_TITLE[mt]} upload cancelled by {_partner_name(partner)}; "
                    f"the previous {_NOUN[mt]} is kept",
                )
            return
        down = self._download
        if down is not None and down.partner == partner and down.mission_type == mt:
            self._download = None

    # ------------------------------------------------------------------ upload
    def _count(self, msg, reply: Reply) -> None:
        partner = self._partner(msg)
        if not self._type_supported(msg, reply, partner):
            return
        mt, count = msg.mission_type, msg.count
        up = self._upload
        if up is not None:
            if up.partner != partner:
                self._send_ack(reply, partner, self._busy_result(), mt)
                self.say(
                    SEV_WARNING,
                    f"{_TITLE[mt]} upload from {_partner_name(partner)} refused: busy with an upload "
                    f"from {_partner_name(up.partner)}",
                )
                return
            self._upload = None  # the uploader starts over
        self._finished = None
        if count > self.store.capacity:
            self._send_ack(reply, partner, NO_SPACE, mt)
            self.say(
                SEV_ERROR,
                f"{_TITLE[mt]} upload refused: {count} items exceed the capacity of {self.store.capacity}",
            )
            return
        if count == 0:
            self.store.clear(mt)
            self._send_ack(reply, partner, ACCEPTED, mt)
            self.say(SEV_INFO, f"{_TITLE[mt]} cleared")
            return
        up = _Upload(mission_type=mt, count=count, partner=partner, reply=reply)
        self._upload = up
        self._send_request(up)

    def _item_int(self, msg, reply: Reply) -> None:
        self._receive_item(msg, reply, legacy=False)

    def _item_legacy(self, msg, reply: Reply) -> None:
        self._receive_item(msg, reply, legacy=True)

    def _receive_item(self, msg, reply: Reply, legacy: bool) -> None:
        partner = self._partner(msg)
        if not self._type_supported(msg, reply, partner):
            return
        mt, seq = msg.mission_type, msg.seq
        up = self._upload
        if up is None:
            done = self._finished
            if done and (done.partner, done.mission_type, done.last_seq) == (partner, mt, seq):
                self._send_ack(reply, partner, done.result, mt)  # our final ACK was lost
                return
            self._send_ack(reply, partner, ERROR, mt)
            self.say(SEV_WARNING, f"{_TITLE[mt]} item {seq} ignored: no upload in progress")
            return
        if partner != up.partner:
            self._send_ack(reply, partner, self._busy_result(), mt)
            self.say(
                SEV_WARNING,
                f"{_TITLE[mt]} item {seq} from {_partner_name(partner)} refused: busy with an upload "
                f"from {_partner_name(up.partner)}",
            )
            return
        if mt != up.mission_type:
            self._fail(
                up,
                seq,
                ERROR,
                f"item {seq} has mission_type {mt} in a mission_type {up.mission_type} upload",
            )
            return
        up.int_mode = not legacy
        if seq != up.expected:
            if seq == up.expected - 1:
                self._send_request(up)  # a duplicate: ask again for the one we need
            else:
                if self.dialect == "ardupilot":
                    self._send_ack(up.reply, partner, INVALID_SEQUENCE, mt)
                self.say(SEV_WARNING, f"{_TITLE[mt]} item {seq} ignored: expected item {up.expected}")
            return
        item = MissionItem.from_item(msg) if legacy else MissionItem.from_item_int(msg)
        problem = self._validate_item(item, mt, self.dialect)
        if problem is not None:
            self._fail(up, seq, *problem)
            return
        up.items.append(item)
        up.retries = 0
        if up.expected < up.count:
            self._send_request(up)
            return
        problem = self._validate(list(up.items), mt, self.dialect)
        if problem is not None:
            self._fail(up, seq, *problem)
            return
        self.store.replace(mt, up.items)
        self._upload = None
        self._finished = _Finished(partner, mt, seq, ACCEPTED)
        self._send_ack(up.reply, partner, ACCEPTED, mt)
        self.say(SEV_INFO, f"{_TITLE[mt]} uploaded: {up.count} item{'' if up.count == 1 else 's'}")

    def _fail(self, up: _Upload, seq: int, result: int, reason: str) -> None:
        self._upload = None
        self._finished = _Finished(up.partner, up.mission_type, seq, result)
        self._send_ack(up.reply, up.partner, result, up.mission_type)
        self.say(
            SEV_ERROR,
            f"{_TITLE[up.mission_type]} upload refused: {reason}; "
            f"the previous {_NOUN[up.mission_type]} is kept",
        )

    # ------------------------------------------------------------------ clear, set current
    def _clear_all(self, msg, reply: Reply) -> None:
        partner = self._partner(msg)
        if not self._type_supported(msg, reply, partner, allow_all=True):
            return
        mt = msg.mission_type
        types = MISSION_TYPES if mt == ALL_TYPES else (mt,)
        what = "Mission, fence and rally points" if mt == ALL_TYPES else _TITLE[mt]
        if self._upload is not None and self._upload.mission_type in types:
            self._send_ack(reply, partner, ERROR, mt)
            self.say(SEV_WARNING, f"{what} clear refused: an upload is in progress")
            return
        for t in types:
            self.store.clear(t)
        self._finished = None
        self._send_ack(reply, partner, ACCEPTED, mt)
        self.say(SEV_INFO, f"{what} cleared")

    def _set_current(self, msg, reply: Reply) -> None:
        if self.store.set_current(msg.seq):
            self._send(reply, self.mission_current_msg())
            return
        n = self.store.count(MISSION)
        self.say(
            SEV_ERROR,
            f"MISSION_SET_CURRENT rejected: item {msg.seq} is not in the mission ({n} item"
            f"{'' if n == 1 else 's'})",
        )


def _with_autocontinue(item: MissionItem) -> MissionItem:
    return replace(item, autocontinue=1)
