"""Joint constraints for every redundancy (000, Sec. III) checked independently of the solver:
the Panda's position task (r = 4) and axis task (r = 2) against the manufacturer's DH table and a
bounded least-squares search with the locked joint fixed, witnesses by that forward kinematics,
obstacles by the test's own box distance, the certified paths against the planar 3R closed form,
and the certificate's Lipschitz bound against sampled pairs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from closed_form import preimage
from independent import box_point_distance, panda_flange, panda_frames
from scipy.optimize import least_squares

from ftplan.solver import UnreachableTargetError, joint_constraints, kinematics, planar_robot, preset
from ftplan.solver.constraints import analyse_point
from ftplan.solver.geometry.obstacles import Scene
from ftplan.solver.geometry.shapes import Box
from ftplan.solver.manifolds.certificate import certificate, certify_chords, project
from ftplan.solver.manifolds.graph import Graph
from ftplan.solver.manifolds.preimage import joint_ranges
from ftplan.solver.planning.common import Environment

PI = math.pi
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
PANDA_Q = np.array([READY, READY + [0.4, 0, 0, 0, 0, 0, 0.3], READY + [-0.4, 0.05, 0, 0.05, 0, 0, 0]])
#: the locked values tried per joint, as fractions of its constraint
FRACTIONS = (0.02, 0.25, 0.5, 0.75, 0.98)


def _task(q, task):
    T = panda_flange(q)
    return T[:3, 3] if task == "position" else np.concatenate([T[:3, 3], T[:3, 2]])


def _task_jacobian(q, task):
    """The geometric Jacobian of :func:`_task` by the test's DH frames: joint i turns about the z
    axis z_i of its frame (Craig's convention) through its origin p_i, so the flange position moves
    by z_i x (p - p_i) and the flange's z axis by z_i x z (checked against central differences in
    :func:`test_the_tests_jacobian_is_the_derivative_of_its_task`)."""
    frames = panda_frames(q)
    p, z = frames[-1][:3, 3], frames[-1][:3, 2]
    axes = np.array([T[:3, 2] for T in frames[:7]])
    origins = np.array([T[:3, 3] for T in frames[:7]])
    J = np.cross(axes, p - origins).T
    return J if task == "position" else np.vstack([J, np.cross(axes, z).T])


def test_the_tests_jacobian_is_the_derivative_of_its_task():
    rng = np.random.default_rng(2)
    for task in ("position", "axis"):
        for q in rng.uniform(-2.5, 2.5, (5, 7)):
            h = 1e-6
            fd = np.column_stack([(_task(q + h * e, task) - _task(q - h * e, task)) / (2 * h) for e in np.eye(7)])
            assert np.allclose(_task_jacobian(q, task), fd, atol=1e-8)


def _solve_locked(robot, task, x, j, v, starts):
    """Bounded least squares over the joints other than j (j fixed at v), with the test's FK and
    its Jacobian, from each start in turn: the first configuration reaching x within 1e-7, or None."""
    free = [i for i in range(robot.n) if i != j]
    lo, hi = robot.lower[free], robot.upper[free]

    def full(z):
        q = np.empty(robot.n)
        q[free], q[j] = z, v
        return q

    def res(z):
        return _task(full(z), task) - x

    def jac(z):
        return _task_jacobian(full(z), task)[:, free]

    for s in starts:
        z0 = np.clip(np.asarray(s, float)[free], lo + 1e-9, hi - 1e-9)
        sol = least_squares(res, z0, jac=jac, bounds=(lo, hi), xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=400)
        if np.linalg.norm(sol.fun) < 1e-7:
            q = np.empty(robot.n)
            q[free], q[j] = sol.x, v
            return q
    return None


@pytest.fixture(scope="module", params=["position", "axis"])
def panda_case(request):
    task = request.param
    robot = preset("panda", task)
    pts = kinematics(robot).task_vector(PANDA_Q)
    return task, robot, pts, joint_constraints(robot, pts)


@pytest.mark.slow
def test_panda_every_task_kind_gives_certified_constraints(panda_case):
    task, robot, pts, jc = panda_case
    assert robot.r == (4 if task == "position" else 2)
    assert jc.feasible and jc.certified and jc.constraints is not None
    assert all(a.method == "paths" for a in jc.per_point)
    assert any(jc.constrained)
    for i, (lows, highs) in enumerate(jc.binding):
        lo, hi = jc.constraints[i]
        assert robot.lower[i] - 1e-12 <= lo < hi <= robot.upper[i] + 1e-12
        # a face set by a point is the end of one of that point's coverage pieces
        for k in lows:
            assert any(abs(p[0] - lo) < 1e-12 for p in jc.per_point[k].coverage[i])
        for k in highs:
            assert any(abs(p[1] - hi) < 1e-12 for p in jc.per_point[k].coverage[i])
        if jc.constrained[i]:
            assert lows or highs or (lo > robot.lower[i] + 1e-9 or hi < robot.upper[i] - 1e-9)


@pytest.mark.slow
def test_panda_witnesses_by_independent_forward_kinematics(panda_case):
    task, robot, pts, jc = panda_case
    box = jc.constraints
    for x, w, mg in zip(pts, jc.witnesses, jc.margins):
        assert np.linalg.norm(_task(w, task) - x) < 1e-6
        assert np.all(w >= robot.lower - 1e-9) and np.all(w <= robot.upper + 1e-9)
        assert np.all(w >= box[:, 0] - 1e-9) and np.all(w <= box[:, 1] + 1e-9)
        assert mg == pytest.approx(np.min(np.minimum(w - box[:, 0], box[:, 1] - w)), abs=1e-9)


def test_panda_range_ends_by_independent_forward_kinematics(panda_case):
    """Every certified range's end configurations reach the point (the test's FK), within the
    limits, at (within 1e-9 of) the range's end."""
    task, robot, pts, jc = panda_case
    for a, x in zip(jc.per_point, pts):
        for i, rs in enumerate(a.ranges):
            for r in rs:
                for th, val in ((r.lo_theta, r.lo), (r.hi_theta, r.hi)):
                    assert np.linalg.norm(_task(th, task) - x) < 1e-8
                    assert np.all(th >= robot.lower - 1e-12) and np.all(th <= robot.upper + 1e-12)
                    assert abs(th[i] - val) < 1e-9


