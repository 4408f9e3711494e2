"""The 002 planner: hand-made cases with known answers, recoveries checked independently over
hundreds of random scenarios, and a brute-force connectivity check of every guarantee."""

from __future__ import annotations

import math

import numpy as np
import pytest
from closed_form import preimage
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from independent import dense, torus_labels
from scenarios import min_clearance, tip

from ftplan.solver import UnreachableTargetError, preset
from ftplan.solver.geometry.arm import Obstacles
from ftplan.solver.planning import STATUS_GUARANTEED, STATUS_NC_FAILED, PlanOptions, plan, recovery_path
from ftplan.study import draw_scenario

ROBOT = preset("planar3-100")
TWO_PI = 2 * math.pi


def _obs(centers, radii):
    return Obstacles(np.asarray(centers, float).reshape(-1, 2), np.asarray(radii, float).reshape(-1))


def _plan(xs, g, centers=(), radii=(), **kw):
    kw.setdefault("method", "surface")  # this module tests the surface method; tests/solver/planning/test_complete.py the grid one
    return plan(ROBOT, np.asarray(xs, float), np.asarray(g, float), _obs(centers, radii), PlanOptions(**kw))


# ------------------------------------------------------------------ hand-made known answers
def _covered(values: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Whether angles v lie in the circular range spanned by a dense closed curve's values."""
    u = np.sort((values + np.pi) % TWO_PI - np.pi)
    gaps = np.diff(np.concatenate([u, [u[0] + TWO_PI]]))
    k = int(np.argmax(gaps))
    if gaps[k] < 1e-3:
        return np.ones(len(v), bool)
    lo = u[(k + 1) % len(u)]
    width = TWO_PI - gaps[k]
    return ((v - lo) % TWO_PI) <= width


@pytest.mark.slow
def test_no_obstacles_nc_iff_start_values_in_goal_projection():
    """Without obstacles the necessary condition holds exactly when some start configuration has
    every joint value inside the projection of one goal component (closed form, dense)."""
    rng = np.random.default_rng(7)
    agree = 0
    for _ in range(30):
        xs, g, _, _ = draw_scenario(rng, 0)
        p = _plan(xs, g)
        ms, _ = preimage((100, 100, 100), tuple(xs), 20001)
        mg, _ = preimage((100, 100, 100), tuple(g), 20001)
        S = np.concatenate(ms)
        ok = np.zeros(len(S), bool)
        for comp in mg:
            inside = np.ones(len(S), bool)
            for i in range(3):
                inside &= _covered(comp[:, i], S[:, i])
            ok |= inside
        expected = bool(ok.any())
        # skip knife-edge cases: the planner samples M_s every 2 degrees
        if 0 < ok.mean() < 0.004:
            continue
        assert (p.status != STATUS_NC_FAILED) == expected, (xs, g, p.status, ok.mean())
        agree += 1
        if expected:
            assert p.status == STATUS_GUARANTEED  # nothing blocks a surface without obstacles
    assert agree >= 25


def test_obstacle_covering_the_goal():
    p = _plan([150, 0], [0, 150], [[0, 150]], [30])
    assert p.status == STATUS_NC_FAILED and "goal" in p.reason


def test_obstacle_covering_the_base():
    p = _plan([150, 0], [0, 150], [[0, 0]], [10])
    assert p.status == STATUS_NC_FAILED and "start" in p.reason


def test_goal_out_of_reach_is_an_error():
    with pytest.raises(UnreachableTargetError, match="goal"):
        _plan([150, 0], [400, 0])
    with pytest.raises(UnreachableTargetError, match="start"):
        _plan([301, 0], [100, 0])


@pytest.mark.slow
def test_wall_blocking_straight_paths_leaves_a_quadratic_one():
    """Hand-made: plan a free scenario, then put a small obstacle on the elbow of the arm at 40 %
    of the fan's edge path.  The straight paths at that edge are blocked; the planner bends them
    with monotonic quadratic paths, and the straight line to such a node is really blocked
    (independent dense check)."""
    xs, g = np.array([124.55522672431776, 0.0]), np.array([161.2110558857138, 149.2685006697353])
    free_plan = _plan(xs, g)
    assert free_plan.status == STATUS_GUARANTEED
    V = free_plan.surface.vertices
    q = V[0, int(0.4 * (V.shape[1] - 1))]
    from scenarios import fk_points

    elbow = fk_points(q[None])[0, 2]
    c, r = elbow[None, :], np.array([6.0])
    p = _plan(xs, g, c, r)
    assert p.status == STATUS_GUARANTEED
    assert not p.surface.straight.all()
    theta_s = p.start_configuration
    for k in np.flatnonzero(~p.surface.straight):
        node = p.surface.nodes[k]
        line = theta_s + np.linspace(0, 1, 2000)[:, None] * (node - theta_s)
        assert min_clearance(line, c, r).min() <= 0  # the straight path would collide
        # the quadratic replacement is monotonic in every joint
        d = np.diff(p.surface.vertices[k], axis=0)
        for i in range(3):
            assert np.all(d[:, i] >= -1e-12) or np.all(d[:, i] <= 1e-12)
    _check_recoveries(p, c, r, points=20)


# -------------------------------------------------------------- recoveries, checked apart
def _check_recoveries(p, centers, radii, points=50):
    path = p.path
    assert np.max(np.linalg.norm(np.diff(path, axis=0), axis=1)) <= math.radians(2.0) * (1 + 1e-9)
    assert np.linalg.norm(tip(p.goal_configuration)[0] - p.goal) < 1e-6 * 300
    assert min_clearance(dense(path, math.radians(0.1)), centers, radii).min() > 0
    for j in range(3):
        for s in np.linspace(0.0, 1.0, points):
            rec = recovery_path(p, j, at=float(s))
            assert np.all(rec.path[:, j] == rec.locked_value)
            assert np.linalg.norm(tip(rec.path[-1])[0] - p.goal) <= 1e-6 * 300
            samples = dense(rec.path, math.radians(0.1))
            assert min_clearance(samples, centers, radii).min() > 0, (j, s)
            # it starts where the failure happened
            seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
            assert np.min(np.linalg.norm(path - rec.path[0], axis=1)) <= seg.max()


@pytest.mark.slow
def test_recoveries_over_200_random_scenarios():
    rng = np.random.default_rng(2002)
    guaranteed = 0
    for k in range(200):
        n_obs = (k % 11) * 2
        xs, g, c, r = draw_scenario(rng, n_obs)
        p = _plan(xs, g, c, r)
        if p.status != STATUS_GUARANTEED:
            continue
        guaranteed += 1
        _check_recoveries(p, c, r, points=50)
    assert guaranteed >= 40


# ------------------------------------------------------------- brute-force connectivity
def _slice_connected(p, j, v, start_q, centers, radii, step_deg=1.0):
    """Lock joint j at v; grid the other two joints (torus, step_deg); a cell is free when the
    clearance at its centre exceeds the displacement margin; flood fill from the failure cell and
    report whether it reaches a cell holding a goal configuration (refined by Newton)."""
    h = math.radians(step_deg)
    others = [i for i in range(3) if i != j]
    g = np.arange(-math.pi, math.pi, h) + h / 2
    A, B = np.meshgrid(g, g, indexing="ij")
    Q = np.zeros((A.size, 3))
    Q[:, j] = v
    Q[:, others[0]] = A.ravel()
    Q[:, others[1]] = B.ravel()
    lever = np.array([300.0, 200.0, 100.0])
    margin = (lever[others[0]] + lever[others[1]]) * h / 2
    free = (min_clearance(Q, centers, radii) > margin).reshape(A.shape)
    lab, find = torus_labels(free, diagonal_seams=False)  # the torus seams: cells facing each other

    def cell(q):
        ia = int(((q[others[0]] + math.pi) % TWO_PI) // h)
        ib = int(((q[others[1]] + math.pi) % TWO_PI) // h)
        return ia % len(g), ib % len(g)

    s_lab = lab[cell(start_q)]
    if s_lab == 0:
        return None  # the failure cell itself is within the margin: undecidable at this grid
    err = np.linalg.norm(tip(Q) - p.goal, axis=1).reshape(A.shape)
    goal_cells = np.argwhere(err < 300 * h * 1.5)
    for ia, ib in goal_cells:
        if lab[ia, ib] and find(lab[ia, ib]) == find(s_lab):
            return True
    return False


@pytest.mark.slow
def test_brute_force_never_contradicts_a_guarantee():
    rng = np.random.default_rng(77)
    checked = 0
    for k in range(80):
        xs, g, c, r = draw_scenario(rng, 2 + 2 * (k % 10))
        p = _plan(xs, g, c, r)
        if p.status != STATUS_GUARANTEED:
            continue
        for j in range(3):
            for s in (0.0, 0.5, 1.0):
                q = p.path[int(round(s * (len(p.path) - 1)))]
                res = _slice_connected(p, j, q[j], q, c, r)
                assert res is not False, (k, j, s)
                checked += res is True
        if checked >= 60:
            break
    assert checked >= 30


def test_deterministic():
    rng = np.random.default_rng(5)
    xs, g, c, r = draw_scenario(rng, 8)
    a, b = _plan(xs, g, c, r), _plan(xs, g, c, r)
    assert a.status == b.status and a.reason == b.reason
    assert np.array_equal(a.path, b.path) and a.stats == b.stats


# ------------------------------------------------- start and goal closer than one step
def _at_fraction(path: np.ndarray, s: float) -> np.ndarray:
    """The point at arc-length fraction s of a polyline (own computation)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    if len(seg) == 0 or seg.sum() == 0:
        return path[0]
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    t = s * cum[-1]
    i = min(int(np.searchsorted(cum, t, side="right")) - 1, len(seg) - 1)
    return path[i] + (t - cum[i]) / seg[i] * (path[i + 1] - path[i])


def _check_recovery_apart(p, j: int, s: float, centers: np.ndarray, radii: np.ndarray) -> None:
    """One recovery, checked with the tests' own planar kinematics and brute-force clearance."""
    rec = recovery_path(p, j, at=s)
    q_fail = _at_fraction(p.path, s)
    assert np.max(np.abs(rec.path[0] - q_fail)) <= 1e-9, (j, s)  # it starts where joint j locked
    assert rec.locked_joint == j and abs(rec.locked_value - q_fail[j]) <= 1e-12
    assert np.all(rec.path[:, j] == rec.locked_value)  # the locked joint never moves
    assert np.linalg.norm(tip(rec.path[-1])[0] - p.goal) <= 1e-6 * 300, (j, s)
    assert min_clearance(dense(rec.path, math.radians(0.05)), centers, radii).min() > 0, (j, s)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    radius=st.floats(1.0, 290.0),
    angle=st.floats(-math.pi, math.pi),
    gap=st.one_of(st.just(0.0), st.sampled_from([1e-12, 1e-9, 1e-6]), st.floats(0.0, 1e-3)),
    direction=st.floats(-math.pi, math.pi),
    obstacles=st.lists(st.tuples(st.floats(0.0, 300.0), st.floats(-math.pi, math.pi)), max_size=3),
    extra=st.lists(st.floats(0.0, 1.0), min_size=3, max_size=3),
)
def test_start_and_goal_closer_than_a_step_recover_from_every_failure(radius, angle, gap, direction, obstacles, extra):
    """Start and goal equal or up to 1e-3 apart (where the fan of 002 degenerates): every
    guaranteed plan recovers from every joint locking anywhere, checked apart: the locked joint
    constant, the tip at the goal within 1e-6 reach, the dense path clear of the obstacles."""
    xs = radius * np.array([math.cos(angle), math.sin(angle)])
    g = xs + gap * np.array([math.cos(direction), math.sin(direction)])
    c = np.array([[r * math.cos(a), r * math.sin(a)] for r, a in obstacles]).reshape(-1, 2)
    r = np.full(len(c), 20.0)
    p = _plan(xs, g, c, r)
    if p.status != STATUS_GUARANTEED:
        return
    assert np.linalg.norm(tip(p.path[0])[0] - xs) <= 1e-6 * 300
    assert np.linalg.norm(tip(p.path[-1])[0] - g) <= 1e-6 * 300
    assert min_clearance(dense(p.path, math.radians(0.05)), c, r).min() > 0
    for j in range(3):
        for s in (0.0, 0.25, 0.5, 0.75, 1.0, *extra):
            _check_recovery_apart(p, j, float(s), c, r)


@pytest.mark.parametrize("gap", [0.0, 1e-12, 1e-9, 1e-6])
def test_equal_start_and_goal_is_the_trivial_plan(gap):
    """The reported case (start (150, 0)): equal or nearly equal start and goal give a guaranteed
    plan (for equal ones: the trivial path, a single configuration on both manifolds), and every
    (joint, at) recovers (each checked apart)."""
    p = _plan([150.0, 0.0], [150.0, gap])
    assert p.status == STATUS_GUARANTEED and p.surface is not None
    if gap == 0.0:
        assert p.surface.trivial and np.linalg.norm(p.path[-1] - p.path[0]) < 1e-9
    for j in range(3):
        for s in (0.0, 0.25, 0.5, 0.75, 1.0):
            _check_recovery_apart(p, j, s, np.zeros((0, 2)), np.zeros(0))


def test_cached_plan_reuses_the_same_request_only():
    """cached_plan answers a repeated request with the plan a re-plan gives (deterministic), a
    changed request with a new plan, and keeps at most CACHE_SIZE plans."""
    from ftplan.solver import planning

    planning.clear_cache()
    xs, g = np.array([150.0, 0.0]), np.array([100.0, 120.0])
    opts = PlanOptions(method="surface")
    first = planning.cached_plan(ROBOT, xs, g, Obstacles.empty(2), opts)
    again = planning.cached_plan(ROBOT, xs.copy(), g.copy(), Obstacles.empty(2), opts)
    fresh = plan(ROBOT, xs, g, Obstacles.empty(2), opts)
    assert again is first and np.array_equal(fresh.path, first.path) and fresh.stats == first.stats
    other = planning.cached_plan(ROBOT, xs, g, Obstacles.empty(2), PlanOptions(method="surface", step_deg=3.0))
    assert other is not first and len(other.path) != len(first.path)
    for k in range(planning.CACHE_SIZE + 2):
        planning.cached_plan(ROBOT, xs, g + np.array([0.0, k + 1.0]), Obstacles.empty(2), opts)
    assert planning.cached_plans() == planning.CACHE_SIZE


def test_obstacles_as_none_an_empty_list_or_a_list_of_shapes():
    from ftplan.solver import InvalidInputError
    from ftplan.solver.geometry.obstacles import Scene
    from ftplan.solver.geometry.shapes import Circle

    robot = preset("planar3-100")
    start, goal = np.array([150.0, 0.0]), np.array([100.0, 120.0])
    none, empty = plan(robot, start, goal, None), plan(robot, start, goal, [])
    assert none.status == empty.status and np.array_equal(none.path, empty.path)
    disc = Circle(np.array([-150.0, 50.0]), 20.0)
    listed, scene = plan(robot, start, goal, [disc]), plan(robot, start, goal, Scene([disc]))
    assert listed.status == scene.status and np.array_equal(listed.path, scene.path)
    for bad in ("circle", 3, [1.0, 2.0]):
        with pytest.raises(InvalidInputError):
            plan(robot, start, goal, bad)  # type: ignore[arg-type]
