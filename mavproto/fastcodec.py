"""MAVLink 2 packing and unpacking in one struct call, for the messages a fleet sends most.

pymavlink's generic pack and decode spend 15-70 us per message (field lists, type checks, a
header object, a CRC object); a fleet of vehicles at speed-up sends and reads tens of thousands
a second. For messages whose fields are all scalars (LOCAL_POSITION_NED, ATTITUDE, SIM_STATE,
HEARTBEAT, SET_POSITION_TARGET_LOCAL_NED, ...) the frame is fixed by pymavlink's own generated
tables (struct layout, field order, CRC_EXTRA), so this module builds and reads it directly:
the bytes are those pymavlink would produce (tests/test_fastcodec.py compares them for every
scalar message of the dialect), and a decoded message is pymavlink's own message object.

Everything else (arrays, strings) goes through pymavlink. A signing encoder (mavproto.signing)
signs either way; received signatures are checked by mavproto.signing.Verifier before decode.

`pack(mav, msg)` is pymavlink's pack plus what it leaves to `MAVLink.send()`: the sequence
number advances with every message, as on a real autopilot's link.
"""

from __future__ import annotations

import struct

from fastcrc.crc16 import mcrf4xx
from pymavlink.dialects.v20 import common as mavlink2

from mavproto.signing import append_signature, now_timestamp

_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_IFLAG_SIGNED = mavlink2.MAVLINK_IFLAG_SIGNED


class _Layout:
    __slots__ = ("cls", "msg_id", "crc_extra", "body", "size", "wire_order", "decl_order")

    def __init__(self, cls) -> None:
        self.cls = cls
        self.msg_id = cls.id
        self.crc_extra = bytes((cls.crc_extra,))
        self.body = cls.unpacker
        self.size = cls.unpacker.size
        # pymavlink packs fields largest type first (ordered_fieldnames); constructors take
        # them in declaration order (fieldnames); `orders` maps declaration -> wire position.
        self.wire_order = tuple(cls.fieldnames.index(name) for name in cls.ordered_fieldnames)
        self.decl_order = tuple(cls.orders)


def _scalar(cls) -> bool:
    return all(n == 0 for n in cls.array_lengths) and "char" not in cls.fieldtypes


_BY_CLASS: dict[type, _Layout] = {}
_BY_ID: dict[int, _Layout] = {}
for _cls in mavlink2.mavlink_map.values():
    if _scalar(_cls):
        _BY_CLASS[_cls] = _BY_ID[_cls.id] = _Layout(_cls)


def pack(mav: mavlink2.MAVLink, msg) -> bytes:
    """msg.pack(mav), advancing mav's sequence number (pymavlink's pack alone does not)."""
    if mav.signing.sign_outgoing:  # pymavlink only counts up from its last timestamp
        mav.signing.timestamp = max(mav.signing.timestamp, now_timestamp())
    data = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return data


def pack_fields(mav: mavlink2.MAVLink, cls, *values) -> bytes:
    """The frame of cls(*values) (fields in declaration order) from `mav`, the sequence number
    advanced: the same bytes as pack(mav, cls(*values)), built in one struct call."""
    layout = _BY_CLASS.get(cls)
    if layout is None:
        return pack(mav, cls(*values))
    signed = mav.signing.sign_outgoing
    payload = layout.body.pack(*[values[i] for i in layout.wire_order])
    n = len(payload)
    while n > 1 and payload[n - 1] == 0:  # MAVLink 2 drops trailing zeros of the payload
        n -= 1
    msg_id = layout.msg_id
    frame = _HEADER.pack(
        0xFD,
        n,
        _IFLAG_SIGNED if signed else 0,
        0,
        mav.seq,
        mav.srcSystem,
        mav.srcComponent,
        msg_id & 0xFFFF,
        msg_id >> 16,
    )
    frame += payload[:n]
    crc = mcrf4xx(layout.crc_extra, mcrf4xx(frame[1:], 0xFFFF))
    mav.seq = (mav.seq + 1) % 256
    frame += _CRC.pack(crc)
    return append_signature(mav, frame) if signed else frame


class BadFrame(Exception):
    """A frame of a known scalar message whose length or CRC is wrong."""


def decode(mav: mavlink2.MAVLink, frame: bytes):
    """One whole MAVLink 2 frame as pymavlink's message object: in one struct call when it is
    an unsigned frame of a scalar message (BadFrame if its length or CRC is wrong), otherwise
    through mav.decode (which raises MAVError on a bad frame)."""
    msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
    layout = _BY_ID.get(msg_id)
    if layout is None or frame[0] != 0xFD or frame[2] & _IFLAG_SIGNED or mav.signing.secret_key is not None:
        return mav.decode(bytearray(frame))
    n = frame[1]
    crc_at = 10 + n
    if len(frame) != crc_at + 2:
        raise BadFrame(f"length {len(frame)} does not match the header's payload length {n}")
    crc = frame[crc_at] | frame[crc_at + 1] << 8
    if crc != mcrf4xx(layout.crc_extra, mcrf4xx(frame[1:crc_at], 0xFFFF)):
        raise BadFrame(f"bad CRC in message id {msg_id}")
    size = layout.size
    payload = frame[10:crc_at]
    if n < size:
        payload += bytes(size - n)
    fields = layout.body.unpack(payload[:size])
    msg = layout.cls(*[fields[i] for i in layout.decl_order])
    msgbuf = bytearray(frame)
    msg._signed = False
    msg._msgbuf = msgbuf
    msg._payload = msgbuf[6:crc_at]  # as pymavlink's decode sets it
    msg._crc = crc
    msg._header = mavlink2.MAVLink_header(msg_id, frame[2], frame[3], n, frame[4], frame[5], frame[6])
    return msg
