"""Collision shapes of real scenes and sound lower bounds of distances to them.

Conventions
-----------
* Lengths are in the workspace length unit of the caller (metres for scenes read from
  MoveIt); angles in radians; quaternions are ``[x, y, z, w]`` (the order of
  geometry_msgs/Quaternion), normalised on construction.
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
Python loops only run over memory chunks, shape groups and refinement rounds.

One obstacle model, one registry
--------------------------------
A :class:`Scene` is the obstacle model of every dimension; :class:`Obstacles` is the scene of
discs / balls built from ``(centers, radii)`` arrays.  Code that has a fast path for round
obstacles asks a scene for its vectorised :meth:`Scene.round_view` (None when some shape is not a
disc or ball), never for its type.  Each shape class is declared once in :data:`SHAPE_KINDS`
(:class:`ShapeKind`): its obstacle ``type`` name and dimension, its plain-dict fields (the HTTP
schema's, :func:`shape_to_dict` / :func:`shape_from_dict`), its distance model in the scene
(``group``), its kind code in the compiled loop (``native``; None runs the numpy path), its
drawing (``outline``, for the figures) and its solid primitive (``solid``, for the simulation's
MuJoCo scene).  Adding a shape: its class, its record and, for a new distance model, its group in
this module; its schema class in the obstacle union of ``service/schemas.py``; its tests
(tests/solver/geometry/test_shape_registry.py fails until the new kind has a sampler and a membership test);
and, to draw it in the browser's 3-D viewer, a case in ``service/static/scene3d.js`` (the one other
place; without it the viewer skips the shape).  A compiled distance (``native/collision.c``) is
optional.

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

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ftplan.solver.errors import InvalidInputError, InvalidShapeError
from ftplan.solver.native.collision import scene_lower_bound

__all__ = [
    "Sphere",
    "Box",
    "Cylinder",
    "Capsule",
    "Circle",
    "Rectangle",
    "Shape",
    "Scene",
    "Obstacles",
    "as_scene",
    "ShapeKind",
    "SHAPE_KINDS",
    "shape_kind",
    "shape_to_dict",
    "shape_from_dict",
    "shape_outline",
    "quaternion_to_matrix",
    "point_distance",
    "segment_distance",
    "segment_segment_distance",
    "bounding_radius",
    "aabb",
    "SEGMENT_SAMPLES",
    "DEFAULT_ROUNDS",
]

#: samples of the segment parameter per refinement round (N above)
SEGMENT_SAMPLES = 9
#: refinement rounds of :func:`segment_distance` unless the caller chooses
DEFAULT_ROUNDS = 4
# float64 elements of one temporary inside Scene.distance_lower_bound (~4 MB each)
_CHUNK_ELEMS = 500_000
# smallest quaternion norm accepted (below it the rotation is meaningless)
_MIN_QUAT_NORM = 1e-9


# --------------------------------------------------------------------------- validation
def _vector(value, n: int, what: str) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what} must be {n} numbers, got {value!r}") from exc
    if v.shape[0] != n:
        raise InvalidInputError(f"{what} must have {n} entries, got {v.shape[0]}")
    if not np.all(np.isfinite(v)):
        raise InvalidInputError(f"{what} must be finite, got {v.tolist()}")
    return v


def _size(value, what: str) -> float:
    if type(value) in (float, int, np.float64):  # the common case, without the array round trip
        v = float(value)
        if not math.isfinite(v):
            raise InvalidInputError(f"{what} must be finite, got {[v]}")
    else:
        v = _vector(value, 1, what)[0]
    if v < 0.0:
        raise InvalidInputError(f"{what} must be >= 0, got {v}")
    return float(v)


def _unit_quaternion(value, what: str = "orientation") -> np.ndarray:
    q = _vector(value, 4, f"{what} quaternion [x, y, z, w]")
    norm = float(np.linalg.norm(q))
    if norm < _MIN_QUAT_NORM:
        raise InvalidInputError(f"{what} quaternion {q.tolist()} is zero (norm < {_MIN_QUAT_NORM:g}): it names no rotation")
    return q / norm


def quaternion_to_matrix(q) -> np.ndarray:
    """Rotation matrix (3, 3) of the quaternion ``q = [x, y, z, w]`` (normalised first; scipy's
    ``Rotation``): it maps local (body) coordinates to the parent frame, ``p_parent = R p_local + c``."""
    return Rotation.from_quat(_unit_quaternion(q)).as_matrix()


# --------------------------------------------------------------------------- shapes
@dataclass(frozen=True, eq=False)
class Sphere:
    """Solid ball: center (3,), radius >= 0."""

    center: np.ndarray
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector(self.center, 3, "sphere center"))
        object.__setattr__(self, "radius", _size(self.radius, "sphere radius"))

    dim = 3


@dataclass(frozen=True, eq=False)
class Circle:
    """Solid disc of a planar scene: center (2,), radius >= 0."""

    center: np.ndarray
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector(self.center, 2, "circle center"))
        object.__setattr__(self, "radius", _size(self.radius, "circle radius"))

    dim = 2


@dataclass(frozen=True, eq=False)
class Box:
    """Solid oriented box: center (3,), half_extents (3,) >= 0 along the local axes,
    orientation quaternion [x, y, z, w] (local -> parent).  ``rotation`` is its matrix."""

    center: np.ndarray
    half_extents: np.ndarray
    orientation: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    rotation: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector(self.center, 3, "box center"))
        h = _vector(self.half_extents, 3, "box half_extents")
        if np.any(h < 0.0):
            raise InvalidInputError(f"box half_extents must be >= 0, got {h.tolist()}")
        object.__setattr__(self, "half_extents", h)
        object.__setattr__(self, "orientation", _unit_quaternion(self.orientation, "box orientation"))
        object.__setattr__(self, "rotation", quaternion_to_matrix(self.orientation))

    dim = 3


@dataclass(frozen=True, eq=False)
class Rectangle:
    """Solid oriented rectangle of a planar scene: center (2,), half_extents (2,) >= 0,
    angle (radians, counter-clockwise from the x axis to the local x axis)."""

    center: np.ndarray
    half_extents: np.ndarray
    angle: float = 0.0
    rotation: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector(self.center, 2, "rectangle center"))
        h = _vector(self.half_extents, 2, "rectangle half_extents")
        if np.any(h < 0.0):
            raise InvalidInputError(f"rectangle half_extents must be >= 0, got {h.tolist()}")
        object.__setattr__(self, "half_extents", h)
        angle = float(_vector(self.angle, 1, "rectangle angle")[0])
        object.__setattr__(self, "angle", angle)
        c, s = np.cos(angle), np.sin(angle)
        object.__setattr__(self, "rotation", np.array([[c, -s], [s, c]]))

    dim = 2


@dataclass(frozen=True, eq=False)
class Cylinder:
    """Solid cylinder: center (3,), radius >= 0, length >= 0 (full height along the local
    z axis, from -length/2 to +length/2), orientation quaternion [x, y, z, w]."""

    center: np.ndarray
    radius: float
    length: float
    orientation: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    rotation: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector(self.center, 3, "cylinder center"))
        object.__setattr__(self, "radius", _size(self.radius, "cylinder radius"))
        object.__setattr__(self, "length", _size(self.length, "cylinder length"))
        object.__setattr__(self, "orientation", _unit_quaternion(self.orientation, "cylinder orientation"))
        object.__setattr__(self, "rotation", quaternion_to_matrix(self.orientation))

    dim = 3


@dataclass(frozen=True, eq=False)
class Capsule:
    """Solid capsule: the points within ``radius`` of the core segment of ``length`` along
    the local z axis (from -length/2 to +length/2 about center), orientation [x, y, z, w]."""

    center: np.ndarray
    radius: float
    length: float
    orientation: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    rotation: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector(self.center, 3, "capsule center"))
        object.__setattr__(self, "radius", _size(self.radius, "capsule radius"))
        object.__setattr__(self, "length", _size(self.length, "capsule length"))
        object.__setattr__(self, "orientation", _unit_quaternion(self.orientation, "capsule orientation"))
        object.__setattr__(self, "rotation", quaternion_to_matrix(self.orientation))

    @property
    def endpoints(self) -> tuple[np.ndarray, np.ndarray]:
        """The core segment's ends ``center -/+ (length/2) * local z axis``."""
        half = 0.5 * self.length * self.rotation[:, 2]
        return self.center - half, self.center + half

    dim = 3


