"""Distances to the shapes: exact point and segment distances, sound lower bounds for the rest.

Conventions (those of :mod:`ftplan.solver.geometry.shapes`)
-----------------------------------------------------------
* Obstacles are *solid* sets: the distance from a point inside one is 0.
* An arm-model element is a capsule: the set of points within ``rho`` of the core
  segment ``[a, b]``; a sphere is a capsule with ``a == b``, a bare link has ``rho = 0``.

Why lower bounds are enough
---------------------------
The planner proves a joint-space piece free when the clearances ``c0, c1`` at its ends
satisfy ``c0 + c1 > D``, D bounding the displacement of every model point (see
``geometry.segments_free``).  The true distance between an element and an obstacle is
1-Lipschitz under such displacements, so replacing it at the samples by any lower bound
``l <= c`` keeps the proof sound: ``c(t) >= c(t0) - D s >= l0 - D s``.

Distances here, per (element, obstacle) pair (``dist`` = Euclidean set distance):

* sphere / capsule / circle obstacle: exact (segment-segment distance, closed form);
* box / cylinder / rectangle obstacle: a certified lower bound from sampling a convex
  function of the segment parameter (:func:`segment_distance`), never more than
  ``|b - a| / (2 (N - 1) 4**rounds)`` below the true distance (N = 9 samples).

Everything is vectorised with numpy over K configurations x L elements x P obstacles;
Python loops only run over memory chunks, shape groups and refinement rounds.  The shapes of one
distance model (:attr:`~ftplan.solver.geometry.shapes.ShapeKind.group`) are held as arrays by its
group (:class:`RoundGroup`, :class:`ConvexGroup`; :func:`distance_group`), which
:class:`~ftplan.solver.geometry.obstacles.Scene` builds and searches in :data:`GROUP_ORDER`.

Two paths
---------
3-D scenes also have a compiled loop (:func:`~ftplan.solver.native.collision.scene_lower_bound`)
of the same method: the same candidates, samples, brackets and Lipschitz cones, summed in its own
orders (its dot products ``(u0 v0 + u2 v2) + u1 v1``, its local coordinates without BLAS), where
numpy sums as written here and multiplies matrices with ``matmul``.  The two paths agree to
rounding: a few ulps of the coordinates' magnitude, each rounding of the formulas below being a
relative ``2**-53`` (tests/solver/native/test_collision_kernel.py compares them within ``1e-12 (1 + |x|)`` for
coordinates of order 1 m), so a verdict (free or not) can differ only for a value within rounding
of its threshold.  Neither path needs the other's bits:
each returns its own evaluation of the same lower bound, and every proof built on it
(``geometry.segments_free``) takes its margins from the values of the path that computed them.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ftplan.solver.errors import InvalidInputError
from ftplan.solver.geometry.shapes import Box, Capsule, Circle, Cylinder, Rectangle, Shape, Sphere, aabb, bounding_radius, shape_kind

# the public API; RoundGroup, ConvexGroup, distance_group, GROUP_ORDER, point_segment_distance,
# fixed_order_dot / fixed_order_norm and checked_rounds are the scene's (obstacles.py) building blocks
__all__ = [
    "point_distance",
    "segment_distance",
    "segment_segment_distance",
    "SEGMENT_SAMPLES",
    "DEFAULT_ROUNDS",
]

#: samples of the segment parameter per refinement round (N above)
SEGMENT_SAMPLES = 9
#: refinement rounds of :func:`segment_distance` unless the caller chooses
DEFAULT_ROUNDS = 4
#: the distance models (:attr:`~ftplan.solver.geometry.shapes.ShapeKind.group`), in the order a
#: scene builds and searches its groups
GROUP_ORDER = ("round", "box", "cylinder")


# --------------------------------------------------------------------------- kernels
def fixed_order_dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Dot products over the last axis (2 or 3 coordinates), broadcast over the others: the plain
    sum ``u0 v0 + u1 v1 [+ u2 v2]`` left to right (the value ``(u * v).sum(axis=-1)`` gives, without
    its (..., d) temporary).  Every step is an elementwise numpy operation, so an entry does not
    depend on the arrays' memory layout or on how a batch is split (tests/solver/geometry/test_shapes.py slices
    batches); the compiled loops may sum in another order and differ in the last bits (module
    docstring, "Two paths")."""
    out = u[..., 0] * v[..., 0]
    for i in range(1, u.shape[-1]):
        out = out + u[..., i] * v[..., i]
    return out


