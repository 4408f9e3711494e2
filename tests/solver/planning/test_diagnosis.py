"""The diagnosis of plans that are not guaranteed, checked against closed forms of the planar 3R arm.

With joint j of a planar 3R arm (links l1, l2, l3, continuous joints) locked, the other two joints
reach an annulus: joint 0 locked at a -> centred at l1 (cos a, sin a), radii |l2 - l3| .. l2 + l3;
joint 1 locked at b -> centred at the base, radii |L - l3| .. L + l3 with L = |l1 + l2 e^{ib}|;
joint 2 locked at c -> centred at the base, radii |l1 - L'| .. l1 + L' with L' = |l2 + l3 e^{ic}|.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftplan import solver
from ftplan.service import operations
from ftplan.service import schemas as S
from ftplan.solver.geometry.arm import Obstacles
from ftplan.solver.planning import PlanOptions, plan

L1 = L2 = L3 = 100.0
ARM = solver.preset("planar3-100")


def locked_annulus(j: int, value: float) -> tuple[np.ndarray, float, float]:
    """(centre, inner radius, outer radius) of the set the arm reaches with joint j locked at value."""
    if j == 0:
        return L1 * np.array([math.cos(value), math.sin(value)]), abs(L2 - L3), L2 + L3
    if j == 1:
        L = abs(L1 + L2 * complex(math.cos(value), math.sin(value)))
        return np.zeros(2), abs(L - L3), L + L3
    L = abs(L2 + L3 * complex(math.cos(value), math.sin(value)))
    return np.zeros(2), abs(L1 - L), L1 + L


def margin_outside(j: int, value: float, x: np.ndarray) -> float:
    """Signed distance of x outside the locked-joint annulus (> 0: unreachable)."""
    c, lo, hi = locked_annulus(j, value)
    d = float(np.linalg.norm(x - c))
    return max(lo - d, d - hi)


def fk_points(q: np.ndarray) -> np.ndarray:
    a = np.cumsum(q)
    steps = np.stack([[L1, L2, L3] * np.cos(a), [L1, L2, L3] * np.sin(a)], axis=1)
    return np.concatenate([[[0.0, 0.0]], np.cumsum(steps, axis=0)])


def seg_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    u = min(max(float(np.dot(p - a, b - a) / np.dot(b - a, b - a)), 0.0), 1.0)
    return float(np.linalg.norm(a + u * (b - a) - p))


def arm_disc_distance(q: np.ndarray, centre: np.ndarray, radius: float) -> float:
    P = fk_points(q)
    return min(seg_distance(centre, P[i], P[i + 1]) for i in range(3)) - radius


def test_unreachable_joints_match_the_closed_form():
    rng = np.random.default_rng(3)
    checked = 0
    while checked < 6:
        q0 = rng.uniform(-math.pi, math.pi, 3)
        goal = rng.uniform(-280, 280, 2)
        if np.linalg.norm(goal) > 290:
            continue
        margins = [margin_outside(j, q0[j], goal) for j in range(3)]
        if min(abs(m) for m in margins) < 5 or all(m < 0 for m in margins):
            continue  # near an annulus boundary (sampling decides) or failure tolerant
        p = plan(ARM, None, goal, Obstacles.empty(2), PlanOptions(method="surface"), start_configuration=q0)
        assert p.status == "necessary_condition_failed"
        d = p.diagnosis
        assert d is not None and d.step == "necessary"
        np.testing.assert_allclose(d.start_configuration, q0)
        expected = {j for j in range(3) if margins[j] > 0}
        assert {f.joint for f in d.failed_joints if f.reason == "unreachable"} == expected
        for f in d.failed_joints:
            assert f.locked_value_rad == pytest.approx(q0[f.joint])
            assert f"joint {f.joint} locked at" in p.reason
        checked += 1


def _locked_joint0_solutions(a: float, goal: np.ndarray) -> list[np.ndarray]:
    """Both 2-link IK solutions with joint 0 locked at a (closed form, law of cosines)."""
    base = L1 * np.array([math.cos(a), math.sin(a)])
    v = goal - base
    D = float(np.linalg.norm(v))
    c3 = (D**2 - L2**2 - L3**2) / (2 * L2 * L3)
    out = []
    for s in (1, -1):
        t3 = s * math.acos(c3)
        t2 = math.atan2(v[1], v[0]) - math.atan2(L3 * math.sin(t3), L2 + L3 * math.cos(t3)) - a
        out.append(np.array([a, t2, t3]))
    return out


def test_in_collision_names_the_obstacles_at_the_crossings():
    q0 = np.array([0.2, 0.9, -1.1])
    goal = np.array([60.0, 170.0])
    sols = _locked_joint0_solutions(q0[0], goal)
    for q in sols:  # the closed-form locked-joint solutions reach the goal
        np.testing.assert_allclose(fk_points(q)[-1], goal, atol=1e-9)
    centres = [0.5 * (fk_points(q)[2] + fk_points(q)[3]) for q in sols]  # middle of link 3
    far = [np.array([900.0, 900.0]), np.array([-900.0, 900.0])]
    obs = Obstacles(np.array(far + centres), np.array([5.0, 5.0, 4.0, 4.0]))
    for q in sols:
        assert min(arm_disc_distance(q, c, 4.0) for c in centres) < 0
    p = plan(ARM, None, goal, obs, PlanOptions(method="surface"), start_configuration=q0)
    assert p.status == "necessary_condition_failed"
    d = p.diagnosis
    assert d is not None
    reasons = {f.joint: f.reason for f in d.failed_joints}
    assert reasons.get(0) == "in_collision"
    assert set(d.blocking_obstacles) <= {2, 3} and d.blocking_obstacles
    for k in d.blocking_obstacles:
        assert f"{k}" in p.reason.split("blocking obstacle(s)")[1]


def test_goal_inside_an_obstacle_stops_at_the_obstacle_free_step():
    obs = Obstacles(np.array([[900.0, 0.0], [200.0, 0.0], [-900.0, 0.0]]), np.array([10.0, 10.0, 10.0]))
    p = plan(ARM, np.array([150.0, 0.0]) * -1, np.array([200.0, 0.0]), obs, PlanOptions(method="surface"))
    assert p.status == "necessary_condition_failed"
    assert p.diagnosis is not None and p.diagnosis.step == "obstacle_free"
    assert p.diagnosis.blocking_obstacles == (1,)


@pytest.mark.slow
def test_no_surface_names_the_blocking_obstacle_not_the_far_ones():
    far = [[900.0, 900.0], [-900.0, -900.0]]
    obs = Obstacles(np.array(far + [[60.0, 120.0], [150.0, 150.0]]), np.array([20.0, 20.0, 20.0, 20.0]))
    p = plan(ARM, np.array([150.0, 0.0]), np.array([50.0, 150.0]), obs, PlanOptions(method="surface"))
    assert p.status == "no_failure_surface"
    d = p.diagnosis
    assert d is not None and d.step == "sufficient" and d.rejection is not None
    assert d.blocking_obstacles and set(d.blocking_obstacles) <= {2, 3}
    assert d.rejection.replace("_", " ") in p.reason
    auto = plan(ARM, np.array([150.0, 0.0]), np.array([50.0, 150.0]), obs, PlanOptions(method="auto"))
    if auto.status != "guaranteed":
        assert auto.diagnosis is not None and auto.diagnosis.step == "complete"


def test_guaranteed_plans_carry_no_diagnosis_and_the_response_carries_it():
    ok = plan(ARM, np.array([150.0, 0.0]), np.array([-100.0, 150.0]), Obstacles.empty(2), PlanOptions(method="surface"))
    assert ok.status == "guaranteed" and ok.diagnosis is None
    req = S.PlanRequest.model_validate(
        {"robot": {"preset": "planar3-100"}, "start_configuration": [0.3, 0.5, 0.2], "goal": [0.0, 280.0],
         "options": {"method": "surface"}}
    )
    resp = operations.plan_op(req)
    assert resp.status == "necessary_condition_failed" and resp.diagnosis is not None
    assert resp.diagnosis.failed_joints[0].joint == 0 and resp.diagnosis.failed_joints[0].reason == "unreachable"
    assert '"diagnosis"' in resp.model_dump_json()


@pytest.mark.parametrize("name", ["planar3-100", "panda-dh", "panda"])
def test_per_obstacle_clearances_equal_one_obstacle_at_a_time(name):
    """The vectorised per-obstacle clearances (diagnosis.disc_clearances, numpy) equal, bit for bit, the
    clearance of an environment holding that obstacle alone on the numpy path of the segment
    clearance, and within two_paths.LENGTH_TOL on its compiled path, NaN and zero-length cores included."""
    from two_paths import assert_close

    import ftplan.solver.geometry.arm as geometry
    from ftplan.solver.planning.common import Environment
    from ftplan.solver.planning.diagnosis import obstacle_clearances

    robot = solver.preset(name)
    rng = np.random.default_rng(7)
    d = robot.dim
    scale = 100.0 if d == 2 else 0.4
    P = 13
    centers = rng.uniform(-2.5 * scale, 2.5 * scale, (P, d))
    radii = rng.uniform(0.0, 0.5 * scale, P)
    radii[3] = radii[4]
    Q = rng.uniform(-math.pi, math.pi, (300, robot.n))
    if robot.limited.any():
        Q = robot.lower + rng.uniform(0, 1, (300, robot.n)) * (robot.upper - robot.lower)
    Q[:3] = 0.0
    Q[5, 0] = np.nan
    env = Environment(robot, Obstacles(centers, radii))
    got = obstacle_clearances(env, Q)
    for native in (True, False):
        want = np.empty_like(got)
        for k in range(P):
            one = Environment(robot, Obstacles(centers[k : k + 1], radii[k : k + 1]))
            seg = robot.collision_segments(Q)
            rho = geometry._link_radii_array(one.radius, seg.shape[1])
            want[:, k] = geometry._segment_clearance(seg[:, :, 0], seg[:, :, 1], one.obstacles, rho, geometry._CHUNK_ELEMS, native)
            if not len(env.pairs):  # the environment's clearance takes the compiled loop where it runs
                if native:
                    np.testing.assert_array_equal(want[:, k], one.clearance(Q))
                else:
                    assert_close(want[:, k], one.clearance(Q), scale=scale)
        if native:
            assert_close(got, want, scale=scale)
        else:
            assert np.array_equal(got, want, equal_nan=True)
        assert np.isnan(got[5]).all()