Shape = Sphere | Box | Cylinder | Capsule | Circle | Rectangle


def bounding_radius(shape: Shape) -> float:
    """Radius of the smallest ball about ``shape.center`` that contains the shape:
    r (sphere, circle), |half_extents| (box, rectangle), sqrt(r^2 + (length/2)^2)
    (cylinder), r + length/2 (capsule)."""
    if isinstance(shape, Sphere | Circle):
        return shape.radius
    if isinstance(shape, Box | Rectangle):
        return float(np.linalg.norm(shape.half_extents))
    if isinstance(shape, Cylinder):
        return float(np.hypot(shape.radius, 0.5 * shape.length))
    return shape.radius + 0.5 * shape.length


def aabb(shape: Shape) -> tuple[np.ndarray, np.ndarray]:
    """Exact axis-aligned bounding box ``(lo, hi)`` of the shape, each (dim,).

    Box / rectangle: half-widths ``|R| h`` (entrywise absolute rotation times half
    extents).  Cylinder with unit axis u, half length hl, radius r: along world axis i
    the extent is ``hl |u_i| + r sqrt(1 - u_i^2)`` (the disc of radius r orthogonal to u
    reaches ``r sqrt(1 - u_i^2)`` along e_i).  Capsule: ``hl |u_i| + r``.
    """
    if isinstance(shape, Sphere | Circle):
        half = np.full(shape.dim, shape.radius)
    elif isinstance(shape, Box | Rectangle):
        half = np.abs(shape.rotation) @ shape.half_extents
    elif isinstance(shape, Cylinder):
        u = shape.rotation[:, 2]
        half = 0.5 * shape.length * np.abs(u) + shape.radius * np.sqrt(np.clip(1.0 - u * u, 0.0, 1.0))
    else:
        u = shape.rotation[:, 2]
        half = 0.5 * shape.length * np.abs(u) + shape.radius
    return shape.center - half, shape.center + half


# --------------------------------------------------------------------------- the shape registry
def _ring(n: int = 33) -> np.ndarray:
    """A closed unit circle in the local xy plane (n, 3), first point repeated last."""
    t = np.linspace(0.0, 2.0 * np.pi, n)
    return np.stack([np.cos(t), np.sin(t), 0.0 * t], axis=1)


def _sphere_outline(s: Sphere) -> list[np.ndarray]:
    """Three great circles, in the planes xy, xz and yz."""
    ring = _ring()
    return [s.center + s.radius * ring[:, perm] for perm in ([0, 1, 2], [0, 2, 1], [2, 0, 1])]


