"""Options and results of the null-space controller (:mod:`ftplan.solver.control`).

Units: angles [rad], time [s], joint velocities [rad/s], solve times [us]; task vectors in the
robot's task units (length for positions, rad for orientations).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

#: the QP backend: ``"osqp"`` (persistent solver, warm-started) or ``"qpsolvers"`` (reference path)
Backend = Literal["osqp", "qpsolvers"]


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

