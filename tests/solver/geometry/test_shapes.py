"""Tests of solver.geometry.shapes, .distances and .obstacles (the scene) against independent computations.

References written here, independently of the module: rotations from axis-angle
(Rodrigues), nearest points by clamping in the local frame, true segment distances by
dense sampling of the segment refined with a bounded 1-D minimiser (the distance along a
segment is convex), dense surface samples for bounding radii and boxes.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

import ftplan.solver.geometry.obstacles as obstacles_mod
from ftplan.solver.errors import InvalidInputError
from ftplan.solver.geometry.distances import point_distance, segment_distance, segment_segment_distance
from ftplan.solver.geometry.obstacles import Scene
from ftplan.solver.geometry.shapes import Box, Capsule, Circle, Cylinder, Rectangle, Sphere, aabb, bounding_radius, quaternion_to_matrix


# ----------------------------------------------------------------------------- references
def rodrigues(axis, angle):
    """Rotation matrix about a unit axis: I + sin(a) K + (1 - cos(a)) K^2."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def axis_angle_quaternion(axis, angle):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate((np.sin(angle / 2) * k, [np.cos(angle / 2)]))


def rot2(angle):
    return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])


def ref_point_segment(x, a, b):
    """Candidates: both ends and the perpendicular foot when strictly inside."""
    best = min(np.linalg.norm(x - a), np.linalg.norm(x - b))
    ab = b - a
    L2 = ab @ ab
    if L2 > 0:
        u = (x - a) @ ab / L2
        if 0 < u < 1:
            best = min(best, np.linalg.norm(x - (a + u * ab)))
    return best


def ref_segment_segment(p0, p1, q0, q1):
    """min over s of the (convex) distance from p0 + s (p1 - p0) to [q0, q1], by a bounded
    scalar minimiser, with both ends as candidates."""
    res = minimize_scalar(lambda s: ref_point_segment(p0 + s * (p1 - p0), q0, q1), bounds=(0, 1), method="bounded", options={"xatol": 1e-12})
    return min(res.fun, ref_point_segment(p0, q0, q1), ref_point_segment(p1, q0, q1))


class Ref:
    """Exact point distance to a shape given by its parameters and a test-built rotation."""

    def __init__(self, kind, center, R=None, half=None, radius=0.0, length=0.0):
        self.kind, self.c, self.R = kind, np.asarray(center, float), R
        self.h, self.r, self.L = (None if half is None else np.asarray(half, float)), radius, length

    def nearest(self, x):
        """Nearest point of the solid shape to x (world frame)."""
        if self.kind == "ball":
            v = x - self.c
            n = np.linalg.norm(v)
            return x if n <= self.r else self.c + v * (self.r / n)
        q = self.R.T @ (x - self.c)
        if self.kind == "box":
            return self.c + self.R @ np.clip(q, -self.h, self.h)
        if self.kind == "cylinder":
            rad = np.hypot(q[0], q[1])
            xy = q[:2] if rad <= self.r else q[:2] * (self.r / rad)
            return self.c + self.R @ np.array([xy[0], xy[1], np.clip(q[2], -self.L / 2, self.L / 2)])
        raise ValueError(self.kind)

    def dist(self, x):
        if self.kind == "capsule":
            u = self.R[:, 2] * self.L / 2
            return max(ref_point_segment(x, self.c - u, self.c + u) - self.r, 0.0)
        return float(np.linalg.norm(x - self.nearest(x)))


def ref_segment_distance(ref, a, b, n=2001):
    """True distance from [a, b] to the shape within ~1e-10: dense samples, then a bounded
    scalar minimisation in the best sample's bracket (the function is convex in t)."""
    t = np.linspace(0, 1, n)
    g = np.array([ref.dist(a + ti * (b - a)) for ti in t])
    i = int(np.argmin(g))
    lo, hi = t[max(i - 1, 0)], t[min(i + 1, n - 1)]
    res = minimize_scalar(lambda s: ref.dist(a + s * (b - a)), bounds=(lo, hi), method="bounded", options={"xatol": 1e-12})
    return min(g.min(), float(res.fun))