def _box_outline(s: Box) -> list[np.ndarray]:
    """The 12 edges between the 8 corners ``c + R (+-h_x, +-h_y, +-h_z)``."""
    h, lines = s.half_extents, []
    for axis in range(3):
        others = [i for i in range(3) if i != axis]
        for sa in (-1, 1):
            for sb in (-1, 1):
                a, b = np.zeros(3), np.zeros(3)
                a[axis], b[axis] = -h[axis], h[axis]
                a[others[0]] = b[others[0]] = sa * h[others[0]]
                a[others[1]] = b[others[1]] = sb * h[others[1]]
                lines.append(s.center + np.stack([a, b]) @ s.rotation.T)
    return lines


def _axial_outline(s: Cylinder | Capsule) -> list[np.ndarray]:
    """The end rings at local z = -+length/2 and 8 lines along the axis (a capsule's run over
    both hemispherical caps)."""
    r, half, R = s.radius, 0.5 * s.length, s.rotation
    ring = _ring()
    lines = [s.center + (r * ring + [0.0, 0.0, z]) @ R.T for z in (-half, half)]
    for a in np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False):
        p = r * np.array([np.cos(a), np.sin(a), 0.0])
        if isinstance(s, Capsule):  # a meridian over both hemispheres and the side
            u = np.linspace(0.0, np.pi / 2, 9)
            top = np.stack([p[0] * np.cos(u), p[1] * np.cos(u), half + r * np.sin(u)], axis=1)
            lines.append(s.center + np.concatenate([top[::-1] * [1, 1, -1], top]) @ R.T)
        else:
            lines.append(s.center + np.stack([p + [0.0, 0.0, -half], p + [0.0, 0.0, half]]) @ R.T)
    return lines


def _circle_outline(s: Circle) -> list[np.ndarray]:
    """The boundary circle, closed (65 points)."""
    return [s.center + s.radius * _ring(65)[:, :2]]


def _rectangle_outline(s: Rectangle) -> list[np.ndarray]:
    """The boundary, closed: the corners ``c + R (+-h_x, +-h_y)`` counter-clockwise."""
    corners = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0]]) * s.half_extents
    return [s.center + corners @ s.rotation.T]


def _lift(c: np.ndarray) -> np.ndarray:
    """A planar point (2,) in the plane z = 0 (3,)."""
    return np.concatenate([c, [0.0]])


def _wxyz(q: np.ndarray) -> list[float]:
    x, y, z, w = q
    return [w, x, y, z]


#: the shape as a 3-D solid primitive ``(type, center (3,), quaternion [w, x, y, z] or None,
#: sizes)`` of MuJoCo's geoms (sphere: radius; box: half extents; cylinder / capsule: radius, half
#: length), a planar shape as its prism about the plane z = 0 (a size None: the prism's half height)
Solid = tuple[str, np.ndarray, "list[float] | None", "list[float | None]"]


def _solid_circle(s: Circle) -> Solid:
    return "cylinder", _lift(s.center), None, [s.radius, None]


def _solid_rectangle(s: Rectangle) -> Solid:
    return "box", _lift(s.center), [np.cos(s.angle / 2), 0.0, 0.0, np.sin(s.angle / 2)], [*s.half_extents, None]


def _solid_sphere(s: Sphere) -> Solid:
    return "sphere", s.center, None, [s.radius]


def _solid_box(s: Box) -> Solid:
    return "box", s.center, _wxyz(s.orientation), list(s.half_extents)


def _solid_axial(s: Cylinder | Capsule) -> Solid:
    return ("capsule" if isinstance(s, Capsule) else "cylinder"), s.center, _wxyz(s.orientation), [s.radius, 0.5 * s.length]


#: kind codes of the compiled scene loop (native/collision.c): a core segment with a radius
#: (exact), an oriented box, a cylinder (both by the sampled convex bound)
NATIVE_ROUND, NATIVE_BOX, NATIVE_CYLINDER = 0, 1, 2
_IDENTITY_QUATERNION = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True, eq=False)
class ShapeKind:
    """Everything the rest of ftplan needs to know about one shape class, declared once.

    cls: the shape class; name: its obstacle ``type`` in plain dicts and in the HTTP API (a 2-D
    and a 3-D kind may share one, e.g. ``"box"``: the workspace dimension picks the kind);
    dim: its workspace dimension; fields: its plain-dict fields besides ``type`` (attribute
    names, in order); defaults: values of fields left out or None; refuse: fields the dict must
    not set, with the message saying why; group: its distance model in :class:`Scene`
    (``"round"``: a core segment and a radius, exact; ``"box"`` / ``"cylinder"``: exact point
    distances sampled along the segment, a certified bound); native: the kind code of the compiled
    scene loop (None: the numpy path only, e.g. the 2-D kinds); disc: a disc / ball, part of a
    scene's vectorised round view (:meth:`Scene.round_view`); outline: its drawing, polylines
    (k, dim) (a 2-D kind's closed boundaries, a 3-D kind's wireframe) for the figures; solid: its
    3-D solid primitive (:data:`Solid`) for the simulation's MuJoCo scene.
    """

    cls: type
    name: str
    dim: int
    fields: tuple[str, ...]
    group: str
    native: int | None
    outline: Callable[[Any], list[np.ndarray]]
    solid: Callable[[Any], Solid]
    disc: bool = False
    defaults: Mapping[str, Any] = field(default_factory=dict)
    refuse: Mapping[str, str] = field(default_factory=dict)

    def to_dict(self, shape: Shape) -> dict[str, Any]:
        """The shape as a plain dict ``{"type": name, field: value, ...}`` (lists and floats)."""
        out: dict[str, Any] = {"type": self.name}
        for f in self.fields:
            v = getattr(shape, f)
            out[f] = v.tolist() if isinstance(v, np.ndarray) else float(v)
        return out

    def from_dict(self, data: Mapping[str, Any]) -> Shape:
        """The shape of a plain dict (:meth:`to_dict`'s form; fields set to None count as left out).
        InvalidInputError when a field is missing, refused, unknown or invalid."""
        for f, why in self.refuse.items():
            if data.get(f) is not None:
                raise InvalidInputError(why)
        unknown = sorted(k for k, v in data.items() if k != "type" and k not in self.fields and k not in self.refuse and v is not None)
        if unknown:
            raise InvalidInputError(f"a {self.dim}-D {self.name} has no field {', '.join(map(repr, unknown))}")
        args = {}
        for f in self.fields:
            v = data.get(f)
            if v is None:
                if f not in self.defaults:
                    raise InvalidInputError(f"a {self.dim}-D {self.name} needs {f!r}")
                v = self.defaults[f]
            args[f] = v
        return self.cls(**args)


