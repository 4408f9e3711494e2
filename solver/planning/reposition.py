"""Repositioning by self-motion: when the path-planning paper's necessary condition fails at the given start
configuration ``theta_0`` but holds elsewhere on its start self-motion manifold ``M_s``
("A Computational Feasibility Study of Failure-Tolerant Path Planning", Sec. III-A), suggest the
nearest such configuration ``theta_s'`` reached by a collision-free self-motion ``R`` (the tool
keeps its task), say whether a guaranteed plan exists from it, and, when asked, plan through it.

The guarantee during the self-motion
------------------------------------
Let joint j lock at a point p of R with value ``v = p_j``.  Take a run G of a collision-free arc
of the goal manifold ``M_g`` (its samples, a polyline) along which ``theta_j`` is strictly
monotonic and covers every value R takes, ``[min_R theta_j, max_R theta_j]``.  Let ``phi(v)`` be
the point of G with ``theta_j = v`` (linear between G's samples).  The recovery is the straight
joint-space line from p to ``phi(v)``: both ends have ``theta_j = v``, so joint j stays locked
along it; it ends on a chord of G, from where the locked-joint correction reaches ``M_g`` exactly
(proven free for every joint by :func:`~ftplan.solver.planning.surface.chords_free`).

The lines for all p of R sweep a ruled surface.  Cut R at its vertices and at the points whose
``theta_j`` equals a vertex value of G: on each piece both p and ``phi`` are linear in v, so the
piece of the surface is the bilinear patch of its four corners ``p(v0), p(v1), phi(v0), phi(v1)``,
which lies in the convex hull, hence in the bounding box, of the corners.  Each patch is proven
collision-free by the box lemma of :mod:`ftplan.solver.planning.common`, subdividing it at
``s, t = 1/2`` (exact bilinear corners) where the lemma does not yet hold.  When this holds for
every joint, and the plan from ``theta_s'`` is guaranteed (its failure surface covers every failure
after R), the whole path R + plan is failure tolerant.

A failure at ``theta_0`` itself is a failure during R: when some joint's hyperplane at ``theta_0``
meets no collision-free part of ``M_g`` (diagnosis ``unreachable`` or ``in_collision``), no
repositioning can be covered, and the suggestion only says where a guaranteed plan would start.
The certificate is conservative (straight rulings only): a self-motion it does not prove is
suggested but never planned through.  Angles in radians.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ftplan.solver.errors import InvalidInputError, SolverFailedError, TimeBudgetExceededError
from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.manifolds.projection import polish
from ftplan.solver.motion.onboard import densify, nearest_on_path, point_on_path
from ftplan.solver.planning.common import Environment, box_free
from ftplan.solver.planning.pipeline import plan_surface
from ftplan.solver.planning.steps import manifold, necessary_condition, obstacle_free_parts
from ftplan.solver.planning.surface import chords_free
from ftplan.solver.planning.types import STATUS_GUARANTEED, STATUS_NC_FAILED, Arc, Plan, PlanOptions, Recovery, Reposition
from ftplan.solver.robots import Robot
from ftplan.solver.units import DEG

#: subdivision rounds of a patch of the ruled surface, and the most patches examined per joint
_PATCH_DEPTH = 5
_PATCH_BUDGET = 60_000
#: candidate configurations (nearest along M_s first) tried for a guaranteed plan
MAX_CANDIDATES = 4


# ------------------------------------------------------------------------ the self-motion
def _walks(robot: Robot, start: np.ndarray, theta0: np.ndarray, step_deg: float) -> list[np.ndarray]:
    """The self-motions along theta_0's component of M_s, forward and backward: polylines from
    theta_0 through the component's samples (one lap at most), in theta_0's chart."""
    ms = manifold(robot, start, "start", step_deg)
    best = None
    for comp in ms.components:
        U = comp.unwrapped(robot)
        d = np.abs(theta0 - U)
        d = np.where(robot.continuous, np.abs((d + math.pi) % (2 * math.pi) - math.pi), d).max(axis=1)
        i0 = int(np.argmin(d))
        if best is None or d[i0] < best[0]:
            best = (float(d[i0]), comp, U, i0)
    if best is None or best[0] > 2 * step_deg * DEG:
        return []
    _, comp, U, i0 = best
    shift = np.where(robot.continuous, 2 * math.pi * np.round((theta0 - U[i0]) / (2 * math.pi)), 0.0)
    U = U + shift
    if comp.closed:
        lap = U[-1] - U[0] + (U[1] - U[0])  # chart shift after one lap
        lap = np.where(robot.continuous, 2 * math.pi * np.round(lap / (2 * math.pi)), 0.0)
        U2 = np.concatenate([U - lap, U, U + lap])
        N = len(U)
        fwd, bwd = U2[N + i0 + 1 : 2 * N + i0], U2[i0 + 1 : N + i0][::-1]
    else:
        fwd, bwd = U[i0 + 1 :], U[:i0][::-1]
    return [np.concatenate([theta0[None], w]) for w in (fwd, bwd) if len(w)]


def candidates(robot: Robot, walks: list[np.ndarray], arcs: list[Arc], env: Environment) -> list[np.ndarray]:
    """Self-motions R ending at a configuration meeting the necessary condition, nearest first:
    along each walk up to its first configuration in collision (the polyline proven free), the
    first few samples meeting the condition."""
    out: list[tuple[float, np.ndarray]] = []
    for W in walks:
        c = env.clearance(W)
        stop = int(np.argmax(c <= 0)) if np.any(c <= 0) else len(W)
        W = W[:stop]
        if len(W) < 2:
            continue
        free = env.segments_free(W[:-1], W[1:]).free
        if not free.all():
            W = W[: int(np.argmin(free)) + 1]
        nc = necessary_condition(robot, W, arcs).any(axis=1) if len(W) else np.zeros(0, bool)
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(W, axis=0), axis=1))])
        for k in np.flatnonzero(nc)[:MAX_CANDIDATES]:
            if k > 0:
                out.append((float(cum[k]), W[: k + 1]))
    out.sort(key=lambda t: t[0])
    return [R for _, R in out[:MAX_CANDIDATES]]


# ------------------------------------------------------------------------ the certificate
def _monotone_runs(values: np.ndarray) -> list[tuple[int, int]]:
    """Maximal index ranges [a, b] on which ``values`` is strictly monotonic."""
    runs = []
    a = 0
    while a < len(values) - 1:
        sgn = np.sign(values[a + 1] - values[a])
        b = a + 1
        while b + 1 < len(values) and np.sign(values[b + 1] - values[b]) == sgn != 0:
            b += 1
        if sgn != 0:
            runs.append((a, b))
        a = b
    return runs


def _patches(R: np.ndarray, G: np.ndarray, j: int) -> np.ndarray:
    """(M, 4, n) corners ``p(v0), p(v1), phi(v0), phi(v1)`` of the ruled surface's bilinear
    patches (module docstring); G is ordered by increasing ``theta_j``."""
    g = G[:, j]

    def phi(v: float) -> np.ndarray:
        return np.array([np.interp(v, g, G[:, i]) for i in range(G.shape[1])])

    out = []
    for a, b in zip(R[:-1], R[1:]):
        va, vb = float(a[j]), float(b[j])
        if va == vb:
            out.append(np.stack([a, b, phi(va), phi(va)]))
            continue
        inner = g[(g > min(va, vb)) & (g < max(va, vb))]
        levels = np.concatenate([[va], np.sort(inner)[:: 1 if vb > va else -1], [vb]])
        for u0, u1 in zip(levels[:-1], levels[1:]):
            p0 = a + (u0 - va) / (vb - va) * (b - a)
            p1 = a + (u1 - va) / (vb - va) * (b - a)
            out.append(np.stack([p0, p1, phi(float(u0)), phi(float(u1))]))
    return np.array(out)


def _bilinear(P: np.ndarray, s: float, t: float) -> np.ndarray:
    """(M, n) points ``B(s, t)`` of the bilinear patches with corners P (M, 4, n) ordered
    ``B(0, 0), B(1, 0), B(0, 1), B(1, 1)``."""
    return (1 - t) * ((1 - s) * P[:, 0] + s * P[:, 1]) + t * ((1 - s) * P[:, 2] + s * P[:, 3])


def split_rulings(patches: np.ndarray, step: float) -> np.ndarray:
    """The patches cut along the rulings (t) into pieces no longer than ``step`` [rad]."""
    out = []
    for P in patches:
        m = max(1, math.ceil(float(max(np.linalg.norm(P[2] - P[0]), np.linalg.norm(P[3] - P[1]))) / step))
        t = np.linspace(0.0, 1.0, m + 1)
        near, far = P[None, :2] * (1 - t[:, None, None]), P[None, 2:] * t[:, None, None]
        edge = near + far  # (m+1, 2, n): the cross-sections at t
        out.append(np.concatenate([edge[:-1], edge[1:]], axis=1))
    return np.concatenate(out) if out else patches


def patches_free(robot: Robot, patches: np.ndarray, env: Environment, step: float) -> bool:
    """Every bilinear patch (M, 4, n) proven collision-free by the box lemma, cut along the rulings
    into pieces of ``step`` [rad] first, then subdivided at the midpoints."""
    todo = split_rulings(patches, step)
    used = 0
    for _ in range(_PATCH_DEPTH + 1):
        if not len(todo):
            return True
        used += len(todo)
        if used > _PATCH_BUDGET:
            return False
        M, _, n = todo.shape
        c = env.clearance(todo.reshape(-1, n)).reshape(M, 4)
        if np.any(c <= 0):
            return False
        todo = todo[~box_free(robot, todo, c)]
        if not len(todo):
            return True
        subs = []
        for s0, s1 in ((0.0, 0.5), (0.5, 1.0)):
            for t0, t1 in ((0.0, 0.5), (0.5, 1.0)):
                subs.append(np.stack([_bilinear(todo, s0, t0), _bilinear(todo, s1, t0), _bilinear(todo, s0, t1),
                                      _bilinear(todo, s1, t1)], axis=1))
        todo = np.concatenate(subs)
    return not len(todo)


def cover_joint(
    robot: Robot, R: np.ndarray, arcs: list[Arc], xp: np.ndarray, env: Environment, j: int, step: float
) -> np.ndarray | None:
    """A goal run G (ordered by increasing ``theta_j``) whose ruled surface to R is proven free,
    with its chords' corrections (module docstring), or None."""
    lo, hi = float(R[:, j].min()), float(R[:, j].max())
    mid = R[-1]
    found: list[tuple[float, np.ndarray]] = []
    for arc in arcs:
        A = arc.samples[: arc.lap + (1 if arc.closed_loop else 0)]
        for a, b in _monotone_runs(A[:, j]):
            G = A[a : b + 1]
            if G[-1, j] < G[0, j]:
                G = G[::-1]
            ks = [0]
            if robot.continuous[j]:
                ks = list(range(math.ceil((hi - G[-1, j]) / (2 * math.pi)), math.floor((lo - G[0, j]) / (2 * math.pi)) + 1))
            for k in ks:
                Gk = G.copy()
                Gk[:, j] += 2 * math.pi * k
                if Gk[0, j] <= lo and Gk[-1, j] >= hi:
                    found.append((float(np.linalg.norm(Gk - mid, axis=1).min()), Gk))
    found.sort(key=lambda t: t[0])
    for _, G in found[:4]:
        a = int(np.searchsorted(G[:, j], lo, side="right")) - 1  # the last sample at or below lo
        b = int(np.searchsorted(G[:, j], hi, side="left"))  # the first at or above hi
        G = G[max(a, 0) : b + 1]
        if len(G) >= 2 and not np.all(chords_free(robot, G[:-1], G[1:], xp, env)):
            continue
        if patches_free(robot, _patches(R, G, j), env, step):
            return G
    return None


