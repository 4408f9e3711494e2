"""Kinematics: CasADi forward kinematics and Jacobians (built once per robot, cached) and a
vectorized numpy forward kinematics of all joint points over many configurations at once.

Symbols: ``theta`` (n,) joint angles [rad]; ``x`` task vector (m values; 6 for the axis task, m = 5:
tool point and tool z-axis; see :mod:`ftplan.solver.robots.tasks`);
``J = dx/dtheta`` (m, n).  For pose tasks of spatial arms the Jacobian is the geometric one
``[J_v; J_w]`` (angular velocity rows), and the task error is
``e = [p* - p ; 1/2 vee(R* R^T - R R*^T)]``, which vanishes exactly when the tool pose equals the
target (for orientation errors below pi) and whose derivative is ``-J`` at the solution, so the
Newton step ``theta += J^+ e`` converges quadratically.

The task kinds (task vector, error, Jacobian rows, the *target parameter* ``xp``) are defined in
:mod:`ftplan.solver.robots.tasks`; ``xp`` is the task vector itself, except for
spatial pose tasks where it is ``[p*, vec(R*)]`` (12 values, ``R*`` row-major) so that no
rotation-vector singularity enters the symbolic graph.
"""

from __future__ import annotations

import threading
from functools import cached_property

import casadi as ca
import numpy as np

from ftplan.solver.errors import InvalidInputError, UnreachableTargetError
from ftplan.solver.kinematics.cache import SlotView, robot_cache
from ftplan.solver.native.compiled import Kernel
from ftplan.solver.native.compiled import enabled as compiled_enabled
from ftplan.solver.native.compiled import kernel as compiled_kernel
from ftplan.solver.native.compiled import pending as compiled_pending
from ftplan.solver.native.compiled import status as compiled_status
from ftplan.solver.native.trace import TRACE_DRIVER_C
from ftplan.solver.robots import Robot

__all__ = ["Kinematics", "joint_points", "kinematics"]

_OPTS = {"cse": True}
#: steps per call of the 1-D tracer (:meth:`Kinematics.chunk` ``"trace"``)
TRACE_CHUNK = 128
#: steps per call of the 2-D spiral (:meth:`Kinematics.chunk` ``"spiral"``)
SPIRAL_CHUNK = 256
#: steps per call of a null-space walk (:meth:`Kinematics.chunk` ``"walk"``)
WALK_CHUNK = 64
#: Newton steps after each predictor of a walk (:meth:`Kinematics.walk_step`)
WALK_NEWTON = 4
#: the step function each accumulated chunk repeats (:meth:`Kinematics.chunk`)
_CHUNK_STEPS = {"trace": "null_step", "spiral": "spiral_step", "walk": "walk_step"}
#: C compiled into a function's kernel beside it (:func:`ftplan.solver.native.compiled.kernel` ``extra``)
_KERNEL_EXTRA = {"null_step": TRACE_DRIVER_C}
#: the functions evaluated at many points at once (multi-start IK, samples, polishing, fans):
#: their kernels also get a four-lane copy (:func:`ftplan.solver.native.vectorize.vectorize`)
_VECTOR = frozenset({"newton_ik", "residual", "jac", "res_jac", "_task_raw", "hyperplane_kkt_step"})


