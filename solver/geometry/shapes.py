"""Collision shapes of real scenes and the shape registry.

Conventions
-----------
* Lengths are in the workspace length unit of the caller (metres for scenes read from
  MoveIt); angles in radians; quaternions are ``[x, y, z, w]`` (the order of
  geometry_msgs/Quaternion), normalised on construction.
* Shapes are *solid* sets (their distances: :mod:`ftplan.solver.geometry.distances`); a scene of
  them is a :class:`~ftplan.solver.geometry.obstacles.Scene`.

One registry
------------
Each shape class is declared once in :data:`SHAPE_KINDS` (:class:`ShapeKind`): its obstacle
``type`` name and dimension, its plain-dict fields (the HTTP schema's, :func:`shape_to_dict` /
:func:`shape_from_dict`), its distance model in the scene (``group``, a name of
:data:`ftplan.solver.geometry.distances.GROUP_ORDER`), its kind code in the compiled loop
(``native``; None runs the numpy path), its drawing (``outline``, for the figures) and its solid
primitive (``solid``, for the simulation's MuJoCo scene).  Adding a shape: its class and its
record in this module and, for a new distance model, its group in
:mod:`ftplan.solver.geometry.distances` (the group class, its case in ``distance_group`` and its
name in ``GROUP_ORDER``); its schema class in the obstacle union of ``service/schemas/common.py``;
its tests (tests/solver/geometry/test_shape_registry.py fails until the new kind has a sampler and
a membership test); and, to draw it in the browser's 3-D viewer, a case in
``service/static/scene3d.js`` (the one other place; without it the viewer skips the shape).  A
compiled distance (``native/collision.c``) is optional.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ftplan.solver.errors import InvalidInputError

__all__ = [
    "Sphere",
    "Box",
    "Cylinder",
    "Capsule",
    "Circle",
    "Rectangle",
    "Shape",
    "ShapeKind",
    "SHAPE_KINDS",
    "shape_kind",
    "shape_to_dict",
    "shape_from_dict",
    "shape_outline",
    "quaternion_to_matrix",
    "bounding_radius",
    "aabb",
]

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
    not set, with the message saying why; group: its distance model in a
    :class:`~ftplan.solver.geometry.obstacles.Scene` (``"round"``: a core segment and a radius,
    exact; ``"box"`` / ``"cylinder"``: exact point distances sampled along the segment, a certified
    bound; :mod:`ftplan.solver.geometry.distances`); native: the kind code of the compiled scene loop
    (None: the numpy path only, e.g. the 2-D kinds); disc: a disc / ball, part of a scene's
    vectorised round view (:meth:`~ftplan.solver.geometry.obstacles.Scene.round_view`); outline:
    its drawing, polylines (k, dim) (a 2-D kind's closed boundaries, a 3-D kind's wireframe) for
    the figures; solid: its 3-D solid primitive (:data:`Solid`) for the simulation's MuJoCo scene.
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


#: every shape class, in the order of a scene's groups (the round ones first;
#: :data:`~ftplan.solver.geometry.distances.GROUP_ORDER`)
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
