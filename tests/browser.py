"""Headless Chromium for the end-to-end viewer tests (Debian's chromium + chromedriver, driven by
selenium): one place for the skip rule and the browser's flags."""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "test-artifacts"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
#: flags of every run: headless, no network side traffic, a fixed window
FLAGS = ("--headless=new", "--no-sandbox", "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--window-size=1300,1000")


def require_browser() -> None:
    """Skip the calling test module without chromium and chromedriver (fail instead when
    ``FTPLAN_REQUIRE_BROWSER=1``, as CI sets it)."""
    if CHROMIUM and DRIVER:
        return
    if os.environ.get("FTPLAN_REQUIRE_BROWSER") == "1":
        pytest.fail("chromium and chromedriver are required (FTPLAN_REQUIRE_BROWSER=1)", pytrace=False)
    pytest.skip("chromium/chromedriver not installed (apt-get install chromium chromium-driver)", allow_module_level=True)


def chrome(profile_dir: Path, extra: tuple[str, ...] = ()) -> Iterator:
    """A headless Chromium driver with :data:`FLAGS` and ``extra`` flags (a fixture's body: yields
    the driver, quits it afterwards)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in (*FLAGS, *extra, f"--user-data-dir={profile_dir}"):
        opts.add_argument(flag)
    drv = webdriver.Chrome(service=Service(DRIVER), options=opts)
    yield drv
    drv.quit()
