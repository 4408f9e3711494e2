"""Helpers shared by the planners: the one clearance of every proof (:class:`Environment`), the
box lemma, polylines.

The box lemma: ``lever_arms[i]`` bounds the distance from joint i's axis to any distal arm point,
so a straight joint-space motion from a to b displaces no arm point by more than
``sum_i lever_arms[i] |b_i - a_i|``.  A box of configurations is therefore collision-free if one
configuration in it has clearance greater than ``sum_i lever_arms[i] W_i`` (``W`` the box widths).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence

import numpy as np

from ftplan.solver.deadline import check_deadline
from ftplan.solver.errors import InvalidInputError
from ftplan.solver.geometry.arm import MotionCheck, clearance, segment_clearance, segments_free_by
from ftplan.solver.geometry.distances import segment_segment_distance
from ftplan.solver.geometry.obstacles import Obstacles, Scene, as_scene
from ftplan.solver.geometry.planning_scene import AllowedPairs
from ftplan.solver.geometry.self_distance import min_pair_clearance
from ftplan.solver.geometry.shapes import Shape, shape_to_dict
from ftplan.solver.kinematics.model import joint_points, kinematics
from ftplan.solver.robots import Robot
from ftplan.solver.robots.base import CollisionModel

#: configurations per block of :meth:`Environment.channel_clearances` (bounds the (block, pairs) arrays)
CHANNEL_BLOCK = 256
#: configurations per block of a large clearance batch: the time budget (:mod:`ftplan.solver.deadline`)
#: is checked between blocks (a few tenths of a second each for a mesh arm's hundreds of pairs)
CLEARANCE_BLOCK = 4096
#: refinement rounds of the scene's box and cylinder distance bounds: at most |b - a| / (16 * 4**2)
#: below the true distance (``distances.segment_distance``), e.g. 1.2 mm for a 0.3 m link; a lower
#: bound keeps every proof sound and costs about 40 % less than the default four rounds
SCENE_ROUNDS = 2
#: most clearances an :class:`Environment` remembers (about 150 bytes each)
MEMO_ENTRIES = 100_000


def points_fn(robot: Robot) -> Callable[[np.ndarray], np.ndarray]:
    """Configurations (K, n) -> arm polyline points (K, P, d), for the sound motion checks."""
    return lambda th: joint_points(robot, th)


def link_radii(robot: Robot) -> np.ndarray | None:
    """Radius [length] per segment of :func:`ftplan.solver.kinematics.model.joint_points`'s polyline
    (None: lines): the robot's :meth:`~ftplan.solver.robots.base.Robot.segment_radii`."""
    return robot.segment_radii()


