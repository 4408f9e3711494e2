"""Failure-tolerant path planning among obstacles for redundant arms (r = n - m >= 1).

Two methods, chosen by :attr:`PlanOptions.method`:

- ``"surface"``: the path-planning paper's pipeline ("A Computational Feasibility Study of Failure-Tolerant Path
  Planning", Sec. III): :mod:`.steps` (manifolds, obstacle-free parts, necessary condition, the
  candidate pairs), :mod:`.surface` (the failure surface, the sufficient condition and its proofs),
  :mod:`.near` (start and goal closer than one step), run in order by :mod:`.pipeline` (r = 1);
  for r >= 2 the same surface on a goal curve of the r-dimensional goal manifold
  (:mod:`.goal_curve`, run by :mod:`.redundant`);
- ``"complete"``: the resolution-complete grid method (:mod:`.complete`, on :mod:`.grid`; r = 1);
- ``"auto"``: the surface first; when no surface is found although the necessary condition holds
  (planar three-joint arms among discs), the complete search, finer grids and the infeasibility
  certificate (:mod:`.auto`, :mod:`.infeasible`); for r >= 2 the surface method.

:func:`plan` dispatches (obstacles: discs or a scene; from a task point or a joint state),
:func:`recovery_path` recovers from a locked joint (:mod:`.recovery`), :func:`recovery_paths` from
several,
:func:`cached_plan` reuses one of the last plans for the same request.  The data are in
:mod:`.types`.  Angles in radians, lengths in the robot's units.
"""

from __future__ import annotations

import time
from collections.abc import Hashable, Sequence
from dataclasses import replace

import numpy as np

from ftplan.solver.deadline import current_budget, time_budget
from ftplan.solver.errors import FtplanError, InvalidInputError, SolverFailedError
from ftplan.solver.geometry.obstacles import Scene
from ftplan.solver.geometry.planning_scene import AllowedPairs
from ftplan.solver.geometry.shapes import Shape
from ftplan.solver.kinematics.cache import LRU
from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.planning import joint_box as _joint_box
from ftplan.solver.planning.auto import plan_auto
from ftplan.solver.planning.common import Environment
from ftplan.solver.planning.complete import plan_complete
from ftplan.solver.planning.diagnosis import complete_diagnosis, contacts, with_diagnosis
from ftplan.solver.planning.grid import Grid, Transversal
from ftplan.solver.planning.pipeline import plan_surface
from ftplan.solver.planning.recovery import recover_complete, recover_on_surface
from ftplan.solver.planning.redundant import plan_redundant
from ftplan.solver.planning.reposition import maybe_reposition, recover_on_self_motion, split_failure
from ftplan.solver.planning.steps import Pair, minimal_windows, necessary_condition, obstacle_free_parts, shared_manifolds
from ftplan.solver.planning.surface import REJECT_BOX as _BOX_REJECTION
from ftplan.solver.planning.surface import REJECT_START as _START_REJECTION
from ftplan.solver.planning.surface import failure_surface
from ftplan.solver.planning.types import (
    STATUS_GUARANTEED,
    STATUS_NC_FAILED,
    STATUS_NO_SURFACE,
    STATUSES,
    Arc,
    CompleteData,
    CompleteStats,
    Diagnosis,
    DiagnosisStep,
    FailedJoint,
    Infeasibility,
    LockReason,
    Method,
    Plan,
    PlanOptions,
    PlanStats,
    Recovery,
    Reposition,
    Status,
    Surface,
    SurfaceStats,
)
from ftplan.solver.robots import Robot
from ftplan.solver.units import DEG

METHODS = ("surface", "complete", "auto")
#: plans kept by :func:`cached_plan` (most recently used; a complete plan holds its grid, ~12 MB at 2 degrees)
CACHE_SIZE = 8


