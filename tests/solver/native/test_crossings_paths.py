"""The two paths of the crossings: ``steps.crossings`` (one level) against ``steps.crossings_many``,
and the compiled loops of :mod:`ftplan.solver.native.crossings` against the numpy path, bit for bit,
on random walks and on the goal arcs of real [ft-path-planning] plans (planar 3R).  Moved unchanged
from ``tests/solver/planning/test_surface_fast.py``, which now checks the surface's steps against independent
computations: these compare two production paths that the docstrings say agree exactly (each value
one correctly rounded operation on the same operands), so the comparison is the claim itself."""

from __future__ import annotations

import numpy as np
import pytest

from ftplan.solver import preset
from ftplan.solver.geometry.arm import Obstacles
from ftplan.solver.planning import PlanOptions, plan, surface
from ftplan.study import draw_scenario


def _captured_node_calls(robot, count_list, seed, per):
    calls = []
    original = surface.node_configs

    def keep(*args):
        calls.append(args)
        return original(*args)

    surface.node_configs = keep
    try:
        rng = np.random.default_rng(seed)
        for count in count_list:
            for _ in range(per):
                xs, g, c, r = draw_scenario(rng, count)
                try:
                    plan(robot, xs, g, Obstacles(c.reshape(-1, 2), r), PlanOptions(method="surface", time_limit_s=60, max_pairs=8))
                except Exception:
                    pass
    finally:
        surface.node_configs = original
    return calls


def test_one_level_crossings_equal_crossings_many():
    """crossings (one level, each lift tested directly) returns what crossings_many returns for
    that level, bit for bit, on the goal arcs of node_configs calls (levels at the start, at sample
    values and near them) and on a limited joint."""
    from ftplan.solver.planning.steps import crossings, crossings_many

    calls = _captured_node_calls(preset("planar3-100"), (0, 10, 20), 5, 3)
    rng = np.random.default_rng(1)
    for robot, arc, theta_s, _w, _xp in calls:
        for i in range(robot.n):
            vals = arc.samples[:, i]
            for level in (theta_s[i], vals[3], np.nextafter(vals[5], 9.0), float(rng.uniform(-7, 7)), vals[0] + 2 * np.pi):
                _, p, k = crossings_many(robot, vals, np.array([level]), i)
                assert crossings(robot, vals, float(level), i) == list(zip(p.tolist(), k.tolist()))
    puma = preset("puma560")
    j = int(np.flatnonzero(~puma.continuous)[0])
    vals = np.linspace(-1.0, 1.0, 41) ** 3
    for level in (0.0, vals[7], 0.3, 2.0):
        _, p, k = crossings_many(puma, vals, np.array([level]), j)
        assert crossings(puma, vals, float(level), j) == list(zip(p.tolist(), k.tolist()))


def _numpy_crossings(monkeypatch, robot, values, levels, i):
    from ftplan.solver.planning.steps import crossings_many

    with monkeypatch.context() as m:
        m.setenv("FTPLAN_NO_CODEGEN", "1")
        return crossings_many(robot, values, levels, i)


def test_compiled_crossings_equal_the_numpy_path(monkeypatch):
    """The C loop of crossings_kernel returns crossings_many's numpy arrays exactly (values and
    dtypes): random walks on a coarse grid (exact zeros, repeated values, several turns) against
    many levels, the goal arcs and start samples of real plans, and a limited joint; skipped
    without a C compiler.  Exact although the C is the other path: each value is one correctly
    rounded operation on the same operands (crossings_kernel's docstring)."""
    from ftplan.solver.native import compiled
    from ftplan.solver.native.crossings import crossings_native
    from ftplan.solver.planning.steps import crossings_many

    if not compiled.enabled() or crossings_native(np.zeros(2), np.zeros(1), True) is None:
        pytest.skip("no compiled code on this machine")
    rng = np.random.default_rng(17)
    robot = preset("planar3-100")
    puma = preset("puma560")
    j = int(np.flatnonzero(~puma.continuous)[0])
    cases = []
    for _ in range(150):
        n = int(rng.integers(1, 80))
        vals = np.round(rng.uniform(-4, 4) / 0.25) * 0.25 + np.cumsum(rng.choice([-0.25, 0.0, 0.25, 0.5], size=n))
        levels = np.concatenate([rng.choice(vals, 5), rng.uniform(-9, 9, int(rng.integers(0, 300))), [vals[0] + 2 * np.pi]])
        cases += [(robot, vals, levels, 0), (puma, vals, levels, j)]
    for robot_, arc, theta_s, _w, _xp in _captured_node_calls(robot, (0, 10, 20), 7, 3):
        starts = theta_s + rng.normal(0, 0.5, (400, robot_.n))
        cases += [(robot_, arc.samples[:, i], starts[:, i], i) for i in range(robot_.n)]
    total = 0
    for robot_, vals, levels, i in cases:
        got = crossings_many(robot_, vals, levels, i)
        want = _numpy_crossings(monkeypatch, robot_, vals, levels, i)
        for x, y in zip(got, want):
            assert x.dtype == y.dtype and np.array_equal(x, y)
        total += len(got[0])
    assert total > 10_000
    # the output buffer grows when there are more events than first guessed
    vals = np.tile([0.0, 1.0], 500)
    got = crossings_many(robot, vals, np.array([0.5]), 0)
    assert len(got[0]) == 999 and all(np.array_equal(x, y) for x, y in zip(got, _numpy_crossings(monkeypatch, robot, vals, np.array([0.5]), 0)))