def random_rotation(rng):
    return rng.normal(size=3), rng.uniform(-np.pi, np.pi)


def random_shape(kind, rng):
    """(module shape, independent reference) of a random shape of the given kind."""
    c = rng.uniform(-1, 1, 3)
    axis, ang = random_rotation(rng)
    q, R = axis_angle_quaternion(axis, ang), rodrigues(axis, ang)
    if kind == "sphere":
        r = rng.uniform(0.1, 1)
        return Sphere(c, r), Ref("ball", c, radius=r)
    if kind == "box":
        h = rng.uniform(0.05, 1, 3)
        return Box(c, h, q), Ref("box", c, R, half=h)
    if kind == "cylinder":
        r, L = rng.uniform(0.05, 1), rng.uniform(0, 2)
        return Cylinder(c, r, L, q), Ref("cylinder", c, R, radius=r, length=L)
    r, L = rng.uniform(0.05, 1), rng.uniform(0, 2)
    return Capsule(c, r, L, q), Ref("capsule", c, R, radius=r, length=L)


def underestimate_bound(a, b, rounds):
    return np.linalg.norm(b - a) / (16 * 4**rounds)


# ----------------------------------------------------------------------------- rotations
def test_quaternion_matches_rodrigues():
    rng = np.random.default_rng(1)
    for _ in range(50):
        axis, ang = random_rotation(rng)
        R = quaternion_to_matrix(3.7 * axis_angle_quaternion(axis, ang))  # normalised on the way
        np.testing.assert_allclose(R, rodrigues(axis, ang), atol=1e-12)


def test_rotated_box_equals_box_built_from_rotation_matrix():
    rng = np.random.default_rng(2)
    axis, ang = np.array([1.0, 2.0, -0.5]), 0.9
    box = Box([0.3, -0.2, 0.1], [0.4, 0.1, 0.7], 2.0 * axis_angle_quaternion(axis, ang))
    ref = Ref("box", [0.3, -0.2, 0.1], rodrigues(axis, ang), half=[0.4, 0.1, 0.7])
    np.testing.assert_allclose(box.rotation, rodrigues(axis, ang), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(box.orientation), 1.0, atol=1e-15)
    x = rng.uniform(-2, 2, (300, 3))
    np.testing.assert_allclose(point_distance(box, x), [ref.dist(p) for p in x], atol=1e-9)


@pytest.mark.parametrize("q", [[0, 0, 0, 0], [np.nan, 0, 0, 1], [0, 0, np.inf, 1], [1e-12, 0, 0, 0], [0, 0, 1]])
def test_bad_quaternion_is_invalid_input(q):
    with pytest.raises(InvalidInputError, match="quaternion"):
        Box([0, 0, 0], [1, 1, 1], q)
    with pytest.raises(InvalidInputError, match="quaternion"):
        Cylinder([0, 0, 0], 1, 1, q)


@pytest.mark.parametrize(
    "make",
    [
        lambda: Sphere([0, 0, 0], -1),
        lambda: Sphere([0, np.nan, 0], 1),
        lambda: Sphere([0, 0], 1),
        lambda: Box([0, 0, 0], [1, -1, 1]),
        lambda: Cylinder([0, 0, 0], 1, -0.1),
        lambda: Capsule([0, 0, 0], np.nan, 1),
        lambda: Circle([0, 0, 0], 1),
        lambda: Rectangle([0, 0], [1, -2]),
        lambda: Rectangle([0, 0], [1, 2], np.nan),
        lambda: Box("abc", [1, 1, 1]),
    ],
)
def test_bad_sizes_and_nan_are_invalid_input(make):
    with pytest.raises(InvalidInputError):
        make()


# ----------------------------------------------------------------------------- point distances
@pytest.mark.parametrize("kind", ["sphere", "box", "cylinder", "capsule"])
def test_point_distance_exact(kind):
    rng = np.random.default_rng(3)
    for _ in range(20):
        shape, ref = random_shape(kind, rng)
        x = rng.uniform(-2.5, 2.5, (40, 3))
        np.testing.assert_allclose(point_distance(shape, x), [ref.dist(p) for p in x], atol=1e-9)


