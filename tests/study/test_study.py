"""The 002 study runner: the scenario protocol (seeded, statistically checked), a smoke study whose
report tables are parsed back and compared with aggregates recomputed here from the CSV, resume
after an interruption, error rows, the command line, and a dask LocalCluster run (also with a
worker that dies) equal to the process-pool run."""

from __future__ import annotations

import argparse
import csv
import functools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from ftplan import study
from ftplan.solver import planning
from ftplan.solver.errors import TimeBudgetExceededError
from ftplan.study import runner as study_cli

#: 002's figures as transcribed from the paper ("A Computational Feasibility Study of Failure-Tolerant Path Planning")
REFERENCE = Path(__file__).resolve().parents[2] / "docs" / "study" / "paper-002-tables.json"
COUNTS = list(range(0, 21, 2))


# ------------------------------------------------------------------------ the protocol
def test_scenarios_are_seeded_and_independent_of_order():
    a = study.scenario(0, 6, 17)
    b = study.scenario(0, 6, 17)
    assert a.id == b.id == "c06-i00017"
    np.testing.assert_array_equal(a.start, b.start)
    np.testing.assert_array_equal(a.goal, b.goal)
    np.testing.assert_array_equal(a.centers, b.centers)
    for other in (study.scenario(1, 6, 17), study.scenario(0, 8, 17), study.scenario(0, 6, 18)):
        assert not np.array_equal(a.goal, other.goal)
    # the row order is index-major and a smaller study is a prefix (per count) of a larger one
    keys = study.study_keys([0, 2], 3)
    assert keys == [(0, 0), (2, 0), (0, 1), (2, 1), (0, 2), (2, 2)]
    assert set(study.study_keys([0, 2], 2)) <= set(keys)
    with pytest.raises(ValueError):
        study.scenario(0, -1, 0)
    with pytest.raises(ValueError):
        study.draw_scenario(np.random.default_rng(0), -2)


def test_draw_scenario_gives_002_obstacles():
    """The one generator of 002 scenarios (used by the study, the tests and the benchmarks): radius-20
    obstacles, as many as asked, within the 300-disk; start and goal as in the protocol."""
    rng = np.random.default_rng(11)
    for count in (0, 1, 7, 20):
        xs, g, c, r = study.draw_scenario(rng, count)
        assert xs.shape == g.shape == (2,) and c.shape == (count, 2) and r.shape == (count,)
        assert np.all(r == 20.0) and np.all(np.linalg.norm(c, axis=1) <= 300)
        assert 100 <= xs[0] <= 200 and xs[1] == 0 and np.linalg.norm(g) <= 300 and np.linalg.norm(g - xs) <= 200


def test_scenario_geometry_follows_002():
    n = 1000
    scs = [study.scenario(3, 20, i) for i in range(n)]
    starts = np.array([s.start for s in scs])
    goals = np.array([s.goal for s in scs])
    assert np.all((starts[:, 0] >= 100) & (starts[:, 0] <= 200)) and np.all(starts[:, 1] == 0)
    assert np.all(np.linalg.norm(goals, axis=1) <= 300 + 1e-9)
    d = np.linalg.norm(goals - starts, axis=1)
    assert np.all(d <= 200 + 1e-9)
    # start x uniform on [100, 200]
    assert stats.kstest((starts[:, 0] - 100) / 100, "uniform").pvalue > 1e-3
    # goal directions: conditioned on reach, yet both half-planes occur about equally (symmetry in y)
    assert abs(np.mean(goals[:, 1] > 0) - 0.5) < 0.05
    for s in scs[:5]:
        obs = s.obstacles
        assert len(obs) == 20 and np.all(obs.radii == 20.0)


