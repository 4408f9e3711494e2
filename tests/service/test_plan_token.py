"""Plan tokens (ftplan.service.plan_token): a guaranteed plan's recovery table, signed by the
server, that POST /v1/plans/recovery takes instead of re-planning.

Checked: the token's recovery equals the re-planned recovery within 1e-9 rad for every joint at
several failure points (a planar preset among a disc, a Panda pose plan), and ends on the goal by
the tests' own forward kinematics; the token decodes to the plan's table bit for bit; a changed
character anywhere, a forged signature, another key, an expired token, or another robot's or
scene's request fields are refused with a 422 problem (never a recovery); a fresh pool worker
recovers from a token without planning (the planner is not called: counted in the worker,
patched to fail in-process), and both workers of one server accept each other's tokens."""

from __future__ import annotations

import asyncio
import json
import time

import numpy as np
import pytest
from fastapi.testclient import TestClient
from independent import panda_flange
from pydantic import ValidationError
from scenarios import min_clearance, tip

from ftplan.service import operations as ops
from ftplan.service import plan_token
from ftplan.service import schemas as S
from ftplan.service.app import create_app
from ftplan.service.pool import WorkerPool
from ftplan.service.settings import Settings
from ftplan.solver import planning
from ftplan.solver.motion.recovery_table import recovery_table, table_bytes

PLANAR = {"robot": {"preset": "planar3-100"}, "start": [150, 0], "goal": [100, 120],
          "obstacles": [{"type": "circle", "center": [-150, 50], "radius": 20}]}
DISC = (np.array([[-150.0, 50.0]]), np.array([20.0]))
#: a guaranteed Panda pose plan: from a joint state near the ready pose to the forward kinematics of a nearby one
PANDA = {"robot": {"preset": "panda", "task": "pose"}, "start_configuration": [0.3, -0.5, 0.2, -2.0, 0.3, 1.8, 0.5],
         "goal": [0.3482248740536927, 0.2365974882424917, 0.6570203841000267, -2.863329337951296, 0.06915516225799503,
                  -0.14570652513693563]}
POINTS = [0.0, 0.15, 0.4, 0.7, 1.0]


def _with_token(body: dict) -> dict:
    return {**body, "options": {"include_token": True}}


@pytest.fixture(scope="module")
def client():
    app = create_app(Settings(workers=2, max_queue=4, warm_workers=False, max_time_limit_s=60, default_time_limit_s=60))
    with TestClient(app) as c:
        yield c


@pytest.fixture(scope="module")
def tokens(client):
    out = {}
    for name, body in (("planar", PLANAR), ("panda", PANDA)):
        r = client.post("/v1/plans", json=_with_token(body))
        assert r.status_code == 200, r.text
        p = r.json()
        assert p["status"] == "guaranteed" and p["plan_token"] and p["plan_token_reason"] is None, p["reason"]
        out[name] = p
    return out


def _problem(r, status=422, code="invalid-plan-token"):
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    assert body["code"] == code, body
    return body


def _recover(client, body: dict, failures: list[dict]) -> tuple[list[dict], str]:
    r = client.post("/v1/plans/recovery", json={**body, "failures": failures})
    assert r.status_code == 200, r.text
    return r.json()["recoveries"], r.headers.get("x-ftplan-plans", "")


