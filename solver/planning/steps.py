"""The steps of 002's pipeline before the failure surface ("A Computational Feasibility Study of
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
from dataclasses import dataclass

import numpy as np

from ..errors import InvalidInputError, UnreachableTargetError
from ..manifolds import Component, SelfMotion, self_motion
from ..robots import Robot, joint_difference
from .common import Environment, clearances
from .types import Arc

#: a candidate pair: (window length along gamma_g [rad], start sample index, arc index, window (lo, hi) in sample positions)
Pair = tuple[float, int, int, tuple[float, float]]


# ---------------------------------------------------------------------- step 1: manifolds
def manifold(robot: Robot, x: np.ndarray, role: str, step_deg: float) -> SelfMotion:
    """The self-motion manifold of task point x (``role``: "start" or "goal", for the error message)
    traced with step ``step_deg`` [deg]; raises :class:`UnreachableTargetError` naming the role."""
    try:
        return self_motion(robot, x, step_deg=step_deg)
    except UnreachableTargetError as exc:
        raise UnreachableTargetError(f"the {role} {x.tolist()} is not reachable: {exc.message}", target=x.tolist(), role=role) from None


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
    cs = clearances(robot, S, env)
    free_s = cs > 0
    arcs: list[Arc] = []
    n_free_g = n_g = 0
    for comp in mg.components:
        U = comp.unwrapped(robot)
        cg = clearances(robot, comp.samples, env)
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
    starts = [idx[0]]
    ends = []
    for a, b in zip(idx[:-1], idx[1:]):
        if b != a + 1:
            ends.append(a)
            starts.append(b)
    ends.append(idx[-1])
    runs = list(zip(starts, ends))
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
def lifts(robot: Robot, lo: float, hi: float, value: float, i: int) -> np.ndarray:
    """Integers k with lo <= value + 2 pi k <= hi (k = 0 only, for a limited joint)."""
    if not robot.continuous[i]:
        return np.array([0]) if lo <= value <= hi else np.zeros(0, dtype=int)
    k0 = math.ceil((lo - value) / (2 * math.pi))
    k1 = math.floor((hi - value) / (2 * math.pi))
    return np.arange(k0, k1 + 1)


def necessary_condition(robot: Robot, starts: np.ndarray, arcs: list[Arc]) -> np.ndarray:
    """(S, A) bool: start sample s meets every failure hyperplane on arc a (eq. (6) of 002):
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
        locks = ", ".join(f"joint {j} locked at {float(theta_s[j]):.6g} rad" for j in never)
        return (
            f"from the given start configuration, {locks} cannot reach the goal: its failure hyperplane meets no "
            "collision-free part of the goal self-motion manifold (002, eq. (6))"
        )
    return (
        "from the given start configuration, every failure hyperplane meets a collision-free part of the goal "
        "self-motion manifold, but no single collision-free part meets them all (002, eq. (6))"
    )


def crossings(robot: Robot, values: np.ndarray, level: float, i: int) -> list[tuple[float, int]]:
    """Positions (fractional sample index) where the polyline ``values`` crosses ``level + 2 pi k``;
    returns (position, k) pairs, sorted by position."""
    out = []
    lo, hi = float(values.min()), float(values.max())
    for k in lifts(robot, lo, hi, level, i):
        L = level + 2 * math.pi * k
        d = values - L
        zero = np.flatnonzero(d == 0)
        for z in zero:
            out.append((float(z), int(k)))
        sc = np.flatnonzero(d[:-1] * d[1:] < 0)
        for s in sc:
            out.append((s + d[s] / (d[s] - d[s + 1]), int(k)))
    return sorted(set(out))


def minimal_windows(per_joint: list[list[tuple[float, int]]], max_len: float) -> list[tuple[float, float]]:
    """Smallest position ranges holding at least one crossing of every joint (two-pointer sweep),
    shortest first; ``max_len`` caps the span (one lap for a closed loop)."""
    ev = sorted((p, j) for j, lst in enumerate(per_joint) for p, _ in lst)
    n = len(per_joint)
    if any(not lst for lst in per_joint):
        return []
    count = [0] * n
    have = 0
    out = []
    left = 0
    for right in range(len(ev)):
        j = ev[right][1]
        count[j] += 1
        if count[j] == 1:
            have += 1
        while have == n:
            lo, hi = ev[left][0], ev[right][0]
            if hi - lo <= max_len:
                out.append((lo, hi))
            jl = ev[left][1]
            count[jl] -= 1
            if count[jl] == 0:
                have -= 1
            left += 1
    out = sorted(set(out), key=lambda w: (w[1] - w[0], w[0]))
    return out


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
def candidate_pairs(robot: Robot, starts: np.ndarray, arcs: list[Arc], nc: np.ndarray) -> list[Pair]:
    """The (theta_s, window) pairs meeting the necessary condition, up to three shortest windows
    per (start, arc), sorted by window length along the arc, start index, arc, window; then
    reordered by :func:`diverse_first`."""
    pairs: list[Pair] = []
    for a, arc in enumerate(arcs):
        seg = np.linalg.norm(np.diff(arc.samples, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        max_len = arc.lap - 1 if not arc.closed_loop else arc.lap
        for s in np.flatnonzero(nc[:, a]):
            per_joint = [crossings(robot, arc.samples[:, i], starts[s, i], i) for i in range(robot.n)]
            for w in minimal_windows(per_joint, max_len)[:3]:
                L = float(np.interp(w[1], np.arange(len(cum)), cum) - np.interp(w[0], np.arange(len(cum)), cum))
                pairs.append((L, int(s), a, w))
    pairs.sort(key=lambda p: (p[0], p[1], p[2], p[3]))
    return diverse_first(pairs)


def diverse_first(pairs: list[Pair]) -> list[Pair]:
    """Reorder pairs: a first pass keeps, in order, only pairs whose start sample is at least 4
    samples (8 degrees) from every start already taken on that goal arc; the rest follow in order.
    Neighbouring start samples mostly fail or succeed together, so a capped search sees more
    distinct surfaces this way."""
    first: list[Pair] = []
    rest: list[Pair] = []
    taken: dict[int, list[int]] = {}
    for p in pairs:
        _, s, a, _ = p
        if all(abs(s - t) >= 4 for t in taken.get(a, [])):
            taken.setdefault(a, []).append(s)
            first.append(p)
        else:
            rest.append(p)
    return first + rest

