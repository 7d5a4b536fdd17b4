"""Encoding and datagram parsing on top of pymavlink's generated MAVLink 2 dialect."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

from mavproto import fastcodec
from mavproto.signing import Verifier

MAV = mavlink2


def new_mavlink(sysid: int, compid: int) -> mavlink2.MAVLink:
    """A MAVLink 2 encoder/decoder for one local (sysid, compid)."""
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True  # bad frames become MAVLink_bad_data instead of exceptions
    return mav


# Several MAVLink frames may share a UDP datagram (PX4 packs its UDP links so); both sides
# bundle what they send in one go up to this size: below a 1500-byte Ethernet MTU with headers.
BUNDLE_MAX_BYTES = 1400
MAGIC_V2 = 0xFD
HEADER_LEN_V2 = 10
SIGNATURE_LEN = 13


class DatagramParser:
    """Parses one UDP datagram at a time into valid messages.

    A UDP datagram carries whole frames, so bytes left over at the end of a datagram are a
    truncated frame: they are dropped instead of being glued to the next datagram (which may
    come from another peer). Invalid frames (bad CRC, bad length, unknown id, bad flags) are
    counted in `bad_frames` and never returned.

    A datagram that is exactly one MAVLink 2 frame (what every autopilot sends) is decoded in
    one call, without pymavlink's byte-by-byte state machine; `wanted`, when given, is the set
    of message ids worth decoding at all (a ground station ignores most of a vehicle's streams).

    `verifier` (a mavproto.signing.Verifier, settable at any time): with signing on, a frame is
    decoded only if its signature is good and new (or it is one MAVLink lets through unsigned);
    refused frames are counted in `refused` (and by kind in the verifier). Unwanted frames are
    skipped before the check: what is not acted on needs no SHA-256.
    """

    def __init__(
        self,
        mav: mavlink2.MAVLink,
        wanted: frozenset[int] | None = None,
        latest_only: frozenset[int] = frozenset(),
    ) -> None:
        """`latest_only`: ids of which only the last frame of a datagram is decoded (a state the
        reader keeps only the newest of, when the sender bundles several samples together)."""
        self._mav = mav
        self.wanted = wanted
        self.latest_only = latest_only
        self.bad_frames = 0
        self.skipped = 0  # frames not decoded because their id is not wanted (or superseded)
        self.verifier: Verifier | None = None
        self.refused = 0  # frames the verifier refused (unsigned, bad signature, replayed)

    def parse(self, datagram: bytes) -> list:
        """The valid messages of one datagram: MAVLink 2 frames one after the other are split by
        their header lengths and decoded one call each; anything else (MAVLink 1, a frame cut
        short, garbage between frames) goes through pymavlink's resynchronising parser."""
        n = len(datagram)
        spans = []
        i = 0
        while i < n:
            if datagram[i] != MAGIC_V2 or n - i < HEADER_LEN_V2 + 2:
                break
            length = HEADER_LEN_V2 + 2 + datagram[i + 1] + (SIGNATURE_LEN if datagram[i + 2] & 1 else 0)
            if i + length > n:
                break
            spans.append((i, length, datagram[i + 7] | datagram[i + 8] << 8 | datagram[i + 9] << 16))
            i += length
        out = []
        if spans:
            wanted, latest_only, mav, verifier = self.wanted, self.latest_only, self._mav, self.verifier
            last = {msg_id: k for k, (_, _, msg_id) in enumerate(spans) if msg_id in latest_only}
            for k, (start, length, msg_id) in enumerate(spans):
                if (wanted is not None and msg_id not in wanted) or last.get(msg_id, k) != k:
                    self.skipped += 1
                    continue
                frame = datagram[start : start + length]
                if verifier is not None and not verifier.check(frame):
                    self.refused += 1
                    continue
                try:
                    out.append(fastcodec.decode(mav, frame))
                except Exception:  # bad CRC, unknown id, bad length (BadFrame, pymavlink's MAVError)
                    self.bad_frames += 1
        if i < n:
            out.extend(self._parse_frames(datagram[i:]))
        return out

    def _parse_frames(self, datagram: bytes) -> list:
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
            elif self.verifier is not None and not self.verifier.check(bytes(m.get_msgbuf())):
                self.refused += 1
            else:
                out.append(m)
        if mav.buf_len() > 0:
            self.bad_frames += 1
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        return out
