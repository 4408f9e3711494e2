"""k_fm (000, eq. (5)) against an independent SVD, its bounds for r = 1, its zeros on the reach
boundary, and its optimum on the unit circle of planar3 (000, Sec. II)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftplan.solver import failure_tolerance, manifold_boxes, preset, self_motion
from ftplan.solver.constraints import coverage


def planar_jacobian(links, q):
    phi = np.cumsum(q)
    J = np.zeros((2, len(q)))
    for i in range(len(q)):
        J[0, i] = -sum(links[k] * math.sin(phi[k]) for k in range(i, len(q)))
        J[1, i] = sum(links[k] * math.cos(phi[k]) for k in range(i, len(q)))
    return J


def kfm_reference(links, q):
    J = planar_jacobian(links, q)
    vals = [np.linalg.svd(np.delete(J, f, axis=1), compute_uv=False)[-1] for f in range(len(q))]
    return min(vals), vals


def test_against_independent_svd():
    robot = preset("planar3-100")
    rng = np.random.default_rng(3)
    Q = rng.uniform(-np.pi, np.pi, (200, 3))
    ft = failure_tolerance(robot, Q)
    for q, k, per, w in zip(Q, ft.k_fm, ft.per_joint, ft.worst_joint):
        ref, vals = kfm_reference((100, 100, 100), q)
        assert k == pytest.approx(ref, rel=1e-9, abs=1e-9)
        np.testing.assert_allclose(per, vals, rtol=1e-9, atol=1e-9)
        assert w == int(np.argmin(vals))


def test_exact_singularity_is_zero():
    # theta = (0.5, -1, 2): locking joint 2 leaves links whose sines cancel: exactly singular
    ft = failure_tolerance(preset("planar3-100"), np.array([[0.5, -1.0, 2.0]]))
    assert ft.k_fm[0] < 1e-9


def test_zero_on_the_reach_boundary():
    robot = preset("planar3-100")
    Q = np.array([[a, 0.0, 0.0] for a in np.linspace(-3, 3, 13)])  # stretched: |x| = 300
    assert np.all(failure_tolerance(robot, Q).k_fm < 1e-9)
    # near the boundary the best k_fm over the manifold goes to zero
    sm = self_motion(robot, np.array([299.9, 0.0]))
    assert failure_tolerance(robot, sm.components[0].samples).k_fm.max() < 0.05 * 100


@pytest.mark.slow
@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-math.pi, math.pi), min_size=3, max_size=3))
def test_one_redundancy_interlacing(q):
    """|n_f| sigma_m(J) <= sigma_m(fJ) <= sigma_m(J), n the unit null vector (r = 1)."""
    robot = preset("planar3")
    q = np.array(q)
    J = planar_jacobian((1, 1, 1), q)
    s = np.linalg.svd(J, compute_uv=False)[-1]
    nvec = np.linalg.svd(J)[2][-1]
    per = failure_tolerance(robot, q[None, :]).per_joint[0]
    for f in range(3):
        assert per[f] <= s + 1e-9
        assert per[f] >= abs(nvec[f]) * s - 1e-9


@pytest.mark.slow
def test_unit_circle_is_globally_failure_tolerant():
    """000, Sec. II: on the circle of radius 1 the self-motion manifold of planar3 spans every
    joint's full range, and k_fm reaches its best value over the whole workspace there."""
    robot = preset("planar3")
    u = np.array([math.cos(0.7), math.sin(0.7)])
    # Exactly on the circle the pre-image is singular (the elbow branches cross the circle
    # {theta2 = pi}, which lies on planar3's limit face); approaching it from inside, the
    # coverage of every joint tends to the full range.
    widths = []
    for rho in (0.99, 0.999, 0.9999):
        sm_in = self_motion(robot, rho * u)
        widths.append([sum(hi - lo for lo, hi in p) for p in coverage(robot, manifold_boxes(robot, sm_in))])
    widths = np.array(widths)
    assert np.all(np.diff(widths, axis=0) >= -1e-9)
    assert np.all(widths[-1] > 2 * math.pi - 0.05)
    sm = self_motion(robot, u)
    best_on_circle = max(failure_tolerance(robot, c.samples).k_fm.max() for c in sm.components)
    # brute force over the whole configuration space
    rng = np.random.default_rng(0)
    Q = rng.uniform(-np.pi, np.pi, (400_000, 3))
    ft = failure_tolerance(robot, Q)
    k_best = ft.k_fm.max()
    assert best_on_circle >= k_best - 1e-3
    # and the configurations that attain it place the tip on that circle
    top = Q[np.argsort(-ft.k_fm)[:10]]
    phi = np.cumsum(top, axis=1)
    radius = np.hypot(np.cos(phi).sum(1), np.sin(phi).sum(1))
    np.testing.assert_allclose(radius, 1.0, atol=0.1)
    # other radii do worse
    for rho in (0.4, 1.6, 2.4):
        sm2 = self_motion(robot, np.array([rho, 0.0]))
        assert max(failure_tolerance(robot, c.samples).k_fm.max() for c in sm2.components) < best_on_circle - 1e-3


def test_workspace_map_peaks_near_unit_radius():
    from ftplan.solver import workspace_map

    robot = preset("planar3")
    wm = workspace_map(robot, (0.1, 2.9), (0.0, 0.0), nx=15, ny=1)
    k = wm.best_k_fm[0]
    assert np.isfinite(k).all()
    assert abs(wm.xs[int(np.nanargmax(k))] - 1.0) < 0.21
    size = wm.box_size[0]
    assert np.nanargmin(size) == len(size) - 1  # smallest box nearest the boundary
