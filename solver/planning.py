"""Failure-tolerant path planning among obstacles (002, Sec. III) for one degree of redundancy.

Pipeline (002, Sec. III-B), each step a function below:

1. :func:`self_motion` of the start and the goal: ``M_s``, ``M_g`` (all components).
2. :func:`obstacle_free_parts`: the collision-free samples of ``M_s`` (candidate ``theta_s``) and
   the maximal collision-free arcs of ``M_g`` (candidate ``gamma_g``), closure-aware.
3. :func:`necessary_condition` (eq. (6)): every failure hyperplane ``H_i(theta_s) = {theta_i =
   theta_s,i}`` meets ``gamma_g``: a sign change of ``theta_i - theta_s,i`` between consecutive
   samples of the arc (on the circle: of ``theta_i - theta_s,i - 2 pi k`` for some lift k).
4. :func:`failure_surface` (sufficient condition, eq. (7)): on the *window* of ``gamma_g`` between
   a first and a last crossing that together meet every hyperplane (the part of ``gamma_g`` inside
   the failure hypercube V), a fan of monotonic paths from ``theta_s`` to every node of the window
   (the 2-degree samples plus the exact crossing nodes), joined into a triangulated surface S.

Pairs ``(theta_s, window)`` are tried in this documented order: shortest window first (its
joint-space length along ``gamma_g``), then the start sample's index along ``M_s``.

Why S guarantees the goal (the argument the recovery follows)
------------------------------------------------------------
Every path ``P_k`` of the fan is monotonic in every joint (straight lines, or quadratic Béziers
whose control point lies in the box spanned by ``theta_s`` and the node ``g_k``), and ``S`` is the
triangle mesh between consecutive paths at matching parameters.  Let joint j lock at a point p of S
with value ``v = p_j``; v lies between ``theta_s,j`` and ``g_k,j`` for the path through p.  The window
holds a node ``g_h`` on ``H_j`` (``g_h,j = theta_s,j``).  Walking the node index from k toward h,
``g_i,j - v`` keeps the sign of ``g_k,j - v`` until it changes at some m with ``g_m`` at or before
``g_h`` (intermediate value theorem along ``gamma_g``).  For every path strictly between, v lies
strictly between the path's end values, so (monotonicity) the path crosses the level v exactly once;
the level set ``{theta_j = v}`` of the piecewise-linear mesh therefore runs from p across those
paths, never reaches the apex ``theta_s`` (where ``theta_j = theta_s,j != v``), and leaves S through
the far edge between ``g_{m-1}`` and ``g_m``.  There the manifold point with ``theta_j = v`` between
the two nodes (locked-joint IK) is the goal configuration of the recovery.  :func:`recovery_path`
marches this level set triangle by triangle; ``theta_j`` is exactly v on every vertex of it.

Soundness (nothing between samples may hide a contact)
-------------------------------------------------------
``lever_arms[i]`` bounds the distance from joint i's axis to any distal arm point, so moving from a
configuration a to b by a straight joint-space motion displaces no arm point by more than
``sum_i lever_arms[i] |b_i - a_i|``.  Hence a *box* ``B`` of configurations is collision-free if one
configuration ``q`` in it has clearance ``c(q) > sum_i lever_arms[i] W_i`` (``W`` the box widths):
every point of ``B`` is reachable from q by a straight motion of at most those widths.  Each
triangle of S lies in the box of its three corners; it is proven free by that test, refined by
midpoint subdivision (4 sub-triangles) where the test fails but no corner touches an obstacle
(conservative advancement in two dimensions).  The far edge is joined to the manifold by the short
locked-joint correction, proven free by :func:`_corrections_free` (a clearance lower bound along
each chord against the size of the corrections).  Paths are checked with
:func:`ftplan.solver.geometry.segments_free` (the one-dimensional version of the same lemma).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .errors import InvalidInputError, SolverFailedError, TimeBudgetExceededError, UnreachableTargetError
from .geometry import Obstacles, clearance, segments_free
from .kinematics import joint_points, kinematics
from .manifolds import DEG, Component, SelfMotion, _polish, self_motion
from .robots import Robot, joint_difference

STATUS_GUARANTEED = "guaranteed"
STATUS_NC_FAILED = "necessary_condition_failed"
STATUS_NO_SURFACE = "no_failure_surface"

#: configurations the triangle subdivision may evaluate per surface before giving up (not proven)
_TRIANGLE_BUDGET = 30_000


@dataclass(frozen=True)
class PlanOptions:
    """Planner settings.  ``step_deg``: manifold step and path density [deg]; ``time_limit_s``:
    budget for the whole plan [s]; ``max_pairs``: (theta_s, window) pairs tried at most;
    ``quadratic_candidates``: control points sampled per blocked straight path;
    ``max_quadratic_share``: a fan whose straight paths are blocked for more than this share of
    its nodes (plus two) is not tried (002 found 99.6 % of the paths on its surfaces straight);
    ``method``: ``"surface"`` (002), ``"complete"`` (:mod:`ftplan.solver.complete`, resolution-complete on a
    grid of ``resolution_deg``) or ``"auto"`` (the surface first, the complete search when it finds no
    surface although the necessary condition holds);
    ``subdivision_depth``: triangle subdivisions allowed when proving S free."""

    step_deg: float = 2.0
    time_limit_s: float = 10.0
    include_surface: bool = False
    max_pairs: int = 50
    quadratic_candidates: int = 16
    subdivision_depth: int = 4
    max_quadratic_share: float = 0.25
    method: str = "auto"
    resolution_deg: float = 2.0


@dataclass
class Surface:
    """The proven failure surface: fan vertices ``V[k, l]`` (node k, parameter ``t_l = l / N``),
    whether each path is straight, and the window's nodes and their crossing labels
    (``crossing[k] = j`` when node k lies exactly on ``H_j``, else -1)."""

    vertices: np.ndarray  # (K, N+1, n)
    straight: np.ndarray  # (K,)
    nodes: np.ndarray  # (K, n)
    crossing: np.ndarray  # (K,) int
    nominal: int  # index of the nominal path


@dataclass
class Plan:
    """Result of :func:`plan` (radians; paths in one continuous chart: continuous joints may
    leave ``[-pi, pi)`` so that consecutive configurations stay close)."""

    status: str
    reason: str
    start_configuration: np.ndarray | None
    goal_configuration: np.ndarray | None
    path: np.ndarray
    goal_segment: np.ndarray
    failure_box: np.ndarray | None
    surface: Surface | None
    stats: dict
    timings_ms: dict
    robot: Robot = field(repr=False, default=None)  # type: ignore[assignment]
    goal: np.ndarray = field(repr=False, default=None)  # type: ignore[assignment]
    obstacles: Obstacles = field(repr=False, default=None)  # type: ignore[assignment]
    options: PlanOptions = field(repr=False, default_factory=PlanOptions)


@dataclass
class Recovery:
    """A recovery after joint ``locked_joint`` locks at ``locked_value``: a dense, collision-free
    path on S with that joint constant, ending at a goal configuration."""

    locked_joint: int
    locked_value: float
    path: np.ndarray
    goal_error: float


# --------------------------------------------------------------------------------- helpers
def _points_fn(robot: Robot):
    return lambda th: joint_points(robot, th)


def _clear(robot: Robot, thetas: np.ndarray, obstacles: Obstacles) -> np.ndarray:
    if len(obstacles) == 0:
        return np.full(len(thetas), np.inf)
    return clearance(joint_points(robot, thetas), obstacles, _link_radii(robot))


def _link_radii(robot: Robot):
    if robot.link_radii is None:
        return None
    nl = joint_points(robot, np.zeros((1, robot.n))).shape[1] - 1
    if robot.kind == "planar":
        return np.asarray(robot.link_radii)
    # DH polylines have two segments per link (d, then a) and the tool segment
    r = np.asarray(robot.link_radii)
    out = np.concatenate([np.repeat(r[:-1], 2), r[-1:]])
    return out[:nl]


def _box_free(robot: Robot, corners: np.ndarray, corner_clear: np.ndarray, widen: float = 0.0) -> np.ndarray:
    """(R, M, n) configurations per region, their clearances (R, M) -> (R,) bool: the box they
    span (widened by ``widen`` of its width per joint) is proven free (see module docstring)."""
    lever = kinematics(robot).lever_arms
    W = (corners.max(axis=1) - corners.min(axis=1)) * (1.0 + 2 * widen)
    need = W @ lever
    return np.max(corner_clear, axis=1) > need


# ------------------------------------------------------------------- steps 1-2: manifolds
@dataclass
class Arc:
    """A maximal collision-free arc of a goal-manifold component, as an ordered sample list in a
    chart unwrapped along the arc (closed free loops are listed twice round, windows stay within
    one lap)."""

    samples: np.ndarray  # (L, n)
    clearance: np.ndarray  # (L,)
    lap: int  # samples per lap for a fully free closed loop, else len(samples)
    closed_loop: bool


def obstacle_free_parts(
    robot: Robot, ms: SelfMotion, mg: SelfMotion, obstacles: Obstacles
) -> tuple[np.ndarray, np.ndarray, list[Arc], dict]:
    """Candidate start configurations (free samples of M_s), their clearances, the free arcs of
    M_g, and the free fractions (by sample count, uniform 2-degree steps)."""
    S = np.concatenate([c.samples for c in ms.components])
    cs = _clear(robot, S, obstacles)
    free_s = cs > 0
    arcs: list[Arc] = []
    n_free_g = n_g = 0
    for comp in mg.components:
        U = comp.unwrapped(robot)
        cg = _clear(robot, comp.samples, obstacles)
        free = cg > 0
        n_g += len(free)
        n_free_g += int(free.sum())
        arcs += _free_arcs(robot, comp, U, cg, free)
    stats = {
        "Ms_obstacle_free_fraction": float(free_s.mean()) if len(free_s) else 0.0,
        "Mg_obstacle_free_fraction": n_free_g / max(n_g, 1),
    }
    return S[free_s], cs[free_s], arcs, stats


def _free_arcs(robot: Robot, comp: Component, U: np.ndarray, cg: np.ndarray, free: np.ndarray) -> list[Arc]:
    N = len(free)
    if N == 0 or not free.any():
        return []
    if comp.closed and free.all():
        # the whole loop: list it twice round (continuing the unwrapped chart) so windows may wrap
        last = U[-1] + joint_difference(robot, comp.samples[-1], comp.samples[0])
        shift = last - U[0]
        U2 = np.concatenate([U, U + shift])
        return [Arc(U2, np.concatenate([cg, cg]), N, True)]
    runs = []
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


# ----------------------------------------------------------------- step 3: necessary cond.
def _lifts(robot: Robot, lo: float, hi: float, value: float, i: int) -> np.ndarray:
    """Integers k with lo <= value + 2 pi k <= hi (k = 0 only, for a limited joint)."""
    if not robot.continuous[i]:
        return np.array([0]) if lo <= value <= hi else np.zeros(0, dtype=int)
    k0 = math.ceil((lo - value) / (2 * math.pi))
    k1 = math.floor((hi - value) / (2 * math.pi))
    return np.arange(k0, k1 + 1)


def necessary_condition(robot: Robot, starts: np.ndarray, arcs: list[Arc]) -> np.ndarray:
    """(S, A) bool: start sample s meets every failure hyperplane on arc a (eq. (6) of 002).

    On the sampled curve: joint i's hyperplane meets the arc iff ``theta_s,i`` (or a lift
    ``theta_s,i + 2 pi k`` for a continuous joint) lies within the arc's range of ``theta_i``
    (the polyline is continuous, so its range is exactly the set of values it crosses); for a
    window of one lap, the range is that of one lap."""
    out = np.ones((len(starts), len(arcs)), dtype=bool)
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
            out[:, a] &= ok
    return out


def _crossings(robot: Robot, values: np.ndarray, level: float, i: int) -> list[tuple[float, int]]:
    """Positions (fractional sample index) where the polyline ``values`` crosses ``level + 2 pi k``;
    returns (position, k) pairs, sorted by position."""
    out = []
    lo, hi = float(values.min()), float(values.max())
    for k in _lifts(robot, lo, hi, level, i):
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


# ------------------------------------------------------------------ step 4: the surface
def _node_configs(
    robot: Robot, arc: Arc, theta_s: np.ndarray, window: tuple[float, float], xp: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """Nodes of a window: exact crossing nodes (locked-joint IK onto M_g) and the samples between,
    in the chart lifted so that every crossing value equals ``theta_s,i`` (per-joint shift)."""
    kin = kinematics(robot)
    lo, hi = window
    U = arc.samples
    # per joint: the lift whose crossing lies in the window (closest to theta_s if several)
    shift = np.zeros(robot.n)
    cross_nodes: list[tuple[float, int]] = []
    for i in range(robot.n):
        cands = [(p, k) for p, k in _crossings(robot, U[:, i], theta_s[i], i) if lo - 1e-12 <= p <= hi + 1e-12]
        if not cands:
            return None
        ks = sorted({k for _, k in cands}, key=lambda k: abs(k))
        k = ks[0]
        shift[i] = -2 * math.pi * k
        cross_nodes += [(p, i) for p, kk in cands if kk == k]
    Us = U + shift
    positions: list[tuple[float, int]] = [(float(p), -1) for p in range(math.ceil(lo), math.floor(hi) + 1)]
    positions += cross_nodes
    positions.sort()
    nodes, labels = [], []
    for p, lab in positions:
        a = int(math.floor(p))
        f = p - a
        if f < 1e-12 or a + 1 >= len(Us):
            q = Us[min(a, len(Us) - 1)].copy()
            if lab >= 0:
                q[lab] = theta_s[lab]
                q = _polish(kin, q, xp, fixed=lab)
        else:
            q = Us[a] + f * (Us[a + 1] - Us[a])
            if lab >= 0:
                q[lab] = theta_s[lab]
                q = _polish(kin, q, xp, fixed=lab)
            else:
                q = _polish(kin, q, xp)
        err = float(np.linalg.norm(np.asarray(kin.residual(q, xp)).ravel()))
        if not np.isfinite(err) or err > 1e-7 * max(robot.reach, 1.0):
            return None
        if nodes and np.max(np.abs(q - nodes[-1])) < 1e-12:
            if lab >= 0:
                labels[-1] = lab
            continue
        nodes.append(q)
        labels.append(lab)
    return np.array(nodes), np.array(labels, dtype=int)


def _bezier(theta_s: np.ndarray, c: np.ndarray, g: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Quadratic Bézier ``(1-t)^2 theta_s + 2 t (1-t) c + t^2 g`` at parameters t: (..., T, n)."""
    t = t[:, None]
    return (1 - t) ** 2 * theta_s + 2 * t * (1 - t) * c[..., None, :] + t**2 * g[..., None, :]


