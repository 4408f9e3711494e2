"""Failure-tolerant path planning among obstacles for arms with one degree of redundancy.

Two methods, chosen by :attr:`PlanOptions.method`:

- ``"surface"``: 002's pipeline ("A Computational Feasibility Study of Failure-Tolerant Path
  Planning", Sec. III): :mod:`.steps` (manifolds, obstacle-free parts, necessary condition, the
  candidate pairs), :mod:`.surface` (the failure surface, the sufficient condition and its proofs),
  :mod:`.near` (start and goal closer than one step), run in order by :mod:`.pipeline`;
- ``"complete"``: the resolution-complete grid method (:mod:`.complete`, on :mod:`.grid`);
- ``"auto"``: the surface first, the complete search when no surface is found although the
  necessary condition holds (planar three-joint arms).

:func:`plan` dispatches, :func:`recovery_path` recovers from a locked joint (:mod:`.recovery`),
:func:`cached_plan` reuses one of the last plans for the same request.  The data are in
:mod:`.types`.  Angles in radians, lengths in the robot's units.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Hashable

import numpy as np

from ..errors import InvalidInputError, TimeBudgetExceededError
from ..geometry import Obstacles
from ..manifolds import DEG
from ..robots import Robot
from . import complete
from .complete import plan_complete
from .grid import Grid, Transversal
from .pipeline import plan_surface
from .recovery import recover_complete, recover_on_surface
from .steps import Pair, minimal_windows, necessary_condition, obstacle_free_parts
from .surface import failure_surface
from .types import (
    STATUS_GUARANTEED,
    STATUS_NC_FAILED,
    STATUS_NO_SURFACE,
    STATUSES,
    Arc,
    CompleteData,
    CompleteStats,
    Method,
    Plan,
    PlanOptions,
    PlanStats,
    Recovery,
    Status,
    Surface,
    SurfaceStats,
)

METHODS = ("surface", "complete", "auto")
#: plans kept by :func:`cached_plan` (most recently used; a complete plan holds its grid, ~12 MB at 2 degrees)
CACHE_SIZE = 8


def plan(robot: Robot, start: np.ndarray, goal: np.ndarray, obstacles: Obstacles, options: PlanOptions | None = None) -> Plan:
    """A guaranteed failure-tolerant path from the task point ``start`` to ``goal`` (status
    ``guaranteed``), or the reason why not (``necessary_condition_failed``, ``no_failure_surface``),
    by ``options.method``.  Raises :class:`InvalidInputError` for a robot without exactly one degree
    of redundancy, obstacles of the wrong dimension or an unknown method,
    :class:`UnreachableTargetError` for a start or goal outside the workspace and
    :class:`TimeBudgetExceededError` past ``options.time_limit_s``.  The result is deterministic
    (the same request gives the same plan, unless the time budget stops it) and is remembered for
    :func:`cached_plan`."""
    options = options or PlanOptions()
    if robot.r != 1:
        raise InvalidInputError(f"failure-tolerant planning needs one degree of redundancy; this robot has r = {robot.r}")
    if obstacles.dim != robot.dim and len(obstacles):
        raise InvalidInputError(f"obstacles are {obstacles.dim}-D but the robot's workspace is {robot.dim}-D")
    if options.method not in METHODS:
        raise InvalidInputError(f"method must be 'surface', 'complete' or 'auto', got {options.method!r}")
    start = np.asarray(start, float)
    goal = np.asarray(goal, float)
    if options.method == "complete":
        result = plan_complete(robot, start, goal, obstacles, options.resolution_deg, options.time_limit_s, options.step_deg)
    else:
        result = _plan_surface_then_complete(robot, start, goal, obstacles, options)
    _remember(_key(robot, start, goal, obstacles, options), result)
    return result


def _plan_surface_then_complete(robot: Robot, start: np.ndarray, goal: np.ndarray, obstacles: Obstacles, options: PlanOptions) -> Plan:
    """The surface method; for ``method="auto"``, the complete search after ``no_failure_surface``
    (its answer when it is ``guaranteed`` or ``no_failure_surface``, carrying the surface attempt's
    figures in ``stats.surface``)."""
    deadline = time.perf_counter() + options.time_limit_s
    surface_answer = plan_surface(robot, start, goal, obstacles, options, deadline)
    if options.method != "auto" or surface_answer.status != STATUS_NO_SURFACE or not complete.supports(robot):
        return surface_answer
    remaining = deadline - time.perf_counter()
    if remaining <= 0:
        raise TimeBudgetExceededError(
            f"planning ran past its time budget of {options.time_limit_s:g} s before the complete search",
            time_limit_s=options.time_limit_s,
            stats=surface_answer.stats.to_dict(),
            timings_ms=dict(surface_answer.timings_ms),
        )
    cp = plan_complete(robot, start, goal, obstacles, options.resolution_deg, remaining, options.step_deg)
    cp.stats.surface = surface_answer.stats.surface
    if cp.status in (STATUS_GUARANTEED, STATUS_NO_SURFACE):
        return cp
    return surface_answer


def recovery_path(plan: Plan, joint: int, at: float | None = None, configuration: np.ndarray | None = None) -> Recovery:
    """The recovery after ``joint`` (0-based) locks at a point of the nominal path, given by ``at``
    (fraction in [0, 1] of its arc length) or by a ``configuration`` on it [rad]: a dense
    collision-free path with that joint constant to a goal configuration (:mod:`.recovery`).
    Raises :class:`InvalidInputError` for a plan that is not guaranteed or a bad joint or point.

    A service that keeps no state re-plans before every recovery; plans are deterministic, so the
    re-plan (:func:`cached_plan`, usually a cache hit) gives the same path as the plan answer."""
    if plan.complete is not None:
        return recover_complete(plan, joint, at=at, configuration=configuration)
    return recover_on_surface(plan, joint, at=at, configuration=configuration)


# ------------------------------------------------------------------------------- the cache
_CACHE: OrderedDict[Hashable, Plan] = OrderedDict()
_CACHE_LOCK = threading.Lock()


def _key(robot: Robot, start: np.ndarray, goal: np.ndarray, obstacles: Obstacles, options: PlanOptions) -> Hashable:
    """The request key: robot, start, goal, obstacles and options, exactly (bytes of the arrays)."""
    centers = np.asarray(obstacles.centers, float)
    radii = np.asarray(obstacles.radii, float)
    return (robot.key, start.tobytes(), goal.tobytes(), centers.shape, centers.tobytes(), radii.tobytes(), options)


def _remember(key: Hashable, result: Plan) -> None:
    with _CACHE_LOCK:
        _CACHE[key] = result
        _CACHE.move_to_end(key)
        while len(_CACHE) > CACHE_SIZE:
            _CACHE.popitem(last=False)


def cached_plan(
    robot: Robot, start: np.ndarray, goal: np.ndarray, obstacles: Obstacles, options: PlanOptions | None = None
) -> Plan:
    """:func:`plan`, answered from the last :data:`CACHE_SIZE` plans when the same request (robot,
    start, goal, obstacles, options, compared exactly) was planned before in this process.  Plans
    are deterministic, so a hit is the plan a re-plan would give (its ``timings_ms`` are the
    original's); the returned plan is shared: do not mutate it."""
    options = options or PlanOptions()
    key = _key(robot, np.asarray(start, float), np.asarray(goal, float), obstacles, options)
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None:
            _CACHE.move_to_end(key)
            return hit
    return plan(robot, start, goal, obstacles, options)


def clear_cache() -> None:
    """Forget every cached plan."""
    with _CACHE_LOCK:
        _CACHE.clear()


__all__ = [
    "CACHE_SIZE",
    "DEG",
    "METHODS",
    "STATUSES",
    "STATUS_GUARANTEED",
    "STATUS_NC_FAILED",
    "STATUS_NO_SURFACE",
    "Arc",
    "CompleteData",
    "CompleteStats",
    "Grid",
    "Method",
    "Pair",
    "Plan",
    "PlanOptions",
    "PlanStats",
    "Recovery",
    "Status",
    "Surface",
    "SurfaceStats",
    "Transversal",
    "cached_plan",
    "clear_cache",
    "failure_surface",
    "minimal_windows",
    "necessary_condition",
    "obstacle_free_parts",
    "plan",
    "plan_complete",
    "recover_complete",
    "recover_on_surface",
    "recovery_path",
]
