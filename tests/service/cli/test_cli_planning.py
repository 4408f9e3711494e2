"""`ftplan plan` and `ftplan recovery` through the command line: JSON contract, determinism,
errors as one-line messages."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest
from independent import dense
from scenarios import min_clearance, tip

from ftplan.service.cli.main import main

REQ = {
    "robot": {"preset": "planar3-100"},
    "start": [150, 0],
    "goal": [100, 120],
    "obstacles": [{"type": "circle", "center": [-150, 50], "radius": 20}, {"type": "circle", "center": [0, -200], "radius": 20}],
}


def run(capsys, monkeypatch, op, payload):
    monkeypatch.setattr("sys.stdin", io.StringIO(json.dumps(payload)))
    code = main([op])
    out, err = capsys.readouterr()
    return code, out, err


def test_plan_contract(capsys, monkeypatch):
    code, out, err = run(capsys, monkeypatch, "plan", {**REQ, "options": {"include_surface": True}})
    assert code == 0, err
    resp = json.loads(out)
    assert resp["status"] == "guaranteed"
    path = np.array(resp["path"])
    assert np.max(np.linalg.norm(np.diff(path, axis=0), axis=1)) <= math.radians(2) * (1 + 1e-9)
    assert np.allclose(path[0], resp["start_configuration"]) and np.allclose(path[-1], resp["goal_configuration"])
    assert np.linalg.norm(tip(path[0])[0] - REQ["start"]) < 1e-6
    assert np.linalg.norm(tip(path[-1])[0] - REQ["goal"]) < 1e-6
    c = np.array([o["center"] for o in REQ["obstacles"]], float)
    r = np.array([o["radius"] for o in REQ["obstacles"]], float)
    assert min_clearance(dense(path, math.radians(0.1)), c, r).min() > 0
    box = np.array(resp["failure_box"])
    assert np.all(path >= box[:, 0] - 1e-12) and np.all(path <= box[:, 1] + 1e-12)
    assert set(resp["timings_ms"]) == {"manifolds", "obstacle_free", "necessary", "sufficient", "total"}
    assert len(resp["surface"]["paths"]) == len(resp["goal_segment"])
    for key in ("Ms_length_deg", "Mg_length_deg", "Ms_obstacle_free_fraction", "Ms_nc_fraction", "straight_path_share", "paths_tried"):
        assert key in resp["stats"]


def test_plan_is_deterministic_apart_from_timings(capsys, monkeypatch):
    outs = []
    for _ in range(2):
        code, out, _ = run(capsys, monkeypatch, "plan", REQ)
        assert code == 0
        d = json.loads(out)
        d.pop("timings_ms")
        outs.append(json.dumps(d, sort_keys=True))
    assert outs[0] == outs[1]


@pytest.mark.parametrize("joint", [0, 1, 2])
def test_recovery_contract(capsys, monkeypatch, joint):
    code, out, err = run(capsys, monkeypatch, "recovery", {**REQ, "failure": {"joint": joint, "at": 0.37}})
    assert code == 0, err
    resp = json.loads(out)
    path = np.array(resp["path"])
    assert resp["locked_joint"] == joint
    assert np.all(path[:, joint] == resp["locked_value"])
    assert np.linalg.norm(tip(path[-1])[0] - REQ["goal"]) <= 1e-6 * 300


@pytest.mark.parametrize(
    "payload, needle",
    [
        ({**REQ, "goal": [400, 0]}, "goal"),
        ({**REQ, "start": [0, 301]}, "start"),
        ({**REQ, "obstacles": [{"type": "sphere", "center": [0, 0, 0], "radius": 1}]}, "obstacles"),
        ({**REQ, "obstacles": [{"type": "circle", "center": [0, 0], "radius": -1}]}, "radius"),
        ({**REQ, "options": {"step_deg": 0.01}}, "step_deg"),
        ({**REQ, "robot": {"preset": "puma560"}, "start": [0.4, 0.2, 0.3], "goal": [0.45, 0.1, 0.25], "obstacles": [],
          "options": {"method": "complete"}}, "redundancy"),
    ],
)
def test_plan_bad_input(capsys, monkeypatch, payload, needle):
    code, out, err = run(capsys, monkeypatch, "plan", payload)
    assert code == 2 and out == ""
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_recovery_bad_input(capsys, monkeypatch):
    code, _, err = run(capsys, monkeypatch, "recovery", {**REQ, "failure": {"joint": 3, "at": 0.5}})
    assert code == 2 and "joint" in err
    code, _, err = run(capsys, monkeypatch, "recovery", {**REQ, "failure": {"joint": 0}})
    assert code == 2 and "exactly one" in err
    blocked = {**REQ, "obstacles": [{"type": "circle", "center": [0, 0], "radius": 10}]}
    code, _, err = run(capsys, monkeypatch, "recovery", {**blocked, "failure": {"joint": 0, "at": 0.5}})
    assert code == 2 and "not guaranteed" in err


@pytest.mark.parametrize("at", [0.0, 0.5, 1.0])
def test_recovery_operation_with_start_at_the_goal(at):
    """Regression: start (150, 0), goal 1e-6 away: the plan said "guaranteed" and the recovery
    operation failed (an IndexError-like 500 at at = 0, "no node on H_1" at 0.5).  Now the plan is
    guaranteed and every joint recovers, checked apart (own kinematics)."""
    from ftplan.service import operations, schemas

    base = {"robot": {"preset": "planar3-100"}, "start": [150, 0], "goal": [150, 1e-6]}
    plan = operations.plan_op(schemas.PlanRequest.model_validate(base))
    assert plan.status == "guaranteed"
    for joint in range(3):
        req = schemas.RecoveryRequest.model_validate({**base, "failure": {"joint": joint, "at": at}})
        rec = operations.recovery_op(req)
        path = np.array(rec.path)
        assert rec.locked_joint == joint and np.all(path[:, joint] == rec.locked_value)
        assert np.linalg.norm(tip(path[-1])[0] - np.array(base["goal"])) <= 1e-6 * 300
        assert np.min(np.linalg.norm(np.array(plan.path) - path[0], axis=1)) <= math.radians(2)


# ------------------------------------------------------------------ scenes and joint states
SCENE_YAML = """
world:
  collision_objects:
    - id: table
      header: {frame_id: world}
      primitives:
        - {type: BOX, dimensions: [1.0, 0.8, 0.1]}
        - {type: CYLINDER, dimensions: [0.5, 0.05]}
      primitive_poses:
        - position: {x: 0.5, y: 0.0, z: 0.3}
        - position: {x: 0.5, y: 0.3, z: 0.0}
          orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
    - id: ball
      header: {frame_id: world}
      primitives: [{type: SPHERE, dimensions: [0.1]}]
      primitive_poses: [{position: {x: -0.3, y: 0.2, z: 0.5}}]
