"""End-to-end: the viewer page in headless Chromium (Debian's chromium + chromedriver, driven by
selenium): place a scenario by clicking, plan, fail a joint, watch the recovery end at the goal."""

from __future__ import annotations

import math

import pytest
from browser import ARTIFACTS, chrome, require_browser
from live_server import live_server

require_browser()

from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402


@pytest.fixture(scope="module")
def server():
    with live_server() as url:
        yield url


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    yield from chrome(tmp_path_factory.mktemp("chrome"), ("--disable-gpu",))


def _click_world(browser, canvas, x, y, reach=300.0):
    w = canvas.size["width"]
    s = w / (2.2 * reach)
    # selenium offsets are from the element's centre
    ActionChains(browser).move_to_element_with_offset(canvas, x * s, -y * s).click().perform()


@pytest.mark.slow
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
    # the plan answered a token (option include_token) and the recovery came from it: no plan computed
    assert state["plan"]["plan_token"] and state["recoveryVia"] == "token" and state["lastRecoveryPlans"] == "0"
    assert "from the plan token, no re-planning" in browser.find_element(By.ID, "recovery").text
    ARTIFACTS.mkdir(exist_ok=True)
    browser.save_screenshot(str(ARTIFACTS / "viewer.png"))
    assert (ARTIFACTS / "viewer.png").stat().st_size > 10_000
