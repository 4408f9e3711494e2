"""One study scenario through the planner: the row of 002's figures it yields (see :func:`run_scenario`).

:func:`run_chunk` is the unit of work of the parallel runners (:mod:`ftplan.service.study_cli`):
picklable arguments in, rows (plain dicts, columns :data:`ftplan.solver.study.rows.COLUMNS`) out.
"""

from __future__ import annotations

import contextlib
import json
import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .. import planning
from ..errors import FtplanError, TimeBudgetExceededError
from ..robots import Robot
from .rows import COLUMN_NAMES, STATUS_ERROR, STATUS_TIME_BUDGET
from .scenarios import Scenario, scenario, study_robot


@dataclass(frozen=True)
class StudyOptions:
    """Planner settings of a study (those of :class:`ftplan.solver.planning.PlanOptions` it varies)."""

    step_deg: float = 2.0
    time_limit_s: float = 10.0
    max_pairs: int = 50
    #: the planner's method: "surface" is 002's algorithm (what the study reproduces); planners that
    #: offer more (e.g. "auto": a complete search where no surface is found) can be studied with it
    method: str = "surface"

    def plan_options(self) -> planning.PlanOptions:
        kw: dict[str, Any] = dict(step_deg=self.step_deg, time_limit_s=self.time_limit_s, max_pairs=self.max_pairs)
        if "method" in {f.name for f in fields(planning.PlanOptions)}:
            kw["method"] = self.method
        elif self.method != "surface":
            raise ValueError(f"this planner has only the surface method, not {self.method!r}")
        return planning.PlanOptions(**kw)


# The necessary-condition matrix and the goal arcs are not part of Plan.stats, but Fig. 7 needs the
# length of gamma_g of the first (theta_s, gamma_g) pair meeting the necessary condition.  While a
# study scenario runs, ``planning.necessary_condition`` is wrapped (transparently: same arguments,
# same result) to capture them into a thread-local slot; the planner's file is not changed.  If a
# later planner reports ``stats["gamma_g_nc_length_deg"]`` itself, that value is used instead.
_probe_local = threading.local()
_probe_lock = threading.Lock()
_probe_users = 0
_probe_original = None


@contextlib.contextmanager
def _nc_probe():
    global _probe_users, _probe_original
    with _probe_lock:
        if _probe_users == 0:
            original = getattr(planning, "necessary_condition", None)
            if original is not None:

                def necessary_condition(robot, starts, arcs, _orig=original):
                    out = _orig(robot, starts, arcs)
                    slot = getattr(_probe_local, "slot", None)
                    if slot is not None:
                        slot["arcs"], slot["nc"] = arcs, out
                    return out

                _probe_original = original
                planning.necessary_condition = necessary_condition
        _probe_users += 1
    slot: dict = {}
    _probe_local.slot = slot
    try:
        yield slot
    finally:
        _probe_local.slot = None
        with _probe_lock:
            _probe_users -= 1
            if _probe_users == 0 and _probe_original is not None:
                planning.necessary_condition = _probe_original
                _probe_original = None


def _arc_length_deg(arc) -> float:
    """Joint-space length of a goal arc (one lap, closed by its closing segment for a closed loop), degrees."""
    s = arc.samples[: arc.lap + (1 if arc.closed_loop else 0)]
    return float(np.linalg.norm(np.diff(s, axis=0), axis=1).sum() / planning.DEG) if len(s) > 1 else 0.0


def _nc_summary(slot: dict) -> tuple[bool | None, int, float]:
    """(NC holds, arcs meeting it, length of gamma_g in the first NC pair in the paper's scan
    order: start samples along M_s, then goal arcs) from the captured matrix."""
    if "nc" not in slot:
        return None, 0, math.nan
    nc = np.asarray(slot["nc"], bool)
    if nc.size == 0 or not nc.any():
        return False, 0, math.nan
    s = int(np.flatnonzero(nc.any(axis=1))[0])
    a = int(np.flatnonzero(nc[s])[0])
    return True, int(nc.any(axis=0).sum()), _arc_length_deg(slot["arcs"][a])


