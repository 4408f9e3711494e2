"""Singular seeds of the self-motion tracers: isolated points and degenerate pre-images.

At a seed where ``J`` is (nearly) rank deficient (:func:`near_singular`) the pre-image near the
seed is probed on a small sphere ``|theta - p| = rho`` (Newton on ``e(theta) = 0`` together with the
sphere equation, started along the null directions of ``J``).  If no point of the pre-image lies
on the sphere, ``p`` is an isolated point (e.g. a planar arm stretched out at ``|x| = reach``: the
only solution has every joint after the first at 0) and is reported once as a component of
dimension 0.  Otherwise the local dimension ``r_eff = n - rank J`` at the points found decides:
when it differs from ``r = n - m`` (zero-length or collinear links, whose pre-image has more
dimensions than the robot's redundancy) the target is refused with :class:`InvalidInputError`
(:func:`singular_seed`).
"""

from __future__ import annotations

import numpy as np

from ftplan.solver.errors import InvalidInputError
from ftplan.solver.kinematics.model import Kinematics
from ftplan.solver.manifolds.projection import polish, task_tolerance
from ftplan.solver.manifolds.types import Component
from ftplan.solver.robots import Robot, normalize, within_limits
from ftplan.solver.units import DEG

__all__ = ["NEAR_SINGULAR", "PROBE_RADIUS", "near_singular", "singular_seed"]

#: a seed whose smallest task singular value is below this fraction of the largest is probed
NEAR_SINGULAR = 1e-3
#: singular values of J below this fraction of max(reach, 1) count as zero (numerical rank)
_RANK_TOL = 1e-7
#: radius of the sphere probed around a singular seed [rad]
PROBE_RADIUS = 5 * DEG


def _rank(robot: Robot, J: np.ndarray) -> int:
    """Numerical rank of J: singular values above ``_RANK_TOL * max(reach, 1)``."""
    sv = np.linalg.svd(J, compute_uv=False)
    return int(np.count_nonzero(sv > _RANK_TOL * max(robot.reach, 1.0)))


def near_singular(J: np.ndarray, sv_full: np.ndarray | None = None) -> bool:
    """Smallest of the m singular values below ``NEAR_SINGULAR`` times the largest (or J = 0), the
    singular values computed alone (``np.linalg.svd(J, compute_uv=False)``).  ``sv_full``: the
    singular values of the full decomposition ``np.linalg.svd(J)``, when the caller has it: they
    decide wherever they are further than 1e-9 of the largest from the threshold (the two
    LAPACK paths agree to a few ulps of the largest), and J = 0 and the band take the values
    computed alone."""
    if sv_full is not None and sv_full[0] > 0.0:
        gap = sv_full[-1] - NEAR_SINGULAR * sv_full[0]
        if abs(gap) > 1e-9 * sv_full[0]:
            return bool(gap < 0)
    sv = np.linalg.svd(J, compute_uv=False)
    return bool(sv[0] == 0.0 or sv[-1] < NEAR_SINGULAR * sv[0])


def _probe(kin: Kinematics, p: np.ndarray, xp: np.ndarray, rho: float) -> np.ndarray:
    """Pre-image points on the sphere ``|theta - p| = rho`` near ``p``, (k, n) (k = 0: none found).

    Newton (least squares) on ``[e(theta, xp); |theta - p|^2 - rho^2] = 0`` from ``p + rho u`` for
    ``u`` = +- each numerical null direction of ``J(p)`` (right singular vectors of the singular
    values below ``NEAR_SINGULAR`` of the largest, and the n - m exact ones) and a few fixed
    combinations of them; a start counts when the task error falls below ``10 task_tolerance``
    and the point is on the sphere to 1e-9 rad.
    """
    robot = kin.robot
    J = kin.at("jac", p)[0]
    _, sv, Vt = np.linalg.svd(J)
    big = int(np.count_nonzero(sv >= NEAR_SINGULAR * sv[0])) if sv[0] > 0 else 0
    null = Vt[big:]
    rng = np.random.default_rng(0)
    mix = rng.standard_normal((4, len(null))) @ null
    dirs = np.concatenate([null, -null, mix / np.linalg.norm(mix, axis=1, keepdims=True)])
    tol = 10 * task_tolerance(robot)
    found = []
    for u in dirs:
        th = p + rho * u
        for _ in range(30):
            e, Jt = kin.at("res_jac", th, xp)
            e = np.asarray(e).ravel()
            d = th - p
            gap = rho * rho - float(d @ d)
            if np.linalg.norm(e) < tol and abs(gap) < 2e-9 * rho:
                found.append(th.copy())
                break
            A = np.vstack([np.asarray(Jt), 2 * d[None, :]])
            th = th + np.linalg.lstsq(A, np.concatenate([e, [gap]]), rcond=None)[0]
            if not np.all(np.isfinite(th)):
                break
    return np.array(found).reshape(-1, robot.n)


def _point_component(kin: Kinematics, p: np.ndarray, xp: np.ndarray, h: float) -> Component:
    err = float(np.linalg.norm(kin.at("residual", p, xp)[0].ravel()))
    return Component(samples=normalize(kin.robot, p)[None, :], closed=False, length_deg=0.0, max_error=err, dimension=0, step=h)


def singular_seed(kin: Kinematics, s: np.ndarray, xp: np.ndarray, h: float, target: np.ndarray) -> tuple[np.ndarray, Component | None]:
    """Examine a seed at which J is nearly rank deficient (see the module docstring).

    Returns ``(seed, point)``: ``point`` the dimension-0 component when the seed is an isolated
    point of the pre-image (else None, and ``seed`` a regular point to trace from).  Raises
    :class:`InvalidInputError` when the local dimension ``n - rank J`` of the pre-image differs
    from the robot's redundancy ``r``.
    """
    robot = kin.robot
    p = polish(kin, s, xp, iters=60)
    found = _probe(kin, p, xp, PROBE_RADIUS)
    if len(found) == 0:
        return p, _point_component(kin, p, xp, h)
    ranks = [_rank(robot, kin.at("jac", q)[0]) for q in found]
    if any(robot.n - k == robot.r for k in ranks):
        # a singular point of a regular pre-image (e.g. where two branches cross): trace through it,
        # from a regular neighbour inside the limits if there is one
        inside = [q for q, k in zip(found, ranks) if robot.n - k == robot.r and within_limits(robot, q)]
        return (inside[0] if inside else p), None
    r_eff = robot.n - min(ranks)
    raise InvalidInputError(
        f"the pre-image of the target {target.tolist()} has local dimension n - rank J = {robot.n} - {min(ranks)} = {r_eff} "
        f"near {np.round(p, 6).tolist()}, but this robot's redundancy is r = {robot.r} (degenerate links, e.g. zero-length "
        "or collinear ones, or a degenerate target): its self-motion cannot be traced faithfully",
        target=target.tolist(),
        local_dimension=r_eff,
        redundancy=robot.r,
    )
