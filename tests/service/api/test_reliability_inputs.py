"""Regressions of an outside attack on the API's input handling: each request below was answered
500, or accepted although wrong, or answered with the wrong problem code.  Each is now a 4xx
problem+json that says what is wrong, and the server keeps answering."""

from __future__ import annotations

import json
import socket
import time

import httpx
import pytest
from arms import four_joint_urdf
from fastapi.testclient import TestClient
from live_server import abandon, live_server

from ftplan.service.app import create_app
from ftplan.service.settings import Settings

ARM = four_joint_urdf('<collision><origin xyz="0 0 0.05"/><geometry><sphere radius="0.02"/></geometry></collision>', declaration=True)


def _robot(urdf: str) -> dict:
    # the tool off joint 4's axis, so that every joint moves the task point
    return {"type": "urdf", "urdf": urdf, "base_link": "base", "tip_link": "l4", "tool": [0.0, 0.0, 0.15]}


@pytest.fixture(scope="module")
def client():
    app = create_app(Settings(workers=1, max_queue=8, warm_workers=False))
    with TestClient(app) as c:
        yield c


def _problem(r, status: int, code: str, *needles: str) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    assert body["code"] == code, body
    for needle in needles:
        assert needle in body["detail"], body
    return body


def _ft(robot: dict) -> dict:
    return {"robot": robot, "configurations": [[0.1, 0.2, 0.3, 0.4]]}


@pytest.mark.slow
def test_the_arm_itself_is_accepted(client):
    r = client.post("/v1/failure-tolerance", json=_ft(_robot(ARM)))
    assert r.status_code == 200, r.text


@pytest.mark.slow
@pytest.mark.parametrize(
    "old, new, needle",
    [
        ('<axis xyz="1 0 0"/>', '<axis xyz="0 1"/>', "needs 3 finite values"),  # was a CasADi error, 500
        ('<axis xyz="1 0 0"/>', '<axis xyz="1e308 1e308 1e308"/>', None),  # was normalised to a zero axis
        ('lower="-3.0" upper="3.0"', 'lower="-1e308" upper="1e308"', "within +-100"),  # was "kinematics produced NaN"
        ('<sphere radius="0.02"/>', '<sphere radius="1e308"/>', "<= 1e+06"),
        ('<origin xyz="0 0 0.05"/>', '<origin xyz="1e308 0 0.05"/>', "within +-1e+06"),
        ('<link name="l3"/>', '<link name="l3"/><link name="l3"/>', "more than one link named 'l3'"),
    ],
)
def test_urdf_values_out_of_range_are_refused_or_read_right(client, old, new, needle):
    assert old in ARM
    r = client.post("/v1/failure-tolerance", json=_ft(_robot(ARM.replace(old, new, 1))))
    if needle is None:
        # a huge axis is a direction like any other: the same answer as the axis (1, 1, 1)
        assert r.status_code == 200, r.text
        ref = client.post("/v1/failure-tolerance", json=_ft(_robot(ARM.replace(old, '<axis xyz="1 1 1"/>', 1))))
        assert ref.json()["k_fm"][0] > 1e-3  # a zero axis would make k_fm 0
        assert r.json()["k_fm"] == pytest.approx(ref.json()["k_fm"], rel=1e-12)
        return
    _problem(r, 422, "invalid-robot", needle)


def test_a_doctype_written_in_utf7_is_refused(client):
    """The DOCTYPE check read the text as it is; lxml, which reads the URDF, honours a declared
    UTF-7 and would see the entity declaration.  Any declared encoding but UTF-8/ASCII is refused."""
    hidden = "+ADw-+ACE-DOCTYPE robot +AFs-+ADw-+ACE-ENTITY x +ACI-boom+ACI-+AD4-+AF0-+AD4-"
    urdf = '<?xml version="1.0" encoding="UTF-7"?>' + hidden + ARM.split("?>", 1)[1]
    _problem(client.post("/v1/failure-tolerance", json=_ft(_robot(urdf))), 422, "invalid-robot", "encoding 'UTF-7'")
    # the same document declared as UTF-8 is fine
    ok = '<?xml version="1.0" encoding="utf-8"?>' + ARM.split("?>", 1)[1]
    assert client.post("/v1/failure-tolerance", json=_ft(_robot(ok))).status_code == 200


