"""Self-motion manifolds against the closed-form pre-image of the planar 3R arm, the spiral on the
PUMA's 2-D surfaces, and the reproduction of 002's Table I lengths."""

from __future__ import annotations

import math

import numpy as np
import pytest
from closed_form import preimage

from ftplan.solver import DHLink, UnreachableTargetError, dh_robot, kinematics, planar_robot, preset, self_motion
from ftplan.solver.errors import InvalidInputError, InvalidRobotError
from ftplan.solver.robots import joint_difference

LINKS = (100.0, 100.0, 100.0)
PAPER_MS, PAPER_MG = 1043.95, 883.71  # 002, Table I


def _fk(q):
    phi = np.cumsum(q, axis=1)
    return np.stack([(100 * np.cos(phi)).sum(1), (100 * np.sin(phi)).sum(1)], axis=1)


def _box_closed_form(comp):
    """Per-joint range of a closed-form component, in a chart unwrapped along the curve."""
    d = np.diff(comp, axis=0)
    d = (d + np.pi) % (2 * np.pi) - np.pi
    u = comp[0] + np.concatenate([np.zeros((1, 3)), np.cumsum(d, axis=0)])
    return u.min(0), u.max(0), np.abs(np.rint((u[-1] - u[0] + ((comp[0] - comp[-1] + np.pi) % (2 * np.pi) - np.pi)) / (2 * np.pi)))


@pytest.mark.parametrize("x", [(1.0, 0.0), (20.0, 15.0), (99.0, 0.0), (101.0, 0.0), (150.0, 0.0), (-60.0, 200.0), (299.0, 0.0)])
def test_planar3_100_matches_closed_form(x):
    robot = preset("planar3-100")
    sm = self_motion(robot, np.array(x))
    comps, lengths = preimage(LINKS, x)
    # every sample on the manifold
    for c in sm.components:
        assert np.max(np.linalg.norm(_fk(c.samples) - np.array(x), axis=1)) < 1e-6
        assert c.closed
        # consecutive samples at most one step apart (plus corrector slack)
        gaps = np.linalg.norm(joint_difference(robot, c.samples[:-1], c.samples[1:]), axis=1)
        assert gaps.max() < 1.05 * math.radians(2.0)
    assert len(sm.components) == len(comps)
    assert sm.total_length_deg == pytest.approx(sum(lengths), rel=5e-3)
    # each traced component is one closed-form component: match by proximity, compare lengths
    for c in sm.components:
        dists = [
            np.min(np.linalg.norm(joint_difference(robot, cf[::50], c.samples[0][None, :]), axis=1)) for cf in comps
        ]
        k = int(np.argmin(dists))
        assert dists[k] < math.radians(1.0)
        assert c.length_deg == pytest.approx(lengths[k], rel=5e-3)


@pytest.mark.parametrize("x", [(1.0, 0.0), (60.0, -30.0), (150.0, 0.0), (250.0, 80.0), (299.0, 0.0)])
def test_planar3_100_bounds_match_closed_form(x):
    from ftplan.solver import manifold_boxes

    robot = preset("planar3-100")
    sm = self_motion(robot, np.array(x))
    boxes = manifold_boxes(robot, sm)
    comps, _ = preimage(LINKS, x)
    tol = math.radians(0.1)
    for c, b in zip(sm.components, boxes):
        k = int(np.argmin([np.min(np.linalg.norm(joint_difference(robot, cf[::50], c.samples[0]), axis=1)) for cf in comps]))
        lo, hi, wind = _box_closed_form(comps[k])
        for i in range(3):
            if wind[i] or hi[i] - lo[i] >= 2 * np.pi:
                assert b.full_circle[i]
                assert b.bounds[i, 1] - b.bounds[i, 0] == pytest.approx(2 * np.pi)
            else:
                assert not b.full_circle[i]
                assert b.bounds[i, 1] - b.bounds[i, 0] == pytest.approx(hi[i] - lo[i], abs=tol)
                # same arc on the circle
                assert abs(((b.bounds[i, 0] - lo[i]) + np.pi) % (2 * np.pi) - np.pi) < tol


