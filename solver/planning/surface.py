"""The failure surface of [ft-path-planning] ("A Computational Feasibility Study of Failure-Tolerant Path
Planning", Sec. III-B, eq. (7)), the sufficient condition, and its proofs.

On the *window* of ``gamma_g`` between a first and a last crossing that together meet every failure
hyperplane (the part of ``gamma_g`` inside the failure hypercube V), a fan of monotonic paths runs
from ``theta_s`` to every node of the window (the samples plus the exact crossing nodes): straight
lines, or quadratic Béziers whose control point lies in the box spanned by ``theta_s`` and the node.
The triangle mesh between consecutive paths at matching parameters is the surface S.

Why S guarantees the goal (the argument the recovery follows)
------------------------------------------------------------
Every path ``P_k`` of the fan is monotonic in every joint.  Let joint j lock at a point p of S with
value ``v = p_j``; v lies between ``theta_s,j`` and ``g_k,j`` for the path through p.  The window
holds a node ``g_h`` on ``H_j`` (``g_h,j = theta_s,j``).  Walking the node index from k toward h,
``g_i,j - v`` keeps the sign of ``g_k,j - v`` until it changes at some m with ``g_m`` at or before
``g_h`` (intermediate value theorem along ``gamma_g``).  For every path strictly between, v lies
strictly between the path's end values, so (monotonicity) the path crosses the level v exactly once;
the level set ``{theta_j = v}`` of the piecewise-linear mesh therefore runs from p across those
paths, never reaches the apex ``theta_s`` (where ``theta_j = theta_s,j != v``), and leaves S through
the far edge between ``g_{m-1}`` and ``g_m``.  There the manifold point with ``theta_j = v`` between
the two nodes (locked-joint IK) is the goal configuration of the recovery
(:mod:`ftplan.solver.planning.recovery` marches this level set triangle by triangle).  For r >= 2
(the goal curve of :mod:`ftplan.solver.planning.goal_curve`, on an r-dimensional M_g) the
locked-joint manifold point is no longer unique; the recovery takes the least-norm Newton
correction with the locked joint fixed, and :func:`chords_free` proves exactly that correction.

Soundness (nothing between samples may hide a contact)
-------------------------------------------------------
Each triangle of S lies in the box of its three corners; it is proven free by the box lemma of
:mod:`ftplan.solver.planning.common`, refined by midpoint subdivision (4 sub-triangles) where the
test fails but no corner touches an obstacle (conservative advancement in two dimensions).  The far
edge is joined to the manifold by the short locked-joint correction, proven free by
:func:`corrections_free` (a clearance lower bound along each chord against the size of the
corrections).  That the corrections exist is checked at the chord's samples (Newton converges
there); a near plan's chord, which may start at a singular configuration of the locked arm, is
certified at every point (:func:`newton_certificates`).  The goal segments' chords are not: next
to an extremum of a joint along M_g the failure hyperplane is tangent to M_g and no certificate of
this kind can hold, even where the corrections exist.  Paths are checked
with :meth:`ftplan.solver.planning.common.Environment.segments_free` (the one-dimensional version
of the same lemma).  Every proof uses the one clearance of
:class:`~ftplan.solver.planning.common.Environment` (obstacles, scenes and self-collision).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ftplan.solver.deadline import check_deadline, time_budget
from ftplan.solver.errors import TimeBudgetExceededError
from ftplan.solver.kinematics.model import Kinematics, kinematics
from ftplan.solver.manifolds.projection import polish_many, task_tolerance
from ftplan.solver.planning import joint_box
from ftplan.solver.planning.common import Environment, clearances
from ftplan.solver.planning.steps import Pair, crossings
from ftplan.solver.planning.types import Arc, PlanOptions, Surface, SurfaceStats
from ftplan.solver.robots import Robot
from ftplan.solver.units import DEG

#: configurations the triangle subdivision may evaluate per surface before giving up (not proven)
_TRIANGLE_BUDGET = 30_000
#: sample points per goal-segment chord for the correction proof
_CHORD_SAMPLES = 9
#: shortest window [rad of joint space along gamma_g] the fan is built on: shorter ones (start and
#: goal closer than one step) make sliver triangles whose level sets rounding may break
MIN_WINDOW_RAD = 1e-6
#: the rejection of a surface (or window) whose fan has no path inside the joint constraints
REJECT_BOX = "nominal_outside_joint_constraints"
#: the rejection of a (start, window) pair whose start configuration is outside the joint constraints
REJECT_START = "start_outside_joint_constraints"
#: proven chords of the goal segment, by the bytes of their end nodes (shared across the pairs of a plan)
ChordCache = dict[tuple[bytes, bytes], bool]


def _window_crossings(
    robot: Robot, U: np.ndarray, theta_s: np.ndarray, lo: float, hi: float
) -> tuple[np.ndarray, list[tuple[float, int]]] | None:
    """The crossing nodes of a window: per joint, the lift whose crossings of ``theta_s,i`` lie in
    the window (closest to theta_s if several); returns (the per-joint shift of the chart, the
    crossings as (position, joint)), or None when some joint has no crossing in the window."""
    shift = np.zeros(robot.n)
    cross_nodes: list[tuple[float, int]] = []
    for i in range(robot.n):
        cands = [(p, k) for p, k in crossings(robot, U[:, i], theta_s[i], i) if lo - 1e-12 <= p <= hi + 1e-12]
        if not cands:
            return None
        ks = sorted({k for _, k in cands}, key=lambda k: abs(k))
        k = ks[0]
        shift[i] = -2 * math.pi * k
        cross_nodes += [(p, i) for p, kk in cands if kk == k]
    return shift, cross_nodes


def _node_positions(lo: float, hi: float, cross_nodes: list[tuple[float, int]]) -> tuple[np.ndarray, np.ndarray]:
    """The positions along the arc of a window's nodes: the samples inside the window (label -1)
    and the crossing nodes (label i), sorted by (position, label) as the tuples were (lexsort is
    stable like Python's sort); returns (positions, labels)."""
    samples = np.arange(math.ceil(lo), math.floor(hi) + 1, dtype=float)
    pos = np.concatenate([samples, np.array([p for p, _ in cross_nodes], dtype=float)])
    lab = np.concatenate([np.full(len(samples), -1, dtype=np.int64), np.array([i for _, i in cross_nodes], dtype=np.int64)])
    order = np.lexsort((lab, pos))
    return pos[order], lab[order]


def _polished_nodes(
    kin: Kinematics, Us: np.ndarray, pos: np.ndarray, lab: np.ndarray, theta_s: np.ndarray, xp: np.ndarray
) -> tuple[np.ndarray, list[Exception | None]]:
    """The configurations of the nodes at ``pos`` on the lifted samples ``Us``, polished onto M_g
    all at once (a sample itself is not polished; a crossing node keeps theta_s on its joint);
    returns (the nodes, each node's projection error or None)."""
    # start points: q = Us[a] + f (Us[a + 1] - Us[a]) with a = floor(p), f = p - a, or the sample
    # Us[min(a, N-1)] when f < 1e-12 or a + 1 >= N; a crossing node then takes theta_s on its joint
    N = len(Us)
    at = np.floor(pos).astype(np.int64)
    f = pos - at
    on_sample = (f < 1e-12) | (at + 1 >= N)
    nxt = np.minimum(at + 1, N - 1)
    Q = np.where(on_sample[:, None], Us[np.minimum(at, N - 1)], Us[np.minimum(at, N - 1)] + f[:, None] * (Us[nxt] - Us[np.minimum(at, N - 1)]))
    crossing = lab >= 0
    Q[np.flatnonzero(crossing), lab[crossing]] = theta_s[lab[crossing]]
    errors: list[Exception | None] = [None] * len(Q)
    idx = np.flatnonzero(crossing | ~on_sample)
    if len(idx):
        fixed: list[int | None] = [int(lab[i]) if lab[i] >= 0 else None for i in idx.tolist()]
        Q[idx], errs = polish_many(kin, Q[idx], xp, fixed)
        for r, e in zip(idx.tolist(), errs):
            errors[r] = e
    return Q, errors


def _nodes_on_manifold(robot: Robot, kin: Kinematics, Q: np.ndarray, xp: np.ndarray, errors: list[Exception | None]) -> bool:
    """Whether every node lies on M_g: the first node with a failed projection raises (as the
    one-by-one projection did), the first with a task error above 1e-7 reach (or not finite) ends
    the window (False), whichever comes first."""
    res = kin.residuals(Q, xp)
    bound = 1e-7 * max(robot.reach, 1.0)
    rough = np.sqrt(np.sum(res * res, axis=1))  # within a few ulps of each node's norm
    unsure = ~(rough < bound * (1 - 1e-9)) | ~np.isfinite(rough)
    failed_at = [k for k, e in enumerate(errors) if e is not None]
    for k in sorted(set(failed_at) | set(np.flatnonzero(unsure).tolist())):
        failed = errors[k]
        if failed is not None:
            raise failed
        err = float(np.linalg.norm(np.ascontiguousarray(res[k])))
        if not np.isfinite(err) or err > bound:
            return False
    return True


def _merged_nodes(robot: Robot, Q: np.ndarray, lab: np.ndarray, per_joint: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The window's nodes and labels after consecutive nodes closer than 1e-12 (max norm) merge
    (the exact differences, loop only then); for r >= 2 every joint keeps a label (:func:`_cover_labels`)."""
    close = np.max(np.abs(Q[1:] - Q[:-1]), axis=1, initial=0.0) < 1e-12 if len(Q) > 1 else np.zeros(0, bool)
    if not close.any():
        nodes_arr, labels_arr = Q, lab
        if robot.r >= 2 and not set(range(robot.n)) <= set(labels_arr.tolist()):
            merged_sets = [{int(x)} if x >= 0 else set() for x in labels_arr.tolist()]
            return nodes_arr, np.array(_cover_labels(labels_arr.tolist(), merged_sets, robot.n), dtype=int)
        return nodes_arr, labels_arr.astype(int)
    nodes: list[np.ndarray] = []
    labels: list[int] = []
    merged: list[set[int]] = []  # every crossing label that fell on each node
    for k, lab_k in enumerate(lab.tolist()):
        q = Q[k]
        if nodes and np.max(np.abs(q - nodes[-1])) < 1e-12:
            # one label per node: the later crossing's (r = 1); for r >= 2, where the goal curve may
            # run inside a hyperplane, the joint with fewer crossing nodes keeps it
            if lab_k >= 0 and (robot.r == 1 or labels[-1] < 0 or per_joint[lab_k] < per_joint[labels[-1]]):
                labels[-1] = lab_k
            if lab_k >= 0:
                merged[-1].add(lab_k)
            continue
        nodes.append(q)
        labels.append(lab_k)
        merged.append({lab_k} if lab_k >= 0 else set())
    if robot.r >= 2 and not set(range(robot.n)) <= set(labels):
        labels = _cover_labels(labels, merged, robot.n)
    return np.array(nodes), np.array(labels, dtype=int)


def node_configs(
    robot: Robot, arc: Arc, theta_s: np.ndarray, window: tuple[float, float], xp: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """Nodes of a window: exact crossing nodes (locked-joint IK onto M_g) and the samples between,
    in the chart lifted so that every crossing value equals ``theta_s,i`` (per-joint shift)."""
    kin = kinematics(robot)
    lo, hi = window
    U = arc.samples
    lifted = _window_crossings(robot, U, theta_s, lo, hi)
    if lifted is None:
        return None
    shift, cross_nodes = lifted
    Us = U + shift
    per_joint = np.bincount([i for _, i in cross_nodes], minlength=robot.n)
    pos, lab = _node_positions(lo, hi, cross_nodes)
    Q, errors = _polished_nodes(kin, Us, pos, lab, theta_s, xp)
    if not _nodes_on_manifold(robot, kin, Q, xp, errors):
        return None
    return _merged_nodes(robot, Q, lab, per_joint)


def _cover_labels(labels: list[int], merged: list[set[int]], n: int) -> list[int]:
    """Relabel merged nodes (r >= 2) so that as many joints as possible own a node: a maximum
    matching of joints to the nodes whose merged crossings include them (augmenting paths), each
    matched node taking its joint's label; the other nodes keep theirs.  Every label stays one of
    the hyperplanes its node lies on (within the 1e-12 of the merge), as before."""
    owner: dict[int, int] = {}  # node -> joint

    def augment(j: int, seen: set[int]) -> bool:
        for i, labs in enumerate(merged):
            if j in labs and i not in seen:
                seen.add(i)
                if i not in owner or augment(owner[i], seen):
                    owner[i] = j
                    return True
        return False

    for j in range(n):
        augment(j, set())
    return [owner.get(i, lab) for i, lab in enumerate(labels)]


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


def _channels_prove(env: Environment, ends: list[np.ndarray], W: np.ndarray, pieces: bool) -> np.ndarray:
    """(R,) bool: proven free by the clearance's channels (:meth:`Environment.channel_clearances`,
    each 1-Lipschitz in its own motion bound ``W @ lever_k``), where the one clearance with every
    joint's lever arm did not prove it.  ``pieces``: segments between ``ends = [a, b]`` (R, n), proven
    when ``c_k(a) + c_k(b) > |b - a| @ lever_k`` for every channel k (the lemma of
    :func:`ftplan.solver.geometry.arm.segments_free_by`, channel by channel); else boxes of widths ``W``
    (R, n) with corners ``ends``, proven when ``max over the corners of c_k > W @ lever_k`` for every
    k (the box lemma, channel by channel).  Since c = min over k of c_k, every point is free."""
    levers = env.channel_levers()
    R = len(W)
    if levers is None or not R:
        return np.zeros(R, dtype=bool)
    ch = env.channel_clearances(np.concatenate(ends)).reshape(len(ends), R, -1)
    bound = W @ levers.T  # (R, channels)
    if pieces:
        return np.all((ch > 0).all(axis=0) & (ch.sum(axis=0) > bound), axis=1)
    return np.all((ch > 0).all(axis=0) & (ch.max(axis=0) > bound), axis=1)


def _paths_free(robot: Robot, P: np.ndarray, env: Environment, step: float, C: np.ndarray | None = None) -> np.ndarray:
    """(B, T, n) polylines -> (B,) proven free.  With the vertex clearances ``C`` (B, T) known, a
    segment is proven at once when ``c_a + c_b > sum_i lever_i |b_i - a_i|`` (the lemma of
    :func:`ftplan.solver.geometry.arm.segments_free`); only the others are refined by conservative advancement."""
    B, T, n = P.shape
    if C is None:
        C = clearances(robot, P.reshape(-1, n), env).reshape(B, T)
    if np.all(C == np.inf):  # nothing to collide with
        return np.ones(B, dtype=bool)
    lever = kinematics(robot).lever_arms
    d = np.abs(np.diff(P, axis=1)) @ lever  # (B, T-1) motion bounds
    ok = (C[:, :-1] > 0) & (C[:, 1:] > 0) & (C[:, :-1] + C[:, 1:] > d)
    bad_vertex = ~np.all(C > 0, axis=1)
    todo = np.argwhere(~ok & ~bad_vertex[:, None])
    if len(todo):
        a = P[todo[:, 0], todo[:, 1]]
        b = P[todo[:, 0], todo[:, 1] + 1]
        by_channel = _channels_prove(env, [a, b], np.abs(b - a), pieces=True)
        ok[todo[by_channel, 0], todo[by_channel, 1]] = True
        todo, a, b = todo[~by_channel], a[~by_channel], b[~by_channel]
    if len(todo):
        chk = env.segments_free(a, b, max_step=step)
        ok[todo[:, 0], todo[:, 1]] = chk.free
    return ok.all(axis=1) & ~bad_vertex


def _triangles_free(robot: Robot, V: np.ndarray, C: np.ndarray, env: Environment, depth: int) -> tuple[bool, bool]:
    """Prove every triangle of the fan mesh free.  Returns (proven, point_sampled_ok) where the
    second says what a plain vertex check (all vertex clearances > 0) would have accepted.

    The triangles of the strip between paths k and k + 1 at parameters t, t + 1 are ``(A, B, C)``
    and ``(A, C, D)`` with ``A = V[k, t]``, ``B = V[k + 1, t]``, ``C = V[k + 1, t + 1]``, ``D = V[k,
    t + 1]``.  Each is proven by the box lemma of :func:`~ftplan.solver.planning.common.box_free`
    (``max(c0, c1, c2) > sum_i lever_i (max - min of the corners' theta_i)``), else cut at its edge
    midpoints into four (up to ``depth`` times, within :data:`_TRIANGLE_BUDGET` evaluations).  The
    corners are kept as three (R, n) arrays (the maxima and minima over three corners taken
    elementwise: exact, the same values as the reductions of ``box_free``)."""
    K, T, n = V.shape
    point_ok = bool(np.all(C > 0))
    if K < 2:
        return point_ok, point_ok
    A = V[:-1, :-1].reshape(-1, n)
    B_ = V[1:, :-1].reshape(-1, n)
    Cc = V[1:, 1:].reshape(-1, n)
    D = V[:-1, 1:].reshape(-1, n)
    cA, cB, cC, cD = C[:-1, :-1].reshape(-1), C[1:, :-1].reshape(-1), C[1:, 1:].reshape(-1), C[:-1, 1:].reshape(-1)
    p0, p1, p2 = np.concatenate([A, A]), np.concatenate([B_, Cc]), np.concatenate([Cc, D])
    q0, q1, q2 = np.concatenate([cA, cA]), np.concatenate([cB, cC]), np.concatenate([cC, cD])
    lever = kinematics(robot).lever_arms
    evaluations = _TRIANGLE_BUDGET
    for _ in range(depth + 1):
        check_deadline("the failure surface's triangle proofs")
        if (q0 <= 0).any() or (q1 <= 0).any() or (q2 <= 0).any():
            return False, point_ok
        W = np.maximum(np.maximum(p0, p1), p2) - np.minimum(np.minimum(p0, p1), p2)
        bad = ~(np.maximum(np.maximum(q0, q1), q2) > W @ lever)
        if bad.any() and env.channel_levers() is not None:
            idx = np.flatnonzero(bad)
            evaluations -= 3 * len(idx)
            bad[idx[_channels_prove(env, [p0[idx], p1[idx], p2[idx]], W[idx], pieces=False)]] = False
        if not bad.any():
            return True, point_ok
        p0, p1, p2, q0, q1, q2 = p0[bad], p1[bad], p2[bad], q0[bad], q1[bad], q2[bad]
        evaluations -= 3 * len(p0)
        if evaluations < 0:
            return False, point_ok
        # midpoint subdivision: 4 sub-triangles each
        m01 = 0.5 * (p0 + p1)
        m12 = 0.5 * (p1 + p2)
        m20 = 0.5 * (p2 + p0)
        cm = clearances(robot, np.concatenate([m01, m12, m20]), env)
        R = len(p0)
        c01, c12, c20 = cm[:R], cm[R : 2 * R], cm[2 * R :]
        p0, p1, p2 = np.concatenate([p0, m01, m20, m01]), np.concatenate([m01, p1, m12, m12]), np.concatenate([m20, m12, p2, m20])
        q0, q1, q2 = np.concatenate([q0, c01, c20, c01]), np.concatenate([c01, q1, c12, c12]), np.concatenate([c20, c12, q2, c20])
    return False, point_ok


def _locked_solve(J: np.ndarray, e: np.ndarray) -> np.ndarray:
    """The Newton steps ``J dq = e`` of one batch (K, n-1, n-1): a singular matrix anywhere makes
    the batch a least-squares step (one configuration) or NaN (several)."""
    try:
        return np.linalg.solve(J, e[..., None])[..., 0]
    except np.linalg.LinAlgError:
        if len(J) == 1:
            return np.linalg.lstsq(J.reshape(-1, J.shape[-1]), e.reshape(-1), rcond=None)[0][None]
        return np.full(J.shape[:2], np.nan)


def locked_project_many(robot: Robot, Q: np.ndarray, xp: np.ndarray, joints: list[int], iters: int) -> np.ndarray:
    """Batched Newton onto the manifold with joint j held fixed, for each j of ``joints``: ``Q``
    (K, n) -> (len(joints), K, n).  For r = 1 a square system per step; for r >= 2 the least-norm
    steps ``J_free^+ e`` (the correction the recovery makes, by the same iteration as
    :func:`ftplan.solver.manifolds.projection.polish`), a joint's batch stopping once all its errors are below
    ``1e-3`` of the task tolerance.  Every iteration evaluates the task errors and Jacobians of all
    the batches in one call; the steps are solved per joint's batch.  The time budget
    (:mod:`ftplan.solver.deadline`) is checked before every iteration."""
    kin = kinematics(robot)
    K, n = Q.shape
    out = np.repeat(np.array(Q, dtype=float)[None], len(joints), axis=0)  # (B, K, n)
    frees = [[i for i in range(n) if i != j] for j in joints]
    done = np.zeros(len(joints), dtype=bool)
    tol = 1e-3 * task_tolerance(robot)
    if robot.r == 1:
        return _locked_newton_square(kin, out, xp, frees, iters)
    for _ in range(iters):
        check_deadline("the locked-joint projections")
        e, J = kin.residuals_jacobians(out.reshape(-1, n), xp)
        e = e.reshape(len(joints), K, -1)
        J = J.reshape(len(joints), K, J.shape[1], n)
        for b, free in enumerate(frees):
            if done[b] or np.max(np.abs(e[b]), initial=0.0) < tol:
                done[b] = True
                continue
            out[b][:, free] += _least_norm_steps(J[b][:, :, free], e[b])
        if done.all():
            break
    return out


def _locked_newton_square(kin: Kinematics, out: np.ndarray, xp: np.ndarray, frees: list[list[int]], iters: int) -> np.ndarray:
    """The r = 1 iteration of :func:`locked_project_many` on ``out`` (B, K, n), in place: ``iters``
    times, per row of batch b, ``q[free_b] += dq`` with ``J_free dq = e``, every system solved
    alone (one ``np.linalg.solve`` of all the batches' systems, :func:`_locked_solve` per batch
    when a matrix is singular: the same systems, the same solve, the same additions).  The
    free columns of every row's Jacobian are gathered, and the steps added, by one precomputed
    flat index each (a few numpy calls per iteration: the arithmetic is small, the calls are not)."""
    B, K, n = out.shape
    if B * K == 0 or iters <= 0:
        return out
    m = n - 1
    flat = out.reshape(-1)
    cols = np.array(frees, dtype=np.int64)  # (B, m)
    rows = np.arange(B * K, dtype=np.int64)
    jcols = np.repeat(cols, K, axis=0)  # (B K, m) free joints per configuration
    # J (B K, m, n) flat at [row, i, cols[row, c]] -> Jf (B K, m, m); out flat at [row, cols[row, c]]
    gather = ((rows[:, None, None] * m + np.arange(m)[None, :, None]) * n + jcols[:, None, :]).reshape(-1)
    scatter = (rows[:, None] * n + jcols).reshape(-1)
    for _ in range(iters):
        check_deadline("the locked-joint projections")
        e, J = kin.residuals_jacobians(out.reshape(-1, n), xp)
        Jf = J.reshape(-1)[gather].reshape(B, K, m, m)
        try:
            step = np.linalg.solve(Jf, e.reshape(B, K, m)[..., None])[..., 0]
        except np.linalg.LinAlgError:
            step = np.stack([_locked_solve(Jf[b], e.reshape(B, K, m)[b]) for b in range(B)])
        flat[scatter] += step.reshape(-1)
    return out


def locked_project(robot: Robot, Q: np.ndarray, xp: np.ndarray, j: int, iters: int = 6) -> np.ndarray:
    """:func:`locked_project_many` for the one joint ``j``: (K, n) -> (K, n)."""
    return locked_project_many(robot, np.asarray(Q, dtype=float), xp, [j], iters)[0]


def _least_norm_steps(J: np.ndarray, e: np.ndarray) -> np.ndarray:
    """(K, m, p) Jacobians with m < p and (K, m) errors -> the least-norm steps ``J^+ e``, (K, p):
    ``J^T (J J^T)^{-1} e`` (full row rank), the pseudo-inverse where ``J J^T`` is singular."""
    try:
        y = np.linalg.solve(J @ J.transpose(0, 2, 1), e[..., None])[..., 0]
        return np.einsum("kmi,km->ki", J, y)
    except np.linalg.LinAlgError:
        return np.einsum("kim,km->ki", np.linalg.pinv(J), e)


def corrections_free(robot: Robot, nodes: np.ndarray, xp: np.ndarray, env: Environment, cache: ChordCache | None = None) -> bool:
    """Prove the final corrections free: from a point c of the far edge (the chord between two
    consecutive nodes) the recovery moves, with the locked joint fixed, to the manifold point q*
    next to it.  Sampling each chord at 9 points gives a lower bound of the clearance along it
    (``(c0 + c1 - delta) / 2`` per piece); every correction stays within ``eps`` (per joint: twice
    the largest correction computed at the samples, for every joint j) of its chord point, so the
    corrections are free when that bound exceeds ``sum_i lever_i eps_i``."""
    if len(nodes) < 2:
        return True
    if cache is not None:
        keys = [(a_.tobytes(), b_.tobytes()) for a_, b_ in zip(nodes[:-1], nodes[1:])]
        known = [cache.get(k) for k in keys]
        if any(v is False for v in known):
            return False
        todo = [i for i, v in enumerate(known) if v is None]
        if not todo:
            return True
        ok = chords_free(robot, nodes[:-1][todo], nodes[1:][todo], xp, env)
        for i, v in zip(todo, ok):
            cache[keys[i]] = bool(v)
        return bool(np.all(ok))
    return bool(np.all(chords_free(robot, nodes[:-1], nodes[1:], xp, env)))


def newton_certificates(robot: Robot, chord: np.ndarray, xp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kantorovich certificates for the locked-joint corrections from every point of the chords.

    ``chord`` (R, M, n): M equally spaced samples of each of R straight chords.  For a point c of a
    chord, within ``delta`` (half the sample spacing) of a sample c_k, and a locked joint j, let
    ``F(q_free) = e(c with q_free)`` (the task error, joint j held at c_j) and ``L`` the Lipschitz
    bound of the Jacobian (:meth:`~ftplan.solver.robots.tasks.TaskKind.jacobian_lipschitz`).  By Weyl's
    inequality ``s = sigma_min(J_free(c)) >= sigma_min(J_free(c_k)) - L delta``, and by Taylor's
    theorem along the chord (step ``d``, ``c = c_k + t d``, ``|t| <= 1/2``, the error's linear part
    convex in t, so largest at an end) ``|e(c)| <= max(|e_k|, |e_k - J_k d / 2|, |e_k + J_k d / 2|) + L delta^2 / 2
    =: e_bar``.  For r = 1 (J_free square) the Kantorovich theorem with ``beta = 1 / s``,
    ``eta <= e_bar / s`` and ``h = beta L eta <= 1/2``, i.e. ``2 L e_bar <= s^2``, gives a solution of
    F = 0 within ``rho = 2 e_bar / s`` of c to which Newton's iteration from c converges.  For r >= 2
    (the least-norm step ``J_free^+ e``) its form for the Moore-Penrose Newton iteration needs a bound
    of ``|J_free^+|`` on the whole ball: with ``8 L e_bar <= s^2`` the smallest singular value stays above
    ``s / 2`` within ``rho = 4 e_bar / s`` of c, so ``beta = 2 / s`` there and ``h <= 1/2``.  This is
    what a recovery computes from c, so the certificate makes the
    correction exist and bounds its size at *every* chord point, not only at the samples; near a
    singularity of the locked arm (an elbow stretched or folded, a tangency of M_g to the failure
    hyperplane) it fails, and so does the proof.

    Exact for the position tasks and the planar pose (their Jacobian is the error's derivative).
    For the spatial pose and axis tasks the orientation rows are the geometric Jacobian's joint
    axes, the error's derivative only at the target, so the iteration is a quasi-Newton one and
    the certificate holds to first order in the orientation error (small on a near plan's chord).

    Returns (R,) bool (every point of the chord certified for every joint) and (R,) rho [rad] (the
    largest correction radius over the chord's samples and joints; inf where not certified)."""
    R, M, n = chord.shape
    kin = kinematics(robot)
    L = robot.task_kind.jacobian_lipschitz(kin.lever_arms)
    flat = chord.reshape(-1, n)
    E, J = kin.residuals_jacobians(flat, xp)
    half = np.repeat((chord[:, -1] - chord[:, 0]) / (2 * max(M - 1, 1)), M, axis=0)  # (R M, n): d / 2
    delta = np.linalg.norm(half, axis=1)
    Jh = np.einsum("kmn,kn->km", J, half)
    e_lin = np.maximum(np.linalg.norm(E, axis=1), np.maximum(np.linalg.norm(E - Jh, axis=1), np.linalg.norm(E + Jh, axis=1)))
    e_bar = e_lin + L * delta**2 / 2
    # h <= 1/2 at c (square) or on the ball (least norm), and the radius the solution lies within
    factor, radius = (2.0, 2.0) if robot.r == 1 else (8.0, 4.0)
    rho = np.zeros(R * M)
    ok = np.isfinite(e_bar)
    for j in range(n):
        free = [i for i in range(n) if i != j]
        sv = np.linalg.svd(np.nan_to_num(J[:, :, free]), compute_uv=False)
        s = sv[:, -1] - L * delta
        good = (s > 0) & (factor * L * e_bar <= s * s)
        ok &= good
        rho = np.maximum(rho, np.where(good, radius * e_bar / np.where(s > 0, s, 1.0), np.inf))
    ok_r = np.all(ok.reshape(R, M), axis=1)
    return ok_r, np.where(ok_r, rho.reshape(R, M).max(axis=1), np.inf)


def chords_free(robot: Robot, a: np.ndarray, b: np.ndarray, xp: np.ndarray, env: Environment, certify: bool = False) -> np.ndarray:
    """Per chord (a_r, b_r): the correction proof of :func:`corrections_free`, (R,) bool: the
    locked-joint corrections computed at the chord's samples converge, and none meets an obstacle
    or leaves the joint limits.  ``certify``: also every correction from every point of the chord
    exists within the Kantorovich radius (:func:`newton_certificates`), which then bounds its size.
    The near plan certifies (its chord may start at a singular configuration of the locked arm,
    where the corrections do not exist); the goal segments' chords, between neighbouring samples
    of M_g, do not (the certificate cannot hold next to an extremum of a joint along M_g, where the
    hyperplane is tangent to M_g: module docstring, "Soundness")."""
    lever = kinematics(robot).lever_arms
    R, n = a.shape
    u = np.linspace(0.0, 1.0, _CHORD_SAMPLES)
    chord = a[:, None, :] + u[None, :, None] * (b - a)[:, None, :]  # (R, M, n)
    if certify:
        certified, rho = newton_certificates(robot, chord, xp)
        if not certified.any():
            return certified
    else:
        certified, rho = np.ones(R, dtype=bool), np.zeros(R)
    flat = chord.reshape(-1, n)
    cl = clearances(robot, flat, env).reshape(R, -1)
    delta = np.abs(np.diff(chord, axis=1)) @ lever  # (R, M-1)
    lower = np.min((cl[:, :-1] + cl[:, 1:] - delta) / 2, axis=1)
    ok = certified & np.all(cl > 0, axis=1) & (lower > 0)
    if not ok.any():
        return ok
    idx = np.flatnonzero(ok)
    sub = chord[idx].reshape(-1, n)
    Qall = locked_project_many(robot, sub, xp, list(range(n)), iters=12)  # (n, len(sub), n)
    errs = np.linalg.norm(kinematics(robot).residuals(Qall.reshape(-1, n), xp), axis=1).reshape(n, len(idx), -1)
    # every joint's corrections converged at every sample; eps: per joint i, the largest |dq_i| over
    # the locked joints and the samples (a maximum: exact in any order; NaN counts as infinite)
    conv = np.all(np.isfinite(errs) & (errs <= 1e-6 * max(robot.reach, 1.0)), axis=(0, 2))
    dq = np.nan_to_num(np.abs(Qall - sub[None]), nan=np.inf)
    eps = dq.reshape(n, len(idx), -1, n).max(axis=(0, 2))
    # every correction stays within the certified radius of its chord point (and, as measured,
    # within twice the largest correction at the samples): the larger of the two bounds it
    reach = np.maximum(2 * eps, rho[idx, None])
    ok[idx] = conv & (lower[idx] > reach @ lever)
    if np.any(robot.limited):
        # inside the limits when the chord's range widened by that bound is (a chord end on a
        # limit, e.g. at the +-pi seam of a joint limited to [-pi, pi], is proven only when no
        # correction crosses it)
        lim = np.asarray(robot.limited)
        lo = np.minimum(a[idx], b[idx]) - reach
        hi = np.maximum(a[idx], b[idx]) + reach
        inside = (lo >= robot.lower - 1e-9) & (hi <= robot.upper + 1e-9)
        ok[idx] &= np.all(inside | ~lim, axis=1)
    return ok


def _sorted_halton(count: int, n: int) -> np.ndarray:
    """The control points of the quadratic candidates (in the box of ``theta_s`` and the node):
    ``count`` Halton points, nearest the straight line first."""
    U = _halton(count, n)
    return U[np.argsort(np.abs(U - 0.5).sum(axis=1), kind="stable")]  # nearest the straight line first


def _free_vertex_curves(
    robot: Robot, theta_s: np.ndarray, g: np.ndarray, U: np.ndarray, t: np.ndarray, step: float, env: Environment, stats: SurfaceStats
) -> tuple[np.ndarray, np.ndarray] | None:
    """The quadratic candidates to the node ``g`` whose vertices are all free, with their vertex
    clearances (every candidate counted in ``stats.paths_tried``); None when no candidate is dense
    at ``step``."""
    P = _quadratic_candidates(theta_s, g, U, t, step)
    if P is None:
        return None
    Cp = clearances(robot, P.reshape(-1, P.shape[-1]), env).reshape(P.shape[:2])
    pv = np.all(Cp > 0, axis=1)
    stats.paths_tried += len(P)
    return P[pv], Cp[pv]


def _coarse_rejection(
    robot: Robot, nodes: np.ndarray, V: np.ndarray, N: int, xp: np.ndarray, env: Environment, options: PlanOptions,
    cache: ChordCache | None,
) -> str | None:
    """Phase 0 of :func:`failure_surface`: the goal-segment corrections (cached per chord across
    pairs), and a coarse look at the fan; the rejection, or None."""
    K, n = nodes.shape
    if not corrections_free(robot, nodes, xp, env, cache):
        return "goal_segment_not_proven"
    coarse = V[:, :: max(1, N // 12)]
    Cc = clearances(robot, coarse.reshape(-1, n), env).reshape(K, -1)
    if np.count_nonzero(~np.all(Cc > 0, axis=1)) > options.max_quadratic_share * K + 2:
        return "too_many_blocked_paths"
    return None


def _blocked_curves(
    robot: Robot, theta_s: np.ndarray, nodes: np.ndarray, t: np.ndarray, step: float, C0: np.ndarray, vertex_ok: np.ndarray,
    env: Environment, options: PlanOptions, stats: SurfaceStats,
) -> dict[int, tuple[np.ndarray, np.ndarray]] | None:
    """Phase 1 of :func:`failure_surface`, for the straight paths with a blocked vertex: their
    quadratic candidates with free vertices (and those vertices' clearances) by node, the deepest
    contact first; None (the rejection counted in ``stats``) when too many are blocked or a node has
    no such candidate.  The time budget is checked per blocked path."""
    K, n = nodes.shape
    quad: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    if vertex_ok.all():
        return quad
    blocked = np.flatnonzero(~vertex_ok)
    if len(blocked) > options.max_quadratic_share * K + 2:
        stats.reject("too_many_blocked_paths")
        return None
    U = _sorted_halton(options.quadratic_candidates, n)
    # the deepest contact first: the node most likely to have no free monotonic path
    for k in blocked[np.argsort(C0[blocked].min(axis=1), kind="stable")]:
        check_deadline("the failure surface's curved paths")
        cands = _free_vertex_curves(robot, theta_s, nodes[k], U, t, step, env, stats)
        if cands is None:
            stats.reject("no_dense_quadratic")
            return None
        if not len(cands[0]):
            stats.reject("no_free_path")  # no monotonic path with free vertices to this node
            return None
        quad[int(k)] = cands
    return quad


def _proven_paths(
    robot: Robot, theta_s: np.ndarray, nodes: np.ndarray, t: np.ndarray, step: float, V: np.ndarray, C0: np.ndarray,
    straight: np.ndarray, vertex_ok: np.ndarray, quad: dict[int, tuple[np.ndarray, np.ndarray]], env: Environment,
    options: PlanOptions, stats: SurfaceStats,
) -> bool:
    """Phase 2 of :func:`failure_surface`: the sound checks of the straight paths with free
    vertices; every other path is replaced (in ``V``, its vertex clearances in ``C0``, ``straight``
    cleared) by its first proven free quadratic candidate.  False (with the rejection counted,
    except when no candidate is dense) when some node has none.  The time budget is checked per path
    replaced."""
    n = nodes.shape[1]
    free = np.zeros(len(nodes), dtype=bool)
    if vertex_ok.any():
        free[vertex_ok] = _paths_free(robot, V[vertex_ok], env, step, C0[vertex_ok])
    U_q = None
    for k in np.flatnonzero(~free):
        check_deadline("the failure surface's curved paths")
        cands: tuple[np.ndarray, np.ndarray] | None = quad.get(int(k))
        if cands is None:  # straight path had free vertices but a contact in between
            if U_q is None:
                U_q = _sorted_halton(options.quadratic_candidates, n)
            cands = _free_vertex_curves(robot, theta_s, nodes[k], U_q, t, step, env, stats)
            if cands is None:
                return False
        if len(cands[0]) == 0:
            stats.reject("no_free_path")
            return False
        ok = _paths_free(robot, cands[0], env, step, cands[1])  # all candidates in one vectorized check
        if not ok.any():
            stats.reject("no_free_path")
            return False
        pick = int(np.argmax(ok))
        V[k] = cands[0][pick]  # the first proven free, in candidate order
        C0[k] = cands[1][pick]  # its vertex clearances
        straight[k] = False
    return True


def _strip_proven(
    robot: Robot, V: np.ndarray, C0: np.ndarray, straight: np.ndarray, env: Environment, options: PlanOptions, stats: SurfaceStats
) -> bool:
    """Phase 3 of :func:`failure_surface`: the triangles between consecutive paths proven free (the
    rejection counted in ``stats`` when not)."""
    K, N1, n = V.shape
    if straight.all() or env.discs() is not None:
        # the clearance of V's vertices: C0 with the chosen curves' rows (the disc clearance is
        # computed configuration by configuration, the same bits in any batch: geometry.clearance)
        C = C0
    else:
        C = clearances(robot, V.reshape(-1, n), env).reshape(K, N1)
    proven, point_ok = _triangles_free(robot, V, C, env, options.subdivision_depth)
    if not proven:
        if point_ok:
            stats.rejected_by_sound_check += 1
        stats.reject("strip_blocked")
    return proven


def _nominal_index(robot: Robot, V: np.ndarray, options: PlanOptions, stats: SurfaceStats) -> int | None:
    """Phase 4 of :func:`failure_surface`: the index of the nominal path, the shortest of the fan
    (inside the joint constraints, when given: None, the rejection counted, when none is)."""
    K = len(V)
    lengths = np.linalg.norm(np.diff(V, axis=1), axis=2).sum(axis=1)
    box = options.joint_constraints
    if box is not None:
        # the nominal path: the shortest fan path inside the joint constraints (joint_box)
        ok = np.array([joint_box.path_inside(robot, box, V[k]) for k in range(K)])
        if not ok.any():
            stats.box_violation = stats.box_violation or joint_box.describe(robot, box, V[int(np.argmin(lengths))])
            stats.reject(REJECT_BOX)
            return None
        lengths = np.where(ok, lengths, np.inf)
    return int(np.argmin(lengths))


def failure_surface(
    robot: Robot,
    theta_s: np.ndarray,
    nodes: np.ndarray,
    labels: np.ndarray,
    xp: np.ndarray,
    env: Environment,
    options: PlanOptions,
    stats: SurfaceStats,
    cache: ChordCache | None = None,
) -> Surface | None:
    """Build and prove the fan surface from ``theta_s`` to the window's nodes (step 4), or None.
    The time budget (:mod:`ftplan.solver.deadline`) is checked between its phases, per blocked
    path and inside the clearances and proofs: past it, :class:`TimeBudgetExceededError`."""
    step = options.step_deg * DEG
    K, n = nodes.shape
    reach = np.linalg.norm(nodes - theta_s, axis=1).max()
    # matching parameters for every path; 30 % spare so that curved (quadratic) paths stay dense
    N = max(1, math.ceil(1.3 * reach / step))
    t = np.linspace(0.0, 1.0, N + 1)
    V = theta_s + t[None, :, None] * (nodes - theta_s)[:, None, :]
    straight = np.ones(K, dtype=bool)
    stats.paths_tried += K
    # 0. goal-segment corrections (cached per chord across pairs), and a coarse look at the fan
    rejection = _coarse_rejection(robot, nodes, V, N, xp, env, options, cache)
    if rejection is not None:
        stats.reject(rejection)
        return None
    # 1. vertex clearances: straight paths, then quadratic candidates for the blocked
    C0 = clearances(robot, V.reshape(-1, n), env).reshape(K, N + 1)
    vertex_ok = np.all(C0 > 0, axis=1)
    quad = _blocked_curves(robot, theta_s, nodes, t, step, C0, vertex_ok, env, options, stats)
    if quad is None:
        return None
    # 2. sound checks of the straight paths with free vertices, curves for the others
    if not _proven_paths(robot, theta_s, nodes, t, step, V, C0, straight, vertex_ok, quad, env, options, stats):
        return None
    # 3. the triangles between the paths, 4. the nominal path
    if not _strip_proven(robot, V, C0, straight, env, options, stats):
        return None
    nominal = _nominal_index(robot, V, options, stats)
    if nominal is None:
        return None
    return Surface(V, straight, nodes, labels, nominal)


@dataclass
class SurfaceFound:
    """A proven surface with the pair it was built for: the start configuration, the goal arc and
    the window's length along the arc [deg]."""

    surface: Surface
    theta_s: np.ndarray
    arc: Arc
    window_length_deg: float


def sufficient_condition(
    robot: Robot,
    starts: np.ndarray,
    arcs: list[Arc],
    pairs: Sequence[Pair],
    xp: np.ndarray,
    env: Environment,
    options: PlanOptions,
    stats: SurfaceStats,
    deadline: float,
) -> SurfaceFound | None:
    """Step 5 (eq. (7)): try the pairs in order (at most ``options.max_pairs``, repeated pairs
    skipped) until one gives a proven :func:`failure_surface`; a window must be at least
    :data:`MIN_WINDOW_RAD` long and hold a node on every failure hyperplane (the recovery argument
    follows the level set to one).  Counts ``stats.pairs_tried``;
    raises :class:`TimeBudgetExceededError` when ``time.perf_counter()`` passes ``deadline``:
    between the pairs, and inside a pair's proofs (a :func:`~ftplan.solver.deadline.time_budget`
    scope: one window's fan of thousands of paths can take minutes)."""
    with time_budget(options.time_limit_s, deadline=deadline):
        return _pair_search(robot, starts, arcs, pairs, xp, env, options, stats, deadline)


def _pair_search(
    robot: Robot,
    starts: np.ndarray,
    arcs: list[Arc],
    pairs: Sequence[Pair],
    xp: np.ndarray,
    env: Environment,
    options: PlanOptions,
    stats: SurfaceStats,
    deadline: float,
) -> SurfaceFound | None:
    tried = 0
    last_key = None
    chord_cache: ChordCache = {}
    box = options.joint_constraints
    start_ok = None if box is None else joint_box.inside(robot, box, starts)
    for L, s, a, w in pairs:
        if tried >= options.max_pairs:
            break
        key = (s, a, round(w[0], 9), round(w[1], 9))
        if key == last_key:
            continue
        last_key = key
        if start_ok is not None and not start_ok[s]:
            assert box is not None  # start_ok is computed from the box
            # the nominal path starts at theta_s: outside the joint constraints it is no candidate (not counted in pairs_tried)
            stats.box_violation = stats.box_violation or "the start configuration " + joint_box.start_reason(robot, box, starts[s])
            stats.reject(REJECT_START)
            continue
        if time.perf_counter() > deadline:
            raise TimeBudgetExceededError(
                f"planning ran past its time budget of {options.time_limit_s:g} s after {tried} (start, goal segment) pairs",
                time_limit_s=options.time_limit_s,
            )
        tried += 1
        stats.pairs_tried = tried
        if L < MIN_WINDOW_RAD:
            stats.reject("window_degenerate")
            continue
        theta_s = starts[s]
        nodes = node_configs(robot, arcs[a], theta_s, w, xp)
        if nodes is None:
            continue
        if box is not None and not joint_box.inside(robot, box, nodes[0]).any():
            # no fan path can end inside the box (a path from theta_s inside it does when its node is)
            d = np.linalg.norm(nodes[0] - theta_s, axis=1)
            stats.box_violation = stats.box_violation or joint_box.describe(
                robot, box, np.stack([theta_s, nodes[0][int(np.argmin(d))]]), "the path to the nearest goal node"
            )
            stats.reject(REJECT_BOX)
            continue
        if not np.all(np.isin(np.arange(robot.n), nodes[1])):
            # crossing nodes closer than 1e-12 were merged: some H_j has no node of its own, and
            # the recovery argument needs one per joint (start and goal closer than one step)
            stats.reject("hyperplane_without_node")
            continue
        surf = failure_surface(robot, theta_s, nodes[0], nodes[1], xp, env, options, stats, chord_cache)
        if surf is not None:
            return SurfaceFound(surf, theta_s, arcs[a], L / DEG)
    return None
