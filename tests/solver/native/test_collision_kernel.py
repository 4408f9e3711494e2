"""The compiled loops of solver.collision_kernel agree with the numpy paths, and the clearance memo
of planning.common.Environment gives the bits of a new computation.

Each compiled result is compared with the numpy path run with ``FTPLAN_NO_CODEGEN=1`` within
``two_paths.LENGTH_TOL`` (the two sum in their own orders: a few ulps apart), with the same sign
wherever the value is not within that tolerance of 0, and with independent computations (brute-force
minima where the pruning is the claim, exact rational arithmetic for local coordinates, dense samples
for the lower bounds); within one path (a batch against its rows, a memo against a new computation)
the bits are compared.  Random inputs with degenerate cases: point segments, parallel and crossing
segments, touching and penetrating pairs, allowed (skipped) pairs, every kind of obstacle, every
signed-permutation orientation kind and random orientations.
"""

from __future__ import annotations

import itertools
import os
import shutil

import numpy as np
import pytest
from pair_distances import brute_force  # every pair, one at a time, then the minimum
from two_paths import assert_close, assert_same_decisions

from ftplan.solver import preset
from ftplan.solver.geometry.obstacles import Scene
from ftplan.solver.geometry.self_distance import min_pair_clearance
from ftplan.solver.geometry.shapes import Box, Capsule, Circle, Cylinder, Sphere, quaternion_to_matrix
from ftplan.solver.native.collision import signed_permutation
from ftplan.solver.planning.common import Environment

compiler = pytest.mark.skipif(shutil.which(os.environ.get("CC", "cc")) is None, reason="no C compiler: only the numpy path exists here")

#: the quaternions [x, y, z, w] of signed-permutation rotations: identity, half turns, quarter turns, corner turns
S = np.sqrt(0.5)
PERM_QUATS = [[0, 0, 0, 1], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0.5, 0.5, 0.5, 0.5], [-0.5, 0.5, -0.5, 0.5]]


@pytest.fixture
def both(tmp_path, monkeypatch):
    """``both(f)`` -> (compiled result, numpy result) of the call ``f()``."""
    monkeypatch.setenv("FTPLAN_CACHE_DIR", str(tmp_path))

    def run(f):
        monkeypatch.delenv("FTPLAN_NO_CODEGEN", raising=False)
        fast = f()
        monkeypatch.setenv("FTPLAN_NO_CODEGEN", "1")
        pure = f()
        monkeypatch.delenv("FTPLAN_NO_CODEGEN", raising=False)
        return fast, pure

    return run


def same_bits(x: np.ndarray, y: np.ndarray) -> bool:
    """Within one path: the same bytes."""
    return x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes()


def agree(fast: np.ndarray, pure: np.ndarray) -> None:
    """Across the paths: clearances within the tolerance, free / not free alike (two_paths)."""
    assert_close(fast, pure)
    assert_same_decisions(fast, pure)