@pytest.mark.slow
def test_compiled_windows_equal_the_numpy_sweep_and_choice():
    """crossings_kernel.windows_native (the merge, the sweep and the three shortest windows per
    start in C) returns what the numpy path of steps.arc_pairs returns (lexsort, window_sweep,
    _three_shortest_arrays), bit for bit: on the crossings of random walks with 3 and 7 joints
    (exact zeros, repeated positions, open and closed arcs' window caps), and None exactly where two
    distinct windows of a start tie in (length, lo) (positions a rounding apart).  Compared bit for
    bit although the C is the other path: every value is a copy or one correctly rounded operation
    on the same operands (crossings_kernel's docstring), so the arithmetic itself makes them equal."""
    from ftplan.solver.native import compiled
    from ftplan.solver.native.crossings import windows_native
    from ftplan.solver.planning.steps import _sweep, _three_shortest_arrays, crossings_many

    if not compiled.enabled() or windows_native([(np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64))], 1.0) is None:
        pytest.skip("no compiled code on this machine")
    rng = np.random.default_rng(29)
    compared = declined = 0
    for trial in range(300):
        robot = preset("planar3-100") if trial % 2 else preset("panda-dh")
        N = int(rng.integers(2, 120))
        R = int(rng.integers(1, 40))
        found = []
        for i in range(robot.n):
            vals = np.cumsum(rng.choice([-0.25, 0.0, 0.25, 0.5], size=N)) + rng.uniform(-1, 1)
            levels = np.concatenate([rng.choice(vals, R // 2 + 1), rng.uniform(vals.min() - 1, vals.max() + 1, R - R // 2 - 1)])
            found.append(crossings_many(robot, vals, levels[:R], i))  # limited joints of the Panda too
        if trial % 5 == 0:
            # one more start whose windows (lo, h1) and (lo, h2) tie: h2 - lo == h1 - lo, h2 != h1
            # (joint 0 crosses at lo and h2, joint 2 at h1, every other joint at lo)
            lo0, h1 = 0.32973171649909216, 1.7884287034284043
            at = {0: [lo0, float(np.nextafter(h1, 3.0))], 2: [h1]}
            for i, (r, p, k) in enumerate(found):
                extra = np.array(at.get(i, [lo0]))
                more = np.full(len(extra), R)
                found[i] = (np.concatenate([r, more]), np.concatenate([p, extra]), np.concatenate([k, 0 * more]))
        max_len = float(rng.choice([N - 1, N, 3.0]))
        ss = np.arange(R + 1) * 2 + 1
        want = _three_shortest_arrays(ss, *_sweep(found, robot.n, max_len))
        got = windows_native(found, max_len)
        if got is None:
            declined += 1
            # declined: the numpy choice met a tie, i.e. _shortest decides some start
            wr, lo, hi = _sweep(found, robot.n, max_len)
            key = np.stack([wr.astype(float), hi - lo, lo], axis=1)
            _, first = np.unique(key, axis=0, return_index=True)
            distinct = {(float(a), float(b), float(c), float(d)) for a, b, c, d in zip(wr, hi - lo, lo, hi)}
            assert len(distinct) > len(first)
            continue
        rows, lo, hi = got
        assert np.array_equal(ss[rows], want[0]) and lo.tobytes() == want[1].tobytes() and hi.tobytes() == want[2].tobytes()
        compared += 1
    assert compared > 200 and declined > 0