def test_singular_radius_100_total_length():
    """At |x| = 100 the pre-image is not a manifold: the elbow branches and the circle
    {theta2 = pi} (wrist at the base, theta1 free) cross.  The tracer reports three curves
    (closed, meeting at the crossings); their total equals the closed form's length of the
    pre-image just outside the singular radius (the set is its limit)."""
    robot = preset("planar3-100")
    sm = self_motion(robot, np.array([100.0, 0.0]))
    _, lengths = preimage(LINKS, (100.0 + 1e-7, 0.0))
    assert len(sm.components) == 3
    assert sm.total_length_deg == pytest.approx(sum(lengths), rel=5e-3)
    for c in sm.components:
        assert np.max(np.linalg.norm(_fk(c.samples) - [100.0, 0.0], axis=1)) < 1e-6


@pytest.mark.parametrize("x", [(300.5, 0.0), (0.0, -400.0)])
def test_beyond_reach_is_an_error(x):
    with pytest.raises(UnreachableTargetError, match="beyond the reach"):
        self_motion(preset("planar3-100"), np.array(x))


def test_unreachable_inside_limits_is_an_error():
    # planar3 with every joint limited to [0, 0.1] cannot fold back to a point near the base
    from ftplan.solver import planar_robot

    robot = planar_robot([1, 1, 1], joint_limits=[(0, 0.1)] * 3)
    with pytest.raises(UnreachableTargetError, match="no inverse-kinematics solution"):
        self_motion(robot, np.array([0.2, 0.1]))


def test_bad_step_rejected():
    with pytest.raises(InvalidInputError):
        self_motion(preset("planar3-100"), np.array([150.0, 0.0]), step_deg=0.0)


def test_limited_joints_open_arcs_end_on_the_limits():
    robot = preset("planar3")  # joints limited to [-pi, pi]
    sm = self_motion(robot, np.array([0.5, 0.3]))
    kin = kinematics(robot)
    for c in sm.components:
        assert not c.closed
        assert c.ends_at_limit == (True, True)
        for end in (c.samples[0], c.samples[-1]):
            assert np.min(np.abs(np.abs(end) - np.pi)) < 1e-9  # on a face
        err = np.linalg.norm(kin.residuals(c.samples, sm.xp), axis=1)
        assert err.max() < 1e-9


@pytest.mark.slow
def test_panda_pose_manifold_samples_hold_the_pose():
    robot = preset("panda")
    kin = kinematics(robot)
    q0 = np.array([0.1, 0.3, 0.1, -1.5, 0.2, 1.8, 0.5])
    x = kin.task_vector(q0[None, :])[0]
    sm = self_motion(robot, x)
    assert sm.components
    for c in sm.components:
        assert np.max(np.abs(kin.task_vector(c.samples) - x)) < 1e-8
        assert np.all(c.samples >= robot.lower - 1e-9) and np.all(c.samples <= robot.upper + 1e-9)
    # the configuration we started from lies on one of the traced components
    d = min(np.min(np.linalg.norm(c.samples - q0, axis=1)) for c in sm.components)
    assert d < math.radians(2.0)


@pytest.mark.slow
def test_puma_spiral_covers_a_2d_surface():
    robot = preset("puma560")
    kin = kinematics(robot)
    x = np.array([0.4, 0.2, 0.3])
    sm = self_motion(robot, x)
    assert sm.components and all(c.dimension == 2 for c in sm.components)
    for c in sm.components:
        assert np.max(np.linalg.norm(kin.residuals(c.samples, sm.xp), axis=1)) < 1e-8
        # a surface, not a curve: the samples around the seed fill a disk (two principal directions)
        S = c.samples[np.linalg.norm(c.samples - c.samples[0], axis=1) < math.radians(20)]
        sv = np.linalg.svd(S - S.mean(0), compute_uv=False)
        assert sv[1] > 0.5 * sv[0] and sv[2] < 0.2 * sv[1]
    # independent dense check: random IK solutions (other seeds) lie near the spiral samples.
    # Random seeding can miss a component whose in-limit part is a sliver at a joint limit
    # (this target has one near theta1 = -160 deg); missing it only shrinks the coverage.
    from ftplan.solver.manifolds.seeding import ik_solutions

    sols = ik_solutions(robot, x, count=256, seed=7)
    allS = np.concatenate([c.samples for c in sm.components])
    near = np.array([np.min(np.linalg.norm(allS - s, axis=1)) for s in sols])
    assert len(sols) > 50
    assert np.mean(near < math.radians(15)) >= 0.97


