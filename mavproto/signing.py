"""MAVLink 2 message signing (mavlink.io/en/guide/message_signing.html): keys, signing, checks.

A signed frame has the 0x01 incompatibility flag and 13 more bytes: link id (1), timestamp (6,
little-endian, 10 us units since 2015-01-01 GMT) and the first 6 bytes of
SHA-256(secret_key + header + payload + CRC + link id + timestamp). Every (link id, sysid,
compid) stream's timestamps must grow; a new stream may start at most one minute behind the
receiver's own timestamp. A receiver with a key refuses unsigned frames except the few MAVLink
lets through unsigned (the spec's accept-unsigned callback; here RADIO_STATUS, which radios
inject without a key, as ArduPilot and MAVProxy accept it).

Outgoing frames are signed by pymavlink's own `mav.signing` state (`enable_signing`), so the
pymavlink pack path and mavproto.fastcodec's struct path sign the same way; incoming frames are
checked here (`Verifier`), before the signature's timestamp is believed: pymavlink's own check
records a stream's timestamp before it compares the signature, so one forged frame with a huge
timestamp would lock a genuine stream out.

Key files (`--signing-key-file`): one line, either 64 hex digits (the 32-byte key itself) or a
passphrase whose SHA-256 is the key, which is MAVProxy's `signing setup PASSPHRASE` convention,
so a MAVProxy user types the same passphrase.
"""

from __future__ import annotations

import hashlib
import hmac
import stat
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

MAVLINK_EPOCH_UNIX_S = 1_420_070_400  # 2015-01-01T00:00Z
TICKS_PER_S = 100_000  # timestamp units: 10 us
NEW_STREAM_MAX_BEHIND = 60 * TICKS_PER_S  # the spec's one minute
SIGNATURE_LEN = 13
IFLAG_SIGNED = 0x01
ALLOWED_UNSIGNED = frozenset({mavlink2.MAVLINK_MSG_ID_RADIO_STATUS})
KEY_FILE_MAX_BYTES = 4096


class KeyFileError(ValueError):
    """A signing key file that cannot be used; the message names the file and what is wrong."""


def now_timestamp() -> int:
    """The signing clock now: 10 us units since 2015-01-01 GMT."""
    return max(0, int((time.time() - MAVLINK_EPOCH_UNIX_S) * TICKS_PER_S))


def key_from_text(text: str) -> bytes:
    """64 hex digits: that key; any other non-empty text: SHA-256 of it (MAVProxy's passphrase)."""
    text = text.strip()
    if not text:
        raise ValueError("empty: put 64 hex digits (a 32-byte key) or a passphrase on one line")
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    return hashlib.sha256(text.encode("utf-8")).digest()


def load_key_file(path: Path) -> bytes:
    """The 32-byte key in `path` (see the module docstring); KeyFileError says what is wrong."""
    try:
        st = path.stat()
        if not stat.S_ISREG(st.st_mode):
            raise KeyFileError(f"signing key file {path}: not a regular file")
        if st.st_size > KEY_FILE_MAX_BYTES:
            raise KeyFileError(f"signing key file {path}: larger than {KEY_FILE_MAX_BYTES} bytes")
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise KeyFileError(f"signing key file {path}: {err.strerror or err}") from None
    except UnicodeDecodeError:
        raise KeyFileError(f"signing key file {path}: not UTF-8 text") from None
    try:
        return key_from_text(text)
    except ValueError as err:
        raise KeyFileError(f"signing key file {path}: {err}") from None


def enable_signing(mav: mavlink2.MAVLink, key: bytes, link_id: int = 0, timestamp: int = 0) -> None:
    """Sign everything `mav` packs from now on (timestamps from max(`timestamp`, now))."""
    mav.signing.secret_key = bytes(key)
    mav.signing.link_id = link_id
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = max(timestamp, now_timestamp())


def disable_signing(mav: mavlink2.MAVLink) -> None:
    mav.signing.secret_key = None
    mav.signing.sign_outgoing = False


def append_signature(mav: mavlink2.MAVLink, frame: bytes) -> bytes:
    """`frame` (header flagged signed, payload, CRC) with its 13-byte signature from mav's state."""
    sig = mav.signing
    ts = max(sig.timestamp, now_timestamp())
    sig.timestamp = ts + 1
    frame += bytes((sig.link_id,)) + ts.to_bytes(6, "little")
    return frame + hashlib.sha256(sig.secret_key + frame).digest()[:6]


class Verifier:
    """Checks incoming frames against one key: signature, per-stream timestamps, what may come
    unsigned. Counts what it refuses by kind; `streams` and `timestamp` are what a vehicle keeps
    across restarts (so a frame recorded before a restart is still a replay after it)."""

    def __init__(
        self,
        key: bytes,
        allow_unsigned: frozenset[int] = ALLOWED_UNSIGNED,
        streams: dict[tuple[int, int, int], int] | None = None,
        timestamp: int = 0,
    ) -> None:
        self.key = bytes(key)
        self.allow_unsigned = allow_unsigned
        self.streams: dict[tuple[int, int, int], int] = dict(streams or {})
        self.timestamp = timestamp  # the newest timestamp accepted (or restored)
        self.accepted = 0
        self.unsigned_allowed = 0
        self.unsigned_refused = 0
        self.bad_signatures = 0
        self.replays = 0
        self.last_refusal: tuple[str, int] | None = None  # (kind, sysid) of the latest refusal

    @property
    def refused(self) -> int:
        return self.unsigned_refused + self.bad_signatures + self.replays

    def check(self, frame: bytes) -> bool:
        """True if the whole MAVLink frame `frame` (v1 or v2, CRC already good) may be acted on."""
        if frame[0] != 0xFD or not frame[2] & IFLAG_SIGNED:
            msg_id = frame[7] | frame[8] << 8 | frame[9] << 16 if frame[0] == 0xFD else frame[5]
            if msg_id in self.allow_unsigned:
                self.unsigned_allowed += 1
                return True
            self.unsigned_refused += 1
            self.last_refusal = ("unsigned", frame[5] if frame[0] == 0xFD else frame[3])
            return False
        if len(frame) < 12 + SIGNATURE_LEN:
            self.bad_signatures += 1
            self.last_refusal = ("bad signature", frame[5])
            return False
        expected = hashlib.sha256(self.key + frame[:-6]).digest()[:6]
        if not hmac.compare_digest(expected, bytes(frame[-6:])):
            self.bad_signatures += 1
            self.last_refusal = ("bad signature", frame[5])
            return False
        ts = int.from_bytes(frame[-12:-6], "little")
        stream = (frame[-13], frame[5], frame[6])
        last = self.streams.get(stream)
        if last is None:
            if ts + NEW_STREAM_MAX_BEHIND < max(self.timestamp, now_timestamp()):
                self.replays += 1
                self.last_refusal = ("replayed", frame[5])
                return False
        elif ts <= last:
            self.replays += 1
            self.last_refusal = ("replayed", frame[5])
            return False
        self.streams[stream] = ts
        if ts > self.timestamp:
            self.timestamp = ts
        self.accepted += 1
        return True
