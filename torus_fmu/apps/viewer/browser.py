"""A real headless browser for the HTML viewer: Debian's chromium through selenium.

Used by the viewer's tests and by ``torus-fmu bench``. playwright cannot be used here (its
browser download is blocked); selenium drives the system's ``chromium`` with Debian's
``chromedriver`` (package ``chromium-driver``), with no download of its own.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path
from typing import Any

__all__ = ["BrowserUnavailable", "chromedriver", "chromium", "missing", "open_browser",
           "open_viewer"]

#: collects uncaught errors and rejected promises from the page's first script on
ERROR_HOOK = (
    "window.__errors = [];"
    "window.addEventListener('error', e => window.__errors.push(String(e.message)));"
    "window.addEventListener('unhandledrejection',"
    " e => window.__errors.push('unhandled rejection: ' + String(e.reason)));")


class BrowserUnavailable(RuntimeError):
    """No headless browser here (the reason says what is missing)."""


def _tool(env: str, *names: str) -> str | None:
    """The program ``$env`` names (when set), else the first of ``names`` on PATH."""
    if os.environ.get(env):
        return os.environ[env] if Path(os.environ[env]).is_file() else None
    return next((p for p in map(shutil.which, names) if p), None)


def chromium() -> str | None:
    """The chromium binary: ``$TORUS_CHROMIUM``, else ``chromium`` on PATH."""
    return _tool("TORUS_CHROMIUM", "chromium", "chromium-browser")


def chromedriver() -> str | None:
    """Its driver: ``$TORUS_CHROMEDRIVER``, else ``chromedriver`` on PATH."""
    return _tool("TORUS_CHROMEDRIVER", "chromedriver")


def missing() -> str | None:
    """What is missing for a headless browser and how to get it, or ``None`` when it is
    all there."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return ("the selenium package is not installed (the test extra: "
                "pip install -e '.[test]')")
    if not chromium():
        return ("Debian's chromium is not installed (sudo apt-get install chromium "
                "chromium-driver, or set TORUS_CHROMIUM to a chromium binary)")
    if not chromedriver():
        return ("Debian's chromium-driver is not installed (sudo apt-get install "
                "chromium-driver, or set TORUS_CHROMEDRIVER to a chromedriver matching the "
                "chromium)")
    return None


def open_browser(width: int = 1280, height: int = 720) -> Any:
    """A headless chromium (selenium WebDriver) with :data:`ERROR_HOOK` installed.

    WebGL runs on SwiftShader, chromium's software renderer (no GPU needed).
    """
    why = missing()
    if why:
        raise BrowserUnavailable(f"no headless browser: {why}")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium()
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
                "--enable-unsafe-swiftshader", f"--window-size={width},{height}",
                "--hide-scrollbars"):
        opts.add_argument(arg)
    for attempt in range(3):  # chromedriver's session start can time out on a busy machine
        try:
            driver = webdriver.Chrome(service=Service(chromedriver()),
                                      options=opts)
            break
        except Exception:  # noqa: BLE001 - selenium's WebDriverException and OS errors
            if attempt == 2:
                raise
            time.sleep(1.0)
    driver.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": ERROR_HOOK})
    return driver


def open_viewer(driver: Any, path: str | Path, timeout: float = 120.0) -> float:
    """Load a viewer page and wait until it has drawn its first pose; seconds taken."""
    t0 = time.perf_counter()
    driver.get(Path(path).resolve().as_uri())
    while not driver.execute_script("return !!(window.torusViewer && window.torusViewer.ready)"):
        errors = driver.execute_script("return window.__errors")
        if errors:
            raise RuntimeError(f"the viewer {path} failed to open: {'; '.join(errors)}")
        if time.perf_counter() - t0 > timeout:
            raise TimeoutError(f"the viewer {path} was not ready after {timeout:g} s")
        time.sleep(0.02)
    return time.perf_counter() - t0


def play_frames(driver: Any, count: int) -> float:
    """Step the viewer through ``count`` successive poses as fast as it draws them;
    seconds taken (each pose is one Plotly.update of the wheel, cursor and track)."""
    return driver.execute_async_script(
        "const done = arguments[arguments.length - 1], n = arguments[0];"
        "const v = window.torusViewer, t0 = performance.now();"
        "let k = 0; function next() { if (k >= n) { done((performance.now() - t0) / 1000);"
        " return; } v.show((v.current + 1) % v.n).then(() => { k++; next(); }); } next();",
        count)
