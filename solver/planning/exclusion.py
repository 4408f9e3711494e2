"""Proofs that a locked joint cannot reach a task point, for any redundancy (the path-planning paper's necessary condition).

[ft-path-planning] ("A Computational Feasibility Study of Failure-Tolerant Path Planning") needs, for every joint
j and every value v it may lock at, a configuration with ``theta_j = v`` (the other joints free
within their limits) whose task point is the goal.  :func:`locked_unreachable` proves that there is
none, by branch and bound over the free joints' box with a certified enclosure of the tool point
on every sub-box; it never traces the goal self-motion manifold, so r does not matter.  Only the
tool *position* is used: for pose and axis tasks the position is part of the task, so a position
that cannot be reached is a sound proof for them too (weaker: the orientation is not used).
``docs/exclusion.md`` has the argument at length.

*Kinematics.*  The chain is written as a product of exponentials about theta = 0 (each joint
turns the distal part about its axis there), taken from the robot's own symbolic chain and checked
against it (tool point and Jacobian) and against its polyline; any disagreement and no proof is
attempted.

*Invariants* (tried in this order; the first that proves wins).  A flat F (a point S or a line) and
the tool's distance ``rho`` from F with its coordinates along F, ``q(p)``; for two points
``|p - x| >= |q(p) - q(x)|``, so a lower bound of ``|q(theta) - q_x|`` is one of the distance.

- spherical: the leading free joints whose axes meet in one point S (a spherical shoulder): their
  rotations keep ``|p - S|``, so they leave the box (axes passing S at most eps away: invariant up
  to ``(3^m - 1) eps`` for m joints, taken off);
- cylindrical: the first free joint e whose axis is fixed in the world (joint 0, or joint 1 when
  joint 0 is the locked one): its rotation keeps the distance from that axis and the height along
  it, so it leaves the box;
- none: the tool point itself, every free joint in the box.

The eliminated joints' limits are not used (a relaxation: what is unreachable for every value of
theirs is unreachable within their limits); "none" uses every limit.

*Enclosure on a box* ``c +- h`` (j at v, eliminated joints fixed).  With ``V_i = dp/dtheta_i =
a_i x (p - o_i)`` (``|V_i|`` is the tool's distance from joint i's axis, which depends on the joints
distal to i only):

- ``|V_i| <= L_i`` everywhere, ``L_i`` the length of the arm polyline from joint i's axis point to
  the tool point (its segments are rigid), and on the box ``|V_i| <= rho_i = min(L_i, |V_i(c)| +
  sum_{l > i} rho_l h_l)`` (from the last joint back: the tool moves relative to joint i's axis by
  at most that much); a joint whose axis passes through the tool point gets ``rho_i ~ 0`` and is
  never halved;
- first order: ``|p(theta) - p(c)| <= D1 = sum_i rho_i h_i`` (mean value along the segment c -> theta);
- second order: ``|d^2 p / dtheta_i dtheta_k| <= rho_max(i,k)`` (the derivative of ``V_i`` along joint
  k is ``a_k x V_i`` for ``k <= i`` and ``a_i x V_k`` for ``k > i``), so by Taylor's theorem with the
  integral remainder ``|p(theta) - p(c) - J(c) delta| <= R2 = 1/2 sum_ik rho_max(i,k) h_i h_k``.

Two lower bounds of ``|q(theta) - q_x|`` on the box, both sound, the larger counts:

- Lipschitz: ``|q(c) - q_x| - min(D1, sum_i |V_i(c)| h_i + R2)`` (q is 1-Lipschitz in p);
- support: with u the unit vector from ``q_x`` to ``q(c)`` (``u_rho`` its radial component, ``u_F``
  the rest), w the unit radial direction of p(c) and ``U = u_rho w + B u_F`` (B an orthonormal basis
  of F's directions): ``|q - q_x| >= u . (q - q_x)``; if ``u_rho >= 0``, ``rho >= w . (p - o)`` makes
  it at least ``U . (p - o) - u . q_x``, linear in p, hence at least ``|q(c) - q_x| - sum_i |U .
  V_i(c)| h_i - R2``; if ``u_rho < 0``, ``rho <= s + |t|^2 / (2 s)`` (s the component of ``p - o``
  along w, t the rest off F, ``s >= s_min > 0``, ``|t| <= T``, both bounded like p) costs the extra
  ``|u_rho| T^2 / (2 s_min)``.  This bound is second order in h where the distance is smooth, so
  the boxes near the closest approach need halving only until ``h ~ sqrt(gap)``.

A box is excluded when its bound exceeds a threshold (:data:`TARGET_SHARE` of the smallest
distance met at any box centre or by the local search, at least :data:`MIN_GAP` times the reach);
every bound has the slack (:data:`ROUNDING` times the reach for floating-point error, the values
being computed to ~1e-14 of it; plus the spherical allowance) taken off.  A box that is not
excluded is halved along the joint with the largest ``rho_i h_i``.  The proof holds when every box
is excluded: the boxes cover the free joints' limits (continuous joints: a full turn), so every
configuration lies in an excluded box.  The certified bound is the least bound of the excluded
boxes.

Before the search, a local search (damped Gauss-Newton in q from seeded random configurations)
looks for a configuration reaching the goal; one within :data:`REACHED` times the reach ends the
attempt with this invariant (the goal is reachable, or too close to be proven), and the nearest
distance it finds sets the first threshold.  None when every invariant fails or the time budget
runs out.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ftplan.solver.kinematics.cache import robot_cache
from ftplan.solver.robots import Robot

#: default time budget of one proof [s]
TIME_BUDGET_S = 2.0
#: boxes evaluated per batch
BATCH = 1024
#: allowance for floating-point error, times the reach, taken off every lower bound
ROUNDING = 1e-9
#: a proof needs a certified distance above this, times the reach
MIN_GAP = 1e-7
#: a configuration of the local search this close to the goal (times the reach) ends the attempt
REACHED = 1e-6
#: boxes are excluded above this share of the smallest distance met
TARGET_SHARE = 0.75
#: seeds and damped Gauss-Newton iterations of the local search
SEEDS = 128
GAUSS_NEWTON_STEPS = 25
#: a box narrower than this [rad] in every joint ends the attempt (the goal is all but reached)
MIN_HALF_WIDTH = 1e-9
#: axes passing this close (times the reach) to a common point make a spherical invariant
SPHERE_TOLERANCE = 1e-5
#: configurations at which the polyline and the symbolic chain are checked against each other
CHECK_CONFIGURATIONS = 8


@dataclass(frozen=True)
class Exclusion:
    """A proof that joint ``joint`` locked at ``value`` [rad] cannot reach the goal position.

    bound: certified lower bound of the distance between the tool point and the goal position over
    every configuration of the other joints within their limits [length]; boxes: boxes evaluated;
    invariant: ``"spherical"`` (the distance from the point where the axes of the ``eliminated``
    joints meet), ``"cylindrical"`` (distance from and height along the ``eliminated`` joint's
    axis), whose joints' limits the proof does not use, or ``"none"`` (the tool point itself, every
    limit used); seconds: time taken; method: the argument's name."""

    joint: int
    value: float
    bound: float
    boxes: int
    invariant: str
    eliminated: tuple[int, ...]
    seconds: float
    method: str = "branch and bound"

    def text(self) -> str:
        """The argument in words, for a plan's reason."""
        return (f"the tool point stays at least {self.bound:.3g} length units from it over every configuration of the other "
                f"joints within their limits ({self.method}, {self.boxes} boxes)")


