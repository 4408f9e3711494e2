"""Bounding boxes (NLP extrema) against dense sampling of the closed form, the PUMA's spiral
extremes, and interval arithmetic on hand-made cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from closed_form import preimage

from ftplan.solver import kinematics, manifold_boxes, preset, self_motion
from ftplan.solver.manifolds.bounds import as_arcs, contains, intersect, union

PI = math.pi


def _wrap(a):
    return (a + PI) % (2 * PI) - PI


@pytest.mark.slow
@pytest.mark.parametrize("x", [(0.3, 0.1), (0.5, 0.3), (-0.8, 0.9), (1.5, 0.0), (2.0, -1.2), (2.9, 0.1)])
def test_planar3_extrema_match_dense_closed_form(x):
    """planar3 has joints limited to [-pi, pi]: the per-joint hull of all component boxes equals the
    range of the dense closed-form pre-image inside the limits, to 1e-4 rad."""
    robot = preset("planar3")
    sm = self_motion(robot, np.array(x))
    boxes = manifold_boxes(robot, sm)
    comps, _ = preimage((1.0, 1.0, 1.0), x, n=400001)
    cf = _wrap(np.concatenate(comps))
    for i in range(3):
        lo = min(b.bounds[i, 0] for b in boxes)
        hi = max(b.bounds[i, 1] for b in boxes)
        assert lo == pytest.approx(cf[:, i].min(), abs=1e-4)
        assert hi == pytest.approx(cf[:, i].max(), abs=1e-4)
    # the NLP refines: the extremes found are configurations on the manifold
    kin = kinematics(robot)
    for b in boxes:
        for e in b.minima + b.maxima:
            assert np.linalg.norm(np.asarray(kin.residual(e.theta, sm.xp)).ravel()) < 1e-9


@pytest.mark.slow
def test_planar3_100_interior_extremum_is_refined_beyond_samples():
    """An interior extremum (not at a limit) is found between samples: the NLP value is at least
    as extreme as every sample and matches the closed form to 1e-6 rad."""
    robot = preset("planar3-100")
    x = (150.0, 40.0)
    sm = self_motion(robot, np.array(x), step_deg=5.0)  # coarse samples: refinement matters
    (b,) = manifold_boxes(robot, sm)
    comps, _ = preimage((100.0, 100.0, 100.0), x, n=400001)
    cf = comps[0]
    # theta2 is not wrapping for this target: its range is an interval in (-pi, pi)
    assert b.bounds[1, 1] == pytest.approx(cf[:, 1].max(), abs=1e-6)
    assert b.bounds[1, 0] == pytest.approx(cf[:, 1].min(), abs=1e-6)
    samples = sm.components[0].samples
    assert b.bounds[1, 1] >= samples[:, 1].max() - 1e-12
    assert b.bounds[1, 1] - samples[:, 1].max() > 1e-6  # the 5 deg samples miss the true max


@pytest.mark.slow
def test_puma_extrema_on_manifold_and_beyond_spiral():
    robot = preset("puma560")
    kin = kinematics(robot)
    x = np.array([0.45, 0.1, 0.25])
    sm = self_motion(robot, x)
    boxes = manifold_boxes(robot, sm)
    for c, b in zip(sm.components, boxes):
        S = c.samples[c.in_limits]
        for i in range(robot.n):
            mn, mx = b.minima[i], b.maxima[i]
            for e in (mn, mx):
                assert np.linalg.norm(np.asarray(kin.residual(e.theta, sm.xp)).ravel()) < 1e-8
                assert np.all(e.theta >= robot.lower - 1e-9) and np.all(e.theta <= robot.upper + 1e-9)
            assert mn.value <= S[:, i].min() + 1e-12
            assert mx.value >= S[:, i].max() - 1e-12


def test_interval_union_and_intersection_on_the_line():
    u = union([(0.0, 1.0), (0.5, 2.0), (3.0, 4.0)], continuous=False)
    assert u == [(0.0, 2.0), (3.0, 4.0)]
    assert intersect(u, [(1.5, 3.5)]) == [(1.5, 2.0), (3.0, 3.5)]
    assert intersect(u, [(2.5, 2.9)]) == []


def test_interval_arcs_across_pi():
    # the arc from 170 deg to 200 deg (through +-pi) and the arc from -175 deg to -150 deg
    a = union([(math.radians(170), math.radians(200))], continuous=True)
    b = union([(math.radians(-175), math.radians(-150))], continuous=True)
    got = as_arcs(intersect(a, b), True)
    assert len(got) == 1
    assert got[0][0] == pytest.approx(math.radians(-175))
    assert got[0][1] == pytest.approx(math.radians(-160))
    joined = as_arcs(a, True)
    assert joined[0][0] == pytest.approx(math.radians(170)) and joined[0][1] == pytest.approx(math.radians(200))
    assert contains(joined[0], math.radians(-170), True)
    assert not contains(joined[0], math.radians(0), True)
    full = as_arcs(union([(0.0, 2 * PI)], True), True)
    assert full == [(-PI, PI)]
    assert contains(full[0], 123.0, True)
