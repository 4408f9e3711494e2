"""The steps of the path-planning paper's pipeline before the failure surface ("A Computational Feasibility Study of
Failure-Tolerant Path Planning", Sec. III-B), each a function that can be run and tested alone.

1. :func:`manifolds`: the self-motion manifolds ``M_s``, ``M_g`` of the start and goal (all components).
2. :func:`obstacle_free_parts`: the collision-free samples of ``M_s`` (candidate ``theta_s``) and the
   maximal collision-free arcs of ``M_g`` (candidate ``gamma_g``), closure-aware.
3. :func:`necessary_condition` (eq. (6)): every failure hyperplane ``H_i(theta_s) = {theta_i =
   theta_s,i}`` meets ``gamma_g``: a sign change of ``theta_i - theta_s,i`` between consecutive
   samples of the arc (on the circle: of ``theta_i - theta_s,i - 2 pi k`` for some lift k);
   :func:`nc_figures` summarizes the matrix for the statistics.
4. :func:`candidate_pairs`: the ``(theta_s, window)`` pairs the sufficient condition tries, in the
   documented order: shortest window first (its joint-space length along ``gamma_g``), then the
   start sample's index along ``M_s``; a *window* is a part of ``gamma_g`` between a first and a
   last crossing that together meet every hyperplane (:func:`minimal_windows`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from typing import overload

import numpy as np

from ftplan.solver.errors import InvalidInputError, UnreachableTargetError
from ftplan.solver.manifolds.components import self_motion
from ftplan.solver.manifolds.types import Component, SelfMotion
from ftplan.solver.native.crossings import crossings_native, windows_native
from ftplan.solver.planning.common import Environment, clearances
from ftplan.solver.planning.types import Arc
from ftplan.solver.robots import Robot, joint_difference

#: a candidate pair: (window length along gamma_g [rad], start sample index, arc index, window (lo, hi) in sample positions)
Pair = tuple[float, int, int, tuple[float, float]]


# ---------------------------------------------------------------------- step 1: manifolds
#: the manifolds traced within one :func:`shared_manifolds` block, by (robot, task point bytes, step)
_SHARED: ContextVar[dict | None] = ContextVar("ftplan_shared_manifolds", default=None)


@contextmanager
def shared_manifolds() -> Iterator[None]:
    """Within the block (one plan request), :func:`manifold` traces each (robot, task point, step)
    once and hands the same :class:`SelfMotion` to every later caller: the repositioning's inner
    plans, the diagnosis and the complete method ask again for manifolds the plan already traced.
    Tracing is deterministic, so the shared manifold is the one a new trace returns; its
    components' samples are made read-only, so that no caller can change what another one reads.
    A nested block shares the outer one's manifolds; the memo ends with the outermost block."""
    if _SHARED.get() is not None:
        yield
        return
    token = _SHARED.set({})
    try:
        yield
    finally:
        _SHARED.reset(token)


def manifold(robot: Robot, x: np.ndarray, role: str, step_deg: float) -> SelfMotion:
    """The self-motion manifold of task point x (``role``: "start" or "goal", for the error message)
    traced with step ``step_deg`` [deg] (once per :func:`shared_manifolds` block); raises
    :class:`UnreachableTargetError` naming the role."""
    memo = _SHARED.get()
    x = np.asarray(x, dtype=float)
    key = (id(robot), x.tobytes(), float(step_deg))
    got = memo.get(key) if memo is not None else None
    if got is not None and got[0] is robot:
        return got[1]
    try:
        sm = self_motion(robot, x, step_deg=step_deg)
    except UnreachableTargetError as exc:
        raise UnreachableTargetError(f"the {role} {x.tolist()} is not reachable: {exc.message}", target=x.tolist(), role=role) from None
    if memo is not None:
        for arr in (a for c in sm.components for a in (c.samples, c.in_limits) if a is not None):
            arr.flags.writeable = False
        memo[key] = (robot, sm)  # holding the robot keeps its id from being reused within the block
    return sm


