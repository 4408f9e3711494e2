"""End-to-end: the viewer's 3-D tab in headless Chromium (Debian's chromium + chromedriver, driven by
selenium; WebGL through SwiftShader): the Panda preset in a generated shelf cell, a plan from the
start task point, a locked joint, and the recovery's end checked at the goal by the page and by the
independent DH forward kinematics of tests/independent.py; the Panda's URDF file with its SRDF file,
allowed pairs and a MoveIt ``.scene`` file given through the page's inputs (what the page sends, the
boxes it draws, the recovery from the plan token); the server's problems shown on the page."""

from __future__ import annotations

import math
from pathlib import Path

import httpx
import numpy as np
import pytest
from browser import ARTIFACTS, ROOT, chrome, require_browser
from independent import panda_flange
from live_server import live_server
from scipy.spatial.transform import Rotation

require_browser()

from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import Select, WebDriverWait  # noqa: E402

#: the cell and the goal offset [m] from the start tool point for which the plan from the start task
#: point is guaranteed (the cell's own goals fail the necessary condition: see the README)
KIND, SEED, GOAL_OFFSET = "shelf", 0, (0.0, 0.03, 0.0)
#: the Panda preset's own description files: the URDF (collision primitives) and the SRDF
PANDA_DATA = ROOT / "solver" / "robots" / "data" / "panda"
PANDA_URDF, PANDA_SRDF = PANDA_DATA / "panda_collision.urdf", PANDA_DATA / "panda.srdf"


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with live_server(FTPLAN_DATA_DIR=str(tmp_path_factory.mktemp("robots"))) as url:
        yield url


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    yield from chrome(tmp_path_factory.mktemp("chrome3d"), ("--use-angle=swiftshader", "--enable-unsafe-swiftshader"))


def _text(d, element_id: str) -> str:
    return d.find_element(By.ID, element_id).text


def _open(browser, server: str) -> None:
    browser.get("about:blank")
    browser.get(server + "/#3d")
    WebDriverWait(browser, 120).until(lambda d: "n = 7 joints" in _text(d, "s-status"))


def _generate_cell(browser) -> None:
    Select(browser.find_element(By.ID, "s-kind")).select_by_value(KIND)
    seed = browser.find_element(By.ID, "s-seed")
    seed.clear()
    seed.send_keys(str(SEED))
    browser.find_element(By.ID, "s-cell").click()
    WebDriverWait(browser, 120).until(lambda d: "obstacles; start" in _text(d, "s-status"))
    state = browser.execute_script("return window.ftplan3d")
    assert len(state["obstacles"]) >= 5 and len(state["q"]) == 7


def _run_recovery(browser, server: str, joint: int, at: float) -> dict:
    _open(browser, server)
    _generate_cell(browser)
    return _plan_and_fail(browser, joint, at)


def _plan_and_fail(browser, joint: int, at: float) -> dict:
    """From the cell's start task point to a goal GOAL_OFFSET beside it: plan, lock ``joint`` at
    fraction ``at``, wait for the recovery's animation to end."""
    # the arm is drawn at the cell's start: the page's geometry is the start configuration's
    WebDriverWait(browser, 60).until(lambda d: d.execute_script(
        "const s = window.ftplan3d; return s.geo && s.q.every((v, i) => Math.abs(v - window.ftplan3d.lastDrawn[i]) < 1e-12)"))
    start_task = browser.execute_script("return window.ftplan3d.geo.task")
    goal = [v + (GOAL_OFFSET[i] if i < 3 else 0.0) for i, v in enumerate(start_task)]
    box = browser.find_element(By.ID, "s-goal")
    box.clear()
    box.send_keys(str(goal))
    browser.find_element(By.CSS_SELECTOR, "input[name=s-from][value=task]").click()
    browser.find_element(By.ID, "s-plan").click()
    WebDriverWait(browser, 180).until(lambda d: not _text(d, "s-status").startswith("Planning"))
    assert _text(browser, "s-status").startswith("guaranteed:"), _text(browser, "s-status")
    WebDriverWait(browser, 60).until(lambda d: d.find_element(By.ID, "s-fail").is_enabled())
    return {"goal": goal, "state": _fail(browser, joint, at)}


def _fail(browser, joint: int, at: float) -> dict:
    """Lock ``joint`` at fraction ``at`` of the nominal path; the page's state once the recovery is drawn."""
    Select(browser.find_element(By.ID, "s-joint")).select_by_value(str(joint))
    browser.execute_script("const e = document.getElementById('s-at'); e.value = arguments[0]; e.dispatchEvent(new Event('input'));", at)
    browser.find_element(By.ID, "s-fail").click()
    WebDriverWait(browser, 180).until(lambda d: d.execute_script("return window.ftplan3d.recoveryDone")
                                      or _text(d, "s-recovery").startswith("Error"))
    return browser.execute_script("return window.ftplan3d")


