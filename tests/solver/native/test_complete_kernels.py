"""The compiled loops of the complete method (ftplan.solver.native.grid) against the numpy
computations they replace: occupancy the same cells (a cell may differ only where its clearance is
within rounding of its margin, and none does here), the failure slices and the search's
connectivity test against scipy labellings (themselves checked against a brute-force flood fill in
test_complete.py), whole plans with the same statuses, reasons, statistics and cells on both paths
(their paths within 1e-12 rad), and the breadth-first search against an independent one (integer
work: the same arrays)."""

from __future__ import annotations

import os
import shutil
from collections import deque

import numpy as np
import pytest

from ftplan.solver import planar_robot, preset
from ftplan.solver.geometry.arm import Obstacles
from ftplan.solver.native import grid as grid_kernel
from ftplan.solver.planning.complete import plan_complete
from ftplan.solver.planning.grid import _offsets, _seg_clear, bfs, label, link_margins, make_grid, occupancy
from ftplan.study import draw_scenario

needs_cc = pytest.mark.skipif(
    shutil.which(os.environ.get("CC", "cc")) is None, reason="no C compiler: only the numpy path exists here"
)
ROBOT = preset("planar3-100")


@pytest.fixture
def kernels(tmp_path, monkeypatch):
    """Compiled loops in a fresh cache; ``pure()`` switches them off (the numpy paths run)."""
    monkeypatch.setenv("FTPLAN_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("FTPLAN_NO_CODEGEN", raising=False)
    assert grid_kernel.available()

    class Switch:
        @staticmethod
        def pure(on: bool = True) -> None:
            if on:
                monkeypatch.setenv("FTPLAN_NO_CODEGEN", "1")
            else:
                monkeypatch.delenv("FTPLAN_NO_CODEGEN", raising=False)

    return Switch


def _margin_gap(robot, grid, obs, margin, cells: np.ndarray) -> np.ndarray:
    """Per cell (k, 3): the smallest ``|clearance of link i - margin of link i|`` at the cell's
    centre over the three links (numpy, written apart from occupancy's separable evaluation)."""
    L = np.linalg.norm(np.diff(robot.joint_points(np.zeros((1, 3)))[0], axis=0), axis=1)
    rho = np.zeros(3) if robot.segment_radii() is None else np.asarray(robot.segment_radii(), float)
    t = np.stack([grid.lo[i] + (cells[:, i] + 0.5) * grid.h[i] for i in range(3)], axis=1)
    phi = np.cumsum(t, axis=1)
    pts = np.concatenate([np.zeros((len(t), 1, 2)), np.cumsum(L[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=2), axis=1)], axis=1)
    if isinstance(margin, tuple):
        ms = np.stack([np.full(len(t), float(margin[0])), np.asarray(margin[1])[cells[:, 1]], np.asarray(margin[2])[cells[:, 1]]], axis=1)
    else:
        ms = np.full((len(t), 3), float(margin))
    gap = np.full(len(t), np.inf)
    for k in range(3):
        a, b = pts[:, k, None, :], pts[:, k + 1, None, :]
        d = _seg_clear(a[..., 0], a[..., 1], b[..., 0], b[..., 1], obs.centers[None, :, 0], obs.centers[None, :, 1]) - obs.radii - rho[k]
        gap = np.minimum(gap, np.abs(d.min(axis=1) - ms[:, k]))
    return gap


@pytest.mark.slow
@needs_cc
def test_occupancy_compiled_equals_numpy(kernels):
    # the same cells; a cell whose clearance is within rounding (1e-9 of lengths of order 100, the
    # cone boundaries of link 3 going through arcsin) of its margin may differ, rarely
    rng = np.random.default_rng(21)
    box = planar_robot([1, 1, 1], joint_limits=[(-2.5, 2.5), (-2.8, 2.8), (-3.0, 3.0)])
    for robot, scale, res in ((ROBOT, 1.0, 2.0), (ROBOT, 1.0, 5.0), (box, 100.0, 3.0)):
        grid = make_grid(robot, res)
        lm = link_margins(robot, grid)
        for n_obs in (1, 7, 20, 40):
            _, _, c, r = draw_scenario(rng, n_obs)
            obs = Obstacles(c.reshape(-1, 2) / scale, r / scale)
            for m in (lm, float(lm[2].max()), (-0.5 * lm[0], -0.5 * lm[1], -0.5 * lm[2]), 0.0):
                kernels.pure(False)
                fast = occupancy(robot, grid, obs, m)
                kernels.pure()
                slow = occupancy(robot, grid, obs, m)
                assert fast.shape == slow.shape
                differ = np.argwhere(fast != slow)
                assert len(differ) <= 1e-4 * fast.size
                assert np.all(_margin_gap(robot, grid, obs, m, differ) <= 1e-9 * (1.0 + 100.0 / scale))


def _transversals(rng, free, j, count):
    """Random cell sets of single layers of joint j: small blobs around free cells (often one
    component) and random scatters (often not)."""
    shape = free.shape
    others = [a for a in range(3) if a != j]
    cells, layers = [], []
    ones = np.argwhere(free)
    for t in range(count):
        if t % 3 and len(ones):
            c0 = ones[rng.integers(len(ones))]
            k = rng.integers(1, 5)
            cs = np.repeat(c0[None], k, axis=0)
            for a in others:
                cs[:, a] = np.mod(cs[:, a] + rng.integers(-1, 2, k), shape[a])
        else:
            k = int(rng.integers(1, 4))
            cs = np.stack([rng.integers(0, n, k) for n in shape], axis=1)
            cs[:, j] = cs[0, j]
        cells.append(cs)
        layers.append(int(cs[0, j]))
    return cells, layers


def _slices_by_labels(free, wrap, j, cells):
    comp = label(free, wrap, tuple(a for a in range(3) if a != j))
    ok = np.zeros(len(cells), bool)
    lut = np.zeros(int(comp.max()) + 1, bool)
    for t, cs in enumerate(cells):
        c = comp[tuple(cs.T)]
        if np.all(c > 0) and np.all(c == c[0]):
            ok[t] = True
            lut[c[0]] = True
    lut[0] = False
    return lut[comp], ok


@needs_cc
def test_slice_reach_equals_labelling(kernels):
    rng = np.random.default_rng(5)
    for _trial in range(40):
        shape = tuple(int(n) for n in rng.integers(3, 14, 3))
        free = rng.random(shape) < rng.uniform(0.2, 0.8)
        wrap = rng.random(3) < 0.6
        work = grid_kernel.SliceReach(free, wrap)
        F = free.copy()
        expect = free.copy()
        for j in range(3):
            cells, layers = _transversals(rng, free, j, int(rng.integers(0, 12)))
            ok = grid_kernel.slice_reach(work, F, j, cells, layers)
            reach, ok_ref = _slices_by_labels(free, wrap, j, cells)
            expect &= reach
            assert ok is not None and np.array_equal(ok, ok_ref)
            assert np.array_equal(F, expect)


@needs_cc
def test_reach_3d_equals_labelling(kernels):
    rng = np.random.default_rng(6)
    for _trial in range(40):
        shape = tuple(int(n) for n in rng.integers(3, 14, 3))
        F = rng.random(shape) < rng.uniform(0.1, 0.5)
        wrap = rng.random(3) < 0.6
        if not F.any():
            continue
        ones = np.argwhere(F)
        seeds = ones[rng.integers(0, len(ones), 3)]
        query = ones[rng.integers(0, len(ones), 20)]
        lab = label(F, wrap, (0, 1, 2))
        expect = np.isin(lab[tuple(query.T)], lab[tuple(seeds.T)])
        got = grid_kernel.reach_3d(F, wrap, seeds, query)
        assert got is not None and np.array_equal(got, expect)


@pytest.mark.slow
@needs_cc
def test_plans_identical_on_both_paths(kernels):
    # statuses, reasons, statistics and the grid's cells alike; the paths (cell centres and their
    # shortcuts, the same few operations on both paths) within 1e-12 rad
    rng = np.random.default_rng(8)
    seen = set()
    for k in range(8):
        xs, g, c, r = draw_scenario(rng, (4, 12, 20, 20)[k % 4])
        obs = Obstacles(c.reshape(-1, 2), r)
        kernels.pure(False)
        a = plan_complete(ROBOT, xs, g, obs, resolution_deg=3.0)
        kernels.pure()
        b = plan_complete(ROBOT, xs, g, obs, resolution_deg=3.0)
        seen.add(a.status)
        assert (a.status, a.reason, repr(a.stats)) == (b.status, b.reason, repr(b.stats))
        assert a.path.shape == b.path.shape
        np.testing.assert_allclose(a.path, b.path, rtol=0, atol=1e-12)
        if a.complete is not None:
            assert np.array_equal(a.complete.free, b.complete.free) and np.array_equal(a.complete.F, b.complete.F)
            assert len(a.complete.transversals) == len(b.complete.transversals)
            for x, y in zip(a.complete.transversals, b.complete.transversals):
                assert (x.joint, x.layer) == (y.joint, y.layer) and np.array_equal(x.cells, y.cells)
    assert "guaranteed" in seen


def _distances(mask, wrap, src):
    """Independent breadth-first distances (steps over the 3^d - 1 neighbours, wrap-aware)."""
    dist = np.full(mask.shape, -1)
    dq = deque()
    for s in map(tuple, src):
        if mask[s] and dist[s] < 0:
            dist[s] = 0
            dq.append(s)
    offs = _offsets(mask.ndim)
    while dq:
        c = dq.popleft()
        for o in offs:
            y = np.array(c) + o
            y = np.where(wrap, np.mod(y, mask.shape), y)
            if np.any((y < 0) | (y >= mask.shape)):
                continue
            y = tuple(int(v) for v in y)
            if mask[y] and dist[y] < 0:
                dist[y] = dist[c] + 1
                dq.append(y)
    return dist


@needs_cc
def test_bfs_compiled_equals_numpy(kernels):
    rng = np.random.default_rng(13)
    for _trial in range(80):
        shape = tuple(int(n) for n in rng.integers(2, 25, rng.integers(1, 4)))
        mask = rng.random(shape) < rng.uniform(0.3, 0.9)
        wrap = rng.random(len(shape)) < 0.5
        src = np.stack([rng.integers(0, n, 5) for n in shape], axis=1)
        targets = rng.random(shape) < rng.uniform(0.002, 0.05)
        kernels.pure(False)
        fast = bfs(mask, wrap, src, targets)
        kernels.pure()
        slow = bfs(mask, wrap, src, targets)
        assert (fast is None) == (slow is None)
        assert fast is None or (fast.dtype == slow.dtype and np.array_equal(fast, slow))


@pytest.mark.slow
def test_bfs_gives_a_shortest_path():
    rng = np.random.default_rng(12)
    found = 0
    for _trial in range(60):
        shape = tuple(int(n) for n in rng.integers(3, 12, rng.integers(2, 4)))
        mask = rng.random(shape) < rng.uniform(0.3, 0.9)
        wrap = rng.random(len(shape)) < 0.5
        src = np.stack([rng.integers(0, n, 4) for n in shape], axis=1)
        targets = rng.random(shape) < 0.03
        path = bfs(mask, wrap, src, targets)
        dist = _distances(mask, wrap, src)
        reachable = (dist >= 0) & targets & mask
        if not reachable.any():
            assert path is None
            continue
        found += 1
        assert path is not None
        assert len(path) - 1 == dist[reachable].min()
        assert any(np.array_equal(path[0], s) for s in src) and targets[tuple(path[-1])]
        assert all(mask[tuple(p)] for p in path)
        step = np.diff(path, axis=0)
        step = np.where(wrap, (step + 1) % np.array(shape) - 1, step)
        assert np.all(np.abs(step) <= 1) and np.all(np.any(step != 0, axis=1))
    assert found > 20
