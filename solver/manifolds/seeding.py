"""Seeds of the self-motion tracers (both papers) and the connectivity of seeds to a traced component.

- Multi-start inverse kinematics (:func:`ik_solutions`): one CasADi graph of damped Newton
  iterations mapped over many random seeds (:func:`random_configurations`, the draws remembered).
- :func:`shifted_seeds`: for an arc cut by the limit of a joint whose limits are wider than its
  period, the same configuration one turn over, on another piece of the pre-image.
- :func:`connected_many` (r = 2): whether a null-space walk from a seed reaches a traced spiral,
  so that the seed lies on that component and need not be traced again.
"""

from __future__ import annotations

import math

import numpy as np

from ftplan.solver.errors import SolverFailedError
from ftplan.solver.kinematics.cache import LRU
from ftplan.solver.kinematics.model import Kinematics, kinematics
from ftplan.solver.manifolds.projection import least_norm_newton, task_tolerance
from ftplan.solver.manifolds.tracing import distance_to_polyline
from ftplan.solver.manifolds.types import Component
from ftplan.solver.robots import Robot, joint_difference, normalize, within_limits
from ftplan.solver.units import TWO_PI

__all__ = ["connected_many", "embed", "ik_solutions", "random_configurations", "shifted_seeds"]


def random_configurations(robot: Robot, count: int, rng: np.random.Generator) -> np.ndarray:
    """Uniform configurations inside the joint limits (continuous joints: ``[-pi, pi)``)."""
    lo = np.where(robot.continuous, -math.pi, robot.lower)
    hi = np.where(robot.continuous, math.pi, robot.upper)
    return lo + (hi - lo) * rng.random((count, robot.n))


#: the multi-start seeds drawn so far, by (joint limits, continuity, count, seed): the draw is a
#: pure function of these, and a plan asks for the same 32 or 256 seeds twice or more
_SEEDS: LRU[tuple, np.ndarray] = LRU(64)


def _seed_configurations(robot: Robot, count: int, seed: int) -> np.ndarray:
    """``random_configurations(robot, count, np.random.default_rng(seed))`` (read-only, remembered)."""
    key = (robot.lower.tobytes(), robot.upper.tobytes(), np.asarray(robot.continuous, bool).tobytes(), int(count), int(seed))
    got = _SEEDS.get(key)
    if got is None:
        got = random_configurations(robot, count, np.random.default_rng(seed))
        got.flags.writeable = False
        _SEEDS.put(key, got)
    return got


def ik_solutions(
    robot: Robot, target: np.ndarray, count: int = 32, seed: int = 0, kin: Kinematics | None = None, xp: np.ndarray | None = None
) -> np.ndarray:
    """Multi-start IK: up to ``count`` converged configurations inside the limits, (k, n).

    Deterministic for a given ``seed``.  May return an empty array (unreachable, or unlucky seeds).
    ``xp``: ``kin.target_param(target)``, when the caller has it.
    """
    kin = kin or kinematics(robot)
    xp = kin.target_param(target) if xp is None else xp
    sols = kin.newton_ik_many(_seed_configurations(robot, count, seed), xp)
    if not np.any(np.isfinite(sols)):
        raise SolverFailedError(
            "the kinematics produced NaN for every inverse-kinematics seed", status="nan", target=np.asarray(target).tolist()
        )
    sols = normalize(robot, sols)
    err = np.linalg.norm(kin.residuals(sols, xp), axis=1)
    ok = np.isfinite(err) & (err < 1e3 * task_tolerance(robot)) & within_limits(robot, sols)
    return sols[ok]


def embed(robot: Robot, th: np.ndarray) -> np.ndarray:
    """Coordinates in which Euclidean nearest neighbours respect the circle of continuous joints."""
    c = robot.continuous
    return np.concatenate([th[:, ~c], np.cos(th[:, c]), np.sin(th[:, c])], axis=1)


