"""The certificates of certified paths on a pre-image (any redundancy r): the certificate residual,
the Kantorovich chord certificate with its clearance lemma, and the Newton projection with held joints.

The pre-image (self-motion manifold) of a task point x* within the joint limits, and free of the
obstacles when a scene is given, is ``M = {theta : lower <= theta <= upper, g(theta) = 0, c(theta) > 0}``
(``c`` the clearance of :class:`~ftplan.solver.planning.common.Environment`).  A chord between two
nodes near M is *proven* to be followed by a continuous curve of M as below; the graph of such
chords is :class:`~ftplan.solver.manifolds.graph.Graph`, the walks and joint ranges of the
joint-constraints paper's bounding box built on it are :mod:`~ftplan.solver.manifolds.preimage`.

Certificate residual
--------------------
The proof needs a residual whose Jacobian is its exact derivative, with a global bound L of the
second derivative (``|D^2 g(theta)[u, w]| <= L |u| |w|``, Euclidean norms):

- position: ``g = p(theta) - p*``; ``L_p = ||Lambda||_2``, ``Lambda_ik = lever[max(i, k)]``
  (:meth:`~ftplan.solver.robots.tasks.TaskKind.jacobian_lipschitz`: the derivative of column i of J
  along joint k is a cross product of unit axes with a lever arm);
- axis: ``g = [p - p*; w B^T z]`` with B an orthonormal basis of the plane orthogonal to z*:
  ``B^T z = 0`` iff ``z = +-z*``; a continuous path of zeros from a node with ``z . z* = 1`` keeps
  ``z = z*``.  ``d^2 z / dtheta_i dtheta_k = z_i x (z_k x z)`` (Jacobi's identity), norm <= 1, so the
  rows add ``L_r = w n``;
- planar pose: ``g = [p - p*; w sin(sum theta - phi*)]`` (zeros at ``phi* + pi Z``; a path from a node
  at ``phi*`` stays there), ``L_r = w n``;
- spatial pose: ``g = [p - p*; w vee(skew(R*^T R))]`` (zero iff ``R*^T R`` is symmetric: I or a
  half turn, a set whose part at I is isolated), each entry of ``R*^T R`` has second derivatives of
  norm <= 1, so ``L_r = sqrt(3) w n``;

and ``L = sqrt(L_p^2 + L_r^2)``.  ``w = reach / 4`` puts the angle rows on the length scale of the
position rows (it only changes how much of the proof's room each part takes).

Chord certificate
-----------------
For a chord ``gamma(t) = a + t (b - a)`` between two nodes and a set F of *corrected* joints (the
others are held on the chord), let ``J_F`` be the columns F of ``Dg`` and ``A(t) = D_F J_F(gamma(t))^+``.
``F_t(delta) = g(gamma(t) + A(t) delta)`` has ``DF_t(0) = I`` (beta = 1), ``eta = |g(gamma(t))|`` and
a Lipschitz constant ``K = L ||A||^2 <= L / s^2`` of ``DF_t``.  Kantorovich's theorem: with
``h = L eta / s^2 < 1/2`` there is a zero ``delta(t)`` with ``|delta| <= 2 eta``, unique in the ball of
radius ``s^2 / L``; by the implicit function theorem and uniqueness it is continuous in t.  So
``z(t) = gamma(t) + A(t) delta(t)`` is a continuous curve in ``g = 0`` with ``|z(t) - gamma(t)| <=
2 eta / s``.  The bounds hold for every t, not only at samples: the chord is sampled at the
midpoints ``c_k`` of M equal pieces (every chord point within ``delta`` of one), and

- ``s_k = sigma_min(J_F(c_k)) - L delta`` (Weyl's inequality; ``||J(x) - J(y)|| <= L |x - y|``),
- ``e_k = max(|g_k|, |g_k +- J_k h|) + L delta^2 / 2`` (Taylor along the chord, ``h`` the half
  piece; the norm of the linear part is convex, so largest at an end of the piece)

bound ``sigma_min`` and ``|g|`` on piece k, and ``L e_k < s_k^2 / 2`` on every piece is the
theorem's condition at every t (``rho`` the largest ``2 e_k / s_k``).

The curve stays within the limits when every corrected joint is at least rho from its limits at
both chord ends (held joints move on the chord, between two values within the limits), and free
of the obstacles when ``(c_p + c_q - D_pq) / 2 > |lever_F| rho`` on every piece p-q of the chord
(the clearance is 1-Lipschitz in ``D = sum_i lever_i |dtheta_i|``, ``Environment``'s lemma).

Junctions: two chords meeting at a node b use different A at b; their zeros near b are joined by
the curve of zeros of ``g(b + A(s) delta)``, ``A(s) = W(s) (J(b) W(s))^+``, ``W(s) = (1 - s) D_F1 +
s D_F2``: ``sigma_min(J(b) W(s)) >= sigma_min(J(b) D_{F1 & F2})`` (the weights are at least those of
the common joints), so the same theorem at b (``eta = |g(b)|``, ~1e-12) proves the join.  Each node
has a reference zero (its joints not within reach of a limit corrected), within ``rho_b = 2 |g(b)| /
s_b`` of it, and every chord's zero at b is joined to it; so over a connected part of the graph the
values ``[min_b (b_j + rho_b), max_b (b_j - rho_b)]`` are attained (:class:`~ftplan.solver.manifolds.graph.Graph`).

Rounding: the smallest singular value is taken from ``eigvalsh(J_F J_F^T)`` less ``1e-12 ||J||_F^2``;
the Kantorovich ratio must stay below 0.45 (not 0.5) and every node's task error is below
``1e-10 * reach``: the margins are far above the floating-point error of the quantities (~1e-15).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ftplan.solver.errors import InvalidInputError
from ftplan.solver.kinematics.cache import robot_cache
from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.native.compiled import kernel as compiled_kernel
from ftplan.solver.robots import Robot
from ftplan.solver.robots.tasks import PlanarPose, SpatialAxis, SpatialPose, TaskKind

#: the Kantorovich ratio ``h = L eta / s^2`` a certificate accepts (the theorem needs h < 1/2)
H_MAX = 0.45
#: a node's certificate-residual norm must be below this, times the reach
NODE_TOL = 1e-10
#: floor of the smallest squared singular value, times ``||J||_F^2``, against rounding
EIG_FLOOR = 1e-12
#: chord samples: the piece half-width is at most ``s / (PIECE_SHARE L)`` of the start node, at most MAX_PIECES pieces
PIECE_SHARE = 6.0
MAX_PIECES = 48
#: Newton corrector iterations after each predictor
NEWTON_STEPS = 6


# ------------------------------------------------------------------------------------------
# the certificate residual
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Certificate:
    """The residual of the proofs for one robot (module docstring): ``fn(theta, pg) -> (g, Dg)``,
    ``lipschitz`` the bound L, ``weight`` w of the angle rows, ``kind`` the task."""

    robot: Robot
    fn: ca.Function
    lipschitz: float
    weight: float
    kind: str
    rows: int
    _maps: dict = field(default_factory=dict, compare=False, repr=False)

    def param(self, xp: np.ndarray) -> np.ndarray:
        """The kinematics' target parameter ``xp`` -> this residual's parameter."""
        xp = np.asarray(xp, dtype=float).ravel()
        d = self.robot.dim
        if self.kind == "axis":
            z = xp[3:6] / np.linalg.norm(xp[3:6])
            a = np.eye(3)[int(np.argmin(np.abs(z)))]
            b1 = np.cross(z, a)
            b1 /= np.linalg.norm(b1)
            b2 = np.cross(z, b1)
            return np.concatenate([xp[:3], b1, b2])
        if self.kind == "pose3":
            return xp[:12].copy()
        if self.kind == "pose2":
            return xp[:3].copy()
        return xp[:d].copy()

    def evaluate(self, thetas: np.ndarray, pg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(K, n) -> ``g`` (K, m) and ``Dg`` (K, m, n) (compiled kernel when ready, else CasADi maps)."""
        th = np.ascontiguousarray(np.atleast_2d(np.asarray(thetas, dtype=float)))
        K, n = th.shape
        m = self.rows
        if K == 0:
            return np.zeros((0, m)), np.zeros((0, m, n))
        k = self._maps.get("kernel")
        if k is None:
            k = compiled_kernel(self.fn, vector=True)
            if k is not None:
                self._maps["kernel"] = k
        if k is not None:
            g, G = k.batch(th, np.asarray(pg, dtype=float).reshape(-1))
            return np.ascontiguousarray(g[:, :, 0]), np.ascontiguousarray(G)
        gs, Gs = [], []
        for i in range(0, K, 4096):
            blk = th[i : i + 4096]
            size = max(16, 1 << max(len(blk) - 1, 0).bit_length())
            f = self._maps.get(size)
            if f is None:
                f = self._maps[size] = self.fn.map(size)
            pad = np.zeros((size, n))
            pad[: len(blk)] = blk
            g, G = f(pad.T, pg)
            gs.append(np.asarray(g).T[: len(blk)])
            Gs.append(np.asarray(G).reshape(m, size, n).transpose(1, 0, 2)[: len(blk)])
        return np.concatenate(gs), np.concatenate(Gs)


