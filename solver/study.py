"""The 11,000-scenario study of 002 (Sec. IV): scenarios, one planner run each, aggregates, report.

Protocol (002, Sec. IV)
-----------------------
Robot ``planar3-100`` (three links of 100); start ``x_s = (U[100, 200], 0)``; goal at a distance
``U[0, 200]`` from the start in a uniform direction, both redrawn until ``|x_g| <= 300`` (within
reach); ``count`` circular obstacles of diameter 40 (radius 20) with centres uniform over the *area*
of the disk of radius 300 (radius ``300 sqrt(U)``, angle uniform); counts 0, 2, .., 20, 1000
scenarios each.  Scenario ``(count, index)`` is drawn from its own generator seeded by
``SeedSequence([seed, count, index])``, so it does not depend on the order, the chunking or the
worker it runs on, and a study with 200 per count is a prefix of one with 1000.

The paper does not say whether its joints wrap.  :data:`JOINT_CONVENTIONS` names the options:
``continuous`` (the preset), ``pm180`` (every joint limited to [-180, 180] deg) and ``0to360``
(every joint limited to [0, 360] deg).  The same scenarios are used for every convention.

This module is pure computation and plain-file I/O (CSV rows, the Markdown report, PNG plots with
matplotlib's Agg backend).  Running many scenarios in parallel (process pool or dask) is the job of
:mod:`ftplan.service.study_cli`.

What each row holds and how the report computes every figure is documented where it is computed:
:func:`run_scenario` (the row), :func:`aggregate` (the figures), :func:`render_report`.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import subprocess
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from . import planning
from .errors import FtplanError, TimeBudgetExceededError
from .geometry import Obstacles
from .robots import Robot, planar_robot

# ------------------------------------------------------------------ the paper's figures
#: The figures of 002, Sec. IV, copied from ``../shared/reference/paper-002-tables.json`` (itself
#: transcribed from ``002_32f1838ad01a41a4.txt``, "A Computational Feasibility Study of
#: Failure-Tolerant Path Planning", Tables I-III and the summary of Sec. V).
PAPER_SOURCE = (
    "002_32f1838ad01a41a4.txt (A Computational Feasibility Study of Failure-Tolerant Path Planning), "
    "Section IV, Tables I-III and Section V; transcribed in shared/reference/paper-002-tables.json"
)
PAPER_TABLE_I = {
    "length_Ms_deg": (1043.95, 4.97),
    "length_Mg_deg": (883.71, 8.52),
    "time_Ms_Mg_ms": (41.90, 5.88),
}
#: obstacles -> (time NC satisfied [ms], time NC not satisfied [ms], % cases NC, % of M_s meeting NC)
PAPER_TABLE_II = {
    0: (0.73, 4.39, 69.3, 25.4),
    2: (0.84, 4.59, 64.8, 20.5),
    4: (1.13, 5.03, 57.9, 16.5),
    6: (1.13, 4.86, 52.2, 15.4),
    8: (1.05, 4.57, 48.9, 12.4),
    10: (1.33, 5.13, 45.8, 10.0),
    12: (1.48, 5.35, 38.2, 7.6),
    14: (1.50, 5.43, 36.7, 6.3),
    16: (1.84, 6.15, 30.8, 5.9),
    18: (1.90, 5.56, 27.6, 4.1),
    20: (2.92, 5.53, 24.8, 3.7),
}
PAPER_TABLE_III = {
    "pct_surface_found": (84.23, 2.58),
    "pct_linear_paths": (99.63, 0.19),
    "time_surface_s": (1.16, 0.23),
    "time_no_surface_s": (1.80, 0.37),
}
#: Sec. V: % of cases with a failure-tolerant path at 0 and 20 obstacles; mean times [s]
PAPER_SUMMARY = {
    "pct_paths_0": 69.0,
    "pct_paths_20": 15.0,
    "time_no_path_s": 0.2,
    "time_surface_found_s": 1.2,
    "time_undetermined_s": 2.0,
}
PAPER_SETUP = {"scenarios_per_count": 1000, "hardware": "dual Intel Xeon, 2.4 GHz", "manifold_step_deg": 2}

# ------------------------------------------------------------------------- the protocol
LINKS = (100.0, 100.0, 100.0)
START_X = (100.0, 200.0)
GOAL_DISTANCE = (0.0, 200.0)
REACH = 300.0
OBSTACLE_RADIUS = 20.0
DEFAULT_COUNTS = tuple(range(0, 21, 2))

_TWO_PI = 2 * math.pi
#: joint-range conventions: name -> joint_limits for :func:`ftplan.solver.planar_robot` (None: continuous)
JOINT_CONVENTIONS: dict[str, list[tuple[float, float]] | None] = {
    "continuous": None,
    "pm180": [(-math.pi, math.pi)] * 3,
    "0to360": [(0.0, _TWO_PI)] * 3,
}
JOINT_LABELS = {
    "continuous": "continuous joints (wrap)",
    "pm180": "fixed ranges [-180°, 180°]",
    "0to360": "fixed ranges [0°, 360°]",
}


@dataclass(frozen=True)
class Scenario:
    """One scenario: start and goal (workspace units) and the obstacle centres (P, 2)."""

    seed: int
    count: int
    index: int
    start: np.ndarray
    goal: np.ndarray
    centers: np.ndarray

    @property
    def id(self) -> str:
        return scenario_id(self.count, self.index)

    @property
    def obstacles(self) -> Obstacles:
        return Obstacles(self.centers.reshape(-1, 2), np.full(len(self.centers), OBSTACLE_RADIUS))


def scenario_id(count: int, index: int) -> str:
    return f"c{count:02d}-i{index:05d}"


def scenario(seed: int, count: int, index: int) -> Scenario:
    """Scenario ``(count, index)`` of the study with ``seed`` (002, Sec. IV; see the module doc)."""
    if count < 0 or index < 0 or seed < 0:
        raise ValueError(f"seed, count and index must be >= 0, got {seed}, {count}, {index}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(count), int(index)]))
    xs = np.array([rng.uniform(*START_X), 0.0])
    while True:
        d = rng.uniform(*GOAL_DISTANCE)
        a = rng.uniform(0.0, _TWO_PI)
        g = xs + d * np.array([math.cos(a), math.sin(a)])
        if math.hypot(g[0], g[1]) <= REACH:
            break
    r = REACH * np.sqrt(rng.uniform(0.0, 1.0, count))
    phi = rng.uniform(0.0, _TWO_PI, count)
    centers = np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1) if count else np.zeros((0, 2))
    return Scenario(int(seed), int(count), int(index), xs, g, centers)


def study_robot(joints: str) -> Robot:
    """``planar3-100`` under a joint-range convention of :data:`JOINT_CONVENTIONS`."""
    if joints not in JOINT_CONVENTIONS:
        raise ValueError(f"unknown joint convention {joints!r}; valid: {', '.join(JOINT_CONVENTIONS)}")
    return planar_robot(list(LINKS), joint_limits=JOINT_CONVENTIONS[joints], name=f"planar3-100/{joints}")


def study_keys(counts: Sequence[int], per_count: int) -> list[tuple[int, int]]:
    """Scenario keys ``(count, index)`` in the study's row order: index-major (all counts of index 0,
    then of index 1, ...), so that any prefix of the run covers every obstacle count."""
    return [(c, i) for i in range(per_count) for c in counts]


# ------------------------------------------------------------------------------ rows
#: (column, type) of a row; the CSV file has exactly these columns in this order
COLUMNS: list[tuple[str, type]] = [
    ("id", str),
    ("count", int),
    ("index", int),
    ("seed", int),
    ("joints", str),
    ("start_x", float),
    ("goal_x", float),
    ("goal_y", float),
    ("goal_distance", float),
    ("status", str),
    ("nc_satisfied", bool),
    ("message", str),
    ("t_manifolds_ms", float),
    ("t_obstacle_free_ms", float),
    ("t_necessary_ms", float),
    ("t_sufficient_ms", float),
    ("t_total_ms", float),
    ("wall_ms", float),
    ("Ms_length_deg", float),
    ("Mg_length_deg", float),
    ("Ms_samples", int),
    ("Ms_free_fraction", float),
    ("Mg_free_fraction", float),
    ("Ms_nc_fraction", float),
    ("nc_arcs", int),
    ("gamma_g_nc_length_deg", float),
    ("gamma_g_length_deg", float),
    ("window_length_deg", float),
    ("straight_path_share", float),
    ("paths_tried", int),
    ("pairs_tried", int),
    ("rejected_by_sound_check", int),
    ("rejections", str),
    ("cpu_ms", float),
    ("method", str),
]
COLUMN_NAMES = [c for c, _ in COLUMNS]
#: columns that depend on the machine and its load, not on the scenario
TIMING_COLUMNS = ["t_manifolds_ms", "t_obstacle_free_ms", "t_necessary_ms", "t_sufficient_ms", "t_total_ms", "wall_ms", "cpu_ms"]

STATUS_ERROR = "error"
STATUS_TIME_BUDGET = "time_budget"
STATUSES: tuple[str, ...] = (planning.STATUS_GUARANTEED, planning.STATUS_NO_SURFACE, planning.STATUS_NC_FAILED, STATUS_TIME_BUDGET, STATUS_ERROR)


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
        kw = dict(step_deg=self.step_deg, time_limit_s=self.time_limit_s, max_pairs=self.max_pairs)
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
    ``gamma_g_nc_length_deg`` (first NC pair in scan order) from :class:`~ftplan.solver.planning.SurfaceStats`."""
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
        return row
    try:
        row["status"] = p.status
        row["nc_satisfied"] = p.status != planning.STATUS_NC_FAILED
        _fill_from_stats(row, p.stats, p.timings_ms)
        guaranteed = p.status == planning.STATUS_GUARANTEED
        st = p.stats.surface if p.stats.method == "surface" else None
        row["gamma_g_length_deg"] = float(st.gamma_g_length_deg) if guaranteed and st is not None else math.nan
        row["window_length_deg"] = float(st.window_length_deg) if guaranteed and st is not None else math.nan
        share = None if st is None else st.straight_path_share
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


