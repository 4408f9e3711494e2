"""Regression tests of the HTTP reliability findings (docs/reliability.md, "HTTP limits"): the body
cap on streamed bodies, authentication before the body and before routing, every response counted
and logged with its request id (500s included), trajectory step bounds, strict numbers, 400 for
malformed JSON, no slash redirects, HEAD, problem type URIs and codes."""

from __future__ import annotations

import asyncio
import json
import logging
import socket
from urllib.parse import urlsplit

import numpy as np
import pytest
from fastapi.testclient import TestClient
from live_server import live_server

from ftplan.service import operations
from ftplan.service import schemas as S
from ftplan.service.api.problems import pool_problem
from ftplan.service.app import create_app
from ftplan.service.figures.data import obstacles_out
from ftplan.service.pool import PoolTimeout
from ftplan.service.settings import Settings
from ftplan.solver import control
from ftplan.solver.errors import InvalidInputError

PLAN = {"robot": {"preset": "planar3-100"}, "start": [150, 0], "goal": [100, 120]}
TRAJ = {"robot": {"preset": "planar3"}, "task_points": [[1.2, 0.3], [1.0, 0.8]], "start_configuration": [0.5, -0.6, -1.5]}
MiB = 1 << 20


@pytest.fixture(scope="module")
def client():
    app = create_app(Settings(workers=1, max_queue=4, warm_workers=False, default_time_limit_s=30))
    with TestClient(app) as c:
        yield c


@pytest.fixture(scope="module")
def keyed():
    app = create_app(Settings(workers=1, warm_workers=False, api_keys="k1"))
    with TestClient(app) as c:
        yield c


def _problem(r, status: int, code: str) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.headers["x-request-id"]
    body = r.json()
    assert body["code"] == code and body["type"] == f"/problems/{code}" and body["status"] == status
    assert body["request_id"] == r.headers["x-request-id"]
    return body


def _count(client, status: int) -> float:
    """Sum of ftplan_requests_total over routes for one status (Prometheus text format)."""
    total = 0.0
    for line in client.get("/metrics").text.splitlines():
        if line.startswith("ftplan_requests_total{") and f'status="{status}"' in line:
            total += float(line.split()[-1])
    return total


# ---------------------------------------------------------------- 1. body cap, auth before the body
def _asgi_call(app, method: str, path: str, headers: list[tuple[bytes, bytes]], body: bytes):
    """Call the ASGI app directly; returns (status, bytes of the body the app asked for)."""
    pulled: list[bytes] = []
    sent: list[dict] = []

    async def receive():
        chunk = body[len(b"".join(pulled)):][: 64 * 1024]
        pulled.append(chunk)
        more = len(b"".join(pulled)) < len(body)
        return {"type": "http.request", "body": chunk, "more_body": more}

    async def send(message):
        sent.append(message)

    scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": method, "scheme": "http",
             "path": path, "raw_path": path.encode(), "query_string": b"", "root_path": "", "headers": headers,
             "client": ("127.0.0.1", 1), "server": ("127.0.0.1", 80)}
    asyncio.run(app(scope, receive, send))
    return sent[0]["status"], sum(len(c) for c in pulled)


def test_unauthenticated_request_is_refused_before_its_body_is_read():
    app = create_app(Settings(workers=1, warm_workers=False, api_keys="k1"))
    body = json.dumps(PLAN).encode() + b" " * (4 * MiB)
    status, read = _asgi_call(app, "POST", "/v1/plans", [(b"content-type", b"application/json")], body)
    assert status == 401 and read == 0


def test_content_length_over_the_cap_is_413_before_the_body_is_read():
    app = create_app(Settings(workers=1, warm_workers=False))
    body = b"{" + b" " * (2 * MiB)
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    status, read = _asgi_call(app, "POST", "/v1/plans", headers, body)
    assert status == 413 and read == 0


