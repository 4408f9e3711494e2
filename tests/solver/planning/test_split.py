"""Split proofs (:mod:`ftplan.solver.planning.split`) and the joint ranges of the exclusion proofs
(:func:`ftplan.solver.planning.exclusion.locked_unreachable` with ``ranges``), checked against the
Panda's forward kinematics from its DH table written in the tests (``test_exclusion.panda_points``)
and bounded least squares from many starts: an upper bound of the true least distance, which a
certified bound must never exceed; where a split is claimed, the cut and the sides are searched
independently, and the two sides shown non-empty (each hyperplane does reach the goal on its own
side, so the claim is not vacuous)."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from scipy.optimize import least_squares
from test_exclusion import PANDA, panda_points

from ftplan.solver.geometry.work_cells import generate_cell
from ftplan.solver.planning import PlanOptions, plan
from ftplan.solver.planning.exclusion import locked_unreachable
from ftplan.solver.planning.split import split_goal


def nearest(x, lo, hi, samples=30_000, restarts=12, seed=0):
    """An upper bound of the least flange-to-x distance over the box ``lo <= q <= hi`` (a joint with
    ``lo == hi`` is locked): random samples, then bounded least squares from the best and from
    random ones.  Returns (distance, configuration)."""
    rng = np.random.default_rng(seed)
    free = np.flatnonzero(hi > lo)
    Q = rng.uniform(lo, hi, (samples, 7))
    d = np.linalg.norm(panda_points(Q) - x, axis=1)
    best, arg = float(d.min()), Q[int(np.argmin(d))]
    starts = np.concatenate([Q[np.argsort(d)[: restarts // 2]], Q[rng.choice(samples, restarts - restarts // 2)]])

    def full(z):
        q = np.tile(lo, (len(z), 1))
        q[:, free] = z
        return q

    def residual(z):
        return panda_points(full(z[None]))[0] - x

    def jacobian(z, h=1e-7):
        E = np.eye(len(free))
        P = panda_points(full(z + h * np.concatenate([E, -E])))
        return ((P[: len(free)] - P[len(free) :]) / (2 * h)).T

    for q0 in starts:
        fit = least_squares(residual, q0[free], jac=jacobian, bounds=(lo[free], hi[free]), xtol=1e-12, ftol=1e-12, max_nfev=300)
        if np.linalg.norm(fit.fun) < best:
            best, arg = float(np.linalg.norm(fit.fun)), full(fit.x[None])[0]
    return best, arg


def box(locked=None, ranges=None):
    lo, hi = PANDA.lower.copy(), PANDA.upper.copy()
    for j, v in (locked or {}).items():
        lo[j] = hi[j] = v
    for j, (a, b) in (ranges or {}).items():
        lo[j], hi[j] = a, b
    return lo, hi


# ------------------------------------------------------------------ ranges
@pytest.mark.slow
def test_range_proofs_never_exceed_least_squares_and_ranges_matter():
    """Goals at the flange of random nearly stretched configurations (elbow q_3 in [-0.4, -0.1]);
    joint j locked near its value, the elbow restricted to ``[lower, q_3 - 1]`` (bent: the
    shoulder-wrist distance too short).  A proof's bound is at most the independent least distance
    over that box; the same lock with the elbow's range containing q_3 is never proven; and proofs
    hold only with the range (without it the lock reaches the goal)."""
    rng = np.random.default_rng(5)
    proofs = only_with_range = 0
    for k in range(8):
        q = rng.uniform(PANDA.lower, PANDA.upper)
        q[3] = rng.uniform(-0.4, -0.1)
        q[1] = rng.uniform(-0.5, 0.5)
        x = panda_points(q[None])[0]
        j = int(rng.choice([0, 2, 4, 5]))
        v = float(np.clip(q[j] + rng.uniform(-0.1, 0.1), PANDA.lower[j], PANDA.upper[j]))
        bent = (float(PANDA.lower[3]), float(q[3] - 1.0))
        e = locked_unreachable(PANDA, j, v, x, 2.0, {3: bent})
        d, _ = nearest(x, *box({j: v}, {3: bent}), seed=k)
        if e is not None:
            proofs += 1
            assert 0 < e.bound <= d + 1e-9, (k, j, v, e, d)
            only_with_range += locked_unreachable(PANDA, j, v, x, 1.0) is None
        # the elbow's range containing q_3, j at q_j: q itself reaches x, never proven
        assert locked_unreachable(PANDA, j, float(q[j]), x, 1.0, {3: (bent[0], float(q[3]) + 0.01)}) is None
    assert proofs >= 3 and only_with_range == proofs, (proofs, only_with_range)


@pytest.mark.slow
def test_a_range_for_the_locked_joint_makes_it_a_box_joint():
    """Joint 3 (the elbow) ranging over [v - 0.2, v + 0.2] about a value it cannot reach from: a
    proof holds for every value of the range (the least squares over the band agrees), and a band
    containing the goal configuration's elbow is never proven."""
    q = np.array([0.2, 0.5, 0.0, -0.5, 0.0, 1.2, 0.785])
    x = panda_points(q[None])[0]
    band = (-2.6, -2.2)
    e = locked_unreachable(PANDA, 3, -2.4, x, 3.0, {3: band})
    assert e is not None
    d, _ = nearest(x, *box(ranges={3: band}))
    assert 0 < e.bound <= d + 1e-9
    for v in np.linspace(*band, 5):  # every value of the band: a plain lock agrees
        assert nearest(x, *box({3: float(v)}), samples=5000, restarts=4)[0] >= e.bound - 1e-9
    assert locked_unreachable(PANDA, 3, -0.5, x, 1.0, {3: (-0.7, -0.3)}) is None


