"""The dashboard in a real browser: Debian's chromium (headless, WebGL on SwiftShader) driven by
Playwright for Python, as an operator sees it.

One short lockstep mission (the DMPC Case 1 quads, 4 vehicles; as fast as the fleet goes, but at
most 2x real time in the formation, where buttons are pressed) is flown with the page open: the
3-D view is drawn with every vehicle where the initial camera puts it, the table lists every
vehicle, the plots advance, and the fleet buttons (each asking for Confirm) Hold, Resume and
Land the fleet. Then `gcs.replay` serves the finished run's
directory to a second page, which loads, scrubs (a click on the slider's track) and plays.

Playwright's own browser download is not used: it launches the system chromium (CHROMIUM, or
`chromium` on PATH). Without it, or without Playwright, these tests are skipped saying so.
"""

from __future__ import annotations

import asyncio
import io
import math
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import free_udp_ports, vehicle_processes_streaming_to
from test_dashboard import free_port

from gcs.mission.loader import parse_mission
from gcs.runner import MissionRunner, RunOptions
from gcs.web.browser import HOW_TO_ENABLE, chromium_path, launch_options, playwright_available
from gcs.web.dashboard import PALETTE_RGB, Dashboard
from vehicles.frames import ned_to_enu

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(chromium_path() is None or not playwright_available(), reason=HOW_TO_ENABLE),
]
VIEW_PX = (960, 640)  # SwiftShader draws every pixel on the CPU: a small page is quick
MISSION = Path(__file__).resolve().parents[1] / "mission_files" / "dmpc2022_case1_straight_quads.yaml"
FORMATION_SPEEDUP = 2.0  # simulated s per wall s at most while buttons are pressed; else uncapped
VEHICLE_SEARCH_PX = 14  # a vehicle's drawing is looked for this far around where the camera puts it
PAGE_WAIT_S = 60.0


def _image(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)


def project(view: dict, point_enu_m, size_px: tuple[int, int]) -> tuple[float, float]:
    """Where the dashboard's initial camera (a look-at with +z up, vertical field of view) puts a
    scene point on a canvas of size_px, in pixels from the top left."""
    eye, target = np.array(view["position"]), np.array(view["look_at"])
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    v = np.asarray(point_enu_m, dtype=float) - eye
    depth = v @ forward
    w, h = size_px
    half = math.tan(view["fov"] / 2)
    x_ndc, y_ndc = (v @ right) / (depth * half * w / h), (v @ up) / (depth * half)
    return (x_ndc + 1) / 2 * w, (1 - y_ndc) / 2 * h


def colour_pixels_near(img: np.ndarray, xy: tuple[float, float], rgb, radius_px: int) -> int:
    """How many pixels within radius_px of xy have the hue of `rgb` (shading scales a colour, so
    the direction of the RGB vector is compared, among pixels saturated enough to have a hue)."""
    x, y = int(round(xy[0])), int(round(xy[1]))
    h, w, _ = img.shape
    patch = img[
        max(0, y - radius_px) : min(h, y + radius_px + 1), max(0, x - radius_px) : min(w, x + radius_px + 1)
    ]
    px = patch.reshape(-1, 3)
    saturated = px.max(axis=1) - px.min(axis=1) > 40
    want = np.asarray(rgb, dtype=float) / np.linalg.norm(rgb)
    cos = (px @ want) / np.maximum(np.linalg.norm(px, axis=1), 1e-9)
    return int(np.count_nonzero(saturated & (cos > 0.985)))


async def until(predicate, what: str, timeout_s: float = PAGE_WAIT_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} wall s waiting for {what}")
        await asyncio.sleep(0.05)


async def panel_text(page) -> str:
    return await page.evaluate("() => document.body.innerText")


async def page_shows(page, text: str, timeout_s: float = PAGE_WAIT_S) -> str:
    """Wait until the page's text holds `text`; returns the page's text."""
    deadline = time.monotonic() + timeout_s
    while text not in (shown := await panel_text(page)):
        if time.monotonic() > deadline:
            raise AssertionError(f"the page never showed {text!r} in {timeout_s:g} wall s:\n{shown}")
        await asyncio.sleep(0.1)
    return shown


async def click(page, locator) -> None:
    """A mouse click in the middle of the element, scrolled into the panel's view first (Playwright's
    own click waits for the element to stand still over two animation frames, which SwiftShader
    draws slowly on a loaded machine)."""
    await locator.first.wait_for(timeout=PAGE_WAIT_S * 1000)
    box = await locator.first.evaluate(
        "e => { e.scrollIntoView({block: 'center'}); const r = e.getBoundingClientRect();"
        " return {x: r.x + r.width / 2, y: r.y + r.height / 2}; }"
    )
    await page.mouse.click(box["x"], box["y"])


