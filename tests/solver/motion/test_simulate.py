"""Execution in MuJoCo (``ftplan.solver.motion.simulate``, ``POST /v1/plans/simulate``, ``ftplan simulate``).

Independent checks: the MuJoCo model's kinematics against the test's own planar forward kinematics
and ftplan's (body frames, tool point, every collision element's ends) at random configurations;
MuJoCo's distances against the planner's clearance (exact for a planar arm among discs, a lower
bound for a scene); guaranteed plans with each joint locked mid-motion end at the goal without
contact; a recovery straight through an obstacle is flagged.

Tolerances.  The run must end within ``GOAL_TOLERANCE`` x reach (1e-4) of the goal: the brake holds
the joint at its measured angle, which is off the failure configuration's by the tracking error at
the lock (about 1e-5 rad here), and the recovery's goal assumes the planned angle; a lever of at
most the reach turns that into at most 1e-5 x reach, the servos' residual at rest is far below.
No contact may be deeper than ``PENETRATION_TOLERANCE`` x reach (1e-4): the plans are proven free
with positive clearance, and the tracking error (<= 2e-4 rad while moving, the stop's excursion
<= 1e-2 rad) is much smaller than the clearances of these scenes.  The locked joint may move
while its brake catches it at speed (at most 5e-3 rad in these scenes, the equality's time constant
2 dt; docs/study/simulation/ saw up to 7.6e-3 rad on other planar scenes), then stays within 2e-4 rad
of the angle it locked at.
"""

from __future__ import annotations

import json
import sys
import time

import mujoco  # the dev and sim extras install it
import numpy as np
import pytest
from fastapi.testclient import TestClient

import ftplan.service.cli.main as cli
import ftplan.service.figures.draw as figures
from ftplan import solver
from ftplan.service.api.problems import SOLVER_PROBLEMS
from ftplan.service.app import create_app
from ftplan.service.settings import Settings
from ftplan.solver.errors import InvalidInputError, MissingDependencyError, NotGuaranteedError, TimeBudgetExceededError
from ftplan.solver.geometry.arm import Obstacles
from ftplan.solver.geometry.obstacles import Scene
from ftplan.solver.geometry.shapes import Box, Circle
from ftplan.solver.geometry.work_cells import READY_7, generate_cell
from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.motion import mjcf as mjcf_mod
from ftplan.solver.motion.simulate import PHASES, SimOptions, simulate, simulate_motion
from ftplan.solver.planning import STATUS_GUARANTEED, PlanOptions, plan
from ftplan.solver.planning.common import Environment

PLANAR_OBSTACLE = Circle([60.0, 150.0], 20.0)
PLAN = {"robot": {"preset": "planar3-100"}, "start": [150, 0], "goal": [100, 120],
        "obstacles": [{"type": "circle", "center": [60, 150], "radius": 20}], "options": {"time_limit_s": 30}}
URL = "/v1/plans/simulate?time_limit_s=60"


def _compiled(robot, obstacles):
    env = Environment(robot, obstacles)
    text = mjcf_mod.mjcf(robot, env.obstacles, env.pairs, env.skip, 0.002, np.ones(robot.n), np.zeros(robot.n))
    return text, mujoco.MjModel.from_xml_string(text.xml)


def _geom_ends(m, d, g: int) -> np.ndarray:
    c, z = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)[:, 2]
    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.array([c, c])
    h = m.geom_size[g, 1]
    return np.array([c - h * z, c + h * z])


def _planar_fk(lengths: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The test's own planar forward kinematics: vertices (n + 1, 3) in z = 0."""
    phi = np.cumsum(q)
    steps = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1) * lengths[:, None]
    return np.vstack([np.zeros(3), np.cumsum(steps, axis=0)])


def _check_elements(robot, text, m, d, q: np.ndarray, segments: np.ndarray) -> None:
    for e, name in enumerate(text.element_geoms):
        got = _geom_ends(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name))
        err = min(np.abs(got - segments[e]).max(), np.abs(got[::-1] - segments[e]).max())  # the ends in either order
        assert err <= 1e-9 * max(1.0, robot.reach), (name, err)


