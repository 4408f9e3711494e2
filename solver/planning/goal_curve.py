"""The goal curve gamma_g for arms with two or more degrees of redundancy (r >= 2).

[ft-path-planning] ("A Computational Feasibility Study of Failure-Tolerant Path Planning") plans for r = 1, where
the goal self-motion manifold M_g = f^{-1}(x_g) is a curve and its collision-free arcs are the
candidate goal segments.  For r >= 2, M_g is an r-dimensional manifold; what the failure surface
needs of a goal segment is only that it be a curve on M_g meeting every failure hyperplane
``H_j(theta_s) = {theta_j = theta_s,j}`` of the chosen start configuration theta_s.  This module
builds such a curve for one theta_s:

1. Goal configurations (:func:`goal_configurations`).  For each joint j the NLP

       min_theta |theta - theta_s|^2   s.t.   e(theta, x_g) = 0,   theta_j = theta_s,j,
                                              theta^lo <= theta <= theta^hi

   gives a configuration g_j of ``M_g ∩ H_j`` nearest to theta_s (a local minimum: several
   seeds).  The seeds are the locked-joint least-norm Newton projections onto ``M_g ∩ H_j`` of
   theta_s and of the given goal samples nearest to theta_s (every joint's rows in one kinematics
   call per step).  The NLP is solved for every joint and seed at once by Newton's method on its
   first-order conditions without the limits (:func:`_kkt_solutions`, the CasADi step
   :meth:`Kinematics.hyperplane_kkt_step`, the task error's curvature in the Hessian).  Where that
   leaves a joint no free candidate inside the limits, the g found for the other joints are
   projected onto H_j as further candidates, and IPOPT (``casadi.nlpsol``, the limits as bounds, a
   restoration phase; one solver per robot, kept in the robot cache, with the parameters
   ``[xp; theta_s; e_j]``, the joint as a one-hot selector) runs from the seeds where Newton did
   not converge or left the limits (from the others it would reach the same local solution).
   Collision enters as a selection: of the local solutions and the seeds' projections, the
   nearest one with positive clearance (:meth:`Environment.clearance`) is g_j, polished by Newton
   with theta_j held fixed so that ``theta_j = theta_s,j`` holds exactly and ``|e| <= 1e-9 reach``.
2. Order (:func:`shortest_order`): the g_j are visited in the order that makes the open polygon
   through them shortest (all orders for n <= 7, else nearest neighbour improved by 2-opt); when a
   connection fails, the next shortest orders are tried.  Two g's that coincide (a point on two
   hyperplanes) are separated first: every node of the path-planning paper's window carries one hyperplane label.
3. Curve (:func:`connect`): consecutive g's are joined by null-space motion: the chord between
   them is cut at steps of at most half a plan step (a tenth when every order fails so) and its
   points are projected onto M_g by least-norm Newton steps ``theta += J^+ e`` (the motion that
   changes the configuration least, i.e. along the null space): all at once (batched), or, when
   that is not a valid connection, one after the other, each predicted from the last one.  Every sample lies on M_g, inside
   the limits, with positive clearance, and consecutive samples are at most one step apart;
   otherwise the connection fails (and the reason names the two joints).

The samples form an :class:`~ftplan.solver.planning.types.Arc` in one chart (continuous joints
lifted next to theta_s), on which every g_j lies exactly on H_j: the window search, the fan of
monotonic paths and all its proofs of :mod:`ftplan.solver.planning.surface` apply unchanged.  The
one step of the surface that assumes r = 1, the locked-joint projection of a far-edge point onto
M_g (unique for r = 1), becomes the least-norm Newton projection with the locked joint fixed for
r >= 2; the correction proof (:func:`ftplan.solver.planning.surface.chords_free`) bounds those
corrections as for r = 1 and, since they may move every other joint, also keeps them inside the
joint limits; every recovery is re-checked (sound motion check, joint limits) before it is returned.

Angles in radians, lengths in the robot's units.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ftplan.solver.deadline import check_deadline
from ftplan.solver.kinematics.cache import robot_cache
from ftplan.solver.kinematics.model import WALK_CHUNK, kinematics
from ftplan.solver.manifolds.projection import least_norm_newton
from ftplan.solver.planning.common import Environment
from ftplan.solver.planning.types import Arc
from ftplan.solver.robots import Robot, joint_difference, within_limits

#: IPOPT iterations per hyperplane NLP solve.  Started from a point of ``M_g ∩ H_j`` (or next to
#: one) a solve converges in about 10; a hyperplane that misses M_g spends them all.  Of 1,006
#: successful solves on the planar 4R at 20 obstacles and the Panda axis task in table cells, one
#: needed more than 30 (its goal configuration may still come from the Newton projections).
MAX_ITER = 30
#: the robot-cache name of the hyperplane NLP
NLP_NAME = "goal_hyperplane_nlp"
#: largest n whose order is found by trying every permutation
BRUTE_FORCE_N = 7
#: Newton steps of the batched projection of a connection's chord points
_BATCH_NEWTON_STEPS = 20


def goal_solver(robot: Robot) -> Any:
    """The IPOPT solver of step 1 (module docstring), parameters ``p = [xp; theta_s; sel]`` with
    ``sel`` the one-hot selector of the locked joint (built once per robot, robot cache)."""

    def build() -> Any:
        kin = kinematics(robot)
        th = ca.SX.sym("theta", robot.n)
        xp = ca.SX.sym("xp", kin.xp_len)
        ts = ca.SX.sym("theta_s", robot.n)
        sel = ca.SX.sym("sel", robot.n)
        g = ca.vertcat(kin.residual(th, xp), ca.dot(sel, th - ts))
        nlp = {"x": th, "p": ca.vertcat(xp, ts, sel), "f": ca.sumsqr(th - ts), "g": g}
        opts: dict[str, Any] = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-10,
            "ipopt.constr_viol_tol": 1e-10,
            "ipopt.max_iter": MAX_ITER,
        }
        return ca.nlpsol("goal_hyperplane", "ipopt", nlp, opts)

    return robot_cache(robot).get(NLP_NAME, build)


def _bounds(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    lo = np.where(robot.limited, robot.lower, -np.inf)
    hi = np.where(robot.limited, robot.upper, np.inf)
    return lo, hi


def _locked(robot: Robot, q: np.ndarray, xp: np.ndarray, j: int, value: float) -> np.ndarray | None:
    """q with ``theta_j = value`` polished onto M_g with joint j fixed (least-norm Newton), or None
    when it does not converge to ``1e-9 reach``."""
    return _locked_rows(robot, np.asarray(q, dtype=float)[None], xp, j, value)[0]


def _locked_rows(robot: Robot, Q: np.ndarray, xp: np.ndarray, j: int, value: float) -> list[np.ndarray | None]:
    """:func:`_locked` for the rows of ``Q`` (K, n) at once (:func:`_locked_stack` for the one
    joint j): per row the polished configuration with ``theta_j = value`` exactly, or None where
    ``|e| > 1e-9 reach``."""
    values = np.zeros(robot.n)
    values[j] = value
    return _locked_stack(robot, [np.asarray(Q, dtype=float)], values, xp, [j])[0]


@dataclass
class GoalConfigurations:
    """Step 1's result: ``configs[j]`` the goal configuration on H_j (None when none was found),
    and the NLP solves spent."""

    configs: list[np.ndarray | None]
    solves: int

    @property
    def missing(self) -> list[int]:
        """Joints without a goal configuration."""
        return [j for j, g in enumerate(self.configs) if g is None]


def goal_configurations(
    robot: Robot, theta_s: np.ndarray, xp: np.ndarray, env: Environment, samples: np.ndarray, seeds_per_joint: int = 3
) -> GoalConfigurations:
    """Step 1 (module docstring): per joint the nearest collision-free goal configuration with
    ``theta_j = theta_s,j``; ``samples`` (S, n) configurations of M_g [rad] used as extra seeds
    (the ``seeds_per_joint`` nearest to theta_s)."""
    n = robot.n
    lo, hi = _bounds(robot)
    lifted = theta_s + joint_difference(robot, theta_s, samples) if len(samples) else np.zeros((0, n))
    joints = [j for j in range(n) if lo[j] <= float(theta_s[j]) <= hi[j]]
    # per joint: every sample projected onto M_g ∩ H_j (batched locked-joint Newton), the nearest
    # ones and theta_s the NLP's starts; a start equal to an earlier one would give the same minimum
    starts: dict[int, list[np.ndarray]] = {}
    seeds: list[np.ndarray] = []
    projected: dict[int, np.ndarray] = {}  # every sample's projection, for a joint left without a candidate
    for j, (P, err) in zip(joints, _project_stack(robot, [lifted] * len(joints), theta_s, xp, joints, 12)):
        rows = [theta_s.copy()]
        if len(lifted):
            P = P[np.isfinite(err) & (err <= 1e-6 * max(robot.reach, 1.0))]
            order = np.argsort(np.linalg.norm(P - theta_s, axis=1), kind="stable")
            rows += [P[i] for i in order[:seeds_per_joint]]
            projected[j] = P[order[seeds_per_joint:]]
        seeds.append(np.array(rows, dtype=float))
    for j, S, bases in zip(joints, seeds, _locked_stack(robot, seeds, theta_s, xp, joints)):
        S[:, j] = theta_s[j]
        starts[j] = []
        for base, s in zip(bases, S):
            x0 = np.clip(base if base is not None else s, lo, hi)
            if not any(np.array_equal(x0, y) for y in starts[j]):
                starts[j].append(x0)
    problems = [(j, x0) for j in joints for x0 in starts[j]]
    kkt = _kkt_solutions(robot, theta_s, xp, problems)
    solved = {j: [q for (jj, _), q in zip(problems, kkt) if jj == j] for j in joints}
    # the starts' and the NLP's local solutions' projections onto M_g ∩ H_j, all joints at once
    polished = _locked_stack(robot, [np.array(starts[j] + [q for q in solved[j] if q is not None]) for j in joints],
                             theta_s, xp, joints)
    solver = goal_solver(robot)
    configs: list[np.ndarray | None] = [None] * n
    solves = 0
    for j, mine in zip(joints, polished):
        v = float(theta_s[j])
        cands = [q for q in mine if q is not None]
        got = _pick(robot, theta_s, cands, env)
        others = [g for g in configs if g is not None]
        if got is None and others:  # ... then the other joints' g projected onto H_j
            cands += [q for q in _locked_rows(robot, np.array(others), xp, j, v) if q is not None]
            got = _pick(robot, theta_s, cands, env)
        # IPOPT (the limits as bounds, a restoration phase) from the starts where Newton did not
        # converge or left the limits (from the others it would find the same local solution)
        redo = [x0 for x0, q in zip(starts[j], solved[j]) if q is None or not within_limits(robot, q[None], tol=0.0)[0]]
        if got is None and redo:
            sel = np.zeros(n)
            sel[j] = 1.0
            ipopt = []
            for x0 in redo:
                check_deadline("the goal configurations' NLP solves")
                sol = solver(x0=x0, p=np.concatenate([xp, theta_s, sel]), lbx=lo, ubx=hi, lbg=0.0, ubg=0.0)
                ipopt.append(np.asarray(sol["x"]).ravel())
            solves += len(redo)
            cands += [q for q in _locked_rows(robot, np.array(ipopt), xp, j, v) if q is not None]
            got = _pick(robot, theta_s, cands, env)
        if got is None and len(projected.get(j, ())):  # ... then every other sample's projection onto H_j
            cands += [q for q in _locked_rows(robot, projected[j], xp, j, v) if q is not None]
            got = _pick(robot, theta_s, cands, env)
        configs[j] = got
    return GoalConfigurations(configs, solves)


def _locked_stack(
    robot: Robot, rows: list[np.ndarray], values: np.ndarray, xp: np.ndarray, joints: list[int]
) -> list[list[np.ndarray | None]]:
    """The rows of ``rows[b]`` (K_b, n) with joint ``j = joints[b]`` fixed at ``values[j]`` [rad],
    polished onto M_g for every b at once (:func:`_project_stack`, 20 steps): per joint, per row
    the configuration with ``theta_j = values[j]`` exactly, or None where ``|e| > 1e-9 reach``."""
    got = _project_stack(robot, rows, values, xp, joints, 20)
    out = []
    for j, (P, err) in zip(joints, got):
        P[:, j] = values[j]
        ok = np.isfinite(err) & (err <= 1e-9 * max(robot.reach, 1.0))
        out.append([P[i] if ok[i] else None for i in range(len(P))])
    return out


def _project_stack(
    robot: Robot, rows: list[np.ndarray], values: np.ndarray, xp: np.ndarray, joints: list[int], iters: int
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per joint j = ``joints[b]``: the rows of ``rows[b]`` (K_b, n) with ``theta_j = values[j]``,
    moved by up to ``iters`` least-norm Newton steps with joint j fixed
    (:func:`ftplan.solver.manifolds.projection.least_norm_newton`: every row of every joint in one kinematics
    evaluation per step, a row stopping below ``1e-3 * 1e-9 reach``).  Returns per joint its rows
    and their residual norms."""
    kin = kinematics(robot)
    n = robot.n
    X = np.concatenate([np.asarray(r, dtype=float).reshape(-1, n) for r in rows]) if rows else np.zeros((0, n))
    owner = np.repeat(np.arange(len(joints)), [len(r) for r in rows])
    fixed = np.asarray(joints, dtype=np.int64)[owner]
    X[np.arange(len(X)), fixed] = values[fixed]
    X = least_norm_newton(kin, X, xp, iters, 1e-12 * max(robot.reach, 1.0), fixed)
    with np.errstate(all="ignore"):
        err = np.linalg.norm(kin.residuals(X, xp), axis=1) if len(X) else np.zeros(0)
    return [(X[owner == b], err[owner == b]) for b in range(len(joints))]


