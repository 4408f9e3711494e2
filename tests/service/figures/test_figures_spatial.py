"""3-D figures of spatial plans and recoveries through the Accept header: a PNG (or SVG) for a Panda
plan in a generated cell and for its recoveries, JSON the default; the figure data carry the
collision model and the obstacles; every obstacle kind is drawn."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient
from scipy.spatial.transform import Rotation

import ftplan.service.figures.draw as figures
from ftplan.service import schemas as S
from ftplan.service.app import create_app
from ftplan.service.figures.data import obstacles_out
from ftplan.service.operations import OPERATIONS
from ftplan.service.settings import Settings
from ftplan.solver import kinematics, preset
from ftplan.solver.geometry.work_cells import generate_cell

PNG = b"\x89PNG\r\n\x1a\n"


def _panda_body() -> dict:
    """A guaranteed Panda plan request: a short move from the start task point of a table cell
    (seed 3: guaranteed in benchmarks/bench_panda_cells.py)."""
    robot = preset("panda")
    kin = kinematics(robot)
    cell = generate_cell(robot, "table", 3, goals=1)
    rng = np.random.default_rng([3, 7])
    while True:
        d = rng.normal(size=7)
        q = cell.start_configuration + 0.15 * d / np.linalg.norm(d)
        if np.all(q >= robot.lower) and np.all(q <= robot.upper):
            break
    return {
        "robot": {"preset": "panda"},
        "start": kin.task_vector(cell.start_configuration[None])[0].tolist(),
        "goal": kin.task_vector(q[None])[0].tolist(),
        "obstacles": [o.model_dump(exclude_none=True) for o in obstacles_out(cell.scene)],
        "options": {"time_limit_s": 60, "method": "surface"},
    }


@pytest.fixture(scope="module")
def client():
    app = create_app(Settings(workers=1, warm_workers=False, max_time_limit_s=120, default_time_limit_s=120))
    with TestClient(app) as c:
        yield c


@pytest.fixture(scope="module")
def body():
    return _panda_body()


@pytest.mark.slow
def test_panda_plan_and_recovery_figures(client, body):
    r = client.post("/v1/plans", json=body)
    assert r.status_code == 200 and r.headers["content-type"] == "application/json"
    assert r.json()["status"] == "guaranteed"
    png = client.post("/v1/plans", json=body, headers={"Accept": "image/png"})
    assert png.status_code == 200 and png.headers["content-type"] == "image/png" and png.content[:8] == PNG
    svg = client.post("/v1/plans", json=body, headers={"Accept": "image/svg+xml"})
    assert svg.status_code == 200 and b"<svg" in svg.content
    rec = {**body, "failure": {"joint": 3, "at": 0.5}}
    js = client.post("/v1/plans/recovery", json=rec)
    assert js.status_code == 200 and js.headers["content-type"] == "application/json" and js.json()["locked_joint"] == 3
    png = client.post("/v1/plans/recovery", json=rec, headers={"Accept": "image/png"})
    assert png.status_code == 200 and png.content[:8] == PNG
    batch = {**body, "failures": [{"joint": 0, "at": 0.2}, {"joint": 6, "at": 1.0}]}
    png = client.post("/v1/plans/recovery", json=batch, headers={"Accept": "image/png"})
    assert png.status_code == 200 and png.content[:8] == PNG
    both = client.post("/v1/plans/recovery", json=rec, headers={"Accept": "application/json, image/png;q=0.5"})
    assert both.headers["content-type"] == "application/json"


@pytest.mark.slow
def test_recovery_figure_data_names_the_locked_joint(body):
    model, handler = OPERATIONS["recovery-figure"]
    fig = handler(model.model_validate({**body, "failure": {"joint": 3, "at": 0.5}}))
    assert isinstance(fig, S.PlanFigure) and fig.spatial is not None
    robot = preset("panda")
    assert fig.spatial.joint_names[3] == "panda_joint4" and fig.recoveries[0].locked_joint == 3
    assert len(fig.spatial.radii) == len(robot.collision_model().radius)
    assert len(fig.spatial.obstacles) == len(body["obstacles"])
    # the drawn poses are the collision model at the recovery's configurations
    last = np.array(fig.recoveries[0].path[-1])
    assert np.allclose(fig.spatial.recoveries[0].poses[-1], robot.collision_segments(last[None])[0], atol=1e-12)
    tool = kinematics(robot).task_vector(last[None])[0][:3]
    assert np.allclose(fig.spatial.recoveries[0].tool_path[-1], tool, atol=1e-12)


@pytest.mark.slow
def test_not_guaranteed_recovery_figure_is_a_409(client, body):
    cell = generate_cell(preset("panda"), "table", 0, goals=1)
    bad = {**body, "start": None, "start_configuration": cell.start_configuration.tolist(), "goal": cell.goals[0].tolist(),
           "obstacles": [o.model_dump(exclude_none=True) for o in obstacles_out(cell.scene)], "failure": {"joint": 0, "at": 0.5}}
    r = client.post("/v1/plans/recovery", json=bad, headers={"Accept": "image/png"})
    assert r.status_code == 409 and r.headers["content-type"].startswith("application/problem+json")
    assert "not guaranteed" in r.json()["detail"]


@pytest.mark.slow
def test_planar_recovery_figure(client):
    body = {"robot": {"preset": "planar3"}, "start": [1.5, 0.5], "goal": [1.0, 1.0], "obstacles": [],
            "failure": {"joint": 1, "at": 0.5}}
    r = client.post("/v1/plans/recovery", json=body)
    if r.status_code == 409:
        pytest.skip("this planar plan is not guaranteed")
    png = client.post("/v1/plans/recovery", json=body, headers={"Accept": "image/png"})
    assert png.status_code == 200 and png.content[:8] == PNG


@pytest.mark.slow
def test_every_obstacle_kind_is_drawn():
    seg = [[[0.0, 0.0, 0.0], [0.0, 0.0, 0.3]], [[0.0, 0.0, 0.3], [0.0, 0.0, 0.3]]]
    sweep = {"poses": [seg, seg], "tool_path": [[0.0, 0.0, 0.3], [0.1, 0.0, 0.3]]}
    figure = {
        "plan": {"status": "guaranteed"},
        "recoveries": [{"locked_joint": 0, "locked_value": 0.1, "path": [[0.0, 0.0], [0.1, 0.0]], "goal_error": 0.0}],
        "spatial": {
            "links": ["a", "b"], "radii": [0.05, 0.08], "joint_names": ["j0", "j1"], "reach": 0.4,
            "obstacles": [{"type": "sphere", "center": [0.3, 0, 0], "radius": 0.1},
                          {"type": "box", "center": [0, 0.3, 0], "half_extents": [0.1, 0.05, 0.02], "orientation": [0, 0, 0.38, 0.92]},
                          {"type": "cylinder", "center": [0, -0.3, 0], "radius": 0.05, "length": 0.2, "orientation": None},
                          {"type": "capsule", "center": [-0.3, 0, 0], "radius": 0.05, "length": 0.2, "orientation": [1, 0, 0, 1]}],
            "nominal": sweep, "recoveries": [sweep],
        },
    }
    assert figures.plan_spatial(figure, "png")[:8] == PNG
    assert figures.plan_recovery(figure, "png")[:8] == PNG
    box = figure["spatial"]["obstacles"][1]
    lines = figures.obstacle_lines(box)
    assert len(lines) == 12  # a box's edges, between its 8 corners
    corners = np.unique(np.round(np.concatenate(lines), 9), axis=0)
    signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])
    rot = Rotation.from_quat(box["orientation"]).as_matrix()
    want = np.unique(np.round(np.array(box["center"]) + (signs * box["half_extents"]) @ rot.T, 9), axis=0)
    assert np.allclose(corners, want, atol=1e-8)
