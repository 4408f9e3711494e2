"""Joint constraints (000) and OSQP trajectories for the URDF Panda, over HTTP and the CLI, checked
with the independent DH kinematics of tests/independent.py: witnesses on their task points and
inside the constraints, a trajectory that stays inside them and ends on its points, and the
reported self-collision clearance against brute-force sampling of the capsule cores (the
trajectory is not checked against obstacles: a request carries none, and the response says so)."""

from __future__ import annotations

import io
import json
import sys

import numpy as np
import pytest
from fastapi.testclient import TestClient
from independent import panda_flange
from scipy.spatial.transform import Rotation

from ftplan.service import schemas as S
from ftplan.service.app import create_app
from ftplan.service.cli.main import main
from ftplan.service.settings import Settings
from ftplan.solver import kinematics, preset
from ftplan.solver.geometry.work_cells import generate_cell


def _pose(q: np.ndarray) -> np.ndarray:
    T = panda_flange(np.asarray(q, float))
    return np.concatenate([T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_rotvec()])


def _points() -> list[list[float]]:
    """Two pose-task points: the start of a table cell after two joint moves of 0.08 rad."""
    robot = preset("panda")
    start = generate_cell(robot, "table", 1, goals=1).start_configuration
    rng = np.random.default_rng([1, 7])
    out: list[list[float]] = []
    while len(out) < 2:
        d = rng.normal(size=7)
        q = start + 0.08 * d / np.linalg.norm(d)
        if np.all(q >= robot.lower) and np.all(q <= robot.upper):
            out.append(_pose(q).tolist())
    return out


def _sampled_self_clearance(robot, Q: np.ndarray, step: float = 0.002) -> float:
    """min over configurations and checked element pairs of (distance between points sampled
    along the two capsule cores) - r_a - r_b: never below the exact value, above it by at most
    the sampling error (<= step)."""
    model = robot.collision_model()
    radius = np.asarray(model.radius)
    best = np.inf
    for seg in robot.collision_segments(Q):
        pts = []
        for a, b in seg:
            k = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
            pts.append(a + np.linspace(0, 1, k)[:, None] * (b - a))
        for i, j in model.pairs:
            d = np.linalg.norm(pts[i][:, None] - pts[j][None], axis=-1).min()
            best = min(best, float(d - radius[i] - radius[j]))
    return best


@pytest.fixture(scope="module")
def client():
    app = create_app(Settings(workers=1, warm_workers=False, max_time_limit_s=120, default_time_limit_s=120))
    with TestClient(app) as c:
        yield c


@pytest.mark.slow
def test_panda_constraints_and_trajectory_over_http(client):
    robot = preset("panda")
    pts = _points()
    r = client.post("/v1/joint-constraints", json={"robot": {"preset": "panda"}, "task_points": pts})
    assert r.status_code == 200, r.text
    jc = r.json()
    assert jc["feasible"], jc["reason"]
    cons = np.array(jc["constraints"])
    assert np.all(cons[:, 0] >= robot.lower - 1e-6) and np.all(cons[:, 1] <= robot.upper + 1e-6)
    for w, x in zip(jc["witnesses"], pts):
        assert np.all(np.array(w) >= cons[:, 0] - 1e-9) and np.all(np.array(w) <= cons[:, 1] + 1e-9)
        assert np.allclose(_pose(w), x, atol=1e-6)
    body = {"robot": {"preset": "panda"}, "task_points": pts, "start_configuration": jc["witnesses"][0], "dt": 0.05,
            "constraints": jc["constraints"]}
    r = client.post("/v1/trajectories", json=body)
    assert r.status_code == 200, r.text
    tr = r.json()
    assert tr["reached"] == [True, True] and tr["within_constraints"]
    Q = np.array(tr["configurations"])
    assert np.all(Q >= cons[:, 0] - 1e-9) and np.all(Q <= cons[:, 1] + 1e-9)
    assert np.linalg.norm(_pose(Q[-1]) - np.array(pts[-1])) <= 1e-4 + 1e-9
    assert tr["self_clearance"] is not None and tr["self_clearance"] > 0
    sampled = _sampled_self_clearance(robot, Q)
    assert tr["self_clearance"] <= sampled + 1e-12 and sampled - tr["self_clearance"] <= 0.002
    # a locked joint: the joint holds its value after the lock
    failed = client.post("/v1/trajectories", json={**body, "failure": {"joint": 2, "time": 0.2}}).json()
    locked = np.array(failed["times"]) >= failed["lock_time"]
    assert np.all(np.array(failed["configurations"])[locked, 2] == failed["locked_value"])


def test_self_collision_is_reported_not_avoided(capsys, monkeypatch):
    """A start configuration where the hand is folded onto the base: the response's clearance is
    negative and a note says that the controller does not avoid self-collision (CLI)."""
    robot = preset("panda")
    folded = np.clip(np.array([0.0, 1.2, 0.0, -3.0, 0.0, 3.7, 0.0]), robot.lower, robot.upper)
    x = kinematics(robot).task_vector(folded[None])[0]
    req = {"robot": {"preset": "panda"}, "task_points": [x.tolist()], "start_configuration": folded.tolist(), "dt": 0.05,
           "constraints": [[float(a), float(b)] for a, b in zip(robot.lower, robot.upper)]}
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(json.dumps(req).encode()), encoding="utf-8"))
    assert main(["trajectory"]) == 0
    tr = json.loads(capsys.readouterr().out)
    assert tr["self_clearance"] < 0
    assert any("touches itself" in n and "does not avoid self-collision" in n for n in tr["notes"])
    assert tr["self_clearance"] <= _sampled_self_clearance(robot, np.array(tr["configurations"])) + 1e-12


@pytest.mark.slow
def test_planar_trajectory_has_no_self_clearance():
    from ftplan.service.operations import trajectory_op

    req = S.TrajectoryRequest.model_validate({"robot": {"preset": "planar3"}, "task_points": [[1.2, 0.3]],
                                              "start_configuration": [0.5, -0.6, -1.5]})
    assert trajectory_op(req).self_clearance is None
    schema = S.TrajectoryResponse.model_json_schema()
    assert "Obstacles are not checked" in schema["properties"]["self_clearance"]["description"]
    assert "NOT checked against any scene" in schema["description"]
