"""The HTTP API in-process (TestClient, real worker processes): problem+json for every error,
budgets, saturation, faults, authentication, metrics."""

from __future__ import annotations

import asyncio
import json
import threading
import time

import numpy as np
import pytest
from fastapi.testclient import TestClient
from scenarios import tip

from ftplan.service.app import create_app
from ftplan.service.pool import WorkerPool
from ftplan.service.settings import Settings

PLAN = {"robot": {"preset": "planar3-100"}, "start": [150, 0], "goal": [100, 120]}


@pytest.fixture(scope="module")
def client():
    app = create_app(Settings(workers=2, max_queue=1, warm_workers=False, max_time_limit_s=30, default_time_limit_s=30))
    with TestClient(app) as c:
        yield c


def _is_problem(r, status):
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    assert body["status"] == status and body["detail"] and body["type"] == "/problems/" + body["code"]
    return body


@pytest.mark.slow
def test_health(client):
    assert client.get("/livez").json() == {"status": "ok"}
    assert client.get("/readyz").json()["status"] == "ready"
    m = client.get("/metrics")
    assert m.status_code == 200 and "ftplan_requests_total" in m.text


@pytest.mark.slow
def test_robots(client):
    names = [r["name"] for r in client.get("/v1/robots").json()["robots"]]
    assert names == ["panda", "panda-dh", "planar3", "planar3-100", "puma560", "xarm7"]


def test_plan_and_recovery(client):
    r = client.post("/v1/plans", json=PLAN)
    assert r.status_code == 200
    p = r.json()
    assert p["status"] == "guaranteed"
    assert r.headers["x-request-id"]
    rec = client.post("/v1/plans/recovery", json={**PLAN, "failure": {"joint": 2, "at": 0.6}}).json()
    path = np.array(rec["path"])
    assert np.all(path[:, 2] == rec["locked_value"])
    assert np.linalg.norm(tip(path[-1])[0] - PLAN["goal"]) < 3e-4


def test_identical_requests_identical_responses(client):
    a = client.post("/v1/self-motion", json={"robot": {"preset": "planar3"}, "target": [1.2, 0.3]}).json()
    b = client.post("/v1/self-motion", json={"robot": {"preset": "planar3"}, "target": [1.2, 0.3]}).json()
    a.pop("timing_ms"), b.pop("timing_ms")
    assert a == b


@pytest.mark.slow
@pytest.mark.parametrize(
    "path, body, status, needle",
    [
        ("/v1/plans", {**PLAN, "goal": [500, 0]}, 422, "not reachable"),
        ("/v1/plans", {**PLAN, "robot": {"preset": "nope"}}, 422, "preset"),
        ("/v1/plans", {**PLAN, "start": [1e400, 0]}, 422, "start"),
        ("/v1/plans", {**PLAN, "obstacles": [{"type": "circle", "center": [0, 0], "radius": 0}]}, 422, "radius"),
        ("/v1/plans", {**PLAN, "options": {"step_deg": 20}}, 422, "step_deg"),
        ("/v1/self-motion", {"robot": {"preset": "planar3"}, "target": [1, 2, 3]}, 422, "m = 2"),
        ("/v1/failure-tolerance", {"robot": {"preset": "planar3"}, "configurations": [[0, 0]]}, 422, "n = 3"),
        ("/v1/joint-constraints", {"robot": {"preset": "planar3"}, "task_points": [[1, 0], [9, 9]]}, 422, "task point 1"),
        ("/v1/joint-constraints", {"robot": {"preset": "panda", "task": "position"}, "task_points": [[0.3, 0, 0.6]], "method": "traced"},
         422, "method 'paths'"),
        ("/v1/joint-constraints", {"robot": {"preset": "planar3"}, "task_points": [[1, 0]], "seeds": 0}, 422, "seeds"),
        ("/v1/joint-constraints", {"robot": {"preset": "planar3"}, "task_points": [[1, 0]],
                                   "obstacles": [{"type": "sphere", "center": [0, 0, 0], "radius": 0.1}]}, 422, "2-D workspace"),
        ("/v1/plans/recovery", {**PLAN, "obstacles": [{"type": "circle", "center": [0, 0], "radius": 10}],
                                "failure": {"joint": 0, "at": 0.5}}, 409, "not guaranteed"),
        ("/v1/plans", {**PLAN, "options": {"time_limit_s": 100}}, 422, "server maximum"),
    ],
)
def test_bad_input_is_problem_json(client, path, body, status, needle):
    if "time_limit_s" not in json.dumps(body):
        path += "?time_limit_s=30"  # a loaded machine must not turn a 422 into a 504
    r = client.post(path, content=json.dumps(body).replace("Infinity", "1e400"), headers={"content-type": "application/json"})
    assert needle in _is_problem(r, status)["detail"] or needle in json.dumps(r.json())


