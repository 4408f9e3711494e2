"""Repositioning by self-motion on the planar 3R arm (links 100, continuous joints, line links).

The cases: from the given start configuration the necessary condition fails only because the
failure hyperplanes meet different collision-free parts of the goal manifold (obstacles cut it);
0.05 to 0.07 rad along the start self-motion manifold it holds.  Every check below is independent of the
planner: forward kinematics and disc distances written here, on the dense paths it returns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from ftplan import solver
from ftplan.service import operations
from ftplan.service import schemas as S
from ftplan.solver.geometry.arm import Obstacles
from ftplan.solver.planning import PlanOptions, plan, recovery_path

ARM = solver.preset("planar3-100")
#: (start configuration, goal, disc centres; radius 20)
CASES = [
    ([-1.1247486517217227, 2.838544950529673, -1.8015425799577636], [95.40596770374344, -44.21849372677167],
     [[21.281522569669107, -94.84383391364409]]),
    ([-0.43018294640814037, 2.167977555545686, -2.34314601854764], [74.55140269877984, 141.8054764882287],
     [[-19.225178083837562, 118.99347507252355], [-141.40663586982816, 221.9410717925702]]),
]
RADIUS = 20.0


@dataclass(frozen=True)
class Case:
    q0: np.ndarray
    goal: np.ndarray
    centres: np.ndarray


@pytest.fixture(params=range(len(CASES)), ids=["one-disc", "two-discs"])
def case(request) -> Case:
    q0, goal, centres = CASES[request.param]
    return Case(np.array(q0), np.array(goal), np.array(centres))


def fk(q: np.ndarray) -> np.ndarray:
    """(K, 3) configurations -> (K, 4, 2) joint points (base, elbows, tool)."""
    a = np.cumsum(np.atleast_2d(q), axis=1)
    steps = np.stack([100 * np.cos(a), 100 * np.sin(a)], axis=2)
    return np.concatenate([np.zeros((len(a), 1, 2)), np.cumsum(steps, axis=1)], axis=1)


def disc_clearance(q: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """(K,) over the discs: distance from the disc centre to the nearest link minus the radius."""
    P = fk(q)
    A, B = P[:, :-1], P[:, 1:]
    out = np.full(len(P), np.inf)
    for c in centres:
        u = np.clip(np.einsum("kld,kld->kl", c - A, B - A) / np.einsum("kld,kld->kl", B - A, B - A), 0, 1)
        out = np.minimum(out, np.linalg.norm(A + u[..., None] * (B - A) - c, axis=2).min(axis=1) - RADIUS)
    return out


def obstacles(case: Case) -> Obstacles:
    return Obstacles(case.centres, np.full(len(case.centres), RADIUS))


def test_the_start_fails_and_the_suggestion_holds(case):
    p = plan(ARM, None, case.goal, obstacles(case), PlanOptions(method="surface"), start_configuration=case.q0)
    assert p.status == "necessary_condition_failed"
    assert p.diagnosis is not None and p.diagnosis.failed_joints
    assert all(f.reason == "other_segment" for f in p.diagnosis.failed_joints)
    rep = p.reposition
    assert rep is not None and rep.guaranteed_from_there and rep.covered and not rep.applied
    start_point = fk(case.q0)[0, -1]
    np.testing.assert_allclose(fk(rep.path)[:, -1], np.broadcast_to(start_point, (len(rep.path), 2)), atol=1e-6)  # a self-motion
    assert np.all(disc_clearance(rep.path, case.centres) > 0)
    assert "suggestion: reposition by self-motion" in p.reason


def _check_recovery(case: Case, rec, joint: int, failure_point: np.ndarray) -> None:
    path = np.asarray(rec.path, dtype=float)
    np.testing.assert_allclose(path[0], failure_point, atol=1e-9)
    assert np.all(path[:, joint] == path[0, joint])  # the joint stays locked
    np.testing.assert_allclose(fk(path[-1:])[0, -1], case.goal, atol=1e-5)  # at the goal
    assert np.all(disc_clearance(path, case.centres) > 0)
    if len(path) > 1:
        assert np.max(np.linalg.norm(np.diff(path, axis=0), axis=1)) <= math.radians(2.0) + 1e-9  # dense


@pytest.mark.slow
def test_the_repositioned_plan_recovers_from_every_failure(case):
    p = plan(ARM, None, case.goal, obstacles(case), PlanOptions(method="surface", reposition=True), start_configuration=case.q0)
    assert p.status == "guaranteed" and p.reposition is not None and p.reposition.applied
    R = p.reposition.path
    np.testing.assert_allclose(p.path[: len(R)], R)
    np.testing.assert_allclose(p.path[0], case.q0)
    assert np.all(disc_clearance(p.path, case.centres) > 0)
    np.testing.assert_allclose(fk(p.path[-1:])[0, -1], case.goal, atol=1e-6)
    # failures during the self-motion: its vertices and midpoints, and the arc-length fractions on it
    points = list(R) + [0.5 * (a + b) for a, b in zip(R[:-1], R[1:])]
    for j in range(3):
        for q in points:
            _check_recovery(case, recovery_path(p, j, configuration=q), j, q)
    seg = np.linalg.norm(np.diff(p.path, axis=0), axis=1)
    share = seg[: len(R) - 1].sum() / seg.sum()
    for j in range(3):
        for at in np.concatenate([np.linspace(0, share, 5), np.linspace(share, 1, 9)]):
            rec = recovery_path(p, j, at=float(at))
            cum = np.concatenate([[0], np.cumsum(seg)])
            i = min(int(np.searchsorted(cum, at * seg.sum(), side="right")) - 1, len(seg) - 1)
            u = 0.0 if seg[i] == 0 else (at * seg.sum() - cum[i]) / seg[i]
            _check_recovery(case, rec, j, p.path[i] + u * (p.path[i + 1] - p.path[i]))


def test_the_service_answers_and_recovers_during_the_self_motion(case):
    body = {"robot": {"preset": "planar3-100"}, "start_configuration": case.q0.tolist(), "goal": case.goal.tolist(),
            "obstacles": [{"type": "circle", "center": c.tolist(), "radius": RADIUS} for c in case.centres], "options": {"method": "surface"}}
    resp = operations.plan_op(S.PlanRequest.model_validate(body))
    assert resp.status == "necessary_condition_failed" and resp.reposition is not None
    assert resp.reposition.guaranteed_from_there and resp.reposition.self_motion_covered and not resp.reposition.applied
    body["options"]["reposition"] = True
    resp = operations.plan_op(S.PlanRequest.model_validate(body))
    assert resp.status == "guaranteed" and resp.reposition is not None and resp.reposition.applied
    mid = (0.5 * (np.array(resp.reposition.self_motion[0]) + np.array(resp.reposition.self_motion[1]))).tolist()
    rec = operations.recovery_op(S.RecoveryRequest.model_validate(body | {"failure": {"joint": 1, "configuration": mid}}))
    _check_recovery(case, rec, 1, np.array(mid))


def test_no_reposition_is_offered_when_the_start_itself_loses_the_goal():
    # joint 0 locked at 0.3 cannot reach (0, 280) at all: a failure before any self-motion is unrecoverable
    p = plan(ARM, None, np.array([0.0, 280.0]), Obstacles.empty(2), PlanOptions(method="surface", reposition=True),
             start_configuration=np.array([0.3, 0.5, 0.2]))
    assert p.status == "necessary_condition_failed"
    assert p.reposition is None or not p.reposition.covered
    with pytest.raises(Exception, match="not guaranteed|no failure surface"):
        recovery_path(p, 0, at=0.0)


# ------------------------------------------------------------------ the cost of the suggestion
#: a start whose joint 0 failure loses the goal (no self-motion can be covered), whose suggestion
#: is guaranteed from its nearest candidate
UNCOVERABLE = (np.array([2.8668117117333383, -1.355904077240047, 0.9333496289465204]), np.array([78.48639866806218, -82.91170039500516]))


def test_without_a_coverable_start_the_suggestion_plans_only_up_to_the_first_guaranteed_candidate(monkeypatch):
    from ftplan.solver.planning import reposition as RP
    from ftplan.solver.planning.common import Environment
    from ftplan.solver.planning.steps import manifold, obstacle_free_parts

    q0, goal = UNCOVERABLE
    env = Environment(ARM, Obstacles.empty(2))
    start = solver.kinematics(ARM).task_vector(q0[None])[0]
    opts = PlanOptions(method="surface")
    # the rule without coverable, by planning every candidate: the first guaranteed one, else the first
    arcs = obstacle_free_parts(ARM, None, manifold(ARM, goal, "goal", opts.step_deg), env, q0).arcs
    cands = RP.candidates(ARM, RP._walks(ARM, start, q0, opts.step_deg), arcs, env)
    assert len(cands) >= 2
    inner = [RP.plan_surface(ARM, start, goal, env, opts, math.inf, R[-1].copy()) for R in cands]
    ok = [p.status == "guaranteed" for p in inner]
    want = ok.index(True) if any(ok) else 0
    calls = []
    real = RP.plan_surface
    monkeypatch.setattr(RP, "plan_surface", lambda *a: calls.append(1) or real(*a))
    rep = RP.suggest(ARM, start, goal, env, opts, q0, math.inf, coverable=False)
    assert rep is not None and np.array_equal(rep.configuration, cands[want][-1])
    assert rep.guaranteed_from_there == ok[want] and not rep.covered
    assert len(calls) == (want + 1 if any(ok) else len(cands))


def test_a_plan_traces_each_manifold_once_and_reports_the_suggestion_in_its_timings(monkeypatch):
    from ftplan.solver.planning import steps

    q0, goal = UNCOVERABLE
    traced = []
    real = steps.self_motion
    monkeypatch.setattr(steps, "self_motion", lambda robot, x, **kw: traced.append(np.asarray(x).tobytes()) or real(robot, x, **kw))
    p = plan(ARM, None, goal, Obstacles.empty(2), PlanOptions(method="surface"), start_configuration=q0)
    assert p.status == "necessary_condition_failed" and p.reposition is not None
    assert len(traced) == len(set(traced)) == 2  # the goal (plan, suggestion, inner plan) and the start (suggestion)
    t = p.timings_ms
    assert "reposition" in t and t["total"] >= sum(v for k, v in t.items() if k != "total") - 1e-9
    # the same answer when every step traces its manifolds again
    traced.clear()

    class NoMemo:
        def get(self):
            return None

        def set(self, value):
            return None

        def reset(self, token):
            return None

    monkeypatch.setattr(steps, "_SHARED", NoMemo())
    again = plan(ARM, None, goal, Obstacles.empty(2), PlanOptions(method="surface", time_limit_s=31), start_configuration=q0)
    assert len(traced) > 2
    assert again.reason == p.reason and np.array_equal(again.reposition.path, p.reposition.path)
    assert np.array_equal(again.reposition.plan.path, p.reposition.plan.path)


def test_shared_manifolds_are_shared_read_only_within_the_block_only():
    from ftplan.solver.planning.steps import manifold, shared_manifolds

    x = np.array([150.0, 30.0])
    with shared_manifolds():
        a = manifold(ARM, x, "goal", 2.0)
        with shared_manifolds():  # nested: the outer block's memo
            assert manifold(ARM, x.copy(), "goal", 2.0) is a
        assert manifold(ARM, x, "goal", 3.0) is not a
        assert all(not c.samples.flags.writeable for c in a.components)
        with pytest.raises(ValueError):
            a.components[0].samples[0, 0] = 0.0
    b = manifold(ARM, x, "goal", 2.0)
    assert b is not a and b.components[0].samples.flags.writeable
    assert all(np.array_equal(u.samples, v.samples) for u, v in zip(a.components, b.components))
