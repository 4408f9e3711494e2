"""Failure-tolerant planning for r >= 2 (the goal curve on an r-dimensional goal manifold): every
guaranteed plan's recoveries checked by forward kinematics and distances written here, the
necessary condition against dense sampling and closed forms, the hyperplane NLP against dense
sampling of M_g, and the HTTP API end to end."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fastapi.testclient import TestClient
from independent import dense, point_at, rot_x, trans

from ftplan.service.app import create_app
from ftplan.service.schemas import PlanResponse
from ftplan.service.settings import Settings
from ftplan.solver.errors import InvalidInputError
from ftplan.solver.geometry.arm import Obstacles
from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.manifolds.seeding import ik_solutions
from ftplan.solver.planning import PlanOptions, plan, recovery_path
from ftplan.solver.planning.common import Environment
from ftplan.solver.planning.goal_curve import goal_configurations
from ftplan.solver.robots import dh_robot, planar_robot, preset

L4 = 75.0
R4 = planar_robot([L4] * 4)
FAR = Obstacles(np.array([[0.0, -200.0], [-200.0, 0.0]]), np.array([30.0, 30.0]))
MID = Obstacles(np.array([[150.0, 120.0], [-100.0, 150.0]]), np.array([25.0, 30.0]))
NONE2 = Obstacles(np.zeros((0, 2)), np.zeros(0))
SURFACE = PlanOptions(method="surface")
AT = np.linspace(0.0, 1.0, 11)
#: joint-space step of the dense checks [rad]
FINE = math.radians(0.1)


# ------------------------------------------------------------------ references written here
def planar_points(theta):
    """(..., 5, 2) base, joints and tip of the 4R arm: cumulative angles times the link lengths."""
    phi = np.cumsum(theta, axis=-1)
    steps = L4 * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
    zero = np.zeros((*steps.shape[:-2], 1, 2))
    return np.concatenate([zero, np.cumsum(steps, axis=-2)], axis=-2)


def polyline_clearance(points, centers, radii):
    """(K, P, d) polylines -> (K,) least distance of a segment to a ball's centre minus its radius."""
    points = np.asarray(points, float).reshape(-1, *np.shape(points)[-2:])
    a, b = points[:, :-1, None, :], points[:, 1:, None, :]
    c = np.asarray(centers, float)[None, None]
    ab = b - a
    u = np.clip(np.sum((c - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-300), 0.0, 1.0)
    dist = np.linalg.norm(a + u[..., None] * ab - c, axis=-1)  # (K, segments, balls)
    return (dist - np.asarray(radii, float)).min(axis=(1, 2))


def _rz(t):
    """(K,) angles -> (K, 4, 4) rotations about z."""
    c, s = np.cos(t), np.sin(t)
    T = np.broadcast_to(np.eye(4), (len(t), 4, 4)).copy()
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
    return T


def dh_points(robot, thetas):
    """Modified-DH product for (K, n) configurations: the polylines (K, 2n + 2, 3) (origin, after
    each Rx Tx and each Rz Tz, tool point) and the tool frames' z-axes (K, 3)."""
    Q = np.atleast_2d(thetas)
    T = np.broadcast_to(np.eye(4), (len(Q), 4, 4)).copy()
    pts = [T[:, :3, 3].copy()]
    for i, lk in enumerate(robot.links):
        T = T @ rot_x(lk.alpha) @ trans(lk.a, 0, 0)
        pts.append(T[:, :3, 3].copy())
        T = T @ _rz(Q[:, i] + lk.offset) @ trans(0, 0, lk.d)
        pts.append(T[:, :3, 3].copy())
    pts.append(np.einsum("kij,j->ki", T[:, :3, :3], np.asarray(robot.tool)) + T[:, :3, 3])
    return np.stack(pts, axis=1), T[:, :3, 2]


def check_recoveries(p, fk_task, clear, goal, tol):
    """Every joint, 11 failure points: starts at the failure point, locked joint constant, inside
    the limits, free at FINE steps (``clear`` (K, n) -> (K,) > 0), ends at the goal task
    (``fk_task`` (K, n) -> (K, x) within tol)."""
    robot = p.robot
    assert np.all(clear(dense(p.path, FINE)) > 0)
    assert np.linalg.norm(fk_task(p.path[-1:])[0] - goal) < tol
    lim = np.asarray(robot.limited)
    for j in range(robot.n):
        for s in AT:
            rec = recovery_path(p, j, at=float(s))
            path = rec.path
            assert np.max(np.abs(path[0] - point_at(p.path, s))) < 1e-9
            assert np.all(path[:, j] == rec.locked_value)
            assert np.all(path[:, lim] >= np.asarray(robot.lower)[lim] - 1e-9)
            assert np.all(path[:, lim] <= np.asarray(robot.upper)[lim] + 1e-9)
            assert np.all(clear(dense(path, FINE)) > 0), (j, s)
            assert np.linalg.norm(fk_task(path[-1:])[0] - goal) < tol, (j, s)


# ------------------------------------------------------------------ planar 4R
@pytest.mark.parametrize(
    "obstacles, start, goal",
    [
        (FAR, (200.0, 50.0), (50.0, 200.0)),
        (MID, (100.0, 100.0), (150.0, 50.0)),
        (NONE2, (180.0, -60.0), (120.0, 150.0)),
        (MID, (100.0, 100.0), (101.0, 100.5)),  # closer than one step: the trivial plan
    ],
)
def test_4r_guaranteed_plans_recover_from_every_failure(obstacles, start, goal):
    p = plan(R4, np.array(start), np.array(goal), obstacles, SURFACE)
    assert p.status == "guaranteed", p.reason
    assert np.linalg.norm(planar_points(p.path[0])[-1] - start) < 1e-6
    c, rad = obstacles.centers, obstacles.radii

    def clear(Q):
        return polyline_clearance(planar_points(Q), c, rad) if len(c) else np.ones(len(Q))

    check_recoveries(p, lambda Q: planar_points(Q)[:, -1], clear, np.array(goal), 1e-6)


def test_4r_from_a_start_configuration():
    theta = np.array([-0.5, 0.4, 0.6, 0.3])
    goal = np.array([200.0, -50.0])
    p = plan(R4, None, goal, MID, SURFACE, start_configuration=theta)
    assert p.status == "guaranteed", p.reason
    assert np.array_equal(p.path[0], theta)
    check_recoveries(p, lambda Q: planar_points(Q)[:, -1], lambda Q: polyline_clearance(planar_points(Q), MID.centers, MID.radii), goal, 1e-6)


def test_4r_recoveries_take_proven_shortcuts():
    """r >= 2: a recovery may leave the surface.  Every recovery is no longer than the surface's own
    (``shortcut=False``); a shortcut is one straight motion with the failed joint constant, free at
    FINE steps by the distances written here, ending at the goal; some failures take one."""
    from ftplan.solver.planning.recovery import recover_on_surface

    goal = np.array([150.0, 50.0])
    p = plan(R4, np.array([100.0, 100.0]), goal, MID, SURFACE)
    assert p.status == "guaranteed", p.reason
    shortcuts = 0
    for j in range(R4.n):
        for s in AT:
            rec = recovery_path(p, j, at=float(s))
            surf = recover_on_surface(p, j, at=float(s), shortcut=False)
            assert surf.route == "surface"
            length = lambda P: float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())  # noqa: E731
            assert length(rec.path) <= length(surf.path) + 1e-9
            if rec.route != "shortcut":
                assert np.array_equal(rec.path, surf.path)
                continue
            shortcuts += 1
            a, b = rec.path[0], rec.path[-1]
            u = (rec.path - a) @ (b - a) / max(float(np.dot(b - a, b - a)), 1e-300)
            assert np.allclose(rec.path, a + u[:, None] * (b - a), atol=1e-9)  # one straight motion
            assert np.all(rec.path[:, j] == surf.locked_value)
            assert np.all(polyline_clearance(planar_points(dense(rec.path, FINE)), MID.centers, MID.radii) > 0)
            assert np.linalg.norm(planar_points(b)[-1] - goal) < 1e-6
    assert shortcuts >= 5, shortcuts