def plan(
    robot: Robot,
    start: np.ndarray | None,
    goal: np.ndarray,
    obstacles: Scene | Sequence[Shape] | None,
    options: PlanOptions | None = None,
    *,
    start_configuration: np.ndarray | None = None,
    allowed: AllowedPairs | None = None,
    joint_box: tuple[Sequence[float], Sequence[float]] | None = None,
) -> Plan:
    """A guaranteed failure-tolerant path from the task point ``start`` to ``goal`` (status
    ``guaranteed``), or the reason why not (``necessary_condition_failed``, ``no_failure_surface``),
    by ``options.method``.

    ``obstacles``: discs / balls or a :class:`~ftplan.solver.geometry.obstacles.Scene` (planar arms: circles
    and rectangles; spatial arms: spheres, boxes, cylinders, capsules), a list of such shapes, or
    None (or ``[]``) for none; ``allowed``: name pairs
    that may touch (a MoveIt allowed collision matrix, :class:`.common.Environment`).  Every proof
    uses the clearance of :class:`.common.Environment` (obstacles and self-collision).
    ``start_configuration`` (n,) [rad]: plan from this joint state instead of from ``start``
    (pass ``start=None``; its task point is computed by forward kinematics); the necessary
    condition is then checked for it alone.  For r >= 2 the surface is built on a goal curve of the
    r-dimensional goal manifold (:mod:`.redundant`, :mod:`.goal_curve`); ``"auto"`` is the surface
    method there.  Raises :class:`InvalidInputError` for the complete method on a robot with
    r != 1, obstacles of the wrong dimension, an unknown method,
    both or neither of ``start`` and ``start_configuration``, or a start configuration of the wrong
    length, not finite, outside the joint limits or in collision (the message says which);
    :class:`UnreachableTargetError` for a start or goal outside the workspace and
    :class:`TimeBudgetExceededError` past ``options.time_limit_s`` (checked in every phase,
    :mod:`ftplan.solver.deadline`; within an enclosing :func:`~ftplan.solver.deadline.time_budget`
    the earlier deadline holds).

    Joint constraints (``options.joint_constraints``, one ``(lo, hi)`` per joint, or ``joint_box=(lo,
    hi)``, the two faces; [rad]; e.g. [joint-constraints]' box from
    :func:`ftplan.solver.constraints.joint_constraints`): a guaranteed plan's nominal path then stays
    inside the box at every vertex and so on every segment (:mod:`.joint_box`), so a failure on it
    happens inside the box; its recoveries may leave it.  When no such plan is found the answer is
    not guaranteed and its reason starts "the nominal path cannot stay inside the joint
    constraints".  :class:`InvalidInputError` for a bad box (wrong length, not finite, lo > hi,
    missing a joint's limits, both forms given) or a start configuration outside it.  The result is deterministic
    (the same request gives the same plan, unless the time budget stops it) and is remembered for
    :func:`cached_plan`."""
    _COMPUTED[0] += 1
    options = _with_box(robot, options or PlanOptions(), joint_box)
    # every phase checks the time budget (ftplan.solver.deadline), not only the pair search; every
    # step, the repositioning and the diagnosis trace each manifold once (shared_manifolds)
    with time_budget(options.time_limit_s), shared_manifolds():
        return _plan(robot, start, goal, obstacles, options, start_configuration, allowed)


def _plan(
    robot: Robot,
    start: np.ndarray | None,
    goal: np.ndarray,
    obstacles: Scene | Sequence[Shape] | None,
    options: PlanOptions | None,
    start_configuration: np.ndarray | None,
    allowed: AllowedPairs | None,
) -> Plan:
    options = options or PlanOptions()
    budget = current_budget()
    deadline = budget.deadline if budget is not None else time.perf_counter() + options.time_limit_s
    if robot.r < 1:
        raise InvalidInputError(f"failure-tolerant planning needs a redundant robot; this robot has r = {robot.r}")
    env = Environment(robot, obstacles, allowed)
    if options.method not in METHODS:
        raise InvalidInputError(f"method must be 'surface', 'complete' or 'auto', got {options.method!r}")
    if options.method == "complete" and robot.r != 1:
        raise InvalidInputError(
            f"the complete method needs one degree of redundancy (r = 1); this robot has r = {robot.r}: use method 'surface'"
        )
    theta0 = None if start_configuration is None else check_start_configuration(robot, start_configuration, env)
    if (start is None) == (theta0 is None):
        raise InvalidInputError("give exactly one of start (a task point) and start_configuration (a joint state)")
    box = options.joint_constraints
    if box is not None and theta0 is not None and not _joint_box.inside(robot, box, theta0)[0]:
        raise InvalidInputError(
            f"start_configuration is outside the joint constraints: {_joint_box.start_reason(robot, box, theta0)}; a plan inside "
            "them must start inside them"
        )
    if theta0 is not None:
        start = kinematics(robot).task_vector(theta0[None])[0]
    start = np.asarray(start, float)
    goal = np.asarray(goal, float)
    if options.method == "complete":
        if theta0 is not None:
            raise InvalidInputError(
                "the complete method plans from the start self-motion manifold; use method 'surface' with start_configuration"
            )
        result = plan_complete(robot, start, goal, env, options.resolution_deg, options.time_limit_s, options.step_deg)
        if result.status != STATUS_GUARANTEED:
            result.diagnosis = complete_diagnosis(robot, start, goal, env, options, result.status, None)
            result.reason = with_diagnosis(result.reason, result.diagnosis)
    else:
        result = _plan_surface_then_complete(robot, start, goal, env, options, theta0, deadline)
        if theta0 is not None and robot.r == 1:  # the repositioning proof traces 1-D manifolds
            result = maybe_reposition(result, start, theta0, options, deadline)
    if box is not None:
        result = _inside_box(result, box)
    env.forget()  # the plan (and its cache entry) keeps the environment, not its memo
    _remember(_key(robot, start, goal, env, options, theta0), result)
    return result


