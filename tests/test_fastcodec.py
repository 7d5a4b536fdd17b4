"""mavproto/fastcodec.py gives pymavlink's own bytes and messages, for every scalar message."""

from __future__ import annotations

import random

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from mavproto import fastcodec
from mavproto.codec import DatagramParser, new_mavlink

SCALAR = sorted(fastcodec._BY_CLASS, key=lambda c: c.id)
LIMITS = {"B": (0, 255), "b": (-128, 127), "H": (0, 65535), "h": (-32768, 32767), "I": (0, 2**32 - 1),
          "i": (-(2**31), 2**31 - 1), "Q": (0, 2**64 - 1), "q": (-(2**63), 2**63 - 1)}  # fmt: skip


def random_values(cls, rng: random.Random, zeros: bool = False) -> list:
    """Field values in declaration order; `zeros`: mostly zero (the payload truncation path)."""
    fmt = {name: code for name, code in zip(cls.ordered_fieldnames, cls.unpacker.format.lstrip("<"))}
    out = []
    for name in cls.fieldnames:
        code = fmt[name]
        if zeros and rng.random() < 0.8:
            out.append(0.0 if code in "fd" else 0)
        elif code in "fd":
            out.append(rng.uniform(-1e4, 1e4))
        else:
            lo, hi = LIMITS[code]
            out.append(rng.randint(lo, hi))
    return out


def test_there_are_many_scalar_messages_and_the_hot_ones_are_among_them():
    names = {c.msgname for c in SCALAR}
    assert len(SCALAR) > 100
    assert {
        "LOCAL_POSITION_NED",
        "ATTITUDE",
        "SIM_STATE",
        "HEARTBEAT",
        "SET_POSITION_TARGET_LOCAL_NED",
    } <= names
    assert "STATUSTEXT" not in names and "HOME_POSITION" not in names  # strings, arrays: pymavlink's way


@pytest.mark.parametrize("zeros", [False, True])
def test_pack_fields_gives_pymavlinks_bytes_and_advances_the_sequence_number(zeros):
    rng = random.Random(7)
    fast, slow = new_mavlink(42, 1), new_mavlink(42, 1)
    for cls in SCALAR:
        for _ in range(3):
            values = random_values(cls, rng, zeros)
            expected = fastcodec.pack(slow, cls(*values))
            assert fastcodec.pack_fields(fast, cls, *values) == expected, cls.msgname
    assert fast.seq == slow.seq == (len(SCALAR) * 3) % 256


def test_decode_gives_pymavlinks_message():
    rng = random.Random(11)
    sender, ours, theirs = new_mavlink(3, 1), new_mavlink(255, 190), new_mavlink(255, 190)
    for cls in SCALAR:
        frame = fastcodec.pack_fields(sender, cls, *random_values(cls, rng, zeros=rng.random() < 0.5))
        a, b = fastcodec.decode(ours, frame), theirs.decode(bytearray(frame))
        assert type(a) is type(b) and a.to_dict() == b.to_dict(), cls.msgname
        assert a.get_payload() == b.get_payload() and a.get_seq() == b.get_seq()
        assert (a.get_srcSystem(), a.get_srcComponent(), a.get_crc()) == (
            b.get_srcSystem(),
            b.get_srcComponent(),
            b.get_crc(),
        )


def test_a_corrupted_frame_is_refused_by_both_paths():
    mav = new_mavlink(1, 1)
    frame = bytearray(
        fastcodec.pack_fields(mav, mavlink2.MAVLink_attitude_message, 1, 0.1, 0.2, 0.3, 0, 0, 0)
    )
    frame[12] ^= 0xFF
    with pytest.raises(fastcodec.BadFrame):
        fastcodec.decode(new_mavlink(255, 190), bytes(frame))
    parser = DatagramParser(new_mavlink(255, 190))
    assert parser.parse(bytes(frame)) == [] and parser.bad_frames == 1


def test_vehicles_number_their_messages_as_an_autopilot_does():
    # A client counts lost packets from sequence gaps: every message gets the next number.
    mav = new_mavlink(1, 1)
    reader = new_mavlink(255, 190)
    frames = [fastcodec.pack(mav, mav.heartbeat_encode(2, 12, 0, 0, 3, 3)) for _ in range(300)]
    seqs = [fastcodec.decode(reader, f).get_seq() for f in frames]
    assert seqs == [k % 256 for k in range(300)]
