"""Proofs that a locked joint cannot reach a goal (:mod:`ftplan.solver.planning.exclusion`), checked
against mathematics written here: the closed-form reachable annuli of planar arms with continuous
joints, dense grids on small arms with joint limits (a grid's least distance is an upper bound of
the true one), and, on the Panda, random sampling plus bounded least squares with the forward
kinematics of its DH table (an upper bound of the true least distance too).  A proof's certified
distance must never exceed any of these upper bounds; where they show the goal clearly out of
reach, a proof must be found."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from arms import FOUR_JOINTS, four_joint_urdf
from independent import PANDA_DH, PANDA_FLANGE
from scipy.optimize import least_squares

from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.planning import PlanOptions, plan
from ftplan.solver.planning.exclusion import locked_unreachable
from ftplan.solver.robots import planar_robot, preset, urdf_robot

PANDA = preset("panda", "position")
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


# ------------------------------------------------------------------ references written here
def planar_tips(lengths, theta):
    """(..., n) joint angles -> (..., 2) tip of the planar chain (cumulative angles)."""
    phi = np.cumsum(theta, axis=-1)
    return np.stack([(lengths * np.cos(phi)).sum(-1), (lengths * np.sin(phi)).sum(-1)], axis=-1)


def annulus_distance(lengths, j, v, x):
    """Distance from x to the tip's reachable set of the planar chain with continuous joints and
    joint j locked at v: an annulus.  Locked j >= 1 makes links j-1 and j one rigid link of length
    |l_{j-1} + l_j e^{iv}|; locked j = 0 fixes the first link, the rest turn about its end.  A
    chain of free links L reaches the radii [max(0, 2 max L - sum L), sum L] about its first joint."""
    lengths = list(lengths)
    if j == 0:
        centre, links = lengths[0] * np.array([math.cos(v), math.sin(v)]), lengths[1:]
    else:
        merged = abs(lengths[j - 1] + lengths[j] * complex(math.cos(v), math.sin(v)))
        centre, links = np.zeros(2), lengths[: j - 1] + [merged] + lengths[j + 1 :]
    r_max = sum(links)
    r_min = max(0.0, 2 * max(links) - r_max)
    r = float(np.linalg.norm(np.asarray(x) - centre))
    return max(r_min - r, r - r_max, 0.0)


def grid(lo, hi, j, v, per_joint):
    """A dense grid over the joints other than j (j at v), and the grid's half-step per joint."""
    axes = [np.array([v]) if i == j else np.linspace(lo[i], hi[i], per_joint) for i in range(len(lo))]
    half = np.array([0.0 if i == j else (hi[i] - lo[i]) / (2 * (per_joint - 1)) for i in range(len(lo))])
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(lo)), half


def four_joint_points(theta, tool):
    """(K, 4) -> (K, 3) tool point of the four-joint arm of ``arms.py``: per joint a translation
    along the parent's z, then a rotation about the joint's axis (Rodrigues), then the tool offset."""
    K = len(theta)
    R = np.broadcast_to(np.eye(3), (K, 3, 3)).copy()
    o = np.zeros((K, 3))
    for i, (axis, off, _) in enumerate(FOUR_JOINTS):
        o = o + R[:, :, 2] * off
        a = np.asarray(axis, float)
        W = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        s, c = np.sin(theta[:, i])[:, None, None], np.cos(theta[:, i])[:, None, None]
        R = R @ (np.eye(3) + s * W + (1 - c) * (W @ W))
    return o + R @ np.asarray(tool, float)


def panda_points(q):
    """(K, 7) -> (K, 3) flange position from the Panda's DH table (Craig's convention)."""
    K = len(q)
    T = np.broadcast_to(np.eye(4), (K, 4, 4)).copy()
    for (a, d, alpha), th in zip(PANDA_DH, q.T):
        ca, sa, ct, st = math.cos(alpha), math.sin(alpha), np.cos(th), np.sin(th)
        A = np.zeros((K, 4, 4))
        A[:, 0, 0], A[:, 0, 1], A[:, 0, 3] = ct, -st, a
        A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st * ca, ct * ca, -sa, -d * sa
        A[:, 2, 0], A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = st * sa, ct * sa, ca, d * ca
        A[:, 3, 3] = 1.0
        T = T @ A
    return T[:, :3, 3] + T[:, :3, 2] * PANDA_FLANGE


