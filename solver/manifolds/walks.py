"""Walks on a pre-image M ([joint-constraints]'s ranges, any redundancy): from nodes of the certified
:class:`~ftplan.solver.manifolds.graph.Graph`, each step a certified, attached chord, so that one joint
rises (or falls) until a local extremum, a joint limit or a certificate that fails, or toward another
node (joining two seeds' parts).  The ranges built on them are :mod:`~ftplan.solver.manifolds.preimage`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ftplan.solver.manifolds.certificate import NODE_TOL, gram_solve, limits, project, sigma_min_sq
from ftplan.solver.manifolds.graph import Graph
from ftplan.solver.units import TWO_PI

__all__ = ["walk"]

#: largest, first and smallest path step [rad]
STEP_MAX = 0.25
STEP_FIRST = 0.05
STEP_MIN = 1e-3
#: a tangent direction shorter than this is a stationary point (a local extremum of theta_j)
STATIONARY = 1e-7


# ------------------------------------------------------------------------------------------
# walks on M: rising / falling theta_j, and toward another node
# ------------------------------------------------------------------------------------------
@dataclass
class _Walkers:
    """The walkers of :func:`walk`, per walker: its joint, sign and target node (the arguments;
    ``towards`` where the target is a node), the node it is at, its step [rad], whether it still
    walks, why it stopped, whether its last rejected step overshot an extremum, whether its last
    step was rejected, and how far its joint has travelled [rad]."""

    joint: np.ndarray
    sign: np.ndarray
    target: np.ndarray
    towards: np.ndarray
    cur: np.ndarray
    step: np.ndarray
    active: np.ndarray
    reason: np.ndarray
    overshoot: np.ndarray
    rejected: np.ndarray
    travelled: np.ndarray


def walk(
    graph: Graph, start: np.ndarray, joint: np.ndarray, sign: np.ndarray, target: np.ndarray, max_iterations: int,
    deadline: float | None,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Walk from nodes ``start`` (W,) on M, each step a certified, attached chord.  Walker w with
    ``target[w] < 0`` moves so that ``sign[w] * theta_joint[w]`` rises; with ``target[w] >= 0`` it
    moves toward that node (its last chord ending on it).  Returns the end node of each walker,
    why it stopped (:data:`~ftplan.solver.manifolds.preimage.STOP_REASONS`, ``"connected"`` / ``"stuck"`` for walks to a node) and the
    iterations."""
    robot = graph.robot
    lo, hi = limits(robot)
    W = len(start)
    cur = np.asarray(start, dtype=np.int64).copy()
    active = np.array([graph.ref_ok[c] for c in cur], dtype=bool)
    reason = np.array(["budget"] * W, dtype=object)
    reason[~active] = "not_certified"
    wk = _Walkers(joint, sign, target, target >= 0, cur, np.full(W, STEP_FIRST), active, reason, np.zeros(W, dtype=bool),
                  np.zeros(W, dtype=bool), np.zeros(W))
    it = 0
    while wk.active.any() and it < max_iterations:
        if deadline is not None and time.perf_counter() > deadline:
            break
        it += 1
        A = np.flatnonzero(wk.active)
        nid = wk.cur[A]
        th, G = graph.theta[nid], graph.G[nid]
        asc = ~wk.towards[A]
        e, dvec, hold = _direction(graph, wk, A, th, G, asc, lo, hi)
        dn = np.linalg.norm(dvec, axis=1)
        own = np.zeros(len(A), dtype=bool)
        own[asc] = hold[np.flatnonzero(asc), joint[A][asc]]
        dist = np.where(asc, np.inf, np.linalg.norm(e, axis=1))
        stop = own | (dn < STATIONARY * np.where(asc, 1.0, np.maximum(dist, 1e-300)))
        for k in np.flatnonzero(stop):
            wk.reason[A[k]] = ("limit" if own[k] else "extremum") if asc[k] else "stuck"
        wk.active[A[stop]] = False
        go = ~stop
        if not go.any():
            continue
        A, nid, th, dvec, dn, hold, asc, dist = A[go], nid[go], th[go], dvec[go], dn[go], hold[go], asc[go], dist[go]
        _step(graph, wk, A, nid, th, G[go], dvec, dn, hold, asc, dist, lo, hi)
    return wk.cur, wk.reason, it


