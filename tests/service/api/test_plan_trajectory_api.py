"""POST /v1/plans/trajectory and ``ftplan plan-trajectory``: the guaranteed plan's paths timed
(TOPP-RA), checked here against the limits and the polyline; 409 for a plan that is not
guaranteed, 422 problem+json for bad limits (never a 500)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fastapi.testclient import TestClient

import ftplan.service.cli.main as cli
from ftplan.service.app import create_app
from ftplan.service.settings import Settings

PLAN = {"robot": {"preset": "planar3-100"}, "start": [150, 0], "goal": [100, 120], "options": {"time_limit_s": 30}}
URL = "/v1/plans/trajectory?time_limit_s=30"


@pytest.fixture(scope="module")
def client():
    app = create_app(Settings(workers=1, max_queue=2, warm_workers=False, max_time_limit_s=30, default_time_limit_s=30))
    with TestClient(app) as c:
        yield c


def _segment_distance(Q: np.ndarray, path: np.ndarray) -> float:
    A, B = path[:-1], path[1:]
    D = B - A
    t = np.clip(np.einsum("ksj,sj->ks", Q[:, None] - A[None], D) / np.maximum((D * D).sum(1), 1e-300), 0, 1)
    return float(np.linalg.norm(Q[:, None] - (A[None] + t[..., None] * D[None]), axis=2).min(axis=1).max())


def _check(traj: dict, path: list, vmax: list, amax: list) -> None:
    s = traj["samples"]
    q, qd, qdd = np.array(s["q"]), np.array(s["qd"]), np.array(s["qdd"])
    assert _segment_distance(q, np.array(path)) <= 1e-9
    assert np.all(np.abs(qd) <= np.array(vmax) * (1 + 1e-6)) and np.all(np.abs(qdd) <= np.array(amax) * (1 + 1e-6))
    assert np.all(qd[[0, -1]] == 0) and np.all(np.diff(s["t"]) > 0) and s["t"][-1] == pytest.approx(traj["duration"])
    points = traj["joint_trajectory"]["points"]
    assert len(points) == len(s["t"]) and points[-1]["positions"] == s["q"][-1]
    stamps = [p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in points]
    assert np.allclose(stamps, s["t"], atol=1e-9)


@pytest.mark.slow
def test_nominal_and_recoveries_are_timed(client):
    body = {**PLAN, "timing": {"acceleration_limits": [3, 3, 3], "samples_dt": 0.02,
                               "failures": [{"joint": 0, "at": 0.3}, {"joint": 2, "at": 0.6}]}}
    r = client.post(URL, json=body)
    assert r.status_code == 200, r.text
    d = r.json()
    assert d["status"] == "guaranteed" and d["joint_names"] == ["joint0", "joint1", "joint2"]
    lim = d["limits"]
    assert lim["velocity"] == [1.0, 1.0, 1.0] and lim["acceleration"] == [3.0, 3.0, 3.0]
    assert lim["limits_source"] == {"velocity": "default: 1 rad/s (a planar robot carries no velocity limits)", "acceleration": "request"}
    _check(d["nominal"], d["path"], lim["velocity"], lim["acceleration"])
    plan = client.post("/v1/plans?time_limit_s=30", json=PLAN).json()
    assert d["path"] == plan["path"]  # the plan's path, unchanged
    assert len(d["recoveries"]) == 2
    for f, rec in zip(body["timing"]["failures"], d["recoveries"]):
        _check(rec["trajectory"], rec["path"], lim["velocity"], lim["acceleration"])
        assert rec["locked_joint"] == f["joint"] and all(q[f["joint"]] == rec["locked_value"] for q in rec["trajectory"]["samples"]["q"])
    single = client.post("/v1/plans/recovery?time_limit_s=30", json={**PLAN, "failure": body["timing"]["failures"][1]}).json()
    assert single["path"] == d["recoveries"][1]["path"]


def _problem(r, status: int) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    return r.json()


@pytest.mark.slow
def test_not_guaranteed_is_409(client):
    body = {**PLAN, "obstacles": [{"type": "circle", "center": [0, 0], "radius": 10}]}
    assert "not guaranteed" in _problem(client.post(URL, json=body), 409)["detail"]


@pytest.mark.parametrize(
    ("timing", "needle"),
    [
        ({"velocity_limits": [1, 1]}, "velocity_limits has 2 values but the robot has 3 joints"),
        ({"acceleration_limits": [1, 1, 1, 1]}, "acceleration_limits has 4 values"),
        ({"velocity_limits": [1, 0, 1]}, "velocity_limits"),
        ({"acceleration_limits": [1, -1, 1]}, "acceleration_limits"),
        ({"velocity_limits": [1, "1e400", 1]}, "velocity_limits"),
        ({"samples_dt": 0}, "samples_dt"),
        ({"failures": [{"joint": 5, "at": 0.5}]}, "timing.failures[0] joint 5 does not exist"),
        ({"velocity_limits": [0.001, 0.001, 0.001], "samples_dt": 0.001}, "samples"),
    ],
)
def test_bad_timing_is_422(client, timing, needle):
    text = json.dumps({**PLAN, "timing": timing}).replace('"1e400"', "1e400")
    r = client.post(URL, content=text, headers={"content-type": "application/json"})
    assert needle in json.dumps(_problem(r, 422))


@pytest.mark.slow
def test_the_cli_runs_the_operation(tmp_path, capsys):
    f = tmp_path / "req.json"
    f.write_text(json.dumps({**PLAN, "timing": {"velocity_limits": [0.5, 0.5, 0.5]}}))
    assert cli.main(["plan-trajectory", str(f)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["limits"]["limits_source"]["velocity"] == "request" and d["nominal"]["duration"] > 0