#: Newton iterations on the NLP's first-order conditions (:func:`_kkt_solutions`)
KKT_ITERS = 15


def _kkt_solutions(robot: Robot, theta_s: np.ndarray, xp: np.ndarray, problems: list[tuple[int, np.ndarray]]) -> list[np.ndarray | None]:
    """Step 1's NLP without its limits, for each (joint, start) of ``problems`` at once: Newton on
    its first-order conditions (:meth:`Kinematics.hyperplane_kkt_step`, all rows in one kinematics
    call per iteration) for :data:`KKT_ITERS` iterations.  Returns per problem the configuration it
    converged to (finite, ``|c| <= 1e-6 reach``, last step below ``1e-9`` rad; the caller polishes
    it onto ``M_g ∩ H_j`` and checks the limits and the clearance), or None."""
    if not problems:
        return []
    kin = kinematics(robot)
    n = robot.n
    m = robot.m
    S = np.zeros((len(problems), 2 * n + m + 1))
    for r, (j, x0) in enumerate(problems):
        S[r, :n] = x0
        S[r, 2 * n + m + 1 - n + j] = 1.0
    step = np.full(len(problems), np.inf)
    with np.errstate(all="ignore"):
        for _ in range(KKT_ITERS):
            new = kin.evaluate("hyperplane_kkt_step", S, theta_s, xp)[0][:, :, 0]
            step = np.linalg.norm(new[:, :n] - S[:, :n], axis=1)
            S = new
            if np.all(~np.isfinite(step) | (step < 1e-12)):
                break
        Q = S[:, :n]
        err = np.linalg.norm(kin.residuals(Q, xp), axis=1)
        ok = np.all(np.isfinite(Q), axis=1) & np.isfinite(err) & (err <= 1e-6 * max(robot.reach, 1.0)) & (step < 1e-9)
    return [Q[r].copy() if ok[r] else None for r in range(len(problems))]


