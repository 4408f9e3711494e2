"""One study scenario through the planner: the row of the path-planning paper's figures it yields (see :func:`run_scenario`).

:func:`run_chunk` is the unit of work of the parallel runners (:mod:`ftplan.study.runner`):
picklable arguments in, rows (plain dicts, columns :data:`ftplan.study.rows.COLUMNS`) out.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ftplan.solver import planning
from ftplan.solver.errors import FtplanError, TimeBudgetExceededError
from ftplan.solver.robots import Robot
from ftplan.study.rows import COLUMN_NAMES, STATUS_ERROR, STATUS_TIME_BUDGET
from ftplan.study.scenarios import Scenario, scenario, study_robot


@dataclass(frozen=True)
class StudyOptions:
    """Planner settings of a study (those of :class:`ftplan.solver.planning.PlanOptions` it varies)."""

    step_deg: float = 2.0
    time_limit_s: float = 10.0
    max_pairs: int = 50
    #: the planner's method: "surface" is the path-planning paper's algorithm (what the study reproduces); planners that
    #: offer more (e.g. "auto": a complete search where no surface is found) can be studied with it
    method: str = "surface"

    def plan_options(self) -> planning.PlanOptions:
        kw: dict[str, Any] = dict(step_deg=self.step_deg, time_limit_s=self.time_limit_s, max_pairs=self.max_pairs)
        if "method" in {f.name for f in fields(planning.PlanOptions)}:
            kw["method"] = self.method
        elif self.method != "surface":
            raise ValueError(f"this planner has only the surface method, not {self.method!r}")
        return planning.PlanOptions(**kw)


def run_scenario(sc: Scenario, robot: Robot, joints: str, options: StudyOptions) -> dict:
    """Run one scenario through :func:`ftplan.solver.planning.plan`; never raises for a planner failure.

    The row: the scenario (id, start, goal); ``status`` (the plan's, or ``time_budget`` /
    ``error`` with the exception's ``message``); the plan's ``timings_ms`` per step and the wall
    time of the call; from ``Plan.stats`` the manifold lengths, obstacle-free fractions (by sample
    count), the fraction of M_s samples meeting the necessary condition (of all M_s samples),
    gamma_g and window lengths, straight path share, paths and pairs tried, surfaces rejected by
    the sound check that a point-sampled check would have accepted, and the rejection reasons;
    ``cpu_ms`` the CPU time of the calling thread (unlike wall times, not inflated by other load);
    ``nc_satisfied`` (the plan's status, or for a stopped plan whether its partial
    :class:`~ftplan.solver.planning.PlanStats` meet the necessary condition), ``nc_arcs`` and
    ``gamma_g_nc_length_deg`` (first NC pair in scan order) from :class:`~ftplan.solver.planning.SurfaceStats`;
    ``proven_infeasible``: the plan carries a proof that no failure-tolerant path exists
    (``stats.infeasibility``, method "auto"; None for a stopped plan); ``message`` for a
    ``no_failure_surface`` plan: its reason (what kept it undecided, or the infeasibility proof).
    ``nc_satisfied`` stays the path-planning paper's eq. (6): a proven-infeasible case meets it."""
    row = _scenario_row(sc, joints, options)
    t0, c0 = time.perf_counter(), time.thread_time()
    exc: Exception | None
    try:
        p = planning.plan(robot, sc.start, sc.goal, sc.obstacles, options.plan_options())
        exc = None
    except TimeBudgetExceededError as e:
        p, exc, row["status"] = None, e, STATUS_TIME_BUDGET
    except Exception as e:  # noqa: BLE001 - a scenario must never kill the run
        p, exc, row["status"] = None, e, STATUS_ERROR
    row["wall_ms"] = (time.perf_counter() - t0) * 1e3
    row["cpu_ms"] = (time.thread_time() - c0) * 1e3
    row["nc_arcs"] = 0
    row["gamma_g_nc_length_deg"] = math.nan
    if p is None:
        _fill_stopped(row, exc)
        return row
    _fill_from_plan(row, p)
    return row


def _scenario_row(sc: Scenario, joints: str, options: StudyOptions) -> dict:
    """A row of every column, None but the scenario's own (id, start, goal, joints, method)."""
    row: dict = {c: None for c in COLUMN_NAMES}
    row.update(
        id=sc.id,
        count=sc.count,
        index=sc.index,
        seed=sc.seed,
        joints=joints,
        start_x=float(sc.start[0]),
        goal_x=float(sc.goal[0]),
        goal_y=float(sc.goal[1]),
        goal_distance=float(np.linalg.norm(sc.goal - sc.start)),
        message="",
        method=options.method,
    )
    return row


def _fill_stopped(row: dict, exc: Exception | None) -> None:
    """The row of a plan that raised ``exc``: its message, whether the NC holds (a stopped plan: by its
    partial stats, which fill the figures they hold)."""
    msg = exc.message if isinstance(exc, FtplanError) else f"{type(exc).__name__}: {exc}"
    row["message"] = msg.replace("\n", " ")[:500]
    row["nc_satisfied"] = True if row["status"] == STATUS_TIME_BUDGET else None
    data = getattr(exc, "data", None) or {}
    if isinstance(data.get("stats"), dict):  # the planner attaches its partial stats to a stop
        try:
            partial = planning.SurfaceStats.from_dict(data["stats"])
            _fill_from_stats(row, planning.PlanStats("surface", surface=partial), data.get("timings_ms") or {})
            if row["nc_satisfied"] is None:
                row["nc_satisfied"] = partial.nc_holds
        except Exception:  # noqa: BLE001 - partial stats are a bonus
            pass


def _fill_from_plan(row: dict, p: planning.Plan) -> None:
    """The row of a plan: its status, NC, stats and path figures, and the message of a plan without a
    surface or failing the NC (a plan whose stats cannot be read: an error row)."""
    try:
        row["status"] = p.status
        row["nc_satisfied"] = p.status != planning.STATUS_NC_FAILED
        row["proven_infeasible"] = p.stats.infeasibility is not None
        if p.status == planning.STATUS_NO_SURFACE:
            row["message"] = p.reason.replace("\n", " ")[:500]
        _fill_from_stats(row, p.stats, p.timings_ms)
        guaranteed = p.status == planning.STATUS_GUARANTEED
        st = p.stats.surface if p.stats.method == "surface" else None
        row["gamma_g_length_deg"] = float(st.gamma_g_length_deg) if guaranteed and st is not None else math.nan
        row["window_length_deg"] = float(st.window_length_deg) if guaranteed and st is not None else math.nan
        share = None if st is None else st.straight_path_share
        row["straight_path_share"] = math.nan if share is None or not guaranteed else float(share)
    except Exception as e:  # noqa: BLE001 - a plan whose stats this study cannot read is an error row
        row["status"], row["message"] = STATUS_ERROR, f"reading the plan's stats: {type(e).__name__}: {e}"[:500]
        return
    if p.status == planning.STATUS_NC_FAILED:
        if row["Ms_free_fraction"] == 0:
            row["message"] = "no collision-free start configuration"
        elif row["Mg_free_fraction"] == 0:
            row["message"] = "no collision-free goal configuration"
        else:
            row["message"] = "necessary condition (eq. 6) fails"


def _fill_from_stats(row: dict, stats: planning.PlanStats, timings: dict) -> None:
    """The row's step timings and manifold/NC/search figures from a plan's
    :class:`~ftplan.solver.planning.PlanStats` and ``timings_ms``.  A plan from the complete method
    is read from the surface attempt's figures (``stats.surface``, after the planner's "auto"
    method); without them those columns stay empty."""
    st = stats.surface
    row["method"] = str(stats.method)
    for step in ("manifolds", "obstacle_free", "necessary", "sufficient", "total"):
        row[f"t_{step}_ms"] = float(timings.get(step, math.nan))
    if st is None:  # figures of the surface pipeline: none
        for col in ("Ms_length_deg", "Mg_length_deg", "Ms_free_fraction", "Mg_free_fraction", "Ms_nc_fraction"):
            row[col] = math.nan
        for col in ("Ms_samples", "paths_tried", "pairs_tried", "rejected_by_sound_check"):
            row[col] = None
        row["rejections"] = json.dumps({}, sort_keys=True)
        return
    row["Ms_length_deg"] = float(st.Ms_length_deg)
    row["Mg_length_deg"] = float(st.Mg_length_deg)
    row["Ms_samples"] = int(st.Ms_samples)
    row["Ms_free_fraction"] = float(st.Ms_obstacle_free_fraction)
    row["Mg_free_fraction"] = float(st.Mg_obstacle_free_fraction)
    row["Ms_nc_fraction"] = float(st.Ms_nc_fraction)
    row["nc_arcs"] = int(st.nc_arcs)
    has_nc = (row["nc_arcs"] or 0) > 0 or (row["Ms_nc_fraction"] or 0) > 0
    row["gamma_g_nc_length_deg"] = float(st.gamma_g_nc_length_deg) if has_nc else math.nan
    row["paths_tried"] = int(st.paths_tried)
    row["pairs_tried"] = int(st.pairs_tried)
    row["rejected_by_sound_check"] = int(st.rejected_by_sound_check)
    row["rejections"] = json.dumps(st.rejections, sort_keys=True)


def run_chunk(keys: Sequence[tuple[int, int]], seed: int, joints: str, options: dict) -> list[dict]:
    """Rows of the scenarios ``keys`` (in that order); the unit of work of the parallel runners."""
    robot = study_robot(joints)
    opts = StudyOptions(**options)
    return [run_scenario(scenario(seed, c, i), robot, joints, opts) for c, i in keys]