def manifolds(robot: Robot, start: np.ndarray, goal: np.ndarray, step_deg: float) -> tuple[SelfMotion, SelfMotion]:
    """Step 1: ``(M_s, M_g)``, every component, traced with step ``step_deg`` [deg]."""
    return manifold(robot, start, "start", step_deg), manifold(robot, goal, "goal", step_deg)


# -------------------------------------------------------------- step 2: obstacle-free parts
@dataclass
class FreeParts:
    """Step 2's result: candidate start configurations (free samples of M_s, in order along M_s)
    and their clearances [length], the free arcs of M_g, and the free fractions of M_s and M_g (by
    sample count; uniform steps)."""

    starts: np.ndarray
    start_clearance: np.ndarray
    arcs: list[Arc]
    ms_free_fraction: float
    mg_free_fraction: float


def obstacle_free_parts(
    robot: Robot, ms: SelfMotion | None, mg: SelfMotion, env: Environment, start_configuration: np.ndarray | None = None
) -> FreeParts:
    """Step 2: the collision-free samples of M_s and the maximal collision-free arcs of M_g.  With a
    ``start_configuration`` (n,) [rad] M_s is that configuration alone (``ms`` is not used)."""
    if start_configuration is not None:
        S = np.asarray(start_configuration, dtype=float).reshape(1, robot.n)
    else:
        if ms is None:
            raise InvalidInputError("obstacle_free_parts needs the start self-motion manifold or a start configuration")
        S = np.concatenate([c.samples for c in ms.components])
    comps = mg.components
    if env.discs() is not None and len(env) and comps:
        # one evaluation of every sample (the disc clearance is computed configuration by
        # configuration: the same bits in any batch, geometry.clearance)
        every = clearances(robot, np.concatenate([S, *[c.samples for c in comps]]), env)
        cuts = np.cumsum([len(S), *[len(c.samples) for c in comps]])
        cs, per_comp = every[: len(S)], np.split(every[len(S) :], cuts[1:-1] - len(S))
    else:
        cs, per_comp = clearances(robot, S, env), [clearances(robot, c.samples, env) for c in comps]
    free_s = cs > 0
    arcs: list[Arc] = []
    n_free_g = n_g = 0
    for comp, cg in zip(comps, per_comp):
        U = comp.unwrapped(robot)
        free = cg > 0
        n_g += len(free)
        n_free_g += int(free.sum())
        arcs += free_arcs(robot, comp, U, cg, free)
    return FreeParts(S[free_s], cs[free_s], arcs, float(free_s.mean()) if len(free_s) else 0.0, n_free_g / max(n_g, 1))


def free_arcs(robot: Robot, comp: Component, U: np.ndarray, cg: np.ndarray, free: np.ndarray) -> list[Arc]:
    """The maximal runs of free samples (``free``) of one component (unwrapped samples ``U``,
    clearances ``cg``) as arcs; a run through the closing sample of a closed component is joined
    across it, a wholly free closed loop is listed twice round so that windows may wrap."""
    N = len(free)
    if N == 0 or not free.any():
        return []
    if comp.closed and free.all():
        # the whole loop: list it twice round (continuing the unwrapped chart) so windows may wrap
        last = U[-1] + joint_difference(robot, comp.samples[-1], comp.samples[0])
        shift = last - U[0]
        U2 = np.concatenate([U, U + shift])
        return [Arc(U2, np.concatenate([cg, cg]), N, True)]
    idx = np.flatnonzero(free)
    gaps = np.flatnonzero(np.diff(idx) != 1)  # a run ends at idx[g] and the next starts at idx[g + 1]
    runs = list(zip([int(idx[0]), *idx[gaps + 1].tolist()], [*idx[gaps].tolist(), int(idx[-1])]))
    if comp.closed and len(runs) > 1 and runs[0][0] == 0 and runs[-1][1] == N - 1:
        # the run through the closing sample wraps: join last and first
        (_, e0), (s1, _) = runs[0], runs[-1]
        runs = runs[1:-1] + [(s1, e0 + N)]
    out = []
    for s, e in runs:
        ids = np.arange(s, e + 1)
        if e >= N:  # wrapped run: continue the chart across the closing sample
            last = U[-1] + joint_difference(robot, comp.samples[-1], comp.samples[0])
            shift = last - U[0]
            Us = np.concatenate([U[s:], U[: e - N + 1] + shift])
            Cs = np.concatenate([cg[s:], cg[: e - N + 1]])
        else:
            Us, Cs = U[ids], cg[ids]
        out.append(Arc(Us, Cs, len(Us), False))
    return out