def test_point_distance_planar_exact():
    rng = np.random.default_rng(4)
    for _ in range(20):
        c, h, ang, r = rng.uniform(-1, 1, 2), rng.uniform(0.05, 1, 2), rng.uniform(-4, 4), rng.uniform(0.1, 1)
        x = rng.uniform(-3, 3, (40, 2))
        R = rot2(ang)
        want_rect = [np.linalg.norm(p - (c + R @ np.clip(R.T @ (p - c), -h, h))) for p in x]
        np.testing.assert_allclose(point_distance(Rectangle(c, h, ang), x), want_rect, atol=1e-9)
        want_circle = [max(np.linalg.norm(p - c) - r, 0.0) for p in x]
        np.testing.assert_allclose(point_distance(Circle(c, r), x), want_circle, atol=1e-9)


def test_cylinder_reference_against_surface_samples():
    """The reference nearest point lies on the cylinder, and no dense surface sample is closer."""
    rng = np.random.default_rng(5)
    shape, ref = random_shape("cylinder", rng)
    phi, z = np.meshgrid(np.linspace(0, 2 * np.pi, 200), np.linspace(-ref.L / 2, ref.L / 2, 60))
    side = np.stack((ref.r * np.cos(phi), ref.r * np.sin(phi), z), -1).reshape(-1, 3)
    rr, pp = np.meshgrid(np.linspace(0, ref.r, 40), np.linspace(0, 2 * np.pi, 200))
    cap = np.stack((rr * np.cos(pp), rr * np.sin(pp)), -1).reshape(-1, 2)
    caps = np.concatenate([np.column_stack((cap, np.full(len(cap), s * ref.L / 2))) for s in (-1, 1)])
    surface = ref.c + np.concatenate((side, caps)) @ ref.R.T
    for x in rng.uniform(-3, 3, (30, 3)):
        d = point_distance(shape, x[None])[0]
        sampled = np.linalg.norm(surface - x, axis=1).min()
        if d > 0:
            assert d <= sampled + 1e-12
            assert sampled - d < 0.05


# ----------------------------------------------------------------------------- segment distances
def test_segment_segment_exact():
    rng = np.random.default_rng(6)
    for _ in range(150):
        p0, p1, q0, q1 = rng.uniform(-1, 1, (4, 3))
        if rng.random() < 0.2:
            p1 = p0.copy()  # point against a segment
        assert abs(segment_segment_distance(p0, p1, q0, q1) - ref_segment_segment(p0, p1, q0, q1)) <= 1e-9


def test_segment_segment_of_points_is_the_point_distance_in_a_batch_or_alone():
    """Every segment a point (a spherized arm's elements): the distance is |p - q| (numpy's norm),
    and each entry equals the one computed with a single real segment in the batch (the general
    formula), so the batch's shape does not change a value."""
    rng = np.random.default_rng(16)
    p, q = rng.normal(size=(2, 40, 25, 3))
    d = segment_segment_distance(p, p, q, q)
    assert np.allclose(d, np.linalg.norm(p - q, axis=-1), rtol=1e-15, atol=0)
    p1 = p.copy()
    p1[0, 0] += 0.5  # one segment of length > 0: the general formula for the whole batch
    general = segment_segment_distance(p, p1, q, q)
    assert np.array_equal(d.ravel()[1:], general.ravel()[1:])
    assert general[0, 0] == pytest.approx(ref_segment_segment(p[0, 0], p1[0, 0], q[0, 0], q[0, 0]), abs=1e-12)


def test_segment_segment_parallel_and_crossing():
    # parallel, offset by 0.3 along z and overlapping in x: distance 0.3
    d = segment_segment_distance([0, 0, 0], [2, 0, 0], [1, 0, 0.3], [3, 0, 0.3])
    assert abs(d - 0.3) <= 1e-12
    # collinear, disjoint: the gap between the ends
    d = segment_segment_distance([0, 0, 0], [1, 0, 0], [1.5, 0, 0], [3, 0, 0])
    assert abs(d - 0.5) <= 1e-12
    # crossing: 0
    assert segment_segment_distance([-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0]) <= 1e-12