def certificate(robot: Robot) -> Certificate:
    """The certificate residual of ``robot``'s task (built once per robot, kept in the robot cache)."""

    def build() -> Certificate:
        q = ca.SX.sym("theta", robot.n)
        chain = robot.chain(q)
        kin = kinematics(robot)
        tk = robot.task_kind
        n, d = robot.n, robot.dim
        w = max(robot.reach, 1e-9) / 4.0
        L_pos = TaskKind.jacobian_lipschitz(tk, kin.lever_arms)
        tip, R_tool = chain.tip, chain.R_tool
        if isinstance(tk, SpatialAxis | SpatialPose) and R_tool is None:
            raise InvalidInputError("an axis or pose task needs a chain with a tool frame")
        if isinstance(tk, SpatialAxis):
            assert R_tool is not None
            pg = ca.SX.sym("pg", 9)
            z = R_tool[:, 2]
            rot = w * ca.vertcat(ca.dot(pg[3:6], z), ca.dot(pg[6:9], z))
            kind, L_rot = "axis", w * n
        elif isinstance(tk, SpatialPose):
            assert R_tool is not None
            pg = ca.SX.sym("pg", 12)
            Rs = ca.reshape(pg[3:12], 3, 3).T
            Q = Rs.T @ R_tool
            rot = w * ca.vertcat(Q[2, 1] - Q[1, 2], Q[0, 2] - Q[2, 0], Q[1, 0] - Q[0, 1]) / 2
            kind, L_rot = "pose3", math.sqrt(3.0) * w * n
        elif isinstance(tk, PlanarPose):
            pg = ca.SX.sym("pg", 3)
            rot = w * ca.sin(ca.sum1(q) - pg[2])
            kind, L_rot = "pose2", w * n
        else:
            pg = ca.SX.sym("pg", d)
            rot = ca.SX.zeros(0, 1)
            kind, L_rot = "position", 0.0
        g = ca.vertcat(tip - pg[:d], rot)
        fn = ca.Function(f"preimage_cert_{kind}", [q, pg], [g, ca.jacobian(g, q)], {"cse": True})
        return Certificate(robot, fn, float(math.hypot(L_pos, L_rot)), w, kind, int(g.shape[0]))

    return robot_cache(robot).get("preimage_certificate", build)


