"""The pruned self-collision clearance equals the brute-force minimum over all pairs: bit for bit on
the numpy path (the pruning drops only pairs that cannot hold the minimum, and every value kept is
computed as the brute force computes it), within ``two_paths.LENGTH_TOL`` on the compiled path
(which sums its dot products in its own order), and the closed form on simple cases."""

from __future__ import annotations

import numpy as np
import pytest
from pair_distances import brute_force
from two_paths import assert_close, assert_same_decisions

from ftplan.solver import preset
from ftplan.solver.geometry.obstacles import Scene
from ftplan.solver.geometry.self_distance import min_pair_clearance
from ftplan.solver.planning.common import Environment


@pytest.fixture(scope="module")
def panda_env():
    robot = preset("panda")
    return robot, Environment(robot, Scene([], dim=3))


@pytest.fixture(params=["pure", "compiled"])
def path(request, tmp_path, monkeypatch):
    """The path under test; ``same(got, want)`` the comparison with the numpy brute force that holds
    on it (bit for bit on the numpy path, within the tolerance with the same signs on the compiled one)."""
    monkeypatch.setenv("FTPLAN_CACHE_DIR", str(tmp_path))
    if request.param == "pure":
        monkeypatch.setenv("FTPLAN_NO_CODEGEN", "1")

        def same(got, want, scale=1.0):
            assert np.array_equal(got.view(np.int64), want.view(np.int64))
    else:
        monkeypatch.delenv("FTPLAN_NO_CODEGEN", raising=False)

        def same(got, want, scale=1.0):
            assert_close(got, want, scale=scale)
            assert_same_decisions(got, want, scale=scale)
    return same


def test_panda_random_configurations_exact(panda_env, path):
    robot, env = panda_env
    rng = np.random.default_rng(3)
    th = rng.uniform(robot.lower, robot.upper, (3000, robot.n))
    th[:1000] = np.clip(th[:1000] * 0.2, robot.lower, robot.upper)  # folded poses: many near and colliding pairs
    seg = robot.collision_segments(th)
    fast = env.self_clearance(seg)
    want = brute_force(seg, env.pairs, env.radius)
    path(fast, want)
    assert np.any(want < 0) and np.any(want > 0)


def test_tight_bounds_and_ties_exact(path):
    """Collinear segments (the midpoint bound is then the distance itself), equal copies (ties),
    points (spheres) and crossing segments, over several scales."""
    rng = np.random.default_rng(5)
    K, E = 500, 12
    for scale in (1e-3, 1.0, 1e4):
        start = rng.uniform(-1, 1, (K, E, 1)) * scale
        length = rng.uniform(0, 0.5, (K, E, 1)) * scale
        u = np.array([0.6, 0.0, 0.8])
        seg = np.stack([start * u, (start + length) * u], axis=2)  # (K, E, 2, 3) on one line
        seg[:, 3] = seg[:, 2]  # a tie
        seg[:, 4, 1] = seg[:, 4, 0]  # a point
        seg[:, 5:8] = rng.uniform(-1, 1, (K, 3, 2, 3)) * scale
        pairs = np.array([(i, j) for i in range(E) for j in range(i + 1, E)])
        radius = rng.uniform(0, 0.1, E) * scale
        fast = min_pair_clearance(seg, pairs, radius)
        path(fast, brute_force(seg, pairs, radius), scale=scale)


def test_closed_form_and_edge_cases(path):
    # two parallel unit segments 2 apart with radii 0.25 and 0.5, and a point 5 away
    seg = np.array([[[[0, 0, 0], [1, 0, 0]], [[0, 2, 0], [1, 2, 0]], [[0, 7, 0], [0, 7, 0]]]], dtype=float)
    radius = np.array([0.25, 0.5, 0.0])
    assert min_pair_clearance(seg, np.array([[0, 1], [1, 2]]), radius)[0] == 1.25
    assert min_pair_clearance(seg, np.array([[0, 2]]), radius)[0] == 7.0 - 0.25
    assert np.all(np.isposinf(min_pair_clearance(seg, np.zeros((0, 2), dtype=np.int64), radius)))
    bad = seg.copy()
    bad[0, 2, 0, 0] = np.nan
    assert np.isnan(min_pair_clearance(bad, np.array([[0, 1], [0, 2]]), radius)[0])
    assert min_pair_clearance(seg[:0], np.array([[0, 1]]), radius).shape == (0,)
