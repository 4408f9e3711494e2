"""Null-space velocity control inside joint constraints, and locked-joint failure simulation (issue 4).

000 ends its procedure with: run the task with the null-space solution (its eq. (4)) under the
joint constraints, so that the arm stays inside the intersection of the critical points' bounding
boxes; then any joint may fail (be locked) at any time and every remaining critical point is still
reachable.  This module makes that real and checks it by simulation.

Units: angles [rad], time [s], joint velocities [rad/s]; task vectors in the robot's task units
(length for positions, rad for orientations; see :mod:`ftplan.solver.robots`).

The control QP (one per step, OSQP)
-----------------------------------
Variables: joint velocities ``qd`` (n,).  With the configuration ``theta``, the task Jacobian
``J`` (m, n), the desired task velocity ``v``, the null-space projector ``N = I - J^+ J`` and a
secondary joint velocity ``z``:

.. math::

    \\min_{\\dot q}\\; \\tfrac12 (J\\dot q - v)^T W (J\\dot q - v)
        + \\tfrac\\lambda2 (\\dot q - z)^T N (\\dot q - z) + \\tfrac\\varepsilon2 \\|\\dot q\\|^2

    \\text{s.t.}\\quad (lo - \\theta)/\\Delta t \\le \\dot q \\le (hi - \\theta)/\\Delta t
        \\quad(\\text{joint constraints: } lo \\le \\theta + \\dot q\\,\\Delta t \\le hi),

    \\qquad -\\dot q_{max} \\le \\dot q \\le \\dot q_{max},\\qquad \\dot q_f = 0 \\text{ for a locked joint } f.

So ``P = J^T W J + lambda N + eps I`` and ``q = -(J^T W v + lambda N z)``.  Because the
regularization acts on the null-space part only (``N`` is the orthogonal projector onto ker J and
``N J^+ = 0``), when no constraint is active the minimizer is exactly the null-space solution of
000, eq. (4) (up to the tiny ``eps``)::

    qd = J^+ v + (I - J^+ J) z

(check: ``P qd = J^T W J J^+ v + lambda N z = J^T W v + lambda N z = -q`` for full-row-rank J).
``eps`` keeps ``P`` positive definite at singular configurations (it then acts as a damping of
the pseudo-inverse).  ``W`` defaults to ``1 / l^2`` on position rows (``l = reach / n``) and 1 on
angle rows, so that ``lambda`` and ``eps`` do not depend on the length unit.

- Desired task velocity: ``v = xd_ref + K_p e`` with the reference ``x_ref(s)`` on the straight
  task-space segment from the current task vector to the next critical point (for spatial pose
  tasks the rotation follows the geodesic ``R(s) = R_a exp(s [w])``, ``w = log(R_a^T R_b)``;
  angular rows are world angular velocity, as in the geometric Jacobian; for axis tasks the
  direction follows the great circle and, the rotation rows of ``J`` being in the tool frame, the
  feed-forward is the target rate of the error ``(de/dxp) dxp/ds``), ``s`` a quintic time
  scaling of the phase ``tau`` in [0, 1], and ``e`` the task error of
  :attr:`ftplan.solver.kinematics.Kinematics.residual` (``-de/dtheta = J`` at the solution).  The phase
  advances at ``kappa / T`` with ``kappa = 1 / (1 + (|e| / e_slow)^2)``, so the reference waits for
  the arm when the constraints or the speed limit hold it back.
- Secondary velocity (joint-limit avoidance in the spirit of Liegeois, 000 refs. [8], [10]): the
  barrier of the constraint faces ``H(theta) = sum_i u_i^2 / (1 - u_i^2)`` with the normalized
  coordinate ``u_i = (theta_i - c_i) / h_i`` (``c_i``, ``h_i`` the centre and half-width of
  ``[lo_i, hi_i]``; 0 at the centre, infinite on a face), and ``z = -k_z D grad H`` with the
  positive scaling ``D = diag(h_i^2 / 2)``, i.e. ``z_i = -k_z h_i u_i / (1 - u_i^2)^2`` [rad/s]
  (``-k_z (theta_i - c_i)`` near the centre, growing without bound toward a face), each component
  clipped to ``z_max``.  Unconstrained joints (full circle) have no barrier.  ``z`` is switched
  off once the reference has arrived at the critical point: a null-space velocity at a finite step
  drifts the task by ``O(|d2x/dtheta2| |N z dt|^2)``, which would keep the error above tolerance.
- Joint-space mode (approach of a joint-space target after a failure, or of a witness
  configuration): the same QP with ``J = I``, ``N = 0``, ``v = thetad_ref + K_p (theta_ref - theta)``,
  ``theta_ref`` on the straight joint-space line with a trapezoidal velocity profile.
- When the constraints hold the arm back on a task-space segment (the straight segment need not
  stay inside the box even if both ends do), the controller falls back to a joint-space move to a
  witness configuration of the point inside the constraints; the box is convex, so that straight
  joint path stays inside.

Structure and warm start
------------------------
``P`` is stored as its dense upper triangle (n(n+1)/2 entries, the same sparsity whatever J is,
also in joint-space mode where the off-diagonal entries are explicit zeros), ``A = [I; I]`` (2n
rows: the position rows, then the speed rows, where a locked joint gets ``l = u = 0``).  The OSQP
problem is set up once per trajectory; every step only calls ``update(Px, q, l, u)`` and
``solve()``, and OSQP warm-starts from the previous step's primal and dual solution.

qpsolvers does not keep solver objects between calls (its OSQP interface builds a new ``OSQP`` on
every call), so the persistent solver uses the ``osqp`` package directly (backend ``"osqp"``, the
default).  Backend ``"qpsolvers"`` solves the same QP through ``qpsolvers.solve_problem(...,
solver="osqp")`` stated at the API level (``G qd <= h`` for the position rows, box ``lb <= qd <=
ub`` for the speed limits, ``A qd = b`` for the locked joint), warm-started with ``initvals`` from
the previous step; it sets the problem up anew every step, and serves as a reference.

OSQP's solution polishing is off: OSQP >= 1.1 prints a line on stdout from C on every polished
solve without an active set, whatever ``verbose`` says; the tolerances are tightened instead.  The
solution is finally projected onto the (box-shaped) feasible set, a change within the solver
tolerance, so that ``lo <= theta <= hi`` holds to rounding.  A status other than ``solved`` (e.g.
``primal infeasible``, ``maximum iterations reached``, ``solved inaccurate``) raises
:class:`ftplan.solver.errors.SolverFailedError` with the step, the configuration and the QP data.

Failure simulation
------------------
Joint ``f`` is locked at time ``t_f`` (its value frozen).  For each remaining critical point the
configuration with ``theta_f`` at its locked value is found on the point's self-motion manifold
(within the robot's limits, which are the constraints in force after the failure): along a traced
1-D manifold the samples where ``theta_f`` crosses the locked value are refined by Newton with
``theta_f`` held; on a 2-D surface the samples nearest in ``theta_f`` seed the same Newton, with an
IPOPT fallback ``min |theta - theta_seed|^2 s.t. e(theta) = 0, theta_f = v, limits``.  The nearest
such configuration is then approached in joint space by the same QP controller with ``qd_f = 0``.
With the joint constraints of :func:`ftplan.solver.constraints.joint_constraints` the locked value lies in
every point's coverage of joint f, so such a configuration exists (000, Sec. III).
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.sparse as sp

from .constraints import JointConstraints, joint_constraints, margin_nlp
from .errors import InvalidInputError, SolverFailedError, UnreachableTargetError
from .kinematics import Kinematics, kinematics
from .manifolds import SelfMotion, ik_solutions, self_motion, task_tolerance
from .robots import Robot, joint_difference, normalize, within_limits, wrap_angle
from .units import TWO_PI

Backend = Literal["osqp", "qpsolvers"]

_BIG = 1e6
#: a continuous joint's interval at least this wide is the whole circle (unconstrained)
_FULL = TWO_PI - 1e-12


# --------------------------------------------------------------------------------------------
# options and results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ControlOptions:
    """Gains and solver settings of the controller.

    - ``gain`` K_p [1/s]: proportional correction of the task (or joint) error; capped at
      ``0.5 / dt`` for a stable discrete loop.
    - ``barrier_gain`` k_z [1/s] and ``barrier_speed`` (fraction of ``max_joint_speed``: the cap
      ``z_max`` of each component of z).
    - ``null_weight`` lambda and ``damping`` eps of the QP objective (dimensionless, relative to W).
    - ``task_weight`` W: scalar or (m,) diagonal; None: ``1 / l^2`` on position rows and 1 on
      angle rows, ``l = reach / n`` (a mean link length), so the QP is invariant to the length unit.
    - ``slow_error`` e_slow of the phase scaling (task units; None: 0.01 of the robot's reach).
    - ``settle_time`` [s] after the reference has arrived before a segment counts as stalled.
    - ``eps_abs``, ``eps_rel``, ``max_iter``: OSQP termination settings.
    - ``backend``: ``"osqp"`` (persistent, warm-started) or ``"qpsolvers"`` (reference path).
    """

    gain: float = 10.0
    barrier_gain: float = 1.0
    barrier_speed: float = 0.25
    null_weight: float = 1e-2
    damping: float = 1e-8
    task_weight: float | tuple[float, ...] | None = None
    slow_error: float | None = None
    settle_time: float = 2.0
    eps_abs: float = 1e-9
    eps_rel: float = 1e-9
    max_iter: int = 10_000
    backend: Backend = "osqp"


@dataclass
class StepResult:
    """One solved control QP: velocities [rad/s], OSQP status, wall time of ``update() + solve()``
    from Python [us], OSQP's own update + solve time [us] (setup + solve for the qpsolvers
    backend), ADMM iterations."""

    qdot: np.ndarray
    status: str
    solve_us: float
    iterations: int
    osqp_us: float = float("nan")


@dataclass
class Trajectory:
    """A simulated trajectory.  Sample ``i`` is the state at ``times[i]`` and the QP solved there
    (which produced sample ``i + 1``); the last sample has no QP (status ``"none"``, NaN time).

    - ``configurations`` (T, n) [rad]: continuous joints in the constraints' chart, unwrapped
      along the motion (``lo_i <= theta_i <= lo_i + 2 pi`` at the start).
    - ``positions`` (T, m): task vectors (rotation vectors for spatial pose tasks).
    - ``task_errors`` (T,): ``|e|`` w.r.t. the task reference ``x_ref(t)`` while tracking a
      segment, w.r.t. the current critical point during joint-space approaches.
    - ``face_distance`` (T,) [rad]: smallest distance ``min(theta_i - lo_i, hi_i - theta_i)`` to a
      face of the bounds in force (the joint constraints before a failure, the robot's limits after
      it; unconstrained and locked joints excluded; inf when none).
    - ``qp_status``, ``qp_solve_us`` (T,): OSQP status and wall time of ``update() + solve()`` [us].
    - ``within_constraints``: every sample inside the bounds in force at that sample.
    - ``reached``: per task point, whether the arm came within ``tolerance`` of it.
    - ``locked_joint``, ``locked_value`` [rad], ``lock_time`` [s]: the simulated failure (value and
      time None when the failure time lies after the end of the motion).
    - ``phases`` (T,): ``"track"`` (task-space segment), ``"witness"`` (joint-space fallback to a
      witness configuration inside the constraints), ``"recover"`` (after a failure), ``"end"``.
    - ``segments`` (T,): index of the task point being approached.
    - ``recovery_targets``: per task point, the locked-joint configuration driven to (or None).
    - ``notes``: what happened (fallbacks, unreachable points and why).
    - ``qp_iterations``, ``qp_osqp_us`` (T,): ADMM iterations and OSQP's own timers per QP [us].
    """

    times: np.ndarray
    configurations: np.ndarray
    positions: np.ndarray
    task_errors: np.ndarray
    face_distance: np.ndarray
    qp_status: list[str]
    qp_solve_us: np.ndarray
    within_constraints: bool
    reached: list[bool]
    locked_joint: int | None
    locked_value: float | None
    lock_time: float | None = None
    constraints: np.ndarray | None = None
    phases: list[str] = field(default_factory=list)
    segments: np.ndarray | None = None
    recovery_targets: list[np.ndarray | None] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    qp_iterations: np.ndarray | None = None
    qp_osqp_us: np.ndarray | None = None
    timing_ms: float = 0.0

    @property
    def median_solve_us(self) -> float:
        v = self.qp_solve_us[np.isfinite(self.qp_solve_us)]
        return float(np.median(v)) if len(v) else float("nan")

    @property
    def max_solve_us(self) -> float:
        v = self.qp_solve_us[np.isfinite(self.qp_solve_us)]
        return float(np.max(v)) if len(v) else float("nan")


# --------------------------------------------------------------------------------------------
# the QP
# --------------------------------------------------------------------------------------------


def null_space_projector(J: np.ndarray, rcond: float = 1e-10) -> tuple[np.ndarray, np.ndarray]:
    """``(J^+, N = I - J^+ J)`` by SVD (singular values below ``rcond * sigma_max`` dropped)."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    r = int(np.count_nonzero(s > rcond * max(float(s[0]) if len(s) else 0.0, 1e-300)))
    Vr = Vt[:r]
    pinv = (Vr.T / s[:r]) @ U[:, :r].T
    N = np.eye(J.shape[1]) - Vr.T @ Vr
    return pinv, N