@pytest.mark.slow
@pytest.mark.parametrize("name, x", [("puma560", [0.4, 0.2, 0.3]), ("puma560", [0.1, -0.5, 0.2])])
def test_batched_connection_walks_equal_the_single_walks(name, x):
    """The r = 2 tracer asks, for each inverse-kinematics solution not next to a traced spiral,
    whether a null-space walk reaches the spiral; the batched walks answer exactly as the walks
    made one by one (both outcomes occur)."""
    from ftplan.solver.manifolds.projection import polish
    from ftplan.solver.manifolds.seeding import connected_many, ik_solutions
    from ftplan.solver.manifolds.spiral import spiral_component

    robot = preset(name)
    kin = kinematics(robot)
    xp = kin.target_param(np.array(x))
    h = math.radians(5.0)
    sols = ik_solutions(robot, np.array(x), 64, 0, kin)
    comp = spiral_component(kin, polish(kin, sols[0], xp), xp, h, 3 * h, 50_000)
    single = np.array([connected_many(kin, q[None], comp.samples, xp, h, 6 * h)[0] for q in sols[1:]])
    assert np.array_equal(connected_many(kin, sols[1:], comp.samples, xp, h, 6 * h), single)
    assert single.any() and not single.all()


def _goal(rng, xs):
    while True:
        d, a = rng.uniform(0, 200), rng.uniform(0, 2 * np.pi)
        g = np.array([xs + d * np.cos(a), d * np.sin(a)])
        if np.hypot(*g) <= 300:
            return g


@pytest.mark.slow
def test_reproduce_table_I_manifold_lengths(capsys):
    """002, Table I: mean total length of M_s over x_s = (U[100, 200], 0) and of M_g over goals drawn
    as in 002.  Our traced lengths equal the closed form's on the same draws (to 0.1 %); the paper's
    means lie below the closed-form expectations (reported, see the README)."""
    robot = preset("planar3-100")
    rng = np.random.default_rng(2024)
    starts = rng.uniform(100, 200, 1000)
    goals = [_goal(rng, xs) for xs in starts]
    ms = np.array([self_motion(robot, np.array([xs, 0.0])).total_length_deg for xs in starts])
    mg = np.array([self_motion(robot, g).total_length_deg for g in goals])
    # 4,001 closed-form samples a curve: their means differ from 20,001's by under 1e-6 relative
    ms_cf = np.array([sum(preimage(LINKS, (xs, 0.0), 4001)[1]) for xs in starts])
    mg_cf = np.array([sum(preimage(LINKS, tuple(g), 4001)[1]) for g in goals])
    with capsys.disabled():
        print(
            f"\n  M_s mean {ms.mean():8.2f} deg (closed form on the same draws {ms_cf.mean():8.2f}, paper {PAPER_MS})"
            f"\n  M_g mean {mg.mean():8.2f} deg (closed form on the same draws {mg_cf.mean():8.2f}, paper {PAPER_MG})"
            f"\n  std of the mean over 1000 draws: M_s {ms.std() / np.sqrt(1000):.2f}, M_g {mg.std() / np.sqrt(1000):.2f}"
        )
    assert ms.mean() == pytest.approx(ms_cf.mean(), rel=1e-3)
    assert mg.mean() == pytest.approx(mg_cf.mean(), rel=2e-3)
    # the paper's figures are within a few percent of ours and below them (its tracing is shorter)
    assert 0.0 < ms.mean() / PAPER_MS - 1 < 0.04
    assert -0.01 < mg.mean() / PAPER_MG - 1 < 0.04


