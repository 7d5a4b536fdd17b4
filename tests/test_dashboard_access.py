"""Who may command the dashboard: a raw websocket client (viser's protocol, as a browser speaks
it) from a foreign Origin, without Origin, through DNS rebinding, or without the token beyond
loopback cannot press Land; the dashboard's own page can. No SITL processes."""

from __future__ import annotations

import asyncio
import urllib.error
import urllib.request

import pytest
import websockets

from gcs.web.access import check_token, is_loopback
from gcs.web.dashboard import Dashboard
from tests.test_dashboard import TIMEOUT_S, HeadlessClient, connect, free_port, make_runner, own_origin

pytestmark = pytest.mark.faults  # the fault tier: ./scripts/test.sh -m faults


async def press_land(url: str, origin: str | None, runner, **kwargs) -> None:
    """Connect like viser's client, wait for the replay, click Land, confirm it and wait for the
    runner to see it."""
    async with connect(url, origin, **kwargs) as ws:
        client = HeadlessClient(ws)
        await client.until(lambda: client.replayed, "the end of its replay")
        await client.announce_camera()
        await client.click("Land")
        await client.until(lambda: any("Confirm to send" in md for md in client.markdowns()), "the ask")
        await client.click("Confirm")
        await asyncio.wait_for(runner._land_now.wait(), TIMEOUT_S)


async def refused(url: str, origin: str | None, **kwargs) -> int:
    """The HTTP status of a refused handshake (fails the test if the handshake succeeds)."""
    with pytest.raises(websockets.exceptions.InvalidStatus) as caught:
        async with connect(url, origin, **kwargs):
            pass
    return caught.value.response.status_code


def test_a_foreign_origin_cannot_press_land_and_the_own_page_can():
    runner, _ = make_runner()

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port())
        try:
            url = dashboard.url.replace("http://", "ws://")
            port = dashboard.access.port
            assert await refused(url, "http://evil.example") == 403
            assert await refused(url, f"http://evil.example:{port}") == 403
            assert await refused(url, None) == 403  # no Origin: not a page of ours
            # DNS rebinding: a foreign name resolving to 127.0.0.1 sends its own Host and Origin
            rebound = f"ws://evil.example:{port}"  # the Host header; the socket goes to 127.0.0.1
            assert await refused(rebound, f"http://evil.example:{port}", host="127.0.0.1", port=port) == 403
            two_hosts = {"additional_headers": {"Host": f"127.0.0.1:{port}"}}
            assert await refused(url, own_origin(dashboard), **two_hosts) == 403
            assert dashboard.access.refused == 5
            assert not runner._land_now.is_set()
            await press_land(url, own_origin(dashboard), runner)
            assert runner._land_now.is_set()
        finally:
            dashboard.stop()

    asyncio.run(scenario())


def test_beyond_loopback_commands_need_the_token():
    runner, _ = make_runner()

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port(), host="0.0.0.0")
        try:
            token = dashboard.access.token
            assert token and len(token) >= 20 and dashboard.url.endswith(f"/{token}/")
            base = f"127.0.0.1:{dashboard.access.port}"
            origin = f"http://{base}"  # the page as the browser on this machine names it
            assert await refused(f"ws://{base}", origin) == 403
            assert await refused(f"ws://{base}/{token[:-1]}x", origin) == 403
            assert await refused(f"ws://{base}/{token}", "http://evil.example") == 403
            with pytest.raises(urllib.error.HTTPError) as page:
                urllib.request.urlopen(f"http://{base}/", timeout=TIMEOUT_S)
            assert page.value.code == 403
            page.value.close()  # an open response would hold the server's shutdown
            with urllib.request.urlopen(f"http://{base}/{token}/", timeout=TIMEOUT_S) as response:
                assert b"<html" in response.read().lower()
            assert not runner._land_now.is_set()
            await press_land(f"ws://{base}/{token}", origin, runner)  # viser's client drops the "/"
            assert runner._land_now.is_set()
        finally:
            dashboard.stop()

    asyncio.run(scenario())


def test_loopback_may_use_a_given_token_and_names_are_classified():
    runner, _ = make_runner()

    async def scenario() -> None:
        dashboard = Dashboard(runner, port=free_port(), token="operator-secret-1")
        try:
            assert dashboard.url.endswith("/operator-secret-1/")
            plain = dashboard.url.replace("http://", "ws://").removesuffix("/operator-secret-1/")
            assert await refused(plain, own_origin(dashboard)) == 403
            await press_land(dashboard.url.replace("http://", "ws://"), own_origin(dashboard), runner)
        finally:
            dashboard.stop()

    asyncio.run(scenario())
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5") and not is_loopback("example.org")
    assert check_token("short") and check_token("has space in it") and check_token("ok_token-123") is None
