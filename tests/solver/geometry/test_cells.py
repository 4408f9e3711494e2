"""Generated work cells: determinism, goals where the cell puts them (by an independent Panda
forward kinematics), starts and goals inside the limits and clear of every box and cylinder
(distances by clamping, written in tests/independent.py), and the operation's errors."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient
from independent import box_point_distance, cylinder_point_distance, panda_flange
from scipy.spatial.transform import Rotation

from ftplan.service.app import create_app
from ftplan.solver import InvalidInputError, preset, urdf_robot
from ftplan.solver.geometry.shapes import Box, Cylinder
from ftplan.solver.geometry.work_cells import CELL_KINDS, MIN_CLEARANCE, generate_cell
from ftplan.solver.robots.presets import DATA_DIR


def model_points(robot, q: np.ndarray, spacing: float = 0.005) -> tuple[np.ndarray, np.ndarray]:
    """Points along every capsule core of the robot's collision model at q, with their radii."""
    seg = robot.collision_segments(q[None])[0]
    radius = np.asarray(robot.collision_model().radius)
    pts, rads = [], []
    for (a, b), r in zip(seg, radius):
        k = max(2, int(np.ceil(np.linalg.norm(b - a) / spacing)) + 1)
        t = np.linspace(0.0, 1.0, k)[:, None]
        pts.append(a + t * (b - a))
        rads.append(np.full(k, r))
    return np.concatenate(pts), np.concatenate(rads)


def scene_gap(robot, q: np.ndarray, scene) -> float:
    """Smallest (distance of a core point to an obstacle) - (its capsule radius)."""
    P, R = model_points(robot, q)
    best = np.inf
    for s in scene.shapes:
        rot = Rotation.from_quat(s.orientation).as_matrix()
        if isinstance(s, Box):
            d = box_point_distance(P, s.center, s.half_extents, rot)
        elif isinstance(s, Cylinder):
            d = cylinder_point_distance(P, s.center, s.radius, s.length, rot)
        else:
            raise AssertionError(f"unexpected shape {s}")
        best = min(best, float(np.min(d - R)))
    return best


@pytest.mark.slow
@pytest.mark.parametrize("kind", CELL_KINDS)
def test_panda_cells(kind):
    robot = preset("panda")
    cell = generate_cell(robot, kind, seed=5, goals=3)
    again = generate_cell(robot, kind, seed=5, goals=3)
    assert np.array_equal(cell.start_configuration, again.start_configuration)
    assert np.array_equal(cell.goal_configurations, again.goal_configurations)
    other = generate_cell(robot, kind, seed=6, goals=3)
    assert not np.array_equal(cell.goal_configurations, other.goal_configurations)
    assert len(cell.goals) == 3
    for q in [cell.start_configuration, *cell.goal_configurations]:
        assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
        # the solver certifies >= MIN_CLEARANCE; the independent sampled gap can only be larger
        assert scene_gap(robot, q, cell.scene) >= MIN_CLEARANCE - 1e-9
    for q, x in zip(cell.goal_configurations, cell.goals):
        T = panda_flange(q)
        assert np.allclose(T[:3, 3], x[:3], atol=1e-9)
        assert np.allclose(Rotation.from_rotvec(x[3:]).as_matrix(), T[:3, :3], atol=1e-8)
        z = T[:3, 2]
        want = np.array([1.0, 0, 0]) if kind == "shelf" else np.array([0, 0, -1.0])
        assert z @ want > 1 - 1e-8  # the tool axis is the approach direction


@pytest.mark.slow
@pytest.mark.parametrize("task", ["position", "axis"])
def test_goals_follow_the_task_kind(task):
    text = (DATA_DIR / "panda/panda_collision.urdf").read_text()
    srdf = (DATA_DIR / "panda/panda.srdf").read_text()
    robot = urdf_robot(text, "panda_link0", "panda_link8", task=task, srdf=srdf, mesh_dir=str(DATA_DIR / "panda"))
    cell = generate_cell(robot, "bin", seed=3, goals=2)
    assert cell.goals.shape == (2, robot.m + (task == "axis"))
    for q, x in zip(cell.goal_configurations, cell.goals):
        T = panda_flange(q)
        assert np.allclose(x[:3], T[:3, 3], atol=1e-9)
        if task == "axis":
            assert np.allclose(x[3:], T[:3, 2], atol=1e-9) and T[2, 2] < -1 + 1e-8


def test_bad_input():
    with pytest.raises(InvalidInputError, match="spatial arms"):
        generate_cell(preset("planar3"), "table")
    with pytest.raises(InvalidInputError, match="unknown cell kind"):
        generate_cell(preset("panda"), "attic")
    with pytest.raises(InvalidInputError, match="between 1 and 32"):
        generate_cell(preset("panda"), "bin", goals=0)


@pytest.mark.slow
def test_http_cell_feeds_a_plan_request():
    with TestClient(create_app()) as client:
        r = client.post("/v1/cells", json={"robot": {"preset": "panda"}, "kind": "bin", "seed": 2, "goals": 2})
        assert r.status_code == 200, r.text
        body = r.json()
        assert len(body["obstacles"]) == len(body["names"]) == 5
        req = {"robot": {"preset": "panda"}, "start_configuration": body["start_configuration"], "goal": body["goals"][0],
               "obstacles": body["obstacles"], "options": {"time_limit_s": 1.0, "max_pairs": 1}}
        from ftplan.service import schemas as S

        S.PlanRequest.model_validate(req)  # the cell's answer is a valid plan request as it stands
        bad = client.post("/v1/cells", json={"robot": {"preset": "planar3"}, "kind": "bin"})
        assert bad.status_code == 422 and "spatial" in bad.json()["detail"]
        bad = client.post("/v1/cells", json={"robot": {"preset": "panda"}, "kind": "bin", "goals": 99})
        assert bad.status_code == 422