def test_4r_guaranteed_where_the_3r_provably_cannot():
    """A hand-made case without obstacles: from x_s = (60, 0) to x_g = (200, 150) the 002 3R
    (links 100 x 3) loses the goal after some single failure from every configuration of M_s, by
    the closed-form reach of each locked arm checked on a dense closed-form sampling of M_s; the
    4R (75 x 4, same reach) is guaranteed, and every recovery passes the test's own FK check."""
    from closed_form import preimage

    xs, xg = np.array([60.0, 0.0]), np.array([200.0, 150.0])
    r3 = preset("planar3-100")
    p3 = plan(r3, xs, xg, NONE2, SURFACE)
    assert p3.status == "necessary_condition_failed", p3.reason
    comps, _ = preimage([100.0, 100.0, 100.0], xs, n=40001)
    R = float(np.linalg.norm(xg))
    worst, spacing = np.inf, 0.0
    for Q in comps:
        t0, t1, t2 = Q[:, 0], Q[:, 1], Q[:, 2]
        p1 = 100.0 * np.stack([np.cos(t0), np.sin(t0)], axis=1)
        # margin by which each locked arm misses x_g (> 0: unreachable), joint by joint
        miss0 = np.linalg.norm(xg - p1, axis=1) - 200.0  # joints 1, 2 free: a 100-100 arm from p1
        d1 = np.abs(100.0 + 100.0 * np.exp(1j * t1))  # joint 1 locked: a rigid 0-2 link, then link 3
        miss1 = np.maximum(np.abs(d1 - 100.0) - R, R - (d1 + 100.0))
        d2 = np.abs(100.0 + 100.0 * np.exp(1j * t2))  # joint 2 locked: a rigid last pair of links
        miss2 = np.maximum(np.abs(100.0 - d2) - R, R - (100.0 + d2))
        lost = np.max(np.stack([miss0, miss1, miss2]), axis=0)
        worst = min(worst, float(lost.min()))
        spacing = max(spacing, float(np.max(np.linalg.norm(wrapped(np.diff(Q, axis=0)), axis=1))))
    # every miss margin is 300-Lipschitz in the joints: the samples' spacing cannot hide a reach
    assert worst > 300.0 * spacing, (worst, spacing)
    p4 = plan(R4, xs, xg, NONE2, SURFACE)
    assert p4.status == "guaranteed", p4.reason
    check_recoveries(p4, lambda Q: planar_points(Q)[:, -1], lambda Q: np.ones(len(Q)), xg, 1e-6)


