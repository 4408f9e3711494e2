"""The surface method of [ft-path-planning] ("A Computational Feasibility Study of Failure-Tolerant Path
Planning", Sec. III-B) as a pipeline of named steps:

manifolds (:func:`ftplan.solver.planning.steps.manifolds`) -> obstacle-free parts
(:func:`~ftplan.solver.planning.steps.obstacle_free_parts`) -> necessary condition
(:func:`~ftplan.solver.planning.steps.necessary_condition`, eq. (6)) -> sufficient condition
(:func:`~ftplan.solver.planning.surface.sufficient_condition`, eq. (7)).

When the start and the goal are closer than one step, the path-planning paper's fan degenerates (crossing nodes
coincide); the trivial plan of :mod:`ftplan.solver.planning.near` comes first there (a chord from
a start configuration to its projection onto the goal manifold, proven by its locked-joint
corrections).  The surface search rejects degenerate windows (shorter than
:data:`ftplan.solver.planning.surface.MIN_WINDOW_RAD`, or without a node on some failure
hyperplane), so such a case ends "not guaranteed" when the trivial plan is not proven.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator

import numpy as np

from ftplan.solver.deadline import time_budget
from ftplan.solver.errors import TimeBudgetExceededError
from ftplan.solver.manifolds.types import SelfMotion
from ftplan.solver.planning import joint_box, near
from ftplan.solver.planning.common import Environment
from ftplan.solver.planning.diagnosis import necessary_diagnosis, no_free_diagnosis, surface_diagnosis, with_diagnosis
from ftplan.solver.planning.steps import (
    PairList,
    candidate_pairs,
    given_start_reason,
    manifold,
    manifolds,
    nc_figures,
    necessary_condition,
    obstacle_free_parts,
)
from ftplan.solver.planning.surface import REJECT_START, SurfaceFound, sufficient_condition
from ftplan.solver.planning.types import (
    STATUS_GUARANTEED,
    STATUS_NC_FAILED,
    STATUS_NO_SURFACE,
    Arc,
    Diagnosis,
    Plan,
    PlanOptions,
    PlanStats,
    Status,
    Surface,
    SurfaceStats,
)
from ftplan.solver.robots import Robot

STEPS = ("manifolds", "obstacle_free", "necessary", "sufficient", "total")


class Clock:
    """Step timings [ms] since the start of the plan."""

    def __init__(self) -> None:
        self.t0 = self.last = time.perf_counter()
        self.ms: dict[str, float] = dict.fromkeys(STEPS, 0.0)

    def lap(self, step: str) -> None:
        now = time.perf_counter()
        self.ms[step] = (now - self.last) * 1e3
        self.last = now
        self.ms["total"] = (now - self.t0) * 1e3

    def attach_to(self, exc: TimeBudgetExceededError, stats: SurfaceStats | None = None, *, replace: bool = False) -> None:
        """Give an exceeded budget's error the partial ``timings_ms`` (and ``stats``) as they stand.
        ``replace``: these figures win over any the error carries (a step that counts more than the
        scope it ran in); else figures already there stay."""
        self.ms["total"] = (time.perf_counter() - self.t0) * 1e3
        data: dict[str, object] = {"timings_ms": dict(self.ms)}
        if stats is not None:
            data["stats"] = stats.to_dict()
        for key, value in data.items():
            if replace or key not in exc.data:
                exc.data[key] = value


def manifold_stats(ms: SelfMotion, mg: SelfMotion) -> SurfaceStats:
    """The statistics' manifold figures: lengths [deg] and the number of M_s samples."""
    return SurfaceStats(
        Ms_length_deg=ms.total_length_deg,
        Mg_length_deg=mg.total_length_deg,
        Ms_samples=int(sum(len(c.samples) for c in ms.components)),
    )


def plan_result(
    robot: Robot,
    goal: np.ndarray,
    env: Environment,
    options: PlanOptions,
    status: Status,
    reason: str,
    stats: SurfaceStats,
    clock: Clock,
    found: SurfaceFound | None = None,
    diagnosis: Diagnosis | None = None,
) -> Plan:
    """The plan of a finished pipeline (``found``: the surface of a guaranteed plan; ``diagnosis``:
    why a plan is not guaranteed, its clause appended to ``reason``)."""
    clock.lap("sufficient")
    pstats = PlanStats("surface", surface=stats)
    if found is None:
        empty = np.zeros((0, robot.n))
        if diagnosis is not None:
            reason = with_diagnosis(reason, diagnosis)
        return Plan(
            status, reason, None, None, empty, empty.copy(), None, None, pstats, clock.ms, robot, goal, env, options, diagnosis=diagnosis
        )
    surface: Surface = found.surface
    theta_s = found.theta_s
    V = surface.vertices
    path = V[surface.nominal]
    box = np.stack([np.minimum(V.min(axis=(0, 1)), theta_s), np.maximum(V.max(axis=(0, 1)), theta_s)], axis=1)
    stats.straight_path_share = float(surface.straight.mean())
    stats.gamma_g_length_deg = found.arc.lap_length_deg(closing=False)
    stats.window_length_deg = found.window_length_deg
    return Plan(
        status, reason, theta_s.copy(), path[-1].copy(), path, surface.nodes, box, surface, pstats, clock.ms, robot, goal, env, options
    )


