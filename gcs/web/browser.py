"""The system chromium for the dashboard's browser tests and the README's screenshots (Playwright
for Python drives it; Playwright's own browser download is not used).

Headless, with WebGL on SwiftShader (the CPU): ANGLE's SwiftShader backend, allowed explicitly
(chromium refuses software WebGL otherwise), and the GPU block list ignored.
"""

from __future__ import annotations

import os
import shutil

CHROMIUM_ARGS = (
    "--headless=new",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
)
HOW_TO_ENABLE = (
    "the browser needs Debian's chromium and Playwright for Python: `apt-get install chromium` and "
    "`pip install -e '.[test]'` (or set CHROMIUM=/path/to/chromium); .ci/run installs chromium"
)


def chromium_path() -> str | None:
    """CHROMIUM, else `chromium` (or `chromium-browser`) on PATH; None when there is none."""
    return os.environ.get("CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")


def playwright_available() -> bool:
    try:
        import playwright.async_api  # noqa: F401
    except ImportError:
        return False
    return True


def launch_options() -> dict:
    """Keyword arguments of Playwright's chromium.launch for the system browser."""
    path = chromium_path()
    if path is None or not playwright_available():
        raise RuntimeError(HOW_TO_ENABLE)
    return {"executable_path": path, "args": list(CHROMIUM_ARGS), "headless": True}