@pytest.mark.parametrize("limits", [(0.0, 2 * math.pi), (-math.pi, math.pi)])
def test_full_turn_limits_cut_but_keep_the_whole_preimage(limits):
    """Limits spanning a full turn cut the loops into pieces; every piece is found (including those
    only reachable across a limit cut), so the total length equals the continuous arm's."""
    from ftplan.solver import planar_robot

    cut = planar_robot([100, 100, 100], joint_limits=[limits] * 3)
    rng = np.random.default_rng(4)
    for _ in range(12):
        rho, ang = rng.uniform(5, 295), rng.uniform(-math.pi, math.pi)
        x = rho * np.array([math.cos(ang), math.sin(ang)])
        a = self_motion(cut, x)
        b = self_motion(preset("planar3-100"), x)
        assert a.total_length_deg == pytest.approx(b.total_length_deg, rel=2e-3)


# ------------------------------------------------------------------ singular and degenerate pre-images
@pytest.mark.parametrize("x", [(300.0, 0.0), (0.0, -300.0), (300 / math.sqrt(2), 300 / math.sqrt(2))])
def test_outer_boundary_is_one_isolated_point(x):
    """At |x| = reach the arm must be stretched out: theta_1 = atan2(y, x), theta_2 = theta_3 = 0
    (closed form), one configuration, reported once as a point."""
    robot = preset("planar3-100")
    sm = self_motion(robot, np.array(x))
    assert len(sm.components) == 1
    c = sm.components[0]
    assert c.dimension == 0 and c.samples.shape == (1, 3) and c.length_deg == 0.0 and not c.closed
    expected = np.array([math.atan2(x[1], x[0]), 0.0, 0.0])
    np.testing.assert_allclose(joint_difference(robot, expected, c.samples[0]), 0.0, atol=1e-5)
    assert np.linalg.norm(_fk(c.samples) - np.array(x)) < 1e-6


def test_just_inside_the_outer_boundary_is_still_a_loop():
    """|x| = reach - 0.01: a small closed loop (closed form length), not a point."""
    robot = preset("planar3-100")
    sm = self_motion(robot, np.array([299.99, 0.0]))
    _, lengths = preimage(LINKS, (299.99, 0.0))
    assert [c.dimension for c in sm.components] == [1]
    assert sm.total_length_deg == pytest.approx(sum(lengths), rel=1e-2)


def _pairwise_disjoint(robot, comps, tol):
    for i, a in enumerate(comps):
        for b in comps[i + 1 :]:
            d = np.linalg.norm(joint_difference(robot, a.samples[:, None, :], b.samples[None, :, :]), axis=2)
            assert d.min() > tol


def test_extreme_but_accepted_link_ratio_gives_disjoint_components():
    """Link ratio 1e4 (the bound): the pre-image at |x| = l1 + l2 + l3 - 1 is one loop; the components
    are pairwise disjoint and every sample is on the pre-image (closed-form FK)."""
    robot = planar_robot([1.0, 1e4, 1.0])
    x = np.array([1e4 + 1.0, 0.0])
    sm = self_motion(robot, x)
    _pairwise_disjoint(robot, sm.components, 1e-3)
    for c in sm.components:
        phi = np.cumsum(c.samples, axis=1)
        tip = (np.array([1.0, 1e4, 1.0]) * np.stack([np.cos(phi), np.sin(phi)], axis=-1).transpose(2, 0, 1)).sum(axis=2).T
        assert np.max(np.linalg.norm(tip - x, axis=1)) < 1e-4


@pytest.mark.parametrize("links", [[0.001, 1000.0, 0.001], [1e-6, 1e6, 1e-6]])
def test_link_ratio_beyond_the_bound_is_refused(links):
    with pytest.raises(InvalidRobotError, match="times the shortest"):
        planar_robot(links)


def test_all_zero_links_are_refused_not_traced():
    """Every configuration reaches [0, 0, 0]: the pre-image is 4-D, not a curve (r = 1)."""
    robot = dh_robot([DHLink(0.0, 0.0, 0.0)] * 4)
    with pytest.raises(InvalidInputError, match="local dimension n - rank J = 4 - 0 = 4") as err:
        self_motion(robot, np.zeros(3))
    assert err.value.data["local_dimension"] == 4 and err.value.data["redundancy"] == 1


