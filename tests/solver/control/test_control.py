"""Tests of the null-space QP controller and the locked-joint failure simulation (issue 4).

Independent checks: the unconstrained QP solution against the closed form ``J^+ v + (I - J^+ J) z``
(numpy pinv), KKT conditions of the box-constrained QP, every recorded configuration against the
bounds, reached points by a separate numpy forward kinematics, and unreachability after a failure
by the closed-form pre-image of the planar 3R arm (puma560: by the traced coverage).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftplan.solver import preset
from ftplan.solver.control import (
    ControlOptions,
    VelocityQP,
    barrier_velocity,
    cached_joint_constraints,
    default_task_weight,
    trajectory,
)
from ftplan.solver.errors import InvalidInputError, SolverFailedError, UnreachableTargetError
from ftplan.solver.kinematics.model import joint_points, kinematics
from ftplan.solver.manifolds.bounds import contains

PLANAR_PTS = np.array([[1.2, 0.3], [1.0, 0.8], [0.9, -0.6]])
PLANAR_START = np.array([0.3, 0.8, 0.8])
PUMA_PTS = np.array([[0.4, 0.2, 0.3], [0.45, 0.1, 0.25]])
TOL = 1e-4


@pytest.fixture(scope="module")
def planar3():
    return preset("planar3")


@pytest.fixture(scope="module")
def planar_jc(planar3):
    jc = cached_joint_constraints(planar3, PLANAR_PTS)
    assert jc.feasible
    return jc


@pytest.fixture(scope="module")
def planar_nominal(planar3, planar_jc):
    return trajectory(planar3, PLANAR_PTS, None, PLANAR_START)


@pytest.fixture(scope="module")
def puma():
    return preset("puma560")


@pytest.fixture(scope="module")
def puma_jc(puma):
    jc = cached_joint_constraints(puma, PUMA_PTS)
    assert jc.feasible
    return jc


def _tip(robot, thetas):
    """Independent numpy FK of the task point (planar and DH position tasks)."""
    return joint_points(robot, np.atleast_2d(thetas))[:, -1, :]


def _planar3_locked_margin(p, joint, value):
    """Closed form (links 1, 1, 1, every angle allowed): > 0 iff ``p`` is reachable with joint
    ``joint`` locked at ``value``.

    Joint 0 locked: the elbow is at (cos v, sin v) and the 2-link rest reaches |p - elbow| <= 2.
    Joint 1 or 2 locked: two links become one rigid link of length d = 2 |cos(v / 2)|, and a
    1-link + d-link arm reaches |d - 1| <= |p| <= d + 1.
    """
    p = np.asarray(p, float)
    if joint == 0:
        return 2.0 - float(np.hypot(p[0] - math.cos(value), p[1] - math.sin(value)))
    d = 2.0 * abs(math.cos(value / 2.0))
    r = float(np.hypot(*p))
    return min(r - abs(d - 1.0), d + 1.0 - r)


def _check_trajectory(robot, tr, box, tol=TOL):
    """Independent checks of a recorded trajectory: bounds at every sample (the constraints before
    the lock, the robot's limits after it), frozen locked joint, speed limit, reached points."""
    Q = tr.configurations
    lo, hi = box[:, 0], box[:, 1]
    full = (hi - lo) >= 2 * math.pi - 1e-12
    pre = np.ones(len(Q), dtype=bool) if tr.lock_time is None else tr.times < tr.lock_time - 1e-12
    ok_pre = (Q[pre] >= lo - 1e-9) | full
    ok_pre &= (Q[pre] <= hi + 1e-9) | full
    assert ok_pre.all(), "a configuration before the failure left the joint constraints"
    lim = robot.limited
    assert (Q[~pre][:, lim] >= robot.lower[lim] - 1e-9).all() and (Q[~pre][:, lim] <= robot.upper[lim] + 1e-9).all()
    assert tr.within_constraints
    steps = np.abs(np.diff(Q, axis=0))
    dt = np.diff(tr.times)
    assert (steps <= 1.0 * dt[:, None] + 1e-9).all(), "joint speed above max_joint_speed"
    if tr.lock_time is not None:
        f = tr.locked_joint
        assert np.all(Q[~pre][:, f] == tr.locked_value), "the locked joint moved"
    assert all(s == "solved" for s in tr.qp_status[:-1]) and tr.qp_status[-1] == "none"
    # every point reported reached is really reached (independent FK), by some sample of its segment
    tips = _tip(robot, Q) if robot.task == "position" else tr.positions
    pts = PLANAR_PTS if robot.m == 2 else PUMA_PTS
    for k, ok in enumerate(tr.reached):
        seg = tr.segments == k
        d = np.linalg.norm(tips[seg] - pts[k], axis=1).min() if np.any(seg) else np.inf
        assert ok == (d <= tol), (k, ok, d)


# ------------------------------------------------------------------------------------------
# the QP itself
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["planar3", "puma560", "panda"])
@pytest.mark.parametrize("backend", ["osqp", "qpsolvers"])
def test_qp_is_the_null_space_closed_form_when_no_constraint_is_active(name, backend):
    robot = preset(name)
    kin = kinematics(robot)
    n = robot.n
    rng = np.random.default_rng(3)
    qp = VelocityQP(n, 0.01, 10.0, ControlOptions(backend=backend), robot)
    checked = 0
    while checked < 15:
        th = rng.uniform(robot.lower, robot.upper) * 0.6 + 0.2 * (robot.lower + robot.upper)
        J = np.asarray(kin.jac(th))
        if np.linalg.svd(J, compute_uv=False)[-1] < 0.1:  # well-conditioned only (damping eps/sigma^2)
            continue
        v = 0.3 * rng.standard_normal(robot.m)
        z = 0.3 * rng.standard_normal(n)
        res = qp.solve(th, J, v, z, th - 5.0, th + 5.0)
        Jp = np.linalg.pinv(J)
        expected = Jp @ v + (np.eye(n) - Jp @ J) @ z
        assert np.all(np.abs(expected) < 10.0)  # no bound active
        assert res.status == "solved"
        assert np.linalg.norm(res.qdot - expected) <= 2e-6 * max(1.0, np.linalg.norm(expected))
        assert np.allclose(J @ res.qdot, v, atol=2e-6)
        checked += 1