def _halton(count: int, dim: int) -> np.ndarray:
    primes = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37][:dim]
    out = np.zeros((count, dim))
    for d, p in enumerate(primes):
        for k in range(count):
            f, r, i = 1.0, 0.0, k + 1
            while i > 0:
                f /= p
                r += f * (i % p)
                i //= p
            out[k, d] = r
    return out


def _quadratic_candidates(theta_s: np.ndarray, g: np.ndarray, U: np.ndarray, t: np.ndarray, step: float) -> np.ndarray | None:
    """Monotonic quadratic Béziers to ``g``: control points ``theta_s + u (g - theta_s)``, u in
    [0, 1]^n (inside the box of the two ends, hence monotonic in every joint); (C, T, n), or None
    when none is dense enough at the fan's matching parameters."""
    if len(U) == 0:
        return None
    ctrl = theta_s + U * (g - theta_s)
    P = _bezier(theta_s, ctrl, np.broadcast_to(g, ctrl.shape), t)
    dense = np.linalg.norm(np.diff(P, axis=1), axis=2).max(axis=1) <= step * (1 + 1e-9)
    return P[dense] if dense.any() else None


def _paths_free(robot: Robot, P: np.ndarray, obstacles: Obstacles, step: float, C: np.ndarray | None = None) -> np.ndarray:
    """(B, T, n) polylines -> (B,) proven free.  With the vertex clearances ``C`` (B, T) known, a
    segment is proven at once when ``c_a + c_b > sum_i lever_i |b_i - a_i|`` (the lemma of
    :func:`ftplan.solver.geometry.segments_free`); only the others are refined by conservative advancement."""
    B, T, n = P.shape
    if C is None:
        C = _clear(robot, P.reshape(-1, n), obstacles).reshape(B, T)
    if not np.all(np.isfinite(C)):  # no obstacles
        return np.ones(B, dtype=bool)
    lever = kinematics(robot).lever_arms
    d = np.abs(np.diff(P, axis=1)) @ lever  # (B, T-1) motion bounds
    ok = (C[:, :-1] > 0) & (C[:, 1:] > 0) & (C[:, :-1] + C[:, 1:] > d)
    bad_vertex = ~np.all(C > 0, axis=1)
    todo = np.argwhere(~ok & ~bad_vertex[:, None])
    if len(todo):
        a = P[todo[:, 0], todo[:, 1]]
        b = P[todo[:, 0], todo[:, 1] + 1]
        chk = segments_free(a, b, _points_fn(robot), lever, obstacles, _link_radii(robot), max_step=step)
        ok[todo[:, 0], todo[:, 1]] = chk.free
    return ok.all(axis=1) & ~bad_vertex