def panda_configurations(robot, K: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    th = rng.uniform(robot.lower, robot.upper, (K, robot.n))
    th[: K // 3] = np.clip(th[: K // 3] * 0.2, robot.lower, robot.upper)  # folded poses: near and colliding pairs
    return th


# ----------------------------------------------------------------------------- element segments
@compiler
def test_element_segments_compiled_equals_numpy(both):
    robot = preset("panda")
    th = panda_configurations(robot, 2500, 1)
    fast, pure = both(lambda: robot.collision_segments(th))
    assert_close(fast, pure)
    one, one_pure = both(lambda: robot.collision_segments(th[:1]))
    assert same_bits(one, fast[:1]) and same_bits(one_pure, pure[:1])  # each path: a row is the batch's row


def test_element_segments_numpy_path_is_a_rigid_motion(monkeypatch):
    # R p + o against einsum (another summation) and against the rigid motion's invariants: the
    # length of each core and the distances between the ends of one body's elements
    monkeypatch.setenv("FTPLAN_NO_CODEGEN", "1")
    robot = preset("panda")
    p = np.asarray(robot.element_ends)
    body = np.asarray(robot.element_body)
    same = [(e, f) for e in range(len(body)) for f in range(e) if body[e] == body[f]]
    for K in (1, 7, 3000):
        th = panda_configurations(robot, K, 20 + K)
        T = robot.body_frames(th)[:, robot.element_body]
        got = robot.collision_segments(th)
        want = np.einsum("keij,epj->kepi", T[:, :, :3, :3], p) + T[:, :, None, :3, 3]
        assert_close(got, want)
        lengths = np.broadcast_to(np.linalg.norm(p[:, 1] - p[:, 0], axis=-1), (K, len(p)))
        assert_close(np.linalg.norm(got[:, :, 1] - got[:, :, 0], axis=-1), lengths)
        for e, f in same[:20]:
            assert_close(np.linalg.norm(got[:, e, 0] - got[:, f, 1], axis=-1), np.full(K, np.linalg.norm(p[e, 0] - p[f, 1])))
        assert same_bits(robot.collision_segments(th[-1:]), got[-1:])  # a row does not depend on the batch


# ----------------------------------------------------------------------------- self collision
@pytest.mark.slow
@compiler
def test_self_min_compiled_equals_numpy_and_brute_force(both):
    robot = preset("panda")
    seg = robot.collision_segments(panda_configurations(robot, 3000, 2))
    pairs, radius = np.asarray(robot.element_pairs), np.asarray(robot.element_radius)
    fast, pure = both(lambda: min_pair_clearance(seg, pairs, radius))
    agree(fast, pure)
    assert same_bits(pure, brute_force(seg, pairs, radius))  # the numpy path's pruning changes no bit
    agree(fast, brute_force(seg, pairs, radius))
    assert np.any(fast < 0) and np.any(fast > 0)


@compiler
def test_self_min_degenerate_segments(both):
    # point segments, parallel, collinear, crossing and coincident segments; ties between pairs
    rng = np.random.default_rng(4)
    K, E = 400, 6
    seg = rng.uniform(-1, 1, (K, E, 2, 3))
    seg[:, 0, 1] = seg[:, 0, 0]  # a point
    seg[:, 1, 1] = seg[:, 1, 0] + 0.5 * (seg[:, 2, 1] - seg[:, 2, 0])  # parallel to element 2
    seg[:50, 3] = seg[:50, 4]  # coincident
    seg[50:100, 5, 0] = seg[50:100, 1, 0]  # touching ends
    seg[100:150] = np.round(seg[100:150], 1)  # grid points: exact ties
    pairs = np.array(list(itertools.combinations(range(E), 2)))
    radius = rng.uniform(0, 0.2, E)
    fast, pure = both(lambda: min_pair_clearance(seg, pairs, radius))
    agree(fast, pure)
    assert same_bits(pure, brute_force(seg, pairs, radius))
    agree(fast, brute_force(seg, pairs, radius))
    # coincident segments are at distance 0 exactly on both paths (every difference is 0)
    fast, pure = both(lambda: min_pair_clearance(seg[:50], np.array([[3, 4]]), radius))
    assert np.all(fast == -(radius[3] + radius[4])) and np.all(pure == fast)


# ----------------------------------------------------------------------------- scenes
def perm_scene(rng, count: int = 12) -> Scene:
    shapes = []
    for k in range(count):
        c = rng.uniform(-0.8, 0.8, 3)
        q = PERM_QUATS[k % len(PERM_QUATS)]
        kind = k % 4
        if kind == 0:
            shapes.append(Box(c, rng.uniform(0.0, 0.3, 3), q))
        elif kind == 1:
            shapes.append(Cylinder(c, rng.uniform(0.0, 0.2), rng.uniform(0.0, 0.5), q))
        elif kind == 2:
            shapes.append(Sphere(c, rng.uniform(0.0, 0.2)))
        else:
            shapes.append(Capsule(c, rng.uniform(0.0, 0.1), rng.uniform(0.0, 0.4), q))
    shapes.append(Box(np.array([0.55, 0.0, -0.05]), np.array([0.4, 0.6, 0.025])))  # the table
    shapes.append(Box(np.array([0.1, 0.1, 0.1]), np.zeros(3)))  # a degenerate box
    return Scene(shapes)


def test_signed_permutation():
    for q in PERM_QUATS:
        R = quaternion_to_matrix(q)
        pi = signed_permutation(R)
        assert pi is not None
        assert np.all(np.abs(R[pi, np.arange(3)]) == 1.0)
    assert signed_permutation(quaternion_to_matrix([0, 0, S, S])) is None  # 1 - 2 S^2 is not exactly 0
    assert signed_permutation(np.diag([1.0, 1.0, 0.0])) is None
    assert signed_permutation(np.ones((3, 3))) is None


@pytest.mark.slow
@compiler
@pytest.mark.parametrize("rounds", [0, 1, 2, 4])
def test_scene_lower_bound_compiled_equals_numpy(both, rounds):
    rng = np.random.default_rng(10 + rounds)
    scene = perm_scene(rng)
    assert scene._native_tables() is not None
    robot = preset("panda")
    seg = robot.collision_segments(panda_configurations(robot, 1500, 5 + rounds))
    a, b = seg[:, :, 0], seg[:, :, 1]
    rho = np.asarray(robot.element_radius)
    skip = rng.random((len(rho), len(scene))) < 0.2
    for kw in ({}, {"skip": skip}):
        fast, pure = both(lambda kw=kw: scene.distance_lower_bound(a, b, rho, rounds=rounds, **kw))
        agree(fast, pure)
        assert np.any(fast < 0) and np.any(fast > 0)
    # random segments, point segments among them, and zero radii
    A = rng.uniform(-1, 1, (300, 5, 3))
    B = A + rng.normal(0, 0.3, A.shape)
    B[:, 0] = A[:, 0]
    fast, pure = both(lambda: scene.distance_lower_bound(A, B, None, rounds=rounds))
    agree(fast, pure)


def rotated_scene(rng, count: int = 12) -> Scene:
    """Boxes and cylinders of random orientation (uniform quaternions), yaw-only blocks as the
    generated cells put on tables, a 45-degree turn, beside spheres and capsules."""
    shapes = []
    for k in range(count):
        c = rng.uniform(-0.8, 0.8, 3)
        while np.linalg.norm(c) < 0.5:  # not over the arm's base
            c = rng.uniform(-0.8, 0.8, 3)
        if k % 3 == 0:
            yaw = rng.uniform(-np.pi, np.pi)
            q = [0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)]
        elif k % 3 == 1:
            q = rng.normal(size=4)
        else:
            q = [0, 0, S, S]
        kind = k % 4
        if kind in (0, 2):
            shapes.append(Box(c, rng.uniform(0.0, 0.3, 3), q))
        elif kind == 1:
            shapes.append(Cylinder(c, rng.uniform(0.0, 0.2), rng.uniform(0.0, 0.5), q))
        else:
            shapes.append(Capsule(c, rng.uniform(0.0, 0.1), rng.uniform(0.0, 0.4), q))
    shapes.append(Sphere(rng.uniform(-0.8, 0.8, 3), 0.1))
    shapes.append(Box(np.array([0.55, 0.0, -0.05]), np.array([0.4, 0.6, 0.025])))  # the table
    return Scene(shapes)


def test_rotated_scenes_take_the_compiled_path():
    scene = Scene([Box(np.zeros(3), np.ones(3), [0, 0, S, S]), Sphere(np.ones(3), 0.1)])
    t = scene._native_tables()
    assert t is not None and t["rot"].shape == (2, 3, 3)
    assert Scene([Sphere(np.ones(3), 0.1)])._native_tables() is not None
    assert Scene([Circle(np.zeros(2), 1.0)])._native_tables() is None  # 2-D: numpy only


def test_local_coordinates_within_rounding_of_the_exact_product():
    # _local against R^T (x - c) in exact rational arithmetic on the same differences v = x - c:
    # a dot product of 3 terms is within gamma_3 = 3u / (1 - 3u) of sum |v_i R_ij| (u = 2**-53,
    # Higham, Accuracy and Stability, 3.1), whatever the order and with or without fused
    # multiply-adds; for signed permutations |q_j| = |v_pi(j)| exactly (the other products are 0)
    from fractions import Fraction

    from ftplan.solver.geometry.distances import _local

    rng = np.random.default_rng(3)
    n, m = 6, 5
    x, c = rng.normal(size=(n, m, 3)), rng.normal(size=(n, 3))
    x[0] *= 1e3
    rot = np.array([quaternion_to_matrix(q) for q in rng.normal(size=(n, 4))])
    got = _local(x, c, rot)
    u = 2.0**-53
    gamma3 = 3 * u / (1 - 3 * u)
    for k in range(n):
        for i in range(m):
            v = [float(x[k, i, t]) - float(c[k, t]) for t in range(3)]
            for j in range(3):
                exact = sum(Fraction(v[t]) * Fraction(float(rot[k, t, j])) for t in range(3))
                bound = gamma3 * sum(abs(v[t] * float(rot[k, t, j])) for t in range(3))
                assert abs(Fraction(float(got[k, i, j])) - exact) <= Fraction(bound)
    # a row does not depend on the batch it is in, nor on the memory layout
    assert same_bits(np.concatenate([_local(x[k : k + 1], c[k : k + 1], rot[k : k + 1]) for k in range(n)]), got)
    assert same_bits(_local(np.asfortranarray(x), c, np.asfortranarray(rot)), got)
    assert same_bits(_local(x[:, :2], c, rot), got[:, :2])
    perms = np.array([quaternion_to_matrix(q) for q in PERM_QUATS])
    xp, cp = rng.normal(size=(len(perms), m, 3)), rng.normal(size=(len(perms), 3))
    vp = xp - cp[:, None, :]
    pi = [signed_permutation(R) for R in perms]
    want = np.stack([np.abs(vp[k][:, pi[k]]) for k in range(len(perms))])
    assert same_bits(np.abs(_local(xp, cp, perms)), want)


@pytest.mark.slow
@compiler
@pytest.mark.parametrize("rounds", [0, 1, 4])
def test_rotated_scene_lower_bound_compiled_equals_numpy(both, rounds):
    rng = np.random.default_rng(30 + rounds)
    scene = rotated_scene(rng)
    robot = preset("panda")
    seg = robot.collision_segments(panda_configurations(robot, 1500, 40 + rounds))
    a, b = seg[:, :, 0], seg[:, :, 1]
    rho = np.asarray(robot.element_radius)
    skip = rng.random((len(rho), len(scene))) < 0.2
    for kw in ({}, {"skip": skip}):
        fast, pure = both(lambda kw=kw: scene.distance_lower_bound(a, b, rho, rounds=rounds, **kw))
        agree(fast, pure)
        assert np.any(fast < 0) and np.any(fast > 0)
    A = rng.uniform(-1, 1, (300, 5, 3))
    B = A + rng.normal(0, 0.3, A.shape)
    B[:, 0] = A[:, 0]
    fast, pure = both(lambda: scene.distance_lower_bound(A, B, None, rounds=rounds))
    agree(fast, pure)


@pytest.mark.slow
@compiler
@pytest.mark.parametrize("kind", ["table", "shelf", "bin", "wall"])
def test_generated_cell_clearance_compiled_equals_numpy(both, kind):
    from ftplan.solver.geometry.work_cells import generate_cell

    robot = preset("panda")
    cell = generate_cell(robot, kind, 1, 1)
    th = np.concatenate([cell.start_configuration + np.random.default_rng(5).normal(0, 0.3, (600, robot.n)),
                         panda_configurations(robot, 600, 6)])
    fast, pure = both(lambda: Environment(robot, cell.scene)._computed(th))
    agree(fast, pure)


def _independent_point_distance(shape, x: np.ndarray) -> np.ndarray:
    """Distance of points x (n, 3) to a box or cylinder, local coordinates by scipy's rotation
    (an independent computation of R^T (x - c))."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_quat(shape.orientation).inv().apply(x - shape.center)
    if isinstance(shape, Box):
        return np.linalg.norm(np.maximum(np.abs(q) - shape.half_extents, 0.0), axis=1)
    dr = np.maximum(np.linalg.norm(q[:, :2], axis=1) - shape.radius, 0.0)
    dz = np.maximum(np.abs(q[:, 2]) - 0.5 * shape.length, 0.0)
    return np.sqrt(dr * dr + dz * dz)


@pytest.mark.slow
@pytest.mark.parametrize("codegen", ["0", "1"])
def test_rotated_lower_bound_is_a_lower_bound(codegen, tmp_path, monkeypatch):
    # per (segment, shape): lb <= true distance <= min over 2001 samples of the segment; and
    # lb >= that minimum - |ab| / 4000 (sample spacing) - |ab| / (16 4^rounds) (the bound's slack)
    monkeypatch.setenv("FTPLAN_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("FTPLAN_NO_CODEGEN", codegen)
    rng = np.random.default_rng(11)
    scene = rotated_scene(rng, 16)
    rounds = 2
    K = 60
    A = rng.uniform(-1, 1, (K, 1, 3))
    B = A + rng.normal(0, 0.4, A.shape)
    t = np.linspace(0.0, 1.0, 2001)
    checked = 0
    for shape in scene.shapes:
        if not isinstance(shape, Box | Cylinder):
            continue
        only = Scene([shape])
        lb = only.distance_lower_bound(A, B, None, rounds=rounds)
        for k in range(K):
            pts = A[k, 0] + t[:, None] * (B[k, 0] - A[k, 0])
            dense = float(_independent_point_distance(shape, pts).min())
            ab = float(np.linalg.norm(B[k, 0] - A[k, 0]))
            assert lb[k] <= dense + 1e-12
            assert lb[k] >= dense - ab / 4000.0 - ab / (16.0 * 4.0**rounds) - 1e-12
            checked += 1
        # the whole scene's bound is the minimum over its shapes' bounds
    assert checked > 100
    whole = scene.distance_lower_bound(A, B, None, rounds=rounds)
    each = np.min([Scene([s]).distance_lower_bound(A, B, None, rounds=rounds) for s in scene.shapes], axis=0)
    assert same_bits(whole, each)


# ----------------------------------------------------------------------------- the clearance memo
@pytest.mark.parametrize("codegen", ["0", "1"])
def test_clearance_memo_gives_the_bits_of_a_new_computation(codegen, tmp_path, monkeypatch):
    monkeypatch.setenv("FTPLAN_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("FTPLAN_NO_CODEGEN", codegen)
    robot = preset("panda")
    scene = perm_scene(np.random.default_rng(7))
    env = Environment(robot, scene)
    th = panda_configurations(robot, 900, 8)
    th[100:200] = th[0]  # repeats inside one call
    th[300] = -0.0 * th[301]  # a signed zero row
    first = env.clearance(th)
    assert same_bits(first, env._computed(th))
    again = env.clearance(th[::-1])  # every row remembered
    assert same_bits(again, first[::-1])
    mixed = np.concatenate([th[:50], panda_configurations(robot, 50, 9)])
    assert same_bits(env.clearance(mixed), env._computed(mixed))
    assert env.clearance(th[:0]).shape == (0,)
    env.forget()
    assert same_bits(env.clearance(th), first)


@pytest.mark.slow
def test_a_finished_plan_keeps_no_memo():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "benchmarks"))
    from workloads import panda_cases

    from ftplan.solver.planning import PlanOptions, plan

    _, robot, start, goal, scene, allowed = panda_cases()[1]
    p = plan(robot, start, goal, scene, PlanOptions(time_limit_s=60), allowed=allowed)
    assert p.status == "guaranteed"
    assert not p.environment._memo
