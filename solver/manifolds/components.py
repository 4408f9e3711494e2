"""Self-motion manifolds: the pre-image ``f^{-1}(x*)`` as its disjoint components (:func:`self_motion`).

The seeds of multi-start inverse kinematics (both papers; :mod:`~ftplan.solver.manifolds.seeding`) are
taken one by one; seeds that lie on a component already traced are dropped.  From each remaining seed:

- one degree of redundancy ([ft-path-planning], Sec. IV-A): the predictor-corrector curve tracer of
  :mod:`~ftplan.solver.manifolds.tracing`, until the curve closes or meets a joint limit (then the
  other way from the seed); arcs cut by the limits of a joint wider than its period are seeded
  again one turn over;
- two degrees of redundancy ([joint-constraints], eqs. (7)-(10)): the spiral of
  :mod:`~ftplan.solver.manifolds.spiral`; a seed away from it joins it when a null-space walk
  reaches it;
- singular pre-images (:mod:`~ftplan.solver.manifolds.singular`): a seed where ``J`` is nearly rank
  deficient is probed on a small sphere: an isolated point is a component of dimension 0, and a
  pre-image whose local dimension ``n - rank J`` differs from the redundancy ``r`` is refused with
  :class:`InvalidInputError`.

The result types are :class:`~ftplan.solver.manifolds.types.Component` and
:class:`~ftplan.solver.manifolds.types.SelfMotion`.  A component traced again from another seed (its
samples on one already found) is dropped, so the components are pairwise disjoint (except where
curves of a singular pre-image cross).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ftplan.solver.errors import InvalidInputError, UnreachableTargetError
from ftplan.solver.kinematics.model import Kinematics, kinematics
from ftplan.solver.manifolds.projection import polish
from ftplan.solver.manifolds.seeding import connected_many, embed, ik_solutions, shifted_seeds
from ftplan.solver.manifolds.singular import PROBE_RADIUS, near_singular, singular_seed
from ftplan.solver.manifolds.spiral import spiral_component
from ftplan.solver.manifolds.tracing import near_polyline, trace_component
from ftplan.solver.manifolds.types import Component, SelfMotion
from ftplan.solver.robots import Robot, joint_difference
from ftplan.solver.units import DEFAULT_STEP_DEG, DEG

__all__ = ["self_motion"]


def _svd_or_none(J: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``np.linalg.svd(J)``, or None where it fails (the callers then take their own calls)."""
    try:
        U, S, Vt = np.linalg.svd(J)
    except np.linalg.LinAlgError:
        return None
    return U, S, Vt


def _duplicate(robot: Robot, comp: Component, comps: list[Component]) -> bool:
    """Whether ``comp`` is an already found component traced again from another seed: at least
    90 % of (up to 64 evenly spaced of) its samples lie within a quarter step of that component's
    polyline (curves that merely cross at a singular point share only that point)."""
    for c in comps:
        if c.dimension != comp.dimension or c.dimension == 2:
            continue
        if c.dimension == 0:
            if float(np.linalg.norm(joint_difference(robot, c.samples[0], comp.samples[0]))) < PROBE_RADIUS:
                return True
            continue
        pick = comp.samples[np.unique(np.linspace(0, len(comp.samples) - 1, 64).astype(int))]
        near = near_polyline(robot, pick, c.samples, c.closed, 0.25 * max(c.step, comp.step))
        if np.mean(near) >= 0.9:
            return True
    return False


def _seed_solutions(
    robot: Robot, target: np.ndarray, seeds: int, seed: int, kin: Kinematics, xp: np.ndarray
) -> np.ndarray:
    """The multi-start IK solutions to trace from: ``seeds`` seeds, else ``4 seeds`` more (the next
    seed); raises :class:`UnreachableTargetError` when neither draw converges."""
    sols = ik_solutions(robot, target, seeds, seed, kin, xp)
    if len(sols) == 0:
        sols = ik_solutions(robot, target, 4 * seeds, seed + 1, kin, xp)
    if len(sols) == 0:
        raise UnreachableTargetError(
            f"target {target.tolist()} has no inverse-kinematics solution within the joint limits "
            f"({4 * seeds + seeds} multi-start Newton seeds failed)",
            target=target.tolist(),
        )
    return sols