def panda_nearest(j, v, x, samples=50_000, restarts=16, seed=0):
    """An upper bound of the least distance from the flange to x with joint j at v and the others
    within the Panda's limits: random samples, then bounded least squares from the best of them and
    from random starts."""
    rng = np.random.default_rng(seed)
    lo, hi = PANDA.lower.copy(), PANDA.upper.copy()
    Q = rng.uniform(lo, hi, (samples, 7))
    Q[:, j] = v
    d = np.linalg.norm(panda_points(Q) - x, axis=1)
    best = float(d.min())
    free = [i for i in range(7) if i != j]
    starts = np.concatenate([Q[np.argsort(d)[: restarts // 2]], Q[rng.choice(samples, restarts - restarts // 2)]])

    def configurations(z):
        q = np.full((len(z), 7), v)
        q[:, free] = z
        return q

    def residual(z):
        return panda_points(configurations(z[None]))[0] - x

    def jacobian(z, h=1e-7):  # central differences, one batch
        P = panda_points(configurations(z + h * np.concatenate([np.eye(6), -np.eye(6)])))
        return ((P[:6] - P[6:]) / (2 * h)).T

    for q0 in starts:
        fit = least_squares(residual, q0[free], jac=jacobian, bounds=(lo[free], hi[free]), xtol=1e-10, ftol=1e-10, max_nfev=200)
        best = min(best, float(np.linalg.norm(fit.fun)))
    return best


# ------------------------------------------------------------------ planar arms: closed forms
@pytest.mark.slow
@pytest.mark.parametrize("lengths", [[1.0, 1.0, 1.0], [1.0, 0.8, 0.6, 0.5]])
def test_planar_proofs_agree_with_the_closed_form_annulus(lengths):
    robot = preset("planar3") if len(lengths) == 3 else planar_robot(lengths)  # planar3: limits [-pi, pi], a full turn
    reach = sum(lengths)
    rng = np.random.default_rng(len(lengths))
    proven = clear = 0
    for _ in range(40):
        j = int(rng.integers(len(lengths)))
        v = float(rng.uniform(-math.pi, math.pi))
        x = rng.uniform(-1, 1, 2) * reach
        truth = annulus_distance(lengths, j, v, x)
        e = locked_unreachable(robot, j, v, x, 2.0)
        if e is not None:
            proven += 1
            assert 0 < e.bound <= truth + 1e-12, (j, v, x, e, truth)
        if truth > 0.01 * reach:
            clear += 1
            assert e is not None, (j, v, x, truth)
    assert clear >= 10 and proven >= clear


@pytest.mark.slow
def test_a_reachable_goal_is_never_proven():
    robot = planar_robot([1.0, 0.8, 0.6, 0.5])
    rng = np.random.default_rng(7)
    for _ in range(30):
        q = rng.uniform(-math.pi, math.pi, 4)
        j = int(rng.integers(4))
        assert locked_unreachable(robot, j, q[j], planar_tips(np.array([1.0, 0.8, 0.6, 0.5]), q), 0.5) is None


# ------------------------------------------------------------------ soundness fuzz: dense grids
def _fuzz(robot, points, lever, reach, cases, seed, per_joint):
    """For random (j, v, goal): a proof's bound never above the grid's least distance, and a proof
    wherever the grid (minus its resolution, the lever bound times the half-steps) keeps the goal
    more than 2 % of the reach away."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.lower, robot.upper
    proven = expected = 0
    for _ in range(cases):
        j = int(rng.integers(robot.n))
        v = float(rng.uniform(lo[j], hi[j]))
        G, half = grid(lo, hi, j, v, per_joint)
        P = points(G)
        for x in points(rng.uniform(lo, hi, (3, robot.n))) * rng.uniform(0.8, 1.2, (3, 1)):
            d_grid = float(np.linalg.norm(P - x[: P.shape[1]], axis=1).min())
            e = locked_unreachable(robot, j, v, x, 2.0)
            if e is not None:
                proven += 1
                assert e.bound <= d_grid + 1e-12, (j, v, x, e, d_grid)
            if d_grid - float(lever @ half) > 0.02 * reach:
                expected += 1
                assert e is not None, (j, v, x, d_grid)
    return proven, expected


@pytest.mark.slow
def test_planar_4r_with_limits_against_a_dense_grid():
    lengths = np.array([1.0, 0.9, 0.7, 0.5])
    robot = planar_robot(lengths, joint_limits=[(-2.5, 2.5), (-2.0, 2.0), (-2.6, 2.6), (-1.5, 1.5)])
    lever = np.cumsum(lengths[::-1])[::-1]  # joint i moves the tip by at most the links beyond it
    proven, expected = _fuzz(robot, lambda Q: planar_tips(lengths, Q), lever, lengths.sum(), 12, 3, 121)
    assert proven >= 5 and expected >= 3


@pytest.mark.slow
def test_spatial_four_joint_arm_against_a_dense_grid():
    tool = (0.05, 0.0, 0.15)
    robot = urdf_robot(four_joint_urdf(), "base", "l4", tool=tool)
    offsets = np.array([off for _, off, _ in FOUR_JOINTS])
    lever = np.cumsum(offsets[::-1])[::-1] + np.linalg.norm(tool)  # polyline beyond each joint
    q = np.array([[0.3, -0.4, 1.1, 0.7]])
    assert np.allclose(kinematics(robot).task_vector(q), four_joint_points(q, tool))
    proven, expected = _fuzz(robot, lambda Q: four_joint_points(Q, tool), lever, robot.reach, 10, 5, 81)
    assert proven >= 5 and expected >= 3


# ------------------------------------------------------------------ the Panda (position task, r = 4)
def test_panda_dh_table_is_the_solver_chain():
    q = np.random.default_rng(0).uniform(PANDA.lower, PANDA.upper, (5, 7))
    assert np.allclose(panda_points(q), kinematics(PANDA).task_vector(q), atol=1e-12)


def test_the_proofs_chain_is_the_dh_table_and_composes_as_matrix_products():
    """The branch and bound's own chain (its batched rotations, composed as (3, 3, K) stacks) puts
    the tool point where the DH table does, with Jacobians equal to central differences of it; its
    composition equals the products taken one by one."""
    from ftplan.solver.planning.exclusion import _chain, _compose

    q = np.random.default_rng(1).uniform(PANDA.lower, PANDA.upper, (300, 7))
    chain = _chain(PANDA)
    assert chain.valid
    p, J = chain.evaluate(q)
    assert np.allclose(p, panda_points(q), atol=1e-12)
    h = 1e-6
    for i in range(7):
        e = np.zeros(7)
        e[i] = h
        assert np.allclose(J[:, :, i], (panda_points(q + e) - panda_points(q - e)) / (2 * h), atol=1e-8)
    rng = np.random.default_rng(2)
    R, Q = rng.normal(size=(3, 3, 50)), rng.normal(size=(3, 3, 50))
    assert np.allclose(_compose(R, Q), np.stack([R[:, :, k] @ Q[:, :, k] for k in range(50)], axis=2), rtol=0, atol=1e-14)


@pytest.mark.slow
def test_panda_proofs_against_sampling_and_least_squares():
    """Random goals (the flange of random configurations) with a joint locked 60-95 % of the way to
    its farther limit: every proof's bound at most the least distance that sampling and least
    squares find; a proof wherever they keep the goal more than 3 cm away."""
    rng = np.random.default_rng(11)
    proofs = 0
    for k in range(16):
        q = rng.uniform(PANDA.lower, PANDA.upper)
        j = int(rng.choice([1, 3, 3, 4, 5]))
        far = PANDA.lower[j] if q[j] - PANDA.lower[j] > PANDA.upper[j] - q[j] else PANDA.upper[j]
        v = float(q[j] + rng.uniform(0.6, 0.95) * (far - q[j]))
        x = panda_points(q[None])[0]
        e = locked_unreachable(PANDA, j, v, x, 2.0)
        nearest = panda_nearest(j, v, x, samples=20_000, restarts=8, seed=k)
        if e is not None:
            proofs += 1
            assert e.joint == j and 0 < e.bound <= nearest + 1e-9, (j, v, x, e, nearest)
        if nearest > 0.03:
            assert e is not None, (j, v, x, nearest)
    assert proofs >= 3


@pytest.mark.slow
@pytest.mark.parametrize("v", [-3.0, -0.2])
def test_panda_elbow_locked_near_a_limit_is_proven(v):
    """The elbow near its folded (-3.07) or its stretched (-0.07) limit fixes the shoulder-wrist
    distance far from that of a goal near the other end of the workspace."""
    other = -0.3 if v < -1.5 else -2.9
    q = np.array([0.4, 0.6, -0.3, other, 0.5, 1.2, 0.0])
    x = panda_points(q[None])[0]
    e = locked_unreachable(PANDA, 3, v, x, 2.0)
    assert e is not None and e.bound > 0.05
    assert panda_nearest(3, v, x) >= e.bound - 1e-9


# ------------------------------------------------------------------ the planner
@pytest.mark.slow
def test_panda_plan_from_the_ready_pose_names_the_locked_elbow():
    """A goal reachable by the free arm (the forward kinematics of a stretched-elbow configuration)
    that the elbow locked at the ready pose's -2.356 cannot reach: the plan says so, and the distance
    it certifies is no more than sampling and least squares find."""
    q = np.array([0.2, 0.5, 0.0, -0.5, 0.0, 1.2, 0.785])
    goal = panda_points(q[None])[0]
    nearest = panda_nearest(3, READY[3], goal)
    assert nearest > 0.05  # independent: the locked elbow cannot reach it
    p = plan(PANDA, None, goal, [], PlanOptions(method="surface"), start_configuration=READY)
    assert p.status == "necessary_condition_failed", p.reason
    assert "joint 3 locked at -2.356 rad (panda_joint4) cannot reach the goal" in p.reason
    bound = float(re.search(r"stays at least ([0-9.e-]+) length units", p.reason).group(1))
    assert 0 < bound <= nearest
    assert [(f.joint, f.reason) for f in p.diagnosis.failed_joints] == [(3, "unreachable")]
