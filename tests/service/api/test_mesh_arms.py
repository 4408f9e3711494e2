"""Arms that are not presets, with mesh collision geometry sent over HTTP (``meshes``: base64 STL
keyed by the filename as the URDF writes it): a 7-joint and a 6-joint arm whose link meshes are
made here (trimesh cylinders written as STL; no third-party files, so no licence to record).  Plans
from a joint state to a nearby goal; every recovery of every guaranteed plan is checked by a forward
kinematics written here from the URDF's numbers and by a dense sampling of the meshes' surfaces
against the obstacle box (distances by clamping, tests/independent.py)."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient
from mesh_arms import ARM6, ARM7, BOX, LIMIT, arm_urdf, mesh_clearance, tip

from ftplan.service.app import create_app
from ftplan.service.settings import Settings


@pytest.fixture(scope="module")
def client():
    app = create_app(Settings(workers=1, max_queue=8, warm_workers=False, max_body_bytes=8 << 20))
    with TestClient(app) as c:
        yield c


@pytest.mark.slow
@pytest.mark.parametrize("name, chain, task, offset, guaranteed, fit", [
    ("7-joint", ARM7, "position", [0.0, 0.05, 0.0], True, "slabs"),
    ("7-joint", ARM7, "position", [-0.04, 0.0, 0.03], True, "slabs"),
    ("7-joint", ARM7, "pose", [0.0, 0.05, 0.0], False, "slabs"),  # r = 1: locked joints 1, 3, 5 lose the goal, and the answer says so
    ("7-joint", ARM7, "axis", [0.0, 0.05, 0.0], False, "slabs"),  # r = 2: the same tool axis 5 cm away; locked joint 1 loses it
    ("6-joint", ARM6, "position", [0.03, 0.02, -0.02], True, "slabs"),
    ("7-joint", ARM7, "position", [0.0, 0.05, 0.0], True, "split"),  # the tight cover (mesh_fit)
])
def test_a_mesh_arm_over_http_plans_and_every_recovery_checks(client, name, chain, task, offset, guaranteed, fit):
    tool = [0.0, 0.0, 0.08]
    urdf, meshes = arm_urdf(chain)
    robot = {"type": "urdf", "urdf": urdf, "base_link": "base", "tip_link": f"l{len(chain)}", "task": task, "tool": tool,
             "meshes": meshes, "mesh_fit": fit}
    q0 = [0.3, 0.5, 0.2, 0.9, -0.2, 0.6, 0.1][: len(chain)]
    geo = client.post("/v1/robots/geometry", json={"robot": robot, "configurations": [q0]})
    assert geo.status_code == 200, geo.text
    # the tool point of the service equals the test's own kinematics
    np.testing.assert_allclose(geo.json()["configurations"][0]["task"][:3], tip(chain, q0, tool), atol=1e-9)
    assert mesh_clearance(chain, q0) > 0
    goal = list(tip(chain, q0, tool) + np.array(offset))
    if task in ("pose", "axis"):
        goal += geo.json()["configurations"][0]["task"][3:]
    body = {"robot": robot, "start_configuration": q0, "goal": goal, "obstacles": [BOX], "options": {"time_limit_s": 60}}
    r = client.post("/v1/plans?time_limit_s=60", json=body)
    assert r.status_code == 200, r.text
    plan = r.json()
    assert (plan["status"] == "guaranteed") == guaranteed, plan["reason"]
    if not guaranteed:
        assert plan["status"] == "necessary_condition_failed" and "locked" in plan["reason"]
        # the locked joints are named as the URDF names them, beside their 0-based index
        import re

        for j, name in re.findall(r"joint (\d) locked at [-+.\de]+ rad \((j\d)\)", plan["reason"]):
            assert name == f"j{int(j) + 1}"
        assert re.search(r"joint \d locked at [-+.\de]+ rad \(j\d\)", plan["reason"]), plan["reason"]
        failed = plan["diagnosis"]["failed_joints"]
        assert failed and all(f["joint_name"] == f"j{f['joint'] + 1}" for f in failed), failed
        return
    path = np.array(plan["path"])
    assert np.all(np.abs(path) <= LIMIT + 1e-9)
    np.testing.assert_allclose(tip(chain, path[-1], tool), goal[:3], atol=1e-6)
    assert all(mesh_clearance(chain, q) > 0 for q in path)
    failures = [{"joint": j, "at": float(a)} for j in range(len(chain)) for a in np.linspace(0, 1, 5)]
    rec = client.post("/v1/plans/recovery?time_limit_s=60", json=body | {"failures": failures})
    assert rec.status_code == 200, rec.text
    for f, one in zip(failures, rec.json()["recoveries"]):
        R = np.array(one["path"])
        assert np.ptp(R[:, f["joint"]]) <= 1e-12
        assert np.all(np.abs(R) <= LIMIT + 1e-9)
        np.testing.assert_allclose(tip(chain, R[-1], tool), goal[:3], atol=1e-6)
        for q in R:  # every configuration of the dense recovery path
            assert mesh_clearance(chain, q) > 0, (f, q)


@pytest.mark.slow
def test_mesh_errors_say_which(client):
    urdf, meshes = arm_urdf(ARM6)
    base = {"type": "urdf", "urdf": urdf, "base_link": "base", "tip_link": "l6"}
    body = {"configurations": [[0.0] * 6]}
    missing = dict(meshes)
    missing.pop("package://meshbot/meshes/link3.stl")
    r = client.post("/v1/failure-tolerance", json=body | {"robot": base | {"meshes": missing}})
    assert r.status_code == 422 and "link3.stl" in r.json()["detail"] and "not among the meshes given" in r.json()["detail"]
    bad = dict(meshes)
    bad["package://meshbot/meshes/link2.stl"] = "not base64!"
    r = client.post("/v1/failure-tolerance", json=body | {"robot": base | {"meshes": bad}})
    assert r.status_code == 422 and "not valid base64" in r.json()["detail"]
    r = client.post("/v1/failure-tolerance", json=body | {"robot": base})
    assert r.status_code == 422 and "link1.stl" in r.json()["detail"]