class Kinematics:
    """CasADi functions of one robot.  Get it with :func:`kinematics` (cached per robot).

    Attributes (``casadi.Function``, built once, common-subexpression eliminated):

    - ``points``: theta -> (d, P) polyline of the arm (base, joint/link points, tool point)
    - ``tip``: theta -> (d,) task point position
    - ``residual``: (theta, xp) -> e (m,) task error ``x* (-) f(theta)``
    - ``jac``: theta -> J (m, n)
    """

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        q = ca.SX.sym("theta", robot.n)
        chain = robot.chain(q)
        self.task_kind = robot.task_kind
        self.n_points = len(chain.points)
        self.axis_point_index = np.array(chain.axis_point_index)
        P = ca.horzcat(*chain.points)
        self.points = ca.Function("points", [q], [P], ["theta"], ["points"], _OPTS)
        self.tip = ca.Function("tip", [q], [chain.tip], ["theta"], ["tip"], _OPTS)
        self.xp_len = self.task_kind.xp_len
        xp = ca.SX.sym("xp", self.xp_len)
        task, e, Jm = self.task_kind.build(chain, xp)
        self._task_raw = ca.Function("task_raw", [q], [task], ["theta"], ["task"], _OPTS)
        self.residual = ca.Function("residual", [q, xp], [e], ["theta", "xp"], ["e"], _OPTS)
        self.jac = ca.Function("jacobian", [q], [Jm], ["theta"], ["J"], _OPTS)
        self.res_jac = ca.Function("res_jac", [q, xp], [e, Jm], ["theta", "xp"], ["e", "J"], _OPTS)
        self._q, self._xp, self._e, self._J = q, xp, e, Jm
        self._pos_dim = robot.dim
        self._lock = threading.Lock()
        self._maps: dict[tuple[str, int], ca.Function] = {}
        self._kernels: dict[str, Kernel] = {}

    # ---------------------------------------------------------------- numeric helpers
    def target_param(self, x: np.ndarray) -> np.ndarray:
        """Task vector -> the parameter ``xp`` of :attr:`residual` (validated)."""
        robot = self.robot
        x = np.asarray(x, dtype=float).reshape(-1)
        x_len = self.task_kind.x_len
        if x.shape != (x_len,):
            raise InvalidInputError(
                f"target has {x.size} values but the {robot.task} task of this robot takes {x_len} (m = {robot.m})"
            )
        if not np.all(np.isfinite(x)):
            raise InvalidInputError(f"target must be finite, got {x.tolist()}")
        pos = x[: robot.dim]
        if float(np.linalg.norm(pos)) > robot.reach * (1 + 1e-9):
            raise UnreachableTargetError(
                f"target {x.tolist()} is beyond the reach {robot.reach:g} of the arm", target=x.tolist()
            )
        return self.task_kind.target_param(x)

    def mapped(self, name: str, K: int) -> ca.Function:
        """``getattr(self, name).map(K)``, cached."""
        key = (name, K)
        with self._lock:
            f = self._maps.get(key)
            if f is None:
                f = getattr(self, name).map(K)
                self._maps[key] = f
        return f

    # ------------------------------------------------- numeric evaluation (compiled or pure)
    def _function(self, name: str) -> ca.Function:
        """The function a numeric evaluation runs: an attribute, or ``"trace:N"`` / ``"spiral:N"`` /
        ``"walk:N"`` (:meth:`chunk`)."""
        if ":" in name:
            kind, N = name.split(":")
            return self.chunk(kind, int(N))
        f: ca.Function = getattr(self, name)
        return f

    def kernel(self, name: str, wait: bool = False) -> Kernel | None:
        """The compiled kernel of :meth:`_function` ``(name)`` (:mod:`ftplan.solver.native.compiled`), or
        None while the pure CasADi function runs (disabled, not compiled yet, or failed)."""
        if not compiled_enabled():
            return None
        k = self._kernels.get(name)
        if k is None:
            k = compiled_kernel(self._function(name), wait=wait, extra=_KERNEL_EXTRA.get(name, ""), vector=name in _VECTOR)
            if k is not None:
                self._kernels[name] = k
        return k

    def kernel_path(self) -> tuple[str, str]:
        """Which path this robot's kinematics take, and why: ``compiled`` (its kernels are loaded),
        ``pending`` (being compiled in the background; the pure path answers meanwhile) or ``pure``
        (switched off, no compiler and nothing prebuilt, or the compilation failed)."""
        if self._kernels:
            return "compiled", f"{len(self._kernels)} kernels loaded"
        if not compiled_enabled():
            return "pure", compiled_status()
        if compiled_pending():
            return "pending", "this robot's kernels are being compiled off the request path; the pure path answers meanwhile"
        return "pure", "no kernel of this robot is loaded: " + compiled_status()

    def warm(self, names: tuple[str, ...] = ("res_jac", "residual", "jac", "newton_ik", "_task_raw"), wait: bool = True) -> None:
        """Compile (or load) the kernels of ``names`` now, in this thread (no-op on the pure path);
        a 1-D tracer also gets its chunk of :data:`TRACE_CHUNK` steps and its step loop
        (:mod:`ftplan.solver.native.trace`).  ``wait=False``: start the compilations in the background
        and take up the kernels already built."""
        extra = (f"trace:{TRACE_CHUNK}", "null_step") if self.robot.r == 1 else ()
        for name in names + extra:
            self.kernel(name, wait=wait)

    def evaluate(self, name: str, thetas: np.ndarray, *params) -> list[np.ndarray]:
        """Outputs of function ``name`` at each row of ``thetas`` (K, n) with the same ``params``:
        one (K, rows, cols) array per output.  Compiled kernel when ready, else CasADi maps padded
        to a power of two (so only a few map sizes are ever built), in blocks of 4096; the values
        are the same either way."""
        th = np.atleast_2d(np.asarray(thetas, dtype=float))
        k = self.kernel(name) if th.shape[0] else None
        if k is not None:  # C-contiguous on both paths: numpy's results may depend on the memory layout
            return [np.ascontiguousarray(o) for o in k.batch(th, *[np.asarray(p, dtype=float).reshape(-1) for p in params])]
        f = self._function(name)
        shapes = [(f.size1_out(j), f.size2_out(j)) for j in range(f.n_out())]
        if th.shape[0] == 0:
            return [np.zeros((0, r, c)) for r, c in shapes]
        outs: list[list[np.ndarray]] = [[] for _ in shapes]
        for i in range(0, th.shape[0], 4096):
            blk = th[i : i + 4096]
            K = blk.shape[0]
            size = max(16, 1 << max(K - 1, 0).bit_length())
            pad = np.zeros((size, th.shape[1]))
            pad[:K] = blk
            raw = self.mapped(name, size)(pad.T, *params)
            raw = raw if isinstance(raw, tuple | list) else [raw]
            for j, (r, c) in enumerate(shapes):
                outs[j].append(np.asarray(raw[j]).reshape(r, size, c).transpose(1, 0, 2)[:K])
        return [np.ascontiguousarray(np.concatenate(o)) for o in outs]

    def at(self, name: str, *args) -> list[np.ndarray]:
        """Outputs (dense arrays, as ``np.asarray`` of the CasADi result) of function ``name`` at one
        point: ``args`` its inputs (the compiled kernel when ready)."""
        k = self.kernel(name)
        if k is not None:
            return k.point(*args)
        raw = self._function(name)(*args)
        return [np.ascontiguousarray(np.asarray(o)) for o in (raw if isinstance(raw, tuple | list) else [raw])]

    def task_vector(self, thetas: np.ndarray) -> np.ndarray:
        """(K, n) -> (K, x_len) task vectors (rotation vectors for spatial pose tasks, ``[p, z]`` for axis tasks)."""
        return self.task_kind.from_raw(self.evaluate("_task_raw", thetas)[0][:, :, 0])

    def residuals(self, thetas: np.ndarray, xp: np.ndarray) -> np.ndarray:
        """(K, n) -> (K, m) task errors."""
        return self.evaluate("residual", thetas, xp)[0][:, :, 0]

    def jacobians(self, thetas: np.ndarray) -> np.ndarray:
        """(K, n) -> (K, m, n) Jacobians."""
        return self.evaluate("jac", thetas)[0]

    def residuals_jacobians(self, thetas: np.ndarray, xp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(K, n) -> task errors (K, m) and Jacobians (K, m, n) in one evaluation of ``res_jac``
        (the same values as :meth:`residuals` and :meth:`jacobians`)."""
        e, J = self.evaluate("res_jac", thetas, xp)
        return e[:, :, 0], J

    def newton_ik_many(self, starts: np.ndarray, xp: np.ndarray) -> np.ndarray:
        """:attr:`newton_ik` from each row of ``starts`` (K, n) -> (K, n)."""
        starts = np.atleast_2d(np.asarray(starts, dtype=float))
        k = self.kernel("newton_ik")
        if k is not None:
            return k.batch(starts, np.asarray(xp, dtype=float).reshape(-1))[0][:, :, 0]
        return np.asarray(self.mapped("newton_ik", starts.shape[0])(starts.T, xp)).T

    # ---------------------------------------------------------------- derived functions
    @cached_property
    def lever_arms(self) -> np.ndarray:
        """(n,) :meth:`ftplan.solver.robots.base.Robot.lever_arms` (bounds on the distance from joint
        i's axis to any arm point distal to it)."""
        return self.robot.lever_arms()

    @cached_property
    def target_rate(self) -> ca.Function:
        """(theta, xp, dxp) -> ``(de/dxp) dxp`` (m,): how fast the task error changes when the target
        moves at ``dxp`` (the task velocity to follow a moving target, in the Jacobian's coordinates)."""
        dxp = ca.SX.sym("dxp", self.xp_len)
        rate = ca.jtimes(self._e, self._xp, dxp)
        return ca.Function("target_rate", [self._q, self._xp, dxp], [rate], ["theta", "xp", "dxp"], ["rate"], _OPTS)

    @cached_property
    def newton_ik(self) -> ca.Function:
        """(theta0, xp) -> theta: 30 damped, step-clamped Newton iterations (one symbolic graph).

        ``theta += J^T (J J^T + lambda^2 I)^{-1} e`` with ``lambda = 1e-3 * reach`` and the step's
        norm clamped to 0.5 rad, then 4 undamped steps; map it over many seeds for multi-start IK.
        """
        robot = self.robot
        q = ca.SX.sym("q", robot.n)
        xp = ca.SX.sym("xp", self.xp_len)
        lam2 = (1e-3 * max(robot.reach, 1e-9)) ** 2
        th = q
        eye = ca.SX.eye(robot.m)
        for k in range(34):
            e = self.residual(th, xp)
            J = self.jac(th)
            damp = lam2 if k < 30 else 1e-14 * lam2
            dq = J.T @ ca.solve(J @ J.T + damp * eye, e)
            nrm = ca.norm_2(dq)
            th = th + dq * ca.if_else(nrm > 0.5, 0.5 / (nrm + 1e-300), 1.0)
        return ca.Function("newton_ik", [q, xp], [th], _OPTS)

    @cached_property
    def null_step(self) -> ca.Function:
        """One predictor-corrector step along a 1-D self-motion manifold (r = 1).

        State ``s = [theta; t_prev]`` (2n), parameters ``xp`` and step ``h`` [rad].

        - tangent: the generalized cross product of the rows of J, ``t_i = (-1)^i det(J_{:, -i})``
          (it spans the null space of J for r = 1), sign chosen so that ``t . t_prev >= 0``, normalized;
        - predictor ``theta + h t``;
        - corrector: 3 Newton steps ``theta += J^T (J J^T)^{-1} e``.
        """
        robot = self.robot
        if robot.r != 1:
            raise InvalidInputError("null_step is defined for one degree of redundancy")
        n = robot.n
        s = ca.SX.sym("s", 2 * n)
        xp = ca.SX.sym("xp", self.xp_len)
        h = ca.SX.sym("h")
        th, tprev = s[:n], s[n:]
        J = self.jac(th)
        cols = []
        for i in range(n):
            keep = [j for j in range(n) if j != i]
            cols.append(((-1) ** i) * ca.det(J[:, keep]))
        t = ca.vertcat(*cols)
        sgn = ca.if_else(ca.dot(t, tprev) < 0, -1.0, 1.0)
        t = sgn * t / ca.norm_2(t)
        th1 = th + h * t
        for _ in range(3):
            e = self.residual(th1, xp)
            J1 = self.jac(th1)
            th1 = th1 + J1.T @ ca.solve(J1 @ J1.T, e)
        return ca.Function("null_step", [s, xp, h], [ca.vertcat(th1, t)], _OPTS)

    @cached_property
    def spiral_step(self) -> ca.Function:
        """One step of the joint-constraints paper's spiral on a 2-D self-motion surface (r = 2), eqs. (7)-(10).

        State ``s = [theta (n); vec(B) (2n, column-major); phi]``, parameters ``xp``, ``h`` (step
        along the spiral, rad) and ``gamma`` (``r = gamma phi``).  The planar spiral
        ``p(phi) = gamma phi (cos phi, sin phi)`` has unit heading ``u = p'(phi) / |p'(phi)|``; the step
        is ``theta += h B u + J^+ e`` (eq. (8)), then two Newton corrector steps, ``phi += h / |p'|``,
        and the basis is carried to the new null space by the smallest rotation: ``B <- polar(P B)``
        with ``P = I - J^+ J`` (the orthonormal basis of the new null space closest to B; eqs. (9)-(10)).
        """
        robot = self.robot
        if robot.r != 2:
            raise InvalidInputError("spiral_step is defined for two degrees of redundancy")
        n = robot.n
        s = ca.SX.sym("s", 3 * n + 1)
        xp = ca.SX.sym("xp", self.xp_len)
        h = ca.SX.sym("h")
        gamma = ca.SX.sym("gamma")
        th = s[:n]
        B = ca.reshape(s[n : 3 * n], n, 2)
        phi = s[3 * n]
        dp = gamma * ca.vertcat(ca.cos(phi) - phi * ca.sin(phi), ca.sin(phi) + phi * ca.cos(phi))
        speed = ca.norm_2(dp)
        u = dp / speed
        e = self.residual(th, xp)
        J = self.jac(th)
        th1 = th + h * (B @ u) + J.T @ ca.solve(J @ J.T, e)
        for _ in range(2):
            e1 = self.residual(th1, xp)
            J1 = self.jac(th1)
            th1 = th1 + J1.T @ ca.solve(J1 @ J1.T, e1)
        J2 = self.jac(th1)
        PB = B - J2.T @ ca.solve(J2 @ J2.T, J2 @ B)
        G = PB.T @ PB  # 2x2 SPD; polar factor PB G^{-1/2}
        a, b, c = G[0, 0], G[0, 1], G[1, 1]
        sq = ca.sqrt(a * c - b * b)
        tt = ca.sqrt(a + c + 2 * sq)
        # sqrt(G) = (G + sq I) / tt  ->  G^{-1/2} = inverse of that 2x2
        r00, r01, r11 = (a + sq) / tt, b / tt, (c + sq) / tt
        det = r00 * r11 - r01 * r01
        inv = ca.vertcat(ca.horzcat(r11, -r01), ca.horzcat(-r01, r00)) / det
        B1 = PB @ inv
        out = ca.vertcat(th1, ca.reshape(B1, 2 * n, 1), phi + h / speed)
        return ca.Function("spiral_step", [s, xp, h, gamma], [out], _OPTS)

    @cached_property
    def hyperplane_kkt_step(self) -> ca.Function:
        """One Newton step on the first-order conditions of the nearest point of ``M ∩ H_j``:

            min 1/2 |theta - theta_s|^2   s.t.   c(theta) = [e(theta, xp); sel . (theta - theta_s)] = 0

        (``sel`` the one-hot selector of the locked joint j).  With the Lagrangian
        ``L = 1/2 |theta - theta_s|^2 + lambda . c``, ``A = dc/dtheta`` and ``H = d^2 L / dtheta^2``
        (the task error's curvature included), the step solves

            [H  A^T] [d_theta ]      [theta - theta_s + A^T lambda]
            [A   0 ] [d_lambda] = -  [c                           ],

        ``d_theta`` clamped to 0.5 rad (``d_lambda`` scaled alike).  State ``s = [theta (n); lambda
        (m + 1); sel (n)]``, parameters ``theta_s`` and ``xp``; a singular system gives non-finite
        values (the caller drops that row)."""
        n = self.robot.n
        m = int(self._e.shape[0])
        s = ca.SX.sym("s", 2 * n + m + 1)
        ts = ca.SX.sym("theta_s", n)
        xp = ca.SX.sym("xp", self.xp_len)
        th, lam, sel = s[:n], s[n : n + m + 1], s[n + m + 1 :]
        c = ca.vertcat(self.residual(th, xp), ca.dot(sel, th - ts))
        A = ca.jacobian(c, th)
        H = ca.hessian(0.5 * ca.sumsqr(th - ts) + ca.dot(lam, c), th)[0]
        KKT = ca.vertcat(ca.horzcat(H, A.T), ca.horzcat(A, ca.SX.zeros(m + 1, m + 1)))
        d = -ca.solve(KKT, ca.vertcat(th - ts + A.T @ lam, c))
        nrm = ca.norm_2(d[:n])
        scale = ca.if_else(nrm > 0.5, 0.5 / (nrm + 1e-300), 1.0)
        out = ca.vertcat(th + scale * d[:n], lam + scale * d[n:], sel)
        return ca.Function("hyperplane_kkt_step", [s, ts, xp], [out], _OPTS)

    @cached_property
    def walk_step(self) -> ca.Function:
        """One step of a null-space walk toward a configuration b on the manifold (any r), as the
        goal curve's point-by-point connection takes it: state ``s = [theta (n); b (n); d]`` with
        ``d`` the steps left, ``theta += (b - theta) / max(d, 1)``, then :data:`WALK_NEWTON` least-norm
        Newton steps ``theta += J^T (J J^T)^{-1} e`` back onto the manifold, ``d -= 1``."""
        n = self.robot.n
        s = ca.SX.sym("s", 2 * n + 1)
        xp = ca.SX.sym("xp", self.xp_len)
        th, b, d = s[:n], s[n : 2 * n], s[2 * n]
        th1 = th + (b - th) / ca.fmax(d, 1.0)
        for _ in range(WALK_NEWTON):
            J = self.jac(th1)
            th1 = th1 + J.T @ ca.solve(J @ J.T, self.residual(th1, xp))
        return ca.Function("walk_step", [s, xp], [ca.vertcat(th1, b, d - 1.0)], _OPTS)



    def chunk(self, kind: str, N: int) -> ca.Function:
        """The step of ``kind`` accumulated over N steps (``mapaccum``, cached): ``"trace"``
        (:attr:`null_step`), (s0, xp, h) -> (2n, N) states; ``"spiral"`` (:attr:`spiral_step`),
        (s0, xp, h, gamma) -> (3n+1, N); ``"walk"`` (:attr:`walk_step`), (s0, xp) -> (2n+1, N)."""
        key = (kind, N)
        with self._lock:
            f = self._maps.get(key)
            if f is None:
                f = getattr(self, _CHUNK_STEPS[kind]).mapaccum(kind, N)
                self._maps[key] = f
        return f


#: ``robot.key -> Kinematics`` view of the robot cache (:mod:`ftplan.solver.kinematics.cache`)
_CACHE = SlotView("kinematics")


def kinematics(robot: Robot) -> Kinematics:
    """The cached :class:`Kinematics` of a robot (built on first use; :func:`ftplan.solver.kinematics.cache.robot_cache`)."""
    return robot_cache(robot).get("kinematics", lambda: Kinematics(robot))


def joint_points(robot: Robot, thetas: np.ndarray) -> np.ndarray:
    """Vectorized numpy FK of the arm polyline: (K, n) -> (K, P, d) (:meth:`Robot.joint_points`).

    Same vertices as :attr:`Kinematics.points` (base, joint/link points, tool point).
    """
    return robot.joint_points(thetas)