def test_qp_kkt_with_active_bounds_and_locked_joint():
    robot = preset("panda")
    kin = kinematics(robot)
    th = np.array([0.1, 0.3, -0.2, -1.8, 0.2, 1.6, 0.3])
    J = np.asarray(kin.jac(th))
    v = np.array([0.4, -0.3, 0.2, 0.5, -0.4, 0.3])
    z = np.zeros(7)
    lo = th - np.array([1, 1, 1, 0.001, 1, 1, 1])  # joint 3 can barely move down
    hi = th + np.array([1, 0.002, 1, 1, 1, 1, 1])  # joint 1 can barely move up
    dt, vmax = 0.01, 1.0
    for backend in ("osqp", "qpsolvers"):
        qp = VelocityQP(7, dt, vmax, ControlOptions(backend=backend), robot)
        res = qp.solve(th, J, v, z, lo, hi, locked=5)
        data = qp.qp_data(th, J, v, z, lo, hi, locked=5)
        x = res.qdot
        lb = np.maximum(data["l"][:7], data["l"][7:])
        ub = np.minimum(data["u"][:7], data["u"][7:])
        assert x[5] == 0.0
        assert np.all(x >= lb - 1e-12) and np.all(x <= ub + 1e-12)
        g = data["P"] @ x + data["q"]
        at_lo = x <= lb + 1e-7
        at_hi = x >= ub - 1e-7
        free = ~(at_lo | at_hi)
        scale = np.abs(data["P"]).max()
        assert np.all(np.abs(g[free]) <= 1e-5 * scale), g[free]
        assert np.all(g[at_lo & ~at_hi] >= -1e-5 * scale)
        assert np.all(g[at_hi & ~at_lo] <= 1e-5 * scale)
        assert at_hi[1] or at_lo[1] or at_hi[3] or at_lo[3]  # the test really has an active bound


def test_infeasible_qp_raises_with_the_data():
    qp = VelocityQP(3, 0.01, 1.0)
    th = np.array([0.0, 0.0, 0.0])
    J = np.array([[1.0, 1.0, 0.5], [0.0, 1.0, 1.0]])
    lo = np.array([0.5, -1.0, -1.0])  # needs qd_0 >= 50 rad/s, but |qd| <= 1 rad/s
    hi = np.array([1.0, 1.0, 1.0])
    with pytest.raises(SolverFailedError) as info:
        qp.solve(th, J, np.zeros(2), None, lo, hi, step=7)
    err = info.value
    assert "infeasible" in err.data["status"]
    assert err.data["step"] == 7
    assert err.data["configuration"] == [0.0, 0.0, 0.0]
    q = err.data["qp"]
    assert set(q) == {"P", "q", "A", "l", "u"}
    assert np.array(q["P"]).shape == (3, 3) and np.array(q["A"]).shape == (6, 3)
    assert q["l"][0] == pytest.approx(50.0) and q["u"][3] == pytest.approx(1.0)
    assert "step 7" in str(err)