@pytest.mark.slow
def test_panda_shelf_plan_fail_and_recover_in_3d(server, browser):
    joint = 3
    out = _run_recovery(browser, server, joint=joint, at=0.5)
    state, goal = out["state"], out["goal"]
    assert state["recoveryDone"], _text(browser, "s-recovery")
    end = state["recoveryEnd"]
    # the page's own check, from the geometry endpoint's tool frame
    assert end["position_error"] < 1e-3 and end["rotation_error"] < 1e-3
    assert "reached the goal" in _text(browser, "s-recovery")
    el = browser.find_element(By.ID, "s-recovery")
    assert el.get_attribute("data-done") == "1" and float(el.get_attribute("data-position-error")) < 1e-3
    # independent: the manufacturer's DH table (tests/independent.py) at the recovery's last configuration
    q_end = np.array(end["configuration"])
    T = panda_flange(q_end)
    assert np.linalg.norm(T[:3, 3] - np.array(goal[:3])) < 1e-3
    R_goal = Rotation.from_rotvec(goal[3:6]).as_matrix()
    angle = math.acos(max(-1.0, min(1.0, (np.trace(R_goal.T @ T[:3, :3]) - 1) / 2)))
    assert angle < 1e-3
    # the locked joint kept its value along the recovery
    rec = np.array(state["recovery"]["path"])
    assert np.ptp(rec[:, joint]) < 1e-9 and abs(rec[0, joint] - state["recovery"]["locked_value"]) < 1e-9
    # the plan answered a token and the recovery came from it: no plan computed (x-ftplan-plans: 0)
    assert state["plan"]["plan_token"], state["plan"].get("plan_token_reason")
    last = _calls(state, "/v1/plans/recovery")[-1]
    assert set(last["body"]) == {"plan_token", "failure"} and last["status"] == 200 and last["plans"] == "0"
    assert "From the plan token (no re-planning)." in _text(browser, "s-recovery")
    ARTIFACTS.mkdir(exist_ok=True)
    browser.save_screenshot(str(ARTIFACTS / "viewer-3d.png"))
    assert (ARTIFACTS / "viewer-3d.png").stat().st_size > 20_000


@pytest.mark.slow
def test_plan_from_the_cell_start_configuration_shows_the_api_status(server, browser):
    """The cell's start configuration itself fails the necessary condition (the page shows the
    API's status and reason, and offers no failure)."""
    browser.get("about:blank")
    browser.get(server + "/#3d")
    WebDriverWait(browser, 120).until(lambda d: "n = 7 joints" in _text(d, "s-status"))
    browser.find_element(By.ID, "s-cell").click()
    WebDriverWait(browser, 120).until(lambda d: "obstacles; start" in _text(d, "s-status"))
    browser.find_element(By.ID, "s-plan").click()
    WebDriverWait(browser, 180).until(lambda d: not _text(d, "s-status").startswith("Planning"))
    status = browser.execute_script("return window.ftplan3d.plan && window.ftplan3d.plan.status")
    assert status == "necessary_condition_failed"
    assert _text(browser, "s-status").startswith("necessary_condition_failed: ")
    assert not browser.find_element(By.ID, "s-fail").is_enabled()


def _calls(state: dict, path: str) -> list[dict]:
    return [e for e in state["requests"] if e["path"] == path]


def _rz(angle: float) -> Rotation:
    return Rotation.from_rotvec([0.0, 0.0, angle])


def _dot_scene(boxes: list[dict], object_yaw: float = math.pi / 2, offset=(0.1, -0.2, 0.05)) -> str:
    """A MoveIt ``.scene`` file (the newer format: object poses) holding ``boxes`` (center,
    half_extents; axis-aligned in the base frame): each object is posed at its box's centre plus
    ``offset``, turned by ``object_yaw`` about z, and its one box shape posed inside it so that the
    box lands back at its centre, axis-aligned (shape pose = object pose^-1 * box pose)."""
    R_o = _rz(object_yaw)
    lines = ["viewer test scene"]
    for k, b in enumerate(boxes):
        c, h = np.asarray(b["center"]), np.asarray(b["half_extents"])
        p_o = c + np.asarray(offset)
        p_s = R_o.inv().apply(c - p_o)
        q_o, q_s = R_o.as_quat(), R_o.inv().as_quat()
        lines += [f"* box {k}", " ".join(map(repr, p_o.tolist())), " ".join(map(repr, q_o.tolist())), "1",
                  "box", " ".join(repr(2 * v) for v in h.tolist()), " ".join(map(repr, p_s.tolist())),
                  " ".join(map(repr, q_s.tolist())), "0.5 0.5 0.5 1", "0"]
    lines.append(".")
    return "\n".join(lines) + "\n"