def test_chunked_body_over_the_cap_is_cut_at_the_cap():
    app = create_app(Settings(workers=1, warm_workers=False))
    body = json.dumps(PLAN).encode()[:-1] + b" " * (5 * MiB) + b"}"  # a valid plan request of 5 MiB
    status, read = _asgi_call(app, "POST", "/v1/plans", [(b"content-type", b"application/json")], body)
    assert status == 413 and read <= MiB + 64 * 1024


@pytest.mark.slow
def test_chunked_body_through_the_test_client(client):
    def chunks():
        yield json.dumps(PLAN).encode()[:-1]
        for _ in range(5):
            yield b" " * MiB
        yield b"}"

    r = client.post("/v1/plans", content=chunks(), headers={"content-type": "application/json"})
    assert "limit" in _problem(r, 413, "body-too-large")["detail"]


def _send_until_answered(url: str, total: int, headers: str) -> tuple[int, bytes]:
    """Stream a chunked body of ``total`` bytes over a raw socket; stop when the server answers.
    Returns (bytes sent, the start of the answer)."""
    u = urlsplit(url)
    s = socket.create_connection((u.hostname, u.port), timeout=30)
    s.sendall(f"POST /v1/plans HTTP/1.1\r\nHost: {u.netloc}\r\nContent-Type: application/json\r\n"
              f"Transfer-Encoding: chunked\r\n{headers}\r\n".encode())
    chunk = b" " * (256 * 1024)
    framed = f"{len(chunk):x}\r\n".encode() + chunk + b"\r\n"
    sent = 0
    s.setblocking(False)
    answer = b""
    try:
        while sent < total and not answer:
            try:
                s.sendall(framed)
                sent += len(chunk)
            except (BlockingIOError, BrokenPipeError, ConnectionResetError):
                pass
            try:
                answer = s.recv(4096)
            except BlockingIOError:
                pass
        s.setblocking(True)
        s.settimeout(30)
        if not answer:
            answer = s.recv(4096)
    finally:
        s.close()
    return sent, answer


@pytest.fixture(scope="module")
def live_keyed():
    with live_server(FTPLAN_API_KEYS="k1", FTPLAN_LOG_LEVEL="WARNING") as url:
        yield url


@pytest.mark.slow
@pytest.mark.parametrize("auth, status", [("", b"401"), ("Authorization: Bearer k1\r\n", b"413")])
def test_live_server_answers_a_huge_chunked_body_early(live_keyed, auth, status):
    """300 MiB streamed: the answer (401 without a token, 413 with one) comes while most of the
    body is still unsent (kernel buffers hold a few MiB)."""
    sent, answer = _send_until_answered(live_keyed, 300 * MiB, auth)
    assert answer.split(b" ")[1] == status, answer[:200]
    assert sent < 64 * MiB


# ------------------------------------------ 2. odd bearer tokens; every response counted and logged
@pytest.mark.slow
def test_non_ascii_bearer_token_is_401_counted_and_has_a_request_id(keyed):
    before = _count(keyed, 401)
    r = keyed.get("/v1/robots", headers={"Authorization": b"Bearer \xe9"})
    _problem(r, 401, "unauthorized")
    r = keyed.get("/v1/robots", headers={"Authorization": "Bearer k1\u00e9".encode()})
    _problem(r, 401, "unauthorized")
    assert _count(keyed, 401) == before + 2
    assert keyed.get("/v1/robots", headers={"Authorization": "Bearer k1"}).status_code == 200


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__()
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


@pytest.mark.slow
def test_an_unhandled_exception_is_a_counted_logged_500_problem(client, monkeypatch):
    def boom():
        raise RuntimeError("bug")

    monkeypatch.setattr(operations, "robots_op", boom)
    handler = _Records()
    logging.getLogger("ftplan").addHandler(handler)
    try:
        before = _count(client, 500)
        r = client.get("/v1/robots", headers={"x-request-id": "trace-500"})
    finally:
        logging.getLogger("ftplan").removeHandler(handler)
    body = _problem(r, 500, "internal")
    assert body["request_id"] == "trace-500" and "bug" not in body["detail"]
    assert _count(client, 500) == before + 1
    access = [rec.fields for rec in handler.records if rec.getMessage() == "request" and rec.fields["request_id"] == "trace-500"]
    assert [f["status"] for f in access] == [500] and access[0]["path"] == "/v1/robots"