@pytest.mark.parametrize("d", [2, 3])
def test_dot_and_distances_do_not_depend_on_the_batch_or_the_layout(d):
    # fixed_order_dot is the plain left-to-right sum (the value of (u * v).sum(-1) to rounding), the same bits
    # for a row alone, a slice, a strided view and a Fortran-ordered copy; so are the exact
    # segment distances built on it (the planner's memos rely on a row's value not depending on
    # the batch it was computed in); signed zeros and a NaN stay where they are
    from ftplan.solver.geometry.distances import fixed_order_dot as _dot

    rng = np.random.default_rng(60 + d)
    u = rng.normal(size=(40, 7, d)) * 10.0 ** rng.uniform(-3, 3, (40, 7, 1))
    v = rng.normal(size=(40, 7, d))
    u[0, 0] = -0.0
    v[0, 1] = 0.0
    u[1, 2, 0] = np.nan
    got = _dot(u, v)
    np.testing.assert_allclose(got, (u * v).sum(axis=-1), rtol=4e-16 * d, atol=1e-300)
    zero = float(u[0, 0, 0]) * float(v[0, 0, 0])  # the sign of a sum of signed zeros, left to right
    for i in range(1, d):
        zero = zero + float(u[0, 0, i]) * float(v[0, 0, i])
    assert np.isnan(got[1, 2]) and got[0, 0] == 0.0 and np.signbit(got[0, 0]) == np.signbit(zero)
    rows = np.stack([_dot(u[k : k + 1], v[k : k + 1])[0] for k in range(len(u))])
    assert rows.tobytes() == got.tobytes()
    assert _dot(u[::3], v[::3]).tobytes() == got[::3].tobytes()
    assert _dot(np.asfortranarray(u), np.asfortranarray(v)).tobytes() == got.tobytes()
    big = np.concatenate([u] * 5)
    assert _dot(big, np.concatenate([v] * 5))[-40:].tobytes() == got.tobytes()
    p0, p1, q0, q1 = (rng.uniform(-1, 1, (300, d)) for _ in range(4))
    p1[:30] = p0[:30]  # points
    q1[30:60] = q0[30:60] + 0.5 * (p1[30:60] - p0[30:60])  # parallel
    whole = segment_segment_distance(p0, p1, q0, q1)
    one = np.array([segment_segment_distance(p0[k], p1[k], q0[k], q1[k]) for k in range(300)])
    assert one.tobytes() == whole.tobytes()
    T = [np.asfortranarray(np.stack([x, x])).transpose(1, 0, 2)[:, 0] for x in (p0, p1, q0, q1)]  # strided views
    assert segment_segment_distance(*T).tobytes() == whole.tobytes()


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["sphere", "capsule"])
def test_segment_distance_round_shapes_exact(kind):
    rng = np.random.default_rng(7)
    for _ in range(40):
        shape, ref = random_shape(kind, rng)
        a, b = rng.uniform(-3, 3, (2, 3))
        assert abs(segment_distance(shape, a, b) - ref_segment_distance(ref, a, b)) <= 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["box", "cylinder"])
@pytest.mark.parametrize("rounds", [0, 2, 4])
def test_segment_distance_convex_shapes_is_certified_lower_bound(kind, rounds):
    rng = np.random.default_rng(8 + rounds)
    for _ in range(30):
        shape, ref = random_shape(kind, rng)
        a, b = rng.uniform(-3, 3, (2, 3))
        lb = float(segment_distance(shape, a, b, rounds=rounds))
        true = ref_segment_distance(ref, a, b)
        assert lb <= true + 1e-12
        assert true - lb <= underestimate_bound(a, b, rounds) + 1e-9