def cover(robot: Robot, R: np.ndarray, arcs: list[Arc], xp: np.ndarray, env: Environment, step: float) -> list[np.ndarray] | None:
    """The goal runs of every joint (:func:`cover_joint`), or None when some joint is not covered."""
    runs = []
    for j in range(robot.n):
        G = cover_joint(robot, R, arcs, xp, env, j, step)
        if G is None:
            return None
        runs.append(G)
    return runs


# ------------------------------------------------------------------------------ the plan
def suggest(
    robot: Robot, start: np.ndarray, goal: np.ndarray, env: Environment, options: PlanOptions, theta0: np.ndarray, deadline: float,
    coverable: bool = True,
) -> Reposition | None:
    """The repositioning suggestion for a plan from ``theta0`` whose necessary condition fails:
    the nearest candidate self-motion (:func:`candidates`) from which a guaranteed plan exists,
    preferring one whose self-motion is covered too (tried only when ``coverable``); else the
    nearest candidate; None when no configuration of theta_0's component meets the condition.

    Without ``coverable`` no candidate can be covered, so the answer is the first candidate from
    which a guaranteed plan exists: the candidates after it are not planned (each is a whole
    surface search)."""
    mg = manifold(robot, goal, "goal", options.step_deg)
    arcs = obstacle_free_parts(robot, None, mg, env, theta0).arcs
    if not arcs:
        return None
    cands = candidates(robot, _walks(robot, start, theta0, options.step_deg), arcs, env)
    if not cands:
        return None
    inner_opts = dataclasses.replace(options, reposition=False, method="surface")
    first: Reposition | None = None
    for R in cands:
        inner = None
        try:
            inner = plan_surface(robot, start, goal, env, inner_opts, deadline, R[-1].copy())
            ok = inner.status == STATUS_GUARANTEED
            runs = cover(robot, R, arcs, mg.xp, env, options.step_deg * DEG) if ok and coverable else None
        except TimeBudgetExceededError:  # the answer stays "not guaranteed"; the suggestion says what is known
            if inner is not None and inner.status == STATUS_GUARANTEED:  # planned, its cover not proven in time
                rep = Reposition(R, R[-1].copy(), True, False, inner, [])
            else:
                rep = Reposition(R, R[-1].copy(), False, False, None, [])
            return first or rep
        rep = Reposition(R, R[-1].copy(), ok, runs is not None, inner, runs or [])
        if ok and (runs is not None or not coverable):
            return rep  # without coverable: the first guaranteed candidate, which the loop below would keep
        if first is None or (ok and not first.guaranteed_from_there):
            first = rep
    return first


