"""End-to-end: the viewer page in headless Chromium (Debian's chromium + chromedriver, driven by
selenium): place a scenario by clicking, plan, fail a joint, watch the recovery end at the goal."""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import pytest
from live_server import live_server

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "test-artifacts"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")

if not (CHROMIUM and DRIVER):
    if os.environ.get("FTPLAN_REQUIRE_BROWSER") == "1":
        pytest.fail("chromium and chromedriver are required (FTPLAN_REQUIRE_BROWSER=1)", pytrace=False)
    pytest.skip("chromium/chromedriver not installed (apt-get install chromium chromium-driver)", allow_module_level=True)

from selenium import webdriver  # noqa: E402
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402


@pytest.fixture(scope="module")
def server():
    with live_server() as url:
        yield url


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--window-size=1300,1000", f"--user-data-dir={tmp_path_factory.mktemp('chrome')}"):
        opts.add_argument(flag)
    drv = webdriver.Chrome(service=Service(DRIVER), options=opts)
    yield drv
    drv.quit()


def _click_world(browser, canvas, x, y, reach=300.0):
    w = canvas.size["width"]
    s = w / (2.2 * reach)
    # selenium offsets are from the element's centre
    ActionChains(browser).move_to_element_with_offset(canvas, x * s, -y * s).click().perform()


def test_plan_fail_and_recover_in_the_browser(server, browser):
    browser.get(server + "/")
    canvas = browser.find_element(By.ID, "workspace")
    start, goal = (150.0, 0.0), (100.0, 120.0)
    browser.find_element(By.CSS_SELECTOR, "input[value=start]").click()
    _click_world(browser, canvas, *start)
    browser.find_element(By.CSS_SELECTOR, "input[value=goal]").click()
    _click_world(browser, canvas, *goal)
    browser.find_element(By.CSS_SELECTOR, "input[value=obstacle]").click()
    _click_world(browser, canvas, -150.0, 50.0)
    state = browser.execute_script("return window.ftplanState")
    assert len(state["obstacles"]) == 1
    assert math.dist(state["start"], start) < 2 and math.dist(state["goal"], goal) < 2
    browser.find_element(By.ID, "plan").click()
    WebDriverWait(browser, 60).until(lambda d: "guaranteed" in d.find_element(By.ID, "status").text)
    WebDriverWait(browser, 60).until(lambda d: d.find_element(By.ID, "jointspace").get_attribute("src"))
    browser.find_element(By.ID, "fail").click()
    WebDriverWait(browser, 60).until(lambda d: d.execute_script("return window.ftplanState.animating"))
    WebDriverWait(browser, 120).until(lambda d: d.execute_script("return window.ftplanState.recoveryDone"))
    state = browser.execute_script("return window.ftplanState")
    assert math.dist(state["recoveryEndTip"], state["goal"]) < 1e-3
    assert "reached the goal" in browser.find_element(By.ID, "recovery").text
    ARTIFACTS.mkdir(exist_ok=True)
    browser.save_screenshot(str(ARTIFACTS / "viewer.png"))
    assert (ARTIFACTS / "viewer.png").stat().st_size > 10_000