def _component_from(
    kin: Kinematics, pending: np.ndarray, xp: np.ndarray, h: float, spacing: float, max_steps: int, target: np.ndarray
) -> tuple[Component, np.ndarray]:
    """The component through the first of the ``pending`` seeds (polished; probed first where J is
    nearly singular), and which of the pending seeds lie on it (the first always)."""
    robot = kin.robot
    s = polish(kin, pending[0], xp)
    point = None
    J0 = kin.at("jac", s)[0]
    Js: np.ndarray | None = J0
    full = _svd_or_none(J0) if robot.r == 1 else None  # the null vector and the singular values at once
    if near_singular(J0, None if full is None else full[1]):
        s, point = singular_seed(kin, s, xp, h, target)
        Js = full = None  # s moved
    if point is not None:
        comp = point
        on = np.linalg.norm(joint_difference(robot, point.samples[0][None, :], pending), axis=1) < PROBE_RADIUS
    elif robot.r == 1:
        comp = trace_component(kin, s, xp, h, max_steps, Js, None if full is None else full[2][-1])
        on = near_polyline(robot, pending, comp.samples, comp.closed, 0.25 * comp.step)
    else:
        comp = spiral_component(kin, s, xp, h, spacing, max_steps)
        from scipy.spatial import cKDTree

        near, _ = cKDTree(embed(robot, comp.samples)).query(embed(robot, pending))
        on = near < spacing  # within a turn spacing of a sample (chordal distance <= joint distance)
        far = np.flatnonzero(~on)
        on[far] = connected_many(kin, pending[far], comp.samples, xp, h, 2 * spacing)
    on[0] = True
    return comp, on


def self_motion(
    robot: Robot,
    target: np.ndarray,
    step_deg: float = DEFAULT_STEP_DEG,
    seeds: int | None = None,
    seed: int = 0,
    spiral_spacing_deg: float | None = None,
    max_steps: int = 50_000,
) -> SelfMotion:
    """All components of the self-motion manifold of ``target``.

    Raises :class:`UnreachableTargetError` when no seed converges (target beyond reach or outside
    the joint limits), :class:`InvalidInputError` for a bad step, a robot with r not in {1, 2}, or a
    pre-image whose local dimension ``n - rank J`` differs from r (see the module docstring).
    Isolated points of the pre-image are components of dimension 0 with one sample.
    """
    t_start = time.perf_counter()
    if not (math.isfinite(step_deg) and 0.01 <= step_deg <= 30):
        raise InvalidInputError(f"step_deg must be in [0.01, 30], got {step_deg}")
    if robot.r not in (1, 2):
        raise InvalidInputError(
            f"self-motion tracing supports one or two degrees of redundancy, this robot has r = {robot.r}"
        )
    kin = kinematics(robot)
    target = np.asarray(target, dtype=float)
    xp = kin.target_param(target)
    if np.linalg.norm(target[: robot.dim]) > robot.reach * (1 + 1e-12):
        raise UnreachableTargetError(
            f"target {target.tolist()} is beyond the reach {robot.reach:g} of the arm", target=target.tolist()
        )
    h = step_deg * DEG
    if seeds is None:  # more joints, more (and smaller) components to find
        seeds = 32 if robot.n <= 3 else 256
    sols = _seed_solutions(robot, target, seeds, seed, kin, xp)
    comps: list[Component] = []
    spacing = (spiral_spacing_deg * DEG) if spiral_spacing_deg else 3 * h
    pending = sols
    tried = np.zeros((0, robot.n))  # shifted seeds already traced (a duplicate must not be re-seeded)
    while len(pending):
        comp, on = _component_from(kin, pending, xp, h, spacing, max_steps, target)
        if not _duplicate(robot, comp, comps):
            comps.append(comp)
        pending = pending[~on]
        if robot.r == 1 and not len(pending):
            cand = shifted_seeds(robot, comps)
            if len(cand) and len(tried):
                gap = np.linalg.norm(joint_difference(robot, cand[:, None, :], tried[None, :, :]), axis=2)
                cand = cand[np.all(gap > 1e-9, axis=1)]
            tried = np.concatenate([tried, cand])
            pending = cand
    return SelfMotion(
        robot=robot,
        target=target,
        components=comps,
        timing_ms=(time.perf_counter() - t_start) * 1e3,
        seeds=len(sols),
        xp=xp,
    )