def _load_urdf(browser, urdf: Path, srdf: Path | None, allowed: str) -> None:
    robot = Select(browser.find_element(By.ID, "s-robot"))
    if robot.first_selected_option.get_attribute("value") != "urdf":
        robot.select_by_value("urdf")
        WebDriverWait(browser, 30).until(lambda d: "Paste a URDF" in _text(d, "s-status"))
    browser.find_element(By.ID, "s-urdf-file").send_keys(str(urdf))
    WebDriverWait(browser, 30).until(lambda d: d.find_element(By.ID, "s-urdf").get_attribute("value").startswith("<?xml")
                                     or "<robot" in d.find_element(By.ID, "s-urdf").get_attribute("value"))
    for element_id, value in (("s-base", "panda_link0"), ("s-tip", "panda_link8")):
        box = browser.find_element(By.ID, element_id)
        box.clear()
        box.send_keys(value)
    Select(browser.find_element(By.ID, "s-task")).select_by_value("pose")
    if srdf is not None:
        browser.find_element(By.ID, "s-srdf-file").send_keys(str(srdf))
        WebDriverWait(browser, 30).until(lambda d: srdf.name in _text(d, "s-srdf-name"))
    pairs = browser.find_element(By.ID, "s-allowed")
    pairs.clear()
    if allowed:
        pairs.send_keys(allowed)
    browser.execute_script("document.getElementById('s-status').textContent = ''")
    browser.find_element(By.ID, "s-load-urdf").click()
    WebDriverWait(browser, 120).until(lambda d: _text(d, "s-status").startswith(("urdf: n = 7 joints", "Error")))