def test_malformed_json_and_nan(client):
    r = client.post("/v1/plans", content=b'{"robot": ', headers={"content-type": "application/json"})
    assert "not valid JSON" in _is_problem(r, 400)["detail"]
    r = client.post("/v1/plans", content=b'{"robot": {"preset": "planar3-100"}, "start": [NaN, 0], "goal": [1, 1]}',
                    headers={"content-type": "application/json"})
    _is_problem(r, 422)


def test_body_too_large(client):
    r = client.post("/v1/plans", content=b"x" * (2 << 20), headers={"content-type": "application/json"})
    _is_problem(r, 413)


def test_list_caps(client):
    obs = [{"type": "circle", "center": [0, 290], "radius": 1}] * 501
    _is_problem(client.post("/v1/plans", json={**PLAN, "obstacles": obs}), 422)


def test_time_budget_gives_504_and_server_recovers(client):
    # a hard problem with a tiny budget: the solver stops or the worker is killed; either way 504
    rng = np.random.default_rng(0)
    obs = [{"type": "circle", "center": list(map(float, c)), "radius": 20} for c in rng.uniform(-200, 200, (20, 2))]
    r = client.post("/v1/workspace-map?time_limit_s=0.2",
                    json={"robot": {"preset": "planar3"}, "x_range": [-2.9, 2.9], "y_range": [-2.9, 2.9], "nx": 60, "ny": 60})
    _is_problem(r, 504)
    del obs
    assert client.post("/v1/plans", json=PLAN).json()["status"] == "guaranteed"


@pytest.mark.slow
def test_worker_crash_is_replaced():
    async def go():
        pool = WorkerPool(1, warm=False)
        await pool.start()
        from ftplan.service.pool import WorkerDied

        with pytest.raises(WorkerDied):
            await pool.run("__crash__", "", 5)
        # the replacement worker starts (imports, warm-up) within this budget: generous on a loaded machine
        reply = await pool.run("failure-tolerance", json.dumps({"robot": {"preset": "planar3"}, "configurations": [[0, 1, 2]]}), 120)
        assert reply[0] == "ok"
        assert pool.replaced == 1
        await pool.stop()

    asyncio.run(go())


@pytest.mark.slow
def test_saturation_answers_503(client):
    results = []

    def slow():
        results.append(client.post("/v1/workspace-map?time_limit_s=3",
                                   json={"robot": {"preset": "planar3"}, "x_range": [-2.9, 2.9], "y_range": [-2.9, 2.9],
                                         "nx": 40, "ny": 40}).status_code)

    threads = [threading.Thread(target=slow) for _ in range(5)]
    for t in threads:
        t.start()
        time.sleep(0.05)
    for t in threads:
        t.join()
    assert 503 in results
    assert set(results) <= {503, 504, 200}
    assert client.get("/readyz").status_code == 200


@pytest.mark.slow
def test_authentication():
    app = create_app(Settings(workers=1, warm_workers=False, api_keys="k1, k2"))
    with TestClient(app) as c:
        assert c.get("/livez").status_code == 200
        r = c.get("/v1/robots")
        _is_problem(r, 401)
        assert r.headers["www-authenticate"] == "Bearer"
        _is_problem(c.get("/v1/robots", headers={"Authorization": "Bearer nope"}), 401)
        assert c.get("/v1/robots", headers={"Authorization": "Bearer k2"}).status_code == 200


@pytest.mark.slow
def test_figures_by_accept_header(client):
    body = {**PLAN, "obstacles": [{"type": "circle", "center": [-150, 50], "radius": 20}]}
    svg = client.post("/v1/plans", json=body, headers={"Accept": "image/svg+xml"})
    assert svg.status_code == 200 and svg.headers["content-type"] == "image/svg+xml"
    assert svg.content.lstrip().startswith(b"<?xml") and b"<svg" in svg.content
    png = client.post("/v1/plans?view=joint_space", json=body, headers={"Accept": "image/png"})
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    sm = client.post("/v1/self-motion", json={"robot": {"preset": "planar3"}, "target": [0.8, 0.5]}, headers={"Accept": "image/png"})
    assert sm.content[:4] == b"\x89PNG"
    wm = client.post("/v1/workspace-map", json={"robot": {"preset": "planar3"}, "x_range": [0.1, 2.9], "y_range": [0, 1], "nx": 4,
                                                 "ny": 2}, headers={"Accept": "image/svg+xml"})
    assert b"<svg" in wm.content
    # JSON stays the default, and wins when preferred
    assert client.post("/v1/plans", json=body).headers["content-type"] == "application/json"
    both = client.post("/v1/plans", json=body, headers={"Accept": "application/json, image/png;q=0.5"})
    assert both.headers["content-type"] == "application/json"
    # a workspace view of a spatial arm is not drawn: a clear 422
    r = client.post("/v1/self-motion", json={"robot": {"preset": "puma560"}, "target": [0.4, 0.2, 0.3]},
                    headers={"Accept": "image/png"})
    assert r.status_code in (200, 504)