@pytest.mark.slow
@pytest.mark.parametrize("name, body, n", [("planar", PLANAR, 3), ("panda", PANDA, 7)])
def test_the_token_recovery_equals_the_replanned_one(client, tokens, name, body, n):
    path = np.array(tokens[name]["path"])
    failures = [{"joint": j, "at": at} for j in range(n) for at in POINTS]
    failures += [{"joint": j, "configuration": path[len(path) // 3].tolist()} for j in range(n)]
    replanned, _ = _recover(client, body, failures)
    via_token, plans = _recover(client, {"plan_token": tokens[name]["plan_token"]}, failures)
    assert plans == "0"
    for f, a, b in zip(failures, replanned, via_token):
        assert a["route"] == b["route"] == "surface" and a["locked_joint"] == b["locked_joint"] == f["joint"]
        assert b["locked_value"] == a["locked_value"]
        pa, pb = np.array(a["path"]), np.array(b["path"])
        assert pa.shape == pb.shape, f
        np.testing.assert_allclose(pb, pa, atol=1e-9, rtol=0)
        assert np.ptp(pb[:, f["joint"]]) == 0.0
        assert b["goal_error"] == pytest.approx(a["goal_error"], abs=1e-9)
        end = pb[-1]
        if name == "planar":  # the closed-form tip, and the disc kept clear (brute force on the dense path)
            np.testing.assert_allclose(tip(end)[0], body["goal"], atol=1e-6)
            assert min_clearance(pb, *DISC).min() > 0
        else:  # the Panda's flange from its DH table, written out in the tests
            np.testing.assert_allclose(panda_flange(end)[:3, 3], body["goal"][:3], atol=1e-6)
    # one failure answers one recovery, of the same shape as the re-planned answer
    single = client.post("/v1/plans/recovery", json={"plan_token": tokens[name]["plan_token"], "failure": failures[1]})
    assert single.status_code == 200 and set(single.json()) == set(replanned[1])
    np.testing.assert_allclose(single.json()["path"], via_token[1]["path"], atol=0)


@pytest.mark.slow
def test_the_plan_fields_may_come_with_the_token_and_must_be_the_plans(client, tokens):
    token = tokens["planar"]["plan_token"]
    f = {"joint": 1, "at": 0.5}
    same = client.post("/v1/plans/recovery", json={**_with_token(PLANAR), "plan_token": token, "failure": f})
    assert same.status_code == 200, same.text
    other_scene = {**PLANAR, "obstacles": [{"type": "circle", "center": [-150, 50], "radius": 21}]}
    other_goal = {**PLANAR, "goal": [100, 121]}
    for body in (other_scene, other_goal, PANDA):  # PANDA: robot B's fields with robot A's token
        assert _problem(client.post("/v1/plans/recovery", json={**body, "plan_token": token, "failure": f}))["data"]["reason"] == "mismatch"
    panda_token = tokens["panda"]["plan_token"]
    r = client.post("/v1/plans/recovery", json={**PLANAR, "plan_token": panda_token, "failure": f})
    assert _problem(r)["data"]["reason"] == "mismatch"
    partial = client.post("/v1/plans/recovery", json={"obstacles": PLANAR["obstacles"], "plan_token": token, "failure": f})
    assert "all as in the plan request" in _problem(partial, code="invalid-input")["detail"]


def _alter(token: str, i: int) -> str:
    c = token[i]
    return token[:i] + ("B" if c != "B" else "C") + token[i + 1:]


def test_a_changed_character_anywhere_is_refused(client, tokens):
    token = tokens["planar"]["plan_token"]
    f = {"joint": 0, "at": 0.3}
    dots = [i for i, c in enumerate(token) if c == "."]
    where = sorted({0, 4, dots[0] + 1, dots[1] - 1, dots[1] + 1, dots[1] + 2, (dots[1] + dots[2]) // 2, dots[2] - 1, dots[2] + 1,
                    len(token) - 2, len(token) - 1} | {int(i) for i in np.linspace(dots[1] + 1, dots[2] - 1, 25)})
    reasons = set()
    for i in where:
        with pytest.raises(plan_token.PlanTokenError) as err:
            ops.token_recovery_op(S.TokenRecoveryRequest(plan_token=_alter(token, i), failure=S.Failure(joint=0, at=0.3)))
        reasons.add(err.value.reason)
    assert {"key", "signature"} <= reasons <= {"malformed", "version", "key", "signature"}
    for i in (dots[1] + 5, len(token) - 1):  # the payload, the signature's last character: over HTTP
        body = _problem(client.post("/v1/plans/recovery", json={"plan_token": _alter(token, i), "failure": f}))
        assert body["data"]["reason"] == "signature" and "unverified" in body["detail"]
    for bad in ("", "x", "ftpt1.a.b", token + ".x", token.replace(".", "!", 1), "ftpt1." + "é" * 10 + ".a.b"):
        r = client.post("/v1/plans/recovery", json={"plan_token": bad, "failure": f})
        assert r.status_code == 422, (bad[:20], r.text)


def test_one_byte_of_the_payload_changed_and_resigned_with_another_key_is_refused():
    """A forgery: the surface altered by one byte and signed by a key that is not the server's,
    under the server's key id; and an honest token of another server's key."""
    key, other = plan_token.current_key(), bytes(range(32))
    table = {"format": "ftplan-recovery-table/1", "vertices": np.zeros((2, 3, 3)), "nominal": 0}
    digest = "0" * 64
    good = plan_token.issue(table, digest, key=key)
    assert plan_token.verify(good, digest, key=key)["vertices"].shape == (2, 3, 3)
    forged = plan_token.issue({**table, "vertices": np.full((2, 3, 3), 1e-3)}, digest, key=other)
    prefix, _, payload, sig = forged.split(".")
    with pytest.raises(plan_token.PlanTokenError) as err:
        plan_token.verify(".".join([prefix, plan_token.key_id(key), payload, sig]), digest, key=key)
    assert err.value.reason == "signature"
    with pytest.raises(plan_token.PlanTokenError) as err:
        plan_token.verify(forged, digest, key=key)
    assert err.value.reason == "key" and "FTPLAN_PLAN_TOKEN_KEY" in err.value.message
    with pytest.raises(plan_token.PlanTokenError) as err:
        plan_token.verify(good, "1" * 64, key=key)
    assert err.value.reason == "mismatch"


def test_an_expired_token_is_refused(client):
    table = {"format": "ftplan-recovery-table/1", "vertices": np.zeros((2, 3, 3)), "nominal": 0}
    old = plan_token.issue(table, "0" * 64, now=time.time() - 100, ttl_s=50)
    with pytest.raises(plan_token.PlanTokenError) as err:
        plan_token.verify(old)
    assert err.value.reason == "expired"
    assert plan_token.verify(old, now=time.time() - 60)["nominal"] == 0


@pytest.mark.slow
def test_another_servers_token_over_http(tokens):
    """A server with another key refuses the first server's token (the key's reason), and a server
    given the key as hex or as base64 accepts a token signed with it."""
    key = bytes(range(100, 132))
    table = recovery_table(planning.cached_plan(*_planar_args()))
    token = plan_token.issue(table, plan_token.request_digest(S.PlanRequest.model_validate(PLANAR)), key=key)
    import base64

    for text in (key.hex(), base64.b64encode(key).decode(), base64.urlsafe_b64encode(key).decode().rstrip("=")):
        assert plan_token.parse_key(text) == key
    with TestClient(create_app(Settings(workers=1, warm_workers=False, plan_token_key=base64.b64encode(key).decode()))) as c:
        ok = c.post("/v1/plans/recovery", json={"plan_token": token, "failure": {"joint": 2, "at": 0.6}})
        assert ok.status_code == 200 and ok.headers["x-ftplan-plans"] == "0", ok.text
        theirs = c.post("/v1/plans/recovery", json={"plan_token": tokens["planar"]["plan_token"], "failure": {"joint": 2, "at": 0.6}})
        assert _problem(theirs)["data"]["reason"] == "key"


def _planar_args():
    from ftplan.solver import Obstacles, preset

    return preset("planar3-100"), np.array([150.0, 0.0]), np.array([100.0, 120.0]), Obstacles(*DISC)


def test_the_token_holds_the_plans_table_exactly_and_is_smaller_than_the_npz():
    p = planning.cached_plan(*_planar_args())
    table = recovery_table(p)
    token = plan_token.issue(table, "0" * 64)
    back = plan_token.verify(token)
    V = np.asarray(table["vertices"], float)
    assert back["vertices"].shape == V.shape and np.array_equal(back["vertices"].view(np.uint64), V.view(np.uint64))
    assert {k: v for k, v in back.items() if k != "vertices"} == json.loads(json.dumps({k: v for k, v in table.items() if k != "vertices"}))
    assert len(token) < len(table_bytes(table)) / 2


def test_the_token_recovery_does_not_plan(monkeypatch, tokens):
    def no_planning(*args, **kwargs):
        raise AssertionError("the token recovery planned")

    from ftplan.service.operations import plans as plan_ops
    from ftplan.service.operations import recovery as recovery_ops

    for mod, name in ((plan_ops, "plan_of"), (recovery_ops, "plan_of"), (planning, "plan"), (planning, "cached_plan"),
                      (plan_ops, "cached_plan"), (plan_ops, "plan")):
        monkeypatch.setattr(mod, name, no_planning)
    before = planning.plans_computed()
    req = S.TokenRecoveryRequest.model_validate({"plan_token": tokens["panda"]["plan_token"], "failures": [{"joint": 3, "at": 0.5}]})
    out = ops.token_recovery_op(req)
    assert len(out.recoveries) == 1 and planning.plans_computed() == before


@pytest.mark.slow
def test_a_fresh_worker_recovers_from_a_token_without_planning():
    """A new pool (one worker, no warm-up, an empty plan cache) and a token made in this process
    with the key given to the pool: the recovery is the re-planned one (made here) and the worker
    computed no plan, while the re-planned form on a second fresh worker computes one."""
    key = bytes(range(7, 39))
    req = S.PlanRequest.model_validate(_with_token(PLANAR))
    table = recovery_table(planning.cached_plan(*_planar_args()))
    token = plan_token.issue(table, plan_token.request_digest(req), key=key)
    body = {"plan_token": token, "failure": {"joint": 0, "at": 0.45}}
    ref = ops.recovery_op(S.RecoveryRequest.model_validate({**PLANAR, "failure": body["failure"]}))

    async def go() -> tuple[tuple, tuple]:
        replies = []
        for op, payload in (("recovery-token", json.dumps(body)), ("recovery", json.dumps({**PLANAR, "failure": body["failure"]}))):
            pool = WorkerPool(1, warm=False, env={plan_token.KEY_ENV: key.hex()})
            await pool.start()
            try:
                replies.append(await pool.run(op, payload, 60))
            finally:
                await pool.stop()
        return replies[0], replies[1]

    via_token, replanned = asyncio.run(go())
    assert via_token[0] == "ok" and via_token[2]["plans"] == 0, via_token
    assert replanned[0] == "ok" and replanned[2]["plans"] == 1, replanned
    np.testing.assert_allclose(json.loads(via_token[1])["path"], ref.path, atol=1e-9, rtol=0)


def test_both_workers_accept_the_token(client, tokens):
    """The pool hands idle workers out in turn (a FIFO queue), so of two requests in a row after
    the plan each runs on another worker; both verify the token (the server's key is shared)."""
    for _ in range(3):
        r = client.post("/v1/plans/recovery", json={"plan_token": tokens["planar"]["plan_token"], "failure": {"joint": 1, "at": 0.2}})
        assert r.status_code == 200 and r.headers["x-ftplan-plans"] == "0", r.text


def test_figures_of_a_token_recovery_are_not_acceptable(client, tokens):
    r = client.post("/v1/plans/recovery", json={"plan_token": tokens["planar"]["plan_token"], "failure": {"joint": 1, "at": 0.2}},
                    headers={"accept": "image/svg+xml"})
    assert "JSON only" in _problem(r, 406, "not-acceptable")["detail"]


def test_bad_token_requests(client, tokens):
    token = tokens["planar"]["plan_token"]
    both = client.post("/v1/plans/recovery", json={"plan_token": token, "failure": {"joint": 1, "at": 0.2},
                                                   "failures": [{"joint": 1, "at": 0.2}]})
    assert "exactly one" in _problem(both, code="invalid-input")["detail"]
    joint = client.post("/v1/plans/recovery", json={"plan_token": token, "failure": {"joint": 3, "at": 0.2}})
    assert "does not exist" in _problem(joint, code="invalid-input")["detail"]
    off = client.post("/v1/plans/recovery", json={"plan_token": token, "failures": [{"joint": 1, "configuration": [0.1, 0.2, 0.3]}]})
    assert "failures[0]" in _problem(off, code="invalid-input")["detail"]
    extra = client.post("/v1/plans/recovery", json={"plan_token": token, "failure": {"joint": 1, "at": 0.2}, "colour": 1})
    assert extra.status_code == 422 and extra.json()["errors"][0]["loc"] == ["body", "colour"]
    long = client.post("/v1/plans/recovery", json={"plan_token": "a" * (plan_token.MAX_TOKEN_CHARS + 1), "failure": {"joint": 1, "at": 0.2}})
    assert long.status_code in (413, 422)


def test_no_token_for_a_plan_without_a_surface(client):
    blocked = {**PLANAR, "obstacles": [{"type": "circle", "center": [0, 150], "radius": 140}], "options": {"include_token": True,
                                                                                                             "method": "surface"}}
    p = client.post("/v1/plans", json=blocked).json()
    assert p["status"] != "guaranteed" and p["plan_token"] is None and "not guaranteed" in p["plan_token_reason"]
    plain = client.post("/v1/plans", json=PLANAR).json()
    assert plain["plan_token"] is None and plain["plan_token_reason"] is None


def test_the_key_setting():
    with pytest.raises(ValidationError):
        Settings(plan_token_key="abcd")  # 2 bytes
    with pytest.raises(ValidationError):
        Settings(plan_token_key="not a key!")
    a, b = Settings().worker_env(), Settings().worker_env()
    assert a[plan_token.KEY_ENV] == b[plan_token.KEY_ENV] == plan_token.process_key_text()  # one key per server process
    given = Settings(plan_token_key="ab" * 16, plan_token_ttl_s=60).worker_env()
    assert given[plan_token.KEY_ENV] == "ab" * 16 and given[plan_token.TTL_ENV] == "60"
    assert "ab" * 16 not in repr(Settings(plan_token_key="ab" * 16))


def test_serve_gives_its_server_processes_one_key(monkeypatch):
    """``ftplan serve --workers 2`` without the setting: both uvicorn processes inherit one random
    key (set in the environment before uvicorn starts them); with the setting it is kept."""
    import os

    import uvicorn

    import ftplan.service.cli.main as cli

    seen = []
    monkeypatch.setattr(uvicorn, "run", lambda *a, **k: seen.append((k["workers"], os.environ.get(plan_token.KEY_ENV))))
    monkeypatch.delenv(plan_token.KEY_ENV, raising=False)
    assert cli.main(["serve", "--workers", "2"]) == 0
    monkeypatch.setenv(plan_token.KEY_ENV, "cd" * 16)
    assert cli.main(["serve", "--workers", "2"]) == 0
    assert seen == [(2, plan_token.process_key_text()), (2, "cd" * 16)]
