"""Request bodies in YAML (``Content-Type: application/yaml``): the same answer as the JSON body,
and clear 400s for what YAML can say and JSON cannot (aliases, dates, several documents)."""

from __future__ import annotations

import json

import pytest
import yaml
from fastapi.testclient import TestClient

from ftplan.service.app import create_app
from ftplan.service.settings import Settings

PLAN = {"robot": {"preset": "planar3-100"}, "start": [150, 0], "goal": [100, 120],
        "obstacles": [{"type": "circle", "center": [-150, 50], "radius": 20}]}


@pytest.fixture(scope="module")
def client():
    with TestClient(create_app(Settings(workers=1, warm_workers=False, max_body_bytes=64 * 1024))) as c:
        yield c


@pytest.mark.slow
@pytest.mark.parametrize("ctype", ["application/yaml", "application/x-yaml", "text/yaml; charset=utf-8"])
def test_a_yaml_body_gets_the_json_bodys_answer(client, ctype):
    a = client.post("/v1/plans", content=json.dumps(PLAN), headers={"content-type": "application/json"})
    b = client.post("/v1/plans", content=yaml.safe_dump(PLAN), headers={"content-type": ctype})
    assert a.status_code == b.status_code == 200
    drop = ("timings_ms",)
    assert {k: v for k, v in a.json().items() if k not in drop} == {k: v for k, v in b.json().items() if k not in drop}


@pytest.mark.slow
@pytest.mark.parametrize("text, why", [
    ("a: &x [1, 2]\nb: *x\n", "anchors and aliases"),
    ("robot: {preset: planar3}\n---\nrobot: {preset: planar3}\n", "2 YAML documents"),
    ("robot: [unclosed\n", "not valid YAML"),
    ("when: 2026-12-20\n", "JSON cannot carry"),
    ("x: .nan\n", "JSON cannot carry"),
])
def test_what_json_cannot_say_is_a_clear_400(client, text, why):
    r = client.post("/v1/plans", content=text, headers={"content-type": "application/yaml"})
    assert r.status_code == 400 and r.json()["code"] == "malformed-body" and why in r.json()["detail"], r.text


@pytest.mark.slow
def test_yaml_bodies_keep_the_cap_and_validation(client):
    big = yaml.safe_dump(PLAN | {"obstacles": [{"type": "circle", "center": [0.0, 1.0e3 + k], "radius": 1.0} for k in range(3000)]})
    assert len(big) > 64 * 1024
    r = client.post("/v1/plans", content=big, headers={"content-type": "application/yaml"})
    assert r.status_code == 413
    r = client.post("/v1/plans", content="robot: {preset: nope}\nstart: [1, 2]\ngoal: [1, 2]\n", headers={"content-type": "application/yaml"})
    assert r.status_code == 422