def test_obstacle_centres_uniform_over_the_disk_area():
    C = np.concatenate([study.scenario(5, 20, i).centers for i in range(1000)])  # 20,000 centres
    r = np.linalg.norm(C, axis=1)
    assert np.all(r <= 300)
    # area-uniform: P(r <= t) = (t / 300)^2, i.e. (r / 300)^2 ~ U[0, 1]
    assert stats.kstest((r / 300) ** 2, "uniform").pvalue > 1e-3
    # the test has power: a radius-uniform draw (r / 300 ~ U) is rejected decisively
    assert stats.kstest(r / 300, "uniform").pvalue < 1e-10
    # and the angle is uniform
    phi = np.arctan2(C[:, 1], C[:, 0])
    assert stats.kstest((phi + np.pi) / (2 * np.pi), "uniform").pvalue > 1e-3
    # the mean radius of an area-uniform point is 2/3 of the disk's (variance 300^2/2 - 200^2 = 5000)
    assert abs(r.mean() - 200) < 4 * np.sqrt(5000 / len(r))


def test_paper_figures_match_the_transcription():
    """The PAPER_* constants (compared with in every report) against the in-repo transcription of 002."""
    ref = json.loads(REFERENCE.read_text())
    t1 = ref["table_I_self_motion_manifolds"]
    assert study.PAPER_TABLE_I == {
        "length_Ms_deg": (t1["length_Ms_deg"]["mean"], t1["length_Ms_deg"]["std"]),
        "length_Mg_deg": (t1["length_Mg_deg"]["mean"], t1["length_Mg_deg"]["std"]),
        "time_Ms_Mg_ms": (t1["time_to_compute_Ms_Mg_ms"]["mean"], t1["time_to_compute_Ms_Mg_ms"]["std"]),
    }
    assert study.PAPER_TABLE_II == {row[0]: tuple(row[1:]) for row in ref["table_II_necessary_condition"]["rows"]}
    t3 = ref["table_III_sufficient_condition_given_nc"]
    assert study.PAPER_TABLE_III == {
        "pct_surface_found": (t3["pct_failure_surface_found"]["mean"], t3["pct_failure_surface_found"]["std"]),
        "pct_linear_paths": (t3["pct_linear_paths_on_surface"]["mean"], t3["pct_linear_paths_on_surface"]["std"]),
        "time_surface_s": (t3["time_to_compute_surface_s"]["mean"], t3["time_to_compute_surface_s"]["std"]),
        "time_no_surface_s": (t3["time_to_not_find_surface_s"]["mean"], t3["time_to_not_find_surface_s"]["std"]),
    }
    s = ref["summary_text"]
    assert study.PAPER_SUMMARY == {
        "pct_paths_0": s["pct_paths_exist_0_obstacles"],
        "pct_paths_20": s["pct_paths_exist_20_obstacles"],
        "time_no_path_s": s["mean_time_no_path_s"],
        "time_surface_found_s": s["mean_time_surface_found_s"],
        "time_undetermined_s": s["mean_time_undetermined_s"],
    }
    assert "docs/study/paper-002-tables.json" in study.PAPER_SOURCE


