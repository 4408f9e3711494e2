"""`ftplan plan` and `ftplan recovery` through the command line: JSON contract, determinism,
errors as one-line messages."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest
from ftplan.service.cli import main
from scenarios import densify, min_clearance, tip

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
    assert min_clearance(densify(path, math.radians(0.1)), c, r).min() > 0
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
        ({**REQ, "robot": {"preset": "puma560"}, "start": [0.4, 0.2, 0.3], "goal": [0.45, 0.1, 0.25], "obstacles": []}, "redundancy"),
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
