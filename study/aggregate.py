"""The figures of a study, from its rows alone ([ft-path-planning], Sec. IV: Tables I-III, Figs. 5-8, Sec. V).

Means skip missing values (NaN); a std needs two values.  The path-planning paper's spreads are those of the 11
per-count means, so both spreads are computed: over scenarios and of the per-count values.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

import numpy as np

from ftplan.solver import planning
from ftplan.study.rows import STATUS_ERROR, STATUS_TIME_BUDGET, STATUSES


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
    """Mean over scenarios, std over scenarios, and std of the per-count means (the path-planning paper's convention)."""
    sel = [r for r in rows if keep(r)]
    x = _arr(sel, col)
    count_means = [_mean(_arr([r for r in g if keep(r)], col)) for g in _per_count(rows).values()]
    means = np.array([m for m in count_means if np.isfinite(m)])
    return {"mean": _mean(x), "std_scenarios": _std(x), "std_count_means": _std(means), "n": int(np.isfinite(x).sum())}


def aggregate(rows: Sequence[dict]) -> dict:
    """Every figure of the report, from the rows alone.

    Per obstacle count: outcome counts; NC share (of all scenarios of the count whose NC is known);
    % of M_s meeting NC (mean of ``Ms_nc_fraction`` over the NC cases, as [ft-path-planning] measured it "for those
    cases where a theta_s satisfied the necessary condition"); NC step time split by outcome; the
    surface share given NC (``guaranteed`` over NC cases, undetermined ``time_budget`` cases count as
    not found); mean obstacle-free fractions; the obstacle-free step time; gamma_g lengths; the
    share of straight paths.  Table I and III entries are given as mean over scenarios with two
    spreads: over scenarios, and of the per-count values (the path-planning paper's std is the latter)."""
    GU, NS, NF = planning.STATUS_GUARANTEED, planning.STATUS_NO_SURFACE, planning.STATUS_NC_FAILED
    per = {c: _count_figures(g) for c, g in _per_count(rows).items()}
    t1 = {
        "length_Ms_deg": _two_level(rows, "Ms_length_deg"),
        "length_Mg_deg": _two_level(rows, "Mg_length_deg"),
        "time_Ms_Mg_ms": _two_level(rows, "t_manifolds_ms"),
    }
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
        "table_III": _table_III(rows, per),
        "summary": summary,
        "steps_ms": steps,
        "wall_by_status_s": by_status_sum,
        "sound_check": _sound_check(rows),
        "pairs": pairs,
        "statuses": statuses,
        "proven_infeasible": int(sum(1 for r in rows if r.get("proven_infeasible"))),
        "errors": errors,
    }


def _count_figures(g: Sequence[dict]) -> dict:
    """The figures of one obstacle count's rows ``g`` (:func:`aggregate`'s ``per_count`` entry)."""
    GU, NS = planning.STATUS_GUARANTEED, planning.STATUS_NO_SURFACE
    st = [r["status"] for r in g]
    nc_known = [r for r in g if r["nc_satisfied"] is not None]
    nc = [r for r in nc_known if r["nc_satisfied"]]
    no_nc = [r for r in nc_known if not r["nc_satisfied"]]
    gu = [r for r in g if r["status"] == GU]
    return {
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


def _table_III(rows: Sequence[dict], per: dict[int, dict]) -> dict:
    """Table III of [ft-path-planning]: the surface share given NC, the share of straight paths and the
    surface step's times, each with both spreads (``per``: the per-count figures)."""
    GU, NS = planning.STATUS_GUARANTEED, planning.STATUS_NO_SURFACE

    def over_counts(key: str) -> dict:
        v = np.array([p[key] for p in per.values()], float)
        return {"mean": _mean(v), "std_count_means": _std(v)}

    is_gu = lambda r: r["status"] == GU  # noqa: E731
    is_ns = lambda r: r["status"] == NS  # noqa: E731
    nc_rows = [r for r in rows if r["nc_satisfied"]]
    found = np.array([r["status"] == GU for r in nc_rows], float)
    # the same figures without the obstacle-free count ([ft-path-planning]: "except, of course, for no obstacles")
    with_obs = [r for r in rows if int(r["count"]) > 0]
    nc_obs = np.array([r["status"] == GU for r in with_obs if r["nc_satisfied"]], float)
    return {
        "pct_surface_found": {
            "mean": 100.0 * _mean(found),
            "std_scenarios": 100.0 * _std(found),
            "std_count_means": over_counts("pct_sc_given_nc")["std_count_means"],
            "mean_of_counts": over_counts("pct_sc_given_nc")["mean"],
            "n": len(found),
            "mean_with_obstacles": 100.0 * _mean(nc_obs),
            "std_count_means_with_obstacles": _std(np.array([p["pct_sc_given_nc"] for c, p in per.items() if c > 0], float)),
        },
        "pct_linear_paths": {k: (100.0 * v if k != "n" else v) for k, v in _two_level(rows, "straight_path_share", is_gu).items()},
        "time_surface_s": {k: (v / 1e3 if k != "n" else v) for k, v in _two_level(rows, "t_sufficient_ms", is_gu).items()},
        "time_no_surface_s": {k: (v / 1e3 if k != "n" else v) for k, v in _two_level(rows, "t_sufficient_ms", is_ns).items()},
    }


def _sound_check(rows: Sequence[dict]) -> dict:
    """What the sound motion check rejected: surfaces, scenarios with a rejection (and their
    outcomes), and the rejections by reason."""
    GU, NS = planning.STATUS_GUARANTEED, planning.STATUS_NO_SURFACE
    rej: dict[str, int] = {}
    for r in rows:
        if r["rejections"]:
            for k, v in json.loads(r["rejections"]).items():
                rej[k] = rej.get(k, 0) + int(v)
    rb = _arr(rows, "rejected_by_sound_check")
    return {
        "surfaces_rejected": int(np.nansum(rb)),
        "scenarios_with_rejection": int(np.nansum(rb > 0)),
        "no_surface_with_rejection": int(sum(1 for r in rows if r["status"] == NS and (r["rejected_by_sound_check"] or 0) > 0)),
        "guaranteed_after_rejection": int(sum(1 for r in rows if r["status"] == GU and (r["rejected_by_sound_check"] or 0) > 0)),
        "rejections": dict(sorted(rej.items())),
    }