# ------------------------------------------------------------------------------------------
# linear algebra, batched
# ------------------------------------------------------------------------------------------
def gram_solve(GD: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``y ~ (GD GD^T)^-1 rhs`` per row, regularized by 1e-13 of the trace (for the walks' steps and
    Newton corrections only: every result is checked afterwards, nothing is proven from it)."""
    GD = np.nan_to_num(GD, nan=0.0, posinf=0.0, neginf=0.0)
    rhs = np.nan_to_num(rhs, nan=0.0, posinf=0.0, neginf=0.0)
    M = GD @ GD.transpose(0, 2, 1)
    tr = np.trace(M, axis1=1, axis2=2)
    M = M + (1e-13 * np.maximum(tr, 1e-300))[:, None, None] * np.eye(M.shape[1])
    return np.linalg.solve(M, rhs[..., None])[..., 0]


def sigma_min_sq(GD: np.ndarray) -> np.ndarray:
    """Certified lower bound of ``sigma_min(GD)^2`` per row (may be <= 0)."""
    bad = ~np.all(np.isfinite(GD), axis=(1, 2))
    if bad.any():
        GD = np.where(bad[:, None, None], 0.0, GD)
    M = GD @ GD.transpose(0, 2, 1)
    lam = np.linalg.eigvalsh(M)[:, 0]
    fro = np.einsum("kij,kij->k", GD, GD)
    return np.where(bad, -np.inf, lam - EIG_FLOOR * np.maximum(fro, 1e-300))


# ------------------------------------------------------------------------------------------
# chord and junction certificates
# ------------------------------------------------------------------------------------------
@dataclass
class ChordCheck:
    """Per chord: ``ok`` (a continuous curve of M within ``rho`` of it, within the limits and free),
    ``rho`` [rad], ``free`` (K, n) the corrected joints."""

    ok: np.ndarray
    rho: np.ndarray
    free: np.ndarray


def margins(robot: Robot, th: np.ndarray) -> np.ndarray:
    """(K, n) distance from the nearest limit [rad]; inf on continuous joints."""
    m = np.minimum(th - robot.lower, robot.upper - th)
    return np.where(robot.continuous, np.inf, m)


def certify_chords(
    robot: Robot,
    cert: Certificate,
    pg: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    env: Any = None,
    clear_a: np.ndarray | None = None,
    clear_b: np.ndarray | None = None,
    s_start: np.ndarray | None = None,
) -> ChordCheck:
    """The chord certificates (module docstring) of the chords ``a[k] -> b[k]`` (K, n).

    ``env``: an :class:`~ftplan.solver.planning.common.Environment` whose clearance the curve must
    keep positive (None: no obstacles, no self-collision check); ``clear_a``/``clear_b`` its values
    at the ends when known; ``s_start`` a smallest singular value near ``a`` (to size the pieces)."""
    a = np.atleast_2d(np.asarray(a, dtype=float))
    b = np.atleast_2d(np.asarray(b, dtype=float))
    K, n = a.shape
    L = cert.lipschitz
    if K == 0:
        return ChordCheck(np.zeros(0, bool), np.zeros(0), np.zeros((0, n), bool))
    d = b - a
    length = np.linalg.norm(d, axis=1)
    if s_start is None:
        _, Ga = cert.evaluate(a, pg)
        s_start = np.sqrt(np.maximum(sigma_min_sq(Ga), 0.0))
    half_goal = np.maximum(np.asarray(s_start, float), 1e-12) / (PIECE_SHARE * L)
    M = np.clip(np.ceil(length / (2 * half_goal)), 1, MAX_PIECES).astype(int)
    owner = np.repeat(np.arange(K), M)
    start = np.concatenate([[0], np.cumsum(M)[:-1]])
    idx = np.arange(len(owner)) - start[owner]
    u = (idx + 0.5) / M[owner]
    C = a[owner] + u[:, None] * d[owner]
    hvec = d[owner] / (2 * M[owner])[:, None]
    delta = length / (2 * M)
    g, G = cert.evaluate(C, pg)
    Gh = np.einsum("kmn,kn->km", G, hvec)
    e_lin = np.maximum(np.linalg.norm(g, axis=1), np.maximum(np.linalg.norm(g - Gh, axis=1), np.linalg.norm(g + Gh, axis=1)))
    e_k = e_lin + (L * delta**2 / 2)[owner]  # per piece: the residual bound on it
    margin = np.minimum(margins(robot, a), margins(robot, b))  # (K, n)
    free = margin > 0
    ok = np.zeros(K, dtype=bool)
    rho = np.full(K, np.inf)
    todo = np.ones(K, dtype=bool)
    for _ in range(n + 1):
        if not todo.any():
            break
        sq = sigma_min_sq(G * free[owner][:, None, :])
        s_k = np.sqrt(np.maximum(sq, 0.0)) - L * delta[owner]  # per piece: the singular value bound on it
        good_k = (sq > 0) & (s_k > 0) & (L * e_k <= H_MAX * s_k * s_k)
        r_k = np.where(good_k, 2 * e_k / np.where(s_k > 0, s_k, 1.0), np.inf)
        r = np.full(K, -np.inf)
        np.maximum.at(r, owner, r_k)  # inf where a piece fails
        good = np.isfinite(r)
        short = free & (margin < r[:, None])  # corrected joints too near a limit: hold them
        done = todo & good & ~short.any(axis=1)
        ok |= done
        rho = np.where(done, r, rho)
        retry = todo & good & short.any(axis=1)
        free = np.where(retry[:, None], free & ~short, free)
        todo = retry
    if env is not None and len(env) and ok.any():
        ok &= _chords_clear(robot, env, a, b, M, rho, free, clear_a, clear_b)
    return ChordCheck(ok, np.where(ok, rho, np.inf), free)


def _chords_clear(
    robot: Robot, env: Any, a: np.ndarray, b: np.ndarray, M: np.ndarray, rho: np.ndarray, free: np.ndarray,
    clear_a: np.ndarray | None, clear_b: np.ndarray | None,
) -> np.ndarray:
    """Per chord: the clearance lemma on pieces of the chord leaves more than ``|lever_F| rho``
    (the correction's largest motion bound) everywhere on it.  The pieces: as many as the chord's
    motion bound over the ends' clearance asks for, four times more where that is not enough."""
    K, n = a.shape
    lever = kinematics(robot).lever_arms
    need = np.linalg.norm(np.where(free, lever, 0.0), axis=1) * np.where(np.isfinite(rho), rho, 0.0)
    ca = env.clearance(a) if clear_a is None else np.asarray(clear_a, float)
    cb = env.clearance(b) if clear_b is None else np.asarray(clear_b, float)
    motion = np.abs(b - a) @ lever
    ok = np.isfinite(rho) & (np.minimum(ca, cb) > need)
    room = np.maximum(np.minimum(ca, cb) - need, 1e-12)
    pieces = np.ceil(motion / room)

    def lemma(rows: np.ndarray, Mp: np.ndarray) -> np.ndarray:
        owner = np.repeat(np.arange(len(rows)), Mp + 1)
        start = np.concatenate([[0], np.cumsum(Mp + 1)[:-1]])
        u = (np.arange(len(owner)) - start[owner]) / Mp[owner]
        P = a[rows][owner] + u[:, None] * (b - a)[rows][owner]
        c = np.empty(len(P))
        inner = (u > 0) & (u < 1)
        c[inner] = env.clearance(P[inner])
        c[start], c[start + Mp] = ca[rows], cb[rows]
        lower = (c[:-1] + c[1:] - np.abs(np.diff(P, axis=0)) @ lever) / 2
        same = owner[:-1] == owner[1:]
        worst = np.full(len(rows), np.inf)
        np.minimum.at(worst, owner[:-1][same], lower[same])
        return worst > need[rows]

    out = np.zeros(K, dtype=bool)
    todo = np.flatnonzero(ok & (pieces <= 64))
    for factor in (1, 4):
        if not len(todo):
            break
        good = lemma(todo, (np.maximum(pieces[todo], 1) * factor).astype(int))
        out[todo[good]] = True
        todo = todo[~good]
    return out


# ------------------------------------------------------------------------------------------
# Newton projection with held joints
# ------------------------------------------------------------------------------------------
def limits(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    return np.where(robot.continuous, -np.inf, robot.lower), np.where(robot.continuous, np.inf, robot.upper)


def project(
    robot: Robot, cert: Certificate, pg: np.ndarray, th: np.ndarray, hold: np.ndarray | None = None, iters: int = NEWTON_STEPS
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-norm Newton steps onto ``g = 0`` moving only the joints not held and not at a limit,
    clamped to the limits, until ``|g|`` is 1e-3 of the node tolerance.  Returns (theta, g, Dg)."""
    th = np.array(np.atleast_2d(th), dtype=float, copy=True)
    lo, hi = limits(robot)
    hold = np.zeros(th.shape, dtype=bool) if hold is None else np.asarray(hold, dtype=bool)
    tol = 1e-3 * NODE_TOL * max(robot.reach, 1.0)
    g, G = cert.evaluate(th, pg)
    for _ in range(iters):
        idx = np.flatnonzero(~(np.linalg.norm(g, axis=1) <= tol))
        if not len(idx):
            break
        t = th[idx]
        move = ~hold[idx] & (t > lo) & (t < hi)
        GD = G[idx] * move[:, None, :]
        y = gram_solve(GD, g[idx])
        th[idx] = np.clip(t - np.einsum("kmn,km->kn", GD, y), lo, hi)
        g[idx], G[idx] = cert.evaluate(th[idx], pg)
    return th, g, G


__all__ = ["Certificate", "ChordCheck", "certificate", "certify_chords", "project"]