def applied(base: Plan, rep: Reposition) -> Plan:
    """The plan through the self-motion: R, then the guaranteed plan from its end."""
    inner = rep.plan
    if inner is None or not (rep.guaranteed_from_there and rep.covered):
        raise InvalidInputError("the repositioning is not proven: no plan through it")
    path = np.concatenate([rep.path, inner.path[1:]])
    boxes = [inner.failure_box] if inner.failure_box is not None else []
    pts = np.concatenate([rep.path, *rep.runs])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    for b in boxes:
        lo, hi = np.minimum(lo, b[:, 0]), np.maximum(hi, b[:, 1])
    rep.applied = True
    reason = (
        f"repositioned by a self-motion of {rep.length_rad:.3g} rad along the start self-motion manifold (every failure during "
        f"it proven recoverable), then: {inner.reason}"
    )
    return Plan(
        STATUS_GUARANTEED, reason, rep.path[0].copy(), inner.goal_configuration, path, inner.goal_segment, np.stack([lo, hi], axis=1),
        inner.surface, inner.stats, dict(inner.timings_ms), base.robot, base.goal, base.environment, base.options, reposition=rep,
    )


def with_suggestion(base: Plan, rep: Reposition | None) -> Plan:
    """``base`` (necessary condition failed at the given start) carrying the suggestion and its sentence."""
    if rep is None:
        return base
    q = "[" + ", ".join(f"{v:.4g}" for v in rep.configuration) + "]"
    how = "a guaranteed plan exists from there" if rep.guaranteed_from_there else (
        "no guaranteed plan was found from there" if rep.plan is not None else "not planned from there (time budget)"
    )
    cov = (
        "; every failure during the self-motion is proven recoverable (option reposition plans through it)"
        if rep.covered
        else "; a failure before the self-motion ends is not proven recoverable, so no plan through it is offered"
    )
    base.reason = f"{base.reason}; suggestion: reposition by self-motion ({rep.length_rad:.3g} rad) to {q} rad: {how}{cov}"
    base.reposition = rep
    return base