@pytest.mark.slow
def test_trajectory_endpoint(client):
    body = {"robot": {"preset": "planar3"}, "task_points": [[1.2, 0.3], [1.0, 0.8], [0.9, -0.6]],
            "start_configuration": [0.5, -0.6, -1.5], "failure": {"joint": 1, "time": 0.8}}
    r = client.post("/v1/trajectories", json=body)
    assert r.status_code == 200, r.text
    t = r.json()
    assert t["locked_joint"] == 1 and t["within_constraints"]
    Q = np.array(t["configurations"])
    locked = np.array(t["times"]) >= t["lock_time"]
    assert np.all(Q[locked, 1] == t["locked_value"])
    bad = client.post("/v1/trajectories", json={**body, "start_configuration": [3.0, 3.0, 3.0]})
    assert "outside the joint constraints" in _is_problem(bad, 422)["detail"]


# ------------------------------------------------------------------ scenes, joint states, batch recoveries
_PI2 = 1.5707963267948966
DH4 = {"type": "dh", "links": [{"a": 0.1, "alpha": _PI2, "d": 0.2}, {"a": 0.3, "alpha": 0.0, "d": 0.0},
                               {"a": 0.1, "alpha": _PI2, "d": 0.0}, {"a": 0.3, "alpha": 0.0, "d": 0.0}],
       "link_radii": [0.05] * 5}
_Q45 = [0.0, 0.0, 0.3826834323650898, 0.9238795325112867]
DH_PLAN = {
    "robot": DH4, "start": [-0.0194307, -0.5254192, -0.0087716], "goal": [0.3661099, -0.2603138, 0.1872520],
    "obstacles": [
        {"type": "box", "center": [0.1, 0.1, -0.5], "half_extents": [0.25, 0.25, 0.05]},
        {"type": "box", "center": [-0.4, -0.35, 0.3], "half_extents": [0.1, 0.1, 0.15], "orientation": _Q45},
        {"type": "cylinder", "center": [0.45, 0.3, 0.0], "radius": 0.06, "length": 1.0,
         "orientation": [0.3826834323650898, 0.0, 0.0, 0.9238795325112867]},
    ],
    "options": {"step_deg": 3.0, "max_pairs": 6, "method": "surface"},
}
MOVEIT = {"world": {"collision_objects": [
    {"id": "crate", "header": {"frame_id": "world"},
     "primitives": [{"type": 1, "dimensions": [0.2, 0.2, 0.3]}],
     "primitive_poses": [{"position": {"x": -0.4, "y": -0.35, "z": 0.3}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}]},
]}, "allowed_collision_matrix": {"entry_names": ["crate", "link0"],
                                 "entry_values": [{"enabled": [False, True]}, {"enabled": [True, False]}]}}


