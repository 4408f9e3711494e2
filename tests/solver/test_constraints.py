"""Critical-task joint constraints (000, Sec. III): intersection of the boxes against the closed
form, witnesses checked by forward kinematics, unreachable points confirmed by brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest
from closed_form import preimage

from ftplan.solver import InvalidInputError, UnreachableTargetError, joint_constraints, preset, rank_task_locations

PI = math.pi


def _fk(q, links=(1.0, 1.0, 1.0)):
    phi = np.cumsum(q, axis=-1)
    return np.stack([(np.asarray(links) * np.cos(phi)).sum(-1), (np.asarray(links) * np.sin(phi)).sum(-1)], -1)


def _cf_samples(x):
    comps, _ = preimage((1.0, 1.0, 1.0), x, n=100001)
    return (np.concatenate(comps) + PI) % (2 * PI) - PI  # planar3's joints are limited to [-pi, pi]


@pytest.mark.slow
def test_intersection_equals_closed_form_ranges():
    """Three points whose closed-form ranges are single intervals per joint: the constraints are
    the per-joint intersection of those ranges."""
    robot = preset("planar3")
    pts = [(1.2, 0.3), (1.0, 0.8), (1.4, -0.6)]
    jc = joint_constraints(robot, np.array(pts))
    lo = np.max([_cf_samples(p).min(0) for p in pts], axis=0)
    hi = np.min([_cf_samples(p).max(0) for p in pts], axis=0)
    # joints 2 and 3 have one interval per point here; joint 1 may wrap, check 2 and 3
    np.testing.assert_allclose(jc.constraints[1:, 0], lo[1:], atol=1e-4)
    np.testing.assert_allclose(jc.constraints[1:, 1], hi[1:], atol=1e-4)
    assert jc.feasible
    for x, w, mg in zip(pts, jc.witnesses, jc.margins):
        assert np.linalg.norm(_fk(w) - x) < 1e-8
        assert np.all(w >= jc.constraints[:, 0] - 1e-9) and np.all(w <= jc.constraints[:, 1] + 1e-9)
        assert mg == pytest.approx(np.min(np.minimum(w - jc.constraints[:, 0], jc.constraints[:, 1] - w)), abs=1e-9)


@pytest.mark.slow
def test_failure_guarantee_by_brute_force():
    """The meaning of the constraints: for every joint i and every value v inside the constraint
    of joint i, every critical point has a closed-form configuration with theta_i = v."""
    robot = preset("planar3")
    pts = [(1.2, 0.3), (1.0, 0.8), (0.9, -0.6)]
    jc = joint_constraints(robot, np.array(pts))
    assert jc.feasible
    for x in pts:
        cf = _cf_samples(x)
        for i in range(3):
            lo, hi = jc.constraints[i]
            for v in np.linspace(lo, hi, 200):
                vv = (v + PI) % (2 * PI) - PI
                gap = np.min(np.abs((cf[:, i] - vv + PI) % (2 * PI) - PI))
                assert gap < 1e-3, (x, i, v)


@pytest.mark.slow
def test_unreachable_points_confirmed_by_brute_force():
    """Random pairs of planar3 points: whenever the solver names a point unreachable inside the
    constraints, no dense closed-form configuration of it lies inside; whenever it gives a witness,
    the witness is checked by forward kinematics."""
    robot = preset("planar3")
    rng = np.random.default_rng(11)
    seen_infeasible = seen_feasible = 0
    for _ in range(12):
        pts = []
        while len(pts) < 2:
            r, a = rng.uniform(0.2, 2.8), rng.uniform(-PI, PI)
            pts.append((r * math.cos(a), r * math.sin(a)))
        jc = joint_constraints(robot, np.array(pts))
        if jc.constraints is None:
            seen_infeasible += 1
            continue
        box = jc.constraints
        for k, x in enumerate(pts):
            cf = _cf_samples(x)
            inside = np.all((cf >= box[:, 0] - 1e-6) & (cf <= box[:, 1] + 1e-6), axis=1)
            if k in jc.unreachable:
                seen_infeasible += 1
                assert not inside.any()
            else:
                seen_feasible += 1
                w = jc.witnesses[k]
                assert np.linalg.norm(_fk(w) - x) < 1e-8
                assert np.all(w >= box[:, 0] - 1e-9) and np.all(w <= box[:, 1] + 1e-9)
    assert seen_infeasible and seen_feasible


def test_disjoint_boxes_name_the_joints():
    robot = preset("planar3")
    jc = joint_constraints(robot, np.array([(2.9, 0.0), (0.2, 0.1)]))  # stretched vs folded
    assert not jc.feasible and jc.constraints is None
    assert jc.unreachable == [0, 1]
    assert "joint" in jc.reason


@pytest.mark.slow
def test_puma_two_points():
    robot = preset("puma560")
    from ftplan.solver import kinematics

    kin = kinematics(robot)
    pts = np.array([(0.4, 0.2, 0.3), (0.45, 0.1, 0.25)])
    jc = joint_constraints(robot, pts)
    assert jc.feasible
    for x, w in zip(pts, jc.witnesses):
        assert np.linalg.norm(np.asarray(kin.tip(w)).ravel() - x) < 1e-8
        assert np.all(w >= jc.constraints[:, 0] - 1e-9) and np.all(w <= jc.constraints[:, 1] + 1e-9)


def test_ranking_by_failure_tolerance():
    robot = preset("planar3")
    cands = np.array([(2.8, 0.0), (1.0, 0.05), (2.0, 0.0)])
    ranked = rank_task_locations(robot, cands)
    assert [r[0] for r in ranked] == [1, 2, 0]


def test_errors():
    robot = preset("planar3")
    with pytest.raises(UnreachableTargetError, match="task point 1"):
        joint_constraints(robot, np.array([(1.0, 0.0), (5.0, 0.0)]))
    with pytest.raises(InvalidInputError):
        joint_constraints(robot, np.array([(1.0, 0.0, 0.0)]))
