"""``POST /v1/robots/geometry``: the Panda's capsules, polyline and tool frame against the
manufacturer's DH table written out in tests/independent.py (not the solver's URDF chain), the caps
on the request's size, and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient
from independent import panda_frames
from scipy.spatial.transform import Rotation

from ftplan.service import operations
from ftplan.service import schemas as S
from ftplan.service.app import create_app
from ftplan.solver.errors import InvalidInputError

PANDA_LIMITS = np.array([(-2.8973, 2.8973), (-1.7628, 1.7628), (-2.8973, 2.8973), (-3.0718, -0.0698),
                         (-2.8973, 2.8973), (-0.0175, 3.7525), (-2.8973, 2.8973)])


@pytest.fixture(scope="module")
def client():
    with TestClient(create_app()) as c:
        yield c


def _configs(k: int, seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(PANDA_LIMITS[:, 0], PANDA_LIMITS[:, 1], size=(k, 7))


def _frame_of(link: str, frames: list[np.ndarray]) -> np.ndarray:
    """The independent frame a Panda link is rigidly attached to: links 1-7 their DH frames, link 8
    and everything past it (hand, fingers) the flange; link 0 is the base (identity)."""
    if link == "panda_link0":
        return np.eye(4)
    if link.startswith("panda_link") and link[len("panda_link"):].isdigit() and int(link[len("panda_link"):]) <= 7:
        return frames[int(link[len("panda_link"):]) - 1]
    return frames[-1]


@pytest.mark.slow
def test_panda_geometry_matches_the_dh_table(client):
    Q = _configs(4)
    r = client.post("/v1/robots/geometry", json={"robot": {"preset": "panda"}, "configurations": Q.tolist()})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["n"] == 7 and body["dim"] == 3 and body["task"] == "pose"
    assert np.allclose(np.array(body["joint_limits"]), PANDA_LIMITS)
    local_ends = []
    for q, geo in zip(Q, body["configurations"]):
        frames = panda_frames(q)
        flange = frames[-1]
        tool = geo["tool"]
        assert np.allclose(tool["position"], flange[:3, 3], atol=1e-9)
        assert np.allclose(tool["rotation"], flange[:3, :3], atol=1e-9)
        assert np.allclose(tool["z_axis"], flange[:3, 2], atol=1e-9)
        # the pose task vector: flange position and its rotation vector
        assert np.allclose(geo["task"][:3], flange[:3, 3], atol=1e-9)
        assert np.allclose(Rotation.from_rotvec(geo["task"][3:]).as_matrix(), flange[:3, :3], atol=1e-8)
        # the polyline's joint vertices lie at the DH frame origins (each on its joint's axis)
        pts = np.array(geo["joint_points"])
        for j, idx in enumerate(body["axis_point_index"]):
            assert np.allclose(pts[idx], frames[j][:3, 3], atol=1e-9)
        # every capsule, seen from the frame its link is rigidly attached to, does not move
        ends = []
        for c in geo["capsules"]:
            T = _frame_of(c["link"], frames)
            ab = np.array([c["a"], c["b"]])
            ends.append((ab - T[:3, 3]) @ T[:3, :3])
        local_ends.append(np.array(ends))
    caps = body["configurations"][0]["capsules"]
    assert len(caps) >= 10 and all(c["radius"] > 0 for c in caps)
    assert {c["link"] for c in caps} >= {f"panda_link{i}" for i in range(8)}
    for other in local_ends[1:]:
        assert np.allclose(other, local_ends[0], atol=1e-9)
    # the arm's capsules are not all at one place: the local check above is not vacuous
    world = np.array([[c["a"] for c in g["capsules"]] for g in body["configurations"]])
    assert np.ptp(world[:, -1], axis=0).max() > 0.05


@pytest.mark.slow
def test_panda_dh_has_the_joint_polyline_only(client):
    q = _configs(1)[0]
    r = client.post("/v1/robots/geometry", json={"robot": {"preset": "panda-dh"}, "configurations": [q.tolist()]})
    assert r.status_code == 200, r.text
    geo = r.json()["configurations"][0]
    assert all(c["radius"] == 0 for c in geo["capsules"])
    frames = panda_frames(q)
    assert np.allclose(geo["tool"]["position"], frames[-1][:3, 3], atol=1e-9)
    pts = np.array(geo["joint_points"])
    for j, idx in enumerate(r.json()["axis_point_index"]):  # on joint j's axis: the z line of DH frame j
        d = pts[idx] - frames[j][:3, 3]
        assert np.linalg.norm(d - (d @ frames[j][:3, 2]) * frames[j][:3, 2]) < 1e-9


def test_description_only_and_a_planar_arm(client):
    r = client.post("/v1/robots/geometry", json={"robot": {"preset": "xarm7"}, "configurations": []})
    assert r.status_code == 200 and r.json()["configurations"] == [] and r.json()["n"] == 7
    r = client.post("/v1/robots/geometry", json={"robot": {"preset": "planar3-100"}, "configurations": [[0.0, np.pi / 2, 0.0]]})
    assert r.status_code == 200, r.text
    geo = r.json()["configurations"][0]
    assert np.allclose(geo["tool"]["position"], [100.0, 200.0], atol=1e-9)
    assert geo["tool"]["rotation"] is None and geo["tool"]["z_axis"] is None
    assert np.allclose(geo["joint_points"], [[0, 0], [100, 0], [100, 100], [100, 200]], atol=1e-9)


def test_moveit_scene_primitives_are_answered(client):
    scene = {"world": {"collision_objects": [{"id": "crate", "header": {"frame_id": "world"},
             "primitives": [{"type": 1, "dimensions": [0.2, 0.4, 0.6]}],
             "primitive_poses": [{"position": {"x": 0.5, "y": 0.0, "z": 0.3}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}]}]}}
    r = client.post("/v1/robots/geometry", json={"robot": {"preset": "panda"}, "configurations": [], "moveit_scene": scene})
    assert r.status_code == 200, r.text
    (box,) = r.json()["obstacles"]
    assert box["type"] == "box" and np.allclose(box["center"], [0.5, 0, 0.3]) and np.allclose(box["half_extents"], [0.1, 0.2, 0.3])


@pytest.mark.slow
def test_caps_and_bad_input(client, monkeypatch):
    too_many = [[0.0] * 7] * (S.MAX_GEOMETRY_CONFIGURATIONS + 1)
    r = client.post("/v1/robots/geometry", json={"robot": {"preset": "panda"}, "configurations": too_many})
    assert r.status_code == 422 and r.headers["content-type"].startswith("application/problem+json")
    assert str(S.MAX_GEOMETRY_CONFIGURATIONS) in r.text
    r = client.post("/v1/robots/geometry", json={"robot": {"preset": "panda"}, "configurations": [[0.0] * 6]})
    assert r.status_code == 422 and r.json()["code"] == "invalid-input" and "n = 7" in r.json()["detail"]
    r = client.post("/v1/robots/geometry", json={"robot": {"preset": "panda"}, "configurations": [["0"] * 7]})
    assert r.status_code == 422
    r = client.post("/v1/robots/geometry", json={"robot": {"preset": "nope"}, "configurations": []})
    assert r.status_code == 422
    r = client.post("/v1/robots/geometry", json={"robot": {"preset": "panda"}, "configurations": [], "moveit_scene": {"world": 3}})
    assert r.status_code == 422, r.text
    # the capsule cap (configurations x elements), checked before any computation
    monkeypatch.setattr(S, "MAX_GEOMETRY_CAPSULES", 50)
    req = S.GeometryRequest(robot={"preset": "panda"}, configurations=[[0.0, 0, 0, -1, 0, 1, 0]] * 10)
    with pytest.raises(InvalidInputError, match="at most 50"):
        operations.geometry_op(req)