async def fleet_command(page, label: str) -> None:
    """A fleet button, then the Confirm it asks for (each pressed again if the page did not take it:
    on a loaded machine the panel can move between finding a button and the click)."""
    for _ in range(3):
        await click(page, page.get_by_role("button", name=label, exact=True))
        try:
            await page_shows(page, f"{label} acts on all", 10.0)
            break
        except AssertionError:
            continue
    await page_shows(page, f"{label} acts on all")
    for _ in range(3):
        await click(page, page.get_by_role("button", name="Confirm", exact=True))
        deadline = time.monotonic() + 10.0
        while f"{label} acts on all" in await panel_text(page) and time.monotonic() < deadline:
            await asyncio.sleep(0.1)
        if f"{label} acts on all" not in await panel_text(page):
            return
    raise AssertionError(f"{label}'s Confirm was not taken")


async def chart_png(page) -> bytes:
    """The first chart (slot error), scrolled into the panel's view; a chart's element is replaced
    when its data changes, so it is found afresh and taken as a clip of the page."""
    for _ in range(5):
        box = await page.locator(".uplot").first.evaluate(
            "e => { e.scrollIntoView({block: 'center'}); const r = e.getBoundingClientRect();"
            " return {x: r.x, y: r.y, width: r.width, height: r.height}; }"
        )
        if box["width"] > 0 and 0 <= box["y"] and box["y"] + box["height"] <= VIEW_PX[1]:
            return await page.screenshot(clip=box)
        await asyncio.sleep(0.2)
    raise AssertionError(f"the slot-error chart is not on screen: {box}")


async def main_canvas_png(page) -> bytes:
    canvas = page.locator("canvas").nth(1)  # viser's 3-D view (the first is a 0 x 0 helper)
    # Its size on the page (viser lowers the drawing resolution when frames come slowly; the
    # screenshot is taken at page pixels either way).
    box = await canvas.evaluate("c => { const r = c.getBoundingClientRect(); return [r.width, r.height]; }")
    assert box == list(VIEW_PX), f"the view does not fill the page: {box}"
    return await canvas.screenshot()


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """Fly the mission with the page open; what the page showed along the way, and the run."""
    data = yaml.safe_load(MISSION.read_text())
    data["duration_s"] = 60.0  # our choice: room for Hold and Resume before the end
    mission = parse_mission(yaml.safe_dump(data, sort_keys=False))
    base = free_udp_ports(len(mission.vehicles))
    run_dir = tmp_path_factory.mktemp("browser") / "run"
    seen: dict = {"run_dir": run_dir, "base": base, "n": len(mission.vehicles)}

    async def scenario():
        runner = MissionRunner(mission, RunOptions(speedup=None, base_port=base, log_dir=run_dir))
        dashboard = Dashboard(runner, port=free_port())  # the page is up before the fleet starts
        seen["port"] = dashboard.access.port
        seen["view"], seen["ids"] = dashboard.initial_view, list(runner.ids)
        run = None
        from playwright.async_api import async_playwright

        async with async_playwright() as p:
            browser = await p.chromium.launch(**launch_options())
            try:
                page = await browser.new_page(viewport=dict(zip(("width", "height"), VIEW_PX)))
                await page.goto(dashboard.url)
                await page.get_by_text("Mission time:").first.wait_for(timeout=PAGE_WAIT_S * 1000)
                run = asyncio.ensure_future(runner.run())
                await until(lambda: runner.status.phase == "starting formation", "the formation's start")
                runner.clock.speedup_cap = FORMATION_SPEEDUP
                await until(
                    lambda: runner.status.phase == "formation" and runner.status.mission_time_s > 3.0,
                    "3 s of formation",
                )
                await fleet_command(page, "Hold")
                await until(lambda: runner.status.phase == "holding", "the hold")
                await page_shows(page, "Hold: accepted")
                since_s = runner.clock.now_s()
                await until(lambda: runner.clock.now_s() > since_s + 2.0, "the fleet to settle in its hold")
                await click(page, page.get_by_role("checkbox", name="Labels in the scene"))  # labels off
                await asyncio.sleep(1.0)  # a frame or two of SwiftShader
                seen["canvas"] = await main_canvas_png(page)
                await page_shows(page, "OFFBOARD")  # the table is refreshed for the formation
                seen["rows"] = await page.locator("tr[data-vehicle]").all_inner_texts()
                seen["plot_before"] = await chart_png(page)
                seen["held_enu_m"] = {v.id: ned_to_enu(v.position_ned_m) for v in runner.fleet}
                held_at_s = seen["held_mission_s"] = runner.status.mission_time_s
                await fleet_command(page, "Resume")
                await until(lambda: runner.status.mission_time_s > held_at_s + 2.0, "the mission clock again")
                seen["phase_after_resume"] = runner.status.phase
                seen["plot_after"] = await chart_png(page)
                await fleet_command(page, "Land")
                await until(lambda: runner.status.phase in ("landing", "done"), "the landing")
                runner.clock.speedup_cap = None
                seen["report"] = await asyncio.wait_for(run, 120)
                seen["answers"] = await page_shows(page, "Land: every vehicle landed")
                seen["armed_after"] = [v.armed for v in runner.fleet]
                dashboard.stop()
                try:
                    await replay_pages(browser, run_dir, seen)
                except Exception as err:  # the replay's own test reports it; the flight's stand
                    seen["replay_error"] = err
            finally:
                dashboard.stop()  # a second stop is harmless
                if run is not None and not run.done():
                    run.cancel()
                    await asyncio.gather(run, return_exceptions=True)
                await browser.close()

    asyncio.run(scenario())
    return seen