# ------------------------------------------------------------------------------- CSV
def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool | np.bool_):
        return "1" if v else "0"
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def _parse(value: str, typ: type):
    if value == "":
        return math.nan if typ is float else (None if typ is not str else "")
    if typ is bool:
        return value == "1"
    if typ is int:
        return int(value)
    if typ is float:
        return float(value)
    return value


def format_row(row: dict) -> list[str]:
    return [_fmt(row.get(c)) for c in COLUMN_NAMES]


def parse_row(fields: Sequence[str]) -> dict:
    return {c: _parse(v, t) for (c, t), v in zip(COLUMNS, fields)}


class RowWriter:
    """Appends rows to the study CSV, flushing after every batch (the file is the resume state)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._fh = open(self.path, "a", newline="", encoding="utf-8")
        self._w = csv.writer(self._fh, lineterminator="\n")
        if new:
            self._w.writerow(COLUMN_NAMES)
            self._fh.flush()

    def write(self, rows: Iterable[dict]) -> None:
        for r in rows:
            self._w.writerow(format_row(r))
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def read_rows(path: Path, repair: bool = False) -> list[dict]:
    """Rows of a study CSV.  A last line without its newline (an interrupted write) is dropped, and
    with ``repair`` cut from the file so that appending continues cleanly.  A file written before
    later columns were added (its header a prefix of :data:`COLUMN_NAMES`) reads with those columns
    empty, and with ``repair`` is rewritten with the full header."""
    path = Path(path)
    if not path.exists():
        return []
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        cut = data.rfind(b"\n") + 1
        data = data[:cut]
        if repair:
            with open(path, "r+b") as fh:
                fh.truncate(cut)
    if not data:
        return []
    reader = csv.reader(io.StringIO(data.decode("utf-8")))
    header = next(reader)
    if header != COLUMN_NAMES[: len(header)] or len(header) < COLUMN_NAMES.index("rejections") + 1:
        raise ValueError(f"{path} is not a study file of this version (its columns differ)")
    pad = [""] * (len(COLUMN_NAMES) - len(header))
    rows = [parse_row(list(f) + pad) for f in reader if f]
    if repair and pad:
        tmp = path.with_suffix(path.suffix + ".tmp")
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(COLUMN_NAMES)
            w.writerows(format_row(r) for r in rows)
        os.replace(tmp, path)
    return rows


# -------------------------------------------------------------------------- aggregates
def _arr(rows: Sequence[dict], col: str) -> np.ndarray:
    return np.array([np.nan if r[col] is None else r[col] for r in rows], dtype=float)


def _mean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if len(x) else math.nan


def _std(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.std(ddof=1)) if len(x) > 1 else math.nan


def _median(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.median(x)) if len(x) else math.nan


def _dist(x: np.ndarray) -> dict:
    x = x[np.isfinite(x)]
    if not len(x):
        return {k: math.nan for k in ("median", "mean", "p90", "p99", "max", "sum_s")}
    return {
        "median": float(np.median(x)),
        "mean": float(x.mean()),
        "p90": float(np.quantile(x, 0.9)),
        "p99": float(np.quantile(x, 0.99)),
        "max": float(x.max()),
        "sum_s": float(x.sum() / 1e3),
    }


def _pct(num: int, den: int) -> float:
    return 100.0 * num / den if den else math.nan


def _per_count(rows: Sequence[dict]) -> dict[int, list[dict]]:
    out: dict[int, list[dict]] = {}
    for r in rows:
        out.setdefault(int(r["count"]), []).append(r)
    return dict(sorted(out.items()))


def _two_level(rows: Sequence[dict], col: str, keep=lambda r: True) -> dict:
    """Mean over scenarios, std over scenarios, and std of the per-count means (002's convention)."""
    sel = [r for r in rows if keep(r)]
    x = _arr(sel, col)
    means = [_mean(_arr([r for r in g if keep(r)], col)) for g in _per_count(rows).values()]
    means = np.array([m for m in means if np.isfinite(m)])
    return {"mean": _mean(x), "std_scenarios": _std(x), "std_count_means": _std(means), "n": int(np.isfinite(x).sum())}


def aggregate(rows: Sequence[dict]) -> dict:
    """Every figure of the report, from the rows alone.

    Per obstacle count: outcome counts; NC share (of all scenarios of the count whose NC is known);
    % of M_s meeting NC (mean of ``Ms_nc_fraction`` over the NC cases, as 002 measured it "for those
    cases where a theta_s satisfied the necessary condition"); NC step time split by outcome; the
    surface share given NC (``guaranteed`` over NC cases, undetermined ``time_budget`` cases count as
    not found); mean obstacle-free fractions; the obstacle-free step time; gamma_g lengths; the
    share of straight paths.  Table I and III entries are given as mean over scenarios with two
    spreads: over scenarios, and of the per-count values (002's std is the latter)."""
    GU, NS, NF = planning.STATUS_GUARANTEED, planning.STATUS_NO_SURFACE, planning.STATUS_NC_FAILED
    groups = _per_count(rows)
    per: dict[int, dict] = {}
    for c, g in groups.items():
        st = [r["status"] for r in g]
        nc_known = [r for r in g if r["nc_satisfied"] is not None]
        nc = [r for r in nc_known if r["nc_satisfied"]]
        no_nc = [r for r in nc_known if not r["nc_satisfied"]]
        gu = [r for r in g if r["status"] == GU]
        per[c] = {
            "n": len(g),
            **{f"n_{s}": st.count(s) for s in STATUSES},
            "n_nc_known": len(nc_known),
            "n_nc": len(nc),
            "pct_nc": _pct(len(nc), len(nc_known)),
            "pct_sc": _pct(len(gu), len(nc_known)),
            "pct_sc_given_nc": _pct(len(gu), len(nc)),
            "pct_Ms_nc": 100.0 * _mean(_arr(nc, "Ms_nc_fraction")),
            "t_nc_sat_ms": _mean(_arr(nc, "t_necessary_ms")),
            "t_nc_not_sat_ms": _mean(_arr(no_nc, "t_necessary_ms")),
            "pct_Ms_free": 100.0 * _mean(_arr(g, "Ms_free_fraction")),
            "pct_Mg_free": 100.0 * _mean(_arr(g, "Mg_free_fraction")),
            "t_obstacle_free_ms": _mean(_arr(g, "t_obstacle_free_ms")),
            "t_obstacle_free_median_ms": _median(_arr(g, "t_obstacle_free_ms")),
            "gamma_nc_deg": _mean(_arr(nc, "gamma_g_nc_length_deg")),
            "gamma_sc_deg": _mean(_arr(gu, "gamma_g_length_deg")),
            "window_sc_deg": _mean(_arr(gu, "window_length_deg")),
            "pct_straight": 100.0 * _mean(_arr(gu, "straight_path_share")),
            "t_surface_s": _mean(_arr(gu, "t_sufficient_ms")) / 1e3,
            "t_no_surface_s": _mean(_arr([r for r in g if r["status"] == NS], "t_sufficient_ms")) / 1e3,
            "t_total_median_ms": _median(_arr(g, "t_total_ms")),
            "wall_mean_ms": _mean(_arr(g, "wall_ms")),
            "rejected_by_sound_check": int(np.nansum(_arr(g, "rejected_by_sound_check"))),
        }

    def over_counts(key: str) -> dict:
        v = np.array([p[key] for p in per.values()], float)
        return {"mean": _mean(v), "std_count_means": _std(v)}

    is_gu = lambda r: r["status"] == GU  # noqa: E731
    is_ns = lambda r: r["status"] == NS  # noqa: E731
    nc_rows = [r for r in rows if r["nc_satisfied"]]
    found = np.array([r["status"] == GU for r in nc_rows], float)
    t1 = {
        "length_Ms_deg": _two_level(rows, "Ms_length_deg"),
        "length_Mg_deg": _two_level(rows, "Mg_length_deg"),
        "time_Ms_Mg_ms": _two_level(rows, "t_manifolds_ms"),
    }
    t3 = {
        "pct_surface_found": {
            "mean": 100.0 * _mean(found),
            "std_scenarios": 100.0 * _std(found),
            "std_count_means": over_counts("pct_sc_given_nc")["std_count_means"],
            "mean_of_counts": over_counts("pct_sc_given_nc")["mean"],
            "n": len(found),
        },
        "pct_linear_paths": {k: (100.0 * v if k != "n" else v) for k, v in _two_level(rows, "straight_path_share", is_gu).items()},
        "time_surface_s": {k: (v / 1e3 if k != "n" else v) for k, v in _two_level(rows, "t_sufficient_ms", is_gu).items()},
        "time_no_surface_s": {k: (v / 1e3 if k != "n" else v) for k, v in _two_level(rows, "t_sufficient_ms", is_ns).items()},
    }
    # the same figures without the obstacle-free count (002: "except, of course, for no obstacles")
    with_obs = [r for r in rows if int(r["count"]) > 0]
    nc_obs = np.array([r["status"] == GU for r in with_obs if r["nc_satisfied"]], float)
    t3["pct_surface_found"]["mean_with_obstacles"] = 100.0 * _mean(nc_obs)
    t3["pct_surface_found"]["std_count_means_with_obstacles"] = _std(np.array([p["pct_sc_given_nc"] for c, p in per.items() if c > 0], float))
    summary = {
        "pct_paths_0": per[0]["pct_sc"] if 0 in per else math.nan,
        "pct_paths_20": per[20]["pct_sc"] if 20 in per else math.nan,
        "n_0": per[0]["n_nc_known"] if 0 in per else 0,
        "n_20": per[20]["n_nc_known"] if 20 in per else 0,
        "time_no_path_s": _mean(_arr([r for r in rows if r["status"] == NF], "t_total_ms")) / 1e3,
        "time_surface_found_s": _mean(_arr([r for r in rows if r["status"] == GU], "t_total_ms")) / 1e3,
        "time_undetermined_s": _mean(_arr([r for r in rows if r["status"] in (NS, STATUS_TIME_BUDGET)], "wall_ms")) / 1e3,
    }
    steps = {s: _dist(_arr(rows, f"t_{s}_ms")) for s in ("manifolds", "obstacle_free", "necessary", "sufficient", "total")}
    steps["wall"] = _dist(_arr(rows, "wall_ms"))
    steps["cpu"] = _dist(_arr(rows, "cpu_ms"))
    by_status_sum = {s: float(np.nansum(_arr([r for r in rows if r["status"] == s], "wall_ms")) / 1e3) for s in STATUSES}
    rej: dict[str, int] = {}
    for r in rows:
        if r["rejections"]:
            for k, v in json.loads(r["rejections"]).items():
                rej[k] = rej.get(k, 0) + int(v)
    rb = _arr(rows, "rejected_by_sound_check")
    sound = {
        "surfaces_rejected": int(np.nansum(rb)),
        "scenarios_with_rejection": int(np.nansum(rb > 0)),
        "no_surface_with_rejection": int(sum(1 for r in rows if r["status"] == NS and (r["rejected_by_sound_check"] or 0) > 0)),
        "guaranteed_after_rejection": int(sum(1 for r in rows if r["status"] == GU and (r["rejected_by_sound_check"] or 0) > 0)),
        "rejections": dict(sorted(rej.items())),
    }
    pairs = {
        s: {
            "pairs_tried": _mean(_arr([r for r in rows if r["status"] == s], "pairs_tried")),
            "paths_tried": _mean(_arr([r for r in rows if r["status"] == s], "paths_tried")),
        }
        for s in (GU, NS)
    }
    statuses = {s: sum(1 for r in rows if r["status"] == s) for s in STATUSES}
    errors = [(r["id"], r["status"], r["message"]) for r in rows if r["status"] in (STATUS_ERROR, STATUS_TIME_BUDGET)]
    return {
        "n": len(rows),
        "per_count": per,
        "table_I": t1,
        "table_III": t3,
        "summary": summary,
        "steps_ms": steps,
        "wall_by_status_s": by_status_sum,
        "sound_check": sound,
        "pairs": pairs,
        "statuses": statuses,
        "errors": errors,
    }


# ----------------------------------------------------------------------------- report
def _f(v, nd: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:.{nd}f}"


def _fs(v, nd: int = 2) -> str:
    return v if isinstance(v, str) else _f(v, nd)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def _binom_sd(p_pct: float, n: int) -> float:
    if not n or not math.isfinite(p_pct):
        return math.nan
    p = p_pct / 100.0
    return 100.0 * math.sqrt(max(p * (1 - p), 0.0) / n)


def differences(agg: dict) -> list[dict]:
    """Every compared figure whose difference from the paper exceeds its spread.

    Spread: the paper's std where it gives one (Tables I and III: the spread of its per-count
    values); for percentages without a std (Table II, Sec. V) twice the sampling std of the
    difference of two binomial shares (ours with our n, the paper's with 1000 per count); times
    without a std (Table II) are listed when they differ by more than a factor of two."""
    out = []
    t1 = agg["table_I"]
    for key, label in (
        ("length_Ms_deg", "Table I: length of M_s [deg]"),
        ("length_Mg_deg", "Table I: length of M_g [deg]"),
        ("time_Ms_Mg_ms", "Table I: time for M_s and M_g [ms]"),
    ):
        pm, ps = PAPER_TABLE_I[key]
        ours = t1[key]["mean"]
        if math.isfinite(ours) and abs(ours - pm) > ps:
            out.append({"key": key, "what": label, "ours": ours, "paper": pm, "spread": ps, "sigmas": abs(ours - pm) / ps})
    t3 = agg["table_III"]
    for key, label in (
        ("pct_surface_found", "Table III: % S found given NC"),
        ("pct_linear_paths", "Table III: % linear paths on S"),
        ("time_surface_s", "Table III: time to compute S [s]"),
        ("time_no_surface_s", "Table III: time to not find S [s]"),
    ):
        pm, ps = PAPER_TABLE_III[key]
        ours = t3[key]["mean"]
        if math.isfinite(ours) and abs(ours - pm) > ps:
            out.append({"key": key, "what": label, "ours": ours, "paper": pm, "spread": ps, "sigmas": abs(ours - pm) / ps})
    per = agg["per_count"]
    time_flags: dict[str, list] = {}
    for c, p in per.items():
        if c not in PAPER_TABLE_II:
            continue
        t_sat, t_not, pct_nc, pct_ms = PAPER_TABLE_II[c]
        sd = math.hypot(_binom_sd(pct_nc, 1000), _binom_sd(p["pct_nc"], p["n_nc_known"]))
        if math.isfinite(p["pct_nc"]) and abs(p["pct_nc"] - pct_nc) > 2 * sd:
            out.append(
                {
                    "key": "pct_nc",
                    "what": f"Table II, {c} obstacles: % cases NC",
                    "ours": p["pct_nc"],
                    "paper": pct_nc,
                    "spread": 2 * sd,
                    "sigmas": abs(p["pct_nc"] - pct_nc) / sd,
                }
            )
        # % of M_s: a mean of fractions over the NC cases; its sampling spread is small, use 2 x binomial at n_nc
        sd2 = math.hypot(_binom_sd(pct_ms, max(int(10 * pct_nc), 1)), _binom_sd(p["pct_Ms_nc"], p["n_nc"]))
        if math.isfinite(p["pct_Ms_nc"]) and abs(p["pct_Ms_nc"] - pct_ms) > 2 * sd2:
            out.append(
                {
                    "key": "pct_Ms_nc",
                    "what": f"Table II, {c} obstacles: % of M_s meeting NC",
                    "ours": p["pct_Ms_nc"],
                    "paper": pct_ms,
                    "spread": 2 * sd2,
                    "sigmas": abs(p["pct_Ms_nc"] - pct_ms) / sd2,
                }
            )
        for key, ours, paper in (("t_nc_sat", p["t_nc_sat_ms"], t_sat), ("t_nc_not_sat", p["t_nc_not_sat_ms"], t_not)):
            if math.isfinite(ours) and not (0.5 <= ours / paper <= 2.0):
                time_flags.setdefault(key, []).append((c, ours, paper))
    # Table II times: one entry per column (counts flagged, our and the paper's ranges)
    for key, label in (("t_nc_sat", "NC satisfied"), ("t_nc_not_sat", "NC not satisfied")):
        fl = time_flags.get(key, [])
        if fl:
            ours_r = f"{min(o for _, o, _ in fl):.2f}-{max(o for _, o, _ in fl):.2f}"
            paper_r = f"{min(q for _, _, q in fl):.2f}-{max(q for _, _, q in fl):.2f}"
            out.append(
                {
                    "key": key,
                    "what": f"Table II: NC time, {label} [ms], {len(fl)} of {len(per)} counts differ by more than 2x",
                    "ours": ours_r,
                    "paper": paper_r,
                    "spread": math.nan,
                    "sigmas": math.nan,
                }
            )
    s = agg["summary"]
    for key, n_key, label in (
        ("pct_paths_0", "n_0", "Sec. V: % cases with a path, 0 obstacles"),
        ("pct_paths_20", "n_20", "Sec. V: % cases with a path, 20 obstacles"),
    ):
        pm = PAPER_SUMMARY[key]
        sd = math.hypot(_binom_sd(pm, 1000), _binom_sd(s[key], s[n_key]))
        if math.isfinite(s[key]) and abs(s[key] - pm) > 2 * sd:
            out.append({"key": key, "what": label, "ours": s[key], "paper": pm, "spread": 2 * sd, "sigmas": abs(s[key] - pm) / sd})
    for key, label in (
        ("time_no_path_s", "Sec. V: mean time, no path [s]"),
        ("time_surface_found_s", "Sec. V: mean time, surface found [s]"),
        ("time_undetermined_s", "Sec. V: mean time, undetermined [s]"),
    ):
        pm, ours = PAPER_SUMMARY[key], s[key]
        if math.isfinite(ours) and not (0.5 <= ours / pm <= 2.0):
            out.append({"key": key, "what": label, "ours": ours, "paper": pm, "spread": math.nan, "sigmas": math.nan})
    return out


#: Why a figure differs from the paper, per difference key (the findings of the full run; each is
#: only printed when that difference is flagged by :func:`differences` for the data at hand).
EXPLANATIONS = {
    "length_Ms_deg": (
        "Mean length of M_s.  Same protocol, same 2° step.  The closed-form expectation of the length over "
        "x_s ~ U[100, 200] is 1061.0° (README, 'Findings'; tests/test_manifolds.py -k table_I), so our figure is that of "
        "the exact pre-image and the paper's is ~1.6 % (3-4 of its std) short.  The std of our per-count means matches "
        "the paper's (4.9 vs 4.97), confirming that its std is that of group means.  Most likely cause: a fixed 2° "
        "tracer cuts corners where the two elbow branches nearly touch (|x| close to 100, the singular radius); ours "
        "detects sharp turns and retraces finer there.  Not the joint-range convention: for 100 < |x_s| <= 200 no "
        "joint reaches ±180° on M_s, so M_s is identical under continuous and [-180°, 180°] joints."
    ),
    "length_Mg_deg": (
        "Mean length of M_g.  The Monte-Carlo expectation for goals drawn as in 002 is 893.7° ± 1.9 (README); the "
        "difference is about one of the paper's std, with the same likely cause as for M_s."
    ),
    "time_Ms_Mg_ms": (
        "Manifold time.  Different hardware (the paper: dual Xeon 2.4 GHz) and tracer (CasADi Newton corrector, "
        "adaptive retracing); wall times here also include waiting for the CPU on a shared machine."
    ),
    "pct_nc": (
        "Share of cases meeting the necessary condition: ours is 13-19 points above the paper's at every obstacle "
        "count (at 0 obstacles 82 % vs 69 %), with a parallel decline.  Checked and ruled out: (1) our NC test agrees "
        "with an independent dense closed-form test of eq. (6) without obstacles "
        "(tests/test_planning.py::test_no_obstacles_nc_iff_start_values_in_goal_projection); (2) the 2 pi lifts of "
        "continuous joints change nothing (400 scenarios at 0 obstacles: 83.5 % with, 83.25 % without lifts); (3) "
        "drawing the goal area-uniformly in the 200-disk instead of at a uniform distance would give 73 % NC, but a "
        "mean M_g length of 838°, contradicting the paper's Table I (883.7°), so the paper's goals are drawn as ours; "
        "(4) fixed joint ranges: see 'Joint-range convention' (they lower the NC share only where pieces of the "
        "manifolds are lost).  NC falls steeply with the goal distance (87 % below 50, 41 % above 150), so a paper "
        "protocol with more distant goals or a stricter (sampled) intersection test would show lower shares; the "
        "paper gives neither.  Unexplained; reported as a finding."
    ),
    "pct_Ms_nc": (
        "Share of M_s meeting the NC, over the NC cases: ours is 1.8 x the paper's without obstacles and 5.6 x with "
        "20.  Ours counts free M_s samples meeting eq. (6) with *any* free goal arc, over all M_s samples; the "
        "paper does not state its normalisation.  A growing ratio with the obstacle count is what counting against a "
        "single gamma_g (the first found) instead of every free arc would give, since obstacles cut M_g into more "
        "arcs; this is a hypothesis, not checked against the paper."
    ),
    "t_nc_sat": (
        "NC time.  Ours evaluates eq. (6) for every (theta_s, gamma_g) pair at once (vectorised numpy, including the "
        "% of M_s figure, which the paper excluded), while the paper scanned start samples one at a time; different "
        "hardware."
    ),
    "t_nc_not_sat": (
        "NC time (not satisfied).  Ours is one vectorised evaluation of all pairs (sub-millisecond, independent of "
        "the outcome); the paper scanned every start sample in a loop (~5 ms)."
    ),
    "pct_surface_found": (
        "Share of NC cases where a surface is found: ours is higher (about 90 % over all counts, 88 % without the "
        "obstacle-free count where it is 100 % by construction) and declines with the obstacle count (95 % at 2, "
        "79 % at 20) where the paper reports it 'relatively independent'.  Our surfaces are *proven* collision-free "
        "(every triangle by the lever-arm box test with subdivision, every goal-segment correction by a clearance "
        "bound), which can only lower the share; what raises it is the pair order (shortest window first, diverse "
        "start samples), under which the first pair succeeds in most cases (1.2 pairs per surface found).  The "
        "paper's std (2.58) is smaller than ours over counts (6.4) because ours trends with the count."
    ),
    "pct_linear_paths": (
        "Share of straight paths on S: 99.998 % (3 of 6173 surfaces use a quadratic path) vs the paper's 99.63 %.  "
        "The planner does not try a fan whose straight paths are blocked for more than 25 % of its nodes "
        "(max_quadratic_share; 'too_many_blocked_paths' is the most frequent rejection) and prefers short windows, "
        "so the surfaces it finds are nearly always straight fans; the paper tried quadratic paths for every "
        "blocked node."
    ),
    "time_surface_s": (
        "Time to compute S: ours ~0.13 s vs 1.16 s.  Vectorised numpy proofs and the first pair usually succeeding; "
        "different hardware.  A speed difference, not a different result."
    ),
    "time_no_surface_s": (
        "Time to not find S.  Ours stops after max_pairs = 50 pairs (median 36 pairs tried) or the time budget, "
        "cheap rejections first (goal-segment corrections, too many blocked paths); the paper exhausted all NC pairs."
    ),
    "pct_paths_0": (
        "Cases with a path, 0 obstacles: equals the NC share at 0 obstacles (every NC case has a surface without obstacles); see '% cases NC'."
    ),
    "pct_paths_20": (
        "Cases with a path, 20 obstacles: ours follows from our NC share and surface share at 20 obstacles (44 % x "
        "79 %).  The paper's 15 % does not follow from its own tables (24.8 % NC x 84.23 % = 20.9 %) unless its surface "
        "share at 20 obstacles is ~60 %, which contradicts 'relatively independent of the number of obstacles'."
    ),
    "time_no_path_s": (
        "Mean time when no path exists (NC fails): ours ~20 ms, dominated by the manifold step; the paper's 0.2 s is "
        "its hardware and implementation."
    ),
    "time_surface_found_s": "Mean total time with a surface found: see 'Time to compute S'.",
    "time_undetermined_s": ("Mean time when NC holds but no surface is found (including time-budget stops): see 'Time to not find S'."),
}


def _plot(path: Path, title: str, ylabel: str, series: list[tuple], xlabel: str = "number of obstacles") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 3.8), dpi=110)
    for xs, ys, label, style in series:
        ax.plot(xs, ys, style, label=label)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    xs_all = sorted({int(x) for xs, _, _, _ in series for x in xs})
    if xs_all and len(xs_all) <= 21:
        ax.set_xticks(xs_all)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_plots(agg: dict, out: Path) -> list[str]:
    """Figs. 5-8 of 002 as PNG against the obstacle count; the paper's numbers where it gives them."""
    per = agg["per_count"]
    c = sorted(per)
    get = lambda k: [per[i][k] for i in c]  # noqa: E731
    pc = sorted(PAPER_TABLE_II)
    files = []
    _plot(
        out / "fig5_obstacle_free.png",
        "Fig. 5: obstacle-free share of the self-motion manifolds",
        "% obstacle free",
        [(c, get("pct_Ms_free"), "M_s (ours)", "o-"), (c, get("pct_Mg_free"), "M_g (ours)", "s-")],
    )
    files.append("fig5_obstacle_free.png")
    _plot(
        out / "fig6_obstacle_free_time.png",
        "Fig. 6: time to find the obstacle-free parts of M_s and M_g",
        "time [ms]",
        [(c, get("t_obstacle_free_ms"), "mean (ours)", "o-"), (c, get("t_obstacle_free_median_ms"), "median (ours)", "s--")],
    )
    files.append("fig6_obstacle_free_time.png")
    _plot(
        out / "fig7_gamma_g_length.png",
        "Fig. 7: mean length of gamma_g",
        "length [deg]",
        [
            (c, get("gamma_nc_deg"), "meets NC (ours, first NC pair)", "o-"),
            (c, get("gamma_sc_deg"), "meets SC (ours, surface found)", "s-"),
        ],
    )
    files.append("fig7_gamma_g_length.png")
    _plot(
        out / "fig8_nc_sc_share.png",
        "Fig. 8: share of cases meeting the NC and the SC",
        "% of cases",
        [
            (c, get("pct_nc"), "NC (ours)", "o-"),
            (c, get("pct_sc"), "SC: surface found (ours)", "s-"),
            (pc, [PAPER_TABLE_II[i][2] for i in pc], "NC (paper, Table II)", "k^:"),
            ([0, 20], [PAPER_SUMMARY["pct_paths_0"], PAPER_SUMMARY["pct_paths_20"]], "SC (paper, Sec. V: 0 and 20 only)", "rv"),
        ],
    )
    files.append("fig8_nc_sc_share.png")
    return files


