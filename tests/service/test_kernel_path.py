"""Which path served a request: the kinematics kernels' ``compiled``, ``pending`` or ``pure``, in the
``x-ftplan-kernels`` response header (with its reason) and in ``/metrics``; the JSON answer of
identical requests does not depend on the path: identical on one path, and where the path changes
between requests (``pending``, then ``compiled``) the same statuses and strings with numbers to
rounding (two_paths.assert_same_answer)."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from two_paths import assert_same_answer

from ftplan.service.app import create_app
from ftplan.service.settings import Settings

FT = {"robot": {"preset": "planar3"}, "configurations": [[0.1, 0.2, 0.3]]}


def _kernel_metric(client, path: str) -> float:
    for line in client.get("/metrics").text.splitlines():
        if line.startswith("ftplan_requests_by_kernel_path_total") and f'path="{path}"' in line:
            return float(line.split()[-1])
    return 0.0


@pytest.mark.slow
@pytest.mark.parametrize("switched_off", [True, False])
def test_the_kernel_path_is_in_the_headers_and_metrics(monkeypatch, switched_off):
    if switched_off:
        monkeypatch.setenv("FTPLAN_NO_CODEGEN", "1")
    else:
        monkeypatch.delenv("FTPLAN_NO_CODEGEN", raising=False)
    app = create_app(Settings(workers=1, max_queue=4, warm_workers=False))
    with TestClient(app) as c:
        answers = []
        paths = []
        for _ in range(3):
            r = c.post("/v1/failure-tolerance", json=FT)
            assert r.status_code == 200
            paths.append(r.headers["x-ftplan-kernels"])
            assert r.headers["x-ftplan-kernels-reason"]
            answers.append({k: v for k, v in r.json().items() if k != "timing_ms"})
        for a, p in zip(answers, paths):  # the path is not part of the answer
            if p == paths[0]:
                assert a == answers[0]
            else:
                assert_same_answer(a, answers[0])
        if switched_off:
            assert paths == ["pure"] * 3 and "FTPLAN_NO_CODEGEN" in r.headers["x-ftplan-kernels-reason"]
        else:
            assert set(paths) <= {"compiled", "pending", "pure"}
        assert sum(_kernel_metric(c, p) for p in ("compiled", "pending", "pure")) == 3
        # a request that builds no robot carries no header
        assert "x-ftplan-kernels" not in c.get("/v1/robots").headers
