"""The time budget is kept in every phase (:mod:`ftplan.solver.deadline`).

The helper against the clock it reads (scopes, nesting, threads); the clearance computed in
blocks against one configuration at a time; and a plan known to run for minutes (the xArm 7 of
``benchmarks/mesh_model_accuracy.py``, goal 3 of the nearby goals: before the fix it ran 318 s
under a 120 s limit, 528 s under a 5 s one, inside one window's failure-surface proof) stopped
at small limits: it must answer within ``2 x limit + 2 s`` (the slack of a loaded two-core
machine) with the planner's time-budget error, never with a plan.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from ftplan.solver import kinematics, urdf_robot
from ftplan.solver.deadline import check_deadline, current_budget, deadline_passed, remaining_time, time_budget
from ftplan.solver.errors import TimeBudgetExceededError
from ftplan.solver.geometry.distances import segment_segment_distance
from ftplan.solver.geometry.work_cells import generate_cell
from ftplan.solver.planning import PlanOptions, plan
from ftplan.solver.planning.common import CLEARANCE_BLOCK, Environment

DATA = Path(__file__).resolve().parents[2] / "solver" / "robots" / "data" / "xarm7"


# ------------------------------------------------------------------------------ the helper
def test_outside_every_scope_nothing_is_checked() -> None:
    assert current_budget() is None
    assert remaining_time() == float("inf")
    assert not deadline_passed()
    check_deadline("nothing")  # no scope: never raises


def test_a_scope_raises_past_its_deadline_and_not_before() -> None:
    with time_budget(30.0) as b:
        assert b is not None and b.limit_s == 30.0
        left = remaining_time()
        assert 29.0 < left <= 30.0
        assert abs(b.deadline - (time.perf_counter() + left)) < 0.5
        check_deadline("early")  # 30 s left: no error
    with time_budget(0.05, what="the test"):
        time.sleep(0.1)
        assert deadline_passed() and remaining_time() < 0
        with pytest.raises(TimeBudgetExceededError) as info:
            check_deadline("the sleep")
    exc = info.value
    assert exc.time_limit_s == 0.05 and exc.data["time_limit_s"] == 0.05 and exc.data["phase"] == "the sleep"
    assert exc.message == "the test ran past its time budget of 0.05 s (in the sleep)"
    assert current_budget() is None  # the scope is gone after it


def test_an_absolute_deadline_and_none_keep_their_meaning() -> None:
    at = time.perf_counter() - 1.0  # already past
    with time_budget(7.0, deadline=at):
        b = current_budget()
        assert b is not None and b.deadline == at and b.limit_s == 7.0
        with pytest.raises(TimeBudgetExceededError, match="time budget of 7 s"):
            check_deadline("x")
        with time_budget(None) as same:  # neither: the enclosing scope
            assert same is b
    with time_budget(None) as none:
        assert none is None


def test_nested_scopes_keep_the_earlier_deadline() -> None:
    with time_budget(0.05, what="outer"):
        with time_budget(60.0, what="inner"):  # later: cannot extend the outer budget
            b = current_budget()
            assert b is not None and b.what == "outer" and b.limit_s == 0.05
            time.sleep(0.1)
            with pytest.raises(TimeBudgetExceededError, match="outer ran past its time budget of 0.05 s"):
                check_deadline("inner work")
    with time_budget(60.0, what="outer"):
        with time_budget(0.05, what="inner"):  # earlier: holds inside
            time.sleep(0.1)
            with pytest.raises(TimeBudgetExceededError, match="inner"):
                check_deadline("inner work")
        check_deadline("outer work")  # the outer's 60 s are back
        assert current_budget() is not None and current_budget().what == "outer"  # type: ignore[union-attr]


def test_a_scope_is_per_thread() -> None:
    seen: dict[str, object] = {}

    def other() -> None:
        seen["budget"] = current_budget()
        try:
            check_deadline("another thread")
            seen["raised"] = False
        except TimeBudgetExceededError:
            seen["raised"] = True

    with time_budget(0.0):
        time.sleep(0.01)
        t = threading.Thread(target=other)
        t.start()
        t.join()
    assert seen == {"budget": None, "raised": False}


# ------------------------------------------------------------------------ the clearance blocks
def _xarm(fit: str = "slabs"):
    return urdf_robot(
        (DATA / "xarm7.urdf").read_text(), "link_base", "link_eef", srdf=(DATA / "xarm7.srdf").read_text(),
        mesh_dir=str(DATA), task="position", mesh_fit=fit, name="xarm7",
    )


def test_clearance_in_blocks_is_the_clearance_of_each_configuration() -> None:
    robot = _xarm()
    env = Environment(robot, None)
    rng = np.random.default_rng(3)
    Q = rng.uniform(np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi), (CLEARANCE_BLOCK + 517, robot.n))
    c = env.clearance(Q)
    rows = [0, 1, CLEARANCE_BLOCK - 1, CLEARANCE_BLOCK, CLEARANCE_BLOCK + 516]
    fresh = Environment(robot, None)  # no remembered values: each computed alone
    alone = np.array([fresh.clearance(Q[i : i + 1])[0] for i in rows])
    assert np.array_equal(c[rows], alone)
    # and the self-pair distances by their definition, for the last configuration
    seg = robot.collision_segments(Q[-1:])[0]
    I, J = env.pairs[:, 0], env.pairs[:, 1]
    d = segment_segment_distance(seg[I, 0][None], seg[I, 1][None], seg[J, 0][None], seg[J, 1][None])[0] - env.radius[I] - env.radius[J]
    assert c[-1] == pytest.approx(float(d.min()), abs=1e-12)


def test_a_large_clearance_batch_stops_at_the_deadline() -> None:
    robot = _xarm()
    env = Environment(robot, None)
    Q = np.tile(np.zeros(robot.n), (3 * CLEARANCE_BLOCK, 1)) + np.linspace(0, 0.1, 3 * CLEARANCE_BLOCK)[:, None]
    with time_budget(0.0), pytest.raises(TimeBudgetExceededError, match="the clearance"):
        env.clearance(Q)
    with time_budget(0.0), pytest.raises(TimeBudgetExceededError, match="the clearance channels"):
        env.channel_clearances(Q[:10])
    assert env.clearance(Q).shape == (3 * CLEARANCE_BLOCK,)  # outside the scope: computed (nothing was remembered half-way)


# --------------------------------------------------------------------------- a long plan
@pytest.fixture(scope="module")
def long_problem():
    """The xArm 7 (slab meshes, SRDF) in the generated table cell of seed 0, goal 3 of the eight
    nearby position goals of ``benchmarks/mesh_model_accuracy.py`` (one window of 5,785 monotonic
    paths of 276 vertices each: minutes of proofs)."""
    robot = _xarm()
    cell = generate_cell(robot, "table", 0)
    q0 = cell.start_configuration
    rng = np.random.default_rng(1)
    d = rng.normal(size=(8, 3))
    tip = kinematics(robot).task_vector(q0[None])[0]
    goals = tip + rng.uniform(0.05, 0.2, (8, 1)) * d / np.linalg.norm(d, axis=1, keepdims=True)
    return robot, cell.scene, q0, goals[2]


@pytest.mark.slow
@pytest.mark.parametrize("limit", [1.5, 4.0])
def test_a_long_plan_stops_at_its_time_limit(long_problem, limit: float) -> None:
    robot, scene, q0, goal = long_problem
    t0 = time.perf_counter()
    with pytest.raises(TimeBudgetExceededError) as info:
        plan(robot, None, goal, scene, PlanOptions(time_limit_s=limit), start_configuration=q0)
    elapsed = time.perf_counter() - t0
    assert elapsed < 2 * limit + 2.0, f"a {limit} s limit took {elapsed:.1f} s"
    assert elapsed >= limit * 0.99  # it did not stop early either
    assert info.value.time_limit_s == limit
    assert "ran past its time budget" in info.value.message
    assert "stats" in info.value.data and "timings_ms" in info.value.data  # the partial figures, as between pairs


# ------------------------------------------------------------------------------ the service
def test_the_service_budget_is_checked_in_the_worker_too() -> None:
    """A request's budget is not only the pool's kill: the handler runs in a scope of the budget
    (an operation without a time limit of its own stops itself), and a solver time limit is capped
    below the budget (the solver's own answer comes before the pool's 504)."""
    from ftplan.service import schemas as S
    from ftplan.service.operations import SOLVER_SHARE, call_with_budget

    def slow(req):  # an operation that checks the deadline but has no time limit of its own
        time.sleep(0.3)
        check_deadline("the slow operation")
        return "done"

    t0 = time.perf_counter()
    with pytest.raises(TimeBudgetExceededError, match="the request ran past its time budget of 0.1 s"):
        call_with_budget(slow, None, 0.1)
    assert time.perf_counter() - t0 < 1.0
    assert call_with_budget(slow, None, 5.0) == "done"
    assert current_budget() is None  # nothing left behind in the worker

    seen = {}

    def capture(req):
        seen["limit"] = req.options.time_limit_s
        seen["budget"] = current_budget()
        return req

    req = S.PlanRequest.model_validate({"robot": {"preset": "planar3-100"}, "start": [150.0, 0.0], "goal": [100.0, 50.0],
                                         "options": {"time_limit_s": 60}})
    call_with_budget(capture, req, 10.0)
    assert seen["limit"] == pytest.approx(SOLVER_SHARE * 10.0)
    b = seen["budget"]
    assert b is not None and b.what == "the request" and b.limit_s == 10.0
    call_with_budget(capture, req.model_copy(update={"options": req.options.model_copy(update={"time_limit_s": 2.0})}), 10.0)
    assert seen["limit"] == 2.0  # a smaller own limit stands


def test_a_budget_error_gets_the_partial_figures_once_or_the_newest() -> None:
    """A plan's budget scope keeps the figures a deeper step already put on the error; the pair
    search, which counts more than its scope, replaces them."""
    from ftplan.solver.planning.pipeline import Clock
    from ftplan.solver.planning.types import SurfaceStats

    clock = Clock()
    time.sleep(0.01)
    exc = TimeBudgetExceededError("late", time_limit_s=1.0, stats={"pairs_tried": 1})
    clock.attach_to(exc, SurfaceStats(pairs_tried=3))
    assert exc.data["stats"] == {"pairs_tried": 1}
    assert exc.data["timings_ms"]["total"] >= 10.0
    clock.attach_to(exc, SurfaceStats(pairs_tried=3), replace=True)
    assert exc.data["stats"]["pairs_tried"] == 3 and exc.data["time_limit_s"] == 1.0
    bare = TimeBudgetExceededError("late")
    clock.attach_to(bare)
    assert set(bare.data) == {"timings_ms"}