@pytest.mark.slow
def test_urdf_srdf_allowed_pairs_and_a_scene_file_through_the_inputs(server, browser, tmp_path):
    """The Panda's URDF and SRDF files, one allowed pair and a ``.scene`` file of the shelf cell's
    boxes given through the page's inputs: the plan request carries them, the page draws the boxes
    where the file puts them (computed here from the file's poses), the plan is guaranteed and the
    recovery comes from the plan token without re-planning, ending at the goal by the independent
    forward kinematics."""
    srdf_text = PANDA_SRDF.read_text()
    robot = {"type": "urdf", "urdf": PANDA_URDF.read_text(), "base_link": "panda_link0", "tip_link": "panda_link8",
             "task": "pose", "srdf": srdf_text}
    cell = httpx.post(server + "/v1/cells", json={"robot": robot, "kind": KIND, "seed": SEED}, timeout=120).json()
    boxes = [o for o in cell["obstacles"] if o["type"] == "box"]
    assert len(boxes) == len(cell["obstacles"]) >= 5 and all(o["orientation"] in (None, [0, 0, 0, 1]) for o in boxes)
    scene_text = _dot_scene(boxes)
    scene_file = tmp_path / "shelf.scene"
    scene_file.write_text(scene_text)

    _open(browser, server)
    _load_urdf(browser, PANDA_URDF, PANDA_SRDF, "panda_link0 panda_link1")
    status = _text(browser, "s-status")
    n_disabled = srdf_text.count("<disable_collisions")
    assert status.startswith("urdf: n = 7 joints, pose task.") and f"panda.srdf ({n_disabled} disabled pairs)" in status
    assert "1 allowed pair" in status
    _generate_cell(browser)
    browser.find_element(By.ID, "s-scene-file").send_keys(str(scene_file))
    WebDriverWait(browser, 60).until(lambda d: _text(d, "s-status").startswith(("MoveIt scene shelf.scene", "Error")))
    assert _text(browser, "s-status") == f"MoveIt scene shelf.scene: {len(boxes)} primitives.", _text(browser, "s-status")

    # what the three.js scene draws: one box mesh per box of the file, at the pose the file gives it
    drawn = browser.execute_script("return window.ftplan3dView()")
    assert drawn["meshes"]["obstacles"] == len(boxes) and len(drawn["obstacles"]) == len(boxes)
    for b, d in zip(boxes, drawn["obstacles"]):
        assert d["type"] == "box" and d["meshes"] == 1
        assert np.allclose(d["position"], b["center"], atol=1e-9)
        assert np.allclose(d["size"], 2 * np.asarray(b["half_extents"]), atol=1e-9)
        assert abs(abs(d["quaternion"][3]) - 1.0) < 1e-9  # the object's yaw and the shape's undo each other

    out = _plan_and_fail(browser, joint=3, at=0.5)
    state, goal = out["state"], out["goal"]
    assert state["recoveryDone"], _text(browser, "s-recovery")
    plan_call = _calls(state, "/v1/plans")[-1]
    sent = plan_call["body"]
    assert plan_call["status"] == 200 and sent["moveit_scene"] == scene_text and "obstacles" not in sent
    assert sent["robot"]["srdf"] == srdf_text and sent["robot"]["allowed_collisions"] == [["panda_link0", "panda_link1"]]
    assert sent["robot"]["type"] == "urdf" and sent["options"]["include_token"] is True
    rec_call = _calls(state, "/v1/plans/recovery")[-1]
    assert rec_call["status"] == 200 and rec_call["plans"] == "0"
    assert rec_call["body"] == {"plan_token": state["plan"]["plan_token"], "failure": {"joint": 3, "at": 0.5}}
    assert "From the plan token (no re-planning)." in _text(browser, "s-recovery")
    # the recovery's end at the goal by the manufacturer's DH table (tests/independent.py)
    T = panda_flange(np.array(state["recoveryEnd"]["configuration"]))
    assert np.linalg.norm(T[:3, 3] - np.array(goal[:3])) < 1e-3
    R_goal = Rotation.from_rotvec(goal[3:6]).as_matrix()
    assert math.acos(max(-1.0, min(1.0, (np.trace(R_goal.T @ T[:3, :3]) - 1) / 2))) < 1e-3
    # the boxes are still drawn after the plan and the recovery
    assert browser.execute_script("return window.ftplan3dView()")["meshes"]["obstacles"] == len(boxes)

    # a token the server refuses (one character of its payload altered: the signature fails), then a plan
    # without a token: the page recovers by the plan request with the failure (the old form) and says why
    token = state["plan"]["plan_token"]
    head, payload, sig = token.rsplit(".", 2)
    k = len(payload) // 2
    altered = ".".join((head, payload[:k] + ("B" if payload[k] == "A" else "A") + payload[k + 1:], sig))
    cases = ((altered, None, "Re-planned: the server refused the plan token (signature)."),
             (None, "no plan token: taken away by the test", "Re-planned: no plan token: taken away by the test."))
    for tok, reason, says in cases:
        browser.execute_script("const p = window.ftplan3d.plan; p.plan_token = arguments[0]; p.plan_token_reason = arguments[1];", tok, reason)
        state = _fail(browser, joint=3, at=0.5)
        assert state["recoveryDone"], _text(browser, "s-recovery")
        assert says in _text(browser, "s-recovery") and state["recoveryEnd"]["position_error"] < 1e-3
        replanned = _calls(state, "/v1/plans/recovery")[-1]
        assert replanned["status"] == 200 and "plan_token" not in replanned["body"]
        assert replanned["body"] == {**sent, "failure": {"joint": 3, "at": 0.5}}
        if tok is not None:  # the refused token was sent first, and answered 422
            refused = _calls(state, "/v1/plans/recovery")[-2]
            assert refused["body"]["plan_token"] == altered and refused["status"] == 422


