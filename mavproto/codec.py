"""Encoding and datagram parsing on top of pymavlink's generated MAVLink 2 dialect."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

MAV = mavlink2


def new_mavlink(sysid: int, compid: int) -> mavlink2.MAVLink:
    """A MAVLink 2 encoder/decoder for one local (sysid, compid)."""
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True  # bad frames become MAVLink_bad_data instead of exceptions
    return mav


class DatagramParser:
    """Parses one UDP datagram at a time into valid messages.

    A UDP datagram carries whole frames, so bytes left over at the end of a datagram are a
    truncated frame: they are dropped instead of being glued to the next datagram (which may
    come from another peer). Invalid frames (bad CRC, bad length, unknown id, bad flags) are
    counted in `bad_frames` and never returned.
    """

    def __init__(self, mav: mavlink2.MAVLink) -> None:
        self._mav = mav
        self.bad_frames = 0

    def parse(self, datagram: bytes) -> list:
        mav = self._mav
        out = []
        try:
            msgs = mav.parse_buffer(datagram) or []
        except Exception:  # pymavlink raises on a few malformed inputs even when robust
            msgs = []
            self.bad_frames += 1
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.bad_frames += 1
            else:
                out.append(m)
        if mav.buf_len() > 0:
            self.bad_frames += 1
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        return out