@pytest.mark.parametrize("name", ["planar3-100", "panda", "puma560", "xarm7"])
def test_the_model_kinematics_are_the_robots(name):
    robot = solver.preset(name, "position")
    obstacles = Obstacles(np.array([[150.0, 50.0]]), np.array([20.0])) if robot.dim == 2 else Scene([Box([0.5, 0, 0.2], [0.1, 0.1, 0.1])])
    text, m = _compiled(robot, obstacles)
    d = mujoco.MjData(m)
    kin = kinematics(robot)
    rng = np.random.default_rng(3)
    for q in rng.uniform(-2.5, 2.5, (25, robot.n)):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        tip = np.asarray(kin.tip(q)).ravel()
        assert np.abs(d.site_xpos[0] - np.pad(tip, (0, 3 - len(tip)))).max() <= 1e-9 * max(1.0, robot.reach)
        seg = robot.collision_segments(q[None])[0]
        if robot.dim == 2:
            own = _planar_fk(np.array(robot.link_lengths), q)
            assert np.abs(d.site_xpos[0] - own[-1]).max() <= 1e-9 * robot.reach
            seg = np.stack([own[:-1], own[1:]], axis=1)  # planar3-100's elements are its links
        _check_elements(robot, text, m, d, q, seg)
        if name == "panda":  # every body frame as the URDF chain's
            T = robot.body_frames(q[None])[0]
            for k in range(1, robot.n + 1):
                b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"body{k}")
                assert np.abs(d.xpos[b] - T[k, :3, 3]).max() <= 1e-9
                assert np.abs(d.xmat[b].reshape(3, 3) - T[k, :3, :3]).max() <= 1e-9


def test_the_checked_pairs_are_the_planners():
    robot = solver.preset("panda", "position")
    scene = Scene([Box([0.5, 0, 0.2], [0.1, 0.1, 0.1]), Box([0, 0.5, 0.2], [0.1, 0.1, 0.1])], names=["a", "b"])
    text, m = _compiled(robot, scene)
    env = Environment(robot, scene)
    E = len(robot.element_link)
    assert m.npair == E * 2 + len(env.pairs) and len(env.pairs) == len(robot.element_pairs) > 0
    assert all(m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 for g in range(m.ngeom))  # no contact but the pairs
    selfs = {(p.geom1, p.geom2) for p in text.pairs if p.kind == "self"}
    assert selfs == {(f"element{i}", f"element{j}") for i, j in env.pairs}


# ------------------------------------------------------------------ guaranteed plans, a joint locked
@pytest.fixture(scope="module")
def planar_plan():
    p = plan(solver.preset("planar3-100"), np.array([150.0, 0.0]), np.array([100.0, 120.0]), [PLANAR_OBSTACLE])
    assert p.status == STATUS_GUARANTEED, p.reason
    return p


@pytest.fixture(scope="module")
def panda_plan():
    robot = solver.preset("panda", "position")
    ready = np.array(READY_7)
    goal = kinematics(robot).task_vector(ready[None])[0] + np.array([0.05, 0.08, -0.06])  # 11 cm away
    cell = generate_cell(robot, "shelf", 0)
    p = plan(robot, None, goal, cell.scene, PlanOptions(time_limit_s=60), start_configuration=ready)
    assert p.status == STATUS_GUARANTEED, p.reason
    return p


def _check_run(sim, joint: int) -> None:
    assert sim.reached_goal, (joint, sim.final_task_error, sim.goal_tolerance)
    assert sim.clean and (not sim.contacts or sim.deepest_contact >= -sim.penetration_tolerance), sim.contacts
    moving = np.isin(sim.phase, [PHASES.index("nominal"), PHASES.index("recovery")])
    assert sim.joint_error[moving].max() <= 2e-4, sim.joint_error[moving].max()
    assert sim.max_joint_error <= 1e-2  # the stop from speed included
    lock = sim.lock
    assert lock.joint == joint and abs(lock.locked_value - lock.planned_value) <= 1e-4
    after = sim.t > lock.time
    assert np.abs(sim.q[after, joint] - lock.locked_value).max() <= 5e-3
    settled = sim.phase >= PHASES.index("recovery")
    assert np.abs(sim.q[settled, joint] - lock.locked_value).max() <= 2e-4
    assert np.abs(sim.q[-1] - sim.recovery_path[-1]).max() <= 2e-4