class Environment:
    """A robot's collision model among the obstacles of a plan: the clearance of every proof.

    ``obstacles``: a :class:`~ftplan.solver.geometry.obstacles.Scene` (or a list of shapes, or None):
    a scene whose shapes are all circles or spheres (its ``round_view()``; e.g.
    :class:`~ftplan.solver.geometry.obstacles.Obstacles`), none of them named by an allowed pair, is
    taken as discs / balls (:attr:`obstacles` is then its ``as_discs()``); ``allowed``: pairs of names (a link of
    :meth:`~ftplan.solver.robots.base.Robot.collision_model` and a scene object's name, or two
    links) that may touch, as read from a MoveIt allowed collision matrix.

    The clearance of a configuration theta [length] is

        c(theta) = min(c_obs(theta), c_self(theta)),

    ``c_obs`` the clearance of the model's capsules to the obstacles (discs / balls: signed,
    :func:`~ftplan.solver.geometry.arm.clearance`; scenes: the certified lower bound
    ``Scene.distance_lower_bound``) and ``c_self = min over the checked pairs (a, b) of
    dist(segment_a, segment_b) - r_a - r_b`` (exact, ``segment_segment_distance``).  Positive
    means free.  Both are 1-Lipschitz in the motion bound ``D = sum_i lever_i |dtheta_i|`` of a
    straight joint-space segment (``motion_bound``; ``lever_i`` bounds ``|dx/dtheta_i|``, the distance
    from joint i's axis, for every model point x distal to joint i at every configuration):

    - a distance from a moving set to a fixed obstacle changes by at most the largest displacement of
      the set's points, at most D;
    - a distance between the elements of two bodies a and b (body indices ``i_a <= i_b`` along the
      chain) is the distance between A and ``y(theta) = T_a(theta)^-1 x(theta)``, b's points seen
      from a's frame, because rigid motions keep distances.  Joints ``i <= i_a`` move both bodies
      rigidly together (``dy/dtheta_i = 0``), joints ``i > i_b`` move neither, and each joint between
      moves y at the speed it moves x (a's frame stands still), at most ``lever_i``.  So the
      distance changes by at most ``sum over the joints between of lever_i |dtheta_i| <= D``: not the
      ``2 D`` of two sets moving independently, which would call for ``c_self / 2``.

    The minimum of 1-Lipschitz functions is 1-Lipschitz, so the lemma of ``geometry.segments_free_by``
    (``c0 + c1 > D`` proves a piece free) and the box lemma hold for c; c > 0 iff ``c_obs > 0`` and
    ``c_self > 0``, so "free" keeps its meaning (``tests/solver/planning/test_guarantee_property.py`` checks the bound
    on sampled segments).
    """

    def __init__(self, robot: Robot, obstacles: Scene | Sequence[Shape] | None, allowed: AllowedPairs | None = None) -> None:
        scene: Scene = as_scene(obstacles, robot.dim)
        if len(scene) and scene.dim != robot.dim:
            raise InvalidInputError(f"obstacles are {scene.dim}-D but the robot's workspace is {robot.dim}-D")
        allowed = frozenset() if allowed is None else frozenset(allowed)
        model: CollisionModel = robot.collision_model()
        self.robot = robot
        self.allowed: frozenset[tuple[str, str]] = allowed
        self.radius = np.asarray(model.radius, dtype=float)
        pairs = np.asarray(model.pairs, dtype=np.int64).reshape(-1, 2)
        keep = [tuple(sorted((model.link[i], model.link[j]))) not in allowed for i, j in pairs]
        self.pairs = pairs[np.asarray(keep, dtype=bool)] if len(pairs) else pairs
        self.skip: np.ndarray | None = None
        if allowed and len(scene):
            skip = np.array([[tuple(sorted((lk, nm))) in allowed for nm in scene.names] for lk in model.link], dtype=bool)
            self.skip = skip.reshape(len(model.link), len(scene)) if skip.any() else None
        #: the obstacles as discs / balls (their signed clearance, the fast vectorised kernels) when
        #: every shape is one and no allowed pair names one, else None (the scene's lower bound)
        self._discs: Obstacles | None = scene.as_discs() if self.skip is None else None
        self.obstacles: Scene = scene if self._discs is None else self._discs
        self._polyline = type(robot).collision_segments is Robot.collision_segments
        self._memo: dict[bytes, float] = {}
        self._spans, pair_span = _pair_spans(robot, self.pairs)
        #: the self pairs (I, J) in the order of their spans and where each span's run of them starts:
        #: every span has a pair (the spans are the pairs' own), so one reduction per run is its minimum
        self._span_runs: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        if pair_span is not None:
            order = np.argsort(pair_span, kind="stable")
            runs = np.flatnonzero(np.r_[True, np.diff(pair_span[order]) != 0])
            self._span_runs = (self.pairs[order, 0], self.pairs[order, 1], runs)
        self._levers: np.ndarray | None = None

    def __len__(self) -> int:
        """Obstacles plus checked self-collision pairs (0: every configuration is free)."""
        return len(self.obstacles) + len(self.pairs)

    @property
    def dim(self) -> int:
        return self.robot.dim

    @property
    def disc_obstacles(self) -> Obstacles | None:
        """The obstacles as discs / balls when their clearance is the signed disc one (class
        docstring), else None (the scene's lower bound), whatever the self pairs."""
        return self._discs

    def discs(self) -> Obstacles | None:
        """The obstacles as discs / balls when the clearance is theirs alone (no self pairs), else None."""
        return self._discs if not len(self.pairs) else None

    def only(self, k: int) -> Environment:
        """This environment with obstacle k alone and no self pairs (its own remembered clearances)."""
        one = copy.copy(self)
        one.pairs = self.pairs[:0]
        one._memo = {}
        if self._discs is not None:
            one._discs = one.obstacles = Obstacles(self._discs.centers[k : k + 1], self._discs.radii[k : k + 1])
        else:
            one.obstacles = self.obstacles.subset([k])
            one.skip = None if self.skip is None else self.skip[:, k : k + 1]
        return one

    def key(self) -> tuple:
        """Exact identity of the obstacles, the allowed pairs and the collision model's radii and
        checked pairs (for the plan cache)."""
        model = (self.radius.tobytes(), self.pairs.tobytes(), self._polyline)
        if self._discs is not None:
            c, r = self._discs.centers, self._discs.radii
            return ("discs", c.shape, c.tobytes(), r.tobytes(), tuple(sorted(self.allowed)), model)
        obs = self.obstacles
        parts = tuple((type(s).__name__, name, repr(shape_to_dict(s))) for name, s in zip(obs.names, obs.shapes))
        return ("scene", obs.dim, parts, tuple(sorted(self.allowed)), model)

    def clearance(self, thetas: np.ndarray) -> np.ndarray:
        """(K, n) configurations [rad] -> (K,) clearance c [length] (class docstring; ``+inf`` with
        nothing to check)."""
        thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        K = thetas.shape[0]
        if len(self) == 0:
            return np.full(K, np.inf)
        if self._polyline and self._discs is not None and not len(self.pairs):
            return clearance(joint_points(self.robot, thetas), self._discs, self.radius)  # the fast path: polyline among discs
        return self._remembered(thetas)

    def forget(self) -> None:
        """Drop the remembered clearances (:meth:`_remembered`; e.g. when a plan is done)."""
        self._memo = {}

    def _remembered(self, thetas: np.ndarray) -> np.ndarray:
        """:meth:`_computed` of each distinct configuration (by its float64 bytes) once per
        environment: the planner's pieces share corners, so about half of a plan's configurations
        repeat.  A configuration's clearance does not depend on the batch it is computed in (every
        step is per configuration; the self-collision pruning's block tolerance cannot change its
        minimum, :mod:`~ftplan.solver.geometry.self_distance`), so a remembered value is the bits a new
        computation returns.  At most :data:`MEMO_ENTRIES` values are kept."""
        th = np.ascontiguousarray(thetas, dtype=np.float64)
        K, n = th.shape
        keys = th.view(np.dtype((np.void, 8 * n))).reshape(K).tolist() if n else [b""] * K
        memo = self._memo
        got = list(map(memo.get, keys))
        todo: dict[bytes, int] = {}  # the distinct rows not remembered: their first occurrence
        for i, v in enumerate(got):
            if v is None:
                todo.setdefault(keys[i], i)
        if todo:
            new = self._computed(th[np.fromiter(todo.values(), dtype=np.intp, count=len(todo))])
            fresh = dict(zip(todo, new.tolist()))
            if len(memo) + len(fresh) <= MEMO_ENTRIES:
                memo.update(fresh)
            got = [fresh[k] if v is None else v for k, v in zip(keys, got)]
        return np.array(got, dtype=np.float64).reshape(K)

    def _computed(self, thetas: np.ndarray) -> np.ndarray:
        """(K, n) -> (K,) clearance of the collision model's segments (class docstring), in blocks
        of :data:`CLEARANCE_BLOCK` configurations with the time budget checked before each
        (:func:`ftplan.solver.deadline.check_deadline`; every value is per configuration, so the blocks
        change no bit)."""
        if len(thetas) <= CLEARANCE_BLOCK:
            check_deadline("the clearance")
            return self._computed_block(thetas)
        out = np.empty(len(thetas))
        for k0 in range(0, len(thetas), CLEARANCE_BLOCK):
            check_deadline("the clearance")
            out[k0 : k0 + CLEARANCE_BLOCK] = self._computed_block(thetas[k0 : k0 + CLEARANCE_BLOCK])
        return out

    def _computed_block(self, thetas: np.ndarray) -> np.ndarray:
        seg = self.robot.collision_segments(thetas)  # (K, E, 2, d)
        a, b = seg[:, :, 0], seg[:, :, 1]
        out = self.obstacle_clearance(a, b)
        if len(self.pairs):
            out = np.minimum(out, self.self_clearance(seg))
        return out

    def channel_levers(self) -> np.ndarray | None:
        """(1 + S, n) lever arms of the clearance's channels (:meth:`channel_clearances`), or None
        when the robot's elements carry no body index (one channel: the clearance itself).  Row 0
        is the obstacles' (every joint's lever arm); row 1 + s the self pairs of span s = (a, b),
        bodies a <= b: the lever arms of the joints between them (joints a .. b - 1, the others
        zero), by the argument of the class docstring."""
        if self._spans is None:
            return None
        if self._levers is None:  # built once per environment: the surface's proofs ask every round
            lever = kinematics(self.robot).lever_arms
            idx = np.arange(self.robot.n)
            self._levers = np.array([lever] + [np.where((idx >= lo) & (idx < hi), lever, 0.0) for lo, hi in self._spans])
        return self._levers

    def channel_clearances(self, thetas: np.ndarray) -> np.ndarray:
        """(K, n) -> (K, 1 + S): column 0 the obstacles' clearance (+inf without obstacles), column
        1 + s the smallest clearance of the self pairs of span s (exact segment distances).  Each
        column is 1-Lipschitz in its own motion bound ``sum_i channel_levers()[k, i] |dtheta_i|``,
        and their minimum is :meth:`clearance`: a proof may take each column with its own bound.
        The time budget is checked before each block of :data:`CHANNEL_BLOCK` configurations."""
        th = np.atleast_2d(np.asarray(thetas, dtype=float))
        assert self._spans is not None and self._span_runs is not None
        out = np.full((len(th), 1 + len(self._spans)), np.inf)
        I, J, starts = self._span_runs
        r_i, r_j = self.radius[I], self.radius[J]
        for k0 in range(0, len(th), CHANNEL_BLOCK):
            check_deadline("the clearance channels")
            seg = self.robot.collision_segments(th[k0 : k0 + CHANNEL_BLOCK])
            a, b = seg[:, :, 0], seg[:, :, 1]
            if len(self.obstacles):
                out[k0 : k0 + len(seg), 0] = self.obstacle_clearance(a, b)
            d = segment_segment_distance(a[:, I], b[:, I], a[:, J], b[:, J]) - r_i - r_j  # (k, P)
            out[k0 : k0 + len(seg), 1:] = np.minimum.reduceat(d, starts, axis=1)
        return out

    def obstacle_clearance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(K, E, d) element core ends -> (K,) clearance of the capsules (radii :attr:`radius`) to
        the obstacles: signed among discs / balls (``segment_clearance``), else the scene's certified
        lower bound (``Scene.distance_lower_bound``, :data:`SCENE_ROUNDS`, the allowed pairs left out)."""
        if self._discs is not None:
            return segment_clearance(a, b, self._discs, self.radius)
        return self.obstacles.distance_lower_bound(a, b, self.radius, rounds=SCENE_ROUNDS, skip=self.skip)

    def self_clearance(self, seg: np.ndarray) -> np.ndarray:
        """(K, E, 2, d) element segments -> (K,) ``min over pairs of dist - r_a - r_b`` (+inf without
        pairs; :func:`~ftplan.solver.geometry.self_distance.min_pair_clearance`)."""
        return min_pair_clearance(seg, self.pairs, self.radius)

    def segments_free(self, theta_a: np.ndarray, theta_b: np.ndarray, max_step: float = math.radians(2.0)) -> MotionCheck:
        """The sound motion check (:func:`ftplan.solver.geometry.arm.segments_free_by`) of the straight
        joint-space segments theta_a -> theta_b (S, n) [rad] under :meth:`clearance`."""
        return segments_free_by(theta_a, theta_b, self.clearance, kinematics(self.robot).lever_arms, max_step=max_step)


def _pair_spans(robot: Robot, pairs: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The distinct (proximal, distal) body spans of the self pairs (S, 2) and each pair's span
    (P,), or (None, None) without body indices (robots whose model is their polyline) or pairs."""
    body = getattr(robot, "element_body", None)
    if body is None or not len(pairs):
        return None, None
    body = np.asarray(body, dtype=np.int64)
    a, b = body[pairs[:, 0]], body[pairs[:, 1]]
    spans, inv = np.unique(np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1), axis=0, return_inverse=True)
    return spans, inv.reshape(-1)


def clearances(robot: Robot, thetas: np.ndarray, env: Environment) -> np.ndarray:
    """(K, n) configurations -> (K,) clearance [length] (> 0: free; infinite with nothing to check):
    :meth:`Environment.clearance` of ``env`` (built for ``robot``)."""
    return env.clearance(thetas)


def box_free(robot: Robot, corners: np.ndarray, corner_clear: np.ndarray) -> np.ndarray:
    """(R, M, n) configurations per region and their clearances (R, M) -> (R,) bool: the box they
    span is proven free by the box lemma (module docstring)."""
    lever = kinematics(robot).lever_arms
    W = corners.max(axis=1) - corners.min(axis=1)
    need = W @ lever
    return np.max(corner_clear, axis=1) > need