def maybe_reposition(
    base: Plan, start: np.ndarray, theta0: np.ndarray, options: PlanOptions, deadline: float
) -> Plan:
    """After a plan from ``theta0`` ended ``necessary_condition_failed``: the plan through the
    suggested self-motion (``options.reposition`` and proven), else ``base`` with the suggestion."""
    if base.status != STATUS_NC_FAILED or base.diagnosis is None or base.diagnosis.step != "necessary":
        return base
    if time.perf_counter() > deadline:
        return base
    # a joint whose failure at theta_0 itself loses the goal (unreachable, in collision) makes a
    # failure before the self-motion starts unrecoverable: no certificate can exist then
    coverable = all(f.reason == "other_segment" for f in base.diagnosis.failed_joints)
    t0 = time.perf_counter()
    try:
        rep = suggest(base.robot, start, base.goal, base.environment, options, theta0, deadline, coverable)
    except TimeBudgetExceededError:  # the proven answer stands; the suggestion was cut by the time limit
        base.reason = f"{base.reason}; no repositioning suggestion: the time limit was reached while looking for one"
        rep = None
    if options.reposition and rep is not None and rep.guaranteed_from_there and rep.covered:
        out = applied(base, rep)
    else:
        out = with_suggestion(base, rep)
    # the timings are the whole request's: the plan from theta_0, then the suggestion (its inner plans)
    spent = (time.perf_counter() - t0) * 1e3
    out.timings_ms = {**base.timings_ms, "reposition": spent, "total": base.timings_ms.get("total", 0.0) + spent}
    return out