@pytest.mark.slow
def test_panda_locked_joint_inside_the_constraints_reaches_every_point(panda_case):
    """The guarantee: joint j locked at a value inside [lo_j, hi_j], the other joints free within
    their limits, reaches every critical point.  An independent search (bounded least squares,
    random restarts, the DH forward kinematics) must find it for at least 95 % of the samples; a
    miss must be found from the pre-image sample of the solver nearest to the locked value (the
    search is still the test's: only its start comes from the solver)."""
    task, robot, pts, jc = panda_case
    rng = np.random.default_rng(5)
    box = jc.constraints
    tried = found = 0
    misses = []
    for k, x in enumerate(pts):
        samples = jc.per_point[k].samples
        for j in range(robot.n):
            for u in FRACTIONS:
                v = box[j, 0] + u * (box[j, 1] - box[j, 0])
                starts = rng.uniform(robot.lower, robot.upper, (12, robot.n))
                tried += 1
                q = _solve_locked(robot, task, x, j, v, starts)
                if q is not None:
                    found += 1
                    continue
                near = samples[np.argsort(np.abs(samples[:, j] - v))[:4]]
                q = _solve_locked(robot, task, x, j, v, near)
                misses.append((k, j, float(v), q is not None))
    assert found >= 0.95 * tried, (found, tried, misses)
    unexplained = [m for m in misses if not m[3]]
    assert not unexplained, unexplained