def _pick(robot: Robot, theta_s: np.ndarray, cands: list[np.ndarray], env: Environment) -> np.ndarray | None:
    """The candidate nearest to theta_s that lies inside the limits and has positive clearance."""
    if not cands:
        return None
    Q = np.array(cands)
    ok = within_limits(robot, Q, tol=0.0) & (env.clearance(Q) > 0)
    if not ok.any():
        return None
    d = np.linalg.norm(Q - theta_s, axis=1)
    d[~ok] = np.inf
    return Q[int(np.argmin(d))]


def shortest_order(points: np.ndarray) -> list[int]:
    """Step 2: the visiting order of ``points`` (K, n) making the open polygon through them
    shortest (every permutation for K <= :data:`BRUTE_FORCE_N`, else nearest neighbour + 2-opt)."""
    K = len(points)
    if K <= 2:
        return list(range(K))
    D = np.linalg.norm(points[:, None] - points[None], axis=2)
    if K <= BRUTE_FORCE_N:
        best, best_len = list(range(K)), math.inf
        for perm in itertools.permutations(range(K)):
            if perm[0] > perm[-1]:
                continue  # the reverse of an order already seen
            length = float(sum(D[a, b] for a, b in zip(perm[:-1], perm[1:])))
            if length < best_len - 1e-12:
                best, best_len = list(perm), length
        return best
    start = int(np.argmax(D.sum(axis=1)))
    order = [start]
    left = set(range(K)) - {start}
    while left:
        nxt = min(left, key=lambda b: (D[order[-1], b], b))
        order.append(nxt)
        left.remove(nxt)
    improved = True
    while improved:
        improved = False
        for a in range(K - 2):
            for b in range(a + 2, K):
                old = D[order[a], order[a + 1]] + (D[order[b], order[b + 1]] if b + 1 < K else 0.0)
                new = D[order[a], order[b]] + (D[order[a + 1], order[b + 1]] if b + 1 < K else 0.0)
                if new < old - 1e-12:
                    order[a + 1 : b + 1] = order[a + 1 : b + 1][::-1]
                    improved = True
    return order


