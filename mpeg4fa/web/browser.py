"""Headless Chromium for the player's tests and benchmark, driven through Selenium.

The browser is the system's (Debian ``chromium`` + ``chromium-driver``, listed in
``scripts/apt-packages.txt``); nothing is downloaded. Flags: headless without GPU, so WebGL
runs on SwiftShader (software); no sandbox (CI runs as root); audio allowed to start without
a user gesture; no network traffic of Chromium's own; a fresh profile per browser.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from mpeg4fa.errors import BrowserError

__all__ = ["CHROMEDRIVER", "CHROMIUM", "CHROMIUM_FLAGS", "Browser"]

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"

CHROMIUM_FLAGS = (
    "--headless=new", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--autoplay-policy=no-user-gesture-required", "--disable-dev-shm-usage",
    "--mute-audio", "--disable-renderer-backgrounding", "--disable-background-timer-throttling",
    "--disable-backgrounding-occluded-windows", "--disable-gpu-vsync", "--disable-frame-rate-limit",
)


class Browser:
    """A headless Chromium session: ``with Browser() as b: b.driver.get(url)``."""

    def __init__(self, width: int = 800, height: int = 600) -> None:
        self.width, self.height = width, height
        self.driver = None
        self._profile: str | None = None

    def __enter__(self) -> Browser:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        for exe in (CHROMIUM, CHROMEDRIVER):
            if not Path(exe).exists():
                raise BrowserError(f"{exe} not found: apt-get install chromium chromium-driver")
        self._profile = tempfile.mkdtemp(prefix="mpeg4fa-chromium-")
        options = webdriver.ChromeOptions()
        options.binary_location = CHROMIUM
        for flag in CHROMIUM_FLAGS:
            options.add_argument(flag)
        options.add_argument(f"--user-data-dir={self._profile}")
        options.add_argument(f"--window-size={self.width},{self.height}")
        options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
        try:
            self.driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
        except Exception as exc:  # selenium raises its own types; report them as ours
            shutil.rmtree(self._profile, ignore_errors=True)
            raise BrowserError(f"cannot start Chromium: {exc}") from exc
        self.driver.set_script_timeout(120)
        return self

    def run_async(self, script: str, *args):
        """Run ``script`` (body of an async function; ``arguments`` are ``args``) and return
        what it resolves to; a rejection raises :class:`BrowserError` with its message."""
        wrapped = ("const done = arguments[arguments.length - 1];"
                   "(async (...arguments) => {" + script + "})(...Array.from(arguments)"
                   ".slice(0, -1)).then((v) => done({ok: v}), (e) => done({error: "
                   "String(e && e.stack || e)}));")
        result = self.driver.execute_async_script(wrapped, *args)
        if "error" in result:
            raise BrowserError(f"in the browser: {result['error']}")
        return result["ok"]

    def console(self) -> list[str]:
        """Browser console messages so far (for failure reports)."""
        return [entry["message"] for entry in self.driver.get_log("browser")]

    def __exit__(self, *exc) -> None:
        if self.driver is not None:
            self.driver.quit()
        if self._profile:
            shutil.rmtree(self._profile, ignore_errors=True)
