"""Who may talk to the dashboard: the websocket's Origin, and a token beyond loopback.

A browser lets any page open a websocket to any host and port (there is no same-origin rule for
websockets); the Origin header is the only sign of which page asked. So every websocket
handshake is checked before viser sees it:

- Origin must be the dashboard's own page. Bound to loopback, that is http://localhost:P,
  http://127.0.0.1:P or http://[::1]:P (P the bound port) and the Host header must name loopback
  too: a foreign page, or one reached through DNS rebinding (a foreign name resolving to
  127.0.0.1), is refused. Bound beyond loopback the page's name cannot be known in advance, so
  Origin must equal http://<Host header> (the page the browser is showing came from here).
  A handshake without an Origin header (not a browser, or a browser hiding it) is refused.
- With a token (always beyond loopback, optional on loopback), the page is served at
  /<token>/ and viser's client opens its websocket on the same path (it derives the websocket
  URL from the page's path, without the query); a handshake on any other path is refused. So
  a stranger who can reach the port but does not know the token can neither watch nor press a
  button. Refusals are HTTP 403 before the upgrade: not one message reaches viser.

The hook: viser (1.1) builds its server with `websockets.asyncio.server.serve(...,
process_request=viser_http_server)` on its own thread while `ViserServer()` constructs.
`guarded_serve` replaces that module attribute for the construction only, wrapping viser's
process_request with `DashboardAccess.process_request`; the construction fails (closed, not
open) if viser did not go through it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hmac
import http
import ipaddress
import secrets
import threading
from collections.abc import Callable, Iterator
from typing import Any

import websockets.asyncio.server as ws_server

LOOPBACK_NAMES = ("localhost", "127.0.0.1", "[::1]")
TOKEN_BYTES = 16  # 128 bits, url-safe base64: 22 characters
_patch_lock = threading.Lock()  # one guarded construction at a time (the patch is module-wide)


def is_loopback(host: str) -> bool:
    """True for a host that only this machine can reach (localhost, 127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    return secrets.token_urlsafe(TOKEN_BYTES)


def check_token(token: str) -> str | None:
    """What is wrong with a user-given token (it becomes a URL path segment), or None."""
    if len(token) < 8:
        return "--dashboard-token must be at least 8 characters"
    if not all(c.isalnum() or c in "-_" for c in token):
        return "--dashboard-token may hold letters, digits, '-' and '_' only"
    return None


class DashboardAccess:
    """The handshake check of one dashboard; `port` is set once the server has bound it."""

    def __init__(self, host: str, token: str | None) -> None:
        self.host = host
        self.token = token
        self.loopback = is_loopback(host)
        self.port: int | None = None
        self.installed = False  # set when viser's server went through the hook
        self.refused = 0  # handshakes refused (tests, and a sign of strangers)

    def page_path(self) -> str:
        return f"/{self.token}/" if self.token else "/"

    def _origin_ok(self, origin: str, host_header: str) -> bool:
        if self.port is None:
            return False
        if self.loopback:
            allowed = {f"http://{name}:{self.port}" for name in LOOPBACK_NAMES}
            return origin in allowed and f"http://{host_header}" in allowed
        return origin == f"http://{host_header}"

    def _path_ok(self, path: str) -> bool:
        if self.token is None:
            return True
        path = path.partition("?")[0]
        return any(hmac.compare_digest(path, f"/{self.token}{end}") for end in ("", "/"))

    def process_request(self, connection, request, inner: Callable | None) -> Any:
        """Refuse a websocket from a foreign page or without the token; serve the page on its path."""
        headers = request.headers
        if "websocket" in (v.lower() for v in headers.get_all("Upgrade")):
            origins, hosts = headers.get_all("Origin"), headers.get_all("Host")
            one_each = len(origins) == 1 and len(hosts) == 1
            if not one_each or not self._origin_ok(origins[0], hosts[0]):
                self.refused += 1
                return connection.respond(http.HTTPStatus.FORBIDDEN, "dashboard: foreign or missing Origin\n")
            if not self._path_ok(request.path):
                self.refused += 1
                return connection.respond(http.HTTPStatus.FORBIDDEN, "dashboard: token required\n")
            return None  # viser takes the handshake from here
        if self.token is not None:
            if not self._path_ok(request.path):
                return connection.respond(
                    http.HTTPStatus.FORBIDDEN, "dashboard: open the URL with the token printed by gcs run\n"
                )
            request = dataclasses.replace(request, path="/")  # viser serves its page at /
        return inner(connection, request) if inner is not None else None


@contextlib.contextmanager
def guarded_serve(access: DashboardAccess) -> Iterator[None]:
    """While a ViserServer constructs: viser's websockets server gets `access` in front of its
    process_request. Only servers whose handler is viser's are wrapped."""
    original = ws_server.serve

    def serve(handler, *args, **kwargs):
        if getattr(handler, "__module__", "").startswith("viser."):
            inner = kwargs.get("process_request")
            kwargs["process_request"] = lambda conn, req: access.process_request(conn, req, inner)
            access.installed = True
        return original(handler, *args, **kwargs)

    with _patch_lock:
        ws_server.serve = serve  # type: ignore[misc,assignment]
        try:
            yield
        finally:
            ws_server.serve = original  # type: ignore[misc]
    if not access.installed:
        raise RuntimeError("dashboard: viser did not build its server through the Origin check")
