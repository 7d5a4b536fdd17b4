"""The GCS sets up MAVLink 2 signing on a vehicle that has no key yet (issue 14: `gcs run
--signing-key-file F` "signs everything and sets the vehicles up"), as MAVProxy's `signing
setup` does: it sends SETUP_SIGNING with the key and the current signing timestamp.

A signing GCS refuses the unsigned frames of a vehicle without a key, and that vehicle drops
the GCS's signed ones (mavlink.io: a receiver without a key must), so they would never meet.
While the link has not heard its vehicle yet (connecting), an unsigned HEARTBEAT with the
vehicle's sysid is answered with SETUP_SIGNING, unsigned (the vehicle cannot check a signature
it has no key for), at most every RESEND_WALL_S. The vehicle acts on it only when it was started
with `--signing-setup` (its link is trusted; sitl/mavlink/signing_state.py), then signs from
then on and refuses unsigned strangers.

Our choice, and its risk: the key travels in clear once per vehicle, as with MAVProxy's command;
do it on a trusted link (loopback, a cable), never over a radio others hear. Once the link has
heard its vehicle (signed), nothing more is sent, so a stranger's unsigned heartbeat claiming
the sysid later gets nothing.
"""

from __future__ import annotations

import time

from mavproto.codec import MAV, new_mavlink
from mavproto.signing import SIGNATURE_LEN, now_timestamp

RESEND_WALL_S = 0.5
GCS_SYSID, GCS_COMPID = 255, 190  # as gcs/link/vehicle_link.py


def unsigned_heartbeat_from(data: bytes, sysid: int) -> bool:
    """Does the datagram hold an unsigned MAVLink 2 HEARTBEAT sent by `sysid`? (frames walked
    by their lengths; MAVLink 1 frames are skipped)."""
    i = 0
    while i + 12 <= len(data):
        if data[i] == 0xFD:
            signed = data[i + 2] & 0x01
            msg_id = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
            if not signed and msg_id == MAV.MAVLINK_MSG_ID_HEARTBEAT and data[i + 5] == sysid:
                return True
            i += 12 + data[i + 1] + (SIGNATURE_LEN if signed else 0)
        elif data[i] == 0xFE:
            i += 8 + data[i + 1]
        else:
            return False
    return False


class SigningSetup:
    """Per link: answers a key-less vehicle's heartbeat with SETUP_SIGNING (see the module)."""

    def __init__(self, key: bytes, sysid: int) -> None:
        self.key = bytes(key)
        self.sysid = sysid
        self.sent = 0
        self._last_wall_s = -float("inf")
        self._mav = new_mavlink(GCS_SYSID, GCS_COMPID)  # unsigned on purpose

    def reply_to(self, data: bytes) -> bytes | None:
        """The SETUP_SIGNING frame to send back, or None."""
        now = time.monotonic()
        if now - self._last_wall_s < RESEND_WALL_S or not unsigned_heartbeat_from(data, self.sysid):
            return None
        self._last_wall_s = now
        self.sent += 1
        msg = self._mav.setup_signing_encode(self.sysid, 1, self.key, now_timestamp())
        return msg.pack(self._mav)