def barrier_velocity(theta: np.ndarray, lo: np.ndarray, hi: np.ndarray, gain: float, cap: float) -> np.ndarray:
    """The secondary velocity ``z = -k_z D grad H`` of the constraint faces [rad/s] (see module doc).

    Joints with infinite bounds get 0.  ``z_i = -k_z h_i u_i / (1 - u_i^2)^2`` with
    ``u_i = (theta_i - c_i) / h_i`` clipped inside (-1, 1); each component clipped to ``[-cap, cap]``.
    """
    theta = np.asarray(theta, dtype=float)
    fin = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
    z = np.zeros_like(theta)
    if np.any(fin):
        z[fin] = _barrier(theta[fin], 0.5 * (lo[fin] + hi[fin]), 0.5 * (hi[fin] - lo[fin]), gain)
    return np.clip(z, -cap, cap)


def _barrier(theta: np.ndarray, c: np.ndarray, h: np.ndarray, gain: float) -> np.ndarray:
    u = np.clip((theta - c) / h, -1 + 1e-9, 1 - 1e-9)
    return -gain * h * u / (1 - u * u) ** 2


class _Barrier:
    """:func:`barrier_velocity` with the bounds' centres and half-widths precomputed."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray, gain: float, cap: float) -> None:
        self.idx = np.flatnonzero(np.isfinite(lo) & np.isfinite(hi) & (hi > lo))
        self.c = 0.5 * (lo[self.idx] + hi[self.idx])
        self.h = 0.5 * (hi[self.idx] - lo[self.idx])
        self.gain, self.cap, self.n = gain, cap, len(lo)

    def __call__(self, theta: np.ndarray) -> np.ndarray:
        z = np.zeros(self.n)
        if len(self.idx):
            z[self.idx] = np.clip(_barrier(theta[self.idx], self.c, self.h, self.gain), -self.cap, self.cap)
        return z


def default_task_weight(robot: Robot) -> np.ndarray:
    """``W = diag(1 / l^2)`` on position rows, 1 on angle rows, ``l = reach / n`` [length]."""
    ell = max(robot.reach / robot.n, 1e-12)
    pos = robot.dim
    w = np.ones(robot.m)
    w[:pos] = 1.0 / ell**2
    return w


class VelocityQP:
    """The per-step control QP of one trajectory, built once, values updated per step.

    ``solve`` takes the configuration ``theta`` [rad], the Jacobian ``J`` (m, n) (``None`` for the
    joint-space mode ``J = I, N = 0``), the desired velocity ``v`` (m,) (task units/s, or rad/s in
    joint-space mode), the secondary velocity ``z`` (n,) [rad/s], the bounds in force ``lo``,
    ``hi`` (n,) [rad, +-inf when unconstrained] and the locked joint (or None).
    """

    def __init__(
        self, n: int, dt: float, max_joint_speed: float, options: ControlOptions | None = None, robot: Robot | None = None
    ) -> None:
        self.n = n
        self.W = default_task_weight(robot) if robot is not None else None
        self.dt = float(dt)
        self.vmax = float(max_joint_speed)
        self.options = options or ControlOptions()
        # CSC pattern of the dense upper triangle: column j holds rows 0..j
        self._cols = np.concatenate([np.full(j + 1, j) for j in range(n)])
        self._rows = np.concatenate([np.arange(j + 1) for j in range(n)])
        self._P_indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))]).astype(np.int64)
        self._A = sp.csc_matrix(
            (np.ones(2 * n), np.concatenate([[j, n + j] for j in range(n)]), np.arange(0, 2 * n + 1, 2)),
            shape=(2 * n, n),
        )
        self._diag = np.arange(n)
        self._l_spd = np.full(n, -self.vmax)
        self._u_spd = np.full(n, self.vmax)
        self._solver = None
        self._prev: np.ndarray | None = None
        self.setup_us = 0.0
        self.step = 0

    # ---------------------------------------------------------------- data
    def qp_data(
        self,
        theta: np.ndarray,
        J: np.ndarray | None,
        v: np.ndarray,
        z: np.ndarray | None,
        lo: np.ndarray,
        hi: np.ndarray,
        locked: int | None = None,
        W: float | tuple[float, ...] | np.ndarray | None = None,
    ) -> dict:
        """The QP ``min 1/2 qd^T P qd + q^T qd  s.t.  l <= A qd <= u`` as dense numpy arrays."""
        n = self.n
        opt = self.options
        eps = opt.damping
        if J is None:
            w = 1.0 if W is None else float(np.mean(W))
            P = (w + eps) * np.eye(n)
            q = -w * np.asarray(v, dtype=float)
        else:
            if W is None:
                W = opt.task_weight if opt.task_weight is not None else self.W
            Wd = np.asarray(1.0 if W is None else W, dtype=float)
            _, N = null_space_projector(J)
            JW = J.T * Wd
            lam = opt.null_weight
            P = JW @ J + lam * N
            P = 0.5 * (P + P.T)
            P[self._diag, self._diag] += eps
            q = -(JW @ v) if z is None else -(JW @ v + lam * (N @ z))
        theta = np.asarray(theta, dtype=float)
        # (+-inf - theta) / dt stays +-inf: unconstrained joints need no special case
        l = np.concatenate([(lo - theta) / self.dt, self._l_spd])
        u = np.concatenate([(hi - theta) / self.dt, self._u_spd])
        if locked is not None:
            l[n + locked] = u[n + locked] = 0.0
        return {"P": P, "q": q, "l": l, "u": u}

    @property
    def A(self) -> np.ndarray:
        """The constant constraint matrix ``[I; I]`` (2n, n): position rows, then speed rows."""
        return self._A.toarray()

    # ---------------------------------------------------------------- solving
    def _settings(self) -> dict:
        o = self.options
        return {
            "verbose": False,
            "warm_starting": True,
            "polishing": False,
            "eps_abs": o.eps_abs,
            "eps_rel": o.eps_rel,
            "eps_prim_inf": 1e-6,
            "eps_dual_inf": 1e-6,
            "max_iter": o.max_iter,
            "check_termination": 5,
        }

    def _solve_osqp(self, data: dict) -> tuple[np.ndarray, str, float, int, float]:
        import osqp

        Px = data["P"][self._rows, self._cols]
        if self._solver is None:
            t0 = time.perf_counter()
            P = sp.csc_matrix((Px, self._rows, self._P_indptr), shape=(self.n, self.n))
            s = osqp.OSQP()
            s.setup(P, data["q"], self._A, data["l"], data["u"], **self._settings())
            self._solver = s
            self.setup_us = (time.perf_counter() - t0) * 1e6
            t0 = time.perf_counter()
            res = s.solve(raise_error=False)
            us = (time.perf_counter() - t0) * 1e6
            inner = res.info.solve_time * 1e6
        else:
            t0 = time.perf_counter()
            self._solver.update(Px=Px, q=data["q"], l=data["l"], u=data["u"])
            res = self._solver.solve(raise_error=False)
            us = (time.perf_counter() - t0) * 1e6
            inner = (res.info.update_time + res.info.solve_time) * 1e6
        x = np.array(res.x, dtype=float, copy=True)
        return x, str(res.info.status), us, int(res.info.iter), inner

    def _solve_qpsolvers(self, data: dict, locked: int | None) -> tuple[np.ndarray, str, float, int, float]:
        """The same QP stated at the qpsolvers API level, solved by ``solve_problem(..., "osqp")``."""
        import warnings

        import qpsolvers

        n = self.n
        l_pos, u_pos = data["l"][:n], data["u"][:n]
        G_rows, h = [], []
        eye = np.eye(n)
        for i in range(n):
            if np.isfinite(u_pos[i]):
                G_rows.append(eye[i])
                h.append(u_pos[i])
            if np.isfinite(l_pos[i]):
                G_rows.append(-eye[i])
                h.append(-l_pos[i])
        G = sp.csc_matrix(np.array(G_rows)) if G_rows else None
        hv = np.array(h) if h else None
        A = b = None
        lb = np.full(n, -self.vmax)
        ub = np.full(n, self.vmax)
        if locked is not None:
            A = sp.csc_matrix(eye[locked : locked + 1])
            b = np.zeros(1)
        problem = qpsolvers.Problem(sp.csc_matrix(data["P"]), data["q"], G, hv, A, b, lb, ub)
        settings = self._settings()
        settings.pop("warm_starting")
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = qpsolvers.solve_problem(problem, solver="osqp", initvals=self._prev, **settings)
        us = (time.perf_counter() - t0) * 1e6
        info = sol.extras.get("info")
        status = str(info.status) if info is not None else ("solved" if sol.found else "failed")
        x = np.array(sol.x, dtype=float) if sol.x is not None else np.full(n, np.nan)
        inner = (info.setup_time + info.solve_time) * 1e6 if info is not None else float("nan")
        return x, status, us, int(getattr(info, "iter", -1)), inner

    def solve(
        self,
        theta: np.ndarray,
        J: np.ndarray | None,
        v: np.ndarray,
        z: np.ndarray | None,
        lo: np.ndarray,
        hi: np.ndarray,
        locked: int | None = None,
        step: int | None = None,
        context: dict | None = None,
    ) -> StepResult:
        """Solve one step; raise :class:`SolverFailedError` unless OSQP reports ``solved``."""
        data = self.qp_data(theta, J, v, z, lo, hi, locked)
        step = self.step if step is None else step
        try:
            if self.options.backend == "qpsolvers":
                x, status, us, iters, inner = self._solve_qpsolvers(data, locked)
            else:
                x, status, us, iters, inner = self._solve_osqp(data)
        except (ValueError, RuntimeError) as exc:  # OSQP rejects the data (e.g. NaN)
            raise SolverFailedError(
                f"control QP at step {step} could not be solved: {exc!r}",
                step=step,
                configuration=np.asarray(theta, float).tolist(),
                status="error",
                qp=_plain(data, self.A),
                **(context or {}),
            ) from None
        if status != "solved" or not np.all(np.isfinite(x)):
            raise SolverFailedError(
                f"control QP at step {step} not solved: OSQP status {status!r} "
                f"(configuration {np.round(np.asarray(theta, float), 6).tolist()} rad)",
                step=step,
                configuration=np.asarray(theta, float).tolist(),
                status=status,
                qp=_plain(data, self.A),
                **(context or {}),
            )
        n = self.n
        lo_box = np.maximum(data["l"][:n], data["l"][n:])
        hi_box = np.minimum(data["u"][:n], data["u"][n:])
        x = np.minimum(np.maximum(x, lo_box), hi_box)  # projection onto the box, within tolerance
        self._prev = x
        self.step = step + 1
        return StepResult(x, status, us, iters, inner)


def _plain(data: dict, A: np.ndarray) -> dict:
    out = {k: np.asarray(v).tolist() for k, v in data.items()}
    out["A"] = A.tolist()
    return out


# --------------------------------------------------------------------------------------------
# task-space segments
# --------------------------------------------------------------------------------------------


def _quintic(tau: float) -> tuple[float, float]:
    """``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` and ``ds/dtau`` (peak 1.875 at tau = 1/2)."""
    t = min(max(tau, 0.0), 1.0)
    return t * t * t * (10 + t * (-15 + 6 * t)), 30 * t * t * (1 - t) ** 2


def _trapezoid(tau: float, a: float = 0.2) -> tuple[float, float]:
    """Trapezoidal velocity profile with constant-acceleration ramps over the fractions ``a`` at
    both ends: ``s(tau)`` and ``ds/dtau`` (peak ``1 / (1 - a)``, 1.25 for ``a = 0.2``)."""
    t = min(max(tau, 0.0), 1.0)
    c = 1.0 / (a * (1.0 - a))
    if t < a:
        return 0.5 * c * t * t, c * t
    if t > 1.0 - a:
        return 1.0 - 0.5 * c * (1.0 - t) ** 2, c * (1.0 - t)
    return (t - 0.5 * a) / (1.0 - a), 1.0 / (1.0 - a)


class _Segment:
    """Straight task-space segment from ``x_a`` to ``x_b``: ``s -> xp(s)`` (:meth:`at`) and the
    constant task velocity ``d = dx/ds`` (the robot's task kind interpolates:
    :meth:`ftplan.solver.robots.tasks.TaskKind.segment`)."""

    def __init__(self, kin: Kinematics, x_a: np.ndarray, x_b: np.ndarray) -> None:
        self.kin = kin
        self._seg = kin.task_kind.segment(np.asarray(x_a, float), np.asarray(x_b, float))
        self.x_b = self._seg.x_b
        self.xp_b = self._seg.xp_b
        self.d = self._seg.d

    def at(self, s: float) -> np.ndarray:
        return self._seg.at(s)

    def velocity(self, theta: np.ndarray, s: float) -> np.ndarray:
        """``dx/ds`` in the Jacobian's coordinates at ``theta``: the constant ``d``, or, when the
        Jacobian's rows depend on the configuration (axis task: rows in the tool frame), the target
        rate of the error ``(de/dxp) dxp/ds`` (:attr:`ftplan.solver.kinematics.Kinematics.target_rate`)."""
        rate = self._seg.rate(s)
        if rate is None:
            return self.d
        return np.asarray(self.kin.target_rate(theta, self._seg.at(s), rate)).ravel()


# --------------------------------------------------------------------------------------------
# IK helpers: witnesses inside a box, configurations with a locked joint
# --------------------------------------------------------------------------------------------

def _nlp(robot: Robot, xp: np.ndarray, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, ref: np.ndarray,
         wm: float, wd: float, fixed: int | None = None, margin: bool = True) -> np.ndarray:
    n, m = robot.n, robot.m
    lbx = np.concatenate([np.where(robot.continuous, -np.inf, robot.lower), [-10.0 if margin else 0.0]])
    ubx = np.concatenate([np.where(robot.continuous, np.inf, robot.upper), [math.pi if margin else 0.0]])
    if fixed is not None:
        lbx[fixed] = ubx[fixed] = x0[fixed]
    t0 = 0.0 if not margin else float(np.clip(np.min(np.minimum(x0[:n] - lo, hi - x0[:n])), -10, math.pi))
    sol = margin_nlp(robot)(
        x0=np.concatenate([x0[:n], [t0]]),
        p=np.concatenate([xp, lo, hi, ref, [wm, wd]]),
        lbx=lbx,
        ubx=ubx,
        lbg=np.zeros(m + 2 * n),
        ubg=np.concatenate([np.zeros(m), np.full(2 * n, np.inf)]),
    )
    return np.asarray(sol["x"]).ravel()[:n]


def to_chart(robot: Robot, theta: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Continuous joints with a partial arc ``[lo, hi]`` expressed as ``lo + ((theta - lo) mod 2 pi)``
    (the constraints' chart); other joints unchanged.  Works on (..., n)."""
    theta = np.array(theta, dtype=float, copy=True)
    part = robot.continuous & ((hi - lo) < _FULL)
    if np.any(part):
        theta[..., part] = lo[part] + np.mod(theta[..., part] - lo[part], TWO_PI)
    return theta


def _box_bounds(robot: Robot, box: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) with +-inf for the full-circle intervals of continuous joints (a limited joint's
    interval is a real bound whatever its width)."""
    full = robot.continuous & ((box[:, 1] - box[:, 0]) >= _FULL)
    return np.where(full, -np.inf, box[:, 0]), np.where(full, np.inf, box[:, 1])


def witness_inside(
    robot: Robot, target: np.ndarray, box: np.ndarray, seeds: int = 64, seed: int = 0
) -> tuple[np.ndarray | None, float]:
    """A configuration reaching ``target`` inside ``box`` (n, 2), as far from its faces as possible.

    Multi-start IK (within the robot's limits) seeds IPOPT ``max t s.t. e = 0,
    lo + t <= theta <= hi - t``.  Returns ``(theta in the box's chart, margin [rad])``, or
    ``(None, best margin)`` when no configuration inside was found (margin < 0).
    """
    kin = kinematics(robot)
    xp = kin.target_param(target)
    sols = ik_solutions(robot, target, seeds, seed, kin)
    if len(sols) == 0:
        sols = ik_solutions(robot, target, 4 * seeds, seed + 1, kin)
    if len(sols) == 0:
        return None, -np.inf
    lo, hi = _box_bounds(robot, box)
    lo_n, hi_n = np.where(np.isfinite(lo), lo, -_BIG), np.where(np.isfinite(hi), hi, _BIG)
    chart = to_chart(robot, sols, box[:, 0], box[:, 1])
    margin = np.min(np.minimum(chart - lo_n, hi_n - chart), axis=1)
    best: tuple[np.ndarray | None, float] = (None, -np.inf)
    tol = 1e-8 * max(robot.reach, 1.0)
    for k in np.argsort(-margin, kind="stable")[:4]:
        if margin[k] > best[1] and margin[k] >= 0:
            best = (chart[k].copy(), float(margin[k]))
        th = _nlp(robot, xp, chart[k], lo_n, hi_n, chart[k], 1.0, 0.0)
        err = float(np.linalg.norm(np.asarray(kin.residual(th, xp)).ravel()))
        mg = float(np.min(np.minimum(th - lo_n, hi_n - th)))
        if np.all(np.isfinite(th)) and err < tol and mg > best[1] and within_limits(robot, th, 1e-9):
            best = (th, mg)
    if best[0] is None or best[1] < -1e-9:
        return None, best[1]
    return best


def _newton_locked(kin: Kinematics, theta: np.ndarray, xp: np.ndarray, f: int, iters: int = 25) -> tuple[np.ndarray, float]:
    """Newton projection onto the manifold with joint ``f`` held: ``theta_free += J_free^+ e``
    (steps clamped to 0.3 rad).  Returns the configuration and its task error norm."""
    th = np.array(theta, dtype=float)
    free = np.array([j for j in range(len(th)) if j != f])
    tol = 1e-3 * task_tolerance(kin.robot)
    err = np.inf
    for _ in range(iters):
        e, J = kin.res_jac(th, xp)
        e = np.asarray(e).ravel()
        err = float(np.linalg.norm(e))
        if not np.isfinite(err) or err < tol:
            break
        dq = np.linalg.lstsq(np.asarray(J)[:, free], e, rcond=None)[0]
        nrm = float(np.linalg.norm(dq))
        if nrm > 0.3:
            dq *= 0.3 / nrm
        th[free] += dq
    if np.isfinite(err) and err >= tol:
        e = np.asarray(kin.residual(th, xp)).ravel()
        err = float(np.linalg.norm(e))
    return th, err


def locked_configurations(robot: Robot, manifold: SelfMotion, joint: int, value: float, max_seeds: int = 12) -> np.ndarray:
    """Configurations on ``manifold`` with ``theta_joint = value`` inside the robot's limits, (k, n).

    1-D components: the samples between which ``theta_joint`` crosses ``value`` (on the circle for
    a continuous joint), linearly interpolated and refined by Newton with the joint held.  2-D
    components: the in-limit samples nearest in ``theta_joint`` (spread apart) seed the same Newton,
    with an IPOPT fallback.  An empty result means no such configuration was found.
    """
    kin = kinematics(robot)
    xp = manifold.xp
    cont = bool(robot.continuous[joint])
    tol = 1e3 * task_tolerance(robot)

    def gap(vals: np.ndarray) -> np.ndarray:
        d = vals - value
        return wrap_angle(d) if cont else d

    seeds: list[np.ndarray] = []
    for comp in manifold.components:
        if comp.dimension == 1:
            s = comp.samples
            nxt = np.roll(s, -1, axis=0) if comp.closed else s[1:]
            cur = s if comp.closed else s[:-1]
            if len(cur) == 0:
                seeds.append(s[0].copy())
                continue
            d0, d1 = gap(cur[:, joint]), gap(nxt[:, joint])
            cross = (d0 * d1 <= 0) & (np.abs(d0 - d1) < math.pi)
            for k in np.flatnonzero(cross):
                a = d0[k] / (d0[k] - d1[k]) if d0[k] != d1[k] else 0.0
                seeds.append(cur[k] + a * joint_difference(robot, cur[k], nxt[k]))
            if not np.any(cross):  # the value may sit at an extremum between samples: try the closest
                seeds.append(s[int(np.argmin(np.abs(gap(s[:, joint]))))].copy())
        else:
            s = comp.samples if comp.in_limits is None else comp.samples[comp.in_limits]
            if len(s) == 0:
                continue
            order = np.argsort(np.abs(gap(s[:, joint])), kind="stable")
            picked: list[np.ndarray] = []
            for k in order[: 20 * max_seeds]:
                if all(np.linalg.norm(joint_difference(robot, p, s[k])) > 0.3 for p in picked):
                    picked.append(s[k])
                if len(picked) >= max_seeds:
                    break
            seeds += [p.copy() for p in picked]
    out = []
    for g in seeds:
        g = np.array(g, dtype=float)
        g[joint] = value
        th, err = _newton_locked(kin, g, xp, joint)
        th = normalize(robot, th)
        th[joint] = value if not cont else float(wrap_angle(value))
        if not (np.isfinite(err) and err < tol and within_limits(robot, th, 1e-9)):
            th = _nlp(robot, xp, g, np.full(robot.n, -_BIG), np.full(robot.n, _BIG), g, 0.0, 1.0, fixed=joint, margin=False)
            err = float(np.linalg.norm(np.asarray(kin.residual(th, xp)).ravel()))
            th = normalize(robot, th)
            if cont:
                th[joint] = float(wrap_angle(value))
            if not (np.isfinite(err) and err < tol and within_limits(robot, th, 1e-9)):
                continue
        th, err = _newton_locked(kin, th, xp, joint, iters=3)
        if err < tol and within_limits(robot, th, 1e-9):
            out.append(th)
    return np.array(out) if out else np.zeros((0, robot.n))


# --------------------------------------------------------------------------------------------
# memo of results (manifolds and joint constraints are expensive and reused across failure
# simulations).  It holds *results* per (robot, task points / target), not compiled functions (those
# are in the robot cache of :mod:`ftplan.solver.cache`), so it is a separate LRU of _CACHE_SIZE entries.
# --------------------------------------------------------------------------------------------

_CACHE: OrderedDict = OrderedDict()
_CACHE_LOCK = threading.Lock()
_CACHE_SIZE = 64


def _cached(key: tuple, make):
    with _CACHE_LOCK:
        if key in _CACHE:
            _CACHE.move_to_end(key)
            return _CACHE[key]
    value = make()
    with _CACHE_LOCK:
        _CACHE[key] = value
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return value


def cached_joint_constraints(robot: Robot, task_points: np.ndarray) -> JointConstraints:
    """:func:`ftplan.solver.constraints.joint_constraints`, memoized per (robot, points)."""
    pts = np.ascontiguousarray(task_points, dtype=float)
    return _cached(("jc", robot.key, pts.shape, pts.tobytes()), lambda: joint_constraints(robot, pts))


def cached_self_motion(robot: Robot, target: np.ndarray) -> SelfMotion:
    """:func:`ftplan.solver.manifolds.self_motion` (default step), memoized per (robot, target)."""
    x = np.ascontiguousarray(target, dtype=float)
    return _cached(("sm", robot.key, x.tobytes()), lambda: self_motion(robot, x))


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------


def _check_constraints(robot: Robot, constraints: np.ndarray) -> np.ndarray:
    c = np.asarray(constraints, dtype=float)
    if c.shape != (robot.n, 2):
        raise InvalidInputError(f"constraints need one [lo, hi] per joint, shape ({robot.n}, 2), got {list(c.shape)}")
    if not np.all(np.isfinite(c)):
        raise InvalidInputError("constraints must be finite numbers (radians)")
    for i, (lo, hi) in enumerate(c):
        if lo > hi:
            raise InvalidInputError(f"constraints[{i}] = [{lo}, {hi}] needs lo <= hi")
        if robot.continuous[i]:
            if hi - lo > TWO_PI + 1e-9:
                raise InvalidInputError(f"constraints[{i}] = [{lo}, {hi}] is wider than the whole circle (2 pi)")
        elif lo < robot.lower[i] - 1e-9 or hi > robot.upper[i] + 1e-9:
            raise InvalidInputError(
                f"constraints[{i}] = [{lo:.6g}, {hi:.6g}] exceeds joint {i}'s limits "
                f"[{robot.lower[i]:.6g}, {robot.upper[i]:.6g}] rad"
            )
    return c


def _outside(robot: Robot, theta: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float) -> list[int]:
    return np.flatnonzero((theta < lo - tol) | (theta > hi + tol)).tolist()


# --------------------------------------------------------------------------------------------
# the simulation
# --------------------------------------------------------------------------------------------


class _Sim:
    """State and records of one simulated trajectory (see :func:`trajectory`)."""

    def __init__(self, robot, kin, qp, theta, dt, vmax, tol, options, failure):
        self.robot, self.kin, self.qp = robot, kin, qp
        self.theta = theta
        self.t = 0.0
        self.dt, self.vmax, self.tol, self.opt = dt, vmax, tol, options
        self.gain = min(options.gain, 0.5 / dt)
        self.failure = failure
        self.locked: int | None = None
        self.locked_value: float | None = None
        self.lock_time: float | None = None
        self.rec_t: list[float] = []
        self.rec_q: list[np.ndarray] = []
        self.rec_e: list[float] = []
        self.rec_d: list[float] = []
        self.rec_s: list[str] = []
        self.rec_us: list[float] = []
        self.rec_it: list[int] = []
        self.rec_in: list[float] = []
        self.rec_phase: list[str] = []
        self.rec_seg: list[int] = []
        self.inside = True
        self.step = 0

    # bounds in force
    def set_bounds(self, lo: np.ndarray, hi: np.ndarray) -> None:
        self.lo, self.hi = lo, hi
        mask = np.isfinite(lo) | np.isfinite(hi)
        if self.locked is not None:
            mask[self.locked] = False
        self._face_idx = np.flatnonzero(mask)

    def face_distance(self) -> float:
        idx = self._face_idx
        if len(idx) == 0:
            return math.inf
        th = self.theta[idx]
        return float(min(np.min(th - self.lo[idx]), np.min(self.hi[idx] - th)))

    def failure_due(self) -> bool:
        return self.failure is not None and self.locked is None and self.t >= self.failure[1] - 1e-12

    def lock(self) -> tuple[int, float]:
        """Freeze the failing joint at its current value; returns (joint, value)."""
        f = int(self.failure[0])
        self.locked = f
        self.locked_value = float(self.theta[f])
        self.lock_time = self.t
        return f, self.locked_value

    def record_and_step(self, J, v, z, err: float, phase: str, seg: int) -> None:
        th = self.theta
        if self.inside and (np.any(th < self.lo - 1e-9) or np.any(th > self.hi + 1e-9)):
            self.inside = False
        res = self.qp.solve(
            th, J, v, z, self.lo, self.hi, self.locked, step=self.step,
            context={"time": self.t, "phase": phase, "segment": seg},
        )
        self.rec_t.append(self.t)
        self.rec_q.append(th.copy())
        self.rec_e.append(err)
        self.rec_d.append(self.face_distance())
        self.rec_s.append(res.status)
        self.rec_us.append(res.solve_us)
        self.rec_it.append(res.iterations)
        self.rec_in.append(res.osqp_us)
        self.rec_phase.append(phase)
        self.rec_seg.append(seg)
        self.theta = th + res.qdot * self.dt
        if self.locked is not None:
            self.theta[self.locked] = self.locked_value  # exactly frozen
        self.t += self.dt
        self.step += 1

    # ---------------------------------------------------------------- task-space segment
    def track(self, seg: int, x_b: np.ndarray, seg_deadline: float, budget: float) -> str:
        """Track the straight segment to ``x_b``; returns ``"reached"``, ``"stalled"``, ``"timeout"``
        or ``"failure"`` (a failure became due)."""
        kin, robot = self.kin, self.robot
        x_a = kin.task_vector(self.theta[None, :])[0]
        segm = _Segment(kin, x_a, x_b)
        J0 = np.asarray(kin.jac(self.theta))
        pinv, _ = null_space_projector(J0)
        # duration: peak joint speed (1.875 x mean) at 0.8 of the limit on the path linearized at
        # the start, at most half the segment's time budget (the phase scaling slows it if needed)
        T = max(0.1, 1.875 * float(np.max(np.abs(pinv @ segm.velocity(self.theta, 0.0)))) / (0.8 * self.vmax))
        T = min(T, 0.5 * budget)
        e_slow = self.opt.slow_error or 0.01 * max(robot.reach, 1e-9)
        barrier = _Barrier(self.lo, self.hi, self.opt.barrier_gain, self.opt.barrier_speed * self.vmax)
        tau = 0.0
        tau_hist: list[float] = []
        kappa_hist: list[float] = []
        window = max(1, int(round(0.5 / self.dt)))
        arrived_at = None
        while True:
            if self.failure_due():
                return "failure"
            if self.t >= seg_deadline:
                return "timeout"
            s, dsdtau = _quintic(tau)
            xp = segm.at(s if tau < 1.0 else 1.0)
            e, J = kin.res_jac(self.theta, xp)
            e = np.asarray(e).ravel()
            J = np.asarray(J)
            err = float(np.linalg.norm(e))
            if tau >= 1.0:
                if arrived_at is None:
                    arrived_at = self.t
                if err <= 0.5 * self.tol:
                    return "reached"
                if self.t - arrived_at > self.opt.settle_time:
                    return "stalled"
            kappa = 1.0 / (1.0 + (err / e_slow) ** 2)
            v = segm.velocity(self.theta, s) * (dsdtau * kappa / T) + self.gain * e
            # no secondary motion while settling on the point: a null-space velocity at a finite
            # step drifts the task by O(|d2x/dtheta2| |N z dt|^2), which would set an error floor
            z = barrier(self.theta) if tau < 1.0 else None
            self.record_and_step(J, v, z, err, "track", seg)
            tau = min(1.0, tau + kappa * self.dt / T)
            tau_hist.append(tau)
            kappa_hist.append(kappa)
            if tau < 1.0 and len(tau_hist) > 2 * window:
                # held back: the tracking error stayed above ~1.7 e_slow for 0.5 s, or the phase
                # did not advance for 1 s
                if sum(kappa_hist[-window:]) < 0.25 * window or tau_hist[-1] - tau_hist[-1 - 2 * window] < 1e-3:
                    return "stalled"

    # ---------------------------------------------------------------- joint-space approach
    def approach(self, seg: int, target: np.ndarray, xp_task: np.ndarray, phase: str, deadline: float) -> str:
        """Drive in joint space to ``target`` (in the chart of the configuration: the straight line
        ``theta + s (target - theta)``, trapezoidal timing ``s`` peaking at 0.9 of the speed limit
        on the joint that moves most), then settle until the task error
        w.r.t. ``xp_task`` is within tolerance.  Same return values as :meth:`track`."""
        kin = self.kin
        theta_a = self.theta.copy()
        delta = np.asarray(target, dtype=float) - theta_a  # both in the same (unwrapped) chart
        if self.locked is not None:
            delta[self.locked] = 0.0
        target_chart = theta_a + delta
        T = max(0.1, 1.25 * float(np.max(np.abs(delta))) / (0.9 * self.vmax))
        tau = 0.0
        settle_start = None
        while True:
            if phase != "recover" and self.failure_due():
                return "failure"
            if self.t >= deadline:
                return "timeout"
            e = np.asarray(kin.residual(self.theta, xp_task)).ravel()
            err = float(np.linalg.norm(e))
            if tau >= 1.0:
                if settle_start is None:
                    settle_start = self.t
                jerr = float(np.max(np.abs(target_chart - self.theta)))
                if err <= 0.5 * self.tol or jerr < 1e-12:
                    return "reached" if err <= self.tol else "stalled"
                if self.t - settle_start > self.opt.settle_time:
                    return "stalled"
            s, dsdtau = _trapezoid(tau)
            ref = theta_a + s * delta
            v = delta * (dsdtau / T) + self.gain * (ref - self.theta)
            self.record_and_step(None, v, None, err, phase, seg)
            tau = min(1.0, tau + self.dt / T)

    def task_error(self, xp: np.ndarray) -> float:
        """``|e(theta, xp)|`` at the current configuration (task units)."""
        return float(np.linalg.norm(np.asarray(self.kin.residual(self.theta, xp)).ravel()))

    def finish(self, err: float, seg: int) -> None:
        self.inside &= not _outside(self.robot, self.theta, self.lo, self.hi, 1e-9)
        self.rec_t.append(self.t)
        self.rec_q.append(self.theta.copy())
        self.rec_e.append(err)
        self.rec_d.append(self.face_distance())
        self.rec_s.append("none")
        self.rec_us.append(float("nan"))
        self.rec_it.append(0)
        self.rec_in.append(float("nan"))
        self.rec_phase.append("end")
        self.rec_seg.append(seg)


def trajectory(
    robot: Robot,
    task_points: np.ndarray,
    constraints: np.ndarray | None,
    start_configuration: np.ndarray,
    dt: float = 0.01,
    max_joint_speed: float = 1.0,
    failure: tuple[int, float] | None = None,
    tolerance: float = 1e-4,
    max_time_per_segment: float = 10.0,
    options: ControlOptions | None = None,
) -> Trajectory:
    """Simulate the controlled motion through the critical points ``task_points`` (K, x_len) (task vectors), in order.

    - ``constraints`` (n, 2) [rad], interval convention of :mod:`ftplan.solver.bounds` (a continuous joint
      may have ``hi - lo = 2 pi``: unconstrained), or None: computed by
      :func:`ftplan.solver.constraints.joint_constraints` (memoized); :class:`InvalidInputError` when they
      are infeasible, naming the unreachable points.  Given constraints must lie within the robot's
      limits, and every task point must have a configuration inside them
      (:class:`UnreachableTargetError` otherwise: found by multi-start IK and IPOPT, see
      :func:`witness_inside`).
    - ``start_configuration`` (n,) [rad] must lie inside the constraints
      (:class:`InvalidInputError` otherwise); continuous joints are moved to the constraints' chart.
    - ``dt`` [s] control period, ``max_joint_speed`` [rad/s], ``tolerance`` [task units] for
      "reached", ``max_time_per_segment`` [s] per task point.
    - ``failure = (f, t_f)``: joint f locked at the first control step with ``t >= t_f`` [s].

    Each critical point is approached along a straight task-space segment by the null-space QP
    controller inside the constraints.  If the constraints hold the arm back (the tracking error
    stays above about 1.7 ``e_slow`` for 0.5 s, the reference phase stops advancing for 1 s, the
    error does not settle within ``options.settle_time``, or the segment's time budget runs out),
    the arm is driven in joint space to a witness configuration of the point inside the constraints
    (the box is convex, so the straight joint path stays inside), with a time budget of its own.
    A point counts as reached when the final task error is within ``tolerance``.  After a failure,
    each remaining point is approached in joint space, with the robot's limits as bounds, to the
    nearest configuration of its self-motion manifold with the locked joint at its value
    (:func:`locked_configurations`).
    """
    t_start = time.perf_counter()
    options = options or ControlOptions()
    kin = kinematics(robot)
    n, m = robot.n, robot.m
    x_len = robot.task_kind.x_len
    pts = np.atleast_2d(np.asarray(task_points, dtype=float))
    if pts.ndim != 2 or pts.shape[1] != x_len or len(pts) == 0:
        raise InvalidInputError(f"task_points need at least one point of {x_len} values (m = {m}), got shape {list(pts.shape)}")
    if not np.all(np.isfinite(pts)):
        raise InvalidInputError("task_points must be finite")
    theta0 = np.asarray(start_configuration, dtype=float).reshape(-1)
    if theta0.shape != (n,) or not np.all(np.isfinite(theta0)):
        raise InvalidInputError(
            f"start_configuration needs {n} finite joint angles [rad], got {np.asarray(start_configuration).tolist()}"
        )
    positive = {"dt": dt, "max_joint_speed": max_joint_speed, "tolerance": tolerance}
    positive["max_time_per_segment"] = max_time_per_segment
    for name, val in positive.items():
        if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
            raise InvalidInputError(f"{name} must be a positive number, got {val!r}")
    if dt > 1.0:
        raise InvalidInputError(f"dt must be at most 1 s, got {dt}")
    if failure is not None:
        try:
            f, tf = int(failure[0]), float(failure[1])
        except (TypeError, ValueError, IndexError):
            raise InvalidInputError(f"failure must be (joint, time), got {failure!r}") from None
        if not (0 <= f < n) or not math.isfinite(tf) or tf < 0:
            raise InvalidInputError(f"failure joint must be in [0, {n - 1}] and its time >= 0 s, got {failure!r}")
        failure = (f, tf)

    notes: list[str] = []
    witnesses: list[np.ndarray | None]
    manifolds: list[SelfMotion | None] = [None] * len(pts)
    if constraints is None:
        jc = cached_joint_constraints(robot, pts)
        if not jc.feasible or jc.constraints is None:
            raise InvalidInputError(
                f"no joint constraints for these task points: {jc.reason}; unreachable task point(s) {jc.unreachable}",
                unreachable=jc.unreachable,
                reason=jc.reason,
            )
        box = np.asarray(jc.constraints, dtype=float)
        witnesses = [None if w is None else to_chart(robot, w, box[:, 0], box[:, 1]) for w in jc.witnesses]
        manifolds = [a.manifold for a in jc.per_point]
    else:
        box = _check_constraints(robot, constraints)
        witnesses = []
        bad = []
        for k, x in enumerate(pts):
            w, mg = witness_inside(robot, x, box)
            witnesses.append(w)
            if w is None:
                bad.append((k, mg))
        if bad:
            k0 = bad[0][0]
            raise UnreachableTargetError(
                "task point(s) "
                + ", ".join(f"{k} {pts[k].tolist()} (best margin {mg:.3g} rad)" for k, mg in bad)
                + " cannot be reached inside the joint constraints",
                target=pts[k0].tolist(),
                index=k0,
                role="task point",
                unreachable=[k for k, _ in bad],
            )
    lo_c, hi_c = _box_bounds(robot, box)
    theta0 = to_chart(robot, theta0, box[:, 0], box[:, 1])
    out = _outside(robot, theta0, lo_c, hi_c, 1e-9)
    if out:
        i = out[0]
        raise InvalidInputError(
            "start configuration outside the joint constraints: "
            + "; ".join(f"joint {j} = {theta0[j]:.6g} rad not in [{box[j, 0]:.6g}, {box[j, 1]:.6g}]" for j in out),
            joint=i,
            configuration=theta0.tolist(),
            constraints=box.tolist(),
        )
    theta0 = np.clip(theta0, lo_c, hi_c)

    qp = VelocityQP(n, dt, max_joint_speed, options, robot)
    sim = _Sim(robot, kin, qp, theta0, dt, max_joint_speed, tolerance, options, failure)
    sim.set_bounds(lo_c, hi_c)
    K = len(pts)
    reached = [False] * K
    targets: list[np.ndarray | None] = [None] * K
    seg = 0
    failed_at: int | None = None
    while seg < K:
        x_b = pts[seg]
        deadline = sim.t + max_time_per_segment
        why = sim.track(seg, x_b, deadline, max_time_per_segment)
        w = witnesses[seg]
        if why in ("stalled", "timeout") and w is not None:
            notes.append(f"point {seg}: task-space segment {why} at t = {sim.t:.3f} s; joint-space move to its witness")
            why = sim.approach(seg, w, kin.target_param(x_b), "witness", sim.t + max_time_per_segment)
        if why == "failure":
            failed_at = seg
            break
        reached[seg] = sim.task_error(kin.target_param(x_b)) <= tolerance
        if not reached[seg]:
            notes.append(f"point {seg}: not reached within {max_time_per_segment} s ({why})")
        seg += 1
    if failed_at is None and sim.failure_due():
        failed_at = K  # due exactly at the end: nothing remains
    if failed_at is not None:
        f, v = sim.lock()
        notes.append(
            f"joint {f} locked at {v:.6f} rad at t = {sim.lock_time:.3f} s; remaining points {list(range(failed_at, K))}"
        )
        lo_r = np.where(robot.continuous, -np.inf, robot.lower)
        hi_r = np.where(robot.continuous, np.inf, robot.upper)
        sim.set_bounds(lo_r, hi_r)
        for k in range(failed_at, K):
            sm = manifolds[k]
            if sm is None:
                sm = cached_self_motion(robot, pts[k])
            cands = locked_configurations(robot, sm, f, float(wrap_angle(v)) if robot.continuous[f] else v)
            if len(cands) == 0:
                notes.append(f"point {k}: no configuration with joint {f} at {v:.6f} rad on its self-motion manifold")
                continue
            cands = cands.copy()
            cands[:, f] = v  # the chart value of the locked joint
            dist = np.linalg.norm(joint_difference(robot, sim.theta[None, :], cands), axis=1)
            tgt = cands[int(np.argmin(dist))]
            goal = sim.theta + joint_difference(robot, sim.theta, tgt)  # shortest way on continuous joints
            goal[f] = v
            targets[k] = goal
            why = sim.approach(k, goal, kin.target_param(pts[k]), "recover", sim.t + max_time_per_segment)
            reached[k] = sim.task_error(kin.target_param(pts[k])) <= tolerance
            if not reached[k]:
                notes.append(f"point {k}: recovery approach {why}")
    last = K - 1 if failed_at is not None else min(seg, K - 1)
    err_end = float(np.linalg.norm(np.asarray(kin.residual(sim.theta, kin.target_param(pts[last]))).ravel()))
    sim.finish(err_end, last)
    Q = np.array(sim.rec_q)
    return Trajectory(
        times=np.array(sim.rec_t),
        configurations=Q,
        positions=kin.task_vector(Q),
        task_errors=np.array(sim.rec_e),
        face_distance=np.array(sim.rec_d),
        qp_status=sim.rec_s,
        qp_solve_us=np.array(sim.rec_us),
        within_constraints=bool(sim.inside),
        reached=reached,
        locked_joint=None if failure is None else failure[0],
        locked_value=sim.locked_value,
        lock_time=sim.lock_time,
        constraints=box,
        phases=sim.rec_phase,
        segments=np.array(sim.rec_seg),
        recovery_targets=targets,
        notes=notes,
        qp_iterations=np.array(sim.rec_it),
        qp_osqp_us=np.array(sim.rec_in),
        timing_ms=(time.perf_counter() - t_start) * 1e3,
    )
