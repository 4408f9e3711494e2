"""Reliability: schemathesis against the live service (seeded, small), injected faults (IPOPT not
converging, NaN kinematics, a worker killed mid-request, a client disconnecting), and hypothesis
properties of the solver's invariants."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time
from pathlib import Path

import casadi as ca
import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from live_server import live_server
from scenarios import tip

from ftplan import solver
from ftplan.service import operations
from ftplan.service import schemas as S
from ftplan.service.app import create_app
from ftplan.service.settings import Settings
from ftplan.solver.errors import SolverFailedError
from ftplan.study import draw_scenario

ROOT = Path(__file__).resolve().parents[3]
BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def live():
    with live_server(FTPLAN_WORKERS="2", FTPLAN_MAX_QUEUE="64", FTPLAN_LOG_LEVEL="WARNING") as url:
        yield url


# ------------------------------------------------------------------ generated bad input
@pytest.mark.slow
def test_schemathesis_seeded_run_has_no_failures(live):
    cmd = [str(BIN / "schemathesis"), "run", str(ROOT / "openapi" / "openapi.json"), "--url", live,
           "--checks", "not_a_server_error,status_code_conformance,content_type_conformance,response_schema_conformance,"
           "negative_data_rejection", "-n", "8", "--seed", "20261214", "--mode", "all"]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-4000:]
    assert "passed" in r.stdout


# ------------------------------------------------------------------------------- faults
def test_ipopt_not_converging_falls_back_to_sampled_extremes(monkeypatch):
    """IPOPT stopped after one iteration: the boxes keep the sampled extremes, flagged unrefined."""
    import ftplan.solver.manifolds.bounds as bounds

    robot = solver.preset("planar3")
    kin = solver.kinematics(robot)
    th = ca.SX.sym("t", 3)
    xp = ca.SX.sym("xp", 2)
    c = ca.SX.sym("c", 3)
    bad = ca.nlpsol("bad", "ipopt", {"x": th, "p": ca.vertcat(xp, c), "f": ca.dot(c, th), "g": kin.residual(th, xp)},
                    {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": 1})
    monkeypatch.setitem(bounds._NLP_CACHE, robot.key, bad)
    sm = solver.self_motion(robot, np.array([1.5, 0.2]))
    for comp, box in zip(sm.components, solver.manifold_boxes(robot, sm)):
        assert not all(e.refined for e in box.minima + box.maxima)
        U = comp.unwrapped(robot)
        for i in range(3):
            if not box.minima[i].refined:
                assert box.minima[i].value == pytest.approx(U[:, i].min())
    resp = operations.self_motion_op(S.SelfMotionRequest(robot={"preset": "planar3"}, target=[1.5, 0.2]))
    assert not all(c.bounds_refined for c in resp.components)


def test_nan_kinematics_is_a_clear_error(monkeypatch):
    robot = solver.planar_robot([1.0, 2.0, 1.5], name="nan-test")
    kin = solver.kinematics(robot)
    q = ca.SX.sym("q", 3)
    x = ca.SX.sym("x", 2)
    monkeypatch.setitem(kin.__dict__, "newton_ik", ca.Function("nan_ik", [q, x], [q * np.nan]))
    kin._maps.clear()
    with pytest.raises(SolverFailedError, match="NaN"):
        solver.self_motion(robot, np.array([1.0, 1.0]))


@pytest.fixture(scope="module")
def client():
    app = create_app(Settings(workers=1, max_queue=4, warm_workers=False))
    with TestClient(app) as c:
        yield c, app


@pytest.mark.slow
def test_worker_killed_mid_request(client):
    c, app = client
    pool = app.state.pool
    out = {}

    def slow():
        out["r"] = c.post("/v1/workspace-map?time_limit_s=20",
                          json={"robot": {"preset": "planar3"}, "x_range": [-2.9, 2.9], "y_range": [-2.9, 2.9], "nx": 40, "ny": 40})

    t = threading.Thread(target=slow)
    t.start()
    for _ in range(200):
        if pool.busy:
            break
        time.sleep(0.02)
    time.sleep(0.3)
    pool._workers[0].process.kill()
    t.join(timeout=60)
    r = out["r"]
    assert r.status_code == 500 and r.headers["content-type"].startswith("application/problem+json")
    assert "died" in r.json()["detail"] and r.json()["type"].endswith("worker-died")
    ok = c.post("/v1/failure-tolerance", json={"robot": {"preset": "planar3"}, "configurations": [[0.1, 0.2, 0.3]]})
    assert ok.status_code == 200
    assert c.get("/readyz").status_code == 200


@pytest.mark.slow
def test_client_disconnecting_mid_request(live):
    slow = {"robot": {"preset": "planar3"}, "x_range": [-2.9, 2.9], "y_range": [-2.9, 2.9], "nx": 30, "ny": 30}
    for _ in range(3):
        with pytest.raises(httpx.TimeoutException):
            httpx.post(live + "/v1/workspace-map?time_limit_s=5", json=slow, timeout=0.3)
    # the server keeps answering correctly, and the workers come back to the pool
    r = httpx.post(live + "/v1/failure-tolerance?time_limit_s=60",
                   json={"robot": {"preset": "planar3"}, "configurations": [[0.1, 0.2, 0.3]]}, timeout=120)
    assert r.status_code == 200 and len(r.json()["k_fm"]) == 1
    deadline = time.time() + 120
    while time.time() < deadline:
        m = httpx.get(live + "/metrics").text
        busy = float(next(line.split()[-1] for line in m.splitlines() if line.startswith("ftplan_workers_busy")))
        if busy == 0:
            break
        time.sleep(0.5)
    assert busy == 0


# ---------------------------------------------------------------------------- properties
ROBOT = solver.preset("planar3-100")


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.floats(5.0, 295.0), st.floats(-math.pi, math.pi))
def test_manifold_samples_satisfy_kinematics_and_boxes_contain_them(rho, ang):
    x = rho * np.array([math.cos(ang), math.sin(ang)])
    sm = solver.self_motion(ROBOT, x)
    for comp, box in zip(sm.components, solver.manifold_boxes(ROBOT, sm)):
        assert np.max(np.linalg.norm(tip(comp.samples) - x, axis=1)) < 1e-6
        for i in range(3):
            lo, hi = box.bounds[i]
            assert lo <= hi
            # the arc from lo, measured from 1e-9 before it (a sample 1e-16 below lo across the +-pi seam is inside)
            v = lo - 1e-9 + (comp.samples[:, i] - lo + 1e-9) % (2 * math.pi)
            assert np.all(v <= hi + 1e-9)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10**6), st.integers(0, 2), st.floats(0.0, 1.0), st.sampled_from([0, 4, 8]))
def test_recoveries_keep_the_joint_and_end_at_the_goal(seed, joint, at, n_obs):
    xs, g, c, r = draw_scenario(np.random.default_rng(seed), n_obs)
    p = solver.plan(ROBOT, xs, g, solver.Obstacles(c.reshape(-1, 2), r))
    if p.status != "guaranteed":
        return
    rec = solver.recovery_path(p, joint, at=at)
    assert np.all(rec.path[:, joint] == rec.locked_value)
    assert np.linalg.norm(tip(rec.path[-1])[0] - g) <= 1e-6 * 300


@pytest.mark.slow
@settings(max_examples=10, deadline=None)
@given(st.integers(0, 10**6))
def test_identical_requests_identical_responses(seed):
    xs, g, c, r = draw_scenario(np.random.default_rng(seed), 6)
    body = {"robot": {"preset": "planar3-100"}, "start": xs.tolist(), "goal": g.tolist(),
            "obstacles": [{"type": "circle", "center": cc.tolist(), "radius": float(rr)} for cc, rr in zip(c, r)]}
    a = json.loads(operations.plan_op(S.PlanRequest.model_validate(body)).model_dump_json())
    b = json.loads(operations.plan_op(S.PlanRequest.model_validate(body)).model_dump_json())
    a.pop("timings_ms"), b.pop("timings_ms")
    assert a == b