def plan_surface(
    robot: Robot,
    start: np.ndarray,
    goal: np.ndarray,
    env: Environment,
    options: PlanOptions,
    deadline: float,
    start_configuration: np.ndarray | None = None,
) -> Plan:
    """The surface method: a guaranteed plan (status ``guaranteed``, with its surface), or
    ``necessary_condition_failed`` / ``no_failure_surface`` with the reason.  With a
    ``start_configuration`` (validated, collision-free; ``start`` is its task point) M_s holds
    that configuration only: the plan starts there and the necessary condition is checked for it
    alone (the statistics count it as one M_s sample of length 0).  Raises
    :class:`UnreachableTargetError` for a start or goal outside the workspace and
    :class:`TimeBudgetExceededError` (carrying the partial ``stats`` and ``timings_ms``) past
    ``deadline`` (``time.perf_counter()`` seconds; checked in every phase, :mod:`ftplan.solver.deadline`)."""
    clock = Clock()
    with planning_budget(options, deadline, clock):
        return _plan_surface(robot, start, goal, env, options, deadline, start_configuration, clock)


@contextlib.contextmanager
def planning_budget(options: PlanOptions, deadline: float, clock: Clock, stats: SurfaceStats | None = None) -> Iterator[None]:
    """A plan's time-budget scope (:func:`~ftplan.solver.deadline.time_budget` of its limit and
    ``deadline``): a :class:`TimeBudgetExceededError` leaving it carries the partial ``timings_ms``
    (and ``stats``, when given)."""
    try:
        with time_budget(options.time_limit_s, deadline=deadline):
            yield
    except TimeBudgetExceededError as exc:
        clock.attach_to(exc, stats)
        raise


#: a finished answer without a surface: (status, reason, diagnosis)
Verdict = tuple[Status, str, Diagnosis]


def _necessary_failure(
    robot: Robot,
    env: Environment,
    ms: SelfMotion | None,
    mg: SelfMotion,
    starts: np.ndarray,
    arcs: list[Arc],
    nc: np.ndarray,
    start_configuration: np.ndarray | None,
) -> Verdict | None:
    """Steps 2 and 3 (obstacle-free parts, necessary condition) failed: no collision-free start
    configuration (or the given one in collision), no collision-free part of M_g, or no start
    configuration meeting eq. (6); the answer with its diagnosis, or None when the condition holds."""
    if not len(starts):
        given = start_configuration is not None
        S_all = np.asarray(start_configuration, float)[None] if ms is None else np.concatenate([c.samples for c in ms.components])
        why = "the given start configuration is in collision" if given else "no collision-free configuration on the start self-motion manifold"
        return STATUS_NC_FAILED, why, no_free_diagnosis(env, S_all)
    if not arcs:
        d = no_free_diagnosis(env, np.concatenate([c.samples for c in mg.components]), starts[0].copy() if len(starts) == 1 else None)
        return STATUS_NC_FAILED, "no collision-free configuration on the goal self-motion manifold", d
    if not nc.any() and start_configuration is not None:
        return STATUS_NC_FAILED, given_start_reason(robot, starts[0], arcs), necessary_diagnosis(robot, starts, arcs, mg, env)
    if not nc.any():
        return (
            STATUS_NC_FAILED,
            "no collision-free start configuration has every failure hyperplane meeting a collision-free "
            "part of the goal self-motion manifold ([ft-path-planning], eq. (6))",
            necessary_diagnosis(robot, starts, arcs, mg, env),
        )
    return None


def _near_plan(
    robot: Robot,
    start: np.ndarray,
    goal: np.ndarray,
    starts: np.ndarray,
    nc: np.ndarray,
    arcs: list[Arc],
    mg: SelfMotion,
    env: Environment,
    options: PlanOptions,
    stats: SurfaceStats,
) -> tuple[SurfaceFound, str] | None:
    """The trivial plan of :mod:`ftplan.solver.planning.near` when the start and the goal are closer
    than one step: (its surface, the reason), its figures copied into ``stats``; or None (a trivial
    attempt that fails leaves the surface search's figures as they were)."""
    if not near.may_apply(robot, start, goal, options.step_deg):
        return None
    trial = SurfaceStats()
    found, reason = near.trivial_plan(robot, starts[nc.any(axis=1)], arcs, mg, env, options, trial)
    if found is None:
        return None
    stats.pairs_tried, stats.paths_tried, stats.rejections = trial.pairs_tried, trial.paths_tried, trial.rejections
    return found, reason