def _convention_section(studies: Sequence[tuple[str, Sequence[dict]]]) -> str:
    """Paired comparison of joint-range conventions on their common scenario ids."""
    if len(studies) < 2:
        return ""
    common = set.intersection(*[{r["id"] for r in rows} for _, rows in studies])
    if not common:
        return ""
    aggs = [(name, aggregate([r for r in rows if r["id"] in common])) for name, rows in studies]
    lines = [
        "## Joint-range convention",
        "",
        f"The same {len(common)} scenarios (common ids, {len(common) // max(len(aggs[0][1]['per_count']), 1)} per count) "
        "under each convention; the paper does not say which it used.",
        "",
    ]
    hdr = ["figure"] + [JOINT_LABELS.get(n, n) for n, _ in aggs]
    rows = []
    for label, fn in (
        ("length of M_s [deg]", lambda a: _f(a["table_I"]["length_Ms_deg"]["mean"])),
        ("length of M_g [deg]", lambda a: _f(a["table_I"]["length_Mg_deg"]["mean"])),
        (
            "% cases NC (all counts)",
            lambda a: _f(_pct(sum(p["n_nc"] for p in a["per_count"].values()), sum(p["n_nc_known"] for p in a["per_count"].values())), 1),
        ),
        ("% S found given NC", lambda a: _f(a["table_III"]["pct_surface_found"]["mean"], 1)),
        ("% linear paths on S", lambda a: _f(a["table_III"]["pct_linear_paths"]["mean"], 2)),
        ("mean wall time per scenario [ms]", lambda a: _f(a["steps_ms"]["wall"]["mean"], 1)),
        ("errors + time-budget stops", lambda a: str(a["statuses"][STATUS_ERROR] + a["statuses"][STATUS_TIME_BUDGET])),
    ):
        rows.append([label] + [fn(a) for _, a in aggs])
    lines += [_table(hdr, rows), ""]
    counts = sorted(aggs[0][1]["per_count"])
    hdr2 = ["obstacles"] + [f"% NC {n}" for n, _ in aggs] + [f"% SC {n}" for n, _ in aggs] + ["% NC paper"]
    rows2 = []
    for c in counts:
        rows2.append(
            [str(c)]
            + [_f(a["per_count"][c]["pct_nc"], 1) for _, a in aggs]
            + [_f(a["per_count"][c]["pct_sc"], 1) for _, a in aggs]
            + [_f(PAPER_TABLE_II[c][2], 1) if c in PAPER_TABLE_II else "–"]
        )
    lines += [_table(hdr2, rows2), ""]
    # paired NC agreement against the first study
    base = {r["id"]: r for r in studies[0][1] if r["id"] in common}
    for name, rows_ in studies[1:]:
        other = {r["id"]: r for r in rows_ if r["id"] in common}
        both = [i for i in common if base[i]["nc_satisfied"] is not None and other[i]["nc_satisfied"] is not None]
        lost = sum(1 for i in both if base[i]["nc_satisfied"] and not other[i]["nc_satisfied"])
        won = sum(1 for i in both if not base[i]["nc_satisfied"] and other[i]["nc_satisfied"])
        lines.append(
            f"- {JOINT_LABELS.get(name, name)} vs {JOINT_LABELS.get(studies[0][0], studies[0][0])}: NC lost in {lost}, "
            f"gained in {won} of {len(both)} paired scenarios."
        )
    lines.append("")
    return "\n".join(lines)