def _valid(robot: Robot, S: np.ndarray, xp: np.ndarray, step: float) -> bool:
    """A connection's samples ``S`` (L, n), ends included: every sample on M_g (``|e| <= 1e-9
    reach``), consecutive samples at most ``step`` apart, all inside the joint limits."""
    err = np.linalg.norm(kinematics(robot).residuals(S, xp), axis=1)
    return bool(
        np.all(np.isfinite(err))
        and np.all(err <= 1e-9 * max(robot.reach, 1.0))
        and np.all(np.linalg.norm(np.diff(S, axis=0), axis=1) <= step)
        and np.all(within_limits(robot, S, tol=0.0))
    )


def _connect_batched(robot: Robot, a: np.ndarray, b: np.ndarray, xp: np.ndarray, step: float, pieces: int) -> np.ndarray | None:
    """The chord's interior points ``a + (k / pieces)(b - a)`` all projected onto M_g at once by
    least-norm Newton steps (:func:`ftplan.solver.manifolds.projection.least_norm_newton`), or None when the
    result is not a valid connection (:func:`_valid`, which also refuses non-finite samples)."""
    kin = kinematics(robot)
    tol = 1e-9 * max(robot.reach, 1.0)
    Q = a + (np.arange(1, pieces) / pieces)[:, None] * (b - a)
    Q = least_norm_newton(kin, Q, xp, _BATCH_NEWTON_STEPS, 1e-3 * tol)
    S = np.concatenate([a[None], Q, b[None]])
    return S if _valid(robot, S, xp, step) else None


