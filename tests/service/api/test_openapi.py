"""The committed OpenAPI spec matches the app and is valid; a client generated from it with
openapi-python-client plans, recovers and receives problem+json against a live uvicorn."""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from live_server import live_server
from openapi_spec_validator import validate

from ftplan.service.app import openapi_spec

ROOT = Path(__file__).resolve().parents[3]
SPEC = ROOT / "openapi" / "openapi.json"
BIN = Path(sys.executable).parent


@pytest.mark.slow
def test_committed_spec_matches_app_and_is_valid():
    committed = json.loads(SPEC.read_text())
    assert committed == json.loads(json.dumps(openapi_spec())), "regenerate: ftplan openapi > openapi/openapi.json"
    validate(committed)
    ids = sorted(op["operationId"] for p in committed["paths"].values() for op in p.values())
    assert "create_plan" in ids and "create_recovery" in ids and all("_v1_" not in i for i in ids)
    assert "/metrics" not in committed["paths"]


@pytest.mark.slow
def test_spec_declares_security_and_the_error_responses():
    spec = openapi_spec()
    assert spec["components"]["securitySchemes"]["HTTPBearer"] == {
        "type": "http", "scheme": "bearer", "description": "required when the server has API keys (FTPLAN_API_KEYS)"}
    for path, item in spec["paths"].items():
        for method, op in item.items():
            codes = set(op["responses"])
            assert "500" in codes, (path, method)
            if path.startswith("/v1/"):
                assert op["security"] == [{"HTTPBearer": []}, {}] and {"401", "413"} <= codes, (path, method)
            if method == "post":
                assert {"400", "422", "503", "504"} <= codes, (path, method)
            for code in {c for c in codes if not c.startswith("2")}:
                assert op["responses"][code]["content"]["application/problem+json"] is not None
    assert "code" in spec["components"]["schemas"]["Problem"]["required"]


@pytest.fixture(scope="module")
def server():
    with live_server() as url:
        yield url


@pytest.fixture(scope="module")
def client_pkg(tmp_path_factory):
    out = tmp_path_factory.mktemp("gen")
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}
    r = subprocess.run(
        [str(BIN / "openapi-python-client"), "generate", "--path", str(SPEC), "--meta", "none"],
        cwd=out, env=env, capture_output=True, text=True, timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    sys.path.insert(0, str(out))
    yield importlib.import_module("ftplan_client")
    sys.path.remove(str(out))


@pytest.mark.slow
def test_generated_client_plans_recovers_and_gets_problems(server, client_pkg):
    from ftplan_client.api.plans import create_plan, create_recovery
    from ftplan_client.models import PlanRequest, Problem, RecoveryRequest

    client = client_pkg.Client(base_url=server, timeout=httpx.Timeout(60.0))
    body = {"robot": {"preset": "planar3-100"}, "start": [150, 0], "goal": [100, 120],
            "obstacles": [{"type": "circle", "center": [-150, 50], "radius": 20}]}
    plan = create_plan.sync(client=client, body=PlanRequest.from_dict(body))
    assert plan.status == "guaranteed"
    assert len(plan.path) > 2
    rec = create_recovery.sync(client=client, body=RecoveryRequest.from_dict({**body, "failure": {"joint": 1, "at": 0.5}}))
    assert rec.locked_joint == 1 and all(q[1] == rec.locked_value for q in rec.path)
    resp = create_plan.sync_detailed(client=client, body=PlanRequest.from_dict({**body, "goal": [400, 0]}))
    assert resp.status_code == 422
    assert resp.headers["content-type"].startswith("application/problem+json")
    assert isinstance(resp.parsed, Problem) and "goal" in resp.parsed.detail
