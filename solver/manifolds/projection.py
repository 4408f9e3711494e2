"""Newton projections onto a pre-image ``f^{-1}(x*)``: :func:`polish` (least-squares Newton steps,
optionally with one joint held), :func:`polish_many` (the same for many rows at once, their
least-squares steps stacked by :func:`lstsq_many`), :func:`least_norm_newton` (least-norm steps,
batched), and :func:`task_tolerance`, the residual accepted as 'on the manifold'.  Used by the
tracers of both papers ([ft-path-planning], [joint-constraints]) and by the planners.
"""

from __future__ import annotations

import numpy as np

from ftplan.solver.kinematics.model import Kinematics
from ftplan.solver.robots import Robot

__all__ = ["least_norm_newton", "lstsq_many", "polish", "polish_many", "task_tolerance"]


def task_tolerance(robot: Robot) -> float:
    """Residual norm accepted as 'on the manifold': 1e-9 of the reach (position units)."""
    return 1e-9 * max(robot.reach, 1.0)


def polish(
    kin: Kinematics,
    theta: np.ndarray,
    xp: np.ndarray,
    fixed: int | None = None,
    iters: int = 8,
    rcond: float | None = None,
    max_step: float | None = None,
) -> np.ndarray:
    """Newton projection onto the manifold, optionally keeping joint ``fixed`` constant: minimum-norm
    least-squares steps (``lstsq`` with ``rcond``: singular values below ``rcond`` of the largest are
    left alone).  ``max_step`` [rad] shortens a step whose largest joint change exceeds it, keeping
    the projection local where the free joints' Jacobian is nearly singular (a planar 3R arm with the
    elbow locked folded at +-pi: joints 0 and 2 move the tip alike, and a plain step divides a task
    error of 1e-8 by a singular value of 1e-9)."""
    th = np.array(theta, dtype=float)
    n = len(th)
    free = [j for j in range(n) if j != fixed]
    for _ in range(iters):
        e, J = kin.at("res_jac", th, xp)
        e = np.asarray(e).ravel()
        J = np.asarray(J)
        if np.linalg.norm(e) < 1e-3 * task_tolerance(kin.robot):
            break
        Jf = J[:, free]
        dq = np.linalg.lstsq(Jf, e, rcond=rcond)[0]
        if max_step is not None and (big := float(np.abs(dq).max())) > max_step:
            dq *= max_step / big
        th[free] += dq
    return th