def test_bad_ranges_prove_nothing():
    x = panda_points(np.zeros((1, 7)) + 0.3)[0]
    assert locked_unreachable(PANDA, 3, -2.4, x, 0.5, {3: (-3.5, -2.0)}) is None  # outside the limits
    assert locked_unreachable(PANDA, 3, -2.4, x, 0.5, {3: (-2.0, -2.4)}) is None  # empty


# ------------------------------------------------------------------ splits, in generated cells
#: (cell, seed, goal, the plan's time limit [s]); wall 0/1's cut lies in a gap of the shoulder's
#: sample values 0.017 rad wide, where the goal stays about 1 mm out of reach: its proof takes
#: 5 million boxes (about 17 s here), so the plan needs more than the default budget (its cut is
#: given 35 % of 90 % of the limit: 47 s, room for a slower machine)
CASES = [("table", 0, 0, 30.0), ("shelf", 0, 0, 30.0), ("bin", 0, 1, 30.0), ("wall", 0, 1, 150.0)]


@pytest.mark.slow
@pytest.mark.parametrize("kind,seed,goal,limit", CASES)
def test_split_of_a_pick_problem_is_true(kind, seed, goal, limit):
    """The plan answers necessary_condition_failed by a split; independently: (1) no configuration
    with joint i at the cut reaches the goal (least squares at least the certified bound away);
    (2) each side joint locked at its start value does not reach it on the other side of the cut;
    (3) it does on its own side (both parts exist: the failure is not an artefact of an empty
    side), so the two hyperplanes meet the goal manifold only on parts that no path on it joins."""
    from unittest import mock

    from ftplan.solver.planning import redundant

    cell = generate_cell(PANDA, kind, seed=seed, goals=2)
    x = np.asarray(cell.goals[goal], float)
    q_s = np.asarray(cell.start_configuration, float)
    splits = []

    def kept(*args, **kwargs):  # the plan's own split, kept for the checks
        splits.append(split_goal(*args, **kwargs))
        return splits[-1]

    with mock.patch.object(redundant, "split_goal", kept):
        p = plan(PANDA, None, x, cell.scene, PlanOptions(method="surface", time_limit_s=limit), start_configuration=q_s)
    assert p.status == "necessary_condition_failed", p.reason
    assert "cuts it in two" in p.reason and sorted(f.reason for f in p.diagnosis.failed_joints) == ["other_segment"] * 2
    got = splits[-1]
    assert got is not None
    i, c = got.joint, got.cut
    m = re.search(r"has joint (\d+) \(panda_joint\d+\) at (-?[0-9.e+-]+) rad", p.reason)
    assert m and int(m.group(1)) == i and float(m.group(2)) == pytest.approx(c, abs=1e-5), p.reason
    # (1) the cut
    d, _ = nearest(x, *box({i: c}))
    assert 0 < got.cut_proof.bound <= d + 1e-9
    lo_i, hi_i = float(PANDA.lower[i]), float(PANDA.upper[i])
    for k, side, proof, own, other in ((got.low, "low", got.low_proof, (lo_i, c), (c, hi_i)),
                                       (got.high, "high", got.high_proof, (c, hi_i), (lo_i, c))):
        if k == i:
            assert (q_s[i] < c) == (side == "low")
            reach, _ = nearest(x, *box({i: float(q_s[i])}))
        else:
            # (2) the other side is out of reach
            d, _ = nearest(x, *box({k: float(q_s[k])}, {i: other}))
            assert proof is not None and 0 < proof.bound <= d + 1e-9
            reach, _ = nearest(x, *box({k: float(q_s[k])}, {i: own}))
        assert reach < 1e-6, (k, side, reach)  # (3) its own side is reached


