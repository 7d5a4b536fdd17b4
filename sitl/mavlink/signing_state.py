"""The vehicle's MAVLink 2 signing: its key, what it has accepted, and what persists.

With a key (`--signing-key-file`, a SETUP_SIGNING, or one kept in the state dir) the vehicle
signs everything it sends and acts only on frames signed with that key whose timestamp is newer
than the last of their (link id, sysid, compid) stream (mavproto/signing.py); unsigned frames
(RADIO_STATUS aside), bad signatures and replays are refused, counted in SYS_STATUS
errors_count4 and said once per kind in a STATUSTEXT. The key, every stream's last timestamp
and the vehicle's own timestamp live in signing.json in the state dir (written at most every
SAVE_EVERY_WALL_S while they change, and at exit: the spec asks for at least once a minute), so
a frame recorded before a restart is still refused after it.

SETUP_SIGNING (the dialect's key setup) is taken from a trusted link only. Our choice: with
signing on, a SETUP_SIGNING that passed the signature check (the holder of the key changes or,
with an all-zero key and timestamp, disables it); with signing off only when the vehicle was
started with `--signing-setup` (the link is trusted, as ArduPilot trusts its USB port).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path

from mavproto.signing import Verifier, disable_signing, enable_signing, now_timestamp

SAVE_EVERY_WALL_S = 10.0
SEV_WARNING = 4
SEV_NOTICE = 5
_REFUSAL_TEXT = {
    "unsigned": "Signing: unsigned frame refused, sysid {sysid}",
    "bad signature": "Signing: bad signature refused, sysid {sysid}",
    "replayed": "Signing: replayed frame refused, sysid {sysid}",
}


class VehicleSigning:
    def __init__(
        self,
        mav,
        parser,
        say: Callable[[int, str], None],
        key: bytes | None = None,
        state_path: Path | None = None,
        allow_setup: bool = False,
    ) -> None:
        """`mav`: the vehicle's encoder; `parser`: its DatagramParser; `say`: its STATUSTEXT."""
        self.mav = mav
        self.parser = parser
        self.say = say
        self.state_path = state_path
        self.allow_setup = allow_setup
        self.load_problem = ""
        stored_key, streams, timestamp = self._load()
        self._told: set[str] = set()
        self._saved_at = time.monotonic()
        self._dirty = False
        key = key if key is not None else stored_key
        if key is not None:
            self._enable(key, streams, timestamp)
            self._dirty = key != stored_key
        self.save_if_due(force=self._dirty)

    @property
    def enabled(self) -> bool:
        return self.parser.verifier is not None

    @property
    def refused(self) -> int:
        return self.parser.refused

    def _enable(self, key: bytes, streams: dict, timestamp: int) -> None:
        enable_signing(self.mav, key, 0, timestamp)
        self.parser.verifier = Verifier(key, streams=streams, timestamp=timestamp)

    # ------------------------------------------------------------------ SETUP_SIGNING
    def handle_setup(self, msg, signed: bool) -> None:
        key = bytes(msg.secret_key)
        if not (self.enabled and signed) and not self.allow_setup:
            self.say(
                SEV_WARNING,
                "SETUP_SIGNING refused: not from a trusted link (sign it with the current key, "
                "or start the vehicle with --signing-setup)",
            )
            return
        if not any(key) and msg.initial_timestamp == 0:
            if self.enabled:
                self.parser.verifier = None
                disable_signing(self.mav)
                self._dirty = True
                self.save_if_due(force=True)
            self.say(SEV_NOTICE, "Signing disabled")
            return
        old = self.parser.verifier
        streams = old.streams if old is not None else {}
        timestamp = max(msg.initial_timestamp, old.timestamp if old is not None else 0)
        self._enable(key, streams, max(timestamp, self.mav.signing.timestamp))
        self._dirty = True
        self.save_if_due(force=True)
        self.say(SEV_NOTICE, "Signing enabled: unsigned MAVLink is refused from now on")

    # ------------------------------------------------------------------ after each input batch
    def after_input(self) -> None:
        v = self.parser.verifier
        if v is None:
            return
        if v.last_refusal is not None:
            kind, sysid = v.last_refusal
            v.last_refusal = None
            if kind not in self._told:
                self._told.add(kind)
                self.say(SEV_WARNING, _REFUSAL_TEXT[kind].format(sysid=sysid))
        if v.accepted:
            self._dirty = True
        self.save_if_due()

    # ------------------------------------------------------------------ persistence
    def _load(self) -> tuple[bytes | None, dict, int]:
        path = self.state_path
        if path is None or not path.exists():
            return None, {}, 0
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            key = bytes.fromhex(data["key"]) if data.get("key") else None
            if key is not None and len(key) != 32:
                raise ValueError("the key is not 32 bytes")
            streams = {(int(a), int(b), int(c)): int(t) for a, b, c, t in data.get("streams", [])}
            return key, streams, int(data.get("timestamp", 0))
        except (OSError, ValueError, KeyError, TypeError) as err:
            self.load_problem = f"signing state {path} unreadable ({err}); starting without it"
            return None, {}, 0

    def save_if_due(self, force: bool = False) -> None:
        now = time.monotonic()
        if self.state_path is None or not (
            force or (self._dirty and now - self._saved_at >= SAVE_EVERY_WALL_S)
        ):
            return
        self._saved_at = now
        self._dirty = False
        v = self.parser.verifier
        data = {
            "key": v.key.hex() if v is not None else "",
            "timestamp": max(self.mav.signing.timestamp, v.timestamp if v else 0, now_timestamp()),
            "streams": [[*k, t] for k, t in sorted(v.streams.items())] if v is not None else [],
        }
        path = self.state_path
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)  # the key: owner only
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(data, f)
        os.replace(tmp, path)

    def close(self) -> None:
        if self.enabled:
            self._dirty = True
        self.save_if_due(force=self._dirty)