async def replay_pages(browser, run_dir: Path, seen: dict) -> None:
    """The finished run's replay in a second page: loaded paused at its start, scrubbed, played."""
    from gcs.replay import start_replay

    # The live dashboard's port (free again): the same origin, so the page's scripts are cached.
    source, dashboard, controls = start_replay(run_dir, port=seen["port"], playing=False)
    seen["replay_source"] = source
    try:
        page = await browser.new_page(viewport=dict(zip(("width", "height"), VIEW_PX)))
        await page.goto(dashboard.url)
        await page.get_by_text("Replay of").first.wait_for(timeout=PAGE_WAIT_S * 1000)
        seen["replay_rows"] = await page.locator("tr[data-vehicle]").all_inner_texts()
        seen["replay_text_start"] = await panel_text(page)
        # Scrub: a click on the slider's track late in the hold (the fleet has stopped by then).
        k = next(k for k, (_, phase) in enumerate(source._phases) if phase == "holding")
        held_s = source._phases[k][0] + 0.8 * (source._phases[k + 1][0] - source._phases[k][0])
        track = page.locator(".mantine-Slider-root")
        box = await track.bounding_box()
        fraction = (held_s - source.start_s) / (source.end_s - source.start_s)
        await page.mouse.click(box["x"] + fraction * box["width"], box["y"] + box["height"] / 2)
        await until(lambda: source.status.phase == "holding", "the scrubber to reach the hold", 20.0)
        seen["replay_text_held"] = await page_shows(page, "Phase: holding")
        seen["replay_fleet_held"] = {v.id: ned_to_enu(v.position_ned_m) for v in source.fleet}
        await click(page, page.get_by_role("button", name="Play", exact=True))
        t0 = source.clock.t_s
        await until(lambda: source.clock.t_s > t0 + 0.5, "the replay to play on", 20.0)
        seen["replay_played"] = True
    finally:
        controls.stop()
        dashboard.stop()


def test_the_view_is_drawn_with_every_vehicle_where_the_camera_puts_it(flown):
    img = _image(flown["canvas"])
    assert img.std() > 5.0, "the 3-D view is blank"
    for k, vid in enumerate(flown["ids"]):
        xy = project(flown["view"], flown["held_enu_m"][vid], VIEW_PX)
        assert 0 <= xy[0] < VIEW_PX[0] and 0 <= xy[1] < VIEW_PX[1], f"{vid} is off the initial view"
        # Its colour: its body, and where its trail ends and its plan starts (its slot is near too).
        found = colour_pixels_near(img, xy, PALETTE_RGB[k], VEHICLE_SEARCH_PX)
        assert found >= 4, f"{vid} is not drawn near {xy} ({found} pixels of its colour)"


def test_the_table_lists_every_vehicle(flown):
    rows = flown["rows"]
    assert [r.split()[0] for r in rows] == flown["ids"]
    assert all("OFFBOARD" in r for r in rows), rows


def test_the_plots_advance(flown):
    def lines(png: bytes) -> np.ndarray:
        """Where the chart's coloured lines are: saturated pixels of its plot area (the legend's
        colour squares below it and the grey grid and labels left out)."""
        img = _image(png)
        area = img[int(0.15 * len(img)) : int(0.7 * len(img))]
        return area.max(axis=2) - area.min(axis=2) > 60

    before, after = lines(flown["plot_before"]), lines(flown["plot_after"])
    assert before.sum() > 30 and after.sum() > 30, "the slot-error chart draws no line"
    assert (before != after).sum() > 30, "the slot-error chart did not move on with the formation"


def test_hold_resume_and_land_from_the_fleet_buttons_act_on_every_vehicle(flown):
    assert flown["phase_after_resume"] == "formation"
    report = flown["report"]
    assert report["error"] == "landing requested by the operator"
    assert not any(flown["armed_after"]), "every vehicle landed and disarmed"
    for word in ("Hold: accepted", "Resume: accepted", "Land: every vehicle landed"):
        assert word in flown["answers"], word
    assert vehicle_processes_streaming_to(flown["base"], flown["n"]) == []


def test_the_replay_of_the_finished_run_loads_and_scrubs(flown):
    if "replay_error" in flown:
        raise flown["replay_error"]
    assert [r.split()[0] for r in flown["replay_rows"]] == flown["ids"]
    start = flown["replay_text_start"]
    assert "paused" in start and "Phase: connecting" in start
    held = flown["replay_text_held"]
    assert "Phase: holding" in held
    assert f"Mission time: {flown['held_mission_s']:.1f} s" in held
    for vid, there in flown["replay_fleet_held"].items():  # the fleet where it held in the flight
        assert np.linalg.norm(there - flown["held_enu_m"][vid]) < 1.0, vid
    assert flown["replay_played"]
