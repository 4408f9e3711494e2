"""``method="auto"``: the surface method, then the complete search, finer grids and the
infeasibility certificate, cheapest first, within one time budget (planar three-joint arms among
discs; other robots get the surface method's answer).

Order
-----
1. The surface method of [ft-path-planning] ("A Computational Feasibility Study of Failure-Tolerant Path
   Planning") with at most :data:`SURFACE_SHARE` of the budget when a complete search can follow
   (its answer when it is ``guaranteed`` or ``necessary_condition_failed``; on the [ft-path-planning] scenarios
   all but one of its guarantees take less than 3 s on a loaded machine).
2. The complete method (:mod:`.complete`) at ``options.resolution_deg``.
3. :data:`STEPS`: the complete method on finer grids and the infeasibility certificate
   (:mod:`.infeasible`), each only when its predicted time (the first complete run's, scaled by
   the number of cells, and by :data:`CERTIFICATE_COST` for the certificate) fits the remaining
   budget (a step that does not fit is left out and a cheaper later one may still run), and the
   complete method only when the grid can see the start and goal points at all: link 3's smallest
   margin must be below their clearance (every configuration of M_s or M_g has the tool point's
   clearance, so a coarser grid has no free cell on that manifold).

The first ``guaranteed`` answer is returned with its proof (unchanged: each step proves its own
plan); a certificate gives ``no_failure_surface`` with ``stats.infeasibility`` and a reason starting
"proven infeasible".  Otherwise the answer is the finest complete method's ``no_failure_surface``
with what kept it undecided: the margin (a task point closer to an obstacle than the finest grid's
margin), the resolution, or the budget.  Angles in radians, lengths in the robot's units.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ftplan.solver.errors import TimeBudgetExceededError
from ftplan.solver.planning import complete
from ftplan.solver.planning.common import Environment
from ftplan.solver.planning.diagnosis import complete_diagnosis, with_diagnosis
from ftplan.solver.planning.grid import link_margins, make_grid
from ftplan.solver.planning.infeasible import certify_infeasible
from ftplan.solver.planning.pipeline import plan_surface
from ftplan.solver.planning.types import STATUS_GUARANTEED, STATUS_NO_SURFACE, Plan, PlanOptions, SurfaceStats
from ftplan.solver.robots import Robot

#: share of the budget the surface method may use when a complete search can follow
SURFACE_SHARE = 0.4
#: the steps after the first complete search: (kind, grid as a factor of ``options.resolution_deg``),
#: finer complete searches first (they may guarantee), certificates between (they may prove infeasibility)
STEPS = (("complete", 0.75), ("certificate", 1.0), ("complete", 0.625), ("certificate", 0.75), ("certificate", 0.625))
#: the finest grid the complete method builds [deg]
MIN_RESOLUTION_DEG = 0.25
#: predicted time of the certificate as a share of the complete method's on the same grid (measured
#: on the [ft-path-planning] scenarios: 0.5 to 1.5; the certificate stops itself at the deadline when it runs longer)
CERTIFICATE_COST = 1.0


def _tip_clearance(env: Environment, x: np.ndarray) -> float:
    """Clearance [length] of the tool point at task point x (planar, discs; link 3's radius
    included): an upper bound on the clearance of every configuration with that tool point."""
    discs = env.discs()
    if discs is None or not len(discs):
        return math.inf
    rho = env.robot.segment_radii()
    r3 = 0.0 if rho is None else float(np.asarray(rho)[-1])
    return float(np.min(np.linalg.norm(discs.centers - x[None], axis=1) - discs.radii) - r3)


def _cells(robot: Robot, resolution_deg: float) -> int:
    return math.prod(make_grid(robot, resolution_deg).N)


@dataclasses.dataclass
class _SurfaceAttempt:
    """Step 1 when the complete search follows: the surface method's ``no_failure_surface`` answer,
    or its stop at its share of the budget, and its statistics."""

    answer: Plan | None = None
    stop: TimeBudgetExceededError | None = None
    stats: SurfaceStats | None = None


def _surface_first(
    robot: Robot, start: np.ndarray, goal: np.ndarray, env: Environment, options: PlanOptions, t0: float
) -> Plan | _SurfaceAttempt:
    """Step 1: the surface method with :data:`SURFACE_SHARE` of the budget; its answer when it is
    final (``guaranteed`` or ``necessary_condition_failed``), else what the complete search goes on
    from.  A stop before the necessary condition held is raised."""
    try:
        answer = plan_surface(robot, start, goal, env, options, t0 + SURFACE_SHARE * options.time_limit_s)
    except TimeBudgetExceededError as exc:
        stats = exc.data.get("stats")
        surface_stats = SurfaceStats.from_dict(stats) if isinstance(stats, dict) else None
        # stopped in the pair search (the necessary condition holds), or before the necessary
        # condition was decided (no figures): the complete search decides on its own
        if surface_stats is not None and not surface_stats.nc_holds:
            raise
        return _SurfaceAttempt(stop=exc, stats=surface_stats)
    if answer.status != STATUS_NO_SURFACE:
        return answer
    return _SurfaceAttempt(answer=answer, stats=answer.stats.surface)


@dataclasses.dataclass
class _CompleteSearch:
    """Steps 2 and 3: the complete searches and certificates after the surface attempt ``surface``,
    within the budget's ``deadline`` (``time.perf_counter()`` seconds)."""

    robot: Robot
    start: np.ndarray
    goal: np.ndarray
    env: Environment
    options: PlanOptions
    deadline: float
    surface: _SurfaceAttempt

    def remaining(self) -> float:
        return self.deadline - time.perf_counter()

    def run_complete(self, res: float) -> Plan:
        """The complete method on the grid of ``res`` degrees, with the rest of the budget."""
        cp = complete.plan_complete(self.robot, self.start, self.goal, self.env, res, self.remaining(), self.options.step_deg)
        cp.stats.surface = self.surface.stats
        return cp

    def proven(self, cp: Plan, res: float) -> Plan | None:
        """The complete answer ``cp`` proven infeasible by the certificate on the grid of ``res`` degrees, or None."""
        cert = certify_infeasible(self.robot, self.start, self.goal, self.env, res, self.deadline)
        if cert is None:
            return None
        cp.stats.infeasibility = cert
        return self.diagnosed(dataclasses.replace(cp, reason=cert.reason))

    def diagnosed(self, cp: Plan) -> Plan:
        # the complete answer's diagnosis, with the surface attempt's start, obstacles and rejection
        answer = self.surface.answer
        d = complete_diagnosis(self.robot, self.start, self.goal, self.env, self.options, cp.status, answer.diagnosis if answer else None)
        return dataclasses.replace(cp, diagnosis=d, reason=with_diagnosis(cp.reason, d))

    def finer(self, best: Plan, res: float, cost: float, seen: float) -> Plan:
        """Step 3 after the first complete search ``best`` (on the grid of ``res`` degrees, ``cost``
        seconds): the :data:`STEPS` that fit the remaining budget and can see the task points (``seen``:
        their clearance), until one guarantees or proves infeasibility; else the finest complete
        method's answer with what kept it undecided."""
        robot = self.robot
        skipped = False  # a step left out because its predicted time did not fit
        for kind, factor in STEPS:
            r = res * factor
            if r < MIN_RESOLUTION_DEG or _cells(robot, r) > complete.MAX_CELLS:
                continue
            predicted = (1.0 if kind == "complete" else CERTIFICATE_COST) * cost * _cells(robot, r) / _cells(robot, res)
            # a grid whose margin hides the start or goal point cannot guarantee: only a certificate may decide there
            if kind == "complete" and float(np.min(link_margins(robot, make_grid(robot, r))[2])) >= seen:
                continue
            if predicted > self.remaining():
                skipped = True
                continue
            try:
                if kind == "complete":
                    cp = self.run_complete(r)
                    if cp.status == STATUS_GUARANTEED:
                        return cp
                    if cp.status == STATUS_NO_SURFACE:
                        best = cp
                else:
                    certified = self.proven(best, r)
                    if certified is not None:
                        return certified
            except TimeBudgetExceededError:
                skipped = True
                break
        stop = "budget" if skipped else ""
        return self.diagnosed(dataclasses.replace(best, reason=best.reason + "; " + _undecided(robot, best, seen, stop, self.surface.stop)))


