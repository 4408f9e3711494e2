"""Step 4 of the 002 pipeline ("A Computational Feasibility Study of Failure-Tolerant Path
Planning", Sec. III-B): the hyperplane crossings along a goal arc, the windows holding a crossing of
every joint and the candidate pairs, each against a brute-force loop over every sample, segment,
lift and left end."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftplan.solver import preset
from ftplan.solver.geometry.arm import Obstacles
from ftplan.solver.planning import minimal_windows
from ftplan.solver.planning.common import Environment
from ftplan.solver.planning.steps import (
    candidate_pairs,
    crossings,
    crossings_many,
    diverse_first,
    manifolds,
    necessary_condition,
    obstacle_free_parts,
)
from ftplan.study import draw_scenario

ROBOT = preset("planar3-100")
TWO_PI = 2 * math.pi


def _brute_crossings(values: np.ndarray, level: float, continuous: bool) -> list[tuple[float, int]]:
    """Every sample equal to ``level + 2 pi k`` and every segment whose ends lie strictly on both
    sides of it (product of the differences negative), for every k in -6..6 (k = 0 when limited)."""
    out = set()
    for k in range(-6, 7) if continuous else [0]:
        L = level + TWO_PI * k
        d = [float(v) - L for v in values]
        for z, dz in enumerate(d):
            if dz == 0:
                out.add((float(z), k))
        for s in range(len(d) - 1):
            if d[s] * d[s + 1] < 0:
                out.add((s + d[s] / (d[s] - d[s + 1]), k))
    return sorted(out)


def _polyline(rng: np.random.Generator, n: int) -> np.ndarray:
    """A random walk over several turns, with repeated values on a coarse grid (exact zeros)."""
    steps = rng.choice([-0.25, 0.0, 0.25, 0.5], size=n)
    return np.round(rng.uniform(-4, 4) / 0.25) * 0.25 + np.cumsum(steps) + rng.choice([0.0, 0.1])


@pytest.mark.parametrize("continuous", [True, False])
def test_crossings_match_brute_force(continuous):
    robot = preset("planar3-100") if continuous else preset("puma560")
    i = 0 if continuous else int(np.flatnonzero(~robot.continuous)[0])
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(40):
        values = _polyline(rng, int(rng.integers(1, 60)))
        levels = np.concatenate([rng.choice(values, 3), rng.uniform(-7, 7, 5), [values[0] + TWO_PI]])
        r, p, k = crossings_many(robot, values, levels, i)
        for row, level in enumerate(levels):
            expected = _brute_crossings(values, float(level), continuous)
            got = list(zip(p[r == row].tolist(), k[r == row].tolist()))
            assert got == expected
            assert crossings(robot, values, float(level), i) == expected
            checked += len(expected)
    assert checked > 100


def _brute_windows(per_joint: list[list[tuple[float, int]]], max_len: float) -> list[tuple[float, float]]:
    """For every event (sorted by position, then joint) as the left end, the nearest right end whose
    range holds an event of every joint; distinct, at most ``max_len`` long, shortest first."""
    ev = sorted((p, j) for j, lst in enumerate(per_joint) for p, _ in lst)
    out = set()
    for left in range(len(ev)):
        for right in range(left, len(ev)):
            if {j for _, j in ev[left : right + 1]} == set(range(len(per_joint))):
                if ev[right][0] - ev[left][0] <= max_len:
                    out.add((ev[left][0], ev[right][0]))
                break
    return sorted(out, key=lambda w: (w[1] - w[0], w[0]))


def test_minimal_windows_match_brute_force():
    rng = np.random.default_rng(5)
    total = 0
    for _ in range(300):
        n = int(rng.integers(1, 5))
        per_joint = [[(float(p), 0) for p in rng.uniform(0, 30, rng.integers(0, 6))] for _ in range(n)]
        max_len = float(rng.uniform(2, 40))
        got = minimal_windows(per_joint, max_len)
        assert got == _brute_windows(per_joint, max_len)
        total += len(got)
    assert total > 200


def _brute_diverse(pairs):
    first, rest = [], []
    for p in pairs:
        if all(abs(p[1] - q[1]) >= 4 for q in first if q[2] == p[2]):
            first.append(p)
        else:
            rest.append(p)
    return first + rest


def _arc_length(cum: np.ndarray, lo: float, hi: float) -> float:
    def at(x: float) -> float:
        a = min(int(math.floor(x)), len(cum) - 2)
        return float(cum[a] + (x - a) * (cum[a + 1] - cum[a]))

    return at(hi) - at(lo)


@pytest.mark.slow
def test_candidate_pairs_match_brute_force():
    """On real 002 scenarios: the pairs are, per (start, arc) meeting the necessary condition, the
    three shortest brute-force windows of the brute-force crossings, with their joint-space length
    along the arc, in the documented order."""
    rng = np.random.default_rng(11)
    seen = 0
    for count in (0, 4, 8):
        xs, g, c, r = draw_scenario(rng, count)
        env = Environment(ROBOT, Obstacles(c.reshape(-1, 2), r), None)
        ms, mg = manifolds(ROBOT, xs, g, 2.0)
        parts = obstacle_free_parts(ROBOT, ms, mg, env)
        if not len(parts.starts) or not parts.arcs:
            continue
        nc = necessary_condition(ROBOT, parts.starts, parts.arcs)
        got = candidate_pairs(ROBOT, parts.starts, parts.arcs, nc)
        expected = []
        for a, arc in enumerate(parts.arcs):
            cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(arc.samples, axis=0), axis=1))])
            max_len = arc.lap if arc.closed_loop else arc.lap - 1
            for s in np.flatnonzero(nc[:, a]):
                per_joint = [_brute_crossings(arc.samples[:, i], float(parts.starts[s, i]), True) for i in range(3)]
                for w in _brute_windows(per_joint, max_len)[:3]:
                    expected.append((_arc_length(cum, *w), int(s), a, w))
        # the same pairs, lengths equal to rounding (equal-length windows of a loop listed twice
        # round differ in the last bits), in the documented order of their lengths
        got_by_key, expected_by_key = sorted(got, key=lambda p: p[1:]), sorted(expected, key=lambda p: p[1:])
        assert [p[1:] for p in got_by_key] == [p[1:] for p in expected_by_key]
        assert [p[0] for p in got_by_key] == pytest.approx([p[0] for p in expected_by_key], abs=1e-9)
        assert got == _brute_diverse(sorted(got))
        seen += len(got)
    assert seen > 50


def test_diverse_first_matches_brute_force():
    rng = np.random.default_rng(2)
    pairs = [(float(rng.uniform()), int(rng.integers(0, 40)), int(rng.integers(0, 3)), (0.0, 1.0)) for _ in range(400)]
    assert diverse_first(pairs) == _brute_diverse(pairs)


def _three_by_brute_force(ss, wr, lo, hi):
    """Per run of equal wr: distinct (lo, hi) windows, the three with the smallest (hi - lo, lo)."""
    out, b = [], 0
    while b < len(wr):
        e = b
        while e < len(wr) and wr[e] == wr[b]:
            e += 1
        distinct = []
        for w in zip(lo[b:e].tolist(), hi[b:e].tolist()):
            if w not in distinct:
                distinct.append(w)
        distinct.sort(key=lambda w: (w[1] - w[0], w[0]))
        out += [(int(ss[wr[b]]), w) for w in distinct[:3]]
        b = e
    return out


def test_three_shortest_windows_per_start_match_brute_force():
    from ftplan.solver.planning.steps import _shortest, _three_shortest

    rng = np.random.default_rng(3)
    for _ in range(200):
        m = int(rng.integers(1, 40))
        wr = np.sort(rng.integers(0, 6, m))
        ss = np.arange(6) * 3 + 1
        lo = rng.integers(0, 5, m).astype(float) + rng.choice([0.0, 0.25], m)
        hi = lo + rng.integers(0, 4, m)
        assert _three_shortest(ss, wr, lo, hi) == _three_by_brute_force(ss, wr, lo, hi)
    # two distinct windows tying in (length, lo) after rounding: the set order of _shortest decides
    lo0, h1 = 0.32973171649909216, 1.7884287034284043
    h2 = float(np.nextafter(h1, 3.0))
    assert h1 - lo0 == h2 - lo0
    wr = np.array([0, 0, 0, 0, 1, 1])
    lo = np.array([lo0, lo0, lo0, 0.5, lo0, lo0])
    hi = np.array([h2, h1, h2, 0.6, h1, h1])
    ss = np.array([5, 9])
    expected = [(5, w) for w in _shortest(lo[:4].tolist(), hi[:4].tolist())[:3]] + [(9, (lo0, h1))]
    assert _three_shortest(ss, wr, lo, hi) == expected


def _pairs_by_tuples(robot, starts, arcs, nc):
    """candidate_pairs as it was first written: a list of pair tuples per arc, Python's sort of the
    tuples, then diverse_first (the reference for the arrays, the lexsort and the lazy PairList)."""
    from ftplan.solver.planning.steps import _three_shortest, arc_windows

    pairs = []
    for a, arc in enumerate(arcs):
        ss = np.flatnonzero(nc[:, a])
        if not len(ss):
            continue
        cum, wr, lo, hi = arc_windows(robot, arc, starts[ss])  # the windows, shared; the pairs' sort below is the reference
        chosen = _three_shortest(ss, wr, lo, hi)
        xp = np.arange(len(cum))
        ends = np.array([w for _, w in chosen], dtype=float).reshape(-1, 2)
        lengths = np.interp(ends[:, 1], xp, cum) - np.interp(ends[:, 0], xp, cum)
        pairs += [(L, s, a, w) for L, (s, w) in zip(lengths.tolist(), chosen)]
    pairs.sort()
    return diverse_first(pairs)


def test_candidate_pairs_equal_the_sort_of_the_tuples_bit_for_bit():
    """The arrays, the lexsort and the lazy diverse-first order of candidate_pairs give exactly the
    pairs (lengths and windows to the bit, order) of the tuple sort, on 002 scenarios with 0..20
    discs; a partial walk (the search's) sees the same first pairs, and len is the count."""
    from ftplan.solver.planning.steps import PairList

    rng = np.random.default_rng(23)
    seen = 0
    for count in (0, 2, 6, 10, 14, 20, 0, 8):
        xs, g, c, r = draw_scenario(rng, count)
        env = Environment(ROBOT, Obstacles(c.reshape(-1, 2), r), None)
        try:
            ms, mg = manifolds(ROBOT, xs, g, 2.0)
        except Exception:
            continue
        parts = obstacle_free_parts(ROBOT, ms, mg, env)
        if not len(parts.starts) or not parts.arcs:
            continue
        nc = necessary_condition(ROBOT, parts.starts, parts.arcs)
        expected = _pairs_by_tuples(ROBOT, parts.starts, parts.arcs, nc)
        got = candidate_pairs(ROBOT, parts.starts, parts.arcs, nc)
        assert isinstance(got, PairList) and len(got) == len(expected)
        head = []
        for p in got:
            head.append(p)
            if len(head) == 3:
                break
        assert head == expected[:3]
        listed = list(got)
        assert repr(listed) == repr(expected) and got == expected
        assert [type(x) for x in listed[0][:3]] == [float, int, int] if listed else True
        seen += len(listed)
    assert seen > 500


def test_pair_list_is_diverse_first_of_the_sorted_pairs():
    """PairList from sorted columns: the list, its length and an item are those of diverse_first."""
    from ftplan.solver.planning.steps import PairList

    pairs = [(1.0, 3, 0, (0.0, 1.0)), (0.5, 9, 0, (2.0, 2.5)), (0.5, 4, 1, (0.0, 0.5)), (0.5, 6, 0, (1.0, 1.5))]
    cols = [list(x) for x in zip(*[(L, s, a, w[0], w[1]) for L, s, a, w in sorted(pairs)])]
    pl = PairList(*cols)
    assert list(pl) == diverse_first(sorted(pairs)) and len(pl) == 4 and pl[1] == diverse_first(sorted(pairs))[1]