#: every shape class, in the order of :class:`Scene`'s groups (the round ones first)
SHAPE_KINDS: tuple[ShapeKind, ...] = (
    ShapeKind(Circle, "circle", 2, ("center", "radius"), "round", None, _circle_outline, _solid_circle, disc=True),
    ShapeKind(Sphere, "sphere", 3, ("center", "radius"), "round", NATIVE_ROUND, _sphere_outline, _solid_sphere, disc=True),
    ShapeKind(Capsule, "capsule", 3, ("center", "radius", "length", "orientation"), "round", NATIVE_ROUND, _axial_outline, _solid_axial,
              defaults={"orientation": _IDENTITY_QUATERNION}),
    ShapeKind(Rectangle, "box", 2, ("center", "half_extents", "angle"), "box", None, _rectangle_outline, _solid_rectangle,
              defaults={"angle": 0.0},
              refuse={"orientation": "a 2-D box is turned by 'angle' (radians), not by an orientation quaternion"}),
    ShapeKind(Box, "box", 3, ("center", "half_extents", "orientation"), "box", NATIVE_BOX, _box_outline, _solid_box,
              defaults={"orientation": _IDENTITY_QUATERNION},
              refuse={"angle": "a 3-D box is turned by 'orientation' ([x, y, z, w]), not by an angle"}),
    ShapeKind(Cylinder, "cylinder", 3, ("center", "radius", "length", "orientation"), "cylinder", NATIVE_CYLINDER, _axial_outline, _solid_axial,
              defaults={"orientation": _IDENTITY_QUATERNION}),
)
_BY_CLASS: dict[type, ShapeKind] = {k.cls: k for k in SHAPE_KINDS}
#: the distance models of :class:`Scene`, in the order its groups are built and searched
_GROUP_ORDER = ("round", "box", "cylinder")


def shape_kind(shape: Any) -> ShapeKind:
    """The registry entry of a shape (or shape class); InvalidInputError for anything else."""
    cls = shape if isinstance(shape, type) else type(shape)
    for c in cls.__mro__:
        if c in _BY_CLASS:
            return _BY_CLASS[c]
    raise InvalidInputError(f"not a shape: {cls.__name__}")


def shape_to_dict(shape: Shape) -> dict[str, Any]:
    """The shape as a plain dict (:meth:`ShapeKind.to_dict`)."""
    return shape_kind(shape).to_dict(shape)


def shape_from_dict(data: Mapping[str, Any], dim: int) -> Shape:
    """The shape of a plain dict ``{"type": ..., ...}`` in a ``dim``-D workspace (the kind of that
    name and dimension, :meth:`ShapeKind.from_dict`); InvalidInputError names what is wrong."""
    name = data.get("type")
    kinds = [k for k in SHAPE_KINDS if k.name == name]
    if not kinds:
        raise InvalidInputError(f"unknown obstacle type {name!r} (known: {', '.join(sorted({k.name for k in SHAPE_KINDS}))})")
    for k in kinds:
        if k.dim == dim:
            try:
                return k.from_dict(data)
            except InvalidInputError as exc:  # say which workspace the sizes are for
                raise InvalidInputError(f"{exc.message} (for the robot's {dim}-D workspace)") from None
    names = list(dict.fromkeys(f"{k.name}s" for k in SHAPE_KINDS if k.dim == dim))
    use = names[0] if len(names) < 2 else f"{', '.join(names[:-1])} and {names[-1]}"
    raise InvalidInputError(f"{name}s are {kinds[0].dim}-D obstacles; the robot's workspace is {dim}-D (use {use})")


def shape_outline(shape: Shape) -> list[np.ndarray]:
    """The shape's drawing (:attr:`ShapeKind.outline`): polylines (k, dim)."""
    return shape_kind(shape).outline(shape)


# --------------------------------------------------------------------------- kernels
def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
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


def _norm(v: np.ndarray) -> np.ndarray:
    """Euclidean norms over the last axis (:func:`_dot`)."""
    return np.sqrt(_dot(v, v))