# ----------------------------------------------------------- step 3: necessary condition
def necessary_condition(robot: Robot, starts: np.ndarray, arcs: list[Arc]) -> np.ndarray:
    """(S, A) bool: start sample s meets every failure hyperplane on arc a (eq. (6) of [ft-path-planning]):
    :func:`hyperplanes_met` for every joint."""
    return np.asarray(hyperplanes_met(robot, starts, arcs).all(axis=2))


def hyperplanes_met(robot: Robot, starts: np.ndarray, arcs: list[Arc]) -> np.ndarray:
    """(S, A, n) bool: the failure hyperplane ``H_i(theta_s) = {theta_i = theta_s,i}`` of start
    sample s meets arc a.

    On the sampled curve: joint i's hyperplane meets the arc iff ``theta_s,i`` (or a lift
    ``theta_s,i + 2 pi k`` for a continuous joint) lies within the arc's range of ``theta_i``
    (the polyline is continuous, so its range is exactly the set of values it crosses); for a
    window of one lap, the range is that of one lap."""
    out = np.ones((len(starts), len(arcs), robot.n), dtype=bool)
    two_pi = 2 * math.pi
    for a, arc in enumerate(arcs):
        lap = arc.samples[: arc.lap + (0 if not arc.closed_loop else 1)]
        lo, hi = lap.min(axis=0), lap.max(axis=0)
        for i in range(robot.n):
            v = starts[:, i]
            if robot.continuous[i]:
                if hi[i] - lo[i] >= two_pi:
                    continue
                ok = (v - lo[i]) % two_pi <= hi[i] - lo[i]
            else:
                ok = (v >= lo[i]) & (v <= hi[i])
            out[:, a, i] = ok
    return out


def given_start_reason(robot: Robot, theta_s: np.ndarray, arcs: list[Arc]) -> str:
    """Why the necessary condition fails from the one given start configuration ``theta_s`` [rad]:
    the joints whose failure hyperplane meets no free goal arc, or, when every such hyperplane
    meets some arc, that no single arc meets them all."""
    met = hyperplanes_met(robot, np.asarray(theta_s, float)[None], arcs)[0]  # (A, n)
    never = [i for i in range(robot.n) if not met[:, i].any()]
    if never:
        locks = ", ".join(f"joint {j} locked at {float(theta_s[j]):.6g} rad{robot.joint_name(j)}" for j in never)
        return (
            f"from the given start configuration, {locks} cannot reach the goal: its failure hyperplane meets no "
            "collision-free part of the goal self-motion manifold ([ft-path-planning], eq. (6))"
        )
    return (
        "from the given start configuration, every failure hyperplane meets a collision-free part of the goal "
        "self-motion manifold, but no single collision-free part meets them all ([ft-path-planning], eq. (6))"
    )


def lifts(robot: Robot, lo: float, hi: float, levels: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray]:
    """The integers k with ``lo <= levels[r] + 2 pi k <= hi`` for every level r (k = 0 only, for a
    limited joint i): arrays ``(r, k)``, r ascending and k ascending within each r.  For a continuous
    joint ``k`` runs from ``ceil((lo - v) / 2 pi)`` to ``floor((hi - v) / 2 pi)``."""
    if robot.continuous[i]:
        k0 = np.ceil((lo - levels) / (2 * math.pi)).astype(np.int64)
        k1 = np.floor((hi - levels) / (2 * math.pi)).astype(np.int64)
    else:
        k0 = np.zeros(len(levels), np.int64)
        k1 = np.where((lo <= levels) & (levels <= hi), 0, -1)
    counts = np.maximum(k1 - k0 + 1, 0)
    return np.repeat(np.arange(len(levels)), counts), _ranges(k0, counts)


