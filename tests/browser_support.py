"""Headless Chromium for the browser tests (Debian's ``chromium`` + ``chromium-driver``).

:func:`chromium` starts a real headless Chromium through selenium with the system ChromeDriver
(nothing is downloaded: the driver path is given, so selenium's manager never runs); software
WebGL (SwiftShader) is switched on so three.js renders without a GPU. The test skips with a
reason when Chromium, ChromeDriver or selenium is missing (``.ci/run`` installs Chromium).
"""

from __future__ import annotations

import shutil
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-dev-shm-usage",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-quic",
    "--no-first-run",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--window-size=1400,1000",
)


@contextmanager
def chromium() -> Iterator:
    """A selenium ``WebDriver`` of headless Chromium; quits it afterwards."""
    if CHROMIUM is None or CHROMEDRIVER is None:
        pytest.skip(
            "Debian's chromium and chromium-driver are not installed (.ci/run installs them)"
        )
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium (dev extra) missing")
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="gesturegen-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in (*FLAGS, f"--user-data-dir={profile}"):
        opts.add_argument(flag)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    driver.set_page_load_timeout(60)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def wait_for(check: Callable[[], object], timeout: float = 60.0, what: str = "condition"):
    """Poll ``check`` until it returns a truthy value (returned) or fail after ``timeout`` s."""
    end = time.monotonic() + timeout
    while True:
        value = check()
        if value:
            return value
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(0.1)


def save_screenshot(driver, path: Path) -> Path:
    """The page as PNG at ``path`` (folders made)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    driver.save_screenshot(str(path))
    return path