def _point_segment(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Exact distance from points x to segments [a, b] (broadcast over ``...``, last axis d):
    ``|x - a - t* (b - a)|`` with ``t* = clip(<x - a, b - a> / |b - a|^2, 0, 1)`` (t* = 0
    for a point segment), the minimiser of a convex quadratic in t over [0, 1]."""
    ab = b - a
    ab2 = _dot(ab, ab)
    safe = np.where(ab2 > 0.0, ab2, 1.0)
    t = np.where(ab2 > 0.0, np.clip(_dot(x - a, ab) / safe, 0.0, 1.0), 0.0)
    diff = x - a - t[..., None] * ab
    return np.sqrt(_dot(diff, diff))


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
    a, b, c, e, f = _dot(d1, d1), _dot(d1, d2), _dot(d1, r), _dot(d2, d2), _dot(d2, r)
    det = a * e - b * b
    ok = det > 1e-14 * a * e
    safe = np.where(ok, det, 1.0)
    s = np.clip((b * f - c * e) / safe, 0.0, 1.0)
    t = np.clip((a * f - b * c) / safe, 0.0, 1.0)
    best = np.where(ok, _norm(r + s[..., None] * d1 - t[..., None] * d2), np.inf)
    # the four edges: p0 and p1 against [q0, q1], q0 and q1 against [p0, p1] (q0 - p0 = -r and
    # <q0 - p0, d1> = -c exactly, and the sign of a difference does not change its length)
    e_ok, a_ok = e > 0.0, a > 0.0
    e_safe, a_safe = np.where(e_ok, e, 1.0), np.where(a_ok, a, 1.0)
    u = np.where(e_ok, np.clip(f / e_safe, 0.0, 1.0), 0.0)
    np.minimum(best, _norm(r - u[..., None] * d2), out=best)
    x = p1 - q0
    u = np.where(e_ok, np.clip(_dot(x, d2) / e_safe, 0.0, 1.0), 0.0)
    np.minimum(best, _norm(x - u[..., None] * d2), out=best)
    u = np.where(a_ok, np.clip(-c / a_safe, 0.0, 1.0), 0.0)
    np.minimum(best, _norm(r + u[..., None] * d1), out=best)
    x = q1 - p0
    u = np.where(a_ok, np.clip(_dot(x, d1) / a_safe, 0.0, 1.0), 0.0)
    np.minimum(best, _norm(x - u[..., None] * d1), out=best)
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
    return np.sqrt(_dot(e, e))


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
    lip = np.sqrt(_dot(ab, ab))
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
class _RoundGroup:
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


class _ConvexGroup:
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


def _group(group: str, shapes: Sequence[Shape], index: Sequence[int], d: int) -> _RoundGroup | _ConvexGroup:
    """The arrays of one distance model (:attr:`ShapeKind.group`) over the given members."""
    if group == "round":
        return _RoundGroup(shapes, index, d)  # type: ignore[arg-type]
    return _ConvexGroup(group, shapes, index, d)  # type: ignore[arg-type]


def _single_group(shape: Shape) -> _RoundGroup | _ConvexGroup:
    return _group(shape_kind(shape).group, [shape], [0], shape.dim)


def _rounds(rounds: int) -> int:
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
    if isinstance(group, _RoundGroup):
        dist = np.maximum(_point_segment(flat, group.p0[:, None, :], group.p1[:, None, :]) - group.radius[0], 0.0)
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
    rounds = _rounds(rounds)
    fa, fb = a.reshape(-1, shape.dim), b.reshape(-1, shape.dim)
    dist = _single_group(shape).refine(fa, fb, np.zeros(fa.shape[0], dtype=np.int64), rounds)
    return dist.reshape(a.shape[:-1])


# --------------------------------------------------------------------------- scene
class Scene:
    """A set of obstacles of mixed types, all of one dimension (3: spheres, boxes,
    cylinders, capsules; 2: circles, rectangles), grouped by type into arrays.

    shapes: the obstacles in order; names: one label per shape (e.g. the MoveIt object
    id it came from; default ``"<type><index>"``); dim: needed only for an empty scene;
    frame: the frame the poses are given in (informative).
    """

    def __init__(self, shapes: Iterable[Shape] = (), names: Sequence[str] | None = None, dim: int | None = None, frame: str = "") -> None:
        self.shapes: tuple[Shape, ...] = tuple(shapes)
        kinds = []
        for i, s in enumerate(self.shapes):
            try:
                kinds.append(shape_kind(s))
            except InvalidInputError:
                raise InvalidInputError(f"scene entry {i} is not a shape: {type(s).__name__}") from None
        self.kinds: tuple[ShapeKind, ...] = tuple(kinds)
        dims = {s.dim for s in self.shapes}
        if len(dims) > 1:
            raise InvalidInputError("a scene holds either 3-D shapes or 2-D shapes, not both")
        if dims:
            found = dims.pop()
            if dim is not None and int(dim) != found:
                raise InvalidInputError(f"scene dim {dim} does not match its {found}-D shapes")
            dim = found
        if dim not in (2, 3):
            raise InvalidInputError(f"scene dim must be 2 or 3, got {dim!r}")
        self.dim: int = int(dim)
        if names is None:
            names = [f"{type(s).__name__.lower()}{i}" for i, s in enumerate(self.shapes)]
        self.names: tuple[str, ...] = tuple(str(n) for n in names)
        if len(self.names) != len(self.shapes):
            raise InvalidInputError(f"names must have {len(self.shapes)} entries, got {len(self.names)}")
        self.frame = str(frame)
        self._groups: list[_RoundGroup | _ConvexGroup] = []
        for group in _GROUP_ORDER:
            members = [i for i, k in enumerate(self.kinds) if k.group == group]
            if members:
                self._groups.append(_group(group, [self.shapes[i] for i in members], members, self.dim))

    def __len__(self) -> int:
        return len(self.shapes)

    def round_view(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The scene as vectorised discs / balls ``(centers (P, dim), radii (P,))`` when every shape
        is one (:attr:`ShapeKind.disc`; an empty scene too), else None: the fast signed clearance of
        :func:`ftplan.solver.geometry.arm.clearance` and the planar planner's kernels run on it.
        Computed once."""
        if "_round" not in self.__dict__:
            view = None
            if all(k.disc for k in self.kinds):
                centers = np.array([s.center for s in self.shapes], dtype=np.float64).reshape(-1, self.dim)
                view = centers, np.array([s.radius for s in self.shapes], dtype=np.float64)  # type: ignore[union-attr]
            self._round = view
        return self._round

    def as_discs(self) -> Obstacles | None:
        """This scene's discs / balls as :class:`Obstacles` (labels ``obstacle<k>``), or None when
        some shape is not one (:meth:`round_view`).  Computed once."""
        if "_discs" not in self.__dict__:
            view = self.round_view()
            self._discs = None if view is None else Obstacles(*view)
        return self._discs

    def subset(self, index: Sequence[int]) -> Scene:
        """The scene of the shapes ``index`` (with their names), in that order."""
        return Scene([self.shapes[i] for i in index], [self.names[i] for i in index], dim=self.dim, frame=self.frame)

    def bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Axis-aligned box ``(lo, hi)`` around every shape (:func:`aabb`), None if empty."""
        if not self.shapes:
            return None
        boxes = [aabb(s) for s in self.shapes]
        return np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)

    def distance_lower_bound(self, segments_a, segments_b, radii=None, rounds: int = DEFAULT_ROUNDS, skip=None) -> np.ndarray:
        """Lower bound (K,) of the clearance of K arm models among the obstacles.

        segments_a, segments_b: (K, L, dim) core-segment ends of L capsule elements per
            configuration (a sphere element has a == b); radii: None (0), a scalar or (L,)
            element radii rho_l >= 0; skip: optional (L, P) bool, True where element l may
            touch obstacle p (an allowed collision) so the pair is left out.
        Returns ``min_{l, p} (lower bound of dist(segment_l, shape_p)) - rho_l``; ``+inf``
        without obstacles or elements.  The true clearance ``min dist(capsule_l, shape_p)``
        equals ``min dist(segment_l, shape_p) - rho_l`` where positive, so a positive result
        proves the configuration free.  Distances are between solid sets, so a touching or
        penetrating pair gives ``-rho_l`` (not a signed depth as in ``geometry.clearance``).
        Exact for sphere / capsule / circle obstacles; for the others at most
        ``max_l |b_l - a_l| / (16 * 4**rounds)`` low.

        Cheap rejection, without changing the result: each shape holds the ball of radius
        r_in about its centre c and lies in the ball of radius R about c, so with
        ``e = dist(segment, c)`` the pair's clearance is at most ``max(e - r_in, 0) - rho``
        and at least ``max(e - R, 0) - rho``.  Let U be the smallest such upper bound of a
        configuration.  The pair attaining U has a cheap bound <= U, so it is refined and
        its result is <= its clearance <= U; a pair whose cheap bound is > U can therefore
        not hold the minimum, and only pairs with cheap bound <= U are refined (exactly for
        spheres, capsules, circles, by sampling for the others).  Memory is chunked over
        configurations and obstacles (temporaries of at most ~5e5 float64 each).

        Compiled path (:func:`~ftplan.solver.native.collision.scene_lower_bound`, 3-D scenes): the
        same bound by the same method, equal to rounding (module docstring, "Two paths"), with one
        more rejection that cannot change the minimum of its own values: a candidate's value
        ``max(lb, cheap) - rho`` is at least its key ``max(cheap - rho, aabb_gap - rho - slack)``
        (``lb`` is at most ``tol`` below the distance, the gap is at most the distance), so the
        candidate of smallest key is refined first and a candidate whose key exceeds the smallest
        value found so far is left out: the pair attaining the minimum is always refined.
        """
        a, b, rho, rounds, allow = self._checked_segments(segments_a, segments_b, radii, rounds, skip)
        K, L, d = a.shape
        P = len(self)
        out = np.full(K, np.inf)
        if K == 0 or L == 0 or P == 0:
            return out
        tables = self._native_tables()
        if tables is not None:  # the compiled loop of the same operations (collision_kernel)
            got = scene_lower_bound(a, b, rho, tables, allow[:, tables["order"]], rounds)
            if got is not None:
                return got
        kc = int(max(1, min(K, _CHUNK_ELEMS // (L * P))))
        pc = int(max(1, _CHUNK_ELEMS // (kc * L * d)))
        for k0 in range(0, K, kc):
            A, B = a[k0 : k0 + kc, :, None, :], b[k0 : k0 + kc, :, None, :]
            upper, centre_dist = self._cheap_upper_bound(A, B, rho, allow, pc)
            out[k0 : k0 + kc] = self._refined_lower_bound(A, B, rho, allow, rounds, upper, centre_dist)
        return out

    def _checked_segments(
        self, segments_a, segments_b, radii, rounds: int, skip
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, np.ndarray]:
        """Check :meth:`distance_lower_bound`'s arguments: the segment ends (K, L, dim), the element
        radii (L,), the rounds, and the allowed pairs (L, P) (all False without ``skip``)."""
        a = np.asarray(segments_a, dtype=np.float64)
        b = np.asarray(segments_b, dtype=np.float64)
        if a.ndim != 3 or a.shape != b.shape or a.shape[2] != self.dim:
            raise InvalidInputError(f"segments_a and segments_b must both have shape (K, L, {self.dim}), got {a.shape} and {b.shape}")
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise InvalidInputError("segment ends must be finite")
        L = a.shape[1]
        rho = self._radii(radii, L)
        rounds = _rounds(rounds)
        P = len(self)
        allow = np.zeros((L, P), dtype=bool)
        if skip is not None:
            allow = np.asarray(skip, dtype=bool)
            if allow.shape != (L, P):
                raise InvalidInputError(f"skip must have shape ({L}, {P}), got {allow.shape}")
        return a, b, rho, rounds, allow

    def _cheap_upper_bound(
        self, A: np.ndarray, B: np.ndarray, rho: np.ndarray, allow: np.ndarray, pc: int
    ) -> tuple[np.ndarray, list[np.ndarray]]:
        """Per configuration of the chunk (``A``, ``B``: (k, L, 1, dim)), the smallest cheap upper bound
        ``max(dist(segment, c) - r_in, 0) - rho`` of the pairs' clearances (allowed pairs left out), and
        per group the centre distances (k, L, P_g), obstacles ``pc`` at a time."""
        upper = np.full(A.shape[0], np.inf)
        centre_dist = []
        for g in self._groups:
            dc = np.concatenate([_point_segment(g.center[None, None, p0 : p0 + pc], A, B) for p0 in range(0, len(g.index), pc)], axis=2)
            up = np.maximum(dc - g.inner[None, None, :], 0.0) - rho[None, :, None]
            up[:, allow[:, g.index]] = np.inf
            np.minimum(upper, up.min(axis=(1, 2)), out=upper)
            centre_dist.append(dc)
        return upper, centre_dist

    def _refined_lower_bound(
        self,
        A: np.ndarray,
        B: np.ndarray,
        rho: np.ndarray,
        allow: np.ndarray,
        rounds: int,
        upper: np.ndarray,
        centre_dist: list[np.ndarray],
    ) -> np.ndarray:
        """Per configuration of the chunk, the lower bound of its clearance: the minimum over the pairs
        whose cheap lower bound ``max(dist(segment, c) - R, 0) - rho`` is at most ``upper`` of
        ``max(refined bound, cheap bound) - rho``, refined in blocks of rows."""
        rows_per_block = max(1, _CHUNK_ELEMS // (SEGMENT_SAMPLES * A.shape[3]))
        best = np.full(A.shape[0], np.inf)
        for g, dc in zip(self._groups, centre_dist):
            cheap = np.maximum(dc - g.bound[None, None, :], 0.0)
            cand = cheap - rho[None, :, None] <= upper[:, None, None]
            cand[:, allow[:, g.index]] = False
            if isinstance(g, _ConvexGroup):
                cand &= self._aabb_keep(g, A[:, :, 0], B[:, :, 0], rho, upper, rounds)
            ki, li, pi = np.nonzero(cand)
            for r0 in range(0, ki.shape[0], rows_per_block):
                r = slice(r0, r0 + rows_per_block)
                lb = g.refine(A[ki[r], li[r], 0], B[ki[r], li[r], 0], pi[r], rounds)
                val = np.maximum(lb, cheap[ki[r], li[r], pi[r]]) - rho[li[r]]
                np.minimum.at(best, ki[r], val)
        return best

    def _native_tables(self) -> dict[str, np.ndarray] | None:
        """The shapes as the arrays of :func:`~ftplan.solver.native.collision.scene_lower_bound`, in
        group order (``order``: their scene indices; ``rot`` (P, 3, 3) the rotations, zero for the
        round shapes), or None when the compiled loop does not apply: a 2-D or empty scene."""
        if "_tables" not in self.__dict__:
            self._tables = self._build_tables()
        return self._tables

    def _build_tables(self) -> dict[str, np.ndarray] | None:
        if self.dim != 3 or not self.shapes or any(k.native is None for k in self.kinds):
            return None
        rows: list[tuple] = []
        for g in self._groups:
            for m, idx in enumerate(g.index):
                code = self.kinds[idx].native
                if isinstance(g, _RoundGroup):
                    rows.append((code, idx, g.center[m], g.inner[m], g.bound[m], np.zeros(3), np.zeros(3), g.p0[m], g.p1[m],
                                 [g.radius[m], 0.0, 0.0], np.zeros((3, 3))))
                    continue
                size = g.half[m] if g.kind == "box" else [g.radius[m], g.half_length[m], 0.0]
                rows.append((code, idx, g.center[m], g.inner[m], g.bound[m], g.lo[m], g.hi[m],
                             np.zeros(3), np.zeros(3), size, g.rotation[m]))
        cols = ("kind", "order", "center", "inner", "bound", "lo", "hi", "p0", "p1", "size", "rot")
        types = (np.int32, np.int64) + (np.float64,) * 9
        return {c: np.ascontiguousarray(np.array([r[n] for r in rows], dtype=t)) for n, (c, t) in enumerate(zip(cols, types))}

    @staticmethod
    def _aabb_keep(g: _ConvexGroup, A: np.ndarray, B: np.ndarray, rho: np.ndarray, upper: np.ndarray, rounds: int) -> np.ndarray:
        """(k, L, P) bool: the pairs of segments [A, B] (k, L, d) and members of g that can still
        hold a configuration's minimum.  The distance between the segment's and the shape's
        axis-aligned boxes is a lower bound of their distance; sampling refines a pair to at most
        ``tol = |B - A| / (16 * 4**rounds)`` below its distance.  A pair with
        ``aabb_gap - rho - tol > upper`` therefore refines to more than ``upper``, which the pair
        attaining ``upper`` does not exceed: leaving it out does not change the minimum (the bound
        is widened by ``2 tol + 1e-9 (1 + |upper|)`` against rounding)."""
        slo, shi = np.minimum(A, B)[:, :, None, :], np.maximum(A, B)[:, :, None, :]
        gap = np.maximum(np.maximum(g.lo[None, None] - shi, slo - g.hi[None, None]), 0.0)
        lb = np.sqrt(_dot(gap, gap))  # (k, L, P)
        tol = _norm(B - A) / (16.0 * 4.0**rounds)  # (k, L)
        slack = 2.0 * tol[:, :, None] + 1e-9 * (1.0 + np.abs(upper)[:, None, None])
        return lb - rho[None, :, None] - slack <= upper[:, None, None]

    @staticmethod
    def _radii(radii, L: int) -> np.ndarray:
        if radii is None:
            return np.zeros(L)
        r = np.asarray(radii, dtype=np.float64)
        r = np.full(L, float(r)) if r.ndim == 0 else r.reshape(-1)
        if r.shape[0] != L or not np.all(np.isfinite(r)) or np.any(r < 0.0):
            raise InvalidInputError(f"radii must be a scalar or {L} finite values >= 0")
        return r


class Obstacles(Scene):
    """Round obstacles given as arrays: discs (d = 2) or balls (d = 3), a :class:`Scene` of
    :class:`Circle` / :class:`Sphere` shapes labelled ``obstacle<k>`` (``names`` to choose).

    centers: (P, d) obstacle centers; radii: (P,) radii >= 0 (workspace units).  ``centers`` and
    ``radii`` are these arrays as float64 (the scene's :meth:`round_view`).  A convenience
    constructor kept for the array-minded callers (the planar planner, the study, the examples):
    everything that takes obstacles takes any :class:`Scene`, and asks it for its round view
    rather than for its type.
    """

    def __init__(self, centers, radii, names: Sequence[str] | None = None) -> None:
        centers = np.asarray(centers, dtype=np.float64)
        radii = np.asarray(radii, dtype=np.float64).reshape(-1)
        if centers.ndim != 2:
            raise InvalidShapeError(f"centers must have shape (P, d), got {centers.shape}", "centers", "(P, d)", list(centers.shape))
        if radii.shape[0] != centers.shape[0]:
            raise InvalidShapeError(
                f"radii must have shape ({centers.shape[0]},), got {radii.shape}", "radii", [centers.shape[0]], list(radii.shape)
            )
        d = int(centers.shape[1])
        if d not in (2, 3):
            raise InvalidShapeError(f"centers must be 2-D or 3-D points, got {d} coordinates", "centers", "(P, 2 or 3)", list(centers.shape))
        cls: type[Circle] | type[Sphere] = Circle if d == 2 else Sphere
        what = cls.__name__.lower()
        if not np.all(np.isfinite(centers)):
            raise InvalidInputError(f"{what} centers must be finite")
        if not np.all(np.isfinite(radii)) or np.any(radii < 0.0):
            raise InvalidInputError(f"{what} radii must be finite and >= 0")
        shapes: list[Shape] = []
        for c, r in zip(centers, radii):  # validated above, as a whole: each shape as its constructor would make it
            shape = cls.__new__(cls)
            object.__setattr__(shape, "center", c)
            object.__setattr__(shape, "radius", float(r))
            shapes.append(shape)
        super().__init__(shapes, [f"obstacle{k}" for k in range(len(radii))] if names is None else names, dim=d)
        self._round = self._arrays = centers, radii
        self._discs = self

    @classmethod
    def empty(cls, d: int) -> Obstacles:
        """No obstacles in a d-dimensional workspace."""
        return cls(np.zeros((0, int(d))), np.zeros(0))

    @property
    def centers(self) -> np.ndarray:
        """(P, d) float64 obstacle centers."""
        return self._arrays[0]

    @property
    def radii(self) -> np.ndarray:
        """(P,) float64 obstacle radii."""
        return self._arrays[1]


def as_scene(obstacles: Scene | Iterable[Shape] | None, dim: int) -> Scene:
    """The obstacles of a plan as a scene: a :class:`Scene` (e.g. :class:`Obstacles`) as it is, a
    list of shapes as their scene, None or an empty list as no obstacles in ``dim`` dimensions."""
    if obstacles is None:
        return Obstacles.empty(dim)
    if isinstance(obstacles, Scene):
        return obstacles
    if isinstance(obstacles, str | bytes) or not isinstance(obstacles, Iterable):
        raise InvalidInputError(f"obstacles must be a Scene (e.g. Obstacles), a list of shapes or None, got {type(obstacles).__name__}")
    shapes = list(obstacles)  # a list of shapes: their scene ([] or () for none)
    return Scene(shapes, dim=dim) if shapes else Obstacles.empty(dim)