def plan_auto(robot: Robot, start: np.ndarray, goal: np.ndarray, env: Environment, options: PlanOptions) -> Plan:
    """The answer of ``method="auto"`` from the task point ``start`` (module docstring).  Raises
    :class:`TimeBudgetExceededError` when the budget ends before any answer (the surface method
    before its necessary condition, or the first complete search)."""
    t0 = time.perf_counter()
    deadline = t0 + options.time_limit_s
    if not complete.supports(robot, env):
        return plan_surface(robot, start, goal, env, options, deadline)
    surface = _surface_first(robot, start, goal, env, options, t0)
    if isinstance(surface, Plan):
        return surface
    search = _CompleteSearch(robot, start, goal, env, options, deadline, surface)
    if search.remaining() <= 0:
        raise TimeBudgetExceededError(
            f"planning ran past its time budget of {options.time_limit_s:g} s before the complete search",
            time_limit_s=options.time_limit_s,
            stats=surface.stats.to_dict() if surface.stats is not None else {},
        )
    # step 2: the complete method at options.resolution_deg
    res = float(options.resolution_deg)
    tc = time.perf_counter()
    best = search.run_complete(res)
    cost = time.perf_counter() - tc
    if best.status == STATUS_GUARANTEED:
        return best
    if best.status != STATUS_NO_SURFACE:  # the complete method's sampled free check saw no free configuration
        if surface.answer is not None:
            return surface.answer
        raise surface.stop if surface.stop is not None else TimeBudgetExceededError("planning ran past its time budget")
    seen = min(_tip_clearance(env, start), _tip_clearance(env, goal))
    return search.finer(best, res, cost, seen)


def _undecided(robot: Robot, best: Plan, seen: float, stop: str, surface_stop: TimeBudgetExceededError | None) -> str:
    """Why the answer stays open: the margin, the resolution or the budget (module docstring)."""
    res = best.stats.complete.resolution_deg if best.stats.complete is not None else math.nan
    m3 = link_margins(robot, make_grid(robot, res))[2]
    parts = []
    if surface_stop is not None:
        parts.append("the surface search stopped at its share of the time budget")
    if seen <= float(np.min(m3)):
        parts.append(
            f"undecided (margin): the start or goal point is {seen:.3g} from an obstacle, within the {res:g} degree grid's "
            f"margin ({float(np.min(m3)):.3g} to {float(np.max(m3)):.3g}), so no cell on its self-motion manifold is proven free"
        )
    elif stop == "budget":
        parts.append("undecided (budget): finer grids or infeasibility certificates did not fit the time budget")
    else:
        parts.append("undecided (resolution): not proven infeasible either; a finer grid may decide it")
    return "; ".join(parts)