def run_scenario(sc: Scenario, robot: Robot, joints: str, options: StudyOptions) -> dict:
    """Run one scenario through :func:`ftplan.solver.planning.plan`; never raises for a planner failure.

    The row: the scenario (id, start, goal); ``status`` (the plan's, or ``time_budget`` /
    ``error`` with the exception's ``message``); the plan's ``timings_ms`` per step and the wall
    time of the call; from ``Plan.stats`` the manifold lengths, obstacle-free fractions (by sample
    count), the fraction of M_s samples meeting the necessary condition (of all M_s samples),
    gamma_g and window lengths, straight path share, paths and pairs tried, surfaces rejected by
    the sound check that a point-sampled check would have accepted, and the rejection reasons;
    ``cpu_ms`` the CPU time of the calling thread (unlike wall times, not inflated by other load);
    ``nc_satisfied``, ``nc_arcs`` and ``gamma_g_nc_length_deg`` (first NC pair) from the probe."""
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
    t0, c0 = time.perf_counter(), time.thread_time()
    with _nc_probe() as slot:
        try:
            p = planning.plan(robot, sc.start, sc.goal, sc.obstacles, options.plan_options())
            exc = None
        except TimeBudgetExceededError as e:
            p, exc, row["status"] = None, e, STATUS_TIME_BUDGET
        except Exception as e:  # noqa: BLE001 - a scenario must never kill the run
            p, exc, row["status"] = None, e, STATUS_ERROR
    row["wall_ms"] = (time.perf_counter() - t0) * 1e3
    row["cpu_ms"] = (time.thread_time() - c0) * 1e3
    nc_ok, nc_arcs, nc_len = _nc_summary(slot)
    row["nc_arcs"] = nc_arcs
    row["gamma_g_nc_length_deg"] = nc_len
    if p is None:
        msg = exc.message if isinstance(exc, FtplanError) else f"{type(exc).__name__}: {exc}"
        row["message"] = msg.replace("\n", " ")[:500]
        row["nc_satisfied"] = True if row["status"] == STATUS_TIME_BUDGET else nc_ok
        data = getattr(exc, "data", None) or {}
        if isinstance(data.get("stats"), dict):  # a planner that attaches its partial stats to the stop
            try:
                _fill_from_stats(row, data["stats"], data.get("timings_ms") or {})
            except Exception:  # noqa: BLE001 - partial stats are a bonus
                pass
        return row
    try:
        row["status"] = p.status
        row["nc_satisfied"] = p.status != planning.STATUS_NC_FAILED
        _fill_from_stats(row, p.stats, p.timings_ms)
        guaranteed = p.status == planning.STATUS_GUARANTEED
        st = p.stats
        row["gamma_g_length_deg"] = float(st.get("gamma_g_length_deg", math.nan)) if guaranteed else math.nan
        row["window_length_deg"] = float(st.get("window_length_deg", math.nan)) if guaranteed else math.nan
        share = st.get("straight_path_share")
        row["straight_path_share"] = math.nan if share is None or not guaranteed else float(share)
    except Exception as e:  # noqa: BLE001 - a plan whose stats this study cannot read is an error row
        row["status"], row["message"] = STATUS_ERROR, f"reading the plan's stats: {type(e).__name__}: {e}"[:500]
        return row
    if p.status == planning.STATUS_NC_FAILED:
        if row["Ms_free_fraction"] == 0:
            row["message"] = "no collision-free start configuration"
        elif row["Mg_free_fraction"] == 0:
            row["message"] = "no collision-free goal configuration"
        else:
            row["message"] = "necessary condition (eq. 6) fails"
    return row


def _fill_from_stats(row: dict, stats: dict, timings: dict) -> None:
    """The row's step timings and manifold/NC/search figures from a plan's ``stats`` and
    ``timings_ms``.  A plan from another method that carries the surface pipeline's stats under
    ``stats["surface_stats"]`` (the planner's "auto" method) is read from those."""
    st = stats.get("surface_stats") if isinstance(stats.get("surface_stats"), dict) else stats
    row["method"] = str(stats.get("method", "surface"))
    for step in ("manifolds", "obstacle_free", "necessary", "sufficient", "total"):
        row[f"t_{step}_ms"] = float(timings.get(step, math.nan))
    num = lambda k, typ=float: typ(st[k]) if st.get(k) is not None else (math.nan if typ is float else None)  # noqa: E731
    row["Ms_length_deg"] = num("Ms_length_deg")
    row["Mg_length_deg"] = num("Mg_length_deg")
    row["Ms_samples"] = num("Ms_samples", int)
    row["Ms_free_fraction"] = num("Ms_obstacle_free_fraction")
    row["Mg_free_fraction"] = num("Mg_obstacle_free_fraction")
    row["Ms_nc_fraction"] = num("Ms_nc_fraction")
    if st.get("nc_arcs") is not None:
        row["nc_arcs"] = int(st["nc_arcs"])
    if st.get("gamma_g_nc_length_deg") is not None:
        has_nc = (row["nc_arcs"] or 0) > 0 or (row["Ms_nc_fraction"] or 0) > 0
        row["gamma_g_nc_length_deg"] = float(st["gamma_g_nc_length_deg"]) if has_nc else math.nan
    row["paths_tried"] = num("paths_tried", int)
    row["pairs_tried"] = num("pairs_tried", int)
    row["rejected_by_sound_check"] = num("rejected_by_sound_check", int)
    row["rejections"] = json.dumps(st.get("rejections", {}), sort_keys=True)


def run_chunk(keys: Sequence[tuple[int, int]], seed: int, joints: str, options: dict) -> list[dict]:
    """Rows of the scenarios ``keys`` (in that order); the unit of work of the parallel runners."""
    robot = study_robot(joints)
    opts = StudyOptions(**options)
    return [run_scenario(scenario(seed, c, i), robot, joints, opts) for c, i in keys]