@pytest.mark.parametrize("joint", [0, 1, 2])
def test_a_planar_plan_with_a_joint_locked_mid_motion(planar_plan, joint):
    sim = simulate(planar_plan, joint, at=0.5)
    _check_run(sim, joint)
    assert sim.lock.at == pytest.approx(0.5, abs=0.01)
    assert sim.recovery is not None and sim.recovery.locked_joint == joint
    # MuJoCo's distance is the planner's clearance for a planar arm among discs
    env = planar_plan.environment
    k = np.arange(0, len(sim.t), 50)
    assert np.abs(sim.distance[k] - env.clearance(sim.q[k])).max() <= 1e-6 * planar_plan.robot.reach


@pytest.mark.slow
@pytest.mark.parametrize("joint", range(7))
def test_a_panda_plan_with_a_joint_locked_mid_motion(panda_plan, joint):
    sim = simulate(panda_plan, joint, time_s=0.5 * _duration(panda_plan))
    _check_run(sim, joint)
    # the planner's clearance of a scene is a certified lower bound of the distance
    k = np.arange(0, len(sim.t), 40)
    assert np.all(sim.distance[k] >= panda_plan.environment.clearance(sim.q[k]) - 1e-9)


def _duration(p) -> float:
    from ftplan.solver.motion import motion_limits, parametrize

    return parametrize(p.path, motion_limits(p.robot)).duration


def test_without_a_failure_the_nominal_motion_alone(planar_plan):
    sim = simulate(planar_plan)
    assert sim.lock is None and sim.recovery is None and set(sim.phase.tolist()) == {0, 3}
    assert sim.reached_goal and sim.clean and sim.joint_error.max() <= 2e-4


# ------------------------------------------------------------------ control cases
def test_a_recovery_through_an_obstacle_is_flagged():
    robot = solver.preset("planar3-100")
    env = Environment(robot, Obstacles(np.array([[0.0, 200.0]]), np.array([20.0])))
    nominal = np.array([[0.2, 0.3, 0.3], [0.6, 0.3, 0.3]])
    target = np.array([np.pi / 2 + 0.5, 0.3, 0.3])
    assert env.clearance(np.linspace(nominal[-1], target, 50)).min() < -10  # the straight motion sweeps through the disc

    def through(joint: int, q: np.ndarray) -> np.ndarray:
        end = target.copy()
        end[joint] = q[joint]
        return np.array([q, end])

    goal = kinematics(robot).task_vector(target[None])[0]
    sim = simulate_motion(robot, env, nominal, goal, joint=2, at=1.0, recover=through)
    assert sim.contacts and not sim.clean
    c = sim.contacts[0]
    assert c.kind == "obstacle" and c.b == "obstacle0" and c.deepest < -sim.penetration_tolerance and c.steps > 10
    assert sim.min_distance < 0 and not sim.reached_goal  # the disc stops the arm


def test_a_plan_that_is_not_guaranteed_is_refused():
    p = plan(solver.preset("planar3-100"), np.array([150.0, 0.0]), np.array([100.0, 120.0]), [Circle(np.zeros(2), 10.0)])
    assert p.status != STATUS_GUARANTEED
    with pytest.raises(NotGuaranteedError):
        simulate(p, 0, at=0.5)


@pytest.mark.parametrize(("kwargs", "needle"), [
    ({"joint": 0, "at": 0.5, "time_s": 0.1}, "exactly one"),
    ({"joint": 0}, "exactly one"),
    ({"joint": 0, "at": 1.5}, "in \\[0, 1\\]"),
    ({"joint": 5, "at": 0.5}, "joint in 0..2"),
    ({"options": SimOptions(dt=0.1)}, "dt"),
    ({"options": SimOptions(omega=1e4)}, "omega"),
])
def test_bad_input_is_refused(planar_plan, kwargs, needle):
    with pytest.raises(InvalidInputError, match=needle):
        simulate(planar_plan, **kwargs)