def shifted_seeds(robot: Robot, comps: list[Component]) -> np.ndarray:
    """Seeds for pieces cut off by joint limits that random seeding can miss.

    When a traced arc ends on a limit face of joint i and the limits are wider than the joint's
    period (``upper - lower >= 2 pi``, e.g. [0, 360 deg]), the same physical configuration with
    ``theta_i -/+ 2 pi`` lies inside the limits on another piece of the pre-image: the curve goes on
    there.  Returns those configurations that no traced component passes through yet."""
    out = []
    for c in comps:
        if c.closed or c.dimension != 1:
            continue
        for end, at_limit in ((c.samples[0], c.ends_at_limit[0]), (c.samples[-1], c.ends_at_limit[1])):
            if not at_limit:
                continue
            for i in np.flatnonzero(robot.limited):
                for shift in (-TWO_PI, TWO_PI):
                    if min(abs(end[i] - robot.lower[i]), abs(end[i] - robot.upper[i])) > 1e-7:
                        continue
                    q = end.copy()
                    q[i] += shift
                    if not within_limits(robot, q, tol=1e-9):
                        continue
                    q[i] = min(max(q[i], robot.lower[i]), robot.upper[i])
                    if all(distance_to_polyline(robot, q[None, :], d.samples, d.closed)[0] > 0.25 * d.step for d in comps):
                        out.append(q)
    return np.array(out).reshape(-1, robot.n)


def _walk_polish(kin: Kinematics, TH: np.ndarray, xp: np.ndarray, iters: int = 4) -> np.ndarray:
    """The polishing of the connection walks: :func:`~ftplan.solver.manifolds.projection.least_norm_newton` of every joint, down to
    ``1e-3`` of the task tolerance."""
    return least_norm_newton(kin, TH, xp, iters, 1e-3 * task_tolerance(kin.robot))


def connected_many(
    kin: Kinematics, starts: np.ndarray, samples: np.ndarray, xp: np.ndarray, h: float, tol: float, max_steps: int = 400
) -> np.ndarray:
    """For each row of ``starts`` (P, n), whether a walk from it reaches ``samples`` (a traced
    component): (P,) bool.  Per step and walk: the nearest sample s (chordal distance on the
    circles of continuous joints), ``d = s (-) theta`` (joint difference); within ``tol`` of it:
    connected; more than 20 steps without getting ``1e-3 h`` closer than the best so far, a null
    direction too small, or a non-finite value: not connected; else ``theta += g min(1, h / |g|)``
    with ``g = N N^T d`` (N an orthonormal basis of the null space of J), then the Newton polishing
    :func:`_walk_polish`.  All walks still going advance together (one Jacobian evaluation, one
    stacked SVD and one polishing per step); every row's arithmetic depends on that row alone."""
    from scipy.spatial import cKDTree

    robot = kin.robot
    P = len(starts)
    result = np.zeros(P, dtype=bool)
    going = np.ones(P, dtype=bool)
    if not P:
        return result
    tree = cKDTree(embed(robot, samples))
    TH = np.array(starts, dtype=float)
    best = np.full(P, np.inf)
    stall = np.zeros(P, dtype=np.int64)
    r = robot.r
    for _ in range(max_steps):
        rows = np.flatnonzero(going)
        if not len(rows):
            break
        _, nearest = tree.query(embed(robot, TH[rows]))
        D = joint_difference(robot, TH[rows], samples[np.atleast_1d(nearest)])
        dk = np.sqrt(np.einsum("ij,ij->i", D, D))
        hit = dk < tol
        result[rows[hit]] = True
        worse = ~hit & (dk > best[rows] - 1e-3 * h)
        stall[rows[worse]] += 1
        stall[rows[~hit & ~worse]] = 0
        stuck = worse & (stall[rows] > 20)
        going[rows[hit | stuck]] = False
        move = ~(hit | stuck)
        rows, D = rows[move], D[move]
        if not len(rows):
            continue
        best[rows] = np.minimum(best[rows], dk[move])
        _, J = kin.residuals_jacobians(TH[rows], xp)
        N = np.linalg.svd(J)[2][:, -r:, :]  # (R, r, n): the null space's basis, rows
        g = np.einsum("rkn,rk->rn", N, np.einsum("rkn,rn->rk", N, D))
        gn = np.sqrt(np.einsum("ij,ij->i", g, g))
        small = gn < 1e-12
        going[rows[small]] = False
        rows, g, gn = rows[~small], g[~small], gn[~small]
        if not len(rows):
            continue
        TH[rows] = _walk_polish(kin, TH[rows] + g * np.minimum(1.0, h / gn)[:, None], xp)
        going[rows[~np.all(np.isfinite(TH[rows]), axis=1)]] = False
    return result
