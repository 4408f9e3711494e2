"""Registered robots (``POST /v1/robots``): a mesh arm registered once over HTTP and used by id.

The arms are the 7- and 6-joint mesh arms of tests/service/api/test_mesh_arms.py (link meshes made there).
Checked: the id names the description (the same description, the same id; another, another); plans
and recoveries by id equal those of the robot given in full, and every recovery is checked by the
test's own forward kinematics and mesh distances; the store survives a restart and is shared by
replicas on one data directory; the registration has its own body cap; unknown ids, a full store, an
unwritable one and a damaged entry give clear answers and never a wrong robot."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from mesh_arms import ARM6, ARM7, BOX, LIMIT, arm_urdf, mesh_clearance, tip

from ftplan.service.app import create_app
from ftplan.service.settings import Settings

pytest.importorskip("trimesh")

TOOL = [0.0, 0.0, 0.08]


def _robot(chain, task="position") -> dict:
    urdf, meshes = arm_urdf(chain)
    return {"type": "urdf", "urdf": urdf, "base_link": "base", "tip_link": f"l{len(chain)}", "task": task, "tool": TOOL,
            "meshes": meshes}


def _app(data_dir: Path, **kw) -> TestClient:
    settings = {"workers": 1, "max_queue": 8, "warm_workers": False, "data_dir": data_dir, "max_body_bytes": 1 << 20} | kw
    return TestClient(create_app(Settings(**settings)))


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("data")


@pytest.fixture(scope="module")
def client(data_dir):
    with _app(data_dir) as c:
        yield c


@pytest.fixture(scope="module")
def arm7(client) -> str:
    r = client.post("/v1/robots", json={"robot": _robot(ARM7)})
    assert r.status_code in (200, 201), r.text
    return r.json()["robot_id"]


@pytest.mark.slow
def test_the_id_names_the_description(client, arm7):
    desc = client.post("/v1/robots", json={"robot": _robot(ARM7)})
    assert desc.status_code == 200 and desc.json()["created"] is False and desc.json()["robot_id"] == arm7
    assert desc.headers["location"] == f"/v1/robots/{arm7}"
    info = client.get(f"/v1/robots/{arm7}").json()
    assert (info["n"], info["m"], info["r"], info["task"]) == (7, 3, 4, "position")
    assert info["joint_names"] == [f"j{i}" for i in range(1, 8)] and info["kernels"] in ("compiled", "pending", "pure")
    assert info["joint_limits"] == [[-LIMIT, LIMIT]] * 7
    # the id is the SHA-256 of the description as stored, which is the description sent (every default filled in)
    stored = next(p for p in (client.app.state.store.dir / arm7).iterdir() if p.name == "description.json").read_bytes()
    assert hashlib.sha256(stored).hexdigest()[:32] == arm7
    assert json.loads(stored)["meshes"] == _robot(ARM7)["meshes"]
    other = client.post("/v1/robots", json={"robot": _robot(ARM7, task="pose")})
    assert other.status_code == 201 and other.json()["robot_id"] != arm7 and other.json()["m"] == 6
    listed = {r["robot_id"] for r in client.get("/v1/robots").json()["registered"]}
    assert {arm7, other.json()["robot_id"]} <= listed


@pytest.mark.slow
def test_plans_by_id_are_the_plans_of_the_robot_in_full_and_every_recovery_checks(client, arm7):
    q0 = [0.3, 0.5, 0.2, 0.9, -0.2, 0.6, 0.1]
    goal = list(tip(ARM7, q0, TOOL) + np.array([0.0, 0.05, 0.0]))
    body = {"start_configuration": q0, "goal": goal, "obstacles": [BOX], "options": {"time_limit_s": 60}}
    by_id = client.post("/v1/plans?time_limit_s=60", json=body | {"robot": {"robot_id": arm7}})
    full = client.post("/v1/plans?time_limit_s=60", json=body | {"robot": _robot(ARM7)})
    assert by_id.status_code == full.status_code == 200, by_id.text
    a, b = by_id.json(), full.json()
    assert a["status"] == b["status"] == "guaranteed", a["reason"]
    np.testing.assert_allclose(a["path"], b["path"], atol=1e-9, rtol=0)
    path = np.array(a["path"])
    np.testing.assert_allclose(tip(ARM7, path[-1], TOOL), goal, atol=1e-6)
    failures = [{"joint": j, "at": float(t)} for j in range(7) for t in (0.0, 0.5, 1.0)]
    rec = client.post("/v1/plans/recovery?time_limit_s=60", json=body | {"robot": {"robot_id": arm7}, "failures": failures})
    assert rec.status_code == 200, rec.text
    for f, one in zip(failures, rec.json()["recoveries"]):
        R = np.array(one["path"])
        assert np.ptp(R[:, f["joint"]]) <= 1e-12 and np.all(np.abs(R) <= LIMIT + 1e-9)
        np.testing.assert_allclose(tip(ARM7, R[-1], TOOL), goal, atol=1e-6)
        assert all(mesh_clearance(ARM7, q) > 0 for q in R), f


@pytest.mark.slow
def test_the_store_survives_a_restart_and_is_shared_by_replicas(tmp_path):
    with _app(tmp_path) as one, _app(tmp_path) as two:  # two servers, one data directory
        rid = one.post("/v1/robots", json={"robot": _robot(ARM6)}).json()["robot_id"]
        q = [0.3, 0.5, 0.2, 0.9, -0.2, 0.6]
        r = two.post("/v1/failure-tolerance", json={"robot": {"robot_id": rid}, "configurations": [q]})
        full = two.post("/v1/failure-tolerance", json={"robot": _robot(ARM6), "configurations": [q]})
        assert r.status_code == 200 and r.json()["k_fm"] == pytest.approx(full.json()["k_fm"], rel=1e-12)
        assert two.delete(f"/v1/robots/{rid}").status_code == 204
        gone = one.post("/v1/failure-tolerance", json={"robot": {"robot_id": rid}, "configurations": [q]})
        assert gone.status_code == 404  # the other replica's worker had it in memory: it checks the store
        rid = one.post("/v1/robots", json={"robot": _robot(ARM6)}).json()["robot_id"]
    with _app(tmp_path) as again:  # a restart
        assert again.get(f"/v1/robots/{rid}").json()["n"] == 6


@pytest.mark.slow
def test_unknown_and_malformed_ids(client):
    r = client.post("/v1/failure-tolerance", json={"robot": {"robot_id": "0" * 32}, "configurations": [[0.0] * 7]})
    assert r.status_code == 404 and r.json()["code"] == "unknown-robot" and "POST /v1/robots" in r.json()["detail"]
    assert client.get(f"/v1/robots/{'0' * 32}").status_code == 404
    assert client.delete(f"/v1/robots/{'0' * 32}").status_code == 404
    for bad in ("../../etc", "0" * 31, "Z" * 32):
        r = client.post("/v1/failure-tolerance", json={"robot": {"robot_id": bad}, "configurations": [[0.0] * 7]})
        assert r.status_code == 422, bad
    r = client.post("/v1/robots", json={"robot": {"preset": "panda"}})
    assert r.status_code == 422 and "in full" in r.text


@pytest.mark.slow
def test_the_registration_has_its_own_body_cap(tmp_path):
    robot = _robot(ARM7)
    size = len(json.dumps({"robot": robot}))
    with _app(tmp_path, max_body_bytes=size // 2, max_registration_bytes=4 * size) as c:
        assert c.post("/v1/robots", json={"robot": robot}).status_code == 201
        other = c.post("/v1/failure-tolerance", json={"robot": robot, "configurations": [[0.0] * 7]})
        assert other.status_code == 413
    with _app(tmp_path / "small", max_registration_bytes=size // 2) as c:
        r = c.post("/v1/robots", json={"robot": robot})
        assert r.status_code == 413 and str(size // 2) in r.json()["detail"]


@pytest.mark.slow
def test_a_full_store_and_an_unwritable_one(tmp_path):
    with _app(tmp_path, robot_store_mb=0.01) as c:
        r = c.post("/v1/robots", json={"robot": _robot(ARM6)})
        assert r.status_code == 507 and r.json()["code"] == "store-full" and "FTPLAN_ROBOT_STORE_MB" in r.json()["detail"]
        assert c.get("/v1/robots").json()["registered"] == []
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    with _app(blocker / "data") as c:
        r = c.post("/v1/robots", json={"robot": _robot(ARM6)})
        assert r.status_code == 503 and r.json()["code"] == "store-unavailable"
        assert c.get("/v1/robots").status_code == 200  # the presets are still listed


@pytest.mark.slow
def test_a_damaged_entry_is_never_a_wrong_robot(tmp_path):
    with _app(tmp_path) as c:
        six = c.post("/v1/robots", json={"robot": _robot(ARM6)}).json()["robot_id"]
        seven = c.post("/v1/robots", json={"robot": _robot(ARM7)}).json()["robot_id"]
    entries = tmp_path / "robots"
    (model,) = (entries / seven).glob("model-*.pickle")
    model.write_bytes((next((entries / six).glob("model-*.pickle"))).read_bytes())  # the 6-joint arm's model
    q = [0.3, 0.5, 0.2, 0.9, -0.2, 0.6, 0.1]
    with _app(tmp_path) as c:  # new workers: nothing in memory
        r = c.post("/v1/failure-tolerance", json={"robot": {"robot_id": seven}, "configurations": [q]})
        full = c.post("/v1/failure-tolerance", json={"robot": _robot(ARM7), "configurations": [q]})
        assert r.status_code == 200 and r.json()["per_joint"][0] == pytest.approx(full.json()["per_joint"][0], rel=1e-12)
        (entries / seven / "description.json").write_bytes((entries / six / "description.json").read_bytes())
        for f in (entries / seven).glob("model-*"):
            os.unlink(f)
        r = c.post("/v1/failure-tolerance", json={"robot": {"robot_id": seven}, "configurations": [q]})
        assert r.status_code in (200, 503)  # the worker may still hold the checked model in memory
        with _app(tmp_path) as fresh:
            r = fresh.post("/v1/failure-tolerance", json={"robot": {"robot_id": seven}, "configurations": [q]})
            assert r.status_code == 503 and "does not match its id" in r.json()["detail"]


@pytest.mark.slow
def test_the_srdf_of_a_registered_robot(client, arm7):
    by_id = client.get(f"/v1/robots/{arm7}/srdf")
    full = client.post("/v1/robots/srdf", json={"robot": _robot(ARM7)})
    assert by_id.status_code == full.status_code == 200
    assert by_id.json() == full.json()
    with_srdf = client.post("/v1/robots", json={"robot": _robot(ARM7) | {"srdf": '<robot name="meshbot"/>'}}).json()
    assert with_srdf["self_collision"] == "srdf"
    r = client.get(f"/v1/robots/{with_srdf['robot_id']}/srdf")
    assert r.status_code == 422 and "own srdf" in r.json()["detail"]
