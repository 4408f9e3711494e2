"""The study beside the paper: the path-planning paper's published figures and the differences that exceed their spread.

The figures are those of "A Computational Feasibility Study of Failure-Tolerant Path Planning"
([ft-path-planning]), Section IV, Tables I-III, and the summary of Section V, as transcribed in
``docs/study/paper-002-tables.json`` (tests/study/test_study.py checks these constants against that file).
"""

from __future__ import annotations

import math

#: where the figures below come from (printed at the top of every report)
PAPER_SOURCE = (
    "A Computational Feasibility Study of Failure-Tolerant Path Planning ([ft-path-planning]), "
    "Section IV, Tables I-III and Section V; transcribed in docs/study/paper-002-tables.json"
)
#: Table I: figure -> (mean, std); lengths [deg], time [ms]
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
#: Table III (given the NC): figure -> (mean, std); shares [%], times [s]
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
#: the paper's set-up, for the reader
PAPER_SETUP = {"scenarios_per_count": 1000, "hardware": "dual Intel Xeon, 2.4 GHz", "manifold_step_deg": 2}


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
    out = _std_differences(
        agg["table_I"],
        PAPER_TABLE_I,
        (
            ("length_Ms_deg", "Table I: length of M_s [deg]"),
            ("length_Mg_deg", "Table I: length of M_g [deg]"),
            ("time_Ms_Mg_ms", "Table I: time for M_s and M_g [ms]"),
        ),
    )
    out += _std_differences(
        agg["table_III"],
        PAPER_TABLE_III,
        (
            ("pct_surface_found", "Table III: % S found given NC"),
            ("pct_linear_paths", "Table III: % linear paths on S"),
            ("time_surface_s", "Table III: time to compute S [s]"),
            ("time_no_surface_s", "Table III: time to not find S [s]"),
        ),
    )
    out += _table_II_differences(agg["per_count"])
    out += _summary_differences(agg["summary"])
    return out


def _std_differences(table: dict, paper: dict, labels) -> list[dict]:
    """The figures of ``table`` (Table I or III: ``key -> {"mean": ...}``) farther from the paper's
    mean than the paper's std, in the order of ``labels`` ((key, label) pairs)."""
    out = []
    for key, label in labels:
        pm, ps = paper[key]
        ours = table[key]["mean"]
        if math.isfinite(ours) and abs(ours - pm) > ps:
            out.append({"key": key, "what": label, "ours": ours, "paper": pm, "spread": ps, "sigmas": abs(ours - pm) / ps})
    return out


def _table_II_differences(per: dict) -> list[dict]:
    """Table II's differences: per obstacle count the shares (% cases NC, % of M_s meeting NC) beyond
    twice the binomial spread, then one entry per time column whose counts differ by more than 2x."""
    out = []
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
    return out


def _summary_differences(s: dict) -> list[dict]:
    """Sec. V's differences: the shares of cases with a path beyond twice the binomial spread, then the
    mean times off by more than a factor of two."""
    out = []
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
