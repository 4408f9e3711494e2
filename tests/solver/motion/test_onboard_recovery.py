"""The on-board recovery (ftplan.solver.motion.onboard, numpy only) from a plan's recovery table.

Checked: the module loads with numpy alone; its chain's task errors and Jacobians equal the
planner's kinematics; for every joint and many failure points its recovery equals the planner's
surface recovery within 1e-9 rad (JSON and .npz tables alike), keeps the failed joint locked, stays
inside the limits, ends at the goal by the test's own forward kinematics (planar closed form, the
Panda's DH frames) and keeps clear of the obstacle (brute force); bad input is refused."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from independent import dense, panda_flange
from scenarios import min_clearance, tip

from ftplan.solver import InvalidInputError, Obstacles, kinematics, plan, preset
from ftplan.solver.motion import onboard
from ftplan.solver.motion.recovery_table import read_table, recovery_table, table_bytes
from ftplan.solver.planning.recovery import recover_on_surface

ROOT = Path(__file__).resolve().parents[3]
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
#: a start for the pose and axis tasks: from the ready pose, joint 5 locked at pi/2 loses every nearby goal
Q0 = np.array([0.3, -0.5, 0.2, -2.0, 0.3, 1.8, 0.5])
DISC = (np.array([[-150.0, 50.0]]), np.array([20.0]))


@pytest.fixture(scope="module")
def planar():
    p = plan(preset("planar3-100"), np.array([150.0, 0.0]), np.array([100.0, 120.0]), Obstacles(*DISC))
    assert p.status == "guaranteed"
    return p


def _panda(task: str):
    """The first guaranteed Panda plan from the ready pose to the forward kinematics of a nearby
    joint state (small moves in a few seeded directions)."""
    robot = preset("panda", task)
    kin = kinematics(robot)
    q0 = READY if task == "position" else Q0
    rng = np.random.default_rng(7)
    for _ in range(12):
        d = rng.normal(size=7)
        for s in (0.05, 0.02):
            goal = kin.task_vector((q0 + s * d / np.linalg.norm(d))[None])[0]
            p = plan(robot, None, goal, None, start_configuration=q0)
            if p.status == "guaranteed" and not p.surface.trivial:
                return p
    raise AssertionError(f"no guaranteed {task} plan found")


@pytest.fixture(scope="module")
def panda_plans():
    return {task: _panda(task) for task in ("position", "pose", "axis")}


def test_the_module_loads_with_numpy_alone():
    code = ("import importlib.util, sys\n"
            f"spec = importlib.util.spec_from_file_location('onboard', {str(ROOT / 'solver' / 'motion' / 'onboard.py')!r})\n"
            "m = importlib.util.module_from_spec(spec); sys.modules['onboard'] = m; spec.loader.exec_module(m)\n"
            "bad = [k for k in sys.modules if k.split('.')[0] in ('ftplan', 'casadi', 'scipy', 'pydantic')]\n"
            "print(bad)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stderr + out.stdout


def test_densify_keeps_the_vertices_and_cuts_each_segment_into_the_fewest_short_pieces():
    """Checked point by point: the given vertices appear exactly and in order; between two of them
    the points lie on the segment, evenly, ceil(length / step) pieces of it (1 for a repeated
    vertex), none longer than the step."""
    rng = np.random.default_rng(11)
    for _ in range(200):
        pts = rng.normal(size=(int(rng.integers(1, 9)), int(rng.integers(1, 8))))
        if len(pts) > 2:
            pts[2] = pts[1]  # a zero-length segment
        step = float(rng.uniform(0.05, 1.5))
        out = onboard.densify(pts, step)
        want = [1 + sum(max(1, int(np.ceil(np.linalg.norm(b - a) / step))) for a, b in zip(pts[:i], pts[1 : i + 1]))
                for i in range(len(pts))]
        assert len(out) == want[-1]
        for i, row in enumerate(want):
            assert np.array_equal(out[row - 1], pts[i])
        for i in range(len(pts) - 1):
            a, b, piece = pts[i], pts[i + 1], out[want[i] - 1 : want[i + 1]]
            m = len(piece) - 1
            assert np.allclose(piece, a + np.arange(m + 1)[:, None] / m * (b - a), rtol=0, atol=1e-12)
            assert np.linalg.norm(np.diff(piece, axis=0), axis=1).max() <= step * (1 + 1e-12)


@pytest.mark.parametrize("name, task", [("planar3", "position"), ("planar4-pose", "pose"), ("panda", "position"), ("panda", "pose"),
                                        ("panda", "axis"), ("panda-dh", "pose"), ("xarm7", "axis"), ("puma560", "position"),
                                        ("dh-modified", "axis")])
def test_the_chain_gives_the_planners_task_errors_and_jacobians(name, task):
    from ftplan.solver import DHLink, dh_robot, planar_robot

    if name == "planar4-pose":
        robot = planar_robot([1.0, 0.8, 0.6, 0.4], task="pose")
    elif name == "dh-modified":
        links = [DHLink(0.1 * k, 0.7 * (-1) ** k, 0.05 * k, 0.2) for k in range(6)]
        robot = dh_robot(links, convention="modified", tool=(0.01, 0.02, 0.1), task="axis")
    else:
        robot = preset(name, task)
    kin = kinematics(robot)
    table = onboard.load(json.loads(json.dumps(_table_for(robot))))
    rng = np.random.default_rng(2)
    lo, hi = np.where(robot.continuous, -np.pi, robot.lower), np.where(robot.continuous, np.pi, robot.upper)
    xp = kin.target_param(kin.task_vector(rng.uniform(lo, hi)[None])[0])
    for q in rng.uniform(lo, hi, (20, robot.n)):
        e, J = table["chain"].residual_jacobian(q, xp)
        e_ref, J_ref = (np.asarray(a) for a in kin.at("res_jac", q, xp))
        np.testing.assert_allclose(e, e_ref.ravel(), atol=1e-12, rtol=1e-11)  # axis errors grow near the pole
        np.testing.assert_allclose(J, J_ref, atol=1e-12, rtol=1e-11)


def _table_for(robot) -> dict:
    """A table of ``robot`` with a placeholder surface (only its chain is used)."""
    from ftplan.solver.motion.recovery_table import chain_table

    n = robot.n
    return {"format": "ftplan-recovery-table/1", "chain": chain_table(robot), "vertices": np.zeros((2, 2, n)).tolist(),
            "crossing": [-1, -1], "xp": [0.0], "lower": [0.0] * n, "upper": [0.0] * n, "continuous": [True] * n}


def _same_as_the_planner(p, table, joints, points):
    for j in joints:
        for at in points:
            ref = recover_on_surface(p, j, at=float(at), shortcut=False)
            got, err = onboard.recover(table, j, at=float(at))
            assert got.shape == ref.path.shape, (j, at)
            np.testing.assert_allclose(got, ref.path, atol=1e-9, rtol=0)
            assert np.ptp(got[:, j]) == 0.0 and err <= 1e-6 * p.robot.reach
            yield j, got


@pytest.mark.slow
def test_planar_recoveries_equal_the_planners_and_check(planar):
    for form in (recovery_table(planar), json.loads(json.dumps(recovery_table(planar))), table_bytes(recovery_table(planar))):
        table = read_table(form)
        for _, path in _same_as_the_planner(planar, table, range(3), np.linspace(0, 1, 13)):
            np.testing.assert_allclose(tip(path[-1])[0], planar.goal, atol=1e-6)
            assert min_clearance(dense(path, 0.002), *DISC).min() > 0


def test_a_failure_given_by_configuration(planar):
    table = read_table(recovery_table(planar))
    q = planar.path[len(planar.path) // 3]
    for j in range(3):
        ref = recover_on_surface(planar, j, configuration=q, shortcut=False)
        got, _ = onboard.recover(table, j, configuration=q)
        np.testing.assert_allclose(got, ref.path, atol=1e-9, rtol=0)


@pytest.mark.slow
@pytest.mark.parametrize("task", ["position", "pose", "axis"])
def test_panda_recoveries_equal_the_planners_and_reach_the_goal(panda_plans, task):
    p = panda_plans[task]
    table = read_table(table_bytes(recovery_table(p)))
    for _, path in _same_as_the_planner(p, table, range(7), np.linspace(0, 1, 7)):
        T = panda_flange(path[-1])
        np.testing.assert_allclose(T[:3, 3], p.goal[:3], atol=1e-6)
        assert np.all(path >= p.robot.lower - 1e-9) and np.all(path <= p.robot.upper + 1e-9)


def test_bad_input_is_refused(planar):
    table = read_table(recovery_table(planar))
    with pytest.raises(onboard.RecoveryError, match="joint must be"):
        onboard.recover(table, 3, at=0.5)
    with pytest.raises(onboard.RecoveryError, match=r"\[0, 1\]"):
        onboard.recover(table, 0, at=1.5)
    with pytest.raises(onboard.RecoveryError, match="from the nominal path"):
        onboard.recover(table, 0, configuration=planar.path[0] + 0.3)
    with pytest.raises(onboard.RecoveryError, match="not an ftplan recovery table"):
        read_table({"format": "other"})
    failed = plan(preset("planar3-100"), np.array([150.0, 0.0]), np.array([-150.0, 0.0]), Obstacles(*DISC))
    if failed.status != "guaranteed":
        with pytest.raises(InvalidInputError, match="guaranteed surface plan"):
            recovery_table(failed)


@pytest.mark.slow
def test_the_table_over_http_json_and_npz(planar):
    from fastapi.testclient import TestClient

    from ftplan.service.app import create_app
    from ftplan.service.settings import Settings

    body = {"robot": {"preset": "planar3-100"}, "start": [150, 0], "goal": [100, 120],
            "obstacles": [{"type": "circle", "center": [-150, 50], "radius": 20}]}
    with TestClient(create_app(Settings(workers=1, warm_workers=False))) as c:
        r = c.post("/v1/plans/recovery-table", json=body)
        assert r.status_code == 200 and r.json()["format"] == "ftplan-recovery-table/1"
        z = c.post("/v1/plans/recovery-table", json=body, headers={"accept": "application/x-npz"})
        assert z.status_code == 200 and z.headers["content-type"] == "application/x-npz"
        for table in (read_table(r.text), read_table(z.content)):
            for j in range(3):
                got, _ = onboard.recover(table, j, at=0.4)
                np.testing.assert_allclose(got, recover_on_surface(planar, j, at=0.4, shortcut=False).path, atol=1e-9, rtol=0)
        blocked = body | {"obstacles": [{"type": "circle", "center": [0, 150], "radius": 140}]}
        r = c.post("/v1/plans/recovery-table", json=blocked)
        assert r.status_code in (409, 422), r.text