def test_every_error_is_counted(client):
    before = {s: _count(client, s) for s in (400, 404, 405, 413, 422)}
    client.post("/v1/plans", content=b"{", headers={"content-type": "application/json"})
    client.get("/v1/nope")
    client.delete("/v1/plans")
    client.post("/v1/plans", content=b" " * (2 * MiB), headers={"content-type": "application/json"})
    client.post("/v1/plans", json={**PLAN, "start": "x"})
    assert {s: _count(client, s) - before[s] for s in before} == {400: 1, 404: 1, 405: 1, 413: 1, 422: 1}


# ------------------------------------------------------------------------ 7. trajectory step bounds
@pytest.mark.slow
@pytest.mark.parametrize("dt", [1e-310, 5e-324, 1e-300, 5e-5])
def test_tiny_dt_is_422_stating_the_limit(client, dt):
    r = client.post("/v1/trajectories", content=json.dumps({**TRAJ, "dt": dt}), headers={"content-type": "application/json"})
    body = _problem(r, 422, "invalid-request")
    assert body["errors"][0]["loc"][-1] == "dt" and "0.0001" in body["detail"]


def test_step_cap_is_checked_before_the_solver(client, monkeypatch):
    def never(*args, **kwargs):
        raise AssertionError("the solver ran")

    monkeypatch.setattr(control, "trajectory", never)
    req = S.TrajectoryRequest.model_validate({**TRAJ, "task_points": [[1.2, 0.3]] * 20, "dt": 1e-4})
    with pytest.raises(InvalidInputError, match=f"the limit is {S.MAX_TRAJECTORY_STEPS}"):
        operations.trajectory_op(req)
    r = client.post("/v1/trajectories", json={**TRAJ, "task_points": [[1.2, 0.3]] * 20, "dt": 1e-4})
    assert str(S.MAX_TRAJECTORY_STEPS) in _problem(r, 422, "invalid-input")["detail"]


def test_step_bound_holds_for_a_real_trajectory():
    """The bound ``(2 K + [failure]) T / dt`` against the steps the controller really took."""
    for failure in (None, {"joint": 1, "time": 0.3}):
        req = S.TrajectoryRequest.model_validate({**TRAJ, "dt": 0.02, "failure": failure})
        tr = operations.trajectory_op(req)
        steps = len(tr.times) - 1
        assert 0 < steps <= operations.trajectory_steps_bound(2, 0.02, failure is not None)
        assert tr.times[-1] <= (4 + (failure is not None)) * operations.SEGMENT_TIME_S + 1e-9


@pytest.mark.slow
def test_identical_trajectories_differ_only_in_timings(client):
    a, b = (client.post("/v1/trajectories", json=TRAJ).json() for _ in range(2))
    for t in (a, b):
        assert set(t["timing_qp_us"]) == {"median", "max"}
        t.pop("timing_ms"), t.pop("timing_qp_us")
    assert a == b


# ------------------------------------------------------------------------------------ 9. smaller
@pytest.mark.parametrize("target", [["1.2", "0.3"], [True, False], [1, "0"]])
def test_numbers_are_strict(client, target):
    r = client.post("/v1/self-motion", json={"robot": {"preset": "planar3"}, "target": target})
    _problem(r, 422, "invalid-request")


def test_ints_are_still_numbers_and_other_strict_fields(client):
    assert client.post("/v1/plans", json=PLAN).json()["status"] == "guaranteed"  # [150, 0]: ints
    bad = [{"nx": "3"}, {"nx": True}, {"x_range": [0, "1"]}]
    for extra in bad:
        body = {"robot": {"preset": "planar3"}, "x_range": [0.1, 2.9], "y_range": [0, 1], "nx": 2, "ny": 2, **extra}
        _problem(client.post("/v1/workspace-map", json=body), 422, "invalid-request")