def test_barrier_velocity_pushes_away_from_the_faces():
    lo = np.array([-1.0, 0.0, -np.inf])
    hi = np.array([1.0, 2.0, np.inf])
    assert np.allclose(barrier_velocity(np.array([0.0, 1.0, 5.0]), lo, hi, 1.0, 10.0), 0.0)
    # near the centre: -k (theta - c); the unconstrained joint gets nothing
    z = barrier_velocity(np.array([1e-4, 1.0 + 1e-4, 5.0]), lo, hi, 2.0, 10.0)
    assert np.allclose(z, [-2e-4, -2e-4, 0.0], rtol=1e-6, atol=1e-12)
    # it is minus a positive scaling of the gradient of H = sum u^2 / (1 - u^2): finite differences
    th = np.array([0.6, 1.7, 0.0])

    def H(t):
        u = (t[:2] - np.array([0.0, 1.0])) / np.array([1.0, 1.0])
        return float(np.sum(u * u / (1 - u * u)))

    g = np.array([(H(th + d) - H(th - d)) / 2e-6 for d in np.eye(3)[:2] * 1e-6])
    z = barrier_velocity(th, lo, hi, 1.0, 100.0)[:2]
    assert np.allclose(z, -0.5 * g, rtol=1e-5)  # D = diag(h^2 / 2) with h = 1
    # growing toward a face, capped, always pointing inward
    zs = [barrier_velocity(np.array([x, 1.0, 0.0]), lo, hi, 1.0, 2.0)[0] for x in (0.3, 0.5, 0.999, 1.0)]
    assert np.allclose(zs[:2], [-0.3 / 0.91**2, -0.5 / 0.75**2])
    assert zs[2] == zs[3] == -2.0
    assert barrier_velocity(np.array([-0.999, 1.0, 0.0]), lo, hi, 1.0, 2.0)[0] == 2.0


def test_default_task_weight_is_unit_invariant():
    w3 = default_task_weight(preset("planar3"))
    w100 = default_task_weight(preset("planar3-100"))
    assert np.allclose(w3, 1.0) and np.allclose(w100, 1e-4)
    wp = default_task_weight(preset("panda"))
    assert wp[3:].tolist() == [1.0, 1.0, 1.0] and np.all(wp[:3] > 1.0)


# ------------------------------------------------------------------------------------------
# trajectories
# ------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_planar3_nominal_trajectory(planar3, planar_jc, planar_nominal):
    tr = planar_nominal
    assert tr.reached == [True, True, True]
    assert tr.locked_joint is None and tr.locked_value is None
    assert np.allclose(tr.constraints, planar_jc.constraints)
    _check_trajectory(planar3, tr, planar_jc.constraints)
    T = len(tr.times)
    assert tr.configurations.shape == (T, 3) and tr.positions.shape == (T, 2)
    assert tr.task_errors.shape == tr.face_distance.shape == tr.qp_solve_us.shape == (T,)
    assert np.all(tr.face_distance[:-1] >= -1e-9)
    assert np.allclose(tr.positions, _tip(planar3, tr.configurations), atol=1e-12)
    assert 0 < tr.median_solve_us < 5000
    assert np.allclose(np.diff(tr.times), 0.01)


@pytest.mark.slow
def test_failure_after_the_end_does_not_happen(planar3, planar_jc, planar_nominal):
    tr = trajectory(planar3, PLANAR_PTS, None, PLANAR_START, failure=(1, planar_nominal.times[-1] + 5.0))
    assert tr.reached == [True, True, True]
    assert tr.locked_joint == 1 and tr.locked_value is None and tr.lock_time is None
    assert np.allclose(tr.configurations, planar_nominal.configurations)


@pytest.mark.slow
def test_planar3_every_failure_at_every_time_reaches_every_remaining_point(planar3, planar_jc, planar_nominal):
    """000's guarantee: inside the joint constraints, any single locked joint at any time."""
    box = planar_jc.constraints
    T = planar_nominal.times[-1]
    times = np.linspace(0.0, T, 21)[:-1] + 0.013  # 20 times along the trajectory, off the grid
    times[0] = 0.0
    for f in range(3):
        for tf in times:
            tr = trajectory(planar3, PLANAR_PTS, None, PLANAR_START, failure=(f, float(tf)))
            assert tr.locked_joint == f and tr.lock_time == pytest.approx(tf, abs=0.0101)
            assert all(tr.reached), (f, tf, tr.notes)
            _check_trajectory(planar3, tr, box)
            # the guarantee's premise, checked by the closed form: the locked value keeps every
            # point reachable
            for k in range(3):
                assert _planar3_locked_margin(PLANAR_PTS[k], f, tr.locked_value) >= -1e-9


