"""The failure-tolerant workspace of a start: where a goal can lie so that the path-planning paper's necessary
condition holds ("A Computational Feasibility Study of Failure-Tolerant Path Planning", Sec. III-A:
the condition is equivalent to the goal lying in the failure-tolerant workspace of the start).

For a start configuration ``theta_s`` and a goal task point x, joint j *keeps x* when some
configuration theta with ``theta_j = theta_s,j`` reaches x within the joint limits (and, with
obstacles, collision-free).  x is in the failure-tolerant workspace when every joint keeps it:

    W_FT(theta_s) = intersection over j of  f({theta within limits, free : theta_j = theta_s,j}).

For a start task point the start may be any collision-free configuration of its self-motion
manifold: the workspace is the union over the manifold's samples.

Two computations:

- ``r = 1`` (``method="crossings"``): x is kept by joint j iff the failure hyperplane
  ``H_j(theta_s)`` meets a collision-free arc of x's self-motion manifold (the sign change of
  :func:`~ftplan.solver.planning.steps.hyperplanes_met`, on the manifold traced at ``step_deg``);
  ``necessary`` is the path-planning paper's eq. (6) itself: one arc meets every hyperplane.
- ``r >= 2`` (``method="locked_ik"``): the locked-joint inverse kinematics, damped Newton on the
  other joints from the start and ``seeds`` random seeds; a converged configuration inside the
  limits and collision-free proves the point kept, so the map is an inner estimate (a point may be
  missed when no seed converges).  ``necessary`` is None there.

Angles in radians, lengths in the robot's units.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ftplan.solver.deadline import time_budget
from ftplan.solver.errors import InvalidInputError, TimeBudgetExceededError, UnreachableTargetError
from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.manifolds.components import self_motion
from ftplan.solver.manifolds.projection import task_tolerance
from ftplan.solver.manifolds.seeding import ik_solutions, random_configurations
from ftplan.solver.planning.common import Environment
from ftplan.solver.planning.steps import free_arcs, hyperplanes_met
from ftplan.solver.robots import Robot, within_limits

#: most grid points of one workspace (planar arms / spatial arms)
MAX_POINTS_PLANAR = 2500
MAX_POINTS_SPATIAL = 500
#: start samples of a start task point's manifold the locked-joint IK (r >= 2) uses at most
MAX_IK_STARTS = 12
#: Newton iterations and damping of the locked-joint inverse kinematics
_NEWTON_ITERS = 40
_DAMPING = 1e-4


@dataclass
class FTWorkspace:
    """On the task points ``points`` (P, x_len): ``reachable`` (P,) the point has a configuration
    within the limits (collisions ignored); ``per_joint`` (P, n) joint j keeps the point from the
    best start (the start sample keeping the most joints, first in order); ``tolerant`` (P,) some
    start keeps it for every joint (the failure-tolerant workspace); ``necessary`` (P,) the path-planning paper's
    eq. (6) for some start (r = 1 only, else None); ``best_start`` (P,) index of that start sample
    (-1 where unreachable); ``starts`` (S, n) the collision-free start configurations used."""

    points: np.ndarray
    reachable: np.ndarray
    per_joint: np.ndarray
    tolerant: np.ndarray
    necessary: np.ndarray | None
    best_start: np.ndarray
    starts: np.ndarray
    method: Literal["crossings", "locked_ik"]
    timing_ms: float


def start_samples(robot: Robot, env: Environment, start: np.ndarray | None, start_configuration: np.ndarray | None,
                  step_deg: float) -> np.ndarray:
    """The collision-free start configurations: the given one, or the samples of the start task
    point's self-motion manifold (for r >= 2 at most :data:`MAX_IK_STARTS` of them, evenly spaced)."""
    if (start is None) == (start_configuration is None):
        raise InvalidInputError("give exactly one of start (a task point) and start_configuration (a joint state)")
    if start_configuration is not None:
        S = np.asarray(start_configuration, dtype=float).reshape(1, -1)
        if S.shape[1] != robot.n or not np.all(np.isfinite(S)):
            raise InvalidInputError(f"start_configuration must be {robot.n} finite joint values")
        if not within_limits(robot, S[0], 1e-9):
            raise InvalidInputError("start_configuration is outside the joint limits")
    else:
        sm = self_motion(robot, np.asarray(start, dtype=float), step_deg=step_deg)
        S = np.concatenate([c.samples for c in sm.components])
    free = env.clearance(S) > 0
    if not free.any():
        raise InvalidInputError("no collision-free start configuration: the start is in collision")
    S = S[free]
    if robot.r >= 2 and len(S) > MAX_IK_STARTS:  # the locked-joint IK runs per start: evenly spaced samples
        S = S[np.linspace(0, len(S) - 1, MAX_IK_STARTS).round().astype(int)]
    return S