def test_segment_grazing_a_box_corner():
    """A line through corner + eps n, n the corner's outward diagonal, with direction
    orthogonal to n, stays on the far side of the supporting plane n.x = n.corner + eps and
    touches that distance at one parameter t*: the distance is exactly eps.  Near t* the
    distance grows like |t - t*| |b - a|, so a bracket that misses t* overestimates."""
    rng = np.random.default_rng(16)
    h = np.array([0.5, 0.3, 0.8])
    axis, ang = np.array([0.3, -1.0, 0.4]), 1.1
    R = rodrigues(axis, ang)
    c = np.array([0.2, -0.1, 0.4])
    box = Box(c, h, axis_angle_quaternion(axis, ang))
    n = np.ones(3) / np.sqrt(3)
    for eps in (1e-3, 1e-2, 0.1):
        for _ in range(40):
            d = np.cross(n, rng.normal(size=3))
            d *= rng.uniform(0.5, 3) / np.linalg.norm(d)
            t_star = rng.uniform(0, 1)
            touch = h + eps * n
            a_loc, b_loc = touch - t_star * d, touch + (1 - t_star) * d
            a, b = c + R @ a_loc, c + R @ b_loc
            lb = float(segment_distance(box, a, b))
            assert lb <= eps + 1e-12
            assert eps - lb <= underestimate_bound(a, b, 4) + 1e-12


def test_segment_near_a_box_edge_in_a_face_plane():
    """Segments in the plane y = const (inside the box's y range) reduce to a segment and a
    rectangle in the xz plane, where a disjoint pair's distance is attained at a segment end
    or at a rectangle corner: ``min(dist(ends, rect), dist(corners, segment))``.  Segments
    pass close to a corner at random angles, so the distance along them is often strongly
    asymmetric about its minimiser (slow on one side, fast on the other)."""
    rng = np.random.default_rng(18)
    h = np.array([0.5, 0.3, 0.8])
    axis, ang = np.array([-0.2, 1.0, 0.7]), -0.6
    R, c = rodrigues(axis, ang), np.array([0.1, 0.3, -0.2])
    box = Box(c, h, axis_angle_quaternion(axis, ang))
    corners = np.array([[sx * h[0], sz * h[2]] for sx in (-1, 1) for sz in (-1, 1)])
    checked = 0
    for _ in range(400):
        eps = 10 ** rng.uniform(-4, -1)
        phi, psi = rng.uniform(0, np.pi / 2), rng.uniform(0, 2 * np.pi)
        touch = np.array([h[0], h[2]]) + eps * np.array([np.cos(phi), np.sin(phi)])
        d = rng.uniform(0.5, 3) * np.array([np.cos(psi), np.sin(psi)])
        t_star = rng.uniform(0, 1)
        a2, b2 = touch - t_star * d, touch + (1 - t_star) * d
        ts = np.linspace(0, 1, 4001)[:, None]
        if np.any(np.all(np.abs(a2 + ts * (b2 - a2)) <= [h[0], h[2]], axis=1)):
            continue  # the segment enters the box
        checked += 1
        rect = [np.linalg.norm(p - np.clip(p, -h[[0, 2]], h[[0, 2]])) for p in (a2, b2)]
        true = min(min(rect), min(ref_point_segment(q, a2, b2) for q in corners))
        y = rng.uniform(-h[1], h[1])
        a = c + R @ np.array([a2[0], y, a2[1]])
        b = c + R @ np.array([b2[0], y, b2[1]])
        lb = float(segment_distance(box, a, b))
        assert lb <= true + 1e-12
        assert true - lb <= underestimate_bound(a, b, 4) + 1e-12
    assert checked > 100


def test_degenerate_box_alone_is_not_pruned():
    """A box of zero size: its cheap lower and upper bounds coincide; it must still count."""
    rng = np.random.default_rng(17)
    c = np.array([0.5, -0.3, 0.2])
    a = rng.uniform(-1, 1, (10, 2, 3))
    b = a + rng.uniform(-1, 1, (10, 2, 3))
    got = Scene([Box(c, [0, 0, 0])]).distance_lower_bound(a, b, 0.1)
    want = [min(ref_point_segment(c, a[k, l], b[k, l]) for l in range(2)) - 0.1 for k in range(10)]
    np.testing.assert_allclose(got, want, atol=1e-9)


