"""Two degrees of redundancy ([joint-constraints], eqs. (7)-(10)): the spiral over a self-motion surface.

A linearly increasing spiral ``r = gamma phi`` walked on the surface:
``dtheta = v (sin(psi) v_{n-1} + cos(psi) v_n) + J^+ (x* - x)`` with the null-space basis
``(v_{n-1}, v_n)`` carried continuously from step to step by the smallest rotation (the
orthonormal basis of the new null space closest to the previous one: the polar factor of
``N^T B``, which is what eqs. (9)-(10) compute with their sign rule).
"""

from __future__ import annotations

import numpy as np

from ftplan.solver.kinematics.model import SPIRAL_CHUNK, Kinematics
from ftplan.solver.manifolds.types import Component
from ftplan.solver.robots import fold_into_limits, joint_difference, normalize, within_limits, wrap_angle
from ftplan.solver.units import DEG, TWO_PI

__all__ = ["spiral_component"]

#: a spiral turn with at most this fraction of samples in unvisited cells adds nothing new
_SPIRAL_NEW_FRACTION = 0.01
_SPIRAL = f"spiral:{SPIRAL_CHUNK}"


def _null_basis(J: np.ndarray, r: int) -> np.ndarray:
    return np.linalg.svd(J)[2][-r:].T  # (n, r)


def spiral_component(
    kin: Kinematics,
    seed: np.ndarray,
    xp: np.ndarray,
    h: float,
    spacing: float,
    max_steps: int,
) -> Component:
    """Walk the linearly increasing spiral ``r = gamma phi`` ([joint-constraints], eq. (7)) over the surface.

    ``spacing`` = ``2 pi gamma`` is the distance between successive turns [rad], ``h`` = ``v`` the
    step along the spiral [rad].  Samples are folded into the joint limits (the same physical
    configuration).  On a compact surface the growing spiral eventually wraps over parts it has
    already visited; the walk stops when two consecutive full turns add almost nothing new (at
    least 99 % of their samples fall in joint-space cells of side ``2 spacing`` visited by earlier
    turns, after at least 6 turns), or after ``max_steps``.  Steps are one compiled CasADi function
    (:meth:`Kinematics.spiral_step`) accumulated over chunks.
    """
    robot = kin.robot
    n = robot.n
    gamma = spacing / TWO_PI
    B = _null_basis(kin.at("jac", seed)[0], 2)
    phi0 = TWO_PI  # start one turn out (r = spacing) so the first heading is well defined
    state = np.concatenate([seed, B.reshape(-1, order="F"), [phi0]])
    out = [seed[None, :]]
    visited = np.zeros(0, dtype=np.int64)  # sorted keys of visited cells
    turn_keys: list[np.ndarray] = []
    mult = (np.int64(1_000_003) ** np.arange(n, dtype=np.int64)).astype(np.int64)
    quiet = 0
    turns = 0
    next_turn = phi0 + TWO_PI
    steps = 0
    done = False
    while steps < max_steps and not done:
        S = kin.at(_SPIRAL, state, xp, h, gamma)[0]
        steps += S.shape[1]
        finite = np.all(np.isfinite(S), axis=0)
        if not np.all(finite):
            k = int(np.argmax(~finite))
            out.append(fold_into_limits(robot, S[:n, :k].T))
            break
        th = fold_into_limits(robot, S[:n].T)
        # joint-space cells of side `2 spacing` on the torus, hashed to one integer per sample
        keys = (np.floor(wrap_angle(th) / (2 * spacing)).astype(np.int64) * mult).sum(axis=1)
        phis = S[3 * n]
        start = 0
        for k in map(int, np.flatnonzero(phis >= next_turn)):
            if phis[k] < next_turn:
                continue
            turn_keys.append(keys[start : k + 1])
            start = k + 1
            tk = np.concatenate(turn_keys)
            new = int(np.count_nonzero(~np.isin(tk, visited, assume_unique=False)))
            quiet = quiet + 1 if new <= _SPIRAL_NEW_FRACTION * len(tk) else 0
            visited = np.union1d(visited, tk)
            turn_keys = []
            turns += 1
            next_turn += TWO_PI
            if quiet >= 2 and turns >= 6:
                th = th[: k + 1]
                done = True
                break
        if not done:
            turn_keys.append(keys[start:])
        out.append(th)
        state = S[:, -1]
    samples = np.concatenate(out)
    length = float(np.linalg.norm(joint_difference(robot, samples[:-1], samples[1:]), axis=1).sum())
    inside = within_limits(robot, samples, tol=0.0)
    err = np.linalg.norm(kin.residuals(samples, xp), axis=1)
    return Component(
        samples=normalize(robot, samples),
        closed=done,
        length_deg=length / DEG,
        max_error=float(err.max()),
        dimension=2,
        step=h,
        in_limits=inside,
    )