def test_coplanar_links_with_a_2d_preimage_are_refused():
    """Four parallel axes (a = 1, alpha = 0): the arm moves in the plane z = 0, so J has rank 2 and the
    pre-image of [2, 0, 0] is 2-D although the position task leaves r = 1."""
    robot = dh_robot([DHLink(1.0, 0.0, 0.0)] * 4)
    th = np.array([0.3, -0.4, 1.0, 0.2])
    J = np.asarray(kinematics(robot).jac(th))
    assert np.linalg.matrix_rank(J, tol=1e-9) == 2  # independent check: the z row vanishes
    with pytest.raises(InvalidInputError, match="= 2 near") as err:
        self_motion(robot, np.array([2.0, 0.0, 0.0]))
    assert err.value.data["local_dimension"] == 2


@pytest.mark.parametrize("limits", [None, [None, (-2.0, 2.5), None], [(-3.0, 3.0)] * 3])
def test_distance_to_polyline_matches_a_loop_over_segments(limits):
    # continuous, mixed and limited joints; closed and open polylines: per point, the smallest
    # Euclidean distance to a segment [a, a + w(b - a)] in the chart where q sits at a + w(q - a)
    # (w wraps continuous joints to [-pi, pi)), by the clipped projection on each segment
    from ftplan.solver.manifolds.tracing import distance_to_polyline

    robot = planar_robot([100, 80, 60], joint_limits=limits)
    rng = np.random.default_rng(7)

    def wrap(d):
        return np.array([(x + math.pi) % (2 * math.pi) - math.pi if c else x for x, c in zip(d, robot.continuous)])

    for closed in (True, False):
        S = rng.uniform(-3.5, 3.5, (40, 3))
        P = np.concatenate([rng.uniform(-3.5, 3.5, (9, 3)), S[[3, 17]] + 1e-4])
        got = distance_to_polyline(robot, P, S, closed)
        ends = list(zip(S, np.roll(S, -1, axis=0))) if closed else list(zip(S[:-1], S[1:]))
        for q, g in zip(P, got):
            best = math.inf
            for a, b in ends:
                w, v = wrap(b - a), wrap(q - a)
                u = min(max(float(v @ w) / float(w @ w), 0.0), 1.0)
                best = min(best, float(np.linalg.norm(v - u * w)))
            assert g == pytest.approx(best, abs=1e-9)


