"""A request is validated once on its way from the HTTP body to the solver: FastAPI validates the
body, the validated model crosses to the worker pickled (as the pool's pipe sends it), and the worker
takes it as it is (service/worker.py ``request_of``).  JSON from another caller of the pool is still
validated by the worker, and bad input is still a 422 problem that never reaches a worker.

Counted by the calls of the scene validator ``_shallow`` (an ``AfterValidator`` of ``moveit_scene``,
run once per validation of a request with a scene), observed with ``sys.setprofile``; the pool here runs
the worker's ``handle`` in this process on the unpickled message."""

from __future__ import annotations

import json
import pickle
import sys
import threading

import pytest
from fastapi.testclient import TestClient

from ftplan.service import schemas as S
from ftplan.service import worker
from ftplan.service.app import create_app
from ftplan.service.schemas import common
from ftplan.service.settings import Settings

SCENE = {"world": {"collision_objects": [
    {"id": f"box{k}", "header": {"frame_id": ""}, "primitives": [{"type": "box", "dimensions": [0.1, 0.1, 0.1]}],
     "primitive_poses": [{"position": {"x": 2.0 + 0.2 * k, "y": 2.0, "z": 0.0}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}]}
    for k in range(3)]}}
FT = {"robot": {"preset": "planar3"}, "configurations": [[0.0, 1.5707963267948966, 0.0]]}
CONSTRAINTS = {"robot": {"preset": "panda"}, "task_points": [[0.4, 0.1, 0.5]], "moveit_scene": SCENE}


class InProcessPool:
    """The pool's contract in this process: the message pickled and unpickled as the pipe does, then
    the worker's handle."""

    busy = replaced = 0
    alive = True
    messages: list[object]

    def __init__(self) -> None:
        self.messages = []

    async def run(self, operation: str, payload: object, budget_s: float) -> tuple:
        message = pickle.loads(pickle.dumps((operation, payload, budget_s)))
        self.messages.append(message[1])
        return worker.handle(*message)


class Count:
    """Calls of one function, by its code object (the validator is called from pydantic-core)."""

    def __init__(self, fn) -> None:
        self.code, self.n = fn.__code__, 0

    def __enter__(self) -> Count:
        def prof(frame, event, arg):
            if event == "call" and frame.f_code is self.code:
                self.n += 1

        self._old = sys.getprofile()
        sys.setprofile(prof)
        threading.setprofile(prof)  # threads started from now on (the test client's event loop)
        return self

    def __exit__(self, *exc) -> None:
        sys.setprofile(self._old)
        threading.setprofile(None)  # type: ignore[arg-type]


@pytest.fixture
def app_and_pool():
    pool = InProcessPool()
    app = create_app(Settings(api_keys="", workers=1), pool=pool)  # type: ignore[arg-type]
    with TestClient(app) as client:
        yield client, pool


def test_a_scene_is_validated_once_from_body_to_solver(monkeypatch) -> None:
    # the solver is not the point here: answer at once after the request reached the operation
    seen = []
    model, handler = worker.operations.OPERATIONS["joint-constraints"]

    def reached(req):
        seen.append(req)
        raise worker.FtplanError("stop here")

    monkeypatch.setitem(worker.operations.OPERATIONS, "joint-constraints", (model, reached))
    pool = InProcessPool()
    with Count(common._shallow) as count, TestClient(create_app(Settings(api_keys="", workers=1), pool=pool)) as client:  # type: ignore[arg-type]
        r = client.post("/v1/joint-constraints", json=CONSTRAINTS)
    assert r.status_code >= 400 and seen, r.text  # the operation ran on the request
    assert count.n == 1, f"the scene was validated {count.n} times"
    assert isinstance(pool.messages[0], S.JointConstraintsRequest)
    assert seen[0].moveit_scene == SCENE


def test_json_to_the_pool_is_still_validated_by_the_worker() -> None:
    with Count(common._shallow) as count:
        req = worker.request_of(S.JointConstraintsRequest, json.dumps(CONSTRAINTS))
    assert count.n == 1 and req.moveit_scene == SCENE
    reply = worker.handle("joint-constraints", json.dumps({**CONSTRAINTS, "task_points": []}), 10.0)
    assert reply[0] == "error" and reply[1] == "invalid-input", reply
    with pytest.raises(TypeError):
        worker.request_of(S.FailureToleranceRequest, {"robot": {"preset": "planar3"}})  # a dict is neither


def test_a_model_sent_to_the_worker_is_not_validated_again() -> None:
    req = S.FailureToleranceRequest.model_validate(FT)
    calls = []
    original = S.FailureToleranceRequest.model_validate_json

    def spy(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    S.FailureToleranceRequest.model_validate_json = spy  # type: ignore[method-assign]
    try:
        reply = worker.handle("failure-tolerance", pickle.loads(pickle.dumps(req)), 10.0)
    finally:
        S.FailureToleranceRequest.model_validate_json = original  # type: ignore[method-assign]
    assert reply[0] == "ok" and not calls
    # planar3 at (0, pi/2, 0): locking joint 0 leaves a singular 2x2 Jacobian, k_fm = 0
    assert json.loads(reply[1])["k_fm"][0] == pytest.approx(0.0, abs=1e-7)


def test_bad_input_is_422_and_reaches_no_worker(app_and_pool) -> None:
    client, pool = app_and_pool
    r = client.post("/v1/failure-tolerance", json={**FT, "configurations": [["0", 1, 2]]})
    assert r.status_code == 422 and r.headers["content-type"].startswith("application/problem+json")
    assert not pool.messages