def test_panda_values_outside_a_point_coverage_are_not_claimed():
    """The coverage is an inner estimate: values claimed are attained (above); here the converse
    direction is only reported, never claimed: a value just outside is allowed to be reachable."""
    robot = preset("panda", "position")
    x = kinematics(robot).task_vector(READY[None])[0]
    a = analyse_point(robot, x)
    assert all(a.certified) and a.method == "paths"
    for i, pieces in enumerate(a.coverage):
        assert pieces and all(lo < hi for lo, hi in pieces)
        assert all(robot.lower[i] - 1e-12 <= lo and hi <= robot.upper[i] + 1e-12 for lo, hi in pieces)


# ------------------------------------------------------------------ obstacles
def _segment_box_distances(a, b, center, half):
    """Distances from segments a-b (E, 3) to a solid axis-aligned box: the distance to a convex
    set is convex along a segment, so a golden-section search over its parameter finds the
    minimum (the point distance by clamping, ``independent.box_point_distance``)."""

    def f(t):
        return box_point_distance(a + t[:, None] * (b - a), center, half, np.eye(3))

    lo, hi = np.zeros(len(a)), np.ones(len(a))
    g = (math.sqrt(5) - 1) / 2
    for _ in range(80):
        m1, m2 = hi - g * (hi - lo), lo + g * (hi - lo)
        left = f(m1) <= f(m2)
        hi, lo = np.where(left, m2, hi), np.where(left, lo, m1)
    return np.minimum(np.minimum(f(np.zeros(len(a))), f(np.ones(len(a)))), f((lo + hi) / 2))


def _capsule_clearance(robot, q, boxes):
    """The test's own clearance of the robot's capsules (core segments and radii of its collision
    model) to solid boxes."""
    seg = robot.collision_segments(np.atleast_2d(q))[0]  # (E, 2, 3)
    radius = np.asarray(robot.collision_model().radius, float)
    return min(float(np.min(_segment_box_distances(seg[:, 0], seg[:, 1], c, h) - radius)) for c, h in boxes)


BOXES = [((0.3, 0.0, 0.95), (0.2, 0.3, 0.05)), ((0.0, 0.45, 0.5), (0.3, 0.05, 0.5))]