@dataclass(frozen=True)
class _Chain:
    """A robot's chain as a product of exponentials about its reference configuration (theta = 0):
    joint i turns about the unit axis ``a0[i]`` through ``o0[i]``, the tool point is ``p0`` there
    (planar arms in the z = 0 plane of 3-D space); ``lever`` the bounds L_i; ``valid`` False when
    this chain and the robot's own (symbolic chain, polyline) disagree: no proof is then attempted."""

    a0: np.ndarray
    o0: np.ndarray
    p0: np.ndarray
    lever: np.ndarray
    valid: bool = True

    def transforms(self, thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K, n) -> world joint axes (K, 3, n), their points (K, 3, n) and tool points (K, 3).
        Rotations are kept as (3, 3, K) arrays (numpy multiplies them fastest that way)."""
        K, n = thetas.shape
        R = np.repeat(np.eye(3)[:, :, None], K, axis=2)
        t = np.zeros((3, K))
        A, O = np.empty((K, 3, n)), np.empty((K, 3, n))

        def apply(M: np.ndarray, v: np.ndarray) -> np.ndarray:
            return M[:, 0] * v[0] + M[:, 1] * v[1] + M[:, 2] * v[2]

        for i in range(n):
            A[:, :, i] = apply(R, self.a0[i]).T
            Ro = apply(R, self.o0[i])
            O[:, :, i] = (Ro + t).T
            R = _compose(R, _rotations(self.a0[i], thetas[:, i]))
            t = t + Ro - apply(R, self.o0[i])
        return A, O, (apply(R, self.p0) + t).T

    def evaluate(self, thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(K, n) -> tool points (K, 3) and Jacobians ``dp/dtheta`` (K, 3, n), ``a_i x (p - o_i)``."""
        A, O, p = self.transforms(thetas)
        return p, np.cross(A, p[:, :, None] - O, axis=1)