def _triangles_free(robot: Robot, V: np.ndarray, C: np.ndarray, obstacles: Obstacles, depth: int) -> tuple[bool, bool]:
    """Prove every triangle of the fan mesh free.  Returns (proven, point_sampled_ok) where the
    second says what a plain vertex check (all vertex clearances > 0) would have accepted."""
    K, T, n = V.shape
    point_ok = bool(np.all(C > 0))
    if K < 2:
        return point_ok, point_ok
    A = V[:-1, :-1]
    B_ = V[1:, :-1]
    Cc = V[1:, 1:]
    D = V[:-1, 1:]
    cA, cB, cC, cD = C[:-1, :-1], C[1:, :-1], C[1:, 1:], C[:-1, 1:]
    tri = np.concatenate(
        [np.stack([A, B_, Cc], axis=2).reshape(-1, 3, n), np.stack([A, Cc, D], axis=2).reshape(-1, 3, n)]
    )
    tc = np.concatenate([np.stack([cA, cB, cC], axis=2).reshape(-1, 3), np.stack([cA, cC, cD], axis=2).reshape(-1, 3)])
    budget = _TRIANGLE_BUDGET
    for _ in range(depth + 1):
        if np.any(tc <= 0):
            return False, point_ok
        ok = _box_free(robot, tri, tc)
        tri, tc = tri[~ok], tc[~ok]
        if len(tri) == 0:
            return True, point_ok
        budget -= 3 * len(tri)
        if budget < 0:
            return False, point_ok
        # midpoint subdivision: 4 sub-triangles each
        m01 = 0.5 * (tri[:, 0] + tri[:, 1])
        m12 = 0.5 * (tri[:, 1] + tri[:, 2])
        m20 = 0.5 * (tri[:, 2] + tri[:, 0])
        mids = np.concatenate([m01, m12, m20])
        cm = _clear(robot, mids, obstacles)
        R = len(tri)
        c01, c12, c20 = cm[:R], cm[R : 2 * R], cm[2 * R :]
        p0, p1, p2 = tri[:, 0], tri[:, 1], tri[:, 2]
        q0, q1, q2 = tc[:, 0], tc[:, 1], tc[:, 2]
        tri = np.concatenate(
            [
                np.stack([p0, m01, m20], 1),
                np.stack([m01, p1, m12], 1),
                np.stack([m20, m12, p2], 1),
                np.stack([m01, m12, m20], 1),
            ]
        )
        tc = np.concatenate(
            [
                np.stack([q0, c01, c20], 1),
                np.stack([c01, q1, c12], 1),
                np.stack([c20, c12, q2], 1),
                np.stack([c01, c12, c20], 1),
            ]
        )
    return False, point_ok