allowed_collision_matrix:
  entry_names: [ball, table]
  entry_values:
    - enabled: [false, true]
    - enabled: [true, false]
"""


def test_scene_command_prints_obstacles(tmp_path, capsys):
    f = tmp_path / "cell.scene.yaml"
    f.write_text(SCENE_YAML)
    assert main(["scene", str(f)]) == 0
    out = json.loads(capsys.readouterr().out)
    obs = out["obstacles"]
    assert [o["type"] for o in obs] == ["box", "cylinder", "sphere"]
    assert obs[0]["center"] == [0.5, 0.0, 0.3] and obs[0]["half_extents"] == [0.5, 0.4, 0.05]
    assert obs[1]["radius"] == 0.05 and obs[1]["length"] == 0.5
    assert obs[2]["radius"] == 0.1
    assert out["names"] == ["table", "table", "ball"] and out["allowed_collisions"] == [["ball", "table"]]
    # the printed obstacles are a plan request's obstacles
    robot = {"type": "dh", "links": [{"a": 0.1, "alpha": 1.5707963267948966, "d": 0.2}, {"a": 0.3, "alpha": 0.0, "d": 0.0},
                                     {"a": 0.1, "alpha": 1.5707963267948966, "d": 0.0}, {"a": 0.3, "alpha": 0.0, "d": 0.0}]}
    from ftplan.service.schemas import PlanRequest

    PlanRequest.model_validate({"robot": robot, "start": [0.3, 0.1, 0.2], "goal": [0.1, 0.3, 0.2], "obstacles": obs})


def test_scene_command_bad_files(tmp_path, capsys):
    assert main(["scene", str(tmp_path / "missing.yaml")]) == 2
    assert "cannot read" in capsys.readouterr().err
    f = tmp_path / "mesh.yaml"
    f.write_text("world:\n  collision_objects:\n    - id: m\n      meshes: [{triangles: []}]\n")
    assert main(["scene", str(f)]) == 2
    err = capsys.readouterr().err
    assert "mesh" in err and err.count("\n") == 1


def test_plan_from_start_configuration_and_batch_recovery(capsys, monkeypatch):
    code, out, _ = run(capsys, monkeypatch, "plan", REQ)
    assert code == 0
    theta = json.loads(out)["start_configuration"]
    req = {k: v for k, v in REQ.items() if k != "start"} | {"start_configuration": theta}
    code, out, err = run(capsys, monkeypatch, "plan", req)
    assert code == 0, err
    p = json.loads(out)
    assert p["status"] == "guaranteed" and p["path"][0] == theta
    code, out, err = run(capsys, monkeypatch, "recovery", {**req, "failures": [{"joint": 1, "at": 0.4}, {"joint": 2, "at": 0.9}]})
    assert code == 0, err
    recs = json.loads(out)["recoveries"]
    assert [r["locked_joint"] for r in recs] == [1, 2]
    code, _, err = run(capsys, monkeypatch, "plan", {**REQ, "start_configuration": theta})
    assert code == 2 and "exactly one" in err
