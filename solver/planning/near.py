"""Start and goal closer than one step: the trivial failure-tolerant plan.

When the goal manifold M_g passes within one step ``h`` (``step_deg``, radians of joint space) of a
start configuration ``theta_s``, 002's window may shrink below one sample: its crossing nodes
coincide (with ``theta_s`` itself when start and goal are equal) and some failure hyperplane keeps
no node of its own.  The plan is then the *chord* from ``theta_s`` to its minimum-norm projection ``theta_g`` onto M_g (``|theta_g -
theta_s| < h``).  After joint j locks at a point c of the chord with ``v = c_j``, the recovery is the
locked-joint correction: the straight motion from c to the point of M_g with ``theta_j = v`` next
to it (Newton on the other joints).  The plan is guaranteed only when
:func:`ftplan.solver.planning.surface.chords_free` proves, for every joint, that these corrections
exist (converge) and are collision-free along the whole chord (a clearance lower bound along the
chord against twice the largest correction, with the lever-arm bound of
:mod:`ftplan.solver.planning.common`); otherwise the surface method runs, without its degenerate windows.

A cheap test comes first: the tip moves by at most ``|lever|_2 |dtheta|`` for a joint motion
``dtheta``, so a goal further than ``|lever|_2 h`` from the start [length] has no configuration
of M_g within ``h`` of M_s.
"""

from __future__ import annotations

import numpy as np

from ..geometry import Obstacles
from ..kinematics import kinematics
from ..manifolds import DEG, polish
from ..robots import Robot
from .surface import SurfaceFound, chords_free
from .types import Arc, PlanOptions, Surface, SurfaceStats

#: Newton steps of the batched projection onto M_g
_PROJECTION_STEPS = 6


def may_apply(robot: Robot, start: np.ndarray, goal: np.ndarray, step_deg: float) -> bool:
    """Whether M_g may pass within one step of M_s: ``|goal - start| <= |lever|_2 h`` (module docstring)."""
    lever = kinematics(robot).lever_arms
    return float(np.linalg.norm(np.asarray(goal, float) - np.asarray(start, float))) <= float(np.linalg.norm(lever)) * step_deg * DEG


def projections(robot: Robot, Q: np.ndarray, xp: np.ndarray) -> np.ndarray:
    """(K, n) configurations -> their minimum-norm Newton projections onto the manifold of the task
    parameter ``xp`` (``q += J^+ e``, pseudo-inverse, so singular configurations give no error);
    rows that do not converge to ``1e-9 * reach`` are NaN."""
    kin = kinematics(robot)
    Q = np.array(Q, dtype=float)
    for _ in range(_PROJECTION_STEPS):
        e = kin.residuals(Q, xp)
        Q = Q + np.einsum("kim,km->ki", np.linalg.pinv(kin.jacobians(Q)), e)
    err = np.linalg.norm(kin.residuals(Q, xp), axis=1)
    Q[~(np.isfinite(err) & (err <= 1e-9 * robot.reach))] = np.nan
    return Q


def near_starts(robot: Robot, starts: np.ndarray, xp: np.ndarray, step_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """The start configurations (in their order) whose projection onto M_g lies closer than one
    step, and those projections: ((k, n), (k, n)); empty when the goal is not that close."""
    P = projections(robot, starts, xp)
    d = np.linalg.norm(P - starts, axis=1)
    keep = np.isfinite(d) & (d < step_deg * DEG)
    return starts[keep], P[keep]


def _arc_of(arcs: list[Arc], q: np.ndarray) -> Arc:
    """The free goal arc passing nearest to q."""
    return min(arcs, key=lambda a: float(np.min(np.linalg.norm(a.samples - q, axis=1))))


def trivial_plan(
    robot: Robot,
    starts: np.ndarray,
    goals: np.ndarray,
    arcs: list[Arc],
    xp: np.ndarray,
    obstacles: Obstacles,
    options: PlanOptions,
    stats: SurfaceStats,
) -> tuple[SurfaceFound | None, str]:
    """The first chord ``starts[k] -> goals[k]`` (at most ``options.max_pairs`` tried, counted in
    ``stats``) whose corrections are proven (module docstring), as a one-path surface, with the
    reason; (None, reason) when none is proven."""
    kin = kinematics(robot)
    for k in range(min(len(starts), options.max_pairs)):
        stats.pairs_tried = k + 1
        theta_s = starts[k]
        theta_g = polish(kin, goals[k], xp)
        err = float(np.linalg.norm(np.asarray(kin.residual(theta_g, xp)).ravel()))
        if not np.isfinite(err) or err > 1e-7 * max(robot.reach, 1.0):
            continue
        stats.paths_tried += 1
        if not bool(chords_free(robot, theta_s[None], theta_g[None], xp, obstacles)[0]):
            stats.reject("near_corrections_not_proven")
            continue
        gap = float(np.linalg.norm(theta_g - theta_s))
        surface = Surface(np.stack([theta_s, theta_g])[None], np.ones(1, bool), theta_g[None].copy(), np.full(1, -1), 0, trivial=True)
        reason = (
            f"start and goal are closer than one step: the straight path from a start configuration to the goal self-motion "
            f"manifold ({gap:.3g} rad), every locked-joint correction from it onto the goal manifold proven collision-free"
        )
        return SurfaceFound(surface, theta_s, _arc_of(arcs, theta_g), gap / DEG), reason
    return None, "no start configuration closer than one step to the goal manifold has proven locked-joint corrections"