def crossings_many(robot: Robot, values: np.ndarray, levels: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the polyline ``values`` (N,) of joint i crosses ``L = levels[r] + 2 pi k``, for every
    level r of ``levels`` (R,) [rad] at once: arrays ``(r, position, k)`` sorted by r, position, k,
    without repeats.  With ``d = values - L``, a position is a fractional sample index: ``z`` where
    ``d_z = 0``, ``s + d_s / (d_s - d_{s+1})`` (linear interpolation) where ``d_s d_{s+1} < 0``.

    Output-sensitive: the lifted levels are sorted once; a zero at sample z is a level equal to
    ``values[z]``, a sign change on segment s needs a level strictly between its two values (in
    floating point ``x - L > 0`` iff ``x > L``), found by binary search, and the product test is
    then applied to these candidates only.  The compiled loop of
    :mod:`ftplan.solver.native.crossings` returns the same arrays when it is available
    (each value is one correctly rounded operation on the same operands: its docstring)."""
    levels = np.asarray(levels, dtype=float)
    native = crossings_native(values, levels, bool(robot.continuous[i]))
    if native is not None:
        return native
    lo, hi = float(values.min()), float(values.max())
    rows, ks = lifts(robot, lo, hi, levels, i)
    lifted = levels[rows] + 2 * math.pi * ks
    by_level = np.argsort(lifted, kind="stable")
    sorted_levels = lifted[by_level]
    # zeros: levels equal to a sample value
    z_first = np.searchsorted(sorted_levels, values, side="left")
    z_count = np.searchsorted(sorted_levels, values, side="right") - z_first
    z_at = np.repeat(np.arange(len(values)), z_count)
    z_line = by_level[_ranges(z_first, z_count)]
    # sign changes: levels strictly inside a segment's value range, then the exact product test
    a, b = values[:-1], values[1:]
    s_first = np.searchsorted(sorted_levels, np.minimum(a, b), side="right")
    s_count = np.maximum(np.searchsorted(sorted_levels, np.maximum(a, b), side="left") - s_first, 0)
    s_at = np.repeat(np.arange(len(a)), s_count)
    s_line = by_level[_ranges(s_first, s_count)]
    d0 = values[s_at] - lifted[s_line]
    d1 = values[s_at + 1] - lifted[s_line]
    change = d0 * d1 < 0
    s_at, s_line, d0, d1 = s_at[change], s_line[change], d0[change], d1[change]
    line = np.concatenate([z_line, s_line])
    r, p, k = rows[line], np.concatenate([z_at.astype(float), s_at + d0 / (d0 - d1)]), ks[line]
    order = np.lexsort((k, p, r))
    r, p, k = r[order], p[order], k[order]
    new = np.ones(len(r), bool)
    new[1:] = (r[1:] != r[:-1]) | (p[1:] != p[:-1]) | (k[1:] != k[:-1])
    return r[new], p[new], k[new]


def _ranges(first: np.ndarray, count: np.ndarray) -> np.ndarray:
    """The concatenated index ranges ``first[j], ..., first[j] + count[j] - 1``."""
    at = np.repeat(np.arange(len(first)), count)
    offset = np.cumsum(count) - count
    return np.asarray(first[at] + np.arange(len(at)) - offset[at], dtype=np.int64)


def crossings(robot: Robot, values: np.ndarray, level: float, i: int) -> list[tuple[float, int]]:
    """Positions (fractional sample index) where the polyline ``values`` crosses ``level + 2 pi k``;
    returns (position, k) pairs, sorted by position, then k: :func:`crossings_many` for one level.

    With one level the lifts are few, so each lift ``L`` is tested directly on the whole polyline:
    ``d = values - L``, a zero at every sample with ``d_z = 0`` (``x - L = 0`` iff ``x = L``), a
    sign change on every segment with ``d_s d_{s+1} < 0`` (the product test crossings_many applies
    to its candidates, which are exactly the segments where it can hold), at ``s + d_s / (d_s -
    d_{s+1})``: the same positions, bit for bit; then sorted by (position, k), repeats dropped."""
    values = np.asarray(values, dtype=float)
    v = float(level)
    if not (len(values) and math.isfinite(v) and np.isfinite(values).all()):
        _, p, k = crossings_many(robot, values, np.array([level], dtype=float), i)
        return list(zip(p.tolist(), k.tolist()))
    lo, hi = float(values.min()), float(values.max())
    if robot.continuous[i]:
        ks = range(int(math.ceil((lo - v) / (2 * math.pi))), int(math.floor((hi - v) / (2 * math.pi))) + 1)
    else:
        ks = range(0, 1) if lo <= v <= hi else range(0)
    out: list[tuple[float, int]] = []
    for lift in ks:
        d = values - (v + 2 * math.pi * lift)
        zero = np.flatnonzero(d == 0)
        d0, d1 = d[:-1], d[1:]
        seg = np.flatnonzero(d0 * d1 < 0)
        at = seg + d0[seg] / (d0[seg] - d1[seg])
        out += [(x, lift) for x in zero.astype(float).tolist()] + [(x, lift) for x in at.tolist()]
    out.sort()
    return [w for j, w in enumerate(out) if j == 0 or w != out[j - 1]]


def window_sweep(rows: np.ndarray, pos: np.ndarray, joint: np.ndarray, n: int, max_len: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The two-pointer sweep of :func:`minimal_windows` over many event lists at once: events
    ``(rows, pos, joint)`` sorted by row, then position, then joint.  Per row, as the right end r
    advances, the left end moves up to ``l_max(r)``, the last event from which ``[l, r]`` still holds
    every joint (the least over the joints of their last event at or before r), and each left end it
    passes gives a window ``(pos[l], pos[r])``, kept when at most ``max_len`` long: for every left
    end l, the nearest right end r with ``[l, r]`` holding every joint.  Returns the windows
    ``(row, lo, hi)`` in the sweep's order (right end, then left end)."""
    m = len(rows)
    idx = np.arange(m)
    row_start = np.searchsorted(rows, rows, side="left")
    last = np.stack([np.maximum.accumulate(np.where(joint == j, idx, -1)) for j in range(n)]) if m else np.zeros((n, 0), int)
    covered = (last >= row_start).all(axis=0) if n else np.zeros(m, bool)
    lmax = np.where(covered, last.min(axis=0, initial=m), row_start - 1)
    before = np.concatenate([[-1], lmax[:-1]])
    before = np.where(row_start == idx, row_start - 1, before)
    counts = lmax - before
    right = np.repeat(idx, counts)
    left = _ranges(before + 1, counts)
    lo, hi = pos[left], pos[right]
    keep = hi - lo <= max_len
    return rows[right][keep], lo[keep], hi[keep]


def _shortest(lo: list[float], hi: list[float]) -> list[tuple[float, float]]:
    """Distinct windows, shortest first, then by their first position."""
    return sorted(set(zip(lo, hi)), key=lambda w: (w[1] - w[0], w[0]))


def minimal_windows(per_joint: list[list[tuple[float, int]]], max_len: float) -> list[tuple[float, float]]:
    """Smallest position ranges holding at least one crossing of every joint (two-pointer sweep,
    :func:`window_sweep`), shortest first; ``max_len`` caps the span (one lap for a closed loop)."""
    pos = np.array([p for lst in per_joint for p, _ in lst], dtype=float)
    joint = np.array([j for j, lst in enumerate(per_joint) for _ in lst], dtype=np.int64)
    order = np.lexsort((joint, pos))
    _, lo, hi = window_sweep(np.zeros(len(pos), np.int64), pos[order], joint[order], len(per_joint), max_len)
    return _shortest(lo.tolist(), hi.tolist())


@dataclass
class NCFigures:
    """Summary of the necessary-condition matrix: share of the M_s samples (of ``ms_samples``)
    meeting it with some arc, arcs meeting it with some start, and one lap's joint-space length
    [deg] of the arc of the first pair meeting it in scan order (start samples along M_s, then
    arcs; 0 when none)."""

    ms_nc_fraction: float
    nc_arcs: int
    gamma_g_nc_length_deg: float


def nc_figures(nc: np.ndarray, arcs: list[Arc], ms_samples: int) -> NCFigures:
    """The :class:`NCFigures` of the (S, A) matrix ``nc`` of :func:`necessary_condition`."""
    frac = float(nc.any(axis=1).sum()) / max(ms_samples, 1)
    n_arcs = int(nc.any(axis=0).sum()) if nc.size else 0
    length = 0.0
    if nc.any():
        s0 = int(np.argmax(nc.any(axis=1)))
        a0 = int(np.argmax(nc[s0]))
        length = arcs[a0].lap_length_deg()
    return NCFigures(frac, n_arcs, length)


# --------------------------------------------------------------------- step 4: the pairs
def arc_windows(robot: Robot, arc: Arc, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The arc length ``cum`` (N,) of the arc's samples from its first (joint-space chords) and the
    windows of the start configurations ``starts`` (k, n) on the arc: the crossings of every joint's
    failure hyperplane (:func:`crossings_many`), ordered by (start, position, joint), swept by
    :func:`window_sweep` into ``(wr, lo, hi)`` (start row, window ends as sample positions)."""
    cum, max_len, found = _arc_crossings(robot, arc, starts)
    return (cum, *_sweep(found, robot.n, max_len))


def _arc_crossings(robot: Robot, arc: Arc, starts: np.ndarray) -> tuple[np.ndarray, float, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """``cum`` of :func:`arc_windows`, the longest window (one lap, less a sample on an open arc)
    and each joint's crossings (:func:`crossings_many` with the starts' joint values as levels)."""
    seg = np.linalg.norm(np.diff(arc.samples, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    max_len = arc.lap - 1 if not arc.closed_loop else arc.lap
    found = [crossings_many(robot, arc.samples[:, i], starts[:, i], i) for i in range(robot.n)]
    return cum, max_len, found


def _sweep(found: list[tuple[np.ndarray, np.ndarray, np.ndarray]], n: int, max_len: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The windows ``(wr, lo, hi)`` of :func:`arc_windows` from the crossings of its joints."""
    rows = np.concatenate([r for r, _, _ in found])
    pos = np.concatenate([p for _, p, _ in found])
    joint = np.repeat(np.arange(n), [len(r) for r, _, _ in found])
    order = np.lexsort((joint, pos, rows))
    return window_sweep(rows[order], pos[order], joint[order], n, max_len)


def arc_pairs(robot: Robot, arc: Arc, starts: np.ndarray, ss: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``cum`` and the three shortest windows per start, ``(start, lo, hi)``: :func:`arc_windows`
    of ``starts`` = the starts ``ss`` (indices) then :func:`_three_shortest_arrays`; the merge, the
    sweep and the choice in one compiled call where it is available
    (:func:`~ftplan.solver.native.crossings.windows_native`, the same arrays)."""
    cum, max_len, found = _arc_crossings(robot, arc, starts)
    native = windows_native(found, max_len)
    if native is not None:
        rows, lo, hi = native
        return cum, np.asarray(ss[rows], dtype=np.int64), lo, hi
    return (cum, *_three_shortest_arrays(ss, *_sweep(found, robot.n, max_len)))


def candidate_pairs(robot: Robot, starts: np.ndarray, arcs: list[Arc], nc: np.ndarray) -> PairList:
    """The (theta_s, window) pairs meeting the necessary condition, up to three shortest windows
    per (start, arc) (:func:`minimal_windows`), sorted by window length along the arc (joint-space
    arc length between the window's ends, linear between samples), start index, arc, window; then
    reordered by :func:`diverse_first`.  Each arc's crossings and windows are found for all its
    start samples at once; the sort is one ``lexsort`` of all the pairs' arrays (the order of
    Python's sort of the pair tuples: both are stable and compare finite floats alike; a non-finite
    length or position takes the sort of the tuples itself) and the diverse-first order is made
    lazily by :class:`PairList` (the search mostly takes the first pair or two)."""
    Ls: list[np.ndarray] = []
    Ss: list[np.ndarray] = []
    As: list[np.ndarray] = []
    Los: list[np.ndarray] = []
    His: list[np.ndarray] = []
    for a, arc in enumerate(arcs):
        ss = np.flatnonzero(nc[:, a])
        if not len(ss):
            continue
        cum, cs, clo, chi = arc_pairs(robot, arc, starts[ss], ss)
        xp = np.arange(len(cum))
        Ls.append(np.interp(chi, xp, cum) - np.interp(clo, xp, cum))
        Ss.append(cs)
        As.append(np.full(len(cs), a, dtype=np.int64))
        Los.append(clo)
        His.append(chi)
    if not Ls:
        return PairList([], [], [], [], [])
    L, S, A, LO, HI = (np.concatenate(x) for x in (Ls, Ss, As, Los, His))
    if np.isfinite(L).all() and np.isfinite(LO).all() and np.isfinite(HI).all():
        order = np.lexsort((HI, LO, A, S, L))
        return PairList(L[order].tolist(), S[order].tolist(), A[order].tolist(), LO[order].tolist(), HI[order].tolist())
    pairs = sorted(zip(L.tolist(), S.tolist(), A.tolist(), zip(LO.tolist(), HI.tolist())))
    return PairList([p[0] for p in pairs], [p[1] for p in pairs], [p[2] for p in pairs], [p[3][0] for p in pairs], [p[3][1] for p in pairs])


class PairList(Sequence[Pair]):
    """The candidate pairs in the order of :func:`diverse_first`, from the pairs sorted by (length,
    start, arc, window) given as five parallel lists.  The first pass of :func:`diverse_first`
    (a pair is taken when its start sample is at least 4 samples from every start already taken on
    its arc) runs only as far as the pairs asked for need; its result is the list
    :func:`diverse_first` returns for the sorted pairs (``list(pl) == diverse_first(sorted
    pairs)``), and a :class:`PairList` compares equal to that list."""

    def __init__(self, L: list[float], s: list[int], a: list[int], lo: list[float], hi: list[float]) -> None:
        self._cols = (L, s, a, lo, hi)
        self._n = len(L)
        self._first: list[Pair] = []  # the first pass's pairs so far, in order
        self._rest: list[int] = []  # indices of the pairs it passed over so far
        self._scan = 0  # pairs scanned by the first pass
        self._blocked: dict[int, set[int]] = {}

    def _pair(self, i: int) -> Pair:
        L, s, a, lo, hi = self._cols
        return (L[i], s[i], a[i], (lo[i], hi[i]))

    def _advance(self) -> bool:
        """Scan until the first pass takes one more pair; False when the scan is complete."""
        s, a = self._cols[1], self._cols[2]
        while self._scan < self._n:
            i = self._scan
            self._scan += 1
            near = self._blocked.setdefault(a[i], set())
            if s[i] not in near:
                near.update(range(s[i] - 3, s[i] + 4))
                self._first.append(self._pair(i))
                return True
            self._rest.append(i)
        return False

    def __len__(self) -> int:
        return self._n

    def __iter__(self) -> Iterator[Pair]:
        k = 0
        while k < len(self._first) or self._advance():
            yield self._first[k]
            k += 1
        for i in self._rest:
            yield self._pair(i)

    @overload
    def __getitem__(self, k: int) -> Pair: ...

    @overload
    def __getitem__(self, k: slice) -> list[Pair]: ...

    def __getitem__(self, k: int | slice) -> Pair | list[Pair]:
        return list(self)[k]

    def __eq__(self, other: object) -> bool:
        if isinstance(other, PairList | list):
            return list(self) == list(other)
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return repr(list(self))


def _three_shortest(ss: np.ndarray, wr: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> list[tuple[int, tuple[float, float]]]:
    """Per run of equal ``wr`` (one start sample ``ss[wr]``, in sweep order): its first three
    windows by :func:`_shortest` as ``(start, (lo, hi))`` (:func:`_three_shortest_arrays` as a list)."""
    s, x, y = _three_shortest_arrays(ss, wr, lo, hi)
    return [(int(a), (b, c)) for a, b, c in zip(s.tolist(), x.tolist(), y.tolist())]


def _three_shortest_arrays(ss: np.ndarray, wr: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per run of equal ``wr`` (one start sample ``ss[wr]``, in sweep order): its first three
    windows by :func:`_shortest`, as arrays ``(start, lo, hi)``.  One sort of all the windows by (run,
    length, lo, hi), the repeats dropped; a run where two distinct windows tie in (length, lo)
    (where :func:`_shortest` keeps the set's order), or a non-finite position, takes the loop of
    :func:`_shortest` itself."""
    if not len(wr):
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    bounds = np.flatnonzero(np.diff(wr)) + 1
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        lo_l, hi_l = lo.tolist(), hi.tolist()
        out: list[tuple[int, tuple[float, float]]] = []
        for b, e in zip([0, *bounds.tolist()], [*bounds.tolist(), len(wr)]):
            out += [(int(ss[wr[b]]), w) for w in _shortest(lo_l[b:e], hi_l[b:e])[:3]]
        return _as_arrays(out)
    run = np.zeros(len(wr), np.int64)
    run[bounds] = 1
    run = np.cumsum(run)
    length = hi - lo
    order = np.lexsort((hi, lo, length, run))
    r, ln, wlo, whi = run[order], length[order], lo[order], hi[order]
    same_run = np.concatenate([[False], r[1:] == r[:-1]])
    same_key = same_run & np.concatenate([[False], (ln[1:] == ln[:-1]) & (wlo[1:] == wlo[:-1])])
    repeat = same_key & np.concatenate([[False], whi[1:] == whi[:-1]])
    tied = np.unique(r[same_key & ~repeat])
    keep = ~repeat
    r, wlo, whi = r[keep], wlo[keep], whi[keep]
    first = np.searchsorted(r, r, side="left")
    take = np.arange(len(r)) - first < 3
    starts = ss[wr[np.concatenate([[0], bounds])]]
    if not len(tied):
        return np.asarray(starts[r[take]], dtype=np.int64), wlo[take], whi[take]
    out = [(int(starts[g]), (x, y)) for g, x, y in zip(r[take].tolist(), wlo[take].tolist(), whi[take].tolist())]
    edges = [0, *bounds.tolist(), len(wr)]
    lo_l, hi_l = lo.tolist(), hi.tolist()
    by_run: dict[int, list[tuple[int, tuple[float, float]]]] = {}
    for g, item in zip(r[take].tolist(), out):
        by_run.setdefault(g, []).append(item)
    for g in tied.tolist():
        by_run[g] = [(int(starts[g]), w) for w in _shortest(lo_l[edges[g] : edges[g + 1]], hi_l[edges[g] : edges[g + 1]])[:3]]
    return _as_arrays([item for g in sorted(by_run) for item in by_run[g]])


def _as_arrays(items: list[tuple[int, tuple[float, float]]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(start, (lo, hi))`` items as arrays ``(start, lo, hi)``."""
    return (
        np.array([s for s, _ in items], dtype=np.int64),
        np.array([w[0] for _, w in items], dtype=float),
        np.array([w[1] for _, w in items], dtype=float),
    )


def diverse_first(pairs: list[Pair]) -> list[Pair]:
    """Reorder pairs: a first pass keeps, in order, only pairs whose start sample is at least 4
    samples (8 degrees) from every start already taken on that goal arc; the rest follow in order.
    Neighbouring start samples mostly fail or succeed together, so a capped search sees more
    distinct surfaces this way."""
    first: list[Pair] = []
    rest: list[Pair] = []
    blocked: dict[int, set[int]] = {}  # per arc: the samples within 3 of a start already taken
    for p in pairs:
        _, s, a, _ = p
        near = blocked.setdefault(a, set())
        if s not in near:
            near.update(range(s - 3, s + 4))
            first.append(p)
        else:
            rest.append(p)
    return first + rest