def _inside_constraints(robot: Robot, box: joint_box.Box, starts: np.ndarray, nc: np.ndarray, stats: SurfaceStats) -> np.ndarray:
    """With joint constraints ``box``: the necessary condition's table ``nc`` restricted to the start
    configurations inside them (the nominal path starts at theta_s), ``stats.box_violation`` saying
    why when none is left."""
    inb = joint_box.inside(robot, box, starts)
    if not inb.any():
        stats.box_violation = (f"none of the {len(starts)} collision-free start configurations is inside them (the first: "
                               f"{joint_box.start_reason(robot, box, starts[0])})")
    elif not (inb & nc.any(axis=1)).any():
        stats.box_violation = (f"none of the {int(inb.sum())} collision-free start configurations inside them meets the "
                               "necessary condition ([ft-path-planning], eq. (6))")
    return nc & inb[:, None]


def _sufficient(
    robot: Robot,
    starts: np.ndarray,
    arcs: list[Arc],
    pairs: PairList,
    xp: np.ndarray,
    env: Environment,
    options: PlanOptions,
    stats: SurfaceStats,
    deadline: float,
    clock: Clock,
) -> SurfaceFound | None:
    """Step 4 (sufficient condition, eq. (7)): the pair search; a :class:`TimeBudgetExceededError`
    leaving it carries the partial ``stats`` and ``timings_ms``."""
    try:
        return sufficient_condition(robot, starts, arcs, pairs, xp, env, options, stats, deadline)
    except TimeBudgetExceededError as exc:
        clock.attach_to(exc, stats, replace=True)
        raise


def _plan_surface(
    robot: Robot,
    start: np.ndarray,
    goal: np.ndarray,
    env: Environment,
    options: PlanOptions,
    deadline: float,
    start_configuration: np.ndarray | None,
    clock: Clock,
) -> Plan:
    ms: SelfMotion | None = None
    if start_configuration is None:
        ms, mg = manifolds(robot, start, goal, options.step_deg)
    else:
        mg = manifold(robot, goal, "goal", options.step_deg)
    clock.lap("manifolds")
    parts = obstacle_free_parts(robot, ms, mg, env, start_configuration)
    clock.lap("obstacle_free")
    stats = manifold_stats(ms, mg) if ms is not None else SurfaceStats(Mg_length_deg=mg.total_length_deg, Ms_samples=1)
    stats.Ms_obstacle_free_fraction = parts.ms_free_fraction
    stats.Mg_obstacle_free_fraction = parts.mg_free_fraction
    starts, arcs = parts.starts, parts.arcs
    if len(starts) and arcs:
        nc = necessary_condition(robot, starts, arcs)
    else:
        nc = np.zeros((len(starts), len(arcs)), bool)
    clock.lap("necessary")
    fig = nc_figures(nc, arcs, stats.Ms_samples)
    stats.Ms_nc_fraction, stats.nc_arcs, stats.gamma_g_nc_length_deg = fig.ms_nc_fraction, fig.nc_arcs, fig.gamma_g_nc_length_deg

    def finish(status: Status, reason: str, found: SurfaceFound | None = None, diagnosis: Diagnosis | None = None) -> Plan:
        return plan_result(robot, goal, env, options, status, reason, stats, clock, found, diagnosis)

    failed = _necessary_failure(robot, env, ms, mg, starts, arcs, nc, start_configuration)
    if failed is not None:
        return finish(failed[0], failed[1], diagnosis=failed[2])
    trivial = _near_plan(robot, start, goal, starts, nc, arcs, mg, env, options, stats)
    if trivial is not None:
        return finish(STATUS_GUARANTEED, trivial[1], trivial[0])
    box = options.joint_constraints
    if box is not None:
        nc = _inside_constraints(robot, box, starts, nc, stats)
    pairs = candidate_pairs(robot, starts, arcs, nc)
    found = _sufficient(robot, starts, arcs, pairs, mg.xp, env, options, stats, deadline, clock)
    if found is not None:
        return finish(
            STATUS_GUARANTEED,
            f"failure surface found: {len(found.surface.nodes)} monotonic paths from the start configuration to the goal "
            "segment, proven collision-free",
            found,
        )
    if box is not None and not len(pairs):
        # no start configuration inside the joint constraints to try: that is the whole reason
        return finish(STATUS_NO_SURFACE, joint_box.reason(stats.box_violation, ""), diagnosis=Diagnosis("sufficient", rejection=REJECT_START))
    return finish(
        STATUS_NO_SURFACE,
        f"the necessary condition holds but none of the {stats.pairs_tried} (start, goal segment) pairs tried "
        f"(of {len(pairs)} candidates) gives a collision-free monotonic failure surface",
        diagnosis=surface_diagnosis(robot, starts, arcs, pairs, mg.xp, env, options),
    )