# -------------------------------------------------------------------------- the recovery
def recover_on_self_motion(plan: Plan, joint: int, point: np.ndarray) -> Recovery:
    """The recovery after ``joint`` locks at ``point`` of the self-motion: the line to the goal
    run at the same ``theta_joint``, then the locked-joint correction onto M_g (module docstring)."""
    rep = plan.reposition
    if rep is None or not rep.runs:
        raise InvalidInputError("this plan has no proven self-motion")
    if not 0 <= joint < plan.robot.n:
        raise InvalidInputError(f"joint must be in 0..{plan.robot.n - 1} (0-based), got {joint}")
    G = rep.runs[joint]
    v = float(point[joint])
    c = np.array([np.interp(v, G[:, joint], G[:, i]) for i in range(plan.robot.n)])
    c[joint] = v
    kin = kinematics(plan.robot)
    xp = kin.target_param(plan.goal)
    q = polish(kin, c, xp, fixed=joint, iters=20)
    q[joint] = v
    path = densify(np.array([point, c, q]), plan.options.step_deg * DEG / 4)
    err = float(np.linalg.norm(np.asarray(kin.residual(q, xp)).ravel()))
    if not np.isfinite(err) or err > 1e-6 * max(plan.robot.reach, 1.0):
        raise SolverFailedError(f"the locked-joint correction onto the goal manifold did not converge (error {err:.3g})", status="newton")
    if not plan.environment.segments_free(path[:-1], path[1:]).free.all():  # a defensive re-check: the proof covers it
        raise SolverFailedError("internal error: the recovery path is not proven collision-free", status="recovery")
    return Recovery(joint, v, path, err)


def split_failure(plan: Plan, at: float | None, configuration: np.ndarray | None) -> tuple[bool, np.ndarray]:
    """Where a failure of a repositioned plan lies: (on the self-motion?, the failure configuration)."""
    R = plan.reposition.path if plan.reposition is not None else plan.path[:1]
    if configuration is not None:
        q = np.asarray(configuration, dtype=float)
        dist, i, _ = nearest_on_path(plan.path, q)
        if dist > 1e-6:
            raise InvalidInputError(f"the failure configuration is {dist:.3g} rad from the nominal path; give a point of the path")
    else:
        if at is None or not math.isfinite(at) or not 0.0 <= at <= 1.0:
            raise InvalidInputError(f"failure 'at' must be in [0, 1], got {at}")
        q, i, _ = point_on_path(plan.path, at)
    on_R = i < len(R) - 1 and float(np.linalg.norm(q - R[-1])) > 1e-12
    return on_R, q
