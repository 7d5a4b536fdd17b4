"""The README's screenshots of the dashboard and of report.html, made by the project's own tools:
fly a mission over MAVLink (`python -m gcs run --headless`, lockstep), serve its run directory
with `gcs.replay` paused at a mission time, and photograph the page and the run's report.html in
the system chromium (gcs/web/browser.py).

    .venv/bin/python scripts/screenshots.py [MISSION] [--run-dir DIR] [--at MISSION_S] [--out DIR]

With --run-dir of a finished run, nothing is flown.
"""

from __future__ import annotations

import argparse
import asyncio
import shutil
import socket
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VIEW_PX = {"width": 1600, "height": 1000}  # the window


def fly(mission: str, run_dir: Path) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        base = s.getsockname()[1]
    cmd = [sys.executable, "-m", "gcs", "run", mission, "--headless", "--base-port", str(base)]
    run = subprocess.run([*cmd, "--log-dir", str(run_dir)], cwd=ROOT)
    if run.returncode not in (0, 1):  # 1: flown, a criterion failed; still a run to show
        raise SystemExit(f"the run failed (exit {run.returncode}); see its output above")


async def photograph(run_dir: Path, at_mission_s: float, out: Path) -> None:
    from playwright.async_api import async_playwright

    from gcs.replay import start_replay
    from gcs.web.browser import launch_options

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    source, dashboard, controls = start_replay(run_dir, port=port, playing=False)
    try:
        steps = [(r["t_s"], r["t_mission_s"]) for r in source._steps]
        t_s = next((t for t, m in steps if m >= at_mission_s), source.end_s)
        controls.seek(t_s)
        async with async_playwright() as p:
            browser = await p.chromium.launch(**launch_options())
            page = await browser.new_page(viewport=VIEW_PX)
            await page.goto(dashboard.url)
            await page.get_by_text("Replay of").first.wait_for(timeout=60_000)
            await asyncio.sleep(3.0)  # the plots' first push and a few frames of the scene
            for toast in await page.locator(".mantine-Notification-closeButton").all():
                await toast.click()  # the "software WebGL" notice
            await page.screenshot(path=str(out / "dashboard.png"))
            page = await browser.new_page(viewport={"width": 1100, "height": 1400})
            await page.goto((run_dir / "report.html").resolve().as_uri())
            await page.screenshot(path=str(out / "report_page.png"))
            await browser.close()
    finally:
        controls.stop()
        dashboard.stop()
    print(f"wrote {out / 'dashboard.png'} and {out / 'report_page.png'} from {run_dir}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mission", nargs="?", default=str(ROOT / "mission_files" / "zhao_ch4_case2.yaml"))
    ap.add_argument("--run-dir", type=Path, help="a finished run to show (default: fly MISSION into runs/)")
    ap.add_argument("--at", type=float, default=25.0, help="the mission time shown (s)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "images")
    args = ap.parse_args()
    run_dir = args.run_dir
    if run_dir is None:
        run_dir = ROOT / "runs" / f"screenshots-{Path(args.mission).stem}"
        shutil.rmtree(run_dir, ignore_errors=True)
        fly(args.mission, run_dir)
    args.out.mkdir(parents=True, exist_ok=True)
    asyncio.run(photograph(run_dir, args.at, args.out))


if __name__ == "__main__":
    main()