def test_stacked_least_squares_agree_with_numpys_lstsq():
    # lstsq_many (one stacked SVD) against np.linalg.lstsq(rcond=None) (LAPACK dgelsd) matrix by
    # matrix.  Both are backward stable minimum-norm solutions with the same cut (rcond = eps max(m, p)),
    # so they differ by the perturbation bound of least squares (Golub & Van Loan 5.3.8):
    # |x - x'| <= c eps (kappa |x| + kappa^2 |r| / |A|), kappa = s_max / s_rank, r = b - A x (r = 0 for
    # the consistent wide systems); c = 10 max(m, p) (seen: c < 5).  Square, wide and tall shapes,
    # scales 1e-8 to 1e3, rank-deficient (dependent columns, rank one, all zero) and ill-conditioned
    # (kappa = 1e10) matrices; a matrix with a singular value within a factor 4 of the cut has no
    # well-defined answer at this precision (keeping or dropping it changes x by 1 / s) and is left out.
    from ftplan.solver.manifolds.projection import lstsq_many

    rng = np.random.default_rng(1)
    eps = np.finfo(np.float64).eps
    checked = {"full": 0, "deficient": 0, "zero": 0}
    near = 0
    for shape in [(2, 2), (2, 3), (3, 2), (6, 6), (6, 7), (5, 6), (7, 6), (3, 7)]:
        m, p = shape
        cut = eps * max(m, p)
        for trial in range(40):
            K = int(rng.integers(3, 9))
            A = rng.normal(size=(K, *shape)) * 10.0 ** rng.uniform(-8, 3)
            if trial % 3 == 0:
                A[0, :, -1] = 3 * A[0, :, 0]  # dependent columns
            if trial % 4 == 0:
                A[1] = 0.0
            if trial % 5 == 0:
                A[2] = rng.normal(size=(m, 1)) @ rng.normal(size=(1, p))  # rank one
            if trial % 7 == 0:
                U, _ = np.linalg.qr(rng.normal(size=(m, m)))
                V, _ = np.linalg.qr(rng.normal(size=(p, p)))
                r = min(m, p)
                A[-1] = U[:, :r] @ np.diag(np.logspace(0, -10, r)) @ V[:r]
            b = rng.normal(size=(K, m))
            got = lstsq_many(A, b)
            assert got is not None and got.shape == (K, p)
            for k in range(K):
                x, _, rank, sv = np.linalg.lstsq(A[k], b[k], rcond=None)
                if sv[0] == 0.0:
                    assert np.all(got[k] == 0.0)  # the zero matrix: x = 0
                    checked["zero"] += 1
                    continue
                rel = sv / sv[0]
                if np.any((rel > cut / 4) & (rel < 4 * cut)):
                    near += 1
                    continue
                kappa = sv[0] / sv[rank - 1]
                res = np.linalg.norm(b[k] - A[k] @ x)
                bound = 10 * max(m, p) * eps * (kappa * np.linalg.norm(x) + kappa**2 * res / sv[0])
                assert np.linalg.norm(got[k] - x) <= bound, (shape, trial, k)
                checked["full" if rank == min(m, p) else "deficient"] += 1
    assert checked["full"] > 1000 and checked["deficient"] > 100 and checked["zero"] > 50 and near <= 5
    # a row's solution does not depend on the stack it is solved in (each matrix is decomposed
    # alone); a row it cannot answer is NaN (the caller then calls lstsq for it), the others unchanged
    A = rng.normal(size=(5, 2, 3))
    b = rng.normal(size=(5, 2))
    whole = lstsq_many(A, b)
    assert whole is not None and np.isfinite(whole).all()
    for k in range(5):
        assert lstsq_many(A[k : k + 1], b[k : k + 1]).tobytes() == whole[k : k + 1].tobytes()
    assert lstsq_many(A[1::2], b[1::2]).tobytes() == whole[1::2].tobytes()
    for bad in (np.nan, np.inf):
        A2 = A.copy()
        A2[1, 0, 0] = bad
        b2 = b.copy()
        b2[3, 1] = bad
        for got, k in ((lstsq_many(A2, b), 1), (lstsq_many(A, b2), 3)):
            assert np.isnan(got[k]).all()
            assert np.delete(got, k, axis=0).tobytes() == np.delete(whole, k, axis=0).tobytes()
    assert lstsq_many(A[:0], b[:0]) is None and lstsq_many(A[0], b[0]) is None


@pytest.mark.parametrize("name", ["planar3-100", "panda"])
def test_batched_polish_agrees_with_each_rows_polish(name):
    # polish_many against _polish row by row: the same rows converge to the task (residual below
    # the polish's own tolerance, 1e-3 task_tolerance), at configurations 1e-9 rad apart at most
    # (the two least-squares solvers agree to rounding, and Newton's steps contract what rounding
    # leaves: seen 3e-14); a row that does not converge in the 8 steps (a Panda row with a joint
    # held, near a singularity) is not contracted, and only its failing is compared
    from ftplan.solver.manifolds.projection import polish, polish_many, task_tolerance

    robot = preset(name)
    kin = kinematics(robot)
    rng = np.random.default_rng(3)
    q0 = rng.uniform(-1.5, 1.5, robot.n)
    xp = kin.target_param(kin.task_vector(q0[None])[0])
    Q = q0 + rng.normal(0, 0.05, (12, robot.n))
    fixed = [None if k % 4 == 3 else k % robot.n for k in range(len(Q))]
    got, errors = polish_many(kin, Q, xp, fixed)
    assert errors == [None] * len(Q)
    tol = 1e-3 * task_tolerance(robot)
    converged = 0
    for k in range(len(Q)):
        want = polish(kin, Q[k], xp, fixed=fixed[k])
        ok = np.linalg.norm(kin.residuals(got[k][None], xp)[0]) < tol
        assert ok == (np.linalg.norm(kin.residuals(want[None], xp)[0]) < tol)
        if ok:
            np.testing.assert_allclose(got[k], want, rtol=0, atol=1e-9)
            converged += 1
        if fixed[k] is not None:
            assert got[k][fixed[k]] == Q[k][fixed[k]]  # the fixed joint never moves
    assert converged >= len(Q) - 3