def dense_goal_manifold(x, step_deg=0.5):
    """Points of the 4R's M_g = f^{-1}(x): theta_0, theta_1 on a grid, the last two joints from the
    closed-form two-link inverse kinematics (both elbows)."""
    g = np.radians(np.arange(-180.0, 180.0, step_deg))
    t0, t1 = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    p2 = L4 * np.stack([np.cos(t0) + np.cos(t0 + t1), np.sin(t0) + np.sin(t0 + t1)], axis=1)
    d = x - p2
    dist2 = np.sum(d**2, axis=1)
    c3 = (dist2 - 2 * L4**2) / (2 * L4**2)
    ok = np.abs(c3) <= 1
    out = []
    for sign in (1.0, -1.0):
        t3 = sign * np.arccos(np.clip(c3[ok], -1, 1))
        phi2 = np.arctan2(d[ok, 1], d[ok, 0]) - np.arctan2(L4 * np.sin(t3), L4 + L4 * np.cos(t3))
        t2 = phi2 - t0[ok] - t1[ok]
        out.append(np.stack([t0[ok], t1[ok], t2, t3], axis=1))
    Q = np.concatenate(out)
    return (Q + np.pi) % (2 * np.pi) - np.pi


def wrapped(d):
    return (d + np.pi) % (2 * np.pi) - np.pi