def _deep(levels: int) -> dict:
    node: dict = {"name": "leaf"}
    for _ in range(levels):
        node = {"a": node}
    return node


@pytest.mark.parametrize("levels", [210, 260, 600])
def test_a_deeply_nested_scene_is_a_clear_422(client, levels):
    scene = _deep(levels)
    body = {"robot": {"preset": "panda"}, "start_configuration": [0, -0.785, 0, -2.356, 0, 1.571, 0.785], "goal": [0.3, 0, 0.5, 3.14, 0, 0],
            "moveit_scene": scene}
    _problem(client.post("/v1/plans", json=body), 422, "invalid-request", "nested more than 32 levels")
    geo = {"robot": {"preset": "panda"}, "configurations": [[0, 0, 0, -1.5, 0, 1.5, 0]], "moveit_scene": scene}
    _problem(client.post("/v1/robots/geometry", json=geo), 422, "invalid-request", "nested more than 32 levels")


@pytest.mark.parametrize("seed", ['"5"', "5.0", "true"])
def test_cell_seed_is_a_strict_integer(client, seed):
    body = '{"robot": {"preset": "panda"}, "kind": "table", "seed": ' + seed + '}'
    _problem(client.post("/v1/cells", content=body, headers={"content-type": "application/json"}), 422, "invalid-request", "seed")


@pytest.mark.parametrize(
    "content, needle",
    [
        (b'{"robot": {"preset": "planar3"}, "configurations": [[' + b"1" * 5000 + b", 0, 0]]}", "digits"),
        (b'{"robot": {"preset": "planar3\xff\xfe"}, "configurations": [[0, 0, 0]]}', "utf-8"),
        (b"[" * 5000 + b"]" * 5000, "recursion"),
    ],
)
def test_unparsable_bodies_are_malformed_body(client, content, needle):
    r = client.post("/v1/failure-tolerance", content=content, headers={"content-type": "application/json"})
    body = _problem(r, 400, "malformed-body")
    assert needle in body["detail"].lower()


def test_a_validation_location_does_not_repeat_itself(client):
    r = client.post("/v1/failure-tolerance", json={"robot": {"preset": "nope"}, "configurations": [[0, 0, 0]]})
    body = _problem(r, 422, "invalid-request")
    for err in body["errors"]:
        loc = err["loc"]
        assert all(a != b for a, b in zip(loc, loc[1:])), loc
    assert client.get("/livez").status_code == 200
    json.dumps(body)