def test_near_singular_from_the_full_svd_is_the_values_alone():
    # the singular values of the full decomposition decide only away from the threshold; at it
    # (ratios a few ulps from 1e-3), at J = 0 and with a zero row the values computed alone do
    from ftplan.solver.manifolds.singular import NEAR_SINGULAR, near_singular

    rng = np.random.default_rng(12)
    count = 0
    band = {True: 0, False: 0}
    for k in range(3000):
        m, n = (2, 3) if k % 2 else (6, 7)
        U, _ = np.linalg.qr(rng.normal(size=(m, m)))
        V, _ = np.linalg.qr(rng.normal(size=(n, n)))
        s = np.sort(rng.uniform(0.1, 10, m))[::-1]
        if k % 3 == 0:  # near the threshold, at every scale: inside the 1e-9 band, at its edge and outside it
            s[-1] = s[0] * (NEAR_SINGULAR + rng.choice([-1, 1]) * 10 ** rng.uniform(-16, -7))
        J = U @ np.diag(s) @ V[:m]
        if k % 97 == 0:
            J = np.zeros((m, n))
        elif k % 89 == 0:
            J[-1] = 0.0
        alone = near_singular(J)
        sv = np.linalg.svd(J)[1]
        assert near_singular(J, sv) == alone
        count += alone
        if k % 3 == 0 and sv[0] > 0:
            band[abs(sv[-1] - NEAR_SINGULAR * sv[0]) > 1e-9 * sv[0]] += 1
    assert 100 < count < 2900
    assert band[True] > 100 and band[False] > 100  # decided by the full values, and by the values alone


@pytest.mark.parametrize("name", ["planar3", "panda-dh", "panda"])
def test_limit_points_of_both_ends_are_the_one_by_one_projections(name):
    # _limit_points projects all chords of a component in one polish_many; each end is, to rounding
    # (1e-9 rad: the two least-squares solvers agree to rounding, Newton contracts it), what _polish
    # with the limit joint fixed gives from the same guess, with the same checks
    import ftplan.solver.manifolds.tracing as T
    from ftplan.solver.manifolds.projection import polish, task_tolerance
    from ftplan.solver.manifolds.seeding import random_configurations
    from ftplan.solver.robots import within_limits

    robot = preset(name)
    kin = kinematics(robot)
    rng = np.random.default_rng(13)
    Q = random_configurations(robot, 12, rng)
    X = kin.task_vector(Q)

    def one(inside, outside, xp):  # the projection, one chord at a time, by _polish
        got = T._limit_guess(robot, inside, outside)
        if got is None:
            return None
        guess, j = got
        delta = outside - inside
        p = polish(kin, guess, xp, fixed=j)
        err = np.linalg.norm(kin.residuals(p[None], xp)[0])
        ok = np.isfinite(err) and err <= 1e3 * task_tolerance(robot) and within_limits(robot, p, tol=1e-9)
        return p if ok and np.linalg.norm(p - inside) <= 2 * np.linalg.norm(delta) + 1e-12 else None

    ends = 0
    for x, q in zip(X, Q):
        xp = kin.target_param(x)
        seed = polish(kin, q, xp)
        t0 = T._null_vector(kin.at("jac", seed)[0])
        chords = [c for sign in (1.0, -1.0) if (c := T._trace_direction(kin, seed, sign * t0, xp, 2 * np.pi / 180, 5000)[2]) is not None]
        if not chords:
            continue
        got = T._limit_points(kin, chords, xp)
        for (inside, outside), p in zip(chords, got):
            want = one(inside, outside, xp)
            assert (p is None) == (want is None)
            if p is not None:
                np.testing.assert_allclose(p, want, rtol=0, atol=1e-9)
                assert abs(p - np.clip(p, robot.lower, robot.upper)).max() <= 1e-9
                ends += 1
    assert ends >= 6
