"""Plans inside joint constraints ([joint-constraints] and [ft-path-planning] together), checked independently.

A plan with ``joint_constraints`` must keep its whole nominal path inside the box (every vertex and
dense samples of every segment, checked here), every recovery must be a locked-joint path to the
goal (the test's own forward kinematics: the planar 3R in closed form, the Panda by the
manufacturer's DH table of ``tests/independent.py``), and with the box of ``joint_constraints()``
every joint locked at sampled points of the nominal path must leave every critical point reachable,
found by an independent bounded least-squares search with that joint fixed.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from fastapi.testclient import TestClient
from independent import dense, panda_frames, point_at
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ftplan.solver import InvalidInputError, joint_constraints, preset
from ftplan.solver.planning import STATUS_GUARANTEED, PlanOptions, cached_plan, plan, recovery_path

PI = math.pi
PREFIX = "the nominal path cannot stay inside the joint constraints"
#: dense samples of the segments [rad]
STEP = math.radians(0.2)
#: failure points per joint, as arc-length fractions of the nominal path
FRACTIONS = np.linspace(0.0, 1.0, 11)

# ------------------------------------------------------------------ planar 3R (links 1, 1, 1, limits [-pi, pi])
PLANAR = preset("planar3")
LINKS = np.array([1.0, 1.0, 1.0])
P_LOWER, P_UPPER = np.full(3, -PI), np.full(3, PI)
P_START, P_GOAL = np.array([1.5, 1.2]), np.array([-0.8, 1.9])
SURFACE = PlanOptions(method="surface")


def planar_tip(q: np.ndarray) -> np.ndarray:
    """The tip of the planar 3R at q (..., 3), closed form."""
    c = np.cumsum(q, axis=-1)
    return np.stack([(LINKS * np.cos(c)).sum(axis=-1), (LINKS * np.sin(c)).sum(axis=-1)], axis=-1)


def _inside(path: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Every vertex and dense samples of every segment inside [lo, hi]."""
    Q = dense(np.asarray(path, float), STEP)
    return bool(np.all(Q >= lo - 1e-9) and np.all(Q <= hi + 1e-9))


def _check_recoveries(p, fk, goal, lower, upper, goal_tol=1e-6):
    """Every joint at every failure fraction: the recovery starts at the failure point, keeps the
    locked joint constant, stays within the limits, moves in small steps and ends at the goal (own FK)."""
    for j in range(p.robot.n):
        for s in FRACTIONS:
            rec = recovery_path(p, j, at=float(s))
            q = point_at(p.path, float(s))
            assert np.allclose(rec.path[0], q, atol=1e-6), (j, s)
            assert np.allclose(rec.path[:, j], q[j], atol=1e-9), (j, s)
            assert np.all(rec.path >= lower - 1e-9) and np.all(rec.path <= upper + 1e-9), (j, s)
            assert len(rec.path) == 1 or np.max(np.abs(np.diff(rec.path, axis=0))) < 0.2, (j, s)
            assert np.linalg.norm(fk(rec.path[-1]) - goal) < goal_tol, (j, s)


def test_planar_box_containing_the_path_gives_the_same_plan():
    free = plan(PLANAR, P_START, P_GOAL, None, SURFACE)
    assert free.status == STATUS_GUARANTEED, free.reason
    lo, hi = free.path.min(axis=0) - 0.05, free.path.max(axis=0) + 0.05
    boxed = plan(PLANAR, P_START, P_GOAL, None, SURFACE, joint_box=(lo, hi))
    assert boxed.status == STATUS_GUARANTEED, boxed.reason
    assert np.array_equal(boxed.path, free.path)
    assert np.array_equal(boxed.start_configuration, free.start_configuration)
    assert np.array_equal(boxed.surface.vertices, free.surface.vertices) and boxed.surface.nominal == free.surface.nominal
    # the two forms of the box are one request (and one cache entry)
    same = plan(PLANAR, P_START, P_GOAL, None, PlanOptions(method="surface", joint_constraints=tuple(zip(lo, hi))))
    assert np.array_equal(same.path, boxed.path)
    assert cached_plan(PLANAR, P_START, P_GOAL, None, SURFACE, joint_box=(lo, hi)) is not free