def connect(robot: Robot, a: np.ndarray, b: np.ndarray, xp: np.ndarray, step: float, piece: float = 0.5) -> np.ndarray | None:
    """Step 3: samples (L, n) of a null-space motion on M_g from a to b (both on M_g), the chord
    cut into pieces of at most ``piece * step`` [rad] and its points moved onto M_g by least-norm
    Newton corrections; the ends are a and b exactly.  First every chord point is projected at
    once (:func:`_connect_batched`); when that is not a valid connection the chord is followed
    point by point, each predicted from the last projected one (``theta += (b - theta) / steps
    left``, then least-norm Newton: :meth:`Kinematics.walk_step`, run in compiled chunks).  None
    when Newton does not
    converge, a sample leaves the limits, two consecutive samples are more than ``step`` apart or
    the last one misses b by more than a step.  Clearances are checked by the caller."""
    kin = kinematics(robot)
    pieces = max(1, math.ceil(float(np.linalg.norm(b - a)) / (piece * step)))
    fast = _connect_batched(robot, a, b, xp, step, pieces)
    if fast is not None:
        return fast
    tol = 1e-9 * max(robot.reach, 1.0)
    n = robot.n
    state = np.concatenate([a, b, [float(pieces)]])
    chunks = [a[None].copy()]
    left = pieces - 1
    while left > 0:  # the walk in compiled chunks of WALK_CHUNK steps (Kinematics.walk_step)
        S = kin.at(f"walk:{WALK_CHUNK}", state, xp)[0]
        take = min(left, WALK_CHUNK)
        if not np.all(np.isfinite(S[:, :take])):
            return None
        chunks.append(S[:n, :take].T)
        state = S[:, take - 1]
        left -= take
    S = np.concatenate(chunks + [b[None]])
    err = np.linalg.norm(kin.residuals(S[1:-1], xp), axis=1) if len(S) > 2 else np.zeros(0)
    if not (np.all(err <= tol) and np.all(np.linalg.norm(np.diff(S, axis=0), axis=1) <= step)):
        return None
    return S if bool(np.all(within_limits(robot, S, tol=0.0))) else None


@dataclass
class GoalCurve:
    """Steps 2 and 3's result: the curve as an arc (None when every order tried failed), the goal
    configurations in curve order with their joints, and the reason of a failure."""

    arc: Arc | None
    nodes: np.ndarray
    joints: list[int]
    reason: str = ""