@pytest.mark.slow
def test_the_study_protocol_is_pure_solver_code():
    """Importing the study protocol loads no plotting, HTTP or schema library and nothing of the service."""
    code = (
        "import sys\n"
        "import ftplan.study\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('matplotlib', 'fastapi', 'pydantic') or m.startswith('ftplan.service')]\n"
        "print(bad)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_joint_conventions_build_limited_robots():
    assert study.study_robot("continuous").continuous.all()
    pm = study.study_robot("pm180")
    assert not pm.continuous.any() and np.allclose(pm.lower, -np.pi) and np.allclose(pm.upper, np.pi)
    z = study.study_robot("0to360")
    assert np.allclose(z.lower, 0) and np.allclose(z.upper, 2 * np.pi)
    with pytest.raises(ValueError):
        study.study_robot("wrapped")


# ---------------------------------------------------------------------- single scenarios
def test_a_raising_scenario_is_a_row_not_a_crash(monkeypatch):
    sc = study.scenario(0, 0, 0)
    robot = study.study_robot("continuous")
    # a time budget too small for the pair search: TimeBudgetExceededError -> status time_budget
    row = study.run_scenario(sc, robot, "continuous", study.StudyOptions(time_limit_s=1e-9))
    if row["status"] != planning.STATUS_NC_FAILED:
        assert row["status"] == study.STATUS_TIME_BUDGET and "time budget" in row["message"]
        assert row["nc_satisfied"] is True and row["wall_ms"] > 0
        try:  # a planner that attaches its partial stats to the stop: the row carries them
            planning.plan(robot, sc.start, sc.goal, sc.obstacles, study.StudyOptions(time_limit_s=1e-9).plan_options())
        except TimeBudgetExceededError as exc:
            if isinstance(exc.data.get("stats"), dict):
                assert math.isfinite(row["Ms_length_deg"]) and math.isfinite(row["t_manifolds_ms"])

    def boom(*a, **k):
        raise RuntimeError("synthetic failure")

    monkeypatch.setattr(planning, "plan", boom)
    row = study.run_scenario(sc, robot, "continuous", study.StudyOptions())
    assert row["status"] == study.STATUS_ERROR and "synthetic failure" in row["message"]


def test_the_study_runs_002s_surface_method():
    opts = study.StudyOptions().plan_options()
    assert getattr(opts, "method", "surface") == "surface"
    row = study.run_chunk([(4, 0)], 0, "continuous", {})[0]
    assert row["method"] == "surface" and row["status"] in study.STATUSES


def test_row_round_trips_through_csv(tmp_path):
    rows = study.run_chunk([(0, 1), (20, 1)], 0, "continuous", {})
    w = study.RowWriter(tmp_path / "x.csv")
    w.write(rows)
    w.close()
    back = study.read_rows(tmp_path / "x.csv")
    assert [r["id"] for r in back] == ["c00-i00001", "c20-i00001"]
    for a, b in zip(rows, back):
        for k in study.COLUMN_NAMES:
            va, vb = a[k], b[k]
            if isinstance(va, float) and math.isnan(va):
                assert isinstance(vb, float) and math.isnan(vb)
            else:
                assert va == vb, k


# ----------------------------------------------------------------------- report parsing
def _tables(md: str) -> dict[str, list[list[str]]]:
    """First Markdown table after each '## ' heading: heading -> rows of cells (header first)."""
    out: dict[str, list[list[str]]] = {}
    head = None
    for line in md.splitlines():
        if line.startswith("## "):
            head = line[3:].strip()
            continue
        if head and line.startswith("|") and not line.startswith("|---"):
            if head in out and out[head] is None:
                continue
            out.setdefault(head, []).append([c.strip() for c in line.strip().strip("|").split("|")])
        elif head in out and out[head] and not line.startswith("|"):
            head = None
    return out


def _num(cell: str) -> float:
    return math.nan if cell in ("–", "") else float(cell)


def _close(cell: str, value: float, nd: int) -> bool:
    if not math.isfinite(value):
        return cell == "–"
    return abs(_num(cell) - value) <= 0.5 * 10**-nd + 1e-9


def _recompute(csv_path: Path) -> dict:
    """Aggregates straight from the CSV (plain csv module, no solver code)."""
    with open(csv_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    per: dict[int, dict] = {}
    f = lambda r, k: float(r[k]) if r[k] != "" else math.nan  # noqa: E731
    mean = lambda xs: float(np.mean(xs)) if len(xs) else math.nan  # noqa: E731
    for c in sorted({int(r["count"]) for r in rows}):
        g = [r for r in rows if int(r["count"]) == c]
        known = [r for r in g if r["nc_satisfied"] != ""]
        nc = [r for r in known if r["nc_satisfied"] == "1"]
        no = [r for r in known if r["nc_satisfied"] == "0"]
        per[c] = {
            "n": len(g),
            "status": {s: sum(r["status"] == s for r in g) for s in study.STATUSES},
            "pct_nc": 100 * len(nc) / len(known),
            "pct_Ms_nc": 100 * mean([f(r, "Ms_nc_fraction") for r in nc]),
            "t_sat": mean([f(r, "t_necessary_ms") for r in nc]),
            "t_not": mean([f(r, "t_necessary_ms") for r in no]),
            "Ms": mean([f(r, "Ms_length_deg") for r in g]),
            "n_known": len(known),
        }
    nc_all = [r for r in rows if r["nc_satisfied"] == "1"]
    gu = [r for r in rows if r["status"] == planning.STATUS_GUARANTEED]
    return {
        "rows": rows,
        "per": per,
        "Ms_mean": mean([f(r, "Ms_length_deg") for r in rows]),
        "Ms_std_means": float(np.std([p["Ms"] for p in per.values()], ddof=1)),
        "Mg_mean": mean([f(r, "Mg_length_deg") for r in rows]),
        "pct_found": 100 * len(gu) / len(nc_all),
        "pct_linear": 100 * mean([f(r, "straight_path_share") for r in gu]),
        "rejected": int(sum(int(r["rejected_by_sound_check"] or 0) for r in rows)),
    }


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke")
    res = study_cli.run_study(out, seed=0, counts=COUNTS, per_count=2, workers=2, progress=None, command="pytest smoke")
    return out, res


@pytest.mark.slow
def test_smoke_study_report_is_filled_from_the_data(smoke):
    out, res = smoke
    assert res.complete and res.rows_total == 22 and res.report == out / "report.md"
    for f in ("fig5_obstacle_free.png", "fig6_obstacle_free_time.png", "fig7_gamma_g_length.png", "fig8_nc_sc_share.png"):
        assert (out / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / "report.md").read_text()
    assert "pytest smoke" in md and "git commit" in md and "machine" in md
    T = _tables(md)
    ref = _recompute(out / "scenarios.csv")
    # outcomes
    outc = {int(r[0]): r for r in T["Outcomes"][1:] if r[0] != "all"}
    for c, p in ref["per"].items():
        assert int(outc[c][1]) == p["n"]
        assert [int(x) for x in outc[c][2:7]] == [p["status"][s] for s in study.STATUSES]
    # Table II
    t2 = {int(r[0]): r for r in next(v for k, v in T.items() if k.startswith("Table II"))[1:]}
    paper = json.loads(REFERENCE.read_text())["table_II_necessary_condition"]["rows"]
    for c, p in ref["per"].items():
        r = t2[c]
        assert _close(r[1], p["t_sat"], 2) and _close(r[3], p["t_not"], 2)
        assert _close(r[5], p["pct_nc"], 1) and _close(r[7], p["pct_Ms_nc"], 1)
        assert int(r[9]) == p["n_known"]
        prow = next(x for x in paper if x[0] == c)
        assert [_num(r[2]), _num(r[4]), _num(r[6]), _num(r[8])] == pytest.approx(prow[1:], abs=1e-9)
    # Table I
    t1 = {r[0]: r for r in next(v for k, v in T.items() if k.startswith("Table I "))[1:]}
    assert _close(t1["Length of M_s (deg)"][1], ref["Ms_mean"], 2)
    assert _close(t1["Length of M_s (deg)"][2], ref["Ms_std_means"], 2)
    assert _close(t1["Length of M_g (deg)"][1], ref["Mg_mean"], 2)
    assert _num(t1["Length of M_s (deg)"][4]) == 1043.95 and _num(t1["Length of M_g (deg)"][5]) == 8.52
    # Table III
    t3 = {r[0]: r for r in next(v for k, v in T.items() if k.startswith("Table III"))[1:]}
    assert _close(t3["% of times S found"][1], ref["pct_found"], 2)
    assert _close(t3["% linear paths on S"][1], ref["pct_linear"], 2)
    assert _num(t3["% of times S found"][4]) == 84.23
    # sound check count
    assert f"**{ref['rejected']}**" in md


@pytest.mark.slow
def test_resume_after_interruption_gives_the_same_rows(tmp_path):
    kw = dict(seed=1, counts=[0, 6], per_count=3, workers=0, progress=None, chunk_size=2)
    full = study_cli.run_study(tmp_path / "full", **kw)
    assert full.complete
    part = tmp_path / "part"
    r1 = study_cli.run_study(part, limit=3, **kw)
    assert r1.rows_written == 3 and not r1.complete and r1.report is None
    with open(part / "scenarios.csv", "a") as fh:  # a write cut off mid-row
        fh.write("c06-i00001,6,1,1,contin")
    r2 = study_cli.run_study(part, **kw)
    assert r2.complete and r2.rows_written == 3 and r2.report is not None
    a = study.read_rows(tmp_path / "full" / "scenarios.csv")
    b = study.read_rows(part / "scenarios.csv")
    assert [r["id"] for r in a] == [r["id"] for r in b]
    assert _strip(a) == _strip(b)
    meta = json.loads((part / "study.json").read_text())
    assert [s["rows"] for s in meta["sessions"]] == [3, 3]
    # the same directory refuses another study
    with pytest.raises(study_cli.StudyConfigError):
        study_cli.run_study(part, **{**kw, "seed": 2})
    with pytest.raises(study_cli.StudyConfigError):
        study_cli.run_study(part, **{**kw, "joints": "pm180"})


def _strip(rows):
    """Rows without the machine-dependent timing columns (NaN made comparable)."""
    out = []
    for r in rows:
        out.append({k: ("nan" if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items() if k not in study.TIMING_COLUMNS})
    return out


@pytest.mark.slow
def test_cli_register_and_run(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="ftplan")
    sub = parser.add_subparsers(dest="command", required=True)
    study_cli.register(sub)
    args = parser.parse_args(
        [
            "study",
            "--per-count",
            "1",
            "--counts",
            "0:4:2",
            "--seed",
            "0",
            "--out",
            str(tmp_path),
            "--workers",
            "0",
            "--no-progress",
        ]
    )
    assert args.counts == [0, 2, 4]
    assert args.handler(args) == 0
    assert len(study.read_rows(tmp_path / "scenarios.csv")) == 3 and (tmp_path / "report.md").exists()
    # report-only regenerates; a different seed in the same directory is bad input
    args = parser.parse_args(["study", "--per-count", "1", "--counts", "0:4:2", "--out", str(tmp_path), "--report-only"])
    assert args.handler(args) == 0
    args = parser.parse_args(
        [
            "study",
            "--per-count",
            "1",
            "--counts",
            "0:4:2",
            "--seed",
            "9",
            "--out",
            str(tmp_path),
            "--workers",
            "0",
            "--no-progress",
        ]
    )
    assert args.handler(args) == 2
    assert "different study" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parser.parse_args(["study", "--counts", "9:1", "--out", str(tmp_path)])


# ------------------------------------------------------------------------------- dask
def _die_once(keys, seed, joints, options, marker):
    """A chunk function whose worker process dies the first time it sees scenario (12, 1)."""
    import os as _os
    from pathlib import Path as _Path

    from ftplan.study import run_chunk

    if (12, 1) in [tuple(k) for k in keys] and not _Path(marker).exists():
        _Path(marker).write_text("died")
        _os._exit(1)
    return run_chunk(keys, seed, joints, options)


@pytest.mark.slow
def test_local_cluster_equals_process_pool(tmp_path):
    distributed = pytest.importorskip("distributed")
    import cloudpickle
    import dask

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    kw = dict(seed=4, counts=[0, 12], per_count=3, progress=None, chunk_size=2)
    pool = study_cli.run_study(tmp_path / "pool", workers=2, **kw)
    # allowed-failures 0: a worker death fails its task at once (KilledWorker), so the runner's own
    # resubmission is what recovers the chunk
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            with distributed.Client(cluster) as client:
                plain = study_cli.run_study(tmp_path / "dask", client=client, **kw)
                marker = tmp_path / "marker"
                crash = study_cli.run_study(tmp_path / "crash", client=client, chunk_fn=functools.partial(_die_once, marker=str(marker)), **kw)
                assert marker.exists()  # a worker did die
    assert pool.complete and plain.complete and crash.complete
    a = study.read_rows(tmp_path / "pool" / "scenarios.csv")
    b = study.read_rows(tmp_path / "dask" / "scenarios.csv")
    c = study.read_rows(tmp_path / "crash" / "scenarios.csv")
    assert [r["id"] for r in a] == [study.scenario_id(*k) for k in study.study_keys([0, 12], 3)]
    assert _strip(a) == _strip(b) == _strip(c)
    assert "dask.distributed" in plain.executor