def render_report(
    rows: Sequence[dict], meta: dict, out: Path | None = None, compare: Sequence[tuple[str, Sequence[dict]]] = (), notes: str = ""
) -> str:
    """The Markdown report (and, with ``out``, its PNG plots written there).  ``meta``: command,
    commit, machine, wall time, workers, options; ``compare``: (joint convention, rows) of other
    runs for the joint-range section (paired on common scenario ids)."""
    agg = aggregate(rows)
    per = agg["per_count"]
    counts = sorted(per)
    n_per = sorted({p["n"] for p in per.values()})
    L: list[str] = []
    joints = meta.get("joints", "continuous")
    L += [
        f"# 002 Sec. IV reproduced: {agg['n']} scenarios, {JOINT_LABELS.get(joints, joints)}",
        "",
        "Generated by `ftplan study` (solver/study.py, service/study_cli.py).  Paper figures: " + PAPER_SOURCE + ".",
        "",
        _table(
            ["", ""],
            [
                ["command", f"`{meta.get('command', '?')}`"],
                ["git commit", f"`{meta.get('commit', '?')}`"],
                ["machine", meta.get("machine", "?")],
                ["date", meta.get("date", "?")],
                ["executor", meta.get("executor", "?")],
                ["wall time", meta.get("wall_time", "?")],
                ["machine load", meta.get("load", "?")],
                [
                    "scenarios",
                    f"{agg['n']} ({', '.join(str(n) for n in n_per)} per count; "
                    f"counts {', '.join(str(c) for c in counts)}); seed {meta.get('seed', '?')}",
                ],
                ["planner options", meta.get("options", "?")],
                ["joint ranges", JOINT_LABELS.get(joints, joints)],
            ],
        ),
        "",
    ]
    if notes:
        L += [notes.strip(), ""]
    # outcomes
    L += ["## Outcomes", "", "Scenarios per status and obstacle count.", ""]
    L.append(
        _table(
            ["obstacles", "n", "guaranteed", "no surface", "NC fails", "time budget", "error"],
            [[str(c), str(per[c]["n"])] + [str(per[c][f"n_{s}"]) for s in STATUSES] for c in counts]
            + [["all", str(agg["n"])] + [str(agg["statuses"][s]) for s in STATUSES]],
        )
    )
    L.append("")
    if agg["errors"]:
        L += [f"Scenarios stopped by an exception ({len(agg['errors'])}; first 10):", ""]
        L += [f"- `{i}` {s}: {m}" for i, s, m in agg["errors"][:10]]
        L.append("")
    # Table I
    t1 = agg["table_I"]
    L += [
        "## Table I — computation of self-motion manifolds",
        "",
        "002's std is the spread of the 11 per-count means (the mean of 1000 draws), not of single scenarios; both are given.",
        "",
    ]
    L.append(
        _table(
            ["", "ours: mean", "ours: std of per-count means", "ours: std over scenarios", "paper: mean", "paper: std"],
            [
                [
                    label,
                    _f(t1[k]["mean"]),
                    _f(t1[k]["std_count_means"]),
                    _f(t1[k]["std_scenarios"]),
                    _f(PAPER_TABLE_I[k][0]),
                    _f(PAPER_TABLE_I[k][1]),
                ]
                for k, label in (
                    ("length_Ms_deg", "Length of M_s (deg)"),
                    ("length_Mg_deg", "Length of M_g (deg)"),
                    ("time_Ms_Mg_ms", "Time to compute M_s, M_g (ms)"),
                )
            ],
        )
    )
    L.append("")
    # Table II
    L += [
        "## Table II — computation to check the necessary condition",
        "",
        "Times are our `necessary` step (one vectorised evaluation of eq. (6) for all pairs, mean over the cases), "
        "% M_s is the mean fraction of M_s samples meeting the NC over the NC cases.",
        "",
    ]
    rows2 = []
    for c in counts:
        p = per[c]
        pp = PAPER_TABLE_II.get(c, (math.nan,) * 4)
        rows2.append(
            [
                str(c),
                _f(p["t_nc_sat_ms"]),
                _f(pp[0]),
                _f(p["t_nc_not_sat_ms"]),
                _f(pp[1]),
                _f(p["pct_nc"], 1),
                _f(pp[2], 1),
                _f(p["pct_Ms_nc"], 1),
                _f(pp[3], 1),
                str(p["n_nc_known"]),
            ]
        )
    L.append(
        _table(
            [
                "No. of obs.",
                "Time NC sat. (ms) ours",
                "paper",
                "Time NC not sat. (ms) ours",
                "paper",
                "% cases NC sat. ours",
                "paper",
                "% M_s NC sat. ours",
                "paper",
                "n",
            ],
            rows2,
        )
    )
    L.append("")
    # Table III
    t3 = agg["table_III"]
    L += [
        "## Table III — computation to check the sufficient condition (once the necessary condition is satisfied)",
        "",
        "Ours: mean over the scenarios (for % S found: over all NC cases), std over scenarios, and std of the per-count values "
        "(002's convention).  Times are our `sufficient` step (pair search and surface proofs).",
        "",
    ]
    L.append(
        _table(
            ["", "ours: mean", "ours: std of per-count values", "ours: std over scenarios", "paper: mean", "paper: std", "n"],
            [
                [
                    label,
                    _f(t3[k]["mean"], nd),
                    _f(t3[k]["std_count_means"], nd),
                    _f(t3[k]["std_scenarios"], nd),
                    _f(PAPER_TABLE_III[k][0], nd),
                    _f(PAPER_TABLE_III[k][1], nd),
                    str(t3[k]["n"]),
                ]
                for k, label, nd in (
                    ("pct_surface_found", "% of times S found", 2),
                    ("pct_linear_paths", "% linear paths on S", 2),
                    ("time_surface_s", "Time to compute S (s)", 3),
                    ("time_no_surface_s", "Time to not find S (s)", 3),
                )
            ],
        )
    )
    L.append("")
    sf = t3["pct_surface_found"]
    L += [
        f"% S found: mean of the per-count values {_f(sf['mean_of_counts'])}; without the obstacle-free count (002: "
        f'"relatively independent of the number of obstacles ... except for no obstacles") {_f(sf["mean_with_obstacles"])} '
        f"(std of per-count values {_f(sf['std_count_means_with_obstacles'])}).",
        "",
    ]
    # Sec V summary
    s = agg["summary"]
    L += ["## Summary figures (002, Sec. V)", ""]
    L.append(
        _table(
            ["", "ours", "paper"],
            [
                [
                    "% cases with a failure-tolerant path, 0 obstacles",
                    _f(s["pct_paths_0"], 1),
                    _f(PAPER_SUMMARY["pct_paths_0"], 0),
                ],
                [
                    "% cases with a failure-tolerant path, 20 obstacles",
                    _f(s["pct_paths_20"], 1),
                    _f(PAPER_SUMMARY["pct_paths_20"], 0),
                ],
                [
                    "mean time when no path exists (NC fails) (s)",
                    _f(s["time_no_path_s"], 4),
                    _f(PAPER_SUMMARY["time_no_path_s"], 1),
                ],
                [
                    "mean time when a surface is found (s)",
                    _f(s["time_surface_found_s"], 4),
                    _f(PAPER_SUMMARY["time_surface_found_s"], 1),
                ],
                [
                    "mean time when undetermined (no surface / budget) (s)",
                    _f(s["time_undetermined_s"], 4),
                    _f(PAPER_SUMMARY["time_undetermined_s"], 1),
                ],
            ],
        )
    )
    L.append("")
    # figures
    if out is not None:
        files = write_plots(agg, Path(out))
    else:
        files = []
    L += [
        "## Figures 5–8",
        "",
        "002 shows these only as charts; the paper's numbers are drawn where it gives them (Fig. 8: the NC share "
        "of Table II and the path shares of Sec. V).",
        "",
    ]
    for f in files:
        L += [f"![{f}]({f})", ""]
    L.append(
        _table(
            [
                "obstacles",
                "% M_s free (Fig. 5)",
                "% M_g free (Fig. 5)",
                "obstacle-free time, mean (ms) (Fig. 6)",
                "median (ms)",
                "gamma_g NC (deg) (Fig. 7)",
                "gamma_g SC (deg) (Fig. 7)",
                "window SC (deg)",
                "% NC (Fig. 8)",
                "% SC (Fig. 8)",
                "% SC given NC",
            ],
            [
                [
                    str(c),
                    _f(per[c]["pct_Ms_free"], 1),
                    _f(per[c]["pct_Mg_free"], 1),
                    _f(per[c]["t_obstacle_free_ms"], 3),
                    _f(per[c]["t_obstacle_free_median_ms"], 3),
                    _f(per[c]["gamma_nc_deg"], 1),
                    _f(per[c]["gamma_sc_deg"], 1),
                    _f(per[c]["window_sc_deg"], 1),
                    _f(per[c]["pct_nc"], 1),
                    _f(per[c]["pct_sc"], 1),
                    _f(per[c]["pct_sc_given_nc"], 1),
                ]
                for c in counts
            ],
        )
    )
    L += [
        "",
        "gamma_g NC: the free goal arc of the first (theta_s, gamma_g) pair meeting the NC in the paper's scan order (start "
        "samples along M_s, then goal arcs); gamma_g SC: the free goal arc holding the proven surface's window (whole arc, one "
        "lap); window: the part of gamma_g between the first and last hyperplane crossings that the surface spans.",
        "",
    ]
    # timings
    st = agg["steps_ms"]
    L += ["## Per-step timings (ms per scenario)", ""]
    L.append(
        _table(
            ["step", "median", "mean", "p90", "p99", "max", "sum (s)"],
            [
                [k, _f(v["median"], 3), _f(v["mean"], 3), _f(v["p90"], 2), _f(v["p99"], 1), _f(v["max"], 1), _f(v["sum_s"], 1)]
                for k, v in st.items()
            ],
        )
    )
    L.append("")
    cores = int(meta.get("cores") or os.cpu_count() or 1)
    cpu_sum = st["cpu"]["sum_s"]
    if math.isfinite(cpu_sum):
        per_ms = cpu_sum / max(agg["n"], 1) * 1e3
        full_min = per_ms * 11000 / cores / 60e3
        L += [
            f"Aim: 11,000 scenarios in 5 min on this {cores}-core machine.  The scenarios' CPU time sums to {cpu_sum:.0f} s "
            f"({per_ms:.1f} ms per scenario): about {cpu_sum / cores:.0f} s of wall time on {cores} otherwise idle cores for "
            f"these {agg['n']} scenarios, {full_min:.1f} min for 11,000 ({full_min / 5:.2f} x the aim).  Wall times (`wall` "
            "and the planner's step timings) include waiting for the CPU when the machine is shared; `cpu` (thread CPU "
            "time) does not.",
            "",
        ]
    wb = agg["wall_by_status_s"]
    tot = sum(wb.values()) or math.nan
    L += [
        "Time by outcome (sum of per-scenario wall times): "
        + ", ".join(f"{k} {_f(v, 1)} s ({_f(100 * v / tot, 1)} %)" for k, v in wb.items() if v > 0)
        + ".",
        "",
    ]
    L.append(
        _table(
            ["outcome", "mean pairs tried", "mean paths tried"],
            [[k, _f(v["pairs_tried"], 2), _f(v["paths_tried"], 1)] for k, v in agg["pairs"].items()],
        )
    )
    L.append("")
    # sound check
    sc = agg["sound_check"]
    L += [
        "## Sound check vs a point-sampled check",
        "",
        "Surfaces whose every vertex is collision-free (a plain point-sampled check would have accepted them) but which the "
        f"sound check (lever-arm box test with subdivision) could not prove free: **{sc['surfaces_rejected']}**, in "
        f"{sc['scenarios_with_rejection']} scenarios; {sc['no_surface_with_rejection']} of these ended without a surface (a "
        f"point-sampled planner could have reported a path there that is not proven), {sc['guaranteed_after_rejection']} found "
        "another, proven surface.",
        "",
        "Rejection reasons of the tried (theta_s, window) pairs, summed: "
        + (", ".join(f"{k} {v}" for k, v in sc["rejections"].items()) or "none")
        + ".",
        "",
    ]
    # differences
    diffs = differences(agg)
    L += [
        "## Differences from the paper that exceed its spread",
        "",
        "Spread: the paper's std (Tables I, III); for shares without one, twice the binomial sampling std of the difference; for "
        "times without one, a factor of two.  Each flagged difference is listed with its explanation; the explanations were "
        "written from the full 11,000-scenario run (docs/study/report.md) and the figures they quote are that run's.",
        "",
    ]
    if diffs:
        L.append(
            _table(
                ["figure", "ours", "paper", "spread", "|diff| / std"],
                [[d["what"], _fs(d["ours"], 3), _fs(d["paper"], 3), _f(d["spread"], 3), _f(d["sigmas"], 1)] for d in diffs],
            )
        )
        L.append("")
        for key in dict.fromkeys(d["key"] for d in diffs):
            L += [f"- **{key}** — {EXPLANATIONS.get(key, 'no explanation recorded')}", ""]
    else:
        L += ["None.", ""]
    conv = _convention_section(compare)
    if conv:
        L += [conv]
    return "\n".join(L) + "\n"


# -------------------------------------------------------------------------------- meta
def git_commit(cwd: Path | None = None) -> str:
    cwd = Path(cwd or Path(__file__).resolve().parent.parent)
    try:
        h = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=10)
        if h.returncode != 0:
            return "unknown (not a git checkout)"
        d = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=cwd, capture_output=True, text=True, timeout=10)
        return h.stdout.strip() + (" (with uncommitted changes)" if d.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine() -> str:
    cpu = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} logical cores, Python {platform.python_version()}, {platform.system()} {platform.release()}"


def options_text(options: StudyOptions) -> str:
    return ", ".join(f"{k}={v}" for k, v in asdict(options).items())
