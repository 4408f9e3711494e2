"""Tests of solver.kinematics against independent computations.

References written here: a 4x4 homogeneous-matrix DH forward kinematics (both conventions), the
closed-form planar FK, central finite differences, and scipy's matrix exponential for Rodrigues.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from ftplan.solver.errors import InvalidInputError
from ftplan.solver.kinematics.model import joint_points, kinematics
from ftplan.solver.robots import DHLink, dh_robot, planar_robot, preset
from ftplan.solver.robots.tasks import matrix_to_rotation_vector, rotation_vector_to_matrix

PI = math.pi
PRESETS = ("planar3", "planar3-100", "puma560", "panda-dh")

# Independent DH tables (a, alpha, d, offset), written out here.
PUMA6_STD = [
    (0.0, PI / 2, 0.0, 0.0),
    (0.4318, 0.0, 0.0, 0.0),
    (0.0203, -PI / 2, 0.15005, 0.0),
    (0.0, PI / 2, 0.4318, 0.0),
    (0.0, -PI / 2, 0.0, 0.0),
    (0.0, 0.0, 0.0, 0.0),
]
PANDA_MOD = [
    (0.0, 0.0, 0.333, 0.0),
    (0.0, -PI / 2, 0.0, 0.0),
    (0.0, PI / 2, 0.316, 0.0),
    (0.0825, PI / 2, 0.0, 0.0),
    (-0.0825, -PI / 2, 0.384, 0.0),
    (0.0, PI / 2, 0.0, 0.0),
    (0.088, PI / 2, 0.0, 0.0),
]
PANDA_FLANGE = (0.0, 0.0, 0.107)

# Custom arms with non-zero offsets (the presets have none) in both conventions.
CUSTOM_DH = [
    (0.10, PI / 2, 0.30, 0.2),
    (0.40, 0.0, 0.05, -0.4),
    (0.05, -PI / 2, 0.10, 0.7),
    (0.00, PI / 3, 0.35, 0.0),
    (0.20, -PI / 4, 0.00, 1.1),
    (0.03, PI / 2, 0.08, -0.3),
    (0.15, 0.5, 0.02, 0.25),
]
CUSTOM_TOOL = (0.02, -0.03, 0.09)


def custom_robot(convention: str, task: str):
    links = [DHLink(a, al, d, off) for a, al, d, off in CUSTOM_DH]
    return dh_robot(links, convention=convention, tool=CUSTOM_TOOL, task=task, name=f"custom-{convention}-{task}")


def planar_pose_robot():
    return planar_robot([1.0, 0.7, 0.5, 0.3], task="pose", joint_limits=[(-2.0, 2.0), None, None, (-1.0, 2.5)])


def all_robots():
    return [preset(p) for p in PRESETS] + [
        planar_pose_robot(),
        custom_robot("standard", "position"),
        custom_robot("modified", "pose"),
    ]


ROBOT_IDS = list(PRESETS) + ["planar-pose", "custom-std-pos", "custom-mod-pose"]


# ------------------------------------------------------------------- independent references
def _Rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _Rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _Tx(a):
    T = np.eye(4)
    T[0, 3] = a
    return T


def _Tz(d):
    T = np.eye(4)
    T[2, 3] = d
    return T


def dh_frames(table, convention, theta):
    """All link frames T_0, T_1, ..., T_n (4x4) by products of elementary transforms."""
    T = np.eye(4)
    out = [T]
    for (a, alpha, d, off), th in zip(table, theta):
        if convention == "standard":
            A = _Rz(th + off) @ _Tz(d) @ _Tx(a) @ _Rx(alpha)
        else:
            A = _Rx(alpha) @ _Tx(a) @ _Rz(th + off) @ _Tz(d)
        T = T @ A
        out.append(T)
    return out


def table_of(robot):
    return [(lk.a, lk.alpha, lk.d, lk.offset) for lk in robot.links]


def ref_table(robot):
    """The DH table written in this file for the robot (never read back from the module for presets)."""
    if robot.name == "puma560":
        return PUMA6_STD[:5]
    if robot.name == "panda-dh":
        return PANDA_MOD
    if robot.name.startswith("custom"):
        return CUSTOM_DH
    raise AssertionError(robot.name)


def ref_tool(robot):
    return {"puma560": (0.0, 0.0, 0.1), "panda-dh": PANDA_FLANGE}.get(robot.name, CUSTOM_TOOL)


def ref_pose(robot, theta):
    """(p, R) of the tool by the independent DH implementation."""
    T = dh_frames(ref_table(robot), robot.convention, theta)[-1]
    p = T[:3, :3] @ np.asarray(ref_tool(robot)) + T[:3, 3]
    return p, T[:3, :3]


def planar_tip(lengths, theta):
    phi = np.cumsum(theta)
    return np.array([np.sum(lengths * np.cos(phi)), np.sum(lengths * np.sin(phi))])


def ref_task(robot, theta):
    """The task map: (x, y) / (x, y, sum theta) / p."""
    if robot.kind == "planar":
        L = np.asarray(robot.link_lengths)
        tip = planar_tip(L, theta)
        return tip if robot.task == "position" else np.append(tip, np.sum(theta))
    return ref_pose(robot, theta)[0]


def random_configs(robot, K, seed):
    rng = np.random.default_rng(seed)
    lo = np.where(robot.continuous, -PI, robot.lower)
    hi = np.where(robot.continuous, PI, robot.upper)
    return rng.uniform(lo, hi, (K, robot.n))


def vec(dm):
    return np.asarray(dm, dtype=float).ravel()


def central_fd(f, theta, h=1e-6):
    cols = []
    for i in range(len(theta)):
        e = np.zeros(len(theta))
        e[i] = h
        cols.append((np.asarray(f(theta + e)) - np.asarray(f(theta - e))) / (2 * h))
    return np.stack(cols, axis=-1)


def vee(W):
    return np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]) / 2


# ---------------------------------------------------------------------------- Jacobians
@pytest.mark.parametrize("robot", all_robots(), ids=ROBOT_IDS)
def test_jacobian_against_finite_differences(robot):
    kin = kinematics(robot)
    TH = random_configs(robot, 20, seed=10)
    J = kin.jacobians(TH)
    assert J.shape == (20, robot.m, robot.n)
    scale = max(robot.reach, 1.0)
    for th, Jk in zip(TH, J):
        if robot.kind == "planar":
            # independent task map: closed-form FK (+ sum of angles for the pose task)
            Jfd = central_fd(lambda t: ref_task(robot, t), th)
            np.testing.assert_allclose(Jk, Jfd, atol=1e-7 * scale)
            continue
        # translational rows against FD of the module's own tip function ...
        Jv_fd = central_fd(lambda t: vec(kin.tip(t)), th)
        np.testing.assert_allclose(Jk[:3], Jv_fd, atol=1e-7 * scale)
        # ... and of the independent DH tool point
        np.testing.assert_allclose(Jk[:3], central_fd(lambda t: ref_pose(robot, t)[0], th), atol=1e-7 * scale)
        if robot.task == "pose":
            # geometric angular rows: omega^ = dR/dtheta_i R^T
            R = ref_pose(robot, th)[1]
            dR = central_fd(lambda t: ref_pose(robot, t)[1], th)  # (3, 3, n)
            Jw = np.stack([vee(dR[:, :, i] @ R.T) for i in range(robot.n)], axis=1)
            np.testing.assert_allclose(Jk[3:], Jw, atol=1e-7)


def test_jacobian_single_and_batch_agree():
    kin = kinematics(preset("panda-dh"))
    TH = random_configs(kin.robot, 5, seed=11)
    batch = kin.jacobians(TH)
    for th, Jb in zip(TH, batch):
        np.testing.assert_allclose(np.asarray(kin.jac(th)), Jb, atol=1e-14)


# ------------------------------------------------------------------------- forward kinematics
@pytest.mark.parametrize("robot", all_robots(), ids=ROBOT_IDS)
def test_joint_points_matches_casadi_points(robot):
    kin = kinematics(robot)
    TH = random_configs(robot, 200, seed=20)
    P = joint_points(robot, TH)
    assert P.shape == (200, kin.n_points, robot.dim)
    Pc = np.asarray(kin.points.map(200)(TH.T))  # (d, P*K)
    Pc = Pc.reshape(robot.dim, 200, kin.n_points).transpose(1, 2, 0)
    np.testing.assert_allclose(P, Pc, atol=1e-12 * max(robot.reach, 1.0))
    # the base is the origin and the last vertex is the tool point
    np.testing.assert_allclose(P[:, 0], 0.0, atol=0)
    tips = np.array([ref_task(robot, th)[: robot.dim] for th in TH])
    np.testing.assert_allclose(P[:, -1], tips, atol=1e-12 * max(robot.reach, 1.0))


@pytest.mark.parametrize("name", ["planar3", "planar3-100"])
def test_planar_tip_closed_form(name):
    robot = preset(name)
    kin = kinematics(robot)
    L = np.asarray(robot.link_lengths)
    for th in random_configs(robot, 50, seed=21):
        np.testing.assert_allclose(vec(kin.tip(th)), planar_tip(L, th), atol=1e-12 * L.sum())
    # hand values: stretched along x; folded back on itself; right angle at joint 2
    np.testing.assert_allclose(vec(kin.tip([0, 0, 0])), [L.sum(), 0], atol=1e-12)
    np.testing.assert_allclose(vec(kin.tip([0, PI, 0])), [L[0] - L[1] - L[2], 0], atol=1e-9 * L.sum())
    np.testing.assert_allclose(vec(kin.tip([PI / 2, -PI / 2, 0])), [L[1] + L[2], L[0]], atol=1e-9 * L.sum())


def dh_robots():
    return [preset("puma560"), preset("panda-dh"), custom_robot("standard", "position"), custom_robot("modified", "pose")]


DH_IDS = ["puma560", "panda-dh", "custom-std", "custom-mod"]


@pytest.mark.parametrize("robot", dh_robots(), ids=DH_IDS)
def test_dh_tip_against_independent_dh(robot):
    kin = kinematics(robot)
    for th in random_configs(robot, 30, seed=22):
        p, R = ref_pose(robot, th)
        np.testing.assert_allclose(vec(kin.tip(th)), p, atol=1e-12)
        if robot.task == "pose":
            x = kin.task_vector(th)[0]
            np.testing.assert_allclose(x[:3], p, atol=1e-12)
            np.testing.assert_allclose(rotation_vector_to_matrix(x[3:]), R, atol=1e-9)


def test_panda_hand_value_at_zero():
    # all joints zero: z up 0.333 + 0.316 + 0.384 - 0.107, x = 0.0825 - 0.0825 + 0.088; tool z points down
    kin = kinematics(preset("panda-dh"))
    np.testing.assert_allclose(vec(kin.tip(np.zeros(7))), [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107], atol=1e-12)
    x = kin.task_vector(np.zeros(7))[0]
    np.testing.assert_allclose(x[:3], [0.088, 0.0, 0.926], atol=1e-12)


def test_panda_task_vector_orientation_at_zero():
    # the flange is turned by pi about x at theta = 0: its rotation vector is (+-pi, 0, 0)
    x = kinematics(preset("panda-dh")).task_vector(np.zeros(7))[0]
    assert min(np.linalg.norm(x[3:] - [PI, 0, 0]), np.linalg.norm(x[3:] + [PI, 0, 0])) < 1e-9, x[3:]


def test_puma_tool_point_is_on_joint6_axis():
    """The 5-joint preset's tip equals the full 6-link Puma's point (0, 0, 0.1) in frame 6."""
    robot = preset("puma560")
    kin = kinematics(robot)
    rng = np.random.default_rng(23)
    for th5 in random_configs(robot, 20, seed=24):
        tip = vec(kin.tip(th5))
        for th6 in rng.uniform(-266 * PI / 180, 266 * PI / 180, 3):
            T6 = dh_frames(PUMA6_STD, "standard", np.append(th5, th6))[-1]
            np.testing.assert_allclose(tip, (T6 @ [0, 0, 0.1, 1.0])[:3], atol=1e-12)
    # hand value at zero (worked by hand): frame 1 has z1 = -y0, so d3 moves along -y; frame 3 is
    # aligned with the base, d4 and the tool move along +z
    T = dh_frames(PUMA6_STD, "standard", np.zeros(6))
    np.testing.assert_allclose(T[-1][:3, 3], [0.4318 + 0.0203, -0.15005, 0.4318], atol=1e-12)
    np.testing.assert_allclose(vec(kin.tip(np.zeros(5))), [0.4521, -0.15005, 0.5318], atol=1e-12)


# ----------------------------------------------------------------------------- residuals
@pytest.mark.parametrize("robot", all_robots(), ids=ROBOT_IDS)
def test_residual_zero_at_own_task_and_derivative_is_minus_J(robot):
    kin = kinematics(robot)
    TH = random_configs(robot, 10, seed=30)
    X = kin.task_vector(TH)
    assert X.shape == (10, robot.m)
    J = kin.jacobians(TH)
    for th, x, Jk in zip(TH, X, J):
        xp = kin.target_param(x)
        e = kin.residuals(th[None], xp)[0]
        np.testing.assert_allclose(e, 0.0, atol=1e-9 * max(robot.reach, 1.0))
        dE = central_fd(lambda t, xp=xp: kin.residuals(t[None], xp)[0], th)
        np.testing.assert_allclose(dE, -Jk, atol=1e-6 * max(robot.reach, 1.0))


def test_residual_planar_pose_hand_value():
    robot = planar_pose_robot()
    kin = kinematics(robot)
    th = np.array([0.3, -0.2, 0.5, 0.1])
    # target angle differs by 2 pi + 0.25 from sum(theta): the angle error is wrapped to 0.25
    tgt = np.append(planar_tip(np.array([1.0, 0.7, 0.5, 0.3]), th) + [0.1, -0.2], th.sum() + 2 * PI + 0.25)
    np.testing.assert_allclose(kin.residuals(th[None], kin.target_param(tgt))[0], [0.1, -0.2, 0.25], atol=1e-12)


def test_residual_pose_hand_value():
    """Small rotation error about a known axis: the error's angular part is that rotation vector."""
    robot = preset("panda-dh")
    kin = kinematics(robot)
    th = random_configs(robot, 1, seed=31)[0]
    p, R = ref_pose(robot, th)
    w = np.array([1e-4, -2e-4, 3e-4])
    Rstar = expm(np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])) @ R
    tgt = np.concatenate([p + [0.01, 0.0, -0.02], matrix_to_rotation_vector(Rstar)])
    e = kin.residuals(th[None], kin.target_param(tgt))[0]
    np.testing.assert_allclose(e[:3], [0.01, 0.0, -0.02], atol=1e-12)
    np.testing.assert_allclose(e[3:], w, rtol=1e-6, atol=1e-12)