@pytest.mark.slow
def test_the_servers_problems_are_shown_on_the_page(server, browser, tmp_path):
    """A broken ``.scene`` file, a scene in an unknown frame and an allowed pair naming no link: the
    page shows the server's problem detail (fetched here from the API directly) and keeps the scene
    it had; a malformed pair line is refused by the page before any request."""
    bad_scene = "broken\n* a\n1\nbox\n1 1\n"
    unknown_frame = ("world:\n  collision_objects:\n  - id: box\n    header: {frame_id: camera_link}\n"
                     "    primitives: [{type: 1, dimensions: [0.1, 0.1, 0.1]}]\n    primitive_poses: [{position: {x: 0.5, y: 0, z: 0.2}}]\n")

    def detail(body: dict) -> str:
        r = httpx.post(server + "/v1/robots/geometry", json={"configurations": [], **body}, timeout=120)
        assert r.status_code == 422 and r.headers["content-type"].startswith("application/problem+json")
        return r.json()["detail"]

    _open(browser, server)
    _generate_cell(browser)
    n_cell = len(browser.execute_script("return window.ftplan3d.obstacles"))
    scene_file = tmp_path / "broken.scene"
    scene_file.write_text(bad_scene)
    browser.find_element(By.ID, "s-scene-file").send_keys(str(scene_file))
    WebDriverWait(browser, 60).until(lambda d: _text(d, "s-status").startswith("Error"))
    expected = detail({"robot": {"preset": "panda"}, "moveit_scene": bad_scene})
    assert expected.startswith(".scene file: ")
    assert _text(browser, "s-status") == f"Error: Invalid input: {expected} (the scene is unchanged)"
    assert browser.execute_script("return window.ftplan3d.moveit") is None
    assert browser.execute_script("return window.ftplan3dView()")["meshes"]["obstacles"] == n_cell

    box = browser.find_element(By.ID, "s-scene-text")
    box.clear()
    browser.execute_script("document.getElementById('s-scene-text').value = arguments[0]", unknown_frame)
    browser.find_element(By.ID, "s-use-moveit").click()
    expected = detail({"robot": {"preset": "panda"}, "moveit_scene": unknown_frame})
    assert "camera_link" in expected
    WebDriverWait(browser, 60).until(lambda d: expected in _text(d, "s-status"))
    assert _text(browser, "s-status").startswith("Error: Invalid input: ")

    _load_urdf(browser, PANDA_URDF, None, "panda_link0")
    assert _text(browser, "s-status") == 'Error: allowed pairs, line 1: give two link names ("linkA linkB"), got "panda_link0"'
    _load_urdf(browser, PANDA_URDF, None, "panda_link0 no_such_link")
    robot = {"type": "urdf", "urdf": PANDA_URDF.read_text(), "base_link": "panda_link0", "tip_link": "panda_link8", "task": "pose",
             "allowed_collisions": [["panda_link0", "no_such_link"]]}
    expected = detail({"robot": robot})
    assert "no_such_link" in expected
    assert _text(browser, "s-status") == f"Error: Invalid robot: {expected}"


@pytest.mark.slow
def test_a_registered_robot_by_its_id(server, browser):
    """A robot registered over HTTP (the Panda's URDF and SRDF) loads by its id: the page's requests
    carry only the id, and the arm it draws is the description's (the geometry the API answers for
    the full description); an unknown id shows the server's 404."""
    robot = {"type": "urdf", "urdf": PANDA_URDF.read_text(), "base_link": "panda_link0", "tip_link": "panda_link8",
             "task": "pose", "srdf": PANDA_SRDF.read_text()}
    reg = httpx.post(server + "/v1/robots", json={"robot": robot}, timeout=120)
    assert reg.status_code in (200, 201), reg.text
    rid = reg.json()["robot_id"]
    missing = httpx.get(server + "/v1/robots/" + "0" * 32, timeout=30)
    assert missing.status_code == 404
    _open(browser, server)
    Select(browser.find_element(By.ID, "s-robot")).select_by_value("registered")
    WebDriverWait(browser, 30).until(lambda d: "Give the id" in _text(d, "s-status"))
    for given, expect in (("0" * 32, f"Error: {missing.json()['title']}: {missing.json()['detail']}"), (rid, "registered: n = 7 joints")):
        box = browser.find_element(By.ID, "s-robot-id")
        box.clear()
        box.send_keys(given)
        browser.execute_script("document.getElementById('s-status').textContent = ''")
        browser.find_element(By.ID, "s-load-id").click()
        WebDriverWait(browser, 120).until(lambda d: _text(d, "s-status").startswith(("registered: n =", "Error")))
        assert _text(browser, "s-status").startswith(expect), _text(browser, "s-status")
    assert "self-collision pairs from srdf" in _text(browser, "s-status")
    WebDriverWait(browser, 60).until(lambda d: d.execute_script("const s = window.ftplan3d; return !!s.geo && s.lastDrawn !== null"))
    state = browser.execute_script("return window.ftplan3d")
    assert state["robot"] == {"robot_id": rid}
    geo_calls = _calls(state, "/v1/robots/geometry")
    assert geo_calls and all(c["body"]["robot"] == {"robot_id": rid} for c in geo_calls[-2:])
    direct = httpx.post(server + "/v1/robots/geometry", json={"robot": robot, "configurations": [state["lastDrawn"]]}, timeout=120).json()
    page = state["geo"]
    assert len(page["capsules"]) == len(direct["configurations"][0]["capsules"])
    for a, b in zip(page["capsules"], direct["configurations"][0]["capsules"]):
        assert a["link"] == b["link"] and np.allclose(a["a"], b["a"], atol=1e-12) and np.allclose(a["b"], b["b"], atol=1e-12)