def _direction(
    graph: Graph, wk: _Walkers, A: np.ndarray, th: np.ndarray, G: np.ndarray, asc: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The walkers ``A``'s wish ``e`` (rising: the unit vector of the joint, with its sign; toward a
    node: the difference to it), its projection ``dvec`` onto the null space of the residual's
    Jacobian ``G`` over the joints not held, and the joints held (at a limit the projection would
    cross, added one round at a time)."""
    n = graph.robot.n
    e = np.zeros((len(A), n))
    e[np.flatnonzero(asc), wk.joint[A][asc]] = wk.sign[A][asc]
    if (~asc).any():
        e[~asc] = graph.theta[wk.target[A][~asc]] - th[~asc]
    at_lo, at_hi = th <= lo, th >= hi
    hold = np.zeros((len(A), n), dtype=bool)
    for _ in range(n):
        D = ~hold
        GD = G * D[:, None, :]
        y = gram_solve(GD, np.einsum("kmn,kn->km", GD, e * D))
        dvec = (e - np.einsum("kmn,km->kn", GD, y)) * D
        push = ((at_lo & (dvec < 0)) | (at_hi & (dvec > 0))) & ~hold
        if not push.any():
            break
        hold |= push
    return e, dvec, hold


def _step(
    graph: Graph, wk: _Walkers, A: np.ndarray, nid: np.ndarray, th: np.ndarray, G: np.ndarray, dvec: np.ndarray, dn: np.ndarray,
    hold: np.ndarray, asc: np.ndarray, dist: np.ndarray, lo: np.ndarray, hi: np.ndarray,
) -> None:
    """One step of the walkers ``A`` (at nodes ``nid``, configurations ``th``, Jacobians ``G``) along
    ``dvec``: the predictor of their step length, projected onto M with the joints ``hold`` held; a
    walker whose target is within the step takes the chord straight to it.  Attaches the certified
    chords (:meth:`Graph.connect`) and updates ``wk``: a walker that gained moves to its new node
    (its step doubled after two accepted steps in a row), one that did not halves its step and
    stops below :data:`STEP_MIN`."""
    robot, cert, pg = graph.robot, graph.cert, graph.pg
    joint, sign, target = wk.joint, wk.sign, wk.target
    h = wk.step[A]
    direct = ~asc & (dist <= h)  # the target within one step: the chord straight to it
    pred = np.clip(th + (h / dn)[:, None] * dvec, lo, hi)
    new, gn, Gn = project(robot, cert, pg, pred, hold)
    conv = np.linalg.norm(gn, axis=1) <= NODE_TOL * max(robot.reach, 1.0)
    rows = np.arange(len(A))
    gain = np.where(asc, sign[A] * (new[rows, joint[A]] - th[rows, joint[A]]), 0.0)
    if (~asc).any():
        tgt = graph.theta[target[A]]
        gain = np.where(asc, gain, dist - np.linalg.norm(new - tgt, axis=1))
    okp = conv & (gain > 1e-13) & np.all(np.isfinite(new), axis=1)
    okp &= ~direct
    accepted = np.zeros(len(A), dtype=bool)
    s_start = np.sqrt(np.maximum(sigma_min_sq(G * (~hold)[:, None, :]), 0.0))
    if direct.any():
        kd = np.flatnonzero(direct)
        done = graph.connect(nid[kd], target[A[kd]], s_start[kd])
        for kk, ok_ in zip(kd, done):
            if ok_:
                accepted[kk] = True
                wk.cur[A[kk]] = target[A[kk]]
                wk.reason[A[kk]] = "connected"
                wk.active[A[kk]] = False
    if okp.any():
        kp = np.flatnonzero(okp)
        ids = graph.add(new[kp], gn[kp], Gn[kp])
        done = graph.connect(nid[kp], ids, s_start[kp])
        for kk, ok_, i_new in zip(kp, done, ids):
            if not ok_:
                continue
            accepted[kk] = True
            w = A[kk]
            if asc[kk]:
                wk.travelled[w] += abs(new[kk, joint[w]] - th[kk, joint[w]])
            wk.cur[w] = i_new
            if not wk.rejected[w]:  # grow only after two accepted steps in a row
                wk.step[w] = min(STEP_MAX, 2 * wk.step[w])
            wk.rejected[w] = False
            if asc[kk] and robot.continuous[joint[w]] and wk.travelled[w] >= TWO_PI:
                wk.reason[w] = "full_turn"
                wk.active[w] = False
    for kk in np.flatnonzero(~accepted):
        w = A[kk]
        if not wk.active[w]:
            continue
        wk.overshoot[w] = bool(conv[kk] and gain[kk] <= 1e-13 and not direct[kk])
        wk.rejected[w] = True
        wk.step[w] /= 2
        if wk.step[w] < STEP_MIN:
            wk.reason[w] = ("extremum" if wk.overshoot[w] else "not_certified") if asc[kk] else "stuck"
            wk.active[w] = False