@pytest.mark.parametrize(
    ("lower", "upper"),
    [
        ([-PI, -PI, 0.0], [PI, PI, PI]),  # the other elbow: the unconstrained path has theta_2 < 0
        ([-PI, -PI, -PI], [1.8, PI, PI]),  # joint 0 cut below the unconstrained path's largest value
        ([1.2, -PI, -PI], [PI, PI, PI]),  # joint 0 cut above the unconstrained start
        ([-PI, -PI, -PI], [PI, PI, -2.1]),  # joint 2 cut below every start the planner tries
    ],
)
def test_planar_box_excluding_part_of_the_path(lower, upper):
    lo, hi = np.array(lower), np.array(upper)
    free = plan(PLANAR, P_START, P_GOAL, None, SURFACE)
    assert not _inside(free.path, lo, hi)  # the box excludes part of the unconstrained plan's path
    p = plan(PLANAR, P_START, P_GOAL, None, SURFACE, joint_box=(lo, hi))
    if p.status != STATUS_GUARANTEED:
        assert p.reason.startswith(PREFIX), p.reason
        assert "joint" in p.reason and p.path.size == 0
        return
    assert _inside(p.path, lo, hi)
    assert np.linalg.norm(planar_tip(p.path[0]) - P_START) < 1e-6
    assert np.linalg.norm(planar_tip(p.path[-1]) - P_GOAL) < 1e-6
    _check_recoveries(p, planar_tip, P_GOAL, P_LOWER, P_UPPER)


def test_planar_boxes_with_known_answers():
    """The other elbow has a guaranteed plan inside the box; joint 2 below -2.1 rad has none: no
    start configuration inside the box meets the necessary condition, and the reason says so."""
    p = plan(PLANAR, P_START, P_GOAL, None, SURFACE, joint_box=([-PI, -PI, 0.0], [PI, PI, PI]))
    assert p.status == STATUS_GUARANTEED, p.reason
    assert np.all(p.path[:, 2] > 0)
    q = plan(PLANAR, P_START, P_GOAL, None, SURFACE, joint_box=([-PI, -PI, -PI], [PI, PI, -2.1]))
    assert q.status != STATUS_GUARANTEED
    assert q.reason.startswith(PREFIX + ": none of the"), q.reason
    assert "start configurations inside them meets the necessary condition" in q.reason


def test_planar_start_configuration_outside_the_box_is_refused():
    free = plan(PLANAR, P_START, P_GOAL, None, SURFACE)
    q0 = free.start_configuration
    with pytest.raises(InvalidInputError, match="outside the joint constraints: joint 2"):
        plan(PLANAR, None, P_GOAL, None, SURFACE, start_configuration=q0, joint_box=([-PI, -PI, 0.0], [PI, PI, PI]))


@pytest.mark.parametrize(
    "box",
    [
        ([0.0, 0.0, 0.0], [1.0, -1.0, 1.0]),  # lo > hi
        ([0.0, 0.0], [1.0, 1.0]),  # wrong length
        ([0.0, 0.0, math.nan], [1.0, 1.0, 1.0]),  # not finite
        ([4.0, 0.0, 0.0], [5.0, 1.0, 1.0]),  # misses the limits
    ],
)
def test_bad_boxes_are_refused(box):
    with pytest.raises(InvalidInputError, match="joint_box"):
        plan(PLANAR, P_START, P_GOAL, None, SURFACE, joint_box=box)


def test_both_forms_at_once_are_refused():
    opts = PlanOptions(method="surface", joint_constraints=((-PI, PI),) * 3)
    with pytest.raises(InvalidInputError, match="not both"):
        plan(PLANAR, P_START, P_GOAL, None, opts, joint_box=(P_LOWER, P_UPPER))


def _planar_locked_reach(x: np.ndarray, j: int, v: float) -> np.ndarray | None:
    """Bounded least squares over the two free joints (joint j fixed at v), closed-form FK, from a
    grid of starts: a configuration reaching x within 1e-9, or None."""
    free = [i for i in range(3) if i != j]

    def res(z):
        q = np.empty(3)
        q[free], q[j] = z, v
        return planar_tip(q) - x

    for a in np.linspace(-PI + 0.1, PI - 0.1, 7):
        for b in np.linspace(-PI + 0.1, PI - 0.1, 7):
            sol = least_squares(res, [a, b], bounds=(-PI, PI), xtol=1e-15, ftol=1e-15, gtol=1e-15)
            if np.linalg.norm(sol.fun) < 1e-9:
                q = np.empty(3)
                q[free], q[j] = sol.x, v
                return q
    return None