def _crossings_point(robot: Robot, x: np.ndarray, starts: np.ndarray, env: Environment, step_deg: float
                     ) -> tuple[np.ndarray, np.ndarray] | None:
    """r = 1: (S, n) kept per start and joint, (S,) eq. (6) per start; None when x is unreachable."""
    try:
        mg = self_motion(robot, x, step_deg=step_deg)
    except UnreachableTargetError:
        return None
    arcs = []
    for comp in mg.components:
        cg = env.clearance(comp.samples)
        arcs += free_arcs(robot, comp, comp.unwrapped(robot), cg, cg > 0)
    if not arcs:
        return np.zeros((len(starts), robot.n), bool), np.zeros(len(starts), bool)
    met = hyperplanes_met(robot, starts, arcs)  # (S, A, n)
    return np.asarray(np.any(met, axis=1)), np.asarray(np.any(np.all(met, axis=2), axis=1))


def locked_ik(robot: Robot, x: np.ndarray, j: int, value: float, seeds: np.ndarray, env: Environment) -> np.ndarray | None:
    """A configuration with ``theta_j = value`` reaching task point x within the limits and
    collision-free (damped Newton on the other joints from each seed, batched), or None."""
    kin = kinematics(robot)
    xp = kin.target_param(x)
    Q = np.array(seeds, dtype=float)
    Q[:, j] = value
    free = [i for i in range(robot.n) if i != j]
    lo = np.where(robot.limited, robot.lower, -np.inf)[free]
    hi = np.where(robot.limited, robot.upper, np.inf)[free]
    tol = 1e3 * task_tolerance(robot)
    for _ in range(_NEWTON_ITERS):
        e = kin.residuals(Q, xp)  # x* (-) f(theta)
        if np.all(np.linalg.norm(e, axis=1) < tol):
            break
        J = kin.jacobians(Q)[:, :, free]
        JJ = J @ J.transpose(0, 2, 1) + _DAMPING * np.eye(robot.m)
        dq = (J.transpose(0, 2, 1) @ np.linalg.solve(JJ, e[..., None]))[..., 0]
        Q[:, free] = np.clip(Q[:, free] + dq, lo, hi)
    err = np.linalg.norm(kin.residuals(Q, xp), axis=1)
    ok = np.isfinite(err) & (err < tol) & within_limits(robot, Q, 1e-9)
    if ok.any():
        ok[ok] = env.clearance(Q[ok]) > 0
    return Q[int(np.argmax(ok))] if ok.any() else None


def _locked_ik_point(robot: Robot, x: np.ndarray, starts: np.ndarray, env: Environment, seeds: int, rng: np.random.Generator
                     ) -> tuple[np.ndarray, np.ndarray] | None:
    """r >= 2: (S, n) kept per start and joint, (S,) every joint kept; None when multi-start IK
    finds no configuration of x within the limits."""
    if not len(ik_solutions(robot, x, count=max(seeds, 8), seed=int(rng.integers(1 << 30)))):
        return None
    R = random_configurations(robot, seeds, rng)
    kept = np.zeros((len(starts), robot.n), dtype=bool)
    for s, th in enumerate(starts):
        for j in range(robot.n):
            kept[s, j] = locked_ik(robot, x, j, float(th[j]), np.concatenate([th[None], R]), env) is not None
    return kept, np.asarray(kept.all(axis=1))


def check_points(robot: Robot, points: np.ndarray) -> np.ndarray:
    """The task points as a (P, x_len) float array, or :class:`InvalidInputError` (shape, finiteness, cap)."""
    P = np.atleast_2d(np.asarray(points, dtype=float))
    x_len = robot.task_kind.x_len
    if P.ndim != 2 or P.shape[1] != x_len:
        raise InvalidInputError(f"task points need {x_len} values each for this robot's {robot.task} task")
    if not np.all(np.isfinite(P)):
        raise InvalidInputError("task points must be finite")
    cap = MAX_POINTS_PLANAR if robot.dim == 2 else MAX_POINTS_SPATIAL
    if len(P) > cap:
        raise InvalidInputError(
            f"{len(P)} task points requested; at most {cap} are evaluated for a {robot.dim}-D arm", points=len(P), max_points=cap
        )
    return P