def test_segment_distance_planar():
    rng = np.random.default_rng(9)
    for _ in range(40):
        c, h, ang, r = rng.uniform(-1, 1, 2), rng.uniform(0.05, 1, 2), rng.uniform(-4, 4), rng.uniform(0.1, 1)
        a, b = rng.uniform(-3, 3, (2, 2))
        R = rot2(ang)
        t = np.linspace(0, 1, 20001)
        pts = a + t[:, None] * (b - a)
        q = (pts - c) @ R
        dense_rect = np.linalg.norm(q - np.clip(q, -h, h), axis=1).min()
        dense_circle = max(np.linalg.norm(pts - c, axis=1).min() - r, 0.0)
        slack = np.linalg.norm(b - a) / (2 * 20000)  # dense sampling overestimates by at most this
        lb = segment_distance(Rectangle(c, h, ang), a, b)
        assert lb <= dense_rect + 1e-12
        assert dense_rect - lb <= underestimate_bound(a, b, 4) + slack + 1e-9
        assert abs(segment_distance(Circle(c, r), a, b) - dense_circle) <= slack + 1e-9


def test_point_segment_is_point_distance():
    rng = np.random.default_rng(10)
    for kind in ("box", "cylinder", "capsule", "sphere"):
        shape, _ = random_shape(kind, rng)
        x = rng.uniform(-2, 2, (20, 3))
        np.testing.assert_allclose(segment_distance(shape, x, x), point_distance(shape, x), atol=1e-12)


def test_segment_inputs_validated():
    box = Box([0, 0, 0], [1, 1, 1])
    with pytest.raises(InvalidInputError):
        segment_distance(box, np.zeros(3), np.zeros(2))
    with pytest.raises(InvalidInputError):
        segment_distance(box, [np.nan, 0, 0], [0, 0, 0])
    with pytest.raises(InvalidInputError, match="rounds"):
        segment_distance(box, np.zeros(3), np.ones(3), rounds=-1)
    with pytest.raises(InvalidInputError):
        point_distance(box, np.zeros(2))


# ----------------------------------------------------------------------------- bounds
def surface_samples(shape, ref):
    """Dense points of the shape's boundary (corners, rims, caps) in the world frame."""
    if isinstance(shape, Sphere):
        u = np.random.default_rng(0).normal(size=(20000, 3))
        return ref.c + ref.r * u / np.linalg.norm(u, axis=1, keepdims=True)
    if isinstance(shape, Box):
        corners = np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T * ref.h
        return ref.c + corners @ ref.R.T
    phi = np.linspace(0, 2 * np.pi, 3601)
    rim = np.column_stack((ref.r * np.cos(phi), ref.r * np.sin(phi), np.zeros_like(phi)))
    if isinstance(shape, Cylinder):
        local = np.concatenate([rim + [0, 0, s * ref.L / 2] for s in (-1, 1)])
        return ref.c + local @ ref.R.T
    u = np.random.default_rng(0).normal(size=(20000, 3))  # capsule: two hemispherical caps
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    local = np.concatenate([ref.r * u + [0, 0, s * ref.L / 2] for s in (-1, 1)])
    return ref.c + local @ ref.R.T


@pytest.mark.parametrize("kind", ["sphere", "box", "cylinder", "capsule"])
def test_bounding_radius_and_aabb_contain_and_touch(kind):
    rng = np.random.default_rng(11)
    for _ in range(5):
        shape, ref = random_shape(kind, rng)
        pts = surface_samples(shape, ref)
        far = np.linalg.norm(pts - shape.center, axis=1)
        r = bounding_radius(shape)
        assert far.max() <= r + 1e-9 and r - far.max() <= 1e-3 * max(r, 1.0)
        lo, hi = aabb(shape)
        assert np.all(pts >= lo - 1e-9) and np.all(pts <= hi + 1e-9)
        tol = 0.02 if kind in ("sphere", "capsule") else 1e-5
        np.testing.assert_allclose(pts.min(axis=0), lo, atol=tol)
        np.testing.assert_allclose(pts.max(axis=0), hi, atol=tol)


def test_planar_bounds():
    rect = Rectangle([1, 2], [0.5, 0.25], np.pi / 2)
    lo, hi = aabb(rect)
    np.testing.assert_allclose(lo, [0.75, 1.5], atol=1e-12)
    np.testing.assert_allclose(hi, [1.25, 2.5], atol=1e-12)
    assert abs(bounding_radius(rect) - np.hypot(0.5, 0.25)) < 1e-12
    assert bounding_radius(Circle([0, 0], 2)) == 2.0


