"""The first, one-node-at-a-time versions of planning functions that now run vectorised, kept as
references for the tests (each test asserts the vectorised function returns the same bits)."""

from __future__ import annotations

import math

import numpy as np
from ftplan.solver.kinematics import kinematics
from ftplan.solver.manifolds import polish_many, task_tolerance
from ftplan.solver.planning.steps import crossings
from ftplan.solver.planning.surface import _cover_labels, _least_norm_steps
from ftplan.solver.planning.types import Arc
from ftplan.solver.robots import Robot


def node_configs_loop(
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
        cands = [(p, k) for p, k in crossings(robot, U[:, i], theta_s[i], i) if lo - 1e-12 <= p <= hi + 1e-12]
        if not cands:
            return None
        ks = sorted({k for _, k in cands}, key=lambda k: abs(k))
        k = ks[0]
        shift[i] = -2 * math.pi * k
        cross_nodes += [(p, i) for p, kk in cands if kk == k]
    Us = U + shift
    per_joint = np.bincount([i for _, i in cross_nodes], minlength=robot.n)
    positions: list[tuple[float, int]] = [(float(p), -1) for p in range(math.ceil(lo), math.floor(hi) + 1)]
    positions += cross_nodes
    positions.sort()
    # start points of the nodes, polished all at once (a sample itself is not polished)
    starts, fixed, moving = [], [], []
    for p, lab in positions:
        a = int(math.floor(p))
        f = p - a
        if f < 1e-12 or a + 1 >= len(Us):
            q = Us[min(a, len(Us) - 1)].copy()
        else:
            q = Us[a] + f * (Us[a + 1] - Us[a])
        if lab >= 0:
            q[lab] = theta_s[lab]
        starts.append(q)
        fixed.append(lab if lab >= 0 else None)
        moving.append(lab >= 0 or not (f < 1e-12 or a + 1 >= len(Us)))
    Q = np.array(starts).reshape(-1, robot.n)
    errors: list[Exception | None] = [None] * len(Q)
    idx = np.flatnonzero(moving)
    if len(idx):
        Q[idx], errs = polish_many(kin, Q[idx], xp, [fixed[i] for i in idx])
        for r, e in zip(idx.tolist(), errs):
            errors[r] = e
    res = kin.residuals(Q, xp)
    nodes: list[np.ndarray] = []
    labels: list[int] = []
    merged: list[set[int]] = []  # every crossing label that fell on each node
    for k, (_, lab) in enumerate(positions):
        failed = errors[k]
        if failed is not None:
            raise failed  # as the one-by-one projection raised it, at the first node it reached
        q = Q[k]
        err = float(np.linalg.norm(np.ascontiguousarray(res[k])))
        if not np.isfinite(err) or err > 1e-7 * max(robot.reach, 1.0):
            return None
        if nodes and np.max(np.abs(q - nodes[-1])) < 1e-12:
            # one label per node: the later crossing's (r = 1); for r >= 2, where the goal curve may
            # run inside a hyperplane, the joint with fewer crossing nodes keeps it
            if lab >= 0 and (robot.r == 1 or labels[-1] < 0 or per_joint[lab] < per_joint[labels[-1]]):
                labels[-1] = lab
            if lab >= 0:
                merged[-1].add(lab)
            continue
        nodes.append(q)
        labels.append(lab)
        merged.append({lab} if lab >= 0 else set())
    if robot.r >= 2 and not set(range(robot.n)) <= set(labels):
        labels = _cover_labels(labels, merged, robot.n)
    return np.array(nodes), np.array(labels, dtype=int)




def _locked_solve_loop(J: np.ndarray, e: np.ndarray) -> np.ndarray:
    """The Newton steps ``J dq = e`` of one batch (K, n-1, n-1): a singular matrix anywhere makes
    the batch a least-squares step (one configuration) or NaN (several)."""
    try:
        return np.linalg.solve(J, e[..., None])[..., 0]
    except np.linalg.LinAlgError:
        if len(J) == 1:
            return np.linalg.lstsq(J.reshape(-1, J.shape[-1]), e.reshape(-1), rcond=None)[0][None]
        return np.full(J.shape[:2], np.nan)


def _locked_solve_all_loop(J: np.ndarray, e: np.ndarray, frees: list[list[int]]) -> list[np.ndarray]:
    """The square Newton steps (r = 1) of every joint's batch b, its Jacobians ``J[b]`` (K, n-1, n)
    restricted to the free joints ``frees[b]``: one solve of all the batches' systems together (each
    system is solved alone, so the steps are those of one solve per batch), or, when a matrix is
    singular, :func:`_locked_solve` per batch."""
    Jf = np.stack([J[b][:, :, free] for b, free in enumerate(frees)])
    try:
        return list(np.linalg.solve(Jf, e[..., None])[..., 0])
    except np.linalg.LinAlgError:
        return [_locked_solve_loop(Jf[b], e[b]) for b in range(len(frees))]


def locked_project_many_loop(robot: Robot, Q: np.ndarray, xp: np.ndarray, joints: list[int], iters: int) -> np.ndarray:
    """Batched Newton onto the manifold with joint j held fixed, for each j of ``joints``: ``Q``
    (K, n) -> (len(joints), K, n).  For r = 1 a square system per step; for r >= 2 the least-norm
    steps ``J_free^+ e`` (the correction the recovery makes, by the same iteration as
    :func:`ftplan.solver.manifolds.polish`), a joint's batch stopping once all its errors are below
    ``1e-3`` of the task tolerance.  Every iteration evaluates the task errors and Jacobians of all
    the batches in one call; the steps are solved per joint's batch."""
    kin = kinematics(robot)
    K, n = Q.shape
    out = np.repeat(np.array(Q, dtype=float)[None], len(joints), axis=0)  # (B, K, n)
    frees = [[i for i in range(n) if i != j] for j in joints]
    done = np.zeros(len(joints), dtype=bool)
    tol = 1e-3 * task_tolerance(robot)
    for _ in range(iters):
        e, J = kin.residuals_jacobians(out.reshape(-1, n), xp)
        e = e.reshape(len(joints), K, -1)
        J = J.reshape(len(joints), K, J.shape[1], n)
        if robot.r == 1:
            for b, (free, step) in enumerate(zip(frees, _locked_solve_all_loop(J, e, frees))):
                out[b][:, free] += step
            continue
        for b, free in enumerate(frees):
            if done[b] or np.max(np.abs(e[b]), initial=0.0) < tol:
                done[b] = True
                continue
            out[b][:, free] += _least_norm_steps(J[b][:, :, free], e[b])
        if done.all():
            break
    return out


