"""Scenes as MoveIt and ROS write them: the ``.scene`` text RViz exports (older and newer format),
``ros2 topic echo`` YAML with ``---`` and several documents, JSON text and mappings give the same
obstacles; ``frame_id`` is honoured (the base link as it is, ``world`` through ``base_pose``, any
other frame a 422 naming it).  The expected obstacles are written out here from the scene's numbers
(and the rigid motion of ``base_pose`` applied by hand)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from fastapi.testclient import TestClient

from ftplan.service.app import create_app
from ftplan.service.settings import Settings

# a crate (box, full sides 0.2 x 0.3 x 0.4) whose object pose is (0.5, 0, 0.2) with a shape pose
# (0, 0, 0.1) inside it, and a pole: a cylinder (radius 0.05, length 1.0) and a sphere (radius 0.1)
# in an object turned 90 degrees about z at (1, 1, 0)
NEWER = """(noname)+
* crate
0.5 0 0.2
0 0 0 1
1
box
0.2 0.3 0.4
0 0 0.1
0 0 0 1
0 0 0 0
0
* pole
1 1 0
0 0 0.7071067811865476 0.7071067811865476
2
cylinder
0.05 1.0
0 0 0.5
0 0 0 1
0 0 0 0
sphere
0.1
1 0 1
0 0 0 1
1 0 0 1
1
grip
0 0 0
0 0 0 1
.
"""
OLDER = """(noname)+
* crate
1
box
0.2 0.3 0.4
0.5 0 0.3
0 0 0 1
0 0 0 0
.
"""
Q90 = [0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)]


def _object(oid: str, frame: str, prims: list, poses: list, pose: dict | None = None) -> dict:
    obj = {"id": oid, "header": {"frame_id": frame}, "primitives": prims, "primitive_poses": poses}
    if pose is not None:
        obj["pose"] = pose
    return obj


def _pose(p, q=(0.0, 0.0, 0.0, 1.0)) -> dict:
    return {"position": dict(zip("xyz", map(float, p))), "orientation": dict(zip("xyzw", map(float, q)))}


def message(frame: str = "panda_link0") -> dict:
    """The NEWER scene as a moveit_msgs/PlanningScene mapping."""
    return {"world": {"collision_objects": [
        _object("crate", frame, [{"type": 1, "dimensions": [0.2, 0.3, 0.4]}], [_pose([0, 0, 0.1])], _pose([0.5, 0, 0.2])),
        _object("pole", frame, [{"type": 3, "dimensions": [1.0, 0.05]}, {"type": 2, "dimensions": [0.1]}],
                [_pose([0, 0, 0.5]), _pose([1, 0, 1])], _pose([1, 1, 0], Q90)),
    ]}}


def echo_yaml(frame: str) -> str:
    """``ros2 topic echo`` output: an older message, then the current one, each ended by ``---``."""
    import yaml

    older = {"world": {"collision_objects": [_object("stale", frame, [{"type": 2, "dimensions": [0.3]}], [_pose([3, 3, 3])])]}}
    return yaml.safe_dump(older) + "---\n" + yaml.safe_dump(message(frame)) + "---\n"


# the expected obstacles in the base frame: crate centre (0.5, 0, 0.3), half extents (0.1, 0.15, 0.2);
# the pole's cylinder at (1, 1, 0.5) turned 90 degrees about z; its sphere at (1, 1, 0) + Rz(90) (1, 0, 1) = (1, 2, 1)
EXPECTED = [("box", [0.5, 0.0, 0.3]), ("cylinder", [1.0, 1.0, 0.5]), ("sphere", [1.0, 2.0, 1.0])]


@pytest.fixture(scope="module")
def client():
    app = create_app(Settings(workers=1, max_queue=8, warm_workers=False))
    with TestClient(app) as c:
        yield c


def _obstacles(client, scene, base_pose=None) -> list[dict]:
    body = {"robot": {"preset": "panda"}, "configurations": [], "moveit_scene": scene}
    if base_pose is not None:
        body["base_pose"] = base_pose
    r = client.post("/v1/robots/geometry", json=body)
    assert r.status_code == 200, r.text
    return r.json()["obstacles"]


def _check(obs: list[dict], expected=EXPECTED) -> None:
    assert [o["type"] for o in obs] == [t for t, _ in expected]
    for o, (_, c) in zip(obs, expected):
        np.testing.assert_allclose(o["center"], c, atol=1e-12)
    box, cyl, sph = obs
    np.testing.assert_allclose(box["half_extents"], [0.1, 0.15, 0.2], atol=1e-12)
    assert cyl["radius"] == pytest.approx(0.05) and cyl["length"] == pytest.approx(1.0)
    np.testing.assert_allclose(np.abs(cyl["orientation"]), np.abs(Q90), atol=1e-12)
    assert sph["radius"] == pytest.approx(0.1)


@pytest.mark.slow
@pytest.mark.parametrize("encoding", ["mapping", "json-text", "dot-scene", "echo-yaml"])
def test_every_encoding_gives_the_same_obstacles(client, encoding):
    scene = {"mapping": message(), "json-text": json.dumps(message()), "dot-scene": NEWER, "echo-yaml": echo_yaml("panda_link0")}[encoding]
    _check(_obstacles(client, scene))


@pytest.mark.slow
def test_the_older_dot_scene_format(client):
    obs = _obstacles(client, OLDER)
    assert len(obs) == 1 and obs[0]["type"] == "box"
    np.testing.assert_allclose(obs[0]["center"], [0.5, 0.0, 0.3])


def test_world_frame_through_base_pose(client):
    """The base stands at (0.2, -0.1, 0.05) in the world, turned 90 degrees about z: an object at w in
    the world is at Rz(-90) (w - t) in the base frame (written out here)."""
    t = np.array([0.2, -0.1, 0.05])

    def to_base(w):
        d = np.asarray(w, float) - t
        return [d[1], -d[0], d[2]]  # Rz(-90) applied to d

    world = message("world")
    # the objects of message() but posed in the world: shift each object pose by the base's placement
    expected_world = [("box", [0.5, 0.0, 0.3]), ("cylinder", [1.0, 1.0, 0.5]), ("sphere", [1.0, 2.0, 1.0])]
    obs = _obstacles(client, world, {"position": t.tolist(), "orientation": Q90})
    for o, (_, c) in zip(obs, expected_world):
        np.testing.assert_allclose(o["center"], to_base(c), atol=1e-12)
    # without base_pose the base is at the world's origin
    _check(_obstacles(client, message("world")))
    _check(_obstacles(client, message("/world")))


def test_an_unknown_frame_is_a_422_naming_it(client):
    body = {"robot": {"preset": "panda"}, "configurations": [], "moveit_scene": message("camera_depth_optical_frame")}
    r = client.post("/v1/robots/geometry", json=body)
    assert r.status_code == 422
    assert "camera_depth_optical_frame" in r.json()["detail"] and "base_pose" in r.json()["detail"]


@pytest.mark.parametrize("text, needle", [
    ("(s)\n* a\n1\nmesh\n3 1\n0 0 0\n1 0 0\n0 1 0\n0 1 2\n0 0 0\n0 0 0 1\n0 0 0 0\n.\n", "only box, sphere, cylinder"),
    ("(s)\n* a\n1\nbox\n0.1 0.2\n", "ends inside"),
    ("(s)\n* a\n1\nbox\n0.1 0.2 nan\n0 0 0\n0 0 0 1\n0 0 0 0\n.\n", "finite"),
])
def test_bad_dot_scene_files_are_clear_422s(client, text, needle):
    r = client.post("/v1/robots/geometry", json={"robot": {"preset": "panda"}, "configurations": [], "moveit_scene": text})
    assert r.status_code == 422 and needle in r.json()["detail"], r.text