@pytest.mark.slow
def test_planar_plan_inside_the_joint_constraints_of_critical_points():
    critical = np.array([[1.0, 1.5], [1.8, 0.5]])
    jc = joint_constraints(PLANAR, critical)
    assert jc.feasible and jc.constraints is not None
    lo, hi = jc.constraints[:, 0], jc.constraints[:, 1]
    start, goal = np.array([1.6, 0.4]), np.array([0.6, 1.7])
    p = plan(PLANAR, start, goal, None, PlanOptions(method="surface", joint_constraints=tuple(map(tuple, jc.constraints))))
    assert p.status == STATUS_GUARANTEED, p.reason
    assert _inside(p.path, lo, hi)
    # [joint-constraints]: a joint locked anywhere on the nominal path leaves every critical point reachable
    for s in np.linspace(0.0, 1.0, 9):
        q = point_at(p.path, float(s))
        for j in range(3):
            for k, x in enumerate(critical):
                hit = _planar_locked_reach(x, j, float(q[j]))
                assert hit is not None, (s, j, k)
                assert abs(hit[j] - q[j]) == 0 and np.linalg.norm(planar_tip(hit) - x) < 1e-9
    # [ft-path-planning]: and the plan's recovery reaches the goal
    _check_recoveries(p, planar_tip, goal, P_LOWER, P_UPPER)


# ------------------------------------------------------------------ Panda, pose task (r = 1)
#: the manufacturer's joint limits [rad]
PANDA_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
PANDA_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
#: a start configuration near the ready pose (the table cell of seed 1) and a move of 0.15 rad from it
PANDA_Q0 = np.array([0.0900, -0.7690, -0.0890, -2.4920, 0.1880, 1.5770, 0.6310])
PANDA_MOVE = np.array([0.064, 0.083, -0.0029, -0.0544, 0.0872, -0.0062, 0.0301])
PANDA_OPTIONS = PlanOptions(method="surface", time_limit_s=60.0)


def panda_pose(q: np.ndarray) -> np.ndarray:
    """The flange pose (position, rotation vector) by the independent DH kinematics."""
    T = panda_frames(q)[-1]
    return np.concatenate([T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_rotvec()])