def _project(robot: Robot, Q: np.ndarray, xp: np.ndarray, iters: int = 4) -> np.ndarray:
    """Batched Newton projection onto the manifold: ``q += J^T (J J^T)^{-1} e`` (minimum norm)."""
    kin = kinematics(robot)
    Q = np.array(Q, dtype=float)
    for _ in range(iters):
        e = kin.residuals(Q, xp)
        J = kin.jacobians(Q)
        G = np.einsum("kmi,kli->kml", J, J)
        y = np.linalg.solve(G, e[..., None])[..., 0]
        Q = Q + np.einsum("kmi,km->ki", J, y)
    return Q


def _locked_project(robot: Robot, Q: np.ndarray, xp: np.ndarray, j: int, iters: int = 6) -> np.ndarray:
    """Batched Newton onto the manifold with joint j held fixed (square system for r = 1)."""
    kin = kinematics(robot)
    Q = np.array(Q, dtype=float)
    free = [i for i in range(robot.n) if i != j]
    for _ in range(iters):
        e = kin.residuals(Q, xp)
        J = kin.jacobians(Q)[:, :, free]
        try:
            dq = np.linalg.solve(J, e[..., None])[..., 0]
        except np.linalg.LinAlgError:
            dq = np.linalg.lstsq(J.reshape(-1, J.shape[-1]), e.reshape(-1), rcond=None)[0] if len(Q) == 1 else np.full(
                (len(Q), len(free)), np.nan
            )
        Q[:, free] += dq
    return Q


#: sample points per goal-segment chord for the correction proof
_CHORD_SAMPLES = 9


def _corrections_free(robot: Robot, nodes: np.ndarray, xp: np.ndarray, obstacles: Obstacles, cache: dict | None = None) -> bool:
    """Prove the final corrections free: from a point c of the far edge (the chord between two
    consecutive nodes) the recovery moves, with the locked joint fixed, to the manifold point q*
    next to it.  Sampling each chord at 9 points gives a lower bound of the clearance along it
    (``(c0 + c1 - delta) / 2`` per piece); every correction stays within ``eps`` (per joint: twice
    the largest correction computed at the samples, for every joint j) of its chord point, so the
    corrections are free when that bound exceeds ``sum_i lever_i eps_i``."""
    if len(nodes) < 2:
        return True
    if len(obstacles) == 0:
        return True
    if cache is not None:
        keys = [(a_.tobytes(), b_.tobytes()) for a_, b_ in zip(nodes[:-1], nodes[1:])]
        known = [cache.get(k) for k in keys]
        if any(v is False for v in known):
            return False
        todo = [i for i, v in enumerate(known) if v is None]
        if not todo:
            return True
        ok = _chords_free(robot, nodes[:-1][todo], nodes[1:][todo], xp, obstacles)
        for i, v in zip(todo, ok):
            cache[keys[i]] = bool(v)
        return bool(np.all(ok))
    return bool(np.all(_chords_free(robot, nodes[:-1], nodes[1:], xp, obstacles)))