def test_goal_configurations_against_dense_sampling():
    goal = np.array([120.0, 150.0])
    theta_s = np.array([-0.4, 0.9, 0.2, -0.5])
    xp = kinematics(R4).target_param(goal)
    env = Environment(R4, NONE2)
    gc = goal_configurations(R4, theta_s, xp, env, ik_solutions(R4, goal, 64, seed=1))
    Q = dense_goal_manifold(goal)
    for j, g in enumerate(gc.configs):
        assert g is not None
        assert np.linalg.norm(planar_points(g)[-1] - goal) < 1e-8
        assert g[j] == theta_s[j]
        on = np.abs(wrapped(Q[:, j] - theta_s[j])) < math.radians(0.5)
        assert on.sum() > 100
        nearest = np.linalg.norm(wrapped(Q[on] - theta_s), axis=1).min()
        assert np.linalg.norm(g - theta_s) <= nearest + 0.03, (j, np.linalg.norm(g - theta_s), nearest)


@pytest.mark.parametrize("batched", [True, False])
def test_connect_walks_on_the_goal_manifold(batched, monkeypatch):
    """Step 3's connection between two goal configurations far apart on M_g (the batched chord
    projection, and the point-by-point walk when that is refused): ends exact, every sample on M_g
    by the FK written here, consecutive samples within a step."""
    from ftplan.solver.planning import goal_curve as GC

    goal = np.array([120.0, 150.0])
    xp = kinematics(R4).target_param(goal)
    Q = dense_goal_manifold(goal, step_deg=5.0)
    a = Q[0]
    # a goal configuration a third of the way through the dense samples ordered by distance from a
    b = Q[np.argsort(np.linalg.norm(Q - a, axis=1))[len(Q) // 3]]
    for q in (a, b):
        assert np.linalg.norm(planar_points(q)[-1] - goal) < 1e-9
    if not batched:
        monkeypatch.setattr(GC, "_connect_batched", lambda *args: None)
    step = math.radians(2.0)
    S = GC.connect(R4, a, b, xp, step)
    assert S is not None
    assert np.array_equal(S[0], a) and np.array_equal(S[-1], b)
    assert np.max(np.linalg.norm(planar_points(S)[:, -1] - goal, axis=1)) < 1e-6
    assert np.max(np.linalg.norm(np.diff(S, axis=0), axis=1)) <= step
    assert len(S) >= np.linalg.norm(b - a) / step


def test_hyperplane_kkt_newton_meets_the_first_order_conditions():
    """The batched Newton iteration on the hyperplane NLP's first-order conditions: each result lies
    on M_g with theta_j = theta_s,j, and theta - theta_s is orthogonal to M_g ∩ H_j (the NLP's
    first-order condition) with the tangent from a finite-difference Jacobian of the FK written
    here; it is never farther from theta_s than the start it came from moved onto H_j."""
    from ftplan.solver.planning.goal_curve import _kkt_solutions, _locked_rows

    goal = np.array([120.0, 150.0])
    theta_s = np.array([-0.4, 0.9, 0.2, -0.5])
    xp = kinematics(R4).target_param(goal)
    seeds = ik_solutions(R4, goal, 16, seed=3)
    problems = []
    for j in range(4):
        S = seeds.copy()
        S[:, j] = theta_s[j]
        problems += [(j, b) for b in _locked_rows(R4, S, xp, j, float(theta_s[j])) if b is not None]
    sols = [(j, q) for (j, _), q in zip(problems, _kkt_solutions(R4, theta_s, xp, problems)) if q is not None]
    assert len(sols) >= len(problems) // 2
    h = 1e-6
    for j, q in sols:
        assert np.linalg.norm(planar_points(q)[-1] - goal) < 1e-6
        assert abs(q[j] - theta_s[j]) < 1e-12
        free = [i for i in range(4) if i != j]
        Jf = np.stack([(planar_points(q + h * np.eye(4)[i])[-1] - planar_points(q - h * np.eye(4)[i])[-1]) / (2 * h)
                       for i in free], axis=1)
        t = np.linalg.svd(Jf)[2][-1]  # the tangent of M_g ∩ H_j in the free joints
        assert abs(float(np.dot((q - theta_s)[free], t))) < 1e-6 * max(1.0, float(np.linalg.norm(q - theta_s)))
    assert {j for j, _ in sols} == {0, 1, 2, 3}


def test_4r_necessary_condition_failed_from_a_start_configuration():
    goal = np.array([0.0, 250.0])
    theta = np.array([-0.5, 0.3, 0.3, 0.3])
    p = plan(R4, None, goal, NONE2, SURFACE, start_configuration=theta)
    assert p.status == "necessary_condition_failed"
    assert "joint 0" in p.reason and "-0.5" in p.reason
    d = p.diagnosis  # the same in fields
    assert d is not None and d.step == "necessary" and np.array_equal(d.start_configuration, theta)
    assert [(f.joint, f.locked_value_rad, f.reason) for f in d.failed_joints] == [(0, -0.5, "unreachable")]
    from ftplan.solver.planning.diagnosis import describe

    assert p.reason.count(f"({describe(d)})") == 1  # the diagnosis clause once
    # closed form: with theta_0 = v locked, the last three links must reach x_g - l u(v)
    assert np.linalg.norm(goal - L4 * np.array([math.cos(-0.5), math.sin(-0.5)])) > 3 * L4
    # dense sampling of M_g: no point near the hyperplane theta_0 = -0.5
    Q = dense_goal_manifold(goal)
    assert np.min(np.abs(wrapped(Q[:, 0] + 0.5))) > 0.05


@pytest.mark.slow
def test_4r_necessary_condition_failed_from_a_start_point():
    start, goal = np.array([250.0, 0.0]), np.array([-250.0, 0.0])
    p = plan(R4, start, goal, NONE2, SURFACE)
    assert p.status == "necessary_condition_failed", p.reason
    assert "joint 0" in p.reason
    d = p.diagnosis
    assert d is not None and d.step == "necessary" and [f.joint for f in d.failed_joints] == [0]
    assert d.failed_joints[0].locked_value_rad == d.start_configuration[0]
    v = np.radians(np.arange(-180, 180, 0.05))
    u = L4 * np.stack([np.cos(v), np.sin(v)], axis=1)
    both = (np.linalg.norm(start - u, axis=1) <= 3 * L4) & (np.linalg.norm(goal - u, axis=1) <= 3 * L4)
    assert not both.any()


def test_complete_method_needs_r1():
    with pytest.raises(InvalidInputError, match="r = 1"):
        plan(R4, np.array([200.0, 50.0]), np.array([50.0, 200.0]), NONE2, PlanOptions(method="complete"))


# ------------------------------------------------------------------ the Panda
PANDA = preset("panda-dh")
Q0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
SPHERE = Obstacles(np.array([[0.3, -0.5, 0.3]]), np.array([0.1]))


def panda(task):
    p = PANDA
    return dh_robot(p.links, convention=p.convention, tool=p.tool, joint_limits=list(zip(p.lower, p.upper)), task=task)


@pytest.mark.slow
@pytest.mark.parametrize(
    "task, q1",
    [("position", [0.8, 0.1, 0.0, -1.6, 0.0, 1.8, 0.8]), ("axis", [0.3, -0.2, 0.0, -2.0, 0.0, 1.9, 0.8])],
)
def test_panda_guaranteed_recoveries(task, q1):
    robot = panda(task)
    pts, z = dh_points(robot, np.array(q1))
    goal = pts[0, -1] if task == "position" else np.concatenate([pts[0, -1], z[0]])

    def fk(Q):
        pq, zq = dh_points(robot, Q)
        return pq[:, -1] if task == "position" else np.concatenate([pq[:, -1], zq], axis=1)

    def clear(Q):
        return polyline_clearance(dh_points(robot, Q)[0], SPHERE.centers, SPHERE.radii)

    assert clear(Q0[None])[0] > 0
    p = plan(robot, None, goal, SPHERE, SURFACE, start_configuration=Q0)
    assert p.status == "guaranteed", p.reason
    check_recoveries(p, fk, clear, goal, 1e-6)


@pytest.mark.slow
def test_panda_goal_curve_inside_failure_hyperplanes():
    """Start and goal share joints 2, 4 and 6 exactly, so the goal curve runs inside their failure
    hyperplanes and several joints cross at one node.  Both goals, the test's own DH product and
    the kinematics' task vector (1e-16 apart), are guaranteed (each joint keeps a node of its
    own), and every recovery passes the test's FK and ball-distance check."""
    robot = panda("axis")
    q1 = np.array([0.3, -0.2, 0.0, -2.0, 0.0, 1.9, 0.8])
    pts, z = dh_points(robot, q1)
    mine = np.concatenate([pts[0, -1], z[0]])
    theirs = kinematics(robot).task_vector(q1[None])[0]

    def fk(Q):
        pq, zq = dh_points(robot, Q)
        return np.concatenate([pq[:, -1], zq], axis=1)

    def clear(Q):
        return polyline_clearance(dh_points(robot, Q)[0], SPHERE.centers, SPHERE.radii)

    for goal in (mine, theirs):
        p = plan(robot, None, goal, SPHERE, SURFACE, start_configuration=Q0)
        assert p.status == "guaranteed", p.reason
        check_recoveries(p, fk, clear, mine, 1e-6)


# ------------------------------------------------------------------ HTTP
@pytest.fixture(scope="module")
def client():
    app = create_app(Settings(workers=1, max_queue=2, warm_workers=False, max_time_limit_s=60, default_time_limit_s=60))
    with TestClient(app) as c:
        yield c


@pytest.mark.slow
def test_http_plans_for_r2_and_r4(client):
    circles = [{"type": "circle", "center": c.tolist(), "radius": float(r)} for c, r in zip(MID.centers, MID.radii)]
    req = {"robot": {"type": "planar", "link_lengths": [L4] * 4}, "start": [100.0, 100.0], "goal": [150.0, 50.0], "obstacles": circles}
    resp = client.post("/v1/plans", json=req)
    assert resp.status_code == 200, resp.text
    body = PlanResponse.model_validate(resp.json())
    assert body.status == "guaranteed"
    rec = client.post("/v1/plans/recovery", json={**req, "failure": {"joint": 1, "at": 0.5}})
    assert rec.status_code == 200, rec.text
    path = np.array(rec.json()["path"])
    assert np.all(path[:, 1] == rec.json()["locked_value"])
    assert np.linalg.norm(planar_points(path[-1])[-1] - req["goal"]) < 1e-6
    assert rec.json()["route"] == recovery_path(plan(R4, np.array(req["start"]), np.array(req["goal"]), MID, PlanOptions()), 1,
                                                at=0.5).route

    p = PANDA
    robot = {"type": "dh", "convention": "modified", "links": [{"a": lk.a, "alpha": lk.alpha, "d": lk.d} for lk in p.links],
             "tool": list(p.tool), "joint_limits": [[lo, hi] for lo, hi in zip(p.lower, p.upper)], "task": "position"}
    goal = dh_points(panda("position"), np.array([0.8, 0.1, 0.0, -1.6, 0.0, 1.8, 0.8]))[0][0, -1]
    sphere = [{"type": "sphere", "center": SPHERE.centers[0].tolist(), "radius": float(SPHERE.radii[0])}]
    resp = client.post("/v1/plans", json={"robot": robot, "start_configuration": Q0.tolist(), "goal": goal.tolist(), "obstacles": sphere})
    assert resp.status_code == 200, resp.text
    body = PlanResponse.model_validate(resp.json())
    assert body.status == "guaranteed"
    bad = client.post("/v1/plans", json={"robot": robot, "start_configuration": Q0.tolist(), "goal": goal.tolist(),
                                          "options": {"method": "complete"}})
    assert bad.status_code == 422 and bad.headers["content-type"].startswith("application/problem+json")