def _compose(R: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """The products ``R_k Q_k`` of two stacks of 3 x 3 matrices kept as (3, 3, K) arrays: column by
    column, each entry the sum of its three products in order (the same numbers as
    ``np.einsum("ack,cbk->abk", R, Q)``, a third of its time for K = 1024)."""
    out = np.empty_like(R)
    for b in range(3):
        out[:, b] = R[:, 0] * Q[0, b] + R[:, 1] * Q[1, b] + R[:, 2] * Q[2, b]
    return out


def _rotations(axis: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(K,) angles about the unit ``axis`` -> (3, 3, K): Rodrigues' formula
    ``R = I cos t + [a]_x sin t + a a^T (1 - cos t)``."""
    a = np.asarray(axis, dtype=float)
    t = np.asarray(t, dtype=float)
    c, s = np.cos(t), np.sin(t)
    cross = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3)[:, :, None] * c + cross[:, :, None] * s + np.outer(a, a)[:, :, None] * (1.0 - c)


def _in_3d(v: Any, dim: int) -> Any:
    return v if dim == 3 else ca.vertcat(v, 0)


def _symbolic(robot: Robot) -> ca.Function:
    """theta -> (tool point, its Jacobian, joint axes (3, n), axis points (3, n)) from the robot's chain."""
    q = ca.SX.sym("q", robot.n)
    ch = robot.chain(q)
    tip = _in_3d(ch.tip, robot.dim)
    axes = ca.repmat(ca.DM([0.0, 0.0, 1.0]), 1, robot.n) if ch.z_axes is None else ca.horzcat(*ch.z_axes)
    points = ca.horzcat(*[_in_3d(ch.points[k], robot.dim) for k in ch.axis_point_index])
    return ca.Function("tool_chain", [q], [tip, ca.jacobian(tip, q), axes, points])


def _build_chain(robot: Robot) -> _Chain:
    f = _symbolic(robot)
    p0, _, A, O = (np.asarray(v, dtype=float) for v in f(np.zeros(robot.n)))
    a0 = (A / np.linalg.norm(A, axis=0)).T
    P0 = robot.joint_points(np.zeros((1, robot.n)))[0]
    seg = np.linalg.norm(np.diff(P0, axis=0), axis=1)
    tail = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])
    lever = tail[np.asarray(robot.axis_point_index())] * (1 + 1e-12) + 1e-12 * robot.reach
    chain = _Chain(a0, O.T.copy(), p0.reshape(3), lever)
    return chain if _consistent(robot, chain, f, seg) else _Chain(a0, O.T.copy(), p0.reshape(3), lever, valid=False)


def _consistent(robot: Robot, chain: _Chain, f: ca.Function, seg: np.ndarray) -> bool:
    """The product of exponentials against the robot's symbolic chain (tool point and Jacobian), and
    the lever bounds' premise (the polyline's segments rigid, its last vertex the tool point), at
    seeded random configurations."""
    rng = np.random.default_rng(0)
    lo, hi = np.where(robot.continuous, -math.pi, robot.lower), np.where(robot.continuous, math.pi, robot.upper)
    Q = rng.uniform(lo, hi, (CHECK_CONFIGURATIONS, robot.n))
    p, J = chain.evaluate(Q)
    P = robot.joint_points(Q)
    last = np.concatenate([P[:, -1], np.zeros((len(Q), 3 - robot.dim))], axis=1)
    tol = ROUNDING * robot.reach
    ok = bool(np.all(np.abs(np.linalg.norm(np.diff(P, axis=1), axis=2) - seg) <= tol) and np.all(np.abs(p - last) <= tol))
    for k in range(len(Q)):
        tip, jac = (np.asarray(v, dtype=float) for v in f(Q[k])[:2])
        ok = ok and bool(np.all(np.abs(tip.reshape(3) - p[k]) <= tol) and np.all(np.abs(jac - J[k]) <= tol))
    return ok