def _chords_free(robot: Robot, a: np.ndarray, b: np.ndarray, xp: np.ndarray, obstacles: Obstacles) -> np.ndarray:
    """Per chord (a_r, b_r): the correction proof of :func:`_corrections_free`, (R,) bool."""
    lever = kinematics(robot).lever_arms
    R, n = a.shape
    u = np.linspace(0.0, 1.0, _CHORD_SAMPLES)
    chord = a[:, None, :] + u[None, :, None] * (b - a)[:, None, :]  # (R, M, n)
    flat = chord.reshape(-1, n)
    cl = _clear(robot, flat, obstacles).reshape(R, -1)
    delta = np.abs(np.diff(chord, axis=1)) @ lever  # (R, M-1)
    lower = np.min((cl[:, :-1] + cl[:, 1:] - delta) / 2, axis=1)
    ok = np.all(cl > 0, axis=1) & (lower > 0)
    if not ok.any():
        return ok
    idx = np.flatnonzero(ok)
    sub = chord[idx].reshape(-1, n)
    eps = np.zeros((len(idx), n))
    conv = np.ones(len(idx), dtype=bool)
    for j in range(n):
        Qj = _locked_project(robot, sub, xp, j, iters=12)
        err = np.linalg.norm(kinematics(robot).residuals(Qj, xp), axis=1).reshape(len(idx), -1)
        conv &= np.all(np.isfinite(err) & (err <= 1e-6 * max(robot.reach, 1.0)), axis=1)
        eps = np.maximum(eps, np.nan_to_num(np.abs(Qj - sub), nan=np.inf).reshape(len(idx), -1, n).max(axis=1))
    ok[idx] = conv & (lower[idx] > (2 * eps) @ lever)
    return ok


def _reject(stats: dict, why: str) -> None:
    rej = stats.setdefault("rejections", {})
    rej[why] = rej.get(why, 0) + 1
    return None