# ----------------------------------------------------------------------------- scene
def mixed_scene(rng, n_each=3):
    pairs = [random_shape(k, rng) for k in ("sphere", "box", "cylinder", "capsule") for _ in range(n_each)]
    pairs.append((Box([2, 2, 2], [0, 0, 0]), Ref("box", [2, 2, 2], np.eye(3), half=[0, 0, 0])))  # point box
    return Scene([p[0] for p in pairs]), [p[1] for p in pairs]


@pytest.mark.slow
def test_scene_lower_bound_against_pairwise_reference():
    rng = np.random.default_rng(12)
    scene, refs = mixed_scene(rng)
    K, L = 6, 3
    a = rng.uniform(-3, 3, (K, L, 3))
    b = a + rng.uniform(-1.5, 1.5, (K, L, 3))
    b[:, 0] = a[:, 0]  # element 0 is a sphere
    rho = np.array([0.2, 0.05, 0.0])
    got = scene.distance_lower_bound(a, b, rho)
    for k in range(K):
        true = min(ref_segment_distance(ref, a[k, l], b[k, l], n=401) - rho[l] for l in range(L) for ref in refs)
        slack = max(underestimate_bound(a[k, l], b[k, l], 4) for l in range(L))
        assert got[k] <= true + 1e-12
        assert true - got[k] <= slack + 1e-9


def test_scene_chunking_does_not_change_result(monkeypatch):
    rng = np.random.default_rng(13)
    scene, _ = mixed_scene(rng, n_each=6)
    a = rng.uniform(-3, 3, (40, 4, 3))
    b = a + rng.uniform(-1, 1, (40, 4, 3))
    full = scene.distance_lower_bound(a, b, 0.1)
    per_shape = np.min([segment_distance(s, a, b).min(axis=1) for s in scene.shapes], axis=0)
    # the scene may only be tighter than the per-shape bounds (it also uses the bounding sphere)
    assert np.all(full >= per_shape - 0.1 - 1e-12)
    monkeypatch.setattr(obstacles_mod, "_CHUNK_ELEMS", 50)
    np.testing.assert_allclose(scene.distance_lower_bound(a, b, 0.1), full, rtol=0, atol=1e-12)


@pytest.mark.parametrize("rounds", [2, 4])
def test_scene_aabb_pruning_leaves_the_result_bit_for_bit(monkeypatch, rounds):
    """Leaving out the pairs whose axis-aligned boxes are too far apart changes no bit of the
    scene bound (against the same computation refining every pair the ball bounds keep), on
    mixed scenes with flat boxes (a table top) and long cylinders, near and far segments.  The
    numpy path (``_aabb_keep``); the compiled path's own pruning is checked against it in
    tests/solver/native/test_collision_kernel.py."""
    monkeypatch.setenv("FTPLAN_NO_CODEGEN", "1")
    rng = np.random.default_rng(21 + rounds)
    scene, _ = mixed_scene(rng, n_each=4)
    shapes = list(scene.shapes) + [Box([0.0, 0.0, -0.05], [1.5, 1.0, 0.02]), Cylinder([0.5, -0.5, 0.4], 0.03, 1.2)]
    scene = Scene(shapes)
    a = rng.uniform(-2.5, 2.5, (300, 5, 3))
    b = a + rng.uniform(-0.6, 0.6, (300, 5, 3))
    rho = np.array([0.06, 0.0, 0.1, 0.03, 0.2])
    pruned = scene.distance_lower_bound(a, b, rho, rounds=rounds)
    calls = []
    keep = obstacles_mod.Scene._aabb_keep

    def count(*args):
        out = keep(*args)
        calls.append(int((~out).sum()))
        return out

    monkeypatch.setattr(obstacles_mod.Scene, "_aabb_keep", staticmethod(count))
    assert np.array_equal(scene.distance_lower_bound(a, b, rho, rounds=rounds), pruned)
    assert sum(calls) > 0  # the boxes did leave pairs out
    def keep_all(g, A, B, *rest):
        return np.ones((A.shape[0], A.shape[1], len(g.index)), bool)

    monkeypatch.setattr(obstacles_mod.Scene, "_aabb_keep", staticmethod(keep_all))
    assert np.array_equal(scene.distance_lower_bound(a, b, rho, rounds=rounds), pruned)


