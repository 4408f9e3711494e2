"""``trajectory()``: the controlled motion through the critical points, with a simulated joint failure.

The steps: validate the inputs and the constraints (computing them when not given) -> start in the
constraints' chart -> per critical point: track the task-space segment, or fall back to a joint-space
move to the point's witness -> after a failure: lock the joint and approach each remaining point's
locked-joint configuration -> the recorded :class:`ftplan.solver.control.types.Trajectory`.

Angles [rad], time [s], joint velocities [rad/s]; task vectors in the robot's task units.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ftplan.solver.control.memo import cached_joint_constraints, cached_self_motion
from ftplan.solver.control.qp import VelocityQP
from ftplan.solver.control.simulation import Simulation
from ftplan.solver.control.targets import box_bounds, locked_configurations, outside_bounds, to_chart, witness_inside
from ftplan.solver.control.types import ControlOptions, Trajectory
from ftplan.solver.errors import InvalidInputError, UnreachableTargetError
from ftplan.solver.kinematics.model import Kinematics, kinematics
from ftplan.solver.manifolds.types import SelfMotion
from ftplan.solver.robots import Robot, joint_difference, wrap_angle
from ftplan.solver.units import TWO_PI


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

    - ``constraints`` (n, 2) [rad], interval convention of :mod:`ftplan.solver.manifolds.bounds` (a continuous joint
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
    pts, theta0, failure = _validated_inputs(
        robot, task_points, start_configuration, dt, max_joint_speed, failure, tolerance, max_time_per_segment
    )
    box, witnesses, manifolds = _constraints_and_witnesses(robot, pts, constraints)
    lo_c, hi_c = box_bounds(robot, box)
    theta0 = _start_in_chart(robot, theta0, box, lo_c, hi_c)
    qp = VelocityQP(robot.n, dt, max_joint_speed, options, robot)
    sim = Simulation(robot, kin, qp, theta0, dt, max_joint_speed, tolerance, options, failure)
    sim.set_bounds(lo_c, hi_c)
    notes: list[str] = []
    reached = [False] * len(pts)
    failed_at = _track_points(sim, kin, pts, witnesses, tolerance, max_time_per_segment, reached, notes)
    targets: list[np.ndarray | None] = [None] * len(pts)
    if failed_at is not None:
        targets = _recover(sim, robot, kin, pts, manifolds, failed_at, tolerance, max_time_per_segment, reached, notes)
    return _result(sim, kin, pts, failure, box, reached, targets, notes, t_start)


# --------------------------------------------------------------------------------------------
# validation and the constraints
# --------------------------------------------------------------------------------------------


def _validated_inputs(
    robot: Robot,
    task_points: np.ndarray,
    start_configuration: np.ndarray,
    dt: float,
    max_joint_speed: float,
    failure: tuple[int, float] | None,
    tolerance: float,
    max_time_per_segment: float,
) -> tuple[np.ndarray, np.ndarray, tuple[int, float] | None]:
    """The task points (K, x_len), the start configuration (n,) [rad] and the failure ``(f, t_f [s])``
    as checked numbers; :class:`InvalidInputError` on anything malformed."""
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
    return pts, theta0, failure


def _constraints_and_witnesses(
    robot: Robot, pts: np.ndarray, constraints: np.ndarray | None
) -> tuple[np.ndarray, list[np.ndarray | None], list[SelfMotion | None]]:
    """The joint constraints (n, 2) [rad], a witness configuration per task point inside them (in
    their chart) and, when the constraints were computed here, each point's self-motion manifold.

    Computed constraints (memoized) that are infeasible raise :class:`InvalidInputError`; a task point
    without a configuration inside given constraints raises :class:`UnreachableTargetError`."""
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
        return box, witnesses, manifolds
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
    return box, witnesses, manifolds


def _check_constraints(robot: Robot, constraints: np.ndarray) -> np.ndarray:
    """Given constraints (n, 2) [rad] as floats: finite, ``lo <= hi``, within the robot's limits
    (a continuous joint: at most the whole circle, 2 pi, wide)."""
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


def _start_in_chart(robot: Robot, theta0: np.ndarray, box: np.ndarray, lo_c: np.ndarray, hi_c: np.ndarray) -> np.ndarray:
    """The start configuration in the constraints' chart, clipped to the bounds ``lo_c``, ``hi_c``
    (+-inf for full circles) [rad]; :class:`InvalidInputError` when it lies outside (by 1e-9 rad)."""
    theta0 = to_chart(robot, theta0, box[:, 0], box[:, 1])
    out = outside_bounds(robot, theta0, lo_c, hi_c, 1e-9)
    if out:
        i = out[0]
        raise InvalidInputError(
            "start configuration outside the joint constraints: "
            + "; ".join(f"joint {j} = {theta0[j]:.6g} rad not in [{box[j, 0]:.6g}, {box[j, 1]:.6g}]" for j in out),
            joint=i,
            configuration=theta0.tolist(),
            constraints=box.tolist(),
        )
    return np.clip(theta0, lo_c, hi_c)


# --------------------------------------------------------------------------------------------
# the motion
# --------------------------------------------------------------------------------------------


def _track_points(
    sim: Simulation,
    kin: Kinematics,
    pts: np.ndarray,
    witnesses: list[np.ndarray | None],
    tolerance: float,
    max_time_per_segment: float,
    reached: list[bool],
    notes: list[str],
) -> int | None:
    """Approach the task points in order inside the constraints: track the task-space segment and,
    when it stalls or times out, move in joint space to the point's witness (each with its own
    budget of ``max_time_per_segment`` [s]).  Fills ``reached`` and ``notes``; returns the index of
    the first point not approached because the failure became due (``len(pts)`` when it is due
    exactly at the end), or None without a failure."""
    K = len(pts)
    for seg in range(K):
        x_b = pts[seg]
        deadline = sim.t + max_time_per_segment
        why = sim.track(seg, x_b, deadline, max_time_per_segment)
        w = witnesses[seg]
        if why in ("stalled", "timeout") and w is not None:
            notes.append(f"point {seg}: task-space segment {why} at t = {sim.t:.3f} s; joint-space move to its witness")
            why = sim.approach(seg, w, kin.target_param(x_b), "witness", sim.t + max_time_per_segment)
        if why == "failure":
            return seg
        reached[seg] = sim.task_error(kin.target_param(x_b)) <= tolerance
        if not reached[seg]:
            notes.append(f"point {seg}: not reached within {max_time_per_segment} s ({why})")
    return K if sim.failure_due() else None  # due exactly at the end: nothing remains


def _recover(
    sim: Simulation,
    robot: Robot,
    kin: Kinematics,
    pts: np.ndarray,
    manifolds: list[SelfMotion | None],
    first: int,
    tolerance: float,
    max_time_per_segment: float,
    reached: list[bool],
    notes: list[str],
) -> list[np.ndarray | None]:
    """Lock the failing joint, switch to the robot's limits as bounds, and approach each remaining
    point ``first, ..., K - 1`` in joint space at the configuration of its self-motion manifold
    with the locked joint at its value that is nearest to the arm.  Fills ``reached`` and
    ``notes``; returns the configuration driven to per task point (None when not recovered)."""
    K = len(pts)
    targets: list[np.ndarray | None] = [None] * K
    f, v = sim.lock()
    notes.append(f"joint {f} locked at {v:.6f} rad at t = {sim.lock_time:.3f} s; remaining points {list(range(first, K))}")
    lo_r = np.where(robot.continuous, -np.inf, robot.lower)
    hi_r = np.where(robot.continuous, np.inf, robot.upper)
    sim.set_bounds(lo_r, hi_r)
    for k in range(first, K):
        goal = _recovery_goal(sim, robot, manifolds[k], pts[k], f, v)
        if goal is None:
            notes.append(f"point {k}: no configuration with joint {f} at {v:.6f} rad on its self-motion manifold")
            continue
        targets[k] = goal
        why = sim.approach(k, goal, kin.target_param(pts[k]), "recover", sim.t + max_time_per_segment)
        reached[k] = sim.task_error(kin.target_param(pts[k])) <= tolerance
        if not reached[k]:
            notes.append(f"point {k}: recovery approach {why}")
    return targets


def _recovery_goal(
    sim: Simulation, robot: Robot, manifold: SelfMotion | None, target: np.ndarray, f: int, v: float
) -> np.ndarray | None:
    """The configuration (n,) [rad] reaching ``target`` with joint ``f`` at its chart value ``v``,
    nearest to the arm, expressed next to the arm's configuration (shortest way on continuous
    joints); None when the self-motion manifold has no such configuration."""
    sm = manifold if manifold is not None else cached_self_motion(robot, target)
    cands = locked_configurations(robot, sm, f, float(wrap_angle(v)) if robot.continuous[f] else v)
    if len(cands) == 0:
        return None
    cands = cands.copy()
    cands[:, f] = v  # the chart value of the locked joint
    dist = np.linalg.norm(joint_difference(robot, sim.theta[None, :], cands), axis=1)
    tgt = cands[int(np.argmin(dist))]
    goal = sim.theta + joint_difference(robot, sim.theta, tgt)  # shortest way on continuous joints
    goal[f] = v
    return goal


def _result(
    sim: Simulation,
    kin: Kinematics,
    pts: np.ndarray,
    failure: tuple[int, float] | None,
    box: np.ndarray,
    reached: list[bool],
    targets: list[np.ndarray | None],
    notes: list[str],
    t_start: float,
) -> Trajectory:
    """Close the records with the final sample (task error w.r.t. the last task point) and gather
    them into a :class:`Trajectory` (``timing_ms`` [ms] since ``t_start``)."""
    last = len(pts) - 1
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