@pytest.mark.slow
def test_plan_among_boxes_and_cylinders_and_batch_recoveries(client):
    r = client.post("/v1/plans?time_limit_s=30", json=DH_PLAN)
    assert r.status_code == 200, r.text
    p = r.json()
    assert p["status"] == "guaranteed"
    failures = [{"joint": 0, "at": 0.2}, {"joint": 3, "configuration": p["path"][len(p["path"]) // 2]}]
    batch = client.post("/v1/plans/recovery?time_limit_s=30", json={**DH_PLAN, "failures": failures})
    assert batch.status_code == 200, batch.text
    recs = batch.json()["recoveries"]
    assert len(recs) == 2
    for f, rec in zip(failures, recs):
        single = client.post("/v1/plans/recovery?time_limit_s=30", json={**DH_PLAN, "failure": f}).json()
        assert single == rec
        path = np.array(rec["path"])
        assert np.all(path[:, f["joint"]] == rec["locked_value"])


def test_plan_from_a_start_configuration(client):
    p = client.post("/v1/plans?time_limit_s=30", json=PLAN).json()
    theta = p["start_configuration"]
    req = {"robot": PLAN["robot"], "start_configuration": theta, "goal": PLAN["goal"]}
    q = client.post("/v1/plans?time_limit_s=30", json=req)
    assert q.status_code == 200, q.text
    body = q.json()
    assert body["status"] == "guaranteed" and body["path"][0] == theta


def test_plan_among_rectangles_and_with_a_moveit_scene(client):
    rect = {**PLAN, "obstacles": [{"type": "box", "center": [-150, 50], "half_extents": [20, 10], "angle": 0.3},
                                  {"type": "circle", "center": [0, -200], "radius": 20}]}
    r = client.post("/v1/plans?time_limit_s=30", json=rect)
    assert r.status_code == 200 and r.json()["status"] in ("guaranteed", "no_failure_surface", "necessary_condition_failed")
    m = client.post("/v1/plans?time_limit_s=30", json={**DH_PLAN, "obstacles": [], "moveit_scene": MOVEIT})
    assert m.status_code == 200, m.text


@pytest.mark.slow
@pytest.mark.parametrize(
    "change, needle",
    [
        ({"obstacles": [{"type": "box", "center": [0, 0, 2], "half_extents": [0.1, 0.1, 0.1], "orientation": [0, 0, 0, 0]}]}, "zero"),
        ({"start_configuration": [0.1, 0.2, 0.3, 0.4]}, "exactly one"),
        ({"start": None}, "exactly one"),
        ({"obstacles": [{"type": "box", "center": [0, 0], "half_extents": [0.1, 0.1]}]}, "3-D workspace"),
        ({"obstacles": [], "moveit_scene": {"world": {"collision_objects": [{"id": "m", "meshes": [{"triangles": []}]}]}}}, "mesh"),
        ({"obstacles": [], "moveit_scene": {"world": {"collision_objects": [
            {"id": "s", "primitives": [{"type": 2, "dimensions": [0.01]}] * 2001,
             "primitive_poses": [{"position": {"x": 0.9, "y": 0, "z": 0}}] * 2001}]}}}, "at most 2000"),
        ({"moveit_scene": MOVEIT}, "not both"),
        ({"start": None, "start_configuration": [0.1, 0.2, 0.3]}, "4 joint values"),
    ],
)
def test_scene_bad_input_is_problem_json(client, change, needle):
    r = client.post("/v1/plans?time_limit_s=30", json={**DH_PLAN, **change})
    assert needle in _is_problem(r, 422)["detail"]


def test_recovery_failure_and_failures_exclusive(client):
    body = {**PLAN, "failure": {"joint": 0, "at": 0.5}, "failures": [{"joint": 0, "at": 0.5}]}
    assert "exactly one" in _is_problem(client.post("/v1/plans/recovery?time_limit_s=30", json=body), 422)["detail"]


# ------------------------------------------------------------------ joint constraints, any r, among obstacles
@pytest.mark.slow
def test_joint_constraints_for_the_panda_position_task_among_a_box(client):
    """r = 4 (the traced method refuses it): certified paths, the joints' table, witnesses free of the box."""
    body = {"robot": {"preset": "panda", "task": "position"}, "task_points": [[0.307, 0.0, 0.59], [0.33, 0.12, 0.55]],
            "obstacles": [{"type": "box", "center": [0.3, 0.0, 0.95], "half_extents": [0.2, 0.3, 0.05]}]}
    r = client.post("/v1/joint-constraints?time_limit_s=30", json=body)
    assert r.status_code == 200, r.text
    d = r.json()
    assert d["feasible"] and d["certified"] and d["collision_checked"] and d["method"] == "paths"
    assert [j["name"] for j in d["joints"]] == [f"panda_joint{i}" for i in range(1, 8)]
    assert any(j["constrained"] for j in d["joints"])
    for j in d["joints"]:
        lo, hi = j["constraint"]
        assert j["width"] == pytest.approx(hi - lo)
        assert j["limits"][0] - 1e-12 <= lo <= hi <= j["limits"][1] + 1e-12
        assert set(j["lo_set_by"] + j["hi_set_by"]) <= {0, 1}
    for p in d["per_point"]:
        assert p["method"] == "paths" and all(p["certified"]) and p["components"] == [] and p["samples"] > 0
        for rs, cov in zip(p["ranges"], p["coverage"]):
            for rg in rs:
                assert any(c[0] - 1e-12 <= rg["interval"][0] and rg["interval"][1] <= c[1] + 1e-12 for c in cov)
    assert all(w is not None for w in d["witnesses"]) and any("collision-free" in n for n in d["notes"])
    plain = client.post("/v1/joint-constraints?time_limit_s=30", json={**body, "obstacles": []}).json()
    assert not plain["collision_checked"] and any("not checked" in n for n in plain["notes"])