def test_scene_skip_mask_and_empty_cases():
    near = Sphere([0, 0, 0], 0.5)
    far = Box([5, 0, 0], [0.5, 0.5, 0.5])
    scene = Scene([near, far])
    a = np.zeros((1, 2, 3))
    b = a + [1.0, 0, 0]
    skip = np.array([[True, False], [True, False]])
    only_far = Scene([far]).distance_lower_bound(a, b)
    np.testing.assert_allclose(scene.distance_lower_bound(a, b, skip=skip), only_far, atol=0)
    assert scene.distance_lower_bound(a, b)[0] == 0.0
    assert np.isinf(Scene([], dim=3).distance_lower_bound(a, b)).all()
    assert scene.distance_lower_bound(np.zeros((0, 2, 3)), np.zeros((0, 2, 3))).shape == (0,)
    assert len(scene) == 2 and scene.dim == 3 and scene.names == ("sphere0", "box1")
    lo, hi = scene.bounds()
    np.testing.assert_allclose(lo, [-0.5, -0.5, -0.5])
    np.testing.assert_allclose(hi, [5.5, 0.5, 0.5])


def test_planar_scene():
    rng = np.random.default_rng(15)
    c, r = np.array([1.0, 1.0]), 0.3
    rc, h, ang = np.array([-1.0, 0.5]), np.array([0.4, 0.2]), 0.7
    scene = Scene([Circle(c, r), Rectangle(rc, h, ang)])
    a = rng.uniform(-2, 2, (20, 2, 2))
    b = a + rng.uniform(-1, 1, (20, 2, 2))
    got = scene.distance_lower_bound(a, b, 0.05)
    t = np.linspace(0, 1, 20001)[:, None]
    R = rot2(ang)
    for k in range(20):
        true, slack = np.inf, 0.0
        for l in range(2):
            pts = a[k, l] + t * (b[k, l] - a[k, l])
            q = (pts - rc) @ R
            dense = min(np.linalg.norm(q - np.clip(q, -h, h), axis=1).min(), max(np.linalg.norm(pts - c, axis=1).min() - r, 0.0))
            true = min(true, dense - 0.05)
            L = np.linalg.norm(b[k, l] - a[k, l])
            slack = max(slack, L / (16 * 4**4) + L / (2 * 20000))
        assert got[k] <= true + 1e-12
        assert true - got[k] <= slack + 1e-9


@pytest.mark.parametrize(
    "call",
    [
        lambda s: s.distance_lower_bound(np.zeros((2, 3, 2)), np.zeros((2, 3, 2))),
        lambda s: s.distance_lower_bound(np.zeros((2, 3, 3)), np.zeros((2, 2, 3))),
        lambda s: s.distance_lower_bound(np.full((1, 1, 3), np.nan), np.zeros((1, 1, 3))),
        lambda s: s.distance_lower_bound(np.zeros((1, 2, 3)), np.zeros((1, 2, 3)), radii=[-1, 0]),
        lambda s: s.distance_lower_bound(np.zeros((1, 2, 3)), np.zeros((1, 2, 3)), skip=np.zeros((2, 5), bool)),
    ],
)
def test_scene_inputs_validated(call):
    with pytest.raises(InvalidInputError):
        call(Scene([Sphere([0, 0, 0], 1)]))


def test_scene_construction_validated():
    with pytest.raises(InvalidInputError, match="not both"):
        Scene([Sphere([0, 0, 0], 1), Circle([0, 0], 1)])
    with pytest.raises(InvalidInputError, match="dim"):
        Scene([])
    with pytest.raises(InvalidInputError, match="names"):
        Scene([Sphere([0, 0, 0], 1)], names=["a", "b"])
    with pytest.raises(InvalidInputError, match="not a shape"):
        Scene(["box"])  # type: ignore[list-item]