def lstsq_many(A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """The minimum-norm least-squares solutions ``x_k`` of ``A[k] x = b[k]`` (K, p) for every k of
    ``A`` (K, m, p) and ``b`` (K, m), from one stacked SVD (``np.linalg.svd``, LAPACK ``dgesdd`` per
    matrix): ``x = V diag(1 / s) U^T b`` over the singular values ``s > rcond s_max``, ``rcond = eps
    max(m, p)``, the cut of ``np.linalg.lstsq(A[k], b[k], rcond=None)`` (LAPACK ``dgelsd``, also an
    SVD).  The two are backward stable solutions of the same problem, so they agree within rounding
    amplified by the conditioning, ``|x - x_lstsq| <~ eps (kappa |x| + kappa^2 |r| / |A|)`` (``kappa``
    the ratio of the extreme kept singular values, ``r`` the residual), wherever no singular value
    lies near the cut (tests/solver/manifolds/test_manifolds.py); not bit for bit.  Each matrix is decomposed alone,
    so a row's solution does not depend on the others in the stack.  A row it cannot answer (a
    non-finite entry, an SVD that does not converge) is NaN: the caller then solves that one with
    ``lstsq``.  None for input that is not a non-empty stack."""
    A = np.asarray(A, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if A.ndim != 3 or b.ndim != 2 or 0 in A.shape or b.shape != A.shape[:2]:
        return None
    K, m, p = A.shape
    x = np.full((K, p), np.nan)
    rows = np.flatnonzero(np.all(np.isfinite(A), axis=(1, 2)) & np.all(np.isfinite(b), axis=1))
    if not len(rows):
        return x
    try:
        U, S, Vt = np.linalg.svd(A[rows], full_matrices=False)  # (k, m, r), (k, r), (k, r, p), r = min(m, p)
    except np.linalg.LinAlgError:  # some matrix did not converge: each alone (the same per-matrix call)
        for r in rows.tolist():
            got = lstsq_many(A[r : r + 1], b[r : r + 1]) if len(rows) > 1 else None
            if got is not None:
                x[r] = got[0]
        return x
    keep = S > (np.finfo(np.float64).eps * max(m, p)) * S[:, :1]
    inv = np.where(keep, 1.0 / np.where(keep, S, 1.0), 0.0)
    c = np.matmul(b[rows, None, :], U)[:, 0] * inv  # (k, r): (U^T b) / s
    x[rows] = np.matmul(c[:, None, :], Vt)[:, 0]
    return x


def polish_many(
    kin: Kinematics, Q: np.ndarray, xp: np.ndarray, fixed: list[int | None], iters: int = 8
) -> tuple[np.ndarray, list[Exception | None]]:
    """:func:`polish` of each row of ``Q`` (K, n) with its own ``fixed`` joint, the task errors and
    Jacobians of the rows still moving evaluated in one call per iteration; each row takes exactly
    the steps :func:`polish` takes, to rounding.  The least-squares steps of the rows with the same
    number of free joints are one :func:`lstsq_many` call (the minimum-norm solution as ``lstsq``
    gives it, within rounding amplified by the Jacobian's conditioning; a row it declines takes
    ``lstsq``), so a row's iterates agree with :func:`polish`'s to that rounding and both reach
    the same task tolerance: Newton's iteration contracts such differences once near the manifold
    (a row that does not converge is not contracted, and may end elsewhere).  A row's result does
    not depend on the other rows.  Returns the rows and, per row, the exception its least-squares
    step raised (that row then stops; None: none)."""
    out = np.array(Q, dtype=float)
    n = out.shape[1]
    frees = [[j for j in range(n) if j != f] for f in fixed]
    errors: list[Exception | None] = [None] * len(out)
    active = np.ones(len(out), dtype=bool)
    tol = 1e-3 * task_tolerance(kin.robot)
    for _ in range(iters):
        rows = np.flatnonzero(active)
        if not len(rows):
            break
        E, J = kin.residuals_jacobians(out[rows], xp)
        moving: dict[int, list[int]] = {}  # number of free joints -> positions in rows
        for i, r in enumerate(rows.tolist()):
            if np.linalg.norm(np.ascontiguousarray(E[i])) < tol:
                active[r] = False
            else:
                moving.setdefault(len(frees[r]), []).append(i)
        for pos in moving.values():
            cols = np.array([frees[rows[i]] for i in pos], dtype=np.intp)  # (k, p)
            sel = np.array(pos, dtype=np.intp)
            Jf = np.take_along_axis(J[sel], cols[:, None, :], axis=2)  # (k, m, p): Jr[:, frees[r]]
            dqs = lstsq_many(Jf, E[sel])
            for k, i in enumerate(pos):
                r = int(rows[i])
                if dqs is not None and np.all(np.isfinite(dqs[k])):
                    dq = dqs[k]
                else:
                    try:
                        dq = np.linalg.lstsq(J[i][:, frees[r]], np.ascontiguousarray(E[i]), rcond=None)[0]
                    except (np.linalg.LinAlgError, ValueError) as exc:
                        errors[r], active[r] = exc, False
                        continue
                out[r, frees[r]] += dq
    return out, errors


def least_norm_newton(
    kin: Kinematics, X: np.ndarray, xp: np.ndarray, iters: int, tol: float, fixed: np.ndarray | None = None
) -> np.ndarray:
    """Up to ``iters`` least-norm Newton steps on each row of ``X`` (K, n) [rad]:
    ``theta_free += J_f^T (J_f J_f^T)^{-1} e`` with ``J_f`` the Jacobian's columns of the free joints
    (all of them, or all but ``fixed[k]`` for row k, which then stays where it is).  A row stops
    once ``|e| < tol`` [length].  Every step is one kinematics evaluation and one stacked solve for
    the rows still moving; where a ``J_f J_f^T`` is singular, that row's step is the least-squares
    one.  A row's steps depend on that row alone, so it takes the same steps in any batch."""
    out = np.array(X, dtype=float)
    n = kin.robot.n
    free = None
    if fixed is not None:
        free = np.array([[i for i in range(n) if i != j] for j in range(n)], dtype=np.int64)[np.asarray(fixed, dtype=np.int64)]
    active = np.ones(len(out), dtype=bool)
    with np.errstate(all="ignore"):
        for _ in range(iters):
            rows = np.flatnonzero(active)
            if not len(rows):
                break
            E, J = kin.residuals_jacobians(out[rows], xp)
            conv = np.linalg.norm(E, axis=1) < tol
            active[rows[conv]] = False
            rows, E, J = rows[~conv], E[~conv], J[~conv]
            if not len(rows):
                break
            if free is not None:
                J = np.take_along_axis(J, free[rows][:, None, :], axis=2)  # (R, m, n - 1)
            A = J @ J.transpose(0, 2, 1)
            try:
                y = np.linalg.solve(A, E[..., None])[..., 0]
            except np.linalg.LinAlgError:
                y = np.stack([_solve_or_lstsq(A[i], E[i]) for i in range(len(rows))])
            step = np.einsum("kmi,km->ki", J, y)
            if free is None:
                out[rows] += step
            else:
                out[rows[:, None], free[rows]] += step
    return out


def _solve_or_lstsq(A: np.ndarray, e: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.solve(A[None], e[None, :, None])[0, :, 0]
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(A, e, rcond=None)[0]