def _chain(robot: Robot) -> _Chain:
    return robot_cache(robot).get("exclusion_chain", lambda: _build_chain(robot))


@dataclass(frozen=True)
class _Problem:
    """Joint j locked at v, with an invariant: the tool's distance from a flat F (the point S, or
    the line of an axis: origin o, orthonormal basis B (3, f) of F's directions, f = 0 or 1) and
    its coordinates along F do not depend on the ``eliminated`` joints, up to ``slack`` [length]
    (rounding, and S lying on the axes only up to ``eps``).  ``dims`` the box joints, ``centre`` /
    ``half`` the initial box (locked and eliminated joints at their reference values, half-width
    0), ``qx`` the goal's invariant coordinates."""

    j: int
    v: float
    invariant: str
    eliminated: tuple[int, ...]
    dims: np.ndarray
    centre: np.ndarray
    half: np.ndarray
    o: np.ndarray
    B: np.ndarray
    qx: np.ndarray
    slack: float
    reach: float


def _reference(robot: Robot, chain: _Chain, j: int, v: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reference configuration (joint j at v, the others at 0) and the joint axes there: unit
    directions (n, 3) and points on them (n, 3)."""
    ref = np.zeros(robot.n)
    ref[j] = v
    A, O, _ = chain.transforms(ref[None])
    return ref, (A[0] / np.linalg.norm(A[0], axis=0)).T, O[0].T


#: joint -> (lower, upper) [rad]: ranges that replace joints' limits in a proof (a range for the
#: locked joint makes it a box joint instead of a fixed one)
Ranges = dict[int, tuple[float, float]]


def _box(robot: Robot, ref: np.ndarray, dims: np.ndarray, ranges: Ranges | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The initial box: the limits of the joints ``dims`` (continuous ones: a full turn; a joint of
    ``ranges``: its range instead), the others at their reference values."""
    lo = np.where(robot.continuous, -math.pi, robot.lower)
    hi = np.where(robot.continuous, math.pi, robot.upper)
    for i, (a, b) in (ranges or {}).items():
        lo[i], hi[i] = float(a), float(b)
    centre, half = ref.copy(), np.zeros(robot.n)
    centre[dims] = (lo[dims] + hi[dims]) / 2
    half[dims] = (hi[dims] - lo[dims]) / 2
    return centre, half


def _goal_point(robot: Robot, goal: np.ndarray) -> np.ndarray:
    x = np.zeros(3)
    x[: robot.dim] = np.asarray(goal, dtype=float).reshape(-1)[: robot.dim]
    return x


def _free(robot: Robot, j: int, ranges: Ranges | None) -> list[int]:
    """The box joints before any elimination: every joint but j, and j too when it has a range."""
    return [i for i in range(robot.n) if i != j or j in (ranges or {})]


def _cylinder(robot: Robot, chain: _Chain, j: int, v: float, goal: np.ndarray, ranges: Ranges | None = None) -> _Problem | None:
    """The invariant of the first free joint e (its axis is fixed in the world): distance from
    that axis and height along it.  None when e has a range (its limits would not be used) or the
    locked joint 0 has one (e's axis would not be fixed)."""
    e = 0 if j != 0 else 1
    if e in (ranges or {}) or (e == 1 and 0 in (ranges or {})):
        return None
    ref, A, O = _reference(robot, chain, j, v)
    dims = np.array([i for i in _free(robot, j, ranges) if i != e], dtype=int)
    centre, half = _box(robot, ref, dims, ranges)
    B = A[e][:, None]
    qx = _coordinates(_goal_point(robot, goal)[None], O[e], B)[0][0]
    return _Problem(j, v, "cylindrical", (e,), dims, centre, half, O[e], B, qx, ROUNDING * robot.reach, float(robot.reach))


def _sphere(robot: Robot, chain: _Chain, j: int, v: float, goal: np.ndarray, ranges: Ranges | None = None) -> _Problem | None:
    """The invariant of the leading free joints whose axes meet in one point S (a spherical
    shoulder): the distance from S, or None when fewer than two such joints.  Axes passing S at
    most ``eps`` away leave the distance invariant up to ``(3^m - 1) eps`` for m such joints (each
    rotation about an axis moves a point by at most twice its distance from the axis)."""
    ref, A, O = _reference(robot, chain, j, v)
    free = _free(robot, j, ranges)
    S = _meeting_point(A[free[0]], O[free[0]], A[free[1]], O[free[1]])
    if S is None:
        return None
    run, eps = [], 0.0
    for i in free:  # the leading free joints; a joint with a range ends the run (its range must be used)
        d = _line_distance(S, A[i], O[i])
        if d > SPHERE_TOLERANCE * robot.reach or i in (ranges or {}):
            break
        run.append(i)
        eps = max(eps, d)
    dims = np.array([i for i in free if i not in run], dtype=int)
    if len(run) < 2 or not len(dims):
        return None
    centre, half = _box(robot, ref, dims, ranges)
    B = np.zeros((3, 0))
    qx = _coordinates(_goal_point(robot, goal)[None], S, B)[0][0]
    slack = (3.0 ** len(run) - 1.0) * eps + ROUNDING * robot.reach
    return _Problem(j, v, "spherical", tuple(run), dims, centre, half, S, B, qx, slack, float(robot.reach))


def _plain(robot: Robot, chain: _Chain, j: int, v: float, goal: np.ndarray, ranges: Ranges | None = None) -> _Problem:
    """No invariant: the tool point itself, every free joint in the box (the only problem that uses
    every joint limit)."""
    ref, _, _ = _reference(robot, chain, j, v)
    dims = np.array(_free(robot, j, ranges), dtype=int)
    centre, half = _box(robot, ref, dims, ranges)
    B = np.eye(3)
    qx = _coordinates(_goal_point(robot, goal)[None], np.zeros(3), B)[0][0]
    return _Problem(j, v, "none", (), dims, centre, half, np.zeros(3), B, qx, ROUNDING * robot.reach, float(robot.reach))


def _line_distance(x: np.ndarray, a: np.ndarray, o: np.ndarray) -> float:
    y = x - o
    return float(np.linalg.norm(y - (y @ a) * a))


def _meeting_point(a1: np.ndarray, o1: np.ndarray, a2: np.ndarray, o2: np.ndarray) -> np.ndarray | None:
    """The midpoint of the closest points of two lines, or None when they are (nearly) parallel."""
    n = np.cross(a1, a2)
    if float(np.linalg.norm(n)) < 1e-6:
        return None
    # o1 + s a1 - (o2 + t a2) orthogonal to a1 and a2
    M = np.array([[a1 @ a1, -(a1 @ a2)], [a1 @ a2, -(a2 @ a2)]])
    s, t = np.linalg.solve(M, np.array([(o2 - o1) @ a1, (o2 - o1) @ a2]))
    return 0.5 * (o1 + s * a1 + o2 + t * a2)


def _coordinates(P: np.ndarray, o: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K, 3) points -> invariant coordinates (K, 1 + f): distance from the flat (o, B) and the
    coordinates along it; and the radial vectors (K, 3) with their norms (K,)."""
    y = P - o
    along = y @ B
    radial = y - along @ B.T
    rho = np.linalg.norm(radial, axis=1)
    return np.concatenate([rho[:, None], along], axis=1), radial, rho


def _box_levers(col: np.ndarray, H: np.ndarray, lever: np.ndarray) -> np.ndarray:
    """Per box and joint, a bound of the tool's distance from joint i's axis over the box:
    ``min(L_i, |V_i(c)| + sum_{l > i} rho_l h_l)``, from the last joint back."""
    rho = np.empty_like(col)
    acc = np.zeros(len(col))
    for i in range(col.shape[1] - 1, -1, -1):
        rho[:, i] = np.minimum(lever[i], col[:, i] + acc)
        acc += rho[:, i] * H[:, i]
    return rho


def _spread(vec: np.ndarray, J: np.ndarray, H: np.ndarray) -> np.ndarray:
    """``sum_i |vec . V_i(c)| h_i`` per box: how far the box moves the tool along ``vec`` to first order."""
    return (np.abs(np.einsum("kd,kdn->kn", vec, J)) * H).sum(axis=1)


def _support_bound(pb: _Problem, J: np.ndarray, H: np.ndarray, D1: np.ndarray, R2: np.ndarray, d: np.ndarray,
                   dn: np.ndarray, radial: np.ndarray, rc: np.ndarray) -> np.ndarray:
    """The second-order bound along ``u = d / |d|`` (module docstring); -inf where undefined."""
    off_flat = rc > 1e-12 * pb.reach
    ok = (off_flat | (pb.B.shape[1] == 3)) & (dn > 0)  # no radial part without an invariant
    w = radial / np.where(off_flat, rc, 1.0)[:, None]
    u = d / np.where(ok, dn, 1.0)[:, None]
    lb = dn - _spread(u[:, :1] * w + u[:, 1:] @ pb.B.T, J, H) - R2
    inward = ok & (u[:, 0] < 0)
    if inward.any():
        # the tool's offset from p(c) across w and F, to first order: V_i minus its parts along w and B
        Vt = J - np.einsum("kd,kn->kdn", w, np.einsum("kd,kdn->kn", w, J)) - np.einsum("dg,kgn->kdn", pb.B, np.einsum("dg,kdn->kgn", pb.B, J))
        T = np.minimum((np.linalg.norm(Vt, axis=1) * H).sum(axis=1) + R2, D1)
        s_min = np.maximum(rc - _spread(w, J, H) - R2, rc - D1)
        pos = s_min > 0
        extra = np.where(pos, -u[:, 0] * T**2 / (2 * np.where(pos, s_min, 1.0)), np.inf)
        lb = np.where(inward, lb - extra, lb)
    return np.where(ok, lb, -np.inf)


def _bounds(chain: _Chain, pb: _Problem, C: np.ndarray, H: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boxes (centres C, half-widths H; (K, n)) -> certified lower bounds of ``|q - q_x|`` on each
    box (the slack taken off), the distances at the centres, and the joint to halve."""
    P, J = chain.evaluate(C)
    col = np.linalg.norm(J, axis=1)
    rho = _box_levers(col, H, chain.lever)
    D1 = (rho * H).sum(axis=1)
    below = np.cumsum(H, axis=1) - H  # sum_{k < i} h_k
    R2 = (rho * H * (below + 0.5 * H)).sum(axis=1)
    q, radial, rc = _coordinates(P, pb.o, pb.B)
    d = q - pb.qx
    dn = np.linalg.norm(d, axis=1)
    lip = dn - np.minimum(D1, (col * H).sum(axis=1) + R2)
    lb = np.maximum(lip, _support_bound(pb, J, H, D1, R2, d, dn, radial, rc)) - pb.slack
    return lb, dn, np.argmax(rho * H, axis=1)


def _local_search(chain: _Chain, pb: _Problem, seed: int = 0) -> float:
    """The smallest ``|q - q_x|`` found by damped Gauss-Newton from :data:`SEEDS` seeded random
    configurations of the box (an upper bound of the distance to the reachable set, up to the slack)."""
    rng = np.random.default_rng(seed)
    lo, hi = pb.centre - pb.half, pb.centre + pb.half
    Th = rng.uniform(lo, hi, (SEEDS, len(pb.centre)))
    best = math.inf
    f = 1 + pb.B.shape[1]
    lam2 = (1e-3 * pb.reach) ** 2
    for _ in range(GAUSS_NEWTON_STEPS):
        P, J = chain.evaluate(Th)
        q, radial, rc = _coordinates(P, pb.o, pb.B)
        r = q - pb.qx
        best = min(best, float(np.linalg.norm(r, axis=1).min()))
        w = radial / np.maximum(rc, 1e-12 * pb.reach)[:, None]
        G = np.concatenate([np.einsum("kd,kdn->kn", w, J)[:, None], np.einsum("dg,kdn->kgn", pb.B, J)], axis=1)[:, :, pb.dims]
        step = -np.einsum("kin,kij,kj->kn", G, np.linalg.inv(G @ G.transpose(0, 2, 1) + lam2 * np.eye(f)), r)
        Th[:, pb.dims] = np.clip(Th[:, pb.dims] + np.clip(step, -0.5, 0.5), lo[pb.dims], hi[pb.dims])
    return best


def locked_unreachable(
    robot: Robot, j: int, v: float, goal: np.ndarray, time_budget_s: float = TIME_BUDGET_S, ranges: Ranges | None = None
) -> Exclusion | None:
    """A proof that joint j locked at v [rad] cannot put the tool point at the goal's position with
    the other joints within their limits (an :class:`Exclusion`), or None: not proven (reachable,
    too close to tell, or out of time).  ``goal`` a task vector of the robot's task (its first
    ``dim`` numbers are the position).  The spherical invariant is tried first where the robot has
    one (fewest box joints), then the cylindrical one, then none (every joint limit used).  Never a
    false proof (module docstring).

    ``ranges`` (joint -> (lower, upper) [rad], inside the joint's limits) narrows those joints'
    limits: the proof is then for them within their ranges.  A range for j itself makes j a box
    joint (v only fixes the reference configuration): the proof is that no configuration with
    ``theta_j`` in its range reaches the goal.  A joint with a range is never eliminated by an
    invariant, nor is any joint distal to it eliminated (the eliminations need the joints before
    them at their reference values)."""
    t0 = time.perf_counter()
    deadline = t0 + time_budget_s
    chain = _chain(robot)
    if not chain.valid or not 0 <= j < robot.n or robot.n < 3:
        return None
    for i, (a, b) in (ranges or {}).items():
        if not (0 <= i < robot.n and a <= b) or (robot.limited[i] and not robot.continuous[i] and (a < robot.lower[i] or b > robot.upper[i])):
            return None
    for make in (_sphere, _cylinder, _plain):
        pb = make(robot, chain, j, float(v), goal, ranges)
        if pb is None:
            continue
        if time.perf_counter() > deadline:
            return None
        best = _local_search(chain, pb)
        found = _branch_and_bound(chain, pb, best, t0, deadline)
        if found is not None:
            return found
    return None


def _branch_and_bound(chain: _Chain, pb: _Problem, best: float, t0: float, deadline: float) -> Exclusion | None:
    """Halve the boxes that are not excluded until none is left (a proof) or the attempt ends."""
    stack_C, stack_H = [pb.centre[None]], [pb.half[None]]
    pending, boxes, certified = 1, 0, math.inf
    while pending:
        if best <= REACHED * pb.reach + pb.slack or time.perf_counter() > deadline:
            return None
        C, H = _pop(stack_C, stack_H, BATCH)
        pending -= len(C)
        lb, dn, split = _bounds(chain, pb, C, H)
        boxes += len(C)
        best = min(best, float(dn.min()))
        out = lb > max(MIN_GAP * pb.reach, TARGET_SHARE * best)
        if out.any():
            certified = min(certified, float(lb[out].min()))
        C, H, split = C[~out], H[~out], split[~out]
        if len(C) and float(H.max(axis=1).min()) < MIN_HALF_WIDTH:
            return None
        if len(C):
            lo, hi, H2 = _halve(C, H, split)
            stack_C += [lo, hi]
            stack_H += [H2, H2]
            pending += 2 * len(C)
    return Exclusion(pb.j, pb.v, certified, boxes, pb.invariant, pb.eliminated, time.perf_counter() - t0)


def _pop(stack_C: list[np.ndarray], stack_H: list[np.ndarray], k: int) -> tuple[np.ndarray, np.ndarray]:
    """The last (up to) k boxes of the stack, removed from it (a depth-first order keeps it short)."""
    Cs, Hs, count = [], [], 0
    while stack_C and count < k:
        C, H = stack_C.pop(), stack_H.pop()
        if count + len(C) > k:
            cut = len(C) - (k - count)
            stack_C.append(C[:cut])
            stack_H.append(H[:cut])
            C, H = C[cut:], H[cut:]
        Cs.append(C)
        Hs.append(H)
        count += len(C)
    return np.concatenate(Cs), np.concatenate(Hs)


def _halve(C: np.ndarray, H: np.ndarray, split: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each box halved along its joint ``split``: the lower and upper children's centres and their
    (common) half-widths."""
    rows = np.arange(len(C))
    H2 = H.copy()
    H2[rows, split] /= 2
    lo, hi = C.copy(), C.copy()
    lo[rows, split] -= H2[rows, split]
    hi[rows, split] += H2[rows, split]
    return lo, hi, H2