def test_target_param_validation():
    kin = kinematics(preset("planar3"))
    with pytest.raises(InvalidInputError):
        kin.target_param([1.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError):
        kin.target_param([float("nan"), 0.0])


# ---------------------------------------------------------------------------- lever arms
@pytest.mark.parametrize("name", ["planar3", "planar3-100"])
def test_lever_arms_planar_suffix_sums(name):
    robot = preset(name)
    L = np.asarray(robot.link_lengths)
    expected = [L[i:].sum() for i in range(robot.n)]
    np.testing.assert_allclose(kinematics(robot).lever_arms, expected, rtol=1e-12)
    r2 = planar_robot([2.0, 1.0, 0.5, 0.25])
    np.testing.assert_allclose(kinematics(r2).lever_arms, [3.75, 1.75, 0.75, 0.25], rtol=1e-12)


def _axis(robot, theta, i):
    """(point, unit direction) of joint i's axis by the independent DH frames."""
    T = dh_frames(ref_table(robot), robot.convention, theta)
    if robot.convention == "standard":
        F = T[i]  # joint i turns about z_{i-1}
    else:
        a, alpha, d, off = ref_table(robot)[i]
        F = T[i] @ _Rx(alpha) @ _Tx(a)  # Craig: the axis z_i passes through this point
    return F[:3, 3], F[:3, 2]


@pytest.mark.slow
@pytest.mark.parametrize("robot", dh_robots(), ids=DH_IDS)
def test_lever_arms_dh_bound_distal_points(robot):
    kin = kinematics(robot)
    arms = kin.lever_arms
    idx = kin.axis_point_index
    assert arms.shape == (robot.n,)
    # by hand: the polyline length beyond joint i's axis point (|d|, |a| of the distal links, the tool)
    tab, tool = ref_table(robot), np.linalg.norm(ref_tool(robot))
    for i in range(robot.n):
        if robot.convention == "standard":
            exp = sum(abs(a) + abs(d) for a, _, d, _ in tab[i:]) + tool
        else:
            exp = abs(tab[i][2]) + sum(abs(a) + abs(d) for a, _, d, _ in tab[i + 1:]) + tool
        assert arms[i] == pytest.approx(exp, rel=1e-12), i
    TH = random_configs(robot, 300, seed=40)
    P = joint_points(robot, TH)
    rng = np.random.default_rng(41)
    for k, th in enumerate(TH):
        for i in range(robot.n):
            c, z = _axis(robot, th, i)
            a = P[k, idx[i]]
            # the axis point lies on joint i's axis (independent frames)
            np.testing.assert_allclose(np.cross(a - c, z), 0.0, atol=1e-12)
            dist = np.linalg.norm(P[k, idx[i]:] - a, axis=1)
            assert np.all(dist <= arms[i] * (1 + 1e-12) + 1e-15), (k, i, dist.max(), arms[i])
        if k < 30:
            # turning joint i alone by dq moves no arm vertex further than lever_arms[i] * |dq|
            for i in range(robot.n):
                dq = rng.uniform(-0.3, 0.3)
                th2 = th.copy()
                th2[i] += dq
                move = np.linalg.norm(joint_points(robot, th2)[0] - P[k], axis=1)
                assert np.all(move <= arms[i] * abs(dq) * (1 + 1e-9) + 1e-14)


def test_lever_arms_with_radii():
    r = planar_robot([1.0, 1.0, 1.0], link_radii=[0.1, 0.3, 0.2])
    np.testing.assert_allclose(kinematics(r).lever_arms, [3.3, 2.3, 1.3], rtol=1e-12)


# --------------------------------------------------------------------- rotation vectors
def _skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def _unit(rng):
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


ANGLES = [0.0, 1e-14, 1e-10, 1e-7, 1e-5, 1e-3, 0.5, 1.0, 2.0, 3.0, PI - 1e-3, PI - 1e-5]


@pytest.mark.parametrize("angle", ANGLES)
def test_rotation_vector_round_trip(angle):
    rng = np.random.default_rng(50)
    for _ in range(10):
        rv = _unit(rng) * angle
        R = rotation_vector_to_matrix(rv)
        np.testing.assert_allclose(R, expm(_skew(rv)), atol=1e-14)  # Rodrigues == exp of the skew matrix
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        back = matrix_to_rotation_vector(R)
        np.testing.assert_allclose(back, rv, atol=1e-9)


@pytest.mark.parametrize("delta", [0.0, 1e-12, 1e-9, 1e-7, 5e-7])
def test_rotation_vector_near_pi(delta):
    """Within 1e-6 of pi the axis comes from the symmetric part; the result must still be a
    rotation vector of the same rotation (the angle pi - delta about a, not about -a)."""
    rng = np.random.default_rng(51)
    for _ in range(10):
        a = _unit(rng)
        R = expm(_skew(a * (PI - delta)))
        back = matrix_to_rotation_vector(R)
        assert np.linalg.norm(back) <= PI + 1e-12
        np.testing.assert_allclose(rotation_vector_to_matrix(back), R, atol=5e-8)
        if delta == 0.0:
            assert min(np.linalg.norm(back - a * PI), np.linalg.norm(back + a * PI)) < 1e-7


def test_matrix_to_rotation_vector_batched():
    rng = np.random.default_rng(52)
    rvs = np.array([_unit(rng) * ang for ang in rng.uniform(0, PI - 1e-3, 24)])
    rvs[0] = 0.0
    rvs[1] = [0.0, 0.0, 1e-9]
    Rs = np.array([expm(_skew(v)) for v in rvs]).reshape(4, 6, 3, 3)
    back = matrix_to_rotation_vector(Rs)
    assert back.shape == (4, 6, 3)
    flat = back.reshape(-1, 3)
    for v, b in zip(rvs, flat):
        np.testing.assert_allclose(rotation_vector_to_matrix(b), expm(_skew(v)), atol=1e-9)


# ------------------------------------------------------------------------------ Newton IK
@pytest.mark.slow
@pytest.mark.parametrize("name", ["planar3-100", "panda-dh"])
def test_newton_ik_converges_from_perturbed_start(name):
    robot = preset(name)
    kin = kinematics(robot)
    rng = np.random.default_rng(60)
    TH = random_configs(robot, 10, seed=61)
    for th in TH:
        if robot.kind == "planar":
            target = planar_tip(np.asarray(robot.link_lengths), th)
        else:
            p, R = ref_pose(robot, th)
            target = np.concatenate([p, matrix_to_rotation_vector(R)])
        xp = kin.target_param(target)
        th0 = th + rng.normal(scale=0.1, size=robot.n)
        sol = vec(kin.newton_ik(th0, xp))
        assert np.linalg.norm(vec(kin.residual(sol, xp))) < 1e-9
        # independently: the solution reaches the target
        if robot.kind == "planar":
            np.testing.assert_allclose(planar_tip(np.asarray(robot.link_lengths), sol), target, atol=1e-9)
        else:
            p2, R2 = ref_pose(robot, sol)
            np.testing.assert_allclose(p2, p, atol=1e-10)
            np.testing.assert_allclose(R2, R, atol=1e-9)


# ------------------------------------------------------------------ the bounded robot cache
@pytest.mark.slow
def test_robot_cache_stays_bounded_and_correct():
    """500 distinct planar robots: the cache holds at most its bound, and every kinematics is right
    (closed-form planar FK), including robots rebuilt after eviction."""
    from ftplan.solver.kinematics.cache import cache_info

    rng = np.random.default_rng(5)
    bound = cache_info().max_robots
    robots = [planar_robot([1.0 + 1e-3 * k, 0.5, 0.25]) for k in range(500)]
    for r in robots + robots[:3]:
        th = rng.uniform(-np.pi, np.pi, 3)
        tip = np.asarray(kinematics(r).tip(th)).ravel()
        np.testing.assert_allclose(tip, planar_tip(np.asarray(r.link_lengths), th), atol=1e-12)
        assert cache_info().size <= bound
    assert cache_info().size == bound


def test_robot_cache_holds_every_compiled_object_of_a_robot():
    from ftplan.solver.constraints import margin_nlp
    from ftplan.solver.kinematics.cache import robot_cache
    from ftplan.solver.manifolds.bounds import extremum_solver

    r = planar_robot([1.0, 0.9, 0.8], name="cache-test")
    kin = kinematics(r)
    ext, mar = extremum_solver(r), margin_nlp(r)
    rc = robot_cache(r)
    assert rc.peek("kinematics") is kin and rc.peek("extremum_nlp") is ext and rc.peek("margin_nlp") is mar
    # an equal robot (same key) shares the entry
    assert kinematics(planar_robot([1.0, 0.9, 0.8], name="other name")) is kin


# ------------------------------------------------------------------ one more robot implementation
def test_a_new_robot_kind_needs_no_solver_changes():
    """A robot kind the solver has never seen (a planar chain whose base is turned by beta, with
    its own chain and numpy FK) gets kinematics, IK and a traced self-motion through the protocol
    alone; checked against the closed-form FK of the turned chain."""
    from dataclasses import dataclass

    import casadi as ca

    from ftplan.solver import self_motion
    from ftplan.solver.robots import Robot
    from ftplan.solver.robots.tasks import Chain

    @dataclass(frozen=True, eq=False)
    class TurnedPlanar(Robot):
        lengths: tuple = (1.0, 0.8, 0.6)
        beta: float = 0.7

        kind = property(lambda self: "turned-planar")
        dim = property(lambda self: 2)
        reach = property(lambda self: float(sum(self.lengths)))

        def chain(self, q):
            pts, phi = [ca.SX.zeros(2, 1)], self.beta
            for i, length in enumerate(self.lengths):
                phi = phi + q[i]
                pts.append(pts[-1] + length * ca.vertcat(ca.cos(phi), ca.sin(phi)))
            return Chain(q, pts, self.axis_point_index(), pts[-1])

        def axis_point_index(self):
            return list(range(self.n))

        def joint_points(self, thetas):
            th = np.atleast_2d(thetas)
            phi = self.beta + np.cumsum(th, axis=1)
            steps = np.stack([np.cos(phi), np.sin(phi)], axis=-1) * np.asarray(self.lengths)[None, :, None]
            return np.concatenate([np.zeros((len(th), 1, 2)), np.cumsum(steps, axis=1)], axis=1)

        def segment_radii(self):
            return None

        def _parameters(self):
            return {"lengths": list(self.lengths), "beta": self.beta}

    lo, hi = np.full(3, -np.pi), np.full(3, np.pi)
    robot = TurnedPlanar(name="turned", task="position", lower=lo, upper=hi, continuous=np.ones(3, bool), key=("turned", 0.7))
    L = np.array([1.0, 0.8, 0.6])

    def fk(th):
        phi = 0.7 + np.cumsum(th, axis=-1)
        return np.stack([(L * np.cos(phi)).sum(-1), (L * np.sin(phi)).sum(-1)], axis=-1)

    th = np.array([0.2, -0.5, 1.1])
    np.testing.assert_allclose(np.asarray(kinematics(robot).tip(th)).ravel(), fk(th), atol=1e-12)
    np.testing.assert_allclose(joint_points(robot, th[None])[0, -1], fk(th), atol=1e-12)
    np.testing.assert_allclose(kinematics(robot).lever_arms, [2.4, 1.4, 0.6])
    assert robot.describe()["type"] == "turned-planar" and robot.describe()["beta"] == 0.7
    sm = self_motion(robot, np.array([0.5, 1.2]))
    assert sm.components and all(c.dimension == 1 for c in sm.components)
    for c in sm.components:
        assert np.max(np.linalg.norm(fk(c.samples) - [0.5, 1.2], axis=1)) < 1e-6
