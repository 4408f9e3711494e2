"""The spatial axis task (tool point + direction of the tool frame's z-axis, m = 5) against
independent computations written here: a 4x4 homogeneous-matrix DH forward kinematics (both
conventions), central finite differences of that FK and of the task error, singular values of
finite-difference Jacobians, and a dense check of the slerp's great circle."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from independent import rot_x, trans

from ftplan.service.app import create_app
from ftplan.service.settings import Settings
from ftplan.solver.constraints import joint_constraints
from ftplan.solver.control import trajectory
from ftplan.solver.errors import InvalidInputError, InvalidRobotError
from ftplan.solver.kinematics.measures import failure_tolerance
from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.manifolds.bounds import manifold_boxes
from ftplan.solver.manifolds.components import self_motion
from ftplan.solver.manifolds.seeding import ik_solutions, random_configurations
from ftplan.solver.robots import DHLink, dh_robot, planar_robot, preset, task_kind

PI = math.pi

#: a generic 6-joint standard-DH arm (no parallel or intersecting special axes): r = 6 - 5 = 1
ARM6 = [(0.0, PI / 2, 0.4), (0.45, 0.0, 0.0), (0.35, 0.3, 0.05), (0.0, PI / 2, 0.1), (0.1, -PI / 2, 0.25), (0.08, PI / 3, 0.1)]
ARM6_TOOL = (0.05, 0.02, 0.1)


def _arm6(limits=None):
    return dh_robot([DHLink(a, al, d) for a, al, d in ARM6], tool=ARM6_TOOL, joint_limits=limits, task="axis", name="arm6")


def _panda_axis():
    p = preset("panda-dh")  # the DH table of the Panda (the "panda" preset is its URDF)
    return dh_robot(p.links, convention=p.convention, tool=p.tool, joint_limits=list(zip(p.lower, p.upper)), task="axis")


# ------------------------------------------------------------------ reference FK (written here)
def _rz(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def ref_frame(robot, theta):
    """(tool point, 3x3 tool rotation) by the product of the DH link transforms."""
    T = np.eye(4)
    for lk, th in zip(robot.links, theta):
        if robot.convention == "standard":
            T = T @ _rz(th + lk.offset) @ trans(0, 0, lk.d) @ trans(lk.a, 0, 0) @ rot_x(lk.alpha)
        else:
            T = T @ rot_x(lk.alpha) @ trans(lk.a, 0, 0) @ _rz(th + lk.offset) @ trans(0, 0, lk.d)
    return T[:3, :3] @ np.asarray(robot.tool) + T[:3, 3], T[:3, :3]


def ref_task(robot, theta):
    p, R = ref_frame(robot, theta)
    return np.concatenate([p, R[:, 2]])


def ref_jacobian(robot, theta, h=1e-6):
    """5 x n: central differences of the tool point and of z, the latter in the tool's (x, y) basis
    (any orthonormal basis of the plane orthogonal to z gives the same singular values)."""
    _, R = ref_frame(robot, theta)
    B = R[:, :2]
    cols = []
    for i in range(robot.n):
        d = np.zeros(robot.n)
        d[i] = h
        diff = (ref_task(robot, theta + d) - ref_task(robot, theta - d)) / (2 * h)
        cols.append(np.concatenate([diff[:3], B.T @ diff[3:]]))
    return np.array(cols).T


def _on_task(robot, samples, target, tol=1e-6):
    z_star = target[3:] / np.linalg.norm(target[3:])
    for th in samples:
        x = ref_task(robot, th)
        assert np.linalg.norm(x[:3] - target[:3]) < tol
        assert np.linalg.norm(x[3:] - z_star) < tol
        assert x[3:] @ z_star > 0


# ------------------------------------------------------------------ task map, error, Jacobian
def test_sizes_and_describe():
    r = _panda_axis()
    assert (r.n, r.m, r.r, r.task, r.task_kind.x_len, r.task_kind.xp_len) == (7, 5, 2, "axis", 6, 6)
    assert _arm6().r == 1
    assert r.describe()["task"] == "axis" and r.describe()["m"] == 5


def test_task_vector_matches_dh_product():
    r = _panda_axis()
    kin = kinematics(r)
    th = random_configurations(r, 200, np.random.default_rng(0))
    x = kin.task_vector(th)
    assert x.shape == (200, 6)
    ref = np.array([ref_task(r, t) for t in th])
    assert np.max(np.abs(x - ref)) < 1e-12


@pytest.mark.parametrize("make", [_panda_axis, _arm6])
def test_jacobian_is_minus_error_derivative_at_the_solution(make):
    r = make()
    kin = kinematics(r)
    h = 1e-6
    for th in random_configurations(r, 20, np.random.default_rng(1)):
        xp = kin.target_param(ref_task(r, th))
        e0 = np.asarray(kin.residual(th, xp)).ravel()
        assert e0.shape == (5,) and np.linalg.norm(e0) < 1e-12
        fd = np.zeros((5, r.n))
        for i in range(r.n):
            d = np.zeros(r.n)
            d[i] = h
            fd[:, i] = (np.asarray(kin.residual(th + d, xp)).ravel() - np.asarray(kin.residual(th - d, xp)).ravel()) / (2 * h)
        J = np.asarray(kin.jac(th))
        assert J.shape == (5, r.n)
        assert np.max(np.abs(fd + J)) < 1e-6
        assert np.linalg.matrix_rank(J, tol=1e-6) == 5


def test_jacobian_matches_finite_differences_of_the_fk():
    r = _panda_axis()
    kin = kinematics(r)
    for th in random_configurations(r, 20, np.random.default_rng(2)):
        assert np.max(np.abs(np.asarray(kin.jac(th)) - ref_jacobian(r, th))) < 1e-6


def test_error_is_zero_only_at_the_target_direction():
    r = _arm6()
    kin = kinematics(r)
    for th in random_configurations(r, 50, np.random.default_rng(3)):
        x = ref_task(r, th)
        anti = np.concatenate([x[:3], -x[3:]])  # same point, opposite direction: not a solution
        e = np.asarray(kin.residual(th, kin.target_param(anti))).ravel()
        assert np.all(np.isfinite(e)) and np.linalg.norm(e) > 7000  # the pole zone: offset 1e4, quotient <= 2830
        # a target direction tilted by angle a toward the tool x-axis: e_rot = (2 tan(a / 2), 0);
        # within 1.4e-3 rad of the pole (1 + cos a < 1e-6): (2 sin a / 1e-6 + 1e4, 0)
        _, R = ref_frame(r, th)
        for a in (0.3, 2.5, PI - 1e-2, PI - 1e-4):
            tilted = np.concatenate([x[:3], math.cos(a) * R[:, 2] + math.sin(a) * R[:, 0]])
            e = np.asarray(kin.residual(th, kin.target_param(tilted))).ravel()
            zone = 1 + math.cos(a) < 1e-6
            expected = 2 * math.sin(a) / 1e-6 + 1e4 if zone else 2 * math.tan(a / 2)
            assert np.linalg.norm(e[:3]) < 1e-12
            rel = 1e-9 + 1e-15 / (1 + math.cos(a))  # 1 + c carries a rounding error of ~1e-16
            assert abs(e[3] - expected) < rel * expected and abs(e[4]) < rel * expected


def test_target_axis_is_normalised():
    r = _arm6()
    kin = kinematics(r)
    x = ref_task(r, np.full(6, 0.3))
    scaled = np.concatenate([x[:3], 7.5 * x[3:]])
    assert np.allclose(kin.target_param(scaled), x, atol=1e-15)


# ------------------------------------------------------------------ inverse kinematics
@pytest.mark.slow
def test_newton_ik_reaches_the_direction_not_its_opposite():
    r = _panda_axis()
    kin = kinematics(r)
    rng = np.random.default_rng(4)
    targets = np.array([ref_task(r, t) for t in random_configurations(r, 50, rng)])
    starts = random_configurations(r, 32, rng)
    for k, x in enumerate(targets):
        sols = ik_solutions(r, x, count=16, seed=k)
        assert len(sols) > 0
        _on_task(r, sols, x, tol=1e-8)
        for th in sols:
            assert ref_task(r, th)[3:] @ x[3:] > 0.999999
        # raw Newton from arbitrary starts: whatever reaches the point with z parallel to z* has z = +z*
        raw = np.asarray(kin.mapped("newton_ik", 32)(starts.T, kin.target_param(x))).T
        for th in raw[np.all(np.isfinite(raw), axis=1)]:
            y = ref_task(r, th)
            if np.linalg.norm(y[:3] - x[:3]) < 1e-6 and np.linalg.norm(np.cross(y[3:], x[3:])) < 1e-6:
                assert y[3:] @ x[3:] > 0


# ------------------------------------------------------------------ self-motion, k_fm, boxes, constraints
@pytest.mark.slow
@pytest.mark.parametrize("limits", [None, [(-2.5, 2.5)] * 6])
def test_self_motion_r1_traces_the_pre_image(limits):
    r = _arm6(limits)
    rng = np.random.default_rng(5)
    for _ in range(3):
        x = ref_task(r, rng.uniform(-2.0, 2.0, 6))
        sm = self_motion(r, x)
        assert sm.components
        for c in sm.components:
            assert c.dimension == 1
            assert c.closed or all(c.ends_at_limit)
            _on_task(r, c.samples, x)
            if limits is None:
                assert c.closed


@pytest.mark.slow
def test_panda_spiral_samples_on_the_task():
    r = _panda_axis()
    x = ref_task(r, random_configurations(r, 1, np.random.default_rng(6))[0])
    sm = self_motion(r, x)
    assert sm.components and all(c.dimension == 2 for c in sm.components)
    for c in sm.components:
        _on_task(r, c.samples[:: max(1, len(c.samples) // 400)], x)


def test_k_fm_is_sigma5_of_the_locked_jacobians():
    r = _panda_axis()
    th = random_configurations(r, 30, np.random.default_rng(7))
    ft = failure_tolerance(r, th)
    assert np.all(np.isfinite(ft.k_fm)) and np.all(ft.k_fm >= 0)
    for k, t in enumerate(th):
        J = ref_jacobian(r, t)
        per = [np.linalg.svd(np.delete(J, f, axis=1), compute_uv=False)[4] for f in range(r.n)]
        assert abs(ft.k_fm[k] - min(per)) < 1e-6
        assert ft.worst_joint[k] == int(np.argmin(per)) or abs(per[ft.worst_joint[k]] - min(per)) < 1e-6


@pytest.mark.slow
def test_bounding_boxes_and_joint_constraints():
    r = _arm6([(-2.5, 2.5)] * 6)
    rng = np.random.default_rng(8)
    th = rng.uniform(-2.0, 2.0, 6)
    x = ref_task(r, th)
    sm = self_motion(r, x)
    for c, b in zip(sm.components, manifold_boxes(r, sm)):
        assert np.all(c.samples >= b.bounds[:, 0] - 1e-9) and np.all(c.samples <= b.bounds[:, 1] + 1e-9)
        refined = [e for e in b.minima + b.maxima if e is not None and e.refined]
        assert refined
        _on_task(r, [e.theta for e in refined], x)
    pts = np.array([x, ref_task(r, th + 0.2)])
    jc = joint_constraints(r, pts)
    assert jc.feasible and jc.constraints is not None
    for p, w in zip(pts, jc.witnesses):
        assert w is not None
        _on_task(r, [w], p)
        assert np.all(w >= jc.constraints[:, 0] - 1e-9) and np.all(w <= jc.constraints[:, 1] + 1e-9)


# ------------------------------------------------------------------ trajectories
def test_segment_slerp_and_target_rate():
    r = _arm6()
    kin = kinematics(r)
    rng = np.random.default_rng(9)
    th_a, th_b = rng.uniform(-2, 2, 6), rng.uniform(-2, 2, 6)
    x_a, x_b = ref_task(r, th_a), ref_task(r, th_b)
    seg = r.task_kind.segment(x_a, x_b)
    alpha = math.acos(np.clip(x_a[3:] @ x_b[3:], -1, 1))
    normal = np.cross(x_a[3:], x_b[3:])
    for s in np.linspace(0, 1, 41):
        xp = seg.at(s)
        z = xp[3:]
        assert abs(np.linalg.norm(z) - 1) < 1e-12 and abs(z @ normal) < 1e-12  # on the great circle
        assert abs(math.acos(np.clip(z @ x_a[3:], -1, 1)) - s * alpha) < 1e-7
        assert np.allclose(xp[:3], x_a[:3] + s * (x_b[:3] - x_a[:3]), atol=1e-14)
    assert np.allclose(seg.at(1.0), x_b, atol=1e-12)
    # dxp/ds and the target rate of the error against central differences
    h = 1e-6
    for s in (0.2, 0.5, 0.8):
        fd = (seg.at(s + h) - seg.at(s - h)) / (2 * h)
        assert np.max(np.abs(seg.rate(s) - fd)) < 1e-7
        th = rng.uniform(-2, 2, 6)
        de = (np.asarray(kin.residual(th, seg.at(s + h))) - np.asarray(kin.residual(th, seg.at(s - h)))).ravel() / (2 * h)
        assert np.max(np.abs(np.asarray(kin.target_rate(th, seg.at(s), seg.rate(s))).ravel() - de)) < 1e-5
    # antipodal directions: some great circle, still unit and ending at z_b
    anti = r.task_kind.segment(x_a, np.concatenate([x_b[:3], -x_a[3:]]))
    assert abs(np.linalg.norm(anti.at(0.5)[3:]) - 1) < 1e-12 and abs(anti.at(0.5)[3:] @ x_a[3:]) < 1e-12


@pytest.mark.slow
def test_trajectory_tracks_position_and_axis():
    r = _arm6()
    th = np.random.default_rng(3).uniform(-2, 2, 6)
    start = th + 0.3
    pts = np.array([ref_task(r, start), ref_task(r, th + np.array([0.2, -0.3, 0.2, 0.4, -0.3, 0.5]))])
    assert math.degrees(math.acos(pts[0, 3:] @ pts[1, 3:])) > 30  # the axis really turns
    box = np.array([[-PI, PI]] * 6)
    tr = trajectory(r, pts, box, start)
    assert tr.reached == [True, True] and set(tr.phases) == {"track", "end"}
    final = ref_task(r, tr.configurations[-1])
    assert np.linalg.norm(final[:3] - pts[1, :3]) < 1e-4 and np.linalg.norm(final[3:] - pts[1, 3:]) < 1e-4
    # the feed-forward follows the moving direction: the tracking error stays small along the way
    assert np.max(tr.task_errors[np.array(tr.phases) == "track"]) < 5e-3


# ------------------------------------------------------------------ bad input
def test_bad_axis_targets_are_invalid_input():
    r = _arm6()
    kin = kinematics(r)
    x = ref_task(r, np.zeros(6))
    for axis in ([0.0, 0.0, 0.0], [1e-10, 0.0, 0.0], [float("nan"), 0.0, 1.0], [float("inf"), 0.0, 0.0]):
        with pytest.raises(InvalidInputError):
            kin.target_param(np.concatenate([x[:3], axis]))
    with pytest.raises(InvalidInputError):
        self_motion(r, np.concatenate([x[:3], [0.0, 0.0, 0.0]]))
    with pytest.raises(InvalidInputError):
        kin.target_param(x[:5])  # 5 numbers: the axis task takes 6
    with pytest.raises(InvalidInputError):
        joint_constraints(r, x[None, :5])


def test_axis_task_needs_a_spatial_arm():
    with pytest.raises(InvalidRobotError):
        planar_robot([1.0, 1.0, 1.0, 1.0], task="axis")
    with pytest.raises(InvalidRobotError):
        task_kind(2, "axis")
    with pytest.raises(InvalidRobotError):  # n = m = 5: not redundant
        dh_robot([DHLink(a, al, d) for a, al, d in ARM6[:5]], tool=ARM6_TOOL, task="axis")


@pytest.fixture(scope="module")
def client():
    app = create_app(Settings(workers=1, max_queue=2, warm_workers=False, max_time_limit_s=60, default_time_limit_s=60))
    with TestClient(app) as c:
        yield c


DH_AXIS = {"type": "dh", "links": [{"a": a, "alpha": al, "d": d} for a, al, d in ARM6], "tool": list(ARM6_TOOL), "task": "axis"}


def _problem(resp, status):
    assert resp.status_code == status, resp.text
    assert resp.headers["content-type"].startswith("application/problem+json")
    return resp.json()


@pytest.mark.slow
def test_http_axis_self_motion(client):
    x = ref_task(_arm6(), np.full(6, 0.4))
    resp = client.post("/v1/self-motion", json={"robot": DH_AXIS, "target": x.tolist(), "refine_bounds": False})
    assert resp.status_code == 200, resp.text
    comps = resp.json()["components"]
    assert comps
    for c in comps:
        _on_task(_arm6(), np.array(c["samples"]), x)


@pytest.mark.slow
def test_http_bad_axis_is_problem_json(client):
    x = ref_task(_arm6(), np.full(6, 0.4))
    zero = client.post("/v1/self-motion", json={"robot": DH_AXIS, "target": [*x[:3].tolist(), 0.0, 0.0, 0.0]})
    assert "axis" in _problem(zero, 422)["detail"]
    body = json.dumps({"robot": DH_AXIS, "target": [*x[:3].tolist(), "NAN", 0.0, 1.0]}).replace('"NAN"', "NaN")
    nan = client.post("/v1/self-motion", content=body, headers={"content-type": "application/json"})
    _problem(nan, 422)
    planar = client.post("/v1/self-motion", json={"robot": {"type": "planar", "link_lengths": [1, 1, 1, 1], "task": "axis"},
                                                  "target": [1.0, 1.0, 0.0, 0.0, 0.0, 1.0]})
    _problem(planar, 422)
    short = client.post("/v1/self-motion", json={"robot": DH_AXIS, "target": x[:5].tolist()})
    assert "6" in _problem(short, 422)["detail"]


@pytest.mark.slow
def test_urdf_panda_axis_task_equals_the_dh_one():
    """The axis task works for URDF robots through the same task kind: the Panda URDF's [p, z] and
    its 5-row Jacobian equal the DH table's at random configurations."""
    from ftplan.solver import urdf_robot
    from ftplan.solver.kinematics.model import kinematics

    data = Path(__file__).resolve().parents[3] / "solver" / "robots" / "data" / "panda"
    urdf = urdf_robot((data / "panda_collision.urdf").read_text(), "panda_link0", "panda_link8", task="axis", mesh_dir=str(data))
    dh = _panda_axis()
    q = np.random.default_rng(5).uniform(-1.5, 1.5, (50, 7))
    ku, kd = kinematics(urdf), kinematics(dh)
    assert urdf.m == 5 and np.allclose(ku.task_vector(q), kd.task_vector(q), atol=1e-9)
    assert np.allclose(ku.jacobians(q), kd.jacobians(q), atol=1e-9)