def _search_fatal(robot, pts, limits, starts, unreachable):
    """Search starts x sampled times (t > 0) x joints of unconstrained nominal trajectories for a
    locked value that ``unreachable(k, f, v)`` proves fatal for a remaining point k."""
    for start in starts:
        tr = trajectory(robot, pts, limits, start)
        assert all(tr.reached) and tr.within_constraints
        for i in range(10, len(tr.times), 10):
            for f in range(robot.n):
                for k in range(int(tr.segments[i]), len(pts)):
                    if unreachable(k, f, tr.configurations[i, f]):
                        return start, f, float(tr.times[i]), k
    return None


@pytest.mark.slow
def test_planar3_without_constraints_some_failure_is_fatal(planar3, planar_jc):
    """Counter-test: with only the robot's limits, a search (seeded starts inside the constraints x
    joints x times > 0) finds a failure that leaves a point unreachable, and the closed form proves
    it unreachable."""
    limits = np.stack([planar3.lower, planar3.upper], axis=1)
    box = planar_jc.constraints
    rng = np.random.default_rng(0)
    # starts inside the joint constraints, as in the guarantee: only the constraints are dropped
    starts = [PLANAR_START] + [rng.uniform(box[:, 0], box[:, 1]) for _ in range(20)]
    found = _search_fatal(
        planar3, PLANAR_PTS, limits, starts, lambda k, f, v: _planar3_locked_margin(PLANAR_PTS[k], f, v) < -1e-2
    )
    assert found is not None, "no fatal failure found without the constraints"
    start, f, tf, k = found
    assert tf > 0
    tr = trajectory(planar3, PLANAR_PTS, limits, start, failure=(f, tf))
    assert tr.locked_value is not None
    margin = _planar3_locked_margin(PLANAR_PTS[k], f, tr.locked_value)
    assert margin < 0, "closed form: the point is unreachable with this locked value"
    assert tr.reached[k] is False
    assert tr.recovery_targets[k] is None
    # the locked value is also outside the traced coverage of that joint (independent of the controller)
    cov = planar_jc.per_point[k].coverage[f]
    assert not any(contains(iv, tr.locked_value, bool(planar3.continuous[f]), tol=1e-6) for iv in cov)
    # and it lies outside the joint constraints, which is why the constraints prevent it
    lo, hi = planar_jc.constraints[f]
    assert not lo - 1e-9 <= tr.locked_value <= hi + 1e-9


@pytest.mark.slow
def test_puma560_failures_inside_constraints_and_a_fatal_one_without(puma, puma_jc):
    box = puma_jc.constraints
    start = 0.5 * (box[:, 0] + box[:, 1])
    nominal = trajectory(puma, PUMA_PTS, None, start)
    assert nominal.reached == [True, True]
    _check_trajectory(puma, nominal, box)
    T = nominal.times[-1]
    for f in range(puma.n):
        for tf in (0.0, 0.37 * T, 0.71 * T):
            tr = trajectory(puma, PUMA_PTS, None, start, failure=(f, float(tf)))
            assert all(tr.reached), (f, tf, tr.notes)
            _check_trajectory(puma, tr, box)
    # without the constraints (same start first, then seeded perturbations of it): search joints x
    # times for a locked value outside a remaining point's traced coverage (by > 0.05 rad), then
    # check the simulation cannot reach that point
    limits = np.stack([puma.lower, puma.upper], axis=1)
    rng = np.random.default_rng(1)
    starts = [start] + [np.clip(start + rng.normal(0, 0.3, puma.n), puma.lower, puma.upper) for _ in range(5)]

    def outside(k, f, v):
        return not any(contains(iv, v, False, tol=0.05) for iv in puma_jc.per_point[k].coverage[f])

    found = _search_fatal(puma, PUMA_PTS, limits, starts, outside)
    assert found is not None, "no fatal failure found without the constraints"
    start_f, f, tf, k = found
    assert tf > 0
    tr = trajectory(puma, PUMA_PTS, limits, start_f, failure=(f, tf))
    cov = puma_jc.per_point[k].coverage[f]
    assert not any(contains(iv, tr.locked_value, False, tol=0.0) for iv in cov)
    assert tr.reached[k] is False
    assert tr.recovery_targets[k] is None
    lo, hi = box[f]
    assert not lo <= tr.locked_value <= hi