def test_gaps_rank_by_the_spacing_around_them():
    """A narrow gap among densely spread samples comes before a wider one among sparse samples,
    and a gap without goal configurations on both sides, or below the smallest width, is never
    tried: the ranking against the spacings computed here by hand."""
    from types import SimpleNamespace

    from ftplan.solver.planning import split

    dense = np.concatenate([np.linspace(-0.5, -0.01, 491), np.linspace(0.01, 0.5, 491)])  # 0.001 apart, gap 0.02
    sparse = np.concatenate([np.linspace(-1.5, -0.6, 31), np.linspace(-0.4, 1.4, 61)])  # 0.03 apart, gap 0.2
    n = max(len(dense), len(sparse))
    Q = np.zeros((n, 3))
    Q[:, 0] = np.resize(dense, n)
    Q[:, 1] = np.resize(sparse, n)
    Q[:, 2] = np.resize(np.linspace(-1.0, 1.0, 400), n)  # no gap at all
    G = np.array([[-0.3, -1.0, 0.0], [0.3, 1.0, 0.5]])
    robot = SimpleNamespace(n=3, continuous=np.zeros(3, bool))
    got = split._gaps(robot, Q, G)
    # relative widths 0.02 / 0.001 = 20, 0.2 / 0.03 = 6.7, then the sparse samples' own spacings
    # of 0.03 (relative width 1): by width alone the first two would swap
    assert len(got) == split.MAX_GAPS
    assert [(i, round(a, 6), round(b, 6)) for _, i, a, b in got[:2]] == [(0, -0.01, 0.01), (1, -0.6, -0.4)]
    assert got[0][0] == pytest.approx(0.02) and got[1][0] == pytest.approx(0.2)
    assert all(i == 1 and w == pytest.approx(0.03) for w, i, _, _ in got[2:])
    G_one_side = np.array([[0.3, 1.45, 0.0], [0.3, 1.45, 0.5]])  # every gap has them on one side
    assert split._gaps(robot, Q, G_one_side) == []
    fine = np.tile(Q[:, 2:], (1, 3))  # every joint 0.005 apart: goal configurations on both sides, no gap of 0.01
    assert split.MIN_GAP_RAD == pytest.approx(0.01) and split._gaps(robot, fine, G) == []


def test_a_split_with_more_time_gives_its_proofs_more():
    """The proofs' budgets: 3.5 s per cut and 2 s per side of a 10 s attempt when the plan has less
    left, and the same shares of 90 % of what the plan has left when that is more."""
    from unittest import mock

    from ftplan.solver.planning import split

    cell = generate_cell(PANDA, "table", seed=0, goals=2)
    x = np.asarray(cell.goals[0], float)
    q_s = np.asarray(cell.start_configuration, float)
    configs = _configs(cell, x, q_s)
    for left, cut, side in ((5.0, 3.5, 2.0), (100.0, 31.5, 18.0)):
        asked: list[tuple[bool, float]] = []

        def record(robot, j, v, goal, budget, ranges=None, asked=asked):
            asked.append((bool(ranges), budget))
            return None if ranges else object()  # every cut "proven", no side: every gap is tried

        with mock.patch.object(split, "locked_unreachable", record):
            assert split_goal(PANDA, q_s, x, configs, time.perf_counter() + left) is None
        cuts = [b for r, b in asked if not r]
        sides = [b for r, b in asked if r]
        assert cuts and sides
        assert cuts[0] == pytest.approx(min(cut, left), rel=0.02)
        assert sides[0] == pytest.approx(side, rel=0.02)


def _configs(cell, x, q_s):
    """The planner's goal configurations for q_s (one per joint), as the split's input."""
    from ftplan.solver.kinematics.model import kinematics
    from ftplan.solver.planning import redundant
    from ftplan.solver.planning.common import Environment
    from ftplan.solver.planning.goal_curve import goal_configurations

    env = Environment(PANDA, cell.scene)
    xp = kinematics(PANDA).target_param(x)
    gc = goal_configurations(PANDA, q_s, xp, env, redundant._goal_samples(PANDA, x, env))
    assert not gc.missing
    return gc.configs


@pytest.mark.slow
def test_a_split_out_of_time_says_so_and_one_refuted_does_not():
    """A plan whose split proofs all run out of their time answers no_failure_surface and says that
    a longer time limit may decide, naming the first cut tried; one whose cuts are all refuted (the
    goal found reached at once) says nothing of the kind."""
    from unittest import mock

    from ftplan.solver.planning import split

    cell = generate_cell(PANDA, "table", seed=0, goals=2)
    x = np.asarray(cell.goals[0], float)
    q_s = np.asarray(cell.start_configuration, float)
    cuts = []

    def out_of_time(robot, j, v, goal, budget, ranges=None):
        cuts.append((j, v))
        time.sleep(budget)
        return None

    def refuted(robot, j, v, goal, budget, ranges=None):
        return None

    with mock.patch.object(split, "locked_unreachable", out_of_time):
        p = plan(PANDA, None, x, cell.scene, PlanOptions(method="surface", time_limit_s=4.0), start_configuration=q_s)
    assert p.status == "no_failure_surface"
    j, v = cuts[0]
    assert f"undecided for lack of time: a cut of joint {j} (panda_joint{j + 1}) at {v:.6g} rad was not proven" in p.reason
    assert "a longer time limit may decide" in p.reason
    with mock.patch.object(split, "locked_unreachable", refuted):
        p = plan(PANDA, None, x, cell.scene, PlanOptions(method="surface", time_limit_s=4.0), start_configuration=q_s)
    assert p.status == "no_failure_surface" and "lack of time" not in p.reason