def _with_box(robot: Robot, options: PlanOptions, joint_box: tuple[Sequence[float], Sequence[float]] | None) -> PlanOptions:
    """``options`` with its joint constraints validated (:func:`.joint_box.as_box`, a tuple of
    float pairs, so that equal boxes give equal cache keys), ``joint_box = (lo, hi)`` taken in."""
    box = options.joint_constraints
    if joint_box is not None:
        if box is not None:
            raise InvalidInputError("give the joint constraints once: options.joint_constraints or joint_box, not both")
        try:
            lo, hi = joint_box
        except (TypeError, ValueError):
            raise InvalidInputError("joint_box must be (lower, upper), two vectors of radians") from None
        return replace(options, joint_constraints=_joint_box.as_box(robot, _joint_box.box_of(lo, hi), "joint_box"))
    if box is None:
        return options
    return replace(options, joint_constraints=_joint_box.as_box(robot, box))


def _inside_box(result: Plan, box: _joint_box.Box) -> Plan:
    """The plan, checked against the joint constraints: a guaranteed plan whose path (every vertex,
    so every segment, including an applied repositioning) leaves the box becomes not guaranteed (a
    complete plan, whose grid search does not know the box, or a repositioning); a plan the box
    stopped gets the reason that says so."""
    robot = result.robot
    if result.status == STATUS_GUARANTEED:
        detail = _joint_box.describe(robot, box, result.path, "the planned path")
        if detail is None:
            return result
        empty = np.zeros((0, robot.n))
        step: DiagnosisStep = "complete" if result.complete is not None else "sufficient"
        rest = f"the {result.stats.method} method found a path that leaves them, and no other"
        surface_stats = result.stats.surface
        if result.stats.method == "complete" and surface_stats is not None and surface_stats.box_violation is not None:
            rest += f"; the surface method before it: {surface_stats.box_violation}"
        return replace(
            result, status=STATUS_NO_SURFACE,
            reason=_joint_box.reason(detail, rest),
            start_configuration=None, goal_configuration=None, path=empty, goal_segment=empty.copy(), failure_box=None,
            surface=None, complete=None, reposition=None,
            diagnosis=Diagnosis(step, rejection=_BOX_REJECTION),
        )
    st = result.stats.surface
    if st is not None and (st.box_violation is not None or _BOX_REJECTION in st.rejections or _START_REJECTION in st.rejections):
        if not result.reason.startswith(_joint_box.PREFIX):
            return replace(result, reason=_joint_box.reason(st.box_violation, result.reason))
    return result


def check_start_configuration(robot: Robot, theta: np.ndarray, env: Environment) -> np.ndarray:
    """The start configuration (n,) [rad] as floats, or :class:`InvalidInputError` saying what is
    wrong: the length, a non-finite entry, a joint outside its limits, or a collision (clearance
    ``<= 0`` under :meth:`Environment.clearance`)."""
    q = np.asarray(theta, dtype=float).reshape(-1)
    if q.shape != (robot.n,):
        raise InvalidInputError(f"start_configuration must have {robot.n} joint values (the robot's n), got {q.size}")
    if not np.all(np.isfinite(q)):
        raise InvalidInputError(f"start_configuration must be finite, got {q.tolist()}")
    out = [i for i in range(robot.n) if robot.limited[i] and not (robot.lower[i] - 1e-9 <= q[i] <= robot.upper[i] + 1e-9)]
    if out:
        i = out[0]
        raise InvalidInputError(
            f"start_configuration joint {i}{robot.joint_name(i)} = {q[i]:.6g} rad is outside its limits "
            f"[{robot.lower[i]:.6g}, {robot.upper[i]:.6g}]"
        )
    c = float(env.clearance(q[None])[0])
    if not c > 0:
        raise InvalidInputError(collision_message("start_configuration", env, q, c))
    return q