def failure_surface(
    robot: Robot,
    theta_s: np.ndarray,
    nodes: np.ndarray,
    labels: np.ndarray,
    xp: np.ndarray,
    obstacles: Obstacles,
    options: PlanOptions,
    stats: dict,
    cache: dict | None = None,
) -> Surface | None:
    """Build and prove the fan surface from ``theta_s`` to the window's nodes (step 4), or None."""
    step = options.step_deg * DEG
    K, n = nodes.shape
    reach = np.linalg.norm(nodes - theta_s, axis=1).max()
    # matching parameters for every path; 30 % spare so that curved (quadratic) paths stay dense
    N = max(1, math.ceil(1.3 * reach / step))
    t = np.linspace(0.0, 1.0, N + 1)
    V = theta_s + t[None, :, None] * (nodes - theta_s)[:, None, :]
    straight = np.ones(K, dtype=bool)
    stats["paths_tried"] += K
    # 0. goal-segment corrections (cached per chord across pairs), and a coarse look at the fan
    if not _corrections_free(robot, nodes, xp, obstacles, cache):
        return _reject(stats, "goal_segment_not_proven")
    coarse = V[:, :: max(1, N // 12)]
    Cc = _clear(robot, coarse.reshape(-1, n), obstacles).reshape(K, -1)
    if np.count_nonzero(~np.all(Cc > 0, axis=1)) > options.max_quadratic_share * K + 2:
        return _reject(stats, "too_many_blocked_paths")
    # 1. vertex clearances: straight paths, then quadratic candidates for the blocked
    C0 = _clear(robot, V.reshape(-1, n), obstacles).reshape(K, N + 1)
    vertex_ok = np.all(C0 > 0, axis=1)
    quad: dict[int, np.ndarray] = {}
    if not vertex_ok.all():
        blocked = np.flatnonzero(~vertex_ok)
        if len(blocked) > options.max_quadratic_share * K + 2:
            return _reject(stats, "too_many_blocked_paths")
        U = _halton(options.quadratic_candidates, n)
        U = U[np.argsort(np.abs(U - 0.5).sum(axis=1), kind="stable")]  # nearest the straight line first
        # the deepest contact first: the node most likely to have no free monotonic path
        for k in blocked[np.argsort(C0[blocked].min(axis=1), kind="stable")]:
            P = _quadratic_candidates(theta_s, nodes[k], U, t, step)
            if P is None:
                return _reject(stats, "no_dense_quadratic")
            Cp = _clear(robot, P.reshape(-1, n), obstacles).reshape(P.shape[:2])
            pv = np.all(Cp > 0, axis=1)
            stats["paths_tried"] += len(P)
            if not pv.any():
                return _reject(stats, "no_free_path")  # no monotonic path with free vertices to this node
            quad[int(k)] = (P[pv], Cp[pv])
    # 2. sound checks of the straight paths with free vertices
    free = np.zeros(K, dtype=bool)
    if vertex_ok.any():
        free[vertex_ok] = _paths_free(robot, V[vertex_ok], obstacles, step, C0[vertex_ok])
    U_q = None
    for k in np.flatnonzero(~free):
        cands = quad.get(int(k))
        if cands is None:  # straight path had free vertices but a contact in between
            if U_q is None:
                U_q = _halton(options.quadratic_candidates, n)
                U_q = U_q[np.argsort(np.abs(U_q - 0.5).sum(axis=1), kind="stable")]
            P = _quadratic_candidates(theta_s, nodes[k], U_q, t, step)
            if P is None:
                return None
            Cp = _clear(robot, P.reshape(-1, n), obstacles).reshape(P.shape[:2])
            pv = np.all(Cp > 0, axis=1)
            stats["paths_tried"] += len(P)
            cands = (P[pv], Cp[pv])
        if len(cands[0]) == 0:
            return _reject(stats, "no_free_path")
        ok = _paths_free(robot, cands[0], obstacles, step, cands[1])  # all candidates in one vectorized check
        if not ok.any():
            return _reject(stats, "no_free_path")
        V[k] = cands[0][int(np.argmax(ok))]  # the first proven free, in candidate order
        straight[k] = False
    C = _clear(robot, V.reshape(-1, n), obstacles).reshape(K, N + 1)
    proven, point_ok = _triangles_free(robot, V, C, obstacles, options.subdivision_depth)
    if not proven:
        if point_ok:
            stats["rejected_by_sound_check"] += 1
        return _reject(stats, "strip_blocked")
    lengths = np.linalg.norm(np.diff(V, axis=1), axis=2).sum(axis=1)
    nominal = int(np.argmin(lengths))
    return Surface(V, straight, nodes, labels, nominal)


# ------------------------------------------------------------------------ the planner
def plan(
    robot: Robot,
    start: np.ndarray,
    goal: np.ndarray,
    obstacles: Obstacles,
    options: PlanOptions | None = None,
) -> Plan:
    """The 002 pipeline: guaranteed failure-tolerant path from ``start`` to ``goal`` or the reason
    why not.  Raises :class:`UnreachableTargetError` for a start or goal outside the workspace."""
    options = options or PlanOptions()
    if robot.r != 1:
        raise InvalidInputError(f"failure-tolerant planning needs one degree of redundancy; this robot has r = {robot.r}")
    if obstacles.dim != robot.dim and len(obstacles):
        raise InvalidInputError(f"obstacles are {obstacles.dim}-D but the robot's workspace is {robot.dim}-D")
    if options.method not in ("surface", "complete", "auto"):
        raise InvalidInputError(f"method must be 'surface', 'complete' or 'auto', got {options.method!r}")
    if options.method == "complete":
        from . import complete

        return complete.plan_complete(
            robot, np.asarray(start, float), np.asarray(goal, float), obstacles, options.resolution_deg, options.time_limit_s,
            options.step_deg,
        )
    t0 = time.perf_counter()
    deadline = t0 + options.time_limit_s
    timings = {"manifolds": 0.0, "obstacle_free": 0.0, "necessary": 0.0, "sufficient": 0.0, "total": 0.0}
    start = np.asarray(start, float)
    goal = np.asarray(goal, float)
    ms = _manifold(robot, start, "start", options.step_deg)
    mg = _manifold(robot, goal, "goal", options.step_deg)
    t1 = time.perf_counter()
    timings["manifolds"] = (t1 - t0) * 1e3
    starts, _start_clear, arcs, frac = obstacle_free_parts(robot, ms, mg, obstacles)
    t2 = time.perf_counter()
    timings["obstacle_free"] = (t2 - t1) * 1e3
    stats: dict = {
        "Ms_length_deg": ms.total_length_deg,
        "Mg_length_deg": mg.total_length_deg,
        "Ms_samples": int(sum(len(c.samples) for c in ms.components)),
        **frac,
        "Ms_nc_fraction": 0.0,
        "gamma_g_length_deg": 0.0,
        "window_length_deg": 0.0,
        "straight_path_share": None,
        "paths_tried": 0,
        "pairs_tried": 0,
        "rejected_by_sound_check": 0,
        "method": "surface",
    }
    result = dict(robot=robot, goal=goal, obstacles=obstacles, options=options)
    nc = necessary_condition(robot, starts, arcs) if len(starts) and arcs else np.zeros((len(starts), len(arcs)), bool)
    t3 = time.perf_counter()
    timings["necessary"] = (t3 - t2) * 1e3
    stats["Ms_nc_fraction"] = float(nc.any(axis=1).sum()) / max(stats["Ms_samples"], 1)
    stats["nc_arcs"] = int(nc.any(axis=0).sum()) if nc.size else 0
    if nc.any():
        s0 = int(np.argmax(nc.any(axis=1)))  # scan order: start samples along M_s, then arcs
        a0 = int(np.argmax(nc[s0]))
        lap = arcs[a0].samples[: arcs[a0].lap + (1 if arcs[a0].closed_loop else 0)]
        stats["gamma_g_nc_length_deg"] = float(np.linalg.norm(np.diff(lap, axis=0), axis=1).sum() / DEG)
    else:
        stats["gamma_g_nc_length_deg"] = 0.0

    def done(status: str, reason: str, surface: Surface | None = None, theta_s=None, arc=None, window_len=0.0):
        t_end = time.perf_counter()
        timings["sufficient"] = (t_end - t3) * 1e3
        timings["total"] = (t_end - t0) * 1e3
        if surface is None:
            return Plan(status, reason, None, None, np.zeros((0, robot.n)), np.zeros((0, robot.n)), None, None, stats, timings, **result)
        V = surface.vertices
        path = V[surface.nominal]
        box = np.stack([np.minimum(V.min(axis=(0, 1)), theta_s), np.maximum(V.max(axis=(0, 1)), theta_s)], axis=1)
        stats["straight_path_share"] = float(surface.straight.mean())
        stats["gamma_g_length_deg"] = float(np.linalg.norm(np.diff(arc.samples[: arc.lap], axis=0), axis=1).sum() / DEG)
        stats["window_length_deg"] = window_len
        return Plan(status, reason, theta_s.copy(), path[-1].copy(), path, surface.nodes, box, surface, stats, timings, **result)

    if not len(starts):
        return done(STATUS_NC_FAILED, "no collision-free configuration on the start self-motion manifold")
    if not arcs:
        return done(STATUS_NC_FAILED, "no collision-free configuration on the goal self-motion manifold")
    if not nc.any():
        return done(
            STATUS_NC_FAILED,
            "no collision-free start configuration has every failure hyperplane meeting a collision-free "
            "part of the goal self-motion manifold (002, eq. (6))",
        )
    # pairs in the documented order: window length along gamma_g, then start index
    pairs = []
    for a, arc in enumerate(arcs):
        seg = np.linalg.norm(np.diff(arc.samples, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        max_len = arc.lap - 1 if not arc.closed_loop else arc.lap
        for s in np.flatnonzero(nc[:, a]):
            per_joint = [_crossings(robot, arc.samples[:, i], starts[s, i], i) for i in range(robot.n)]
            for w in minimal_windows(per_joint, max_len)[:3]:
                L = float(np.interp(w[1], np.arange(len(cum)), cum) - np.interp(w[0], np.arange(len(cum)), cum))
                pairs.append((L, int(s), a, w))
    pairs.sort(key=lambda p: (p[0], p[1], p[2], p[3]))
    pairs = _diverse_first(pairs)
    tried = 0
    last_key = None
    chord_cache: dict = {}
    for L, s, a, w in pairs:
        if tried >= options.max_pairs:
            break
        key = (s, a, round(w[0], 9), round(w[1], 9))
        if key == last_key:
            continue
        last_key = key
        if time.perf_counter() > deadline:
            timings["total"] = (time.perf_counter() - t0) * 1e3
            raise TimeBudgetExceededError(
                f"planning ran past its time budget of {options.time_limit_s:g} s after {tried} (start, goal segment) pairs",
                time_limit_s=options.time_limit_s,
                stats=dict(stats),
                timings_ms=dict(timings),
            )
        tried += 1
        stats["pairs_tried"] = tried
        theta_s = starts[s]
        nodes = _node_configs(robot, arcs[a], theta_s, w, mg.xp)
        if nodes is None:
            continue
        surf = failure_surface(robot, theta_s, nodes[0], nodes[1], mg.xp, obstacles, options, stats, chord_cache)
        if surf is not None:
            return done(
                STATUS_GUARANTEED,
                f"failure surface found: {len(nodes[0])} monotonic paths from the start configuration to the goal segment, "
                "proven collision-free",
                surf,
                theta_s,
                arcs[a],
                L / DEG,
            )
    surface_answer = done(
        STATUS_NO_SURFACE,
        f"the necessary condition holds but none of the {tried} (start, goal segment) pairs tried "
        f"(of {len(pairs)} candidates) gives a collision-free monotonic failure surface",
    )
    if options.method == "auto":
        from . import complete

        if complete.supports(robot):
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                raise TimeBudgetExceededError(
                    f"planning ran past its time budget of {options.time_limit_s:g} s before the complete search",
                    time_limit_s=options.time_limit_s, stats=dict(stats), timings_ms=dict(timings),
                )
            cp = complete.plan_complete(robot, start, goal, obstacles, options.resolution_deg, remaining, options.step_deg)
            cp.stats["surface_stats"] = dict(surface_answer.stats)
            if cp.status == STATUS_GUARANTEED or cp.status == STATUS_NO_SURFACE:
                return cp
    return surface_answer


def _diverse_first(pairs: list) -> list:
    """Reorder pairs: a first pass keeps, in order, only pairs whose start sample is at least 4
    samples (8 degrees) from every start already taken on that goal arc; the rest follow in order.
    Neighbouring start samples mostly fail or succeed together, so a capped search sees more
    distinct surfaces this way."""
    first, rest = [], []
    taken: dict[int, list[int]] = {}
    for p in pairs:
        _, s, a, _ = p
        if all(abs(s - t) >= 4 for t in taken.get(a, [])):
            taken.setdefault(a, []).append(s)
            first.append(p)
        else:
            rest.append(p)
    return first + rest


def _manifold(robot: Robot, x: np.ndarray, role: str, step_deg: float) -> SelfMotion:
    try:
        return self_motion(robot, x, step_deg=step_deg)
    except UnreachableTargetError as exc:
        raise UnreachableTargetError(f"the {role} {x.tolist()} is not reachable: {exc.message}", target=x.tolist(), role=role) from None


# --------------------------------------------------------------------------- recovery
def _point_on_path(path: np.ndarray, s: float) -> tuple[np.ndarray, int, float]:
    """Point at arc-length fraction s of a polyline; returns (point, segment index, local t)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    total = seg.sum()
    if total == 0:
        return path[0].copy(), 0, 0.0
    target = s * total
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    i = int(np.clip(np.searchsorted(cum, target, side="right") - 1, 0, len(seg) - 1))
    u = 0.0 if seg[i] == 0 else min(max((target - cum[i]) / seg[i], 0.0), 1.0)
    return path[i] + u * (path[i + 1] - path[i]), i, u


def recovery_path(plan: Plan, joint: int, at: float | None = None, configuration: np.ndarray | None = None) -> Recovery:
    """The recovery after ``joint`` locks at a point of the nominal path (``at`` in [0, 1], by arc
    length) or at a given configuration on the nominal path: the level set ``theta_j = v`` of S,
    marched triangle by triangle to the far edge, then the locked-joint correction onto M_g."""
    if getattr(plan, "complete_data", None) is not None:
        from . import complete

        return complete.recovery_complete(plan, joint, at=at, configuration=configuration)
    if plan.status != STATUS_GUARANTEED or plan.surface is None:
        raise InvalidInputError(f"there is no failure surface to recover on (plan status: {plan.status})")
    robot = plan.robot
    if not 0 <= joint < robot.n:
        raise InvalidInputError(f"joint must be in 0..{robot.n - 1} (0-based), got {joint}")
    surf = plan.surface
    V = surf.vertices
    K, T, n = V.shape
    k0 = surf.nominal
    if configuration is not None:
        q = np.asarray(configuration, float)
        d = np.linalg.norm(V[k0] - q, axis=1)
        # nearest point on the nominal polyline
        best = (np.inf, 0.0)
        for i in range(T - 1):
            a, b = V[k0, i], V[k0, i + 1]
            ab = b - a
            u = float(np.clip(np.dot(q - a, ab) / max(np.dot(ab, ab), 1e-300), 0, 1))
            dist = float(np.linalg.norm(a + u * ab - q))
            if dist < best[0]:
                best = (dist, i + u)
        if best[0] > 1e-6:
            raise InvalidInputError(
                f"the failure configuration is {best[0]:.3g} rad from the nominal path; give a point of the path"
            )
        pos = best[1]
        i = min(int(pos), T - 2)
        p = V[k0, i] + (pos - i) * (V[k0, i + 1] - V[k0, i])
        del d
    else:
        if at is None or not (0.0 <= at <= 1.0) or not math.isfinite(at):
            raise InvalidInputError(f"failure 'at' must be in [0, 1], got {at}")
        p, i, _ = _point_on_path(V[k0], at)
    v = float(p[joint])
    kin = kinematics(robot)
    xp = kin.target_param(plan.goal)
    rest = V[k0, i + 1 :]
    if np.max(np.abs(p - V[k0, 0])) == 0.0:
        # failure at the start configuration: follow the path to a node on H_j (theta_j constant)
        hs = np.flatnonzero(surf.crossing == joint)
        pts = V[int(hs[np.argmin(np.abs(hs - k0))])]
    elif np.all(rest[:, joint] == v):
        pts = np.vstack([p, rest])
    else:
        pts = _march(V, joint, v, p, k0, i, surf)
    end = pts[-1].copy()
    end[joint] = v
    q = _polish(kin, end, xp, fixed=joint, iters=20)
    q[joint] = v
    err = float(np.linalg.norm(np.asarray(kin.residual(q, xp)).ravel()))
    if not np.isfinite(err) or err > 1e-6 * robot.reach or np.max(np.abs(q - end)) > 0.5:
        raise SolverFailedError(f"the locked-joint correction onto the goal manifold did not converge (error {err:.3g})", status="newton")
    pts = np.vstack([pts, q])
    keep = np.concatenate([[True], np.max(np.abs(np.diff(pts, axis=0)), axis=1) > 1e-12])
    dense = _densify(pts[keep], plan.options.step_deg * DEG)
    dense[:, joint] = v
    # defensive re-check with the sound motion check (S is already proven free)
    chk = segments_free(dense[:-1], dense[1:], _points_fn(robot), kin.lever_arms, plan.obstacles, _link_radii(robot))
    if len(dense) > 1 and not chk.free.all():
        raise SolverFailedError("internal error: the recovery path is not proven collision-free", status="recovery")
    return Recovery(joint, v, dense, err)


def _densify(pts: np.ndarray, step: float) -> np.ndarray:
    out = [pts[:1]]
    for a, b in zip(pts[:-1], pts[1:]):
        m = max(1, math.ceil(float(np.linalg.norm(b - a)) / step))
        u = np.linspace(0, 1, m + 1)[1:, None]
        out.append(a + u * (b - a))
    return np.concatenate(out)


def _march(V: np.ndarray, j: int, v: float, p: np.ndarray, k0: int, i0: int, surf: Surface) -> np.ndarray:
    """March the level set ``theta_j = v`` over the fan mesh from p (on path k0, segment i0) to the
    far edge (parameter index T-1).  Vertices above the level are those with ``theta_j >= v``."""
    K, T, n = V.shape
    val = V[..., j]
    up = val >= v

    def crossing(a, b):
        va, vb = val[a], val[b]
        if va == vb:
            return V[a].copy()
        u = (v - va) / (vb - va)
        q = V[a] + u * (V[b] - V[a])
        q[j] = v
        return q

    # entry edge on the nominal path: the crossed segment nearest p
    cands = [(abs(i - i0), i) for i in range(T - 1) if up[k0, i] != up[k0, i + 1]]
    if not cands:
        raise SolverFailedError("internal error: the level set does not cross the nominal path", status="recovery")
    _, ie = min(cands)
    # direction toward the nearest node on H_j
    hs = np.flatnonzero(surf.crossing == j)
    if len(hs) == 0:
        raise SolverFailedError(f"internal error: the surface has no node on H_{j}", status="recovery")
    h = int(hs[np.argmin(np.abs(hs - k0))])
    direction = 1 if h > k0 else -1
    pts = [p.copy()]
    # a triangle is (quad k, l, which): which 0 -> (A,B,C) = ((k,l),(k+1,l),(k+1,l+1)); 1 -> (A,C,D)
    edge = ((k0, ie), (k0, ie + 1))
    k = k0 if direction > 0 else k0 - 1
    if not 0 <= k < K - 1:
        raise SolverFailedError("internal error: the level set leaves the surface", status="recovery")
    tri = (k, ie, 1 if direction > 0 else 0)  # the triangle on that side holding the entry edge
    for _ in range(4 * K * T + 10):
        kq, l, w = tri
        A, B, C, D = (kq, l), (kq + 1, l), (kq + 1, l + 1), (kq, l + 1)
        verts = (A, B, C) if w == 0 else (A, C, D)
        edges = [(verts[0], verts[1]), (verts[1], verts[2]), (verts[2], verts[0])]
        nxt = None
        for e in edges:
            if set(e) == set(edge):
                continue
            if up[e[0]] != up[e[1]]:
                nxt = e
                break
        if nxt is None:
            raise SolverFailedError("internal error: lost the level set", status="recovery")
        pts.append(crossing(*nxt))
        a, b = sorted(nxt)
        edge = nxt
        # far edge reached?
        if a[1] == T - 1 and b[1] == T - 1:
            return np.array(pts)
        # neighbour across the edge
        if w == 0:
            if set(nxt) == {A, B}:  # rung l: quad (kq, l-1) triangle 1
                if l == 0:
                    break
                tri = (kq, l - 1, 1)
            elif set(nxt) == {B, C}:  # path kq+1: next strip, triangle 1
                if kq + 1 >= K - 1:
                    break
                tri = (kq + 1, l, 1)
            else:  # diagonal
                tri = (kq, l, 1)
        else:
            if set(nxt) == {C, D}:  # rung l+1
                tri = (kq, l + 1, 0)
            elif set(nxt) == {A, D}:  # path kq: previous strip, triangle 0
                if kq == 0:
                    break
                tri = (kq - 1, l, 0)
            else:
                tri = (kq, l, 0)
    raise SolverFailedError("internal error: the level set left the surface before the goal segment", status="recovery")