def failure_tolerant_workspace(
    robot: Robot,
    points: np.ndarray,
    env: Environment,
    start: np.ndarray | None = None,
    start_configuration: np.ndarray | None = None,
    step_deg: float = 2.0,
    seeds: int = 16,
    time_limit_s: float = 60.0,
    seed: int = 0,
) -> FTWorkspace:
    """Which of the task ``points`` lie in the failure-tolerant workspace of the start (module
    docstring): from ``start_configuration`` (n,) [rad] or from every collision-free sample of the
    self-motion manifold of the task point ``start``.  ``seeds``: random Newton seeds per locked
    joint (r >= 2); deterministic for a given ``seed``.  Raises :class:`InvalidInputError` (bad
    points, more than :data:`MAX_POINTS_PLANAR` / :data:`MAX_POINTS_SPATIAL`, a start in collision)
    and :class:`TimeBudgetExceededError` past ``time_limit_s`` (checked per point and inside the
    clearances, :mod:`ftplan.solver.deadline`)."""
    with time_budget(time_limit_s, what="the failure-tolerant workspace"):
        return _workspace(robot, points, env, start, start_configuration, step_deg, seeds, time_limit_s, seed)


def _workspace(
    robot: Robot,
    points: np.ndarray,
    env: Environment,
    start: np.ndarray | None,
    start_configuration: np.ndarray | None,
    step_deg: float,
    seeds: int,
    time_limit_s: float,
    seed: int,
) -> FTWorkspace:
    t0 = time.perf_counter()
    P = check_points(robot, points)
    if robot.r < 1:
        raise InvalidInputError(f"the failure-tolerant workspace needs a redundant arm; this robot has r = {robot.r}")
    starts = start_samples(robot, env, start, start_configuration, step_deg)
    rng = np.random.default_rng(seed)
    n = robot.n
    reachable = np.zeros(len(P), bool)
    per_joint = np.zeros((len(P), n), bool)
    tolerant = np.zeros(len(P), bool)
    necessary = np.zeros(len(P), bool) if robot.r == 1 else None
    best = np.full(len(P), -1)
    for k, x in enumerate(P):
        if time.perf_counter() - t0 > time_limit_s:
            raise TimeBudgetExceededError(
                f"the failure-tolerant workspace ran past its time budget of {time_limit_s:g} s after {k} of {len(P)} points",
                time_limit_s=time_limit_s,
            )
        if float(np.linalg.norm(x[: robot.dim])) > robot.reach:
            continue
        got = _crossings_point(robot, x, starts, env, step_deg) if robot.r == 1 else _locked_ik_point(robot, x, starts, env, seeds, rng)
        if got is None:
            continue
        kept, nc = got
        reachable[k] = True
        counts = kept.sum(axis=1)
        b = int(np.argmax(counts))
        best[k] = b
        per_joint[k] = kept[b]
        tolerant[k] = bool(kept.all(axis=1).any())
        if necessary is not None:
            necessary[k] = bool(nc.any())
    method: Literal["crossings", "locked_ik"] = "crossings" if robot.r == 1 else "locked_ik"
    return FTWorkspace(P, reachable, per_joint, tolerant, necessary, best, starts, method, (time.perf_counter() - t0) * 1e3)


def grid_points(
    robot: Robot, ranges: list[tuple[float, float]], counts: list[int], rest: np.ndarray | None = None
) -> tuple[list[np.ndarray], np.ndarray]:
    """The axes and the task points of a grid of positions (x, y for planar arms, x, y, z for
    spatial ones; the last axis varies fastest), each completed by the task's other entries
    ``rest`` (orientation, tool axis; required when the task has any)."""
    if len(ranges) != robot.dim or len(counts) != robot.dim:
        raise InvalidInputError(f"a {robot.dim}-D arm's grid needs {robot.dim} ranges and counts")
    x_len = robot.task_kind.x_len
    extra = x_len - robot.dim
    r = np.zeros(0) if rest is None else np.asarray(rest, dtype=float).reshape(-1)
    if len(r) != extra:
        raise InvalidInputError(f"this robot's {robot.task} task needs {extra} value(s) besides the position (the orientation), got {len(r)}")
    total = math.prod(counts)
    cap = MAX_POINTS_PLANAR if robot.dim == 2 else MAX_POINTS_SPATIAL
    if total > cap:
        raise InvalidInputError(f"a grid of {total} points was requested; at most {cap} are evaluated for a {robot.dim}-D arm",
                                points=total, max_points=cap)
    axes = [np.linspace(lo, hi, c) for (lo, hi), c in zip(ranges, counts)]
    mesh = np.meshgrid(*axes, indexing="ij")
    pos = np.stack([m.reshape(-1) for m in mesh], axis=1)
    return axes, np.concatenate([pos, np.broadcast_to(r, (len(pos), extra))], axis=1)