def test_without_mujoco_the_error_says_so(planar_plan, monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco raises ImportError
    with pytest.raises(MissingDependencyError, match="mujoco"):
        simulate(planar_plan, 0, at=0.5)
    out, failure = cli.run_request("plan-simulate", json.dumps({**PLAN, "simulation": {"failure": {"joint": 0, "at": 0.5}}}).encode())
    assert out is None and failure.code == "missing-dependency"
    assert SOLVER_PROBLEMS[failure.code][0] == 501  # the HTTP answer


def test_a_run_stops_at_its_deadline(planar_plan):
    with pytest.raises(TimeBudgetExceededError):
        simulate(planar_plan, 0, at=0.5, options=SimOptions(deadline=time.monotonic()))


# ------------------------------------------------------------------ HTTP and the command line
@pytest.fixture(scope="module")
def client():
    app = create_app(Settings(workers=1, max_queue=2, warm_workers=False, max_time_limit_s=60, default_time_limit_s=60))
    with TestClient(app) as c:
        yield c


@pytest.mark.slow
def test_http_answers_the_report(client):
    body = {**PLAN, "simulation": {"failure": {"joint": 1, "at": 0.5}, "timing": {"acceleration_limits": [3, 3, 3]}, "dt": 0.002}}
    r = client.post(URL, json=body)
    assert r.status_code == 200, r.text
    d = r.json()
    assert d["status"] == "guaranteed" and d["reached_goal"] and d["clean"] and d["contacts"] == []
    assert d["failure"]["joint"] == 1 and d["recovery"]["locked_joint"] == 1 and d["limits"]["acceleration"] == [3.0, 3.0, 3.0]
    assert [p["name"] for p in d["phases"]] == list(PHASES) and d["control"]["gravity"] == "off"
    s = d["samples"]
    assert len(s["t"]) == len(s["q"]) == len(s["distance"]) and np.all(np.diff(s["t"]) > 0)
    assert d["final_task_error"] <= d["goal_tolerance"] and d["min_distance"] > 0
    svg = client.post(URL, json=body, headers={"Accept": "image/svg+xml"})
    assert svg.status_code == 200 and svg.headers["content-type"].startswith("image/svg+xml") and b"<svg" in svg.content


def _problem(r, status: int) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    return r.json()


@pytest.mark.slow
def test_http_refuses_a_plan_that_is_not_guaranteed(client):
    body = {**PLAN, "obstacles": [{"type": "circle", "center": [0, 0], "radius": 10}], "simulation": {"failure": {"joint": 0, "at": 0.5}}}
    assert "not guaranteed" in _problem(client.post(URL, json=body), 409)["detail"]


@pytest.mark.parametrize(("simulation", "needle"), [
    ({"failure": {"joint": 7, "at": 0.5}}, "joint 7 does not exist"),
    ({"failure": {"joint": 0, "at": 0.5, "time": 1.0}}, "exactly one"),
    ({"failure": {"joint": 0}}, "exactly one"),
    ({"failure": {"joint": 0, "at": 2}}, "less than or equal to 1"),
    ({"dt": 0.5}, "less than or equal to 0.005"),
    ({"timing": {"velocity_limits": [1, 1]}}, "velocity_limits has 2 values"),
])
def test_http_bad_input_is_422(client, simulation, needle):
    assert needle in _problem(client.post(URL, json={**PLAN, "simulation": simulation}), 422)["detail"]


@pytest.mark.slow
def test_cli_writes_the_report_and_the_figures(tmp_path, capsys):
    req = tmp_path / "req.json"
    req.write_text(json.dumps({**PLAN, "simulation": {"failure": {"joint": 2, "time": 0.3}}}))
    assert cli.main(["simulate", str(req), "--out", str(tmp_path / "out"), "--format", "png"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["failure"]["joint"] == 2 and d["failure"]["time"] == pytest.approx(0.3)
    for panel in figures.SIMULATION_PANELS:
        assert (tmp_path / "out" / f"{panel}.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((tmp_path / "out" / "simulation.json").read_text()) == d