@pytest.mark.slow
def test_malformed_json_is_400_and_authentication_comes_first(client, keyed):
    r = client.post("/v1/plans", content=b'{"robot": ', headers={"content-type": "application/json"})
    assert "not valid JSON" in _problem(r, 400, "malformed-body")["detail"]
    _problem(keyed.post("/v1/plans", content=b'{"robot": ', headers={"content-type": "application/json"}), 401, "unauthorized")
    r = keyed.post("/v1/plans", content=b'{"robot": ', headers={"content-type": "application/json", "Authorization": "Bearer k1"})
    _problem(r, 400, "malformed-body")


@pytest.mark.slow
def test_no_slash_redirects_and_authentication_first(client, keyed):
    r = client.post("/v1/plans/", json=PLAN, headers={"Host": "evil.example"}, follow_redirects=False)
    _problem(r, 404, "not-found")
    assert "location" not in r.headers
    r = keyed.post("/v1/plans/", json=PLAN, headers={"Host": "evil.example"}, follow_redirects=False)
    _problem(r, 401, "unauthorized")
    assert "location" not in r.headers
    _problem(keyed.delete("/v1/plans"), 401, "unauthorized")


def test_head_is_allowed(client):
    for path in ("/livez", "/readyz", "/v1/robots"):
        r = client.head(path)
        assert r.status_code == 200 and r.content == b"", path


def test_a_leading_bom_is_accepted(client):
    body = b"\xef\xbb\xbf" + json.dumps({"robot": {"preset": "planar3"}, "configurations": [[0.1, 0.2, 0.3]]}).encode()
    r = client.post("/v1/failure-tolerance", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 200 and len(r.json()["k_fm"]) == 1


def test_request_id_is_echoed_only_when_it_is_a_short_token(client):
    assert client.get("/livez", headers={"x-request-id": "abc-1"}).headers["x-request-id"] == "abc-1"
    rid = client.get("/livez", headers={"x-request-id": "x" * 500}).headers["x-request-id"]
    assert rid != "x" * 500 and len(rid) == 32


# ----------------------------------------------------------- the 504 says what happened (pool phases)
@pytest.mark.slow
@pytest.mark.parametrize("phase, needle", [("running", "ran past its time budget of 2.5 s"),
                                           ("queued", "waited in the queue past its time budget of 2.5 s")])
def test_pool_timeout_detail_names_the_phase(phase, needle):
    problem = pool_problem(PoolTimeout(phase, 2.5, 2.5), 99.0)  # the pool's budget wins over the request's
    assert problem.status == 504 and needle in problem.detail


@pytest.mark.slow
def test_workspace_figure_is_drawn_from_the_solver_joint_points():
    """The figure data's joint points are the planar forward kinematics of the plan's path (closed form)."""
    fig = operations.plan_workspace_figure_op(S.PlanRequest.model_validate(PLAN))
    path = np.asarray(fig.plan.path)
    phi = np.cumsum(path, axis=1)
    tip = 100.0 * np.stack([np.cos(phi).sum(1), np.sin(phi).sum(1)], axis=1)
    assert np.allclose(fig.tip_path, tip, atol=1e-9) and fig.reach == 300.0
    assert np.allclose(np.asarray(fig.poses)[:, 0], 0.0) and len(fig.poses) == min(len(path), 12)
    # a spatial arm gets the 3-D figure's data (its collision model and the obstacles), not an error
    from ftplan.solver import preset
    from ftplan.solver.geometry.work_cells import generate_cell

    cell = generate_cell(preset("panda"), "bin", 2, goals=1)
    spatial = operations.plan_workspace_figure_op(S.PlanRequest.model_validate({
        "robot": {"preset": "panda"}, "start_configuration": cell.start_configuration.tolist(), "goal": cell.goals[0].tolist(),
        "obstacles": [o.model_dump(exclude_none=True) for o in obstacles_out(cell.scene)]}))
    assert isinstance(spatial, S.PlanFigure) and spatial.spatial is not None
    assert spatial.spatial.links == list(preset("panda").collision_model().link) and len(spatial.spatial.obstacles) == 5