def collision_message(what: str, env: Environment, q: np.ndarray, clearance: float) -> str:
    """``what`` is in collision: which link pairs or link-obstacle pairs, by how much (the real
    penetration), and how to allow a pair that may touch."""
    hits = contacts(env, q)
    if not hits:  # only the certified bound is <= 0 (a scene's lower bound): say so
        return f"{what} is not proven collision-free (clearance lower bound {clearance:.6g} <= 0)"
    listed = "; ".join(f"{a} and {b} overlap by {depth:.4g}" for a, b, depth in hits)
    links = set(env.robot.collision_model().link)
    self_pairs = [(a, b) for a, b, _ in hits if a in links and b in links]
    how = ""
    if self_pairs:
        a, b = self_pairs[0]
        how = (f"; if these links may touch (e.g. neighbours in the real arm), allow the pair: "
               f'"allowed_collisions": [["{a}", "{b}"]], or an SRDF <disable_collisions link1="{a}" link2="{b}"/>')
    return f"{what} is in collision: {listed}{how}"


def _plan_surface_then_complete(
    robot: Robot, start: np.ndarray, goal: np.ndarray, env: Environment, options: PlanOptions, theta0: np.ndarray | None, deadline: float
) -> Plan:
    """The surface method (r >= 2: :func:`.redundant.plan_redundant`); for ``method="auto"`` from
    a task point, :func:`.auto.plan_auto` (the complete search, finer grids and the infeasibility
    certificate after ``no_failure_surface``, carrying the surface attempt's figures in
    ``stats.surface``)."""
    if robot.r >= 2:
        return plan_redundant(robot, start, goal, env, options, deadline, theta0)
    if options.method == "auto" and theta0 is None:
        return plan_auto(robot, start, goal, env, options)
    return plan_surface(robot, start, goal, env, options, deadline, theta0)


def recovery_path(plan: Plan, joint: int, at: float | None = None, configuration: np.ndarray | None = None) -> Recovery:
    """The recovery after ``joint`` (0-based) locks at a point of the nominal path, given by ``at``
    (fraction in [0, 1] of its arc length) or by a ``configuration`` on it [rad]: a dense
    collision-free path with that joint constant to a goal configuration (:mod:`.recovery`).
    Raises :class:`InvalidInputError` for a plan that is not guaranteed or a bad joint or point,
    and :class:`SolverFailedError` if a guaranteed plan ever fails to give a proven recovery (a
    bug: the plan's proof covers every failure).

    A service that keeps no state re-plans before every recovery; plans are deterministic, so the
    re-plan (:func:`cached_plan`, usually a cache hit) gives the same path as the plan answer."""
    try:
        if plan.reposition is not None and plan.reposition.applied and plan.reposition.plan is not None:
            on_self_motion, q = split_failure(plan, at, configuration)
            if on_self_motion:
                return recover_on_self_motion(plan, joint, q)
            return recover_on_surface(plan.reposition.plan, joint, configuration=q)
        if plan.complete is not None:
            return recover_complete(plan, joint, at=at, configuration=configuration)
        return recover_on_surface(plan, joint, at=at, configuration=configuration)
    except FtplanError:
        raise
    except (ArithmeticError, IndexError, ValueError, np.linalg.LinAlgError) as exc:
        raise SolverFailedError(
            f"internal error: the recovery of joint {joint} failed ({type(exc).__name__}: {exc})", status="recovery"
        ) from exc


#: one failure of :func:`recovery_paths`: (joint, at) with ``at`` in [0, 1], or (joint, configuration (n,) [rad])
Failure = tuple[int, "float | np.ndarray"]


def recovery_paths(plan: Plan, failures: Sequence[Failure]) -> list[Recovery]:
    """One :class:`Recovery` per failure, in order, on the one plan ``plan`` (a single planning
    pass): each failure is ``(joint, at)`` (``at`` a number, the arc-length fraction) or ``(joint,
    configuration)`` (a point of the nominal path, n values).  Each recovery equals
    :func:`recovery_path` of the same failure.  Raises :class:`InvalidInputError` for a bad failure
    (naming its index) and :class:`SolverFailedError` if a guaranteed plan fails to recover."""
    out: list[Recovery] = []
    for k, failure in enumerate(failures):
        try:
            joint, where = failure
        except (TypeError, ValueError):
            raise InvalidInputError(f"failure {k} must be a (joint, at) or (joint, configuration) pair, got {failure!r}") from None
        if isinstance(joint, bool) or not isinstance(joint, int | np.integer):
            raise InvalidInputError(f"failure {k}: the joint must be an integer, got {joint!r}")
        try:
            if np.ndim(where) == 0:
                out.append(recovery_path(plan, int(joint), at=float(where)))
            else:
                out.append(recovery_path(plan, int(joint), configuration=np.asarray(where, dtype=float)))
        except InvalidInputError as exc:
            raise InvalidInputError(f"failure {k}: {exc.message}") from None
    return out