@pytest.mark.slow
def test_continuous_joints_planar3_100(planar3):
    robot = preset("planar3-100")
    pts = 100 * PLANAR_PTS
    tr = trajectory(robot, pts, None, PLANAR_START + np.array([2 * math.pi, 0, -2 * math.pi]), tolerance=1e-2)
    box = tr.constraints
    assert tr.reached == [True, True, True]
    assert np.allclose(tr.configurations[0], PLANAR_START)  # moved into the constraints' chart
    Q = tr.configurations
    assert np.all(Q >= box[:, 0] - 1e-9) and np.all(Q <= box[:, 1] + 1e-9)
    tr = trajectory(robot, pts, None, PLANAR_START, failure=(1, 2.0), tolerance=1e-2)
    assert all(tr.reached) and tr.lock_time == pytest.approx(2.0)


def test_panda_pose_task_inside_its_limits():
    robot = preset("panda")
    kin = kinematics(robot)
    th0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    th1 = th0 + np.array([0.25, 0.2, -0.15, 0.25, 0.1, -0.2, 0.3])
    x0 = kin.task_vector(th1[None])[0]
    limits = np.stack([robot.lower, robot.upper], axis=1)
    tr = trajectory(robot, x0[None], limits, th0)
    assert tr.reached == [True]
    assert tr.phases.count("witness") == 0  # the straight SE(3) segment was tracked
    assert tr.within_constraints
    e = np.asarray(kin.residual(tr.configurations[-1], kin.target_param(x0))).ravel()
    assert np.linalg.norm(e) <= TOL


@pytest.mark.slow
def test_backends_agree_on_a_trajectory(planar3, planar_jc):
    a = trajectory(planar3, PLANAR_PTS[:1], None, PLANAR_START)
    b = trajectory(planar3, PLANAR_PTS[:1], None, PLANAR_START, options=ControlOptions(backend="qpsolvers"))
    assert a.reached == b.reached == [True]
    n = min(len(a.times), len(b.times))
    assert np.abs(a.configurations[:n] - b.configurations[:n]).max() < 1e-5


# ------------------------------------------------------------------------------------------
# bad input
# ------------------------------------------------------------------------------------------


def test_start_outside_constraints_is_a_clear_error(planar3, planar_jc):
    bad = PLANAR_START.copy()
    bad[0] = 2.5  # joint 0's constraint is about [-1.46, 1.99]
    with pytest.raises(InvalidInputError, match=r"start configuration outside the joint constraints: joint 0 = 2\.5"):
        trajectory(planar3, PLANAR_PTS, None, bad)


def test_task_point_unreachable_inside_given_constraints(planar3):
    # nearly stretched arm only: (2.97, 0) is reachable inside (e.g. theta = (-0.17, 0.17, 0.17)), (1, 0.8) not
    box = np.array([[-0.2, 0.2], [-0.2, 0.2], [-0.2, 0.2]])
    with pytest.raises(UnreachableTargetError, match="task point") as info:
        trajectory(planar3, np.array([[2.97, 0.0], [1.0, 0.8]]), box, np.zeros(3))
    assert info.value.data["unreachable"] == [1]


def test_infeasible_joint_constraints_name_the_points(planar3):
    with pytest.raises(InvalidInputError, match="unreachable task point") as info:
        trajectory(planar3, np.array([[2.9, 0.0], [-2.9, 0.0]]), None, np.zeros(3))
    assert info.value.data["unreachable"] == [0, 1]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"dt": 0.0}, "dt"),
        ({"max_joint_speed": -1.0}, "max_joint_speed"),
        ({"failure": (3, 1.0)}, "failure joint"),
        ({"failure": (0, -1.0)}, "failure joint"),
        ({"constraints": np.array([[-4.0, 1.0], [-1, 1], [-1, 1]])}, "exceeds joint 0's limits"),
        ({"constraints": np.zeros((2, 2))}, "shape"),
        ({"start_configuration": np.zeros(2)}, "start_configuration"),
    ],
)
def test_bad_arguments(planar3, planar_jc, kwargs, match):
    args = {"constraints": None, "start_configuration": PLANAR_START}
    args.update(kwargs)
    with pytest.raises(InvalidInputError, match=match):
        trajectory(planar3, PLANAR_PTS, args.pop("constraints"), args.pop("start_configuration"), **args)