def _pose_error(q: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Position and rotation-matrix differences of the flange at q to the pose x."""
    T = panda_frames(q)[-1]
    return np.concatenate([T[:3, 3] - x[:3], (T[:3, :3] - Rotation.from_rotvec(x[3:]).as_matrix()).ravel()])


@pytest.fixture(scope="module")
def panda():
    robot = preset("panda")
    goal = panda_pose(PANDA_Q0 + PANDA_MOVE)
    free = plan(robot, None, goal, None, PANDA_OPTIONS, start_configuration=PANDA_Q0)
    assert free.status == STATUS_GUARANTEED, free.reason
    return robot, goal, free


def _panda_recoveries(p, goal):
    for j in range(p.robot.n):
        for s in np.linspace(0.0, 1.0, 6):
            rec = recovery_path(p, j, at=float(s))
            q = point_at(p.path, float(s))
            assert np.allclose(rec.path[0], q, atol=1e-6), (j, s)
            assert np.allclose(rec.path[:, j], q[j], atol=1e-9), (j, s)
            assert np.all(rec.path >= PANDA_LOWER - 1e-9) and np.all(rec.path <= PANDA_UPPER + 1e-9), (j, s)
            assert np.linalg.norm(_pose_error(rec.path[-1], goal)) < 1e-6, (j, s)


@pytest.mark.slow
def test_panda_box_containing_the_path_gives_the_same_plan(panda):
    robot, goal, free = panda
    lo, hi = free.path.min(axis=0) - 0.01, free.path.max(axis=0) + 0.01
    boxed = plan(robot, None, goal, None, PANDA_OPTIONS, start_configuration=PANDA_Q0, joint_box=(lo, hi))
    assert boxed.status == STATUS_GUARANTEED, boxed.reason
    assert np.array_equal(boxed.path, free.path)


def test_panda_box_excluding_part_of_the_path(panda):
    robot, goal, free = panda
    lo, hi = PANDA_LOWER.copy(), PANDA_UPPER.copy()
    lo[3] = free.path[0, 3] - 0.02  # the unconstrained path takes joint 3 further down
    assert not _inside(free.path, lo, hi)
    p = plan(robot, None, goal, None, PANDA_OPTIONS, start_configuration=PANDA_Q0, joint_box=(lo, hi))
    if p.status != STATUS_GUARANTEED:
        assert p.reason.startswith(PREFIX), p.reason
        return
    assert _inside(p.path, lo, hi)
    assert np.array_equal(p.path[0], PANDA_Q0)
    _panda_recoveries(p, goal)


def _panda_locked_reach(x: np.ndarray, j: int, v: float, seeds: list[np.ndarray]) -> np.ndarray | None:
    """Bounded least squares over the six free joints (joint j fixed at v), the test's DH FK, from
    each seed in turn: a configuration at the pose x within 1e-7, or None."""
    free = [i for i in range(7) if i != j]
    lo, hi = PANDA_LOWER[free], PANDA_UPPER[free]

    def res(z):
        q = np.empty(7)
        q[free], q[j] = z, v
        return _pose_error(q, x)

    for s in seeds:
        z0 = np.clip(np.asarray(s, float)[free], lo + 1e-9, hi - 1e-9)
        sol = least_squares(res, z0, bounds=(lo, hi), xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=400)
        if np.linalg.norm(sol.fun) < 1e-7:
            q = np.empty(7)
            q[free], q[j] = sol.x, v
            return q
    return None


@pytest.mark.slow
def test_panda_plan_inside_the_joint_constraints_of_critical_points(panda):
    robot, goal, free = panda
    critical = np.array([panda_pose(PANDA_Q0), goal])
    jc = joint_constraints(robot, critical)
    assert jc.feasible and jc.constraints is not None
    lo, hi = jc.constraints[:, 0], jc.constraints[:, 1]
    assert not _inside(free.path, lo, hi)  # the unconstrained nominal path leaves the box (joint 3)
    p = plan(robot, None, goal, None, PANDA_OPTIONS, start_configuration=PANDA_Q0, joint_box=(lo, hi))
    assert p.status == STATUS_GUARANTEED, p.reason
    assert _inside(p.path, lo, hi)
    # each critical point with each joint locked at sampled points of the nominal path: reachable
    for s in np.linspace(0.0, 1.0, 5):
        q = point_at(p.path, float(s))
        for j in range(7):
            for k, x in enumerate(critical):
                seeds = [q, PANDA_Q0, PANDA_Q0 + PANDA_MOVE] + ([jc.witnesses[k]] if jc.witnesses[k] is not None else [])
                seeds = [np.where(np.arange(7) == j, q[j], sd) for sd in seeds]
                hit = _panda_locked_reach(x, j, float(q[j]), seeds)
                assert hit is not None, (s, j, k)
    _panda_recoveries(p, goal)


# ------------------------------------------------------------------ HTTP
HTTP = {"robot": {"preset": "planar3"}, "start": P_START.tolist(), "goal": P_GOAL.tolist(), "options": {"method": "surface"}}


@pytest.fixture(scope="module")
def client():
    from ftplan.service.app import create_app
    from ftplan.service.settings import Settings

    app = create_app(Settings(workers=1, max_queue=4, warm_workers=False, max_time_limit_s=30, default_time_limit_s=30))
    with TestClient(app) as c:
        yield c


def _post(client, jc):
    body = {**HTTP, "options": {**HTTP["options"], "joint_constraints": jc}}
    return client.post("/v1/plans", content=json.dumps(body), headers={"content-type": "application/json"})


@pytest.mark.slow
@pytest.mark.parametrize("form", ["faces", "intervals"])
def test_http_joint_constraints_round_trip(client, form):
    lo, hi = [-PI, -PI, 0.0], [PI, PI, PI]
    jc = {"lower": lo, "upper": hi} if form == "faces" else [[a, b] for a, b in zip(lo, hi)]
    r = _post(client, jc)
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["status"] == "guaranteed"
    path = np.array(body["path"])
    assert _inside(path, np.array(lo), np.array(hi))
    # the same plan as the solver's with the same box
    p = plan(PLANAR, P_START, P_GOAL, None, SURFACE, joint_box=(lo, hi))
    assert np.array_equal(path, p.path)


@pytest.mark.parametrize(
    ("jc", "needle"),
    [
        ({"lower": [1, 0, 0], "upper": [0, 1, 1]}, "options.joint_constraints of joint 0: lower 1 > upper 0"),
        ([[0, 1], [0, 1]], "options.joint_constraints needs one [lo, hi] per joint (n = 3)"),
        ({"lower": [0, 0], "upper": [1, 1, 1]}, "options.joint_constraints: lower and upper need n = 3"),
        ({"lower": [0, 0, math.nan], "upper": [1, 1, 1]}, "joint_constraints"),
        ([[0, 1], [0, 1], [0, math.nan]], "joint_constraints"),
        ([[0, 1], [0, 1], [0]], "joint_constraints"),
        ("0 1", "joint_constraints"),
        ([[5, 6], [0, 1], [0, 1]], "options.joint_constraints of joint 0 [5, 6] rad misses its limits"),
    ],
)
def test_http_bad_boxes_are_422_naming_the_field(client, jc, needle):
    r = _post(client, jc)
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert needle in r.json()["detail"], r.json()


def test_http_start_configuration_outside_the_box_is_422(client):
    body = {"robot": {"preset": "planar3"}, "start_configuration": [0.5, 0.5, -1.0], "goal": P_GOAL.tolist(),
            "options": {"joint_constraints": [[-PI, PI], [-PI, PI], [0.0, PI]]}}
    r = client.post("/v1/plans", json=body)
    assert r.status_code == 422, r.text
    assert "outside the joint constraints: joint 2" in r.json()["detail"]


# ------------------------------------------------------------------ continuous joints
def test_continuous_joints_take_the_box_modulo_two_pi():
    """planar3-100 (continuous joints): a path is inside when one lift of the box holds it; a box
    given 2 pi higher is the same box, a path whose range does not fit in one lift is outside."""
    from ftplan.solver.planning import joint_box

    robot = preset("planar3-100")
    start, goal = np.array([150.0, 0.0]), np.array([100.0, 120.0])
    free = plan(robot, start, goal, None, SURFACE)
    assert free.status == STATUS_GUARANTEED, free.reason
    lo, hi = free.path.min(axis=0) - 0.05, free.path.max(axis=0) + 0.05
    for shift in (0.0, 2 * PI, -4 * PI):
        box = joint_box.as_box(robot, np.stack([lo + shift, hi + shift], axis=1))
        assert joint_box.violation(robot, box, free.path) is None
        boxed = plan(robot, start, goal, None, SURFACE, joint_box=(lo + shift, hi + shift))
        assert boxed.status == STATUS_GUARANTEED and np.array_equal(boxed.path, free.path)
    box = joint_box.as_box(robot, np.stack([lo, hi], axis=1))
    wide = free.path.copy()
    wide[-1, 0] = hi[0] + 0.1  # leaves the lift that holds the rest
    j, value, bound, vertex = joint_box.violation(robot, box, wide)
    assert (j, vertex) == (0, len(wide) - 1) and value == wide[-1, 0] and bound == hi[0]


def test_auto_method_complete_path_outside_the_box_is_not_guaranteed():
    """method auto: the surface finds nothing inside the box, the complete search (which does not
    know the box) finds a path that leaves it: not guaranteed, saying so; a path inside is kept."""
    box = ([-PI, -PI, -PI], [PI, PI, -2.1])
    p = plan(PLANAR, P_START, P_GOAL, None, PlanOptions(), joint_box=box)
    assert p.status != STATUS_GUARANTEED and p.path.size == 0 and p.surface is None
    assert p.reason.startswith(PREFIX + ": joint 2 would need"), p.reason
    assert "the complete method found a path that leaves them" in p.reason
    q = plan(PLANAR, P_START, P_GOAL, None, PlanOptions(), joint_box=([-PI, -PI, 0.0], [PI, PI, PI]))
    assert q.status == STATUS_GUARANTEED and _inside(q.path, np.array([-PI, -PI, 0.0]), P_UPPER)