def fixed_order_norm(v: np.ndarray) -> np.ndarray:
    """Euclidean norms over the last axis (:func:`fixed_order_dot`)."""
    return np.sqrt(fixed_order_dot(v, v))


def point_segment_distance(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Exact distance from points x to segments [a, b] (broadcast over ``...``, last axis d):
    ``|x - a - t* (b - a)|`` with ``t* = clip(<x - a, b - a> / |b - a|^2, 0, 1)`` (t* = 0
    for a point segment), the minimiser of a convex quadratic in t over [0, 1]."""
    ab = b - a
    ab2 = fixed_order_dot(ab, ab)
    safe = np.where(ab2 > 0.0, ab2, 1.0)
    t = np.where(ab2 > 0.0, np.clip(fixed_order_dot(x - a, ab) / safe, 0.0, 1.0), 0.0)
    diff = x - a - t[..., None] * ab
    return np.sqrt(fixed_order_dot(diff, diff))


def segment_segment_distance(p0, p1, q0, q1) -> np.ndarray:
    """Exact distance between segments [p0, p1] and [q0, q1] (arrays (..., d), broadcast).

    ``f(s, t) = |r + s d1 - t d2|^2`` (r = p0 - q0, d1 = p1 - p0, d2 = q1 - q0) is a convex
    quadratic on the square [0, 1]^2.  Its minimum is either the unconstrained critical
    point ``s = (b f - c e) / det, t = (a f - b c) / det`` (a = d1.d1, b = d1.d2,
    c = d1.r, e = d2.d2, f = d2.r, det = a e - b^2 > 0) when that lies in the square, or
    on one of the four edges, where it is a point-segment distance (exact).  When
    det = 0 (parallel or point segments) f is constant along the Hessian's null direction,
    so a minimiser reaches the boundary and the edges suffice.  The result is the minimum
    over these five candidates (each an actual distance), hence exact up to rounding.
    """
    p0, p1, q0, q1 = (np.asarray(v, dtype=np.float64) for v in (p0, p1, q0, q1))
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    if not (d1.any() or d2.any()):
        # every segment a point (a spherized model): each of the five candidates below is |r|
        # exactly (s = t = u = 0, p1 - q0 = r, q1 - p0 = -r), so this is the same value
        return fixed_order_norm(r)
    a, b, c = fixed_order_dot(d1, d1), fixed_order_dot(d1, d2), fixed_order_dot(d1, r)
    e, f = fixed_order_dot(d2, d2), fixed_order_dot(d2, r)
    det = a * e - b * b
    ok = det > 1e-14 * a * e
    safe = np.where(ok, det, 1.0)
    s = np.clip((b * f - c * e) / safe, 0.0, 1.0)
    t = np.clip((a * f - b * c) / safe, 0.0, 1.0)
    best = np.where(ok, fixed_order_norm(r + s[..., None] * d1 - t[..., None] * d2), np.inf)
    # the four edges: p0 and p1 against [q0, q1], q0 and q1 against [p0, p1] (q0 - p0 = -r and
    # <q0 - p0, d1> = -c exactly, and the sign of a difference does not change its length)
    e_ok, a_ok = e > 0.0, a > 0.0
    e_safe, a_safe = np.where(e_ok, e, 1.0), np.where(a_ok, a, 1.0)
    u = np.where(e_ok, np.clip(f / e_safe, 0.0, 1.0), 0.0)
    np.minimum(best, fixed_order_norm(r - u[..., None] * d2), out=best)
    x = p1 - q0
    u = np.where(e_ok, np.clip(fixed_order_dot(x, d2) / e_safe, 0.0, 1.0), 0.0)
    np.minimum(best, fixed_order_norm(x - u[..., None] * d2), out=best)
    u = np.where(a_ok, np.clip(-c / a_safe, 0.0, 1.0), 0.0)
    np.minimum(best, fixed_order_norm(r + u[..., None] * d1), out=best)
    x = q1 - p0
    u = np.where(a_ok, np.clip(fixed_order_dot(x, d1) / a_safe, 0.0, 1.0), 0.0)
    np.minimum(best, fixed_order_norm(x - u[..., None] * d1), out=best)
    return best


def _local(x: np.ndarray, c: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Local coordinates ``q = R^T (x - c)`` (n, m, d) of points x (n, m, d) in the frames of n shapes
    (centres c (n, d), rotations rot (n, d, d), local -> parent): ``q_j = sum_i v_i R_ij`` with
    ``v = x - c``, one matrix product per shape (``v @ R``, numpy's matmul: its order of summation and
    its use of fused multiply-adds are numpy's and the CPU's, so the last bits may differ from the
    compiled scene loop's; module docstring, "Two paths").  Each shape's product is its own, so its
    coordinates do not depend on the other shapes of the batch
    (tests/solver/native/test_collision_kernel.py).  For a signed-permutation rotation the other terms
    are products with 0, so ``|q_j| = |v_{pi(j)}|`` exactly whatever the order."""
    return np.matmul(x - c[:, None, :], rot)


def _box_point(x: np.ndarray, c: np.ndarray, rot: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Exact distance from x (n, m, d) to boxes (c (n, d), rot (n, d, d), h (n, d)):
    local coordinates ``q = R^T (x - c)`` (:func:`_local`) and ``|max(|q| - h, 0)|`` (the clamped
    point ``clip(q, -h, h)`` is the nearest point of the box)."""
    q = _local(x, c, rot)
    e = np.maximum(np.abs(q) - h[:, None, :], 0.0)
    return np.sqrt(fixed_order_dot(e, e))


def _cylinder_point(x: np.ndarray, c: np.ndarray, rot: np.ndarray, rad: np.ndarray, hl: np.ndarray) -> np.ndarray:
    """Exact distance from x (n, m, 3) to solid cylinders: the cylinder is the product of
    a disc (radius rad) and an interval [-hl, hl] in local coordinates, so the squared
    distance is the sum ``max(rho - rad, 0)^2 + max(|q_z| - hl, 0)^2``, rho = |q_xy|
    (local coordinates q: :func:`_local`)."""
    q = _local(x, c, rot)
    dr = np.maximum(np.hypot(q[..., 0], q[..., 1]) - rad[:, None], 0.0)
    dz = np.maximum(np.abs(q[..., 2]) - hl[:, None], 0.0)
    return np.hypot(dr, dz)


def _convex_segment_lb(point_dist: Callable[[np.ndarray], np.ndarray], a: np.ndarray, b: np.ndarray, rounds: int) -> np.ndarray:
    """Certified lower bound of ``min_{t in [0,1]} g(t)``, ``g(t) = dist(a + t (b - a), S)``.

    a, b: (n, d); ``point_dist`` maps points (n, m, d) to their exact distances (n, m) to
    the n convex sets S.  g is convex (distance to a convex set composed with an affine
    map) and |b - a|-Lipschitz.  Each round samples N = SEGMENT_SAMPLES equally spaced
    parameters over the bracket [lo, lo + w] (spacing h = w / (N - 1)).  Convexity puts a
    minimiser within one spacing of the best sample i*: for t beyond t_{i*+1},
    g(t_{i*+1}) <= max(g(t_{i*}), g(t)) forces g(t) >= g(t_{i*}) (likewise below
    t_{i*-1}); so the next bracket is the width-2h interval around t_{i*} (shifted inside
    [0, 1]).  After the last round, on each sample interval
    ``g >= (g_i + g_{i+1} - |b - a| h) / 2`` (two Lipschitz cones), and the minimum of
    these over the bracket, clipped at 0, is returned.  It is at most ``|b - a| h / 2``
    below the true minimum, ``h = 4**-rounds / (N - 1)`` for N = 9: ``|b - a| / (16 * 4**rounds)``.
    """
    n = a.shape[0]
    ab = b - a
    lip = np.sqrt(fixed_order_dot(ab, ab))
    N = SEGMENT_SAMPLES
    s = np.linspace(0.0, 1.0, N)
    lo = np.zeros(n)
    w = 1.0

    def sample(lo: np.ndarray, w: float) -> np.ndarray:
        t = lo[:, None] + w * s[None, :]  # (n, N)
        return point_dist(a[:, None, :] + t[..., None] * ab[:, None, :])

    for _ in range(rounds):
        h = w / (N - 1)
        best = lo + h * np.argmin(sample(lo, w), axis=1)
        lo = np.clip(best - h, 0.0, max(1.0 - 2.0 * h, 0.0))
        w = 2.0 * h
    g = sample(lo, w)
    h = w / (N - 1)
    cones = 0.5 * (g[:, :-1] + g[:, 1:] - (lip * h)[:, None])
    return np.maximum(cones.min(axis=1), 0.0)


# --------------------------------------------------------------------------- shape groups
class RoundGroup:
    """Spheres, capsules and circles as capsules: core segments [p0, p1] (P, d), radii (P,).

    ``center`` is the core's midpoint; the ball of radius ``inner`` (= radius) about it lies
    in the shape and the ball of radius ``bound`` (= radius + half length) holds it.
    ``refine``: ``max(segment_segment_distance - radius, 0)``, exact."""

    def __init__(self, shapes: Sequence[Sphere | Capsule | Circle], index: Sequence[int], d: int) -> None:
        ends = [s.endpoints if isinstance(s, Capsule) else (s.center, s.center) for s in shapes]
        self.p0 = np.array([e[0] for e in ends]).reshape(-1, d)
        self.p1 = np.array([e[1] for e in ends]).reshape(-1, d)
        self.radius = np.array([s.radius for s in shapes], dtype=np.float64)
        self.center = 0.5 * (self.p0 + self.p1)
        self.inner = self.radius
        self.bound = np.array([bounding_radius(s) for s in shapes], dtype=np.float64)
        self.index = np.asarray(index, dtype=np.int64)

    def refine(self, a: np.ndarray, b: np.ndarray, rows: np.ndarray, rounds: int) -> np.ndarray:
        """Exact distances (n,) from segments [a_i, b_i] (n, d) to members rows_i."""
        dist = segment_segment_distance(a, b, self.p0[rows], self.p1[rows])
        return np.maximum(dist - self.radius[rows], 0.0)


class ConvexGroup:
    """Boxes / rectangles (``kind = 'box'``) or cylinders (``kind = 'cylinder'``): centers
    (P, d), rotations (P, d, d), sizes; balls about the centers of radius ``inner`` (the
    smallest half size) inside and ``bound`` (:func:`bounding_radius`) around each shape."""

    def __init__(self, kind: str, shapes: Sequence[Box | Rectangle | Cylinder], index: Sequence[int], d: int) -> None:
        self.kind = kind
        self.center = np.array([s.center for s in shapes]).reshape(-1, d)
        self.rotation = np.array([s.rotation for s in shapes]).reshape(-1, d, d)
        self.bound = np.array([bounding_radius(s) for s in shapes], dtype=np.float64)
        self.index = np.asarray(index, dtype=np.int64)
        boxes = [aabb(s) for s in shapes]
        self.lo = np.array([b[0] for b in boxes]).reshape(-1, d)
        self.hi = np.array([b[1] for b in boxes]).reshape(-1, d)
        if kind == "box":
            self.half = np.array([s.half_extents for s in shapes if not isinstance(s, Cylinder)]).reshape(-1, d)
            self.inner = self.half.min(axis=1)
        else:
            self.radius = np.array([s.radius for s in shapes if isinstance(s, Cylinder)], dtype=np.float64)
            self.half_length = np.array([0.5 * s.length for s in shapes if isinstance(s, Cylinder)], dtype=np.float64)
            self.inner = np.minimum(self.radius, self.half_length)

    def point_distance(self, rows: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        """Exact distance function x (n, m, d) -> (n, m) to members ``rows`` (n,)."""
        c, rot = self.center[rows], self.rotation[rows]
        if self.kind == "box":
            h = self.half[rows]
            return lambda x: _box_point(x, c, rot, h)
        rad, hl = self.radius[rows], self.half_length[rows]
        return lambda x: _cylinder_point(x, c, rot, rad, hl)

    def refine(self, a: np.ndarray, b: np.ndarray, rows: np.ndarray, rounds: int) -> np.ndarray:
        """Certified lower bounds (n,) of dist([a_i, b_i], member rows_i), a, b (n, d)."""
        return _convex_segment_lb(self.point_distance(rows), a, b, rounds)


def distance_group(group: str, shapes: Sequence[Shape], index: Sequence[int], d: int) -> RoundGroup | ConvexGroup:
    """The arrays of one distance model (:attr:`ShapeKind.group`) over the given members."""
    if group == "round":
        return RoundGroup(shapes, index, d)  # type: ignore[arg-type]
    return ConvexGroup(group, shapes, index, d)  # type: ignore[arg-type]


def _single_group(shape: Shape) -> RoundGroup | ConvexGroup:
    return distance_group(shape_kind(shape).group, [shape], [0], shape.dim)


def checked_rounds(rounds: int) -> int:
    if isinstance(rounds, bool) or not isinstance(rounds, int | np.integer) or not 0 <= rounds <= 20:
        raise InvalidInputError(f"rounds must be an integer in [0, 20], got {rounds!r}")
    return int(rounds)


def point_distance(shape: Shape, points) -> np.ndarray:
    """Exact Euclidean distance (...,) from points (..., dim) to the solid shape (0 inside).

    Sphere / circle ``max(|x - c| - r, 0)``; capsule: point-segment distance minus r,
    clipped at 0; box / rectangle: ``|max(|R^T (x - c)| - h, 0)|``; cylinder: see
    ``_cylinder_point`` (disc x interval).  All exact up to rounding.
    """
    x = np.asarray(points, dtype=np.float64)
    if x.ndim < 1 or x.shape[-1] != shape.dim or not np.all(np.isfinite(x)):
        raise InvalidInputError(f"points must be finite with last axis {shape.dim}, got shape {x.shape}")
    group = _single_group(shape)
    flat = x.reshape(1, -1, shape.dim)
    if isinstance(group, RoundGroup):
        dist = np.maximum(point_segment_distance(flat, group.p0[:, None, :], group.p1[:, None, :]) - group.radius[0], 0.0)
    else:
        dist = group.point_distance(np.zeros(1, dtype=np.int64))(flat)
    return dist.reshape(x.shape[:-1])


def segment_distance(shape: Shape, a, b, rounds: int = DEFAULT_ROUNDS) -> np.ndarray:
    """Lower bound (...,) of the distance from segments [a, b] (arrays (..., dim)) to the shape.

    Exact (closed form, :func:`segment_segment_distance`) for spheres, capsules and
    circles.  For boxes, rectangles and cylinders a certified lower bound that
    underestimates by at most ``|b - a| / (16 * 4**rounds)`` (see ``_convex_segment_lb``);
    exact for point segments (a == b).
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim < 1 or a.shape[-1] != shape.dim:
        raise InvalidInputError(f"a and b must both have shape (..., {shape.dim}), got {a.shape} and {b.shape}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise InvalidInputError("segment ends must be finite")
    rounds = checked_rounds(rounds)
    fa, fb = a.reshape(-1, shape.dim), b.reshape(-1, shape.dim)
    dist = _single_group(shape).refine(fa, fb, np.zeros(fa.shape[0], dtype=np.int64), rounds)
    return dist.reshape(a.shape[:-1])
