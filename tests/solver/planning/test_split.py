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
CASES = [("table", 0, 0), ("shelf", 0, 0), ("bin", 0, 1)]


@pytest.mark.slow
@pytest.mark.parametrize("kind,seed,goal", CASES)
def test_split_of_a_pick_problem_is_true(kind, seed, goal):
    """The plan answers necessary_condition_failed by a split; independently: (1) no configuration
    with joint i at the cut reaches the goal (least squares at least the certified bound away);
    (2) each side joint locked at its start value does not reach it on the other side of the cut;
    (3) it does on its own side (both parts exist: the failure is not an artefact of an empty
    side), so the two hyperplanes meet the goal manifold only on parts that no path on it joins."""
    cell = generate_cell(PANDA, kind, seed=seed, goals=2)
    x = np.asarray(cell.goals[goal], float)
    q_s = np.asarray(cell.start_configuration, float)
    p = plan(PANDA, None, x, cell.scene, PlanOptions(method="surface", time_limit_s=30.0), start_configuration=q_s)
    assert p.status == "necessary_condition_failed", p.reason
    assert "cuts it in two" in p.reason and sorted(f.reason for f in p.diagnosis.failed_joints) == ["other_segment"] * 2
    got = split_goal(PANDA, q_s, x, _configs(cell, x, q_s), time.perf_counter() + 30)
    assert got is not None
    i, c = got.joint, got.cut
    # the plan's own cut (its budgets may pick another cut than this second search on a loaded
    # machine): no configuration with that joint at that value comes near the goal either
    m = re.search(r"has joint (\d+) \(panda_joint\d+\) at (-?[0-9.e+-]+) rad", p.reason)
    assert m, p.reason
    assert nearest(x, *box({int(m.group(1)): float(m.group(2))}))[0] > 1e-6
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