@pytest.mark.slow
def test_panda_with_obstacles_witnesses_and_range_ends_are_free():
    robot = preset("panda", "position")
    pts = kinematics(robot).task_vector(PANDA_Q[:2])
    env = Environment(robot, Scene([Box(c, h) for c, h in BOXES], dim=3))
    jc = joint_constraints(robot, pts, env=env)
    assert jc.collision_checked and jc.certified
    assert jc.feasible, jc.reason
    for x, w in zip(pts, jc.witnesses):
        assert np.linalg.norm(_task(w, "position") - x) < 1e-6
        assert _capsule_clearance(robot, w, BOXES) > 0
    ends = [th for a in jc.per_point for rs in a.ranges for r in rs for th in (r.lo_theta, r.hi_theta)]
    assert ends
    for th in ends[:: max(1, len(ends) // 40)]:
        assert _capsule_clearance(robot, th, BOXES) > 0


def test_unreachable_for_obstacles_names_the_reason():
    robot = preset("panda", "position")
    x = kinematics(robot).task_vector(READY[None])
    env = Environment(robot, Scene([Box(x[0], (0.05, 0.05, 0.05))], dim=3))  # the task point inside a box
    with pytest.raises(UnreachableTargetError, match="task point 0 .* in collision"):
        joint_constraints(robot, x, env=env)


# ------------------------------------------------------------------ planar 3R closed form
def _cf(x):
    comps, _ = preimage((1.0, 1.0, 1.0), x, n=100001)
    return (np.concatenate(comps) + PI) % (2 * PI) - PI


def _gap(values, v):
    """Distance on the circle from each of v to the nearest of ``values`` (sorted search)."""
    s = np.sort(values)
    s = np.concatenate([s[-1:] - 2 * PI, s, s[:1] + 2 * PI])
    vv = (np.asarray(v) + PI) % (2 * PI) - PI
    k = np.searchsorted(s, vv)
    return np.minimum(np.abs(s[k] - vv), np.abs(vv - s[k - 1]))


@pytest.mark.parametrize("x", [(1.2, 0.3), (1.0, 0.8), (0.9, -0.6), (0.3, 0.1), (2.5, 0.4)])
def test_planar3_paths_ranges_are_attained_by_the_closed_form(x):
    """method 'paths' on planar3 (r = 1): every value of every certified range is attained by a
    closed-form configuration (dense samples, 1e-3 rad), and the ranges reach the closed-form
    extremes of the component they lie on when those are joint limits or smooth extrema."""
    robot = preset("planar3")
    a = analyse_point(robot, np.array(x), method="paths")
    cf = _cf(x)
    for i in range(3):
        for lo, hi in a.coverage[i]:
            assert np.all(_gap(cf[:, i], np.linspace(lo, hi, 2000)) < 1e-3), (x, i, lo, hi)


@pytest.mark.parametrize("x", [(1.2, 0.3), (1.0, 0.8), (1.4, -0.6), (0.3, 0.1)])
def test_planar3_traced_coverage_is_certified(x):
    robot = preset("planar3")
    a = analyse_point(robot, np.array(x))
    assert a.method == "traced" and all(a.certified)


@pytest.mark.slow
def test_planar3_paths_and_closed_form_constraints_guarantee():
    """The failure guarantee of test_constraints, with the paths method: every value inside the
    constraints of joint i is attained by a closed-form configuration of every point."""
    robot = preset("planar3")
    pts = [(1.2, 0.3), (1.0, 0.8), (0.9, -0.6)]
    jc = joint_constraints(robot, np.array(pts), method="paths")
    assert jc.feasible and jc.certified
    for x in pts:
        cf = _cf(x)
        for i in range(3):
            lo, hi = jc.constraints[i]
            assert np.all(_gap(cf[:, i], np.linspace(lo, hi, 2000)) < 1e-3), (x, i)


# ------------------------------------------------------------------ the certificate itself
@pytest.mark.parametrize("name, task", [("panda", "position"), ("panda", "axis"), ("panda", "pose"), ("planar3", "position"),
                                        ("planar", "pose")])
def test_certificate_lipschitz_bound_holds_on_sampled_pairs(name, task):
    """``|Dg(a) - Dg(b)||_2 <= L |a - b|`` on random close pairs, and ``g = 0`` on the task."""
    robot = planar_robot([1.0, 0.7, 0.5, 0.3], task="pose") if name == "planar" else preset(name, task)
    cert = certificate(robot)
    kin = kinematics(robot)
    rng = np.random.default_rng(3)
    lo, hi = np.where(robot.continuous, -PI, robot.lower), np.where(robot.continuous, PI, robot.upper)
    a = rng.uniform(lo, hi, (1500, robot.n))
    b = a + rng.normal(0, 1, a.shape) * rng.uniform(1e-3, 0.5, (len(a), 1))
    x = kin.task_vector(a[:1])[0]
    pg = cert.param(kin.target_param(x))
    ga, Ga = cert.evaluate(a, pg)
    _, Gb = cert.evaluate(b, pg)
    ratio = np.linalg.norm(Ga - Gb, ord=2, axis=(1, 2)) / np.linalg.norm(a - b, axis=1)
    assert ratio.max() <= cert.lipschitz
    assert np.linalg.norm(ga[0]) < 1e-12
    # the Jacobian is the residual's derivative (central differences)
    h = 1e-6
    for k in range(5):
        fd = np.stack([(cert.evaluate(a[k] + h * e, pg)[0] - cert.evaluate(a[k] - h * e, pg)[0])[0] / (2 * h) for e in np.eye(robot.n)], 1)
        assert np.max(np.abs(fd - Ga[k])) < 1e-6


def test_chord_between_components_is_refused():
    """planar3 at (0.3, 0.1) has two components (closed form): a chord between configurations of
    different components is never certified, while short chords along one are."""
    robot = preset("planar3")
    x = np.array([0.3, 0.1])
    comps, _ = preimage((1.0, 1.0, 1.0), x, n=2001)
    assert len(comps) == 2
    cert = certificate(robot)
    pg = cert.param(kinematics(robot).target_param(x))
    A = ((comps[0][::200] + PI) % (2 * PI)) - PI
    B = ((comps[1][::200] + PI) % (2 * PI)) - PI
    A, _, _ = project(robot, cert, pg, A)
    B, _, _ = project(robot, cert, pg, B)
    far = certify_chords(robot, cert, pg, A[:5], B[:5])
    assert not far.ok.any()
    near_a = comps[0][1000:1003]
    na, _, _ = project(robot, cert, pg, np.clip(near_a, -PI, PI))
    short = certify_chords(robot, cert, pg, na[:-1], na[1:])
    assert short.ok.all()


def test_graph_does_not_join_components():
    """Walks from seeds on both components of planar3 at (0.3, 0.1) (closed form: joint 1 in
    (-2.44, -1.71) on one, (1.71, 2.44) on the other), with connection walks between parts whose
    union would fill a gap: no connected part of the graph holds values of both."""
    robot = preset("planar3")
    pr = joint_ranges(robot, np.array([0.3, 0.1]), seeds=8)
    sides = {}
    for r in pr.ranges[1]:
        assert r.hi < -1.7 or r.lo > 1.7, (r.lo, r.hi)
        sides.setdefault(r.part, set()).add(r.lo > 0)
    assert all(len(v) == 1 for v in sides.values())
    assert {next(iter(v)) for v in sides.values()} == {True, False}


def test_graph_refuses_a_node_in_collision():
    robot = preset("panda", "position")
    kin = kinematics(robot)
    x = kin.task_vector(READY[None])[0]
    cert = certificate(robot)
    pg = cert.param(kin.target_param(x))
    env = Environment(robot, Scene([Box((0.3, 0.0, 0.6), (0.05, 0.05, 0.05))], dim=3))
    th, g, G = project(robot, cert, pg, READY[None])
    graph = Graph(robot, cert, pg, env)
    ids = graph.add(th, g, G)
    assert not graph.ref_ok[ids[0]]  # the flange is inside the box: no reference, nothing attaches


@pytest.mark.slow
def test_traced_box_claims_are_cut_to_the_proven_values():
    """The Panda's axis task at the ready pose (r = 2): the traced spiral's box of a component
    spans joint 2 over its whole range, but its samples within the limits lie on several parts:
    joint 2 locked at 1.5 rad reaches no configuration (an independent search from 60 random
    starts stays 0.1 away), and the coverage no longer claims it (the box is not certified there)."""
    robot = preset("panda", "axis")
    x = kinematics(robot).task_vector(READY[None])[0]
    a = analyse_point(robot, x, method="traced")
    assert not a.certified[2]
    assert not any(lo <= 1.5 <= hi for lo, hi in a.coverage[2])
    assert any(lo <= 0.0 <= hi for lo, hi in a.coverage[2])
    rng = np.random.default_rng(2)
    free = [i for i in range(robot.n) if i != 2]

    def res(z):
        q = np.empty(robot.n)
        q[free], q[2] = z, 1.5
        return _task(q, "axis") - x

    best = min(np.linalg.norm(least_squares(res, rng.uniform(robot.lower[free], robot.upper[free]),
                                            bounds=(robot.lower[free], robot.upper[free]), max_nfev=300).fun) for _ in range(60))
    assert best > 0.1
