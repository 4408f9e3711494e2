"""URDF robots through the HTTP API: ``{"type": "urdf", ...}`` answers the same as the preset built from
the same files, and bad URDF input is a 422 problem that says what is wrong (the worker survives)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from ftplan.service.api import create_app
from ftplan.service.settings import Settings

DATA = Path(__file__).resolve().parents[3] / "solver" / "robots" / "data" / "panda"
URDF = (DATA / "panda_collision.urdf").read_text()
SRDF = (DATA / "panda.srdf").read_text()
PANDA = {"type": "urdf", "urdf": URDF, "srdf": SRDF, "base_link": "panda_link0", "tip_link": "panda_link8", "task": "pose"}


@pytest.fixture(scope="module")
def client():
    app = create_app(Settings(workers=1, max_queue=4, warm_workers=False, max_time_limit_s=60, default_time_limit_s=60,
                              max_body_bytes=4 * 2**20))
    with TestClient(app) as c:
        yield c


@pytest.mark.slow
def test_urdf_robot_equals_the_preset_from_the_same_files(client):
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.5, 1.5, (5, 7)).tolist()
    mine = client.post("/v1/failure-tolerance", json={"robot": PANDA, "configurations": q})
    ref = client.post("/v1/failure-tolerance", json={"robot": {"preset": "panda"}, "configurations": q})
    assert mine.status_code == 200, mine.text
    assert np.allclose(mine.json()["k_fm"], ref.json()["k_fm"], atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("change, needle", [
    ({"urdf": "<robot name='x'><link name='a'/>"}, "URDF is not well-formed XML"),
    ({"tip_link": "panda_link0", "base_link": "panda_link8"}, "panda_link"),
    ({"tip_link": "no_such_link"}, "no_such_link"),
    ({"urdf": URDF.replace('<sphere radius="0.09"/>', '<mesh filename="package://robot/link.stl"/>', 1)}, "link.stl"),
])
def test_bad_urdf_is_a_clear_422_and_the_worker_survives(client, change, needle):
    r = client.post("/v1/failure-tolerance", json={"robot": {**PANDA, **change}, "configurations": [[0.0] * 7]})
    assert r.status_code == 422 and r.headers["content-type"].startswith("application/problem+json"), r.text
    assert needle in r.json()["detail"]
    assert client.post("/v1/failure-tolerance", json={"robot": {"preset": "planar3"}, "configurations": [[0.1, 0.2, 0.3]]}).status_code == 200


@pytest.mark.slow
def test_urdf_size_cap_is_stated(client):
    big = PANDA | {"urdf": URDF + " " * (2_000_001 - len(URDF))}
    r = client.post("/v1/failure-tolerance", json={"robot": big, "configurations": [[0.0] * 7]})
    assert r.status_code == 422 and "2000000" in r.text.replace(",", "").replace("_", "")
