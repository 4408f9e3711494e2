"""The obstacle model: a :class:`Scene` of shapes, its discs / balls :class:`Obstacles`, and
:func:`as_scene`.

One obstacle model
------------------
A :class:`Scene` is the obstacle model of every dimension; :class:`Obstacles` is the scene of
discs / balls built from ``(centers, radii)`` arrays.  Code that has a fast path for round
obstacles asks a scene for its vectorised :meth:`Scene.round_view` (None when some shape is not a
disc or ball), never for its type.  A scene groups its shapes by their distance model (the
registry's :attr:`~ftplan.solver.geometry.shapes.ShapeKind.group`, the groups of
:mod:`ftplan.solver.geometry.distances`) and bounds the clearance of arm models among them
(:meth:`Scene.distance_lower_bound`): by numpy, or by the compiled loop of the same method
(:func:`~ftplan.solver.native.collision.scene_lower_bound`, 3-D scenes; the two paths agree to
rounding, :mod:`ftplan.solver.geometry.distances`, "Two paths").
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from ftplan.solver.errors import InvalidInputError, InvalidShapeError
from ftplan.solver.geometry.distances import (
    DEFAULT_ROUNDS,
    GROUP_ORDER,
    SEGMENT_SAMPLES,
    ConvexGroup,
    RoundGroup,
    checked_rounds,
    distance_group,
    fixed_order_dot,
    fixed_order_norm,
    point_segment_distance,
)
from ftplan.solver.geometry.shapes import Circle, Shape, ShapeKind, Sphere, aabb, shape_kind
from ftplan.solver.native.collision import scene_lower_bound

__all__ = ["Scene", "Obstacles", "as_scene"]

# float64 elements of one temporary inside Scene.distance_lower_bound (~4 MB each)
_CHUNK_ELEMS = 500_000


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
        self._groups: list[RoundGroup | ConvexGroup] = []
        for group in GROUP_ORDER:
            members = [i for i, k in enumerate(self.kinds) if k.group == group]
            if members:
                self._groups.append(distance_group(group, [self.shapes[i] for i in members], members, self.dim))

    def __len__(self) -> int:
        return len(self.shapes)

    def round_view(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The scene as vectorised discs / balls ``(centers (P, dim), radii (P,))`` when every shape
        is one (:attr:`~ftplan.solver.geometry.shapes.ShapeKind.disc`; an empty scene too), else None: the fast signed clearance of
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
        """Axis-aligned box ``(lo, hi)`` around every shape (:func:`~ftplan.solver.geometry.shapes.aabb`), None if empty."""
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
        same bound by the same method, equal to rounding (:mod:`~ftplan.solver.geometry.distances`, "Two paths"), with one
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
        rounds = checked_rounds(rounds)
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
            dc = np.concatenate(
                [point_segment_distance(g.center[None, None, p0 : p0 + pc], A, B) for p0 in range(0, len(g.index), pc)], axis=2
            )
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
            if isinstance(g, ConvexGroup):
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
                if isinstance(g, RoundGroup):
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
    def _aabb_keep(g: ConvexGroup, A: np.ndarray, B: np.ndarray, rho: np.ndarray, upper: np.ndarray, rounds: int) -> np.ndarray:
        """(k, L, P) bool: the pairs of segments [A, B] (k, L, d) and members of g that can still
        hold a configuration's minimum.  The distance between the segment's and the shape's
        axis-aligned boxes is a lower bound of their distance; sampling refines a pair to at most
        ``tol = |B - A| / (16 * 4**rounds)`` below its distance.  A pair with
        ``aabb_gap - rho - tol > upper`` therefore refines to more than ``upper``, which the pair
        attaining ``upper`` does not exceed: leaving it out does not change the minimum (the bound
        is widened by ``2 tol + 1e-9 (1 + |upper|)`` against rounding)."""
        slo, shi = np.minimum(A, B)[:, :, None, :], np.maximum(A, B)[:, :, None, :]
        gap = np.maximum(np.maximum(g.lo[None, None] - shi, slo - g.hi[None, None]), 0.0)
        lb = np.sqrt(fixed_order_dot(gap, gap))  # (k, L, P)
        tol = fixed_order_norm(B - A) / (16.0 * 4.0**rounds)  # (k, L)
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
    :class:`~ftplan.solver.geometry.shapes.Circle` / :class:`~ftplan.solver.geometry.shapes.Sphere`
    shapes labelled ``obstacle<k>`` (``names`` to choose).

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
