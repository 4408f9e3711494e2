"""Start and goal closer than one step: the trivial failure-tolerant plan.

When the goal manifold M_g passes within one step ``h`` (``step_deg``, radians of joint space) of a
start configuration ``theta_s``, the path-planning paper's window may shrink below one sample: its crossing nodes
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
from scipy.spatial import cKDTree

from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.manifolds.types import SelfMotion
from ftplan.solver.planning import joint_box
from ftplan.solver.planning.common import Environment
from ftplan.solver.planning.surface import SurfaceFound, chords_free
from ftplan.solver.planning.types import Arc, PlanOptions, Surface, SurfaceStats
from ftplan.solver.robots import Robot
from ftplan.solver.units import DEG

#: Newton steps of the batched projection onto M_g
_PROJECTION_STEPS = 6
#: start configurations projected and proven per batch
_BATCH = 8
#: chords tried at most (neighbouring chords mostly prove or fail together)
MAX_CHORDS = 8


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


def _embed(robot: Robot, Q: np.ndarray) -> np.ndarray:
    """Continuous joints as (cos, sin), limited joints as they are: Euclidean distances of the
    embedding never exceed the wrap-aware joint distances (a chord is shorter than its arc)."""
    cols = [np.stack([np.cos(Q[:, i]), np.sin(Q[:, i])], axis=1) if robot.continuous[i] else Q[:, i : i + 1] for i in range(robot.n)]
    return np.concatenate(cols, axis=1)


def near_candidates(robot: Robot, starts: np.ndarray, mg: SelfMotion, step_deg: float) -> np.ndarray:
    """Indices of the start configurations that may lie within ``h`` of M_g: within ``2 h`` of a
    sample of M_g in the embedding of :func:`_embed` (samples are about ``h`` apart along M_g, so a
    point within ``h`` of M_g is within about ``1.5 h`` of one); every 4th first (neighbouring
    starts mostly prove or fail together), then the rest."""
    G = np.concatenate([c.samples for c in mg.components])
    dist, _ = cKDTree(_embed(robot, G)).query(_embed(robot, starts))
    idx = np.flatnonzero(dist < 2 * step_deg * DEG)
    return np.concatenate([idx[::4], np.setdiff1d(idx, idx[::4])])


def _arc_of(arcs: list[Arc], q: np.ndarray) -> Arc:
    """The free goal arc passing nearest to q."""
    return min(arcs, key=lambda a: float(np.min(np.linalg.norm(a.samples - q, axis=1))))


def trivial_plan(
    robot: Robot,
    starts: np.ndarray,
    arcs: list[Arc],
    mg: SelfMotion,
    env: Environment,
    options: PlanOptions,
    stats: SurfaceStats,
) -> tuple[SurfaceFound | None, str]:
    """The first chord from a start configuration (in the order of :func:`near_candidates`) to
    its projection onto M_g closer than one step whose corrections are proven (module docstring),
    as a one-path surface, with the reason; (None, reason) when none of the first
    ``min(options.max_pairs, MAX_CHORDS)`` such chords is proven.  Counts in ``stats``."""
    h = options.step_deg * DEG
    cand = near_candidates(robot, starts, mg, options.step_deg)
    tried = 0
    limit = min(options.max_pairs, MAX_CHORDS)
    for b in range(0, len(cand), _BATCH):
        if tried >= limit:
            break
        S = starts[cand[b : b + _BATCH]]
        P = projections(robot, S, mg.xp)
        d = np.linalg.norm(P - S, axis=1)
        near_enough = np.isfinite(d) & (d < h)
        if options.joint_constraints is not None:
            # the chord is the nominal path: both ends inside the (convex) box, so all of it
            box = options.joint_constraints
            ok = joint_box.inside(robot, box, S) & joint_box.inside(robot, box, np.nan_to_num(P))
            if (near_enough & ~ok).any() and stats.box_violation is None:
                i = int(np.flatnonzero(near_enough & ~ok)[0])
                stats.box_violation = joint_box.describe(robot, box, np.stack([S[i], P[i]]), "the straight path to the goal manifold")
            near_enough &= ok
        keep = np.flatnonzero(near_enough)[: limit - tried]
        if not len(keep):
            continue
        tried += len(keep)
        proven = chords_free(robot, S[keep], P[keep], mg.xp, env, certify=True)
        unproven = int(np.argmax(proven)) if proven.any() else len(keep)
        stats.paths_tried += unproven + (1 if proven.any() else 0)
        stats.pairs_tried += unproven + (1 if proven.any() else 0)
        if unproven:
            stats.reject("near_corrections_not_proven", unproven)
        if proven.any():
            theta_s, theta_g = S[keep[unproven]], P[keep[unproven]]
            gap = float(np.linalg.norm(theta_g - theta_s))
            surface = Surface(np.stack([theta_s, theta_g])[None], np.ones(1, bool), theta_g[None].copy(), np.full(1, -1), 0, trivial=True)
            reason = (
                f"start and goal are closer than one step: the straight path from a start configuration to the goal "
                f"self-motion manifold ({gap:.3g} rad), every locked-joint correction from it onto the goal manifold "
                "proven collision-free"
            )
            return SurfaceFound(surface, theta_s, _arc_of(arcs, theta_g), gap / DEG), reason
    return None, "no start configuration closer than one step to the goal manifold has proven locked-joint corrections"