def _separate(robot: Robot, g: np.ndarray, others: list[np.ndarray], j: int, xp: np.ndarray, step: float) -> np.ndarray | None:
    """A configuration of ``M_g ∩ H_j`` about ``step / 4`` from g (which coincides with another
    goal configuration): g moved along a null direction of ``[J; e_j^T]`` and projected back with
    joint j fixed.  Each window node carries one hyperplane label, so two hyperplanes need two
    nodes.  None when no such point is found at least ``1e-6`` rad from every one of ``others``."""
    kin = kinematics(robot)
    A = np.vstack([np.asarray(kin.jac(g)), np.eye(robot.n)[j]])
    basis = np.linalg.svd(A)[2][np.linalg.matrix_rank(A):]
    for d in basis:
        for sign in (1.0, -1.0):
            q = _locked(robot, g + sign * 0.25 * step * d, xp, j, float(g[j]))
            if q is not None and all(np.max(np.abs(q - o)) > 1e-6 for o in others) and bool(within_limits(robot, q[None], tol=0.0)[0]):
                return q
    return None


def _orders(points: np.ndarray, count: int) -> list[list[int]]:
    """The shortest order (:func:`shortest_order`), then up to ``count - 1`` alternatives: the
    shortest orders among those starting or ending elsewhere (for a connection that fails)."""
    best = shortest_order(points)
    out = [best]
    K = len(points)
    if K <= 2 or K > BRUTE_FORCE_N:
        return out
    D = np.linalg.norm(points[:, None] - points[None], axis=2)
    ranked = sorted(
        (float(sum(D[a, b] for a, b in zip(p[:-1], p[1:]))), p) for p in itertools.permutations(range(K)) if p[0] < p[-1]
    )
    for _, p in ranked:
        if len(out) >= count:
            break
        if list(p) not in out:
            out.append(list(p))
    return out


#: piece of a retried connection [plan steps]
FINE_PIECE = 0.1
#: visiting orders tried when a connection fails
ORDERS_TRIED = 3


def goal_curve(robot: Robot, configs: list[np.ndarray], xp: np.ndarray, env: Environment, step: float) -> GoalCurve:
    """Steps 2 and 3: the g's (one per joint, lifted next to theta_s; a g that coincides with an
    earlier one is moved by :func:`_separate`) in their shortest order, joined by :func:`connect`
    (the next shortest orders when a connection fails, then the same orders at finer pieces);
    every sample must have positive clearance."""
    pts: list[np.ndarray] = []
    joints: list[int] = []
    for j, g in enumerate(configs):
        if any(np.max(np.abs(p - g)) <= 1e-6 for p in pts):
            moved = _separate(robot, g, pts, j, xp, step)
            if moved is None or not env.clearance(moved[None])[0] > 0:
                return GoalCurve(None, np.array(pts), joints, f"the goal configuration of joint {j} coincides with another one "
                                 "and no free configuration of that failure hyperplane was found next to it")
            g = moved
        pts.append(g)
        joints.append(j)
    P0 = np.array(pts)
    reason = ""
    # the orders share connections: each (from, to, piece) is computed once, with its clearances
    # (connect is deterministic and a clearance does not depend on its batch: the memo changes no result)
    memo: dict[tuple[int, int, float], tuple[np.ndarray, np.ndarray] | None] = {}

    def joined(a: int, b: int, piece: float) -> tuple[np.ndarray, np.ndarray] | None:
        if (a, b, piece) not in memo:
            check_deadline("the goal curve's connections")
            seg = connect(robot, P0[a], P0[b], xp, step, piece)
            memo[a, b, piece] = None if seg is None else (seg, env.clearance(seg))
        return memo[a, b, piece]

    for piece, order in itertools.product((0.5, FINE_PIECE), _orders(P0, ORDERS_TRIED)):
        P = P0[order]
        js = [joints[i] for i in order]
        parts, clear = [], []
        for k in range(len(P) - 1):
            got = joined(order[k], order[k + 1], piece)
            if got is None:
                reason = (f"the null-space motion on the goal manifold from the goal configuration of joint {js[k]} to that of "
                          f"joint {js[k + 1]} failed (Newton or joint limits)")
                break
            parts.append(got[0] if k == 0 else got[0][1:])
            clear.append(got[1] if k == 0 else got[1][1:])
        else:
            S = np.concatenate(parts) if parts else P.copy()
            C = np.concatenate(clear) if clear else env.clearance(S)
            if np.all(C > 0):
                return GoalCurve(Arc(S, C, len(S), False), P, js)
            i = int(np.argmin(C))
            reason = (f"the null-space motion on the goal manifold between the goal configurations is blocked (clearance "
                      f"{float(C[i]):.3g} at sample {i})")
    return GoalCurve(None, P0, joints, reason)