# ------------------------------------------------------------------------------- the cache
_PLANS: LRU[Hashable, Plan] = LRU(CACHE_SIZE)


def _key(
    robot: Robot, start: np.ndarray | None, goal: np.ndarray, env: Environment, options: PlanOptions, theta0: np.ndarray | None = None
) -> Hashable:
    """The request key: robot, start configuration (when given) or start task point, goal,
    obstacles with the allowed pairs, and options, exactly (bytes of the float arrays)."""
    s = ("configuration", theta0.tobytes()) if theta0 is not None else np.asarray(start, float).tobytes()
    return (robot.key, s, np.asarray(goal, float).tobytes(), env.key(), options)


def _remember(key: Hashable, result: Plan) -> None:
    _PLANS.put(key, result)


def cached_plan(
    robot: Robot,
    start: np.ndarray | None,
    goal: np.ndarray,
    obstacles: Scene | None,
    options: PlanOptions | None = None,
    *,
    start_configuration: np.ndarray | None = None,
    allowed: AllowedPairs | None = None,
    joint_box: tuple[Sequence[float], Sequence[float]] | None = None,
) -> Plan:
    """:func:`plan`, answered from the last :data:`CACHE_SIZE` plans when the same request (robot,
    start or start configuration, goal, obstacles, allowed pairs, options, compared exactly) was
    planned before in this process.  Plans are deterministic, so a hit is the plan a re-plan would
    give (its ``timings_ms`` are the original's); the returned plan is shared: do not mutate it."""
    options = options or PlanOptions()
    try:
        options = _with_box(robot, options, joint_box)
    except InvalidInputError:  # plan() says what is wrong
        return plan(robot, start, goal, obstacles, options, start_configuration=start_configuration, allowed=allowed, joint_box=joint_box)
    theta0 = None if start_configuration is None else np.asarray(start_configuration, dtype=float).reshape(-1)
    # only a request plan() accepts can be in the cache; anything else goes to plan() for its error
    if (start is None) != (theta0 is None) and (theta0 is None or (theta0.shape == (robot.n,) and np.all(np.isfinite(theta0)))):
        hit = _PLANS.get(_key(robot, start, goal, Environment(robot, obstacles, allowed), options, theta0))
        if hit is not None:
            return hit
    return plan(robot, start, goal, obstacles, options, start_configuration=start_configuration, allowed=allowed)


#: plans computed by :func:`plan` in this process (cache hits of :func:`cached_plan` not counted)
_COMPUTED = [0]


def plans_computed() -> int:
    """How many plans :func:`plan` computed in this process (a cache hit of :func:`cached_plan`
    is not one); the service reports the difference per request."""
    return _COMPUTED[0]


def clear_cache() -> None:
    """Forget every cached plan."""
    _PLANS.clear()


def cached_plans() -> int:
    """How many plans :func:`cached_plan` holds (at most :data:`CACHE_SIZE`)."""
    return len(_PLANS)


__all__ = [
    "CACHE_SIZE",
    "DEG",
    "METHODS",
    "STATUSES",
    "STATUS_GUARANTEED",
    "STATUS_NC_FAILED",
    "STATUS_NO_SURFACE",
    "Arc",
    "Environment",
    "Failure",
    "CompleteData",
    "CompleteStats",
    "Diagnosis",
    "DiagnosisStep",
    "FailedJoint",
    "LockReason",
    "Grid",
    "Infeasibility",
    "Method",
    "Pair",
    "Plan",
    "PlanOptions",
    "PlanStats",
    "Recovery",
    "Reposition",
    "Status",
    "Surface",
    "SurfaceStats",
    "Transversal",
    "cached_plan",
    "cached_plans",
    "plans_computed",
    "clear_cache",
    "failure_surface",
    "minimal_windows",
    "necessary_condition",
    "obstacle_free_parts",
    "plan",
    "plan_complete",
    "plan_redundant",
    "recover_complete",
    "recover_on_surface",
    "recovery_path",
    "recovery_paths",
    "check_start_configuration",
]