# ---------------------------------------------------------------- figures inside the pool and its budget
def _cylinder_scene(count: int) -> dict:
    """``count`` small cylinders (MoveIt primitive type 3) far below the arm's reach."""
    objs = [{"id": f"c{i}", "primitives": [{"type": 3, "dimensions": [0.01, 0.005]}],
             "primitive_poses": [{"position": {"x": 3.0 + 0.02 * (i % 40), "y": 0.02 * (i // 40), "z": -2.0},
                                  "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}]} for i in range(count)]
    return {"world": {"collision_objects": objs}}


PANDA_PLAN = {"robot": {"preset": "panda"}, "start_configuration": [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
              "goal": [0.307, 0.03, 0.59, 3.1416, 0.0, 0.0]}


@pytest.mark.slow
def test_a_figure_of_a_large_scene_is_capped_and_drawn_within_the_budget(client):
    """A plan among 2,000 cylinders: its SVG took 37 s of the API process's CPU (7.7 MB) while the
    JSON took 1.2 s.  Now the worker draws it, within the request's budget, at most 200 obstacles."""
    body = PANDA_PLAN | {"moveit_scene": _cylinder_scene(2000)}
    t0 = time.monotonic()
    r = client.post("/v1/plans?time_limit_s=20", json=body, headers={"accept": "image/svg+xml"})
    took = time.monotonic() - t0
    assert took < 20 + 3, took
    if r.status_code == 504:  # a slow machine: the budget stopped it, as it must
        _problem(r, 504, "time-budget-exceeded")
        return
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("image/svg+xml")
    assert "200 of 2000 obstacles drawn" in r.text
    assert len(r.content) < 4_000_000


@pytest.mark.slow
def test_a_figure_past_its_budget_is_a_504_at_the_budget(client):
    """A figure that cannot be drawn within its budget is stopped at the budget (it ran in the API
    process, outside any budget, before)."""
    body = PANDA_PLAN | {"moveit_scene": _cylinder_scene(2000)}
    t0 = time.monotonic()
    r = client.post("/v1/plans?time_limit_s=0.5", json=body, headers={"accept": "image/svg+xml"})
    assert time.monotonic() - t0 < 0.5 + 3
    _problem(r, 504, "time-budget-exceeded")
    assert client.post("/v1/failure-tolerance", json={"robot": {"preset": "planar3"}, "configurations": [[0.1, 0.2, 0.3]]}).status_code == 200


# ---------------------------------------------------------------- abandoned requests give the pool back
@pytest.mark.slow
def test_abandoned_requests_stop_and_a_cheap_request_is_answered():
    """Ten heavy requests whose clients close their sockets after 0.3 s held both workers until their
    budget (everyone else got 503 for 10 s).  Now their work stops when the client goes."""
    cheap = {"robot": {"preset": "planar3"}, "configurations": [[0.1, 0.2, 0.3]]}
    with live_server(FTPLAN_WORKERS="2", FTPLAN_MAX_QUEUE="16") as base:
        abandon(base, 10)
        t0 = time.monotonic()
        r = httpx.post(base + "/v1/failure-tolerance?time_limit_s=30", json=cheap, timeout=60)
        took = time.monotonic() - t0
        assert r.status_code == 200, r.text
        assert took < 8.0, f"a cheap request waited {took:.1f} s behind abandoned ones"
        metrics = httpx.get(base + "/metrics").text
        abandoned = float(next(ln.split()[-1] for ln in metrics.splitlines() if ln.startswith("ftplan_requests_abandoned_total")))
        assert abandoned >= 8


# ---------------------------------------------------------------- slow bodies
@pytest.mark.slow
def test_a_body_that_stalls_is_answered_408_and_closed():
    """Sixteen slow-body connections stayed open 60 s.  A body that pauses past the read timeout
    (FTPLAN_READ_TIMEOUT_S) is now answered 408 and its connection closed."""
    with live_server(FTPLAN_READ_TIMEOUT_S="1.0") as base:
        host, port = base.removeprefix("http://").split(":")
        socks = []
        for _ in range(4):
            s = socket.create_connection((host, int(port)))
            head = b"POST /v1/failure-tolerance HTTP/1.1\r\nHost: x\r\ncontent-type: application/json\r\ncontent-length: 100\r\n\r\n"
            s.sendall(head + b'{"robot"')
            s.settimeout(10)
            socks.append(s)
        t0 = time.monotonic()
        for s in socks:
            data = b""
            while True:
                chunk = s.recv(65536)
                if not chunk:
                    break
                data += chunk
            assert data.startswith(b"HTTP/1.1 408"), data[:200]
            assert b"read-timeout" in data
            s.close()
        assert time.monotonic() - t0 < 5
        assert httpx.post(base + "/v1/failure-tolerance", json={"robot": {"preset": "planar3"}, "configurations": [[0.1, 0.2, 0.3]]},
                          timeout=60).status_code == 200
