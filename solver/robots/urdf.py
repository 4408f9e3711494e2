"""Serial chains read from a URDF, with a collision model of capsules and spheres.

:func:`urdf_robot` reads the chain from ``base_link`` down to ``tip_link`` (parsed with yourdfpy;
see :mod:`ftplan.solver.robots.urdf_parse`).  Each chain joint ``j`` has a constant origin
transform ``O_j`` (URDF ``<origin xyz rpy>``: translation, then ``Rz(yaw) Ry(pitch) Rx(roll)``)
and, for revolute and continuous joints, a rotation ``Rot(a_j, theta_i)`` about its unit axis
``a_j`` (joint frame); fixed joints are folded in.  Forward kinematics::

    T_tip(theta) = prod_j O_j Rot(a_j, theta_{i(j)})      (fixed joints: O_j only)
    tool point   = T_tip (tool, 1)

Tasks are those of :mod:`ftplan.solver.robots.tasks`: ``position`` (the tool point, m = 3) or
``pose`` (tool point and rotation of the tip frame, m = 6).

*Bodies.*  Body 0 is the base link with every link rigidly attached to it; body ``k`` is the child
link of the k-th revolute joint with the links rigidly attached to it (chain links after fixed
joints, and links hanging off the chain).  Every collision element is stored in its body's frame,
so :meth:`URDFRobot.collision_segments` is one rigid transform per body.

*Lever arms* (:meth:`URDFRobot.lever_arms`).  A point ``x`` of body ``b`` distal to joint ``i``
moves with ``dx/dtheta_i = a_i x (x - o_i)`` (``o_i`` the joint origin, on its axis), so
``|dx/dtheta_i| <= |x - o_i|`` at every configuration.  By the triangle inequality

    |x - o_i| <= |o_b - o_i| + |x - o_b|
              <= sum of the joint-origin offsets |xyz_j| between joint i and body b's joint
                 + max(|p0|, |p1|) + r,

where ``o_b`` is body b's frame origin and ``p0``, ``p1`` the element's core ends in that frame (on
the capsule, ``|x - o_b| <= max over the core of |p| + r``, and the norm is convex along the core).
Each term is configuration independent, so the maximum over the elements distal to joint ``i``
(and over the polyline capsules of :meth:`URDFRobot.segment_radii`) bounds ``|dx/dtheta_i|`` for
every configuration; :attr:`URDFRobot.reach` is the same bound measured from the base.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np
from scipy.spatial.transform import Rotation

from ftplan.solver.errors import InvalidRobotError
from ftplan.solver.native.collision import element_segments
from ftplan.solver.robots import collision_fit as cf
from ftplan.solver.robots.base import CollisionModel, Robot, Task, check_length_ratio, check_task, finite, freeze, limits
from ftplan.solver.robots.collision_fit import point_segment_distance
from ftplan.solver.robots.tasks import Chain
from ftplan.solver.robots.urdf_parse import MAX_ELEMENTS, MESH_FITS, MeshFit, disabled_pairs, find_chain, link_elements, mesh_geometry, read_urdf
from ftplan.solver.robots.urdf_parse import joint_limits as urdf_limits
from ftplan.solver.robots.urdf_parse import velocity_limits as urdf_velocities
from ftplan.solver.units import MAX_JOINTS, MAX_LENGTH


@dataclass(frozen=True)
class ChainJoint:
    """One joint of the chain: name, origin (4, 4) in the parent link, unit axis (None: fixed)."""

    name: str
    origin: np.ndarray
    axis: np.ndarray | None


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _rot_batch(axis: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(K,) angles about the unit ``axis`` -> (K, 3, 3) (scipy's ``Rotation``)."""
    return Rotation.from_rotvec(np.asarray(t, dtype=float)[:, None] * np.asarray(axis, dtype=float)).as_matrix()


@dataclass(frozen=True, eq=False)
class URDFRobot(Robot):
    """A revolute chain read from a URDF (build it with :func:`urdf_robot`; see the module docstring).

    ``joints`` the chain joints base to tip (fixed ones included), ``tool`` the task point in the tip
    frame; the collision elements: ``element_link`` (E,) link names, ``element_body`` (E,) body index,
    ``element_ends`` (E, 2, 3) core ends in the body frame, ``element_radius`` (E,), ``element_pairs``
    (Q, 2) self-collision pairs.
    """

    joints: tuple[ChainJoint, ...] = ()
    tool: tuple[float, float, float] = (0.0, 0.0, 0.0)
    base_link: str = ""
    tip_link: str = ""
    urdf_sha256: str = ""
    element_link: tuple[str, ...] = ()
    element_body: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    element_ends: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)))
    element_radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    element_pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=int))
    #: link pairs left out of the self-collision check by :func:`default_disabled_pairs` (no SRDF and
    #: no allowed pairs given): reason ("adjacent", "default", "always") -> sorted pairs
    collision_defaults: tuple[tuple[str, tuple[tuple[str, str], ...]], ...] = ()
    #: how the collision meshes were covered (``mesh_fit`` of :func:`urdf_robot`)
    mesh_fit: str = "slabs"

    # ------------------------------------------------------------------ protocol
    @property
    def kind(self) -> str:
        return "urdf"

    @property
    def dim(self) -> int:
        return 3

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the n revolute/continuous joints, base to tip."""
        return tuple(j.name for j in self.joints if j.axis is not None)

    @property
    def reach(self) -> float:
        """Upper bound of ``|x|`` for every point of the arm: the larger of (sum of the chain's
        joint-origin offsets + ``|tool|``) and the bound of every collision element and polyline
        capsule measured from the base along the chain (module docstring)."""
        return self._derived["reach"]

    def chain(self, q: Any) -> Chain:
        R: Any = ca.DM.eye(3)
        o: Any = ca.DM.zeros(3, 1)
        pts = [o]
        z_axes: list[Any] = []
        i = 0
        for j in self.joints:
            o = o + R @ ca.DM(j.origin[:3, 3])
            R = R @ ca.DM(j.origin[:3, :3])
            pts.append(o)
            if j.axis is not None:
                a = ca.DM(j.axis)
                z_axes.append(R @ a)
                K = ca.DM(_skew(j.axis))
                R = R @ (ca.DM.eye(3) + ca.sin(q[i]) * K + (1 - ca.cos(q[i])) * (K @ K))
                i += 1
        tip = o + R @ ca.DM(self.tool)
        pts.append(tip)
        return Chain(q, pts, self.axis_point_index(), tip, R, z_axes)

    def axis_point_index(self) -> list[int]:
        """Polyline vertex ``1 + j`` is chain joint j's origin, on its axis."""
        return [1 + k for k, j in enumerate(self.joints) if j.axis is not None]

    def _frames(self, thetas: np.ndarray, frames: bool = True) -> tuple[list[np.ndarray], np.ndarray | None, np.ndarray, np.ndarray]:
        """Batch FK: joint origins (list of (K, 3)), body frames ((K, n + 1, 4, 4), written in place
        as the chain is walked; None unless ``frames``), tip R, tip o."""
        th = np.atleast_2d(np.asarray(thetas, dtype=float))
        K = th.shape[0]
        R = np.broadcast_to(np.eye(3), (K, 3, 3)).copy()
        o = np.zeros((K, 3))
        origins: list[np.ndarray] = []
        T = np.zeros((K, self.n + 1, 4, 4)) if frames else None

        def frame(b: int) -> None:
            if T is not None:
                T[:, b, :3, :3], T[:, b, :3, 3], T[:, b, 3, 3] = R, o, 1.0

        frame(0)
        i = 0
        for j in self.joints:
            o = o + R @ j.origin[:3, 3]
            R = R @ j.origin[:3, :3]
            origins.append(o)
            if j.axis is not None:
                R = R @ _rot_batch(j.axis, th[:, i])
                i += 1
                frame(i)
        return origins, T, R, o

    def joint_points(self, thetas: np.ndarray) -> np.ndarray:
        """(K, n) -> (K, 2 + J, 3): base, the J chain joint origins, tool point."""
        origins, _, R, o = self._frames(thetas, frames=False)
        tip = o + R @ np.asarray(self.tool, dtype=float)
        return np.stack([np.zeros_like(o), *origins, tip], axis=1)

    def body_frames(self, thetas: np.ndarray) -> np.ndarray:
        """(K, n) -> (K, n + 1, 4, 4) world transforms of the bodies (0: base)."""
        T = self._frames(thetas)[1]
        assert T is not None
        return T

    # ------------------------------------------------------------------ collision model
    def collision_model(self) -> CollisionModel:
        return CollisionModel(self.element_link, self.element_radius, self.element_pairs)

    def collision_segments(self, thetas: np.ndarray) -> np.ndarray:
        """(K, n) -> (K, E, 2, 3) world coordinates of each element's core segment ends: body frame
        ``[R o]`` and body-frame end p give ``R p + o``.  The compiled loop of
        :func:`~ftplan.solver.native.collision.element_segments` when it runs, else numpy's matmul
        (one (2, 3) x (3, 3) product per configuration and element, so a configuration's value does
        not depend on the batch); the two may differ in the last bits of the coordinates (a few
        ulps of the reach)."""
        frames = self.body_frames(thetas)  # (K, n + 1, 4, 4)
        got = element_segments(frames, self.element_body, self.element_ends)
        if got is not None:
            return got
        T = frames[:, self.element_body]  # (K, E, 4, 4)
        return np.matmul(self.element_ends, np.swapaxes(T[..., :3, :3], -1, -2)) + T[:, :, None, :3, 3]

    def _polyline_local(self) -> tuple[np.ndarray, np.ndarray]:
        """Per polyline segment: its body (S,) and its two ends in that body's frame (S, 2, 3)."""
        zero = np.zeros((1, self.n))
        P, T = self.joint_points(zero)[0], self.body_frames(zero)[0]
        body = np.zeros(len(P) - 1, dtype=int)
        b = 0
        for k, j in enumerate(self.joints):
            if j.axis is not None:
                b += 1
            body[k + 1] = b  # segment k + 1 starts at joint k's origin, in joint k's child link
        R, o = T[body, :3, :3], T[body, :3, 3]
        ends = np.stack([P[:-1], P[1:]], axis=1) - o[:, None, :]
        return body, np.einsum("sji,spj->spi", R, ends)

    @cached_property
    def _derived(self) -> dict[str, Any]:
        """Segment radii, lever arms and reach (configuration independent; computed once)."""
        seg_body, seg = self._polyline_local()
        radii = np.zeros(len(seg_body))
        for e in range(len(self.element_body)):
            cand = np.flatnonzero(seg_body == self.element_body[e])
            need = [float(point_segment_distance(self.element_ends[e], seg[s, 0], seg[s, 1]).max()) for s in cand]
            s = int(cand[int(np.argmin(need))])
            radii[s] = max(radii[s], min(need) + float(self.element_radius[e]))
        # extent max |p| + r of each element and polyline capsule about its body origin
        body = np.concatenate([self.element_body, seg_body]).astype(int)
        ext = np.concatenate(
            [
                np.linalg.norm(self.element_ends, axis=2).max(axis=1, initial=0.0) + self.element_radius,
                np.linalg.norm(seg, axis=2).max(axis=1) + radii,
            ]
        )
        # chain distance from the base (row 0) / joint i's origin (row i) to body b's origin
        P = self.joint_points(np.zeros((1, self.n)))[0]
        along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
        at = np.concatenate([[0], self.axis_point_index()]).astype(int)
        D = np.full((self.n + 1, self.n + 1), -np.inf)
        for i in range(self.n + 1):
            for b in range(i, self.n + 1):  # body b >= i is distal to joint i (body i is joint i's child)
                D[i, b] = along[at[b]] - along[at[i]]
        tot = D[:, body] + ext
        bound = np.max(np.where(np.isfinite(tot), tot, 0.0), axis=1)
        offsets = sum(float(np.linalg.norm(j.origin[:3, 3])) for j in self.joints) + float(np.linalg.norm(self.tool))
        return {"radii": freeze(radii), "lever": freeze(bound[1:]), "reach": max(offsets, float(bound[0]))}

    def segment_radii(self) -> np.ndarray:
        """Radius per polyline segment such that the segment's capsule contains every collision element
        of its body assigned to it (each element goes to the segment of its body needing the least
        radius ``max over its core ends of dist(end, segment) + r``; ends and segment are fixed in the
        body frame and the distance to a segment is convex, so the capsule contains the element)."""
        return self._derived["radii"]

    def lever_arms(self) -> np.ndarray:
        """(n,): bound on ``|dx/dtheta_i|`` for every point x of every element (and polyline capsule)
        distal to joint i, at every configuration (derivation in the module docstring)."""
        return self._derived["lever"]

    def _parameters(self) -> dict[str, Any]:
        return {
            "base_link": self.base_link,
            "tip_link": self.tip_link,
            "joints": list(self.joint_names),
            "tool": list(self.tool),
            "urdf_sha256": self.urdf_sha256,
            "collision_elements": len(self.element_link),
            "mesh_fit": self.mesh_fit,
            "self_collision_pairs": len(self.element_pairs),
            **({"self_collision_defaults": {k: [list(p) for p in v] for k, v in self.collision_defaults}} if self.collision_defaults else {}),
        }

    def srdf(self) -> str:
        """An SRDF holding the ``<disable_collisions>`` pairs of :attr:`collision_defaults` (what the
        MoveIt Setup Assistant would write for them), to keep and edit."""
        rows = [f'  <disable_collisions link1="{a}" link2="{b}" reason="{reason.capitalize()}"/>'
                for reason, pairs in self.collision_defaults for a, b in pairs]
        return f'<?xml version="1.0" encoding="utf-8"?>\n<robot name="{self.name}">\n' + "\n".join(rows) + "\n</robot>\n"


def urdf_robot(
    urdf: str,
    base_link: str,
    tip_link: str,
    task: Task = "position",
    tool: Sequence[float] = (0.0, 0.0, 0.0),
    joint_limits: Sequence[Sequence[float] | None] | None = None,
    allowed_collisions: Sequence[Sequence[str]] = (),
    srdf: str | None = None,
    name: str = "urdf",
    mesh_dir: str | None = None,
    mesh_slabs: int = 4,
    meshes: Mapping[str, bytes] | None = None,
    mesh_fit: str = "slabs",
    mesh_elements: int = 8,
) -> URDFRobot:
    """A robot from a URDF text: the chain ``base_link`` -> ``tip_link`` (see the module docstring).

    ``tool`` the task point in the tip link's frame; ``joint_limits`` None (the URDF's: revolute
    ``<limit lower upper>`` [rad], continuous joints continuous) or one ``[lo, hi]``/None per moving
    joint (the joints' ``<limit velocity>`` [rad/s] become :attr:`Robot.velocity_limits`, NaN where
    a joint gives none, None when no joint does); ``allowed_collisions`` link-name pairs never checked against each other, as are the SRDF's
    ``<disable_collisions>`` pairs; ``meshes`` the collision meshes' files themselves (bytes, STL, OBJ,
    DAE, PLY or OFF), keyed by each filename exactly as the URDF writes it (instead of ``mesh_dir``);
    ``mesh_dir`` the folder that ``package://`` and relative mesh
    names are resolved in (meshes are read from nowhere else); ``mesh_fit`` how each mesh is covered:
    ``"slabs"`` (default) by ``mesh_slabs`` capsules on principal-axis slabs
    (:func:`~ftplan.solver.robots.collision_fit.mesh_capsules`; 1: one capsule containing its convex
    hull), ``"split"`` by at most ``mesh_elements`` capsules of recursive plane splits
    (:func:`~ftplan.solver.robots.mesh_cover.mesh_cover`: much tighter, about 1-4 s of fitting per
    mesh of a few thousand triangles, remembered per process by the mesh's digest; docs/robots.md
    "Collision model").  Caps: URDF text <= 2 MB, <= 200 links, <= 32 chain joints (<=
    :data:`~ftplan.solver.units.MAX_JOINTS` moving ones), <= 2000 collision elements.  Errors:
    :class:`~ftplan.solver.errors.InvalidRobotError` saying what is wrong.
    """
    check_task(task)
    fit = _mesh_fit(mesh_fit, mesh_slabs, mesh_elements)
    robot = read_urdf(urdf)
    ch = find_chain(robot, base_link, tip_link)
    n, tool_arr = _checked_chain(ch, task, tool)
    lower, upper, continuous = limits(n, joint_limits if joint_limits is not None else urdf_limits(ch))
    given = [math.nan if v is None else v for v in urdf_velocities(ch)]
    velocities = None if all(math.isnan(v) for v in given) else freeze(np.asarray(given, dtype=float))
    links, bodies, ends, rad = _collision_elements(robot, ch, meshes if meshes is not None else mesh_dir, fit)
    allowed = _allowed_pairs(robot, srdf, allowed_collisions)
    b = np.asarray(bodies, dtype=int)
    pairs = [
        (i, j)
        for i in range(len(links))
        for j in range(i + 1, len(links))
        if abs(b[i] - b[j]) > 1 and frozenset((links[i], links[j])) not in allowed
    ]
    digest = hashlib.sha256(urdf.encode()).hexdigest()
    parts = _ChainParts(
        name, task, base_link, tip_link, ch, tool_arr, lower, upper, continuous, velocities, digest,
        tuple(links), b, np.asarray(ends, dtype=float).reshape(-1, 2, 3), np.asarray(rad, dtype=float), mesh_fit,
    )
    robot_ = parts.robot(pairs, allowed)
    if srdf is not None or allowed_collisions or not pairs:
        return robot_
    # neither an SRDF nor allowed pairs: the Setup Assistant's defaults (default_disabled_pairs)
    defaults = default_disabled_pairs(robot_)
    off = {frozenset(p) for _, ps in defaults for p in ps}
    kept = [(i, j) for i, j in pairs if frozenset((links[i], links[j])) not in off]
    return parts.robot(kept, allowed | off, defaults) if defaults else robot_


def _mesh_fit(mesh_fit: str, mesh_slabs: int, mesh_elements: int) -> MeshFit:
    """Check :func:`urdf_robot`'s mesh-covering options and return them as a :class:`MeshFit`."""
    if not isinstance(mesh_slabs, int) or not 1 <= mesh_slabs <= 32:
        raise InvalidRobotError(f"mesh_slabs must be an integer in [1, 32], got {mesh_slabs!r}")
    if mesh_fit not in MESH_FITS:
        raise InvalidRobotError(f"mesh_fit must be one of {', '.join(map(repr, MESH_FITS))}, got {mesh_fit!r}")
    if not isinstance(mesh_elements, int) or not 1 <= mesh_elements <= 32:
        raise InvalidRobotError(f"mesh_elements must be an integer in [1, 32], got {mesh_elements!r}")
    return MeshFit(mesh_fit, mesh_slabs, mesh_elements)


def _checked_chain(ch, task: Task, tool: Sequence[float]) -> tuple[int, np.ndarray]:
    """Check the chain's size for the task, the tool point and the joint origins' lengths; return the
    number of moving joints and the tool point as an array."""
    n = sum(a is not None for a in ch.axes)
    m = 3 if task == "position" else 6
    if n > MAX_JOINTS:
        raise InvalidRobotError(f"the chain has {n} moving joints; at most {MAX_JOINTS} are supported")
    if n <= m:
        raise InvalidRobotError(f"a spatial {task} task (m = {m}) needs more than {m} joints to be redundant, got {n}")
    tool_arr = finite(tool, "tool")
    if tool_arr.shape != (3,) or np.any(np.abs(tool_arr) > MAX_LENGTH):
        raise InvalidRobotError(f"tool must be [x, y, z] within +-{MAX_LENGTH:g}, got {list(tool)}")
    offsets = [float(np.linalg.norm(O[:3, 3])) for O in ch.origins]
    if max(offsets) > MAX_LENGTH:
        raise InvalidRobotError(f"a joint origin of the chain is farther than {MAX_LENGTH:g} from its parent")
    check_length_ratio(np.asarray(offsets + [float(np.linalg.norm(tool_arr))]), "joint origins and tool")
    return n, tool_arr


def _collision_elements(robot, ch, source, fit: MeshFit) -> tuple[list, list, list, list]:
    """The collision elements of the chain's links, in their bodies' frames: per element its owner
    link, body index, core ends and radius (at most :data:`MAX_ELEMENTS` of them)."""
    links, bodies, ends, rad = [], [], [], []
    rel, body = np.eye(4), 0
    for k, link in enumerate(ch.links):
        if k > 0:
            rel = np.eye(4) if ch.axes[k - 1] is not None else rel @ ch.origins[k - 1]
            body += ch.axes[k - 1] is not None
        for owner, el in link_elements(robot, ch, link, source, fit):
            p0, p1, r = cf.transform(rel, el)
            links.append(owner)
            bodies.append(body)
            ends.append([p0, p1])
            rad.append(r)
    if len(links) > MAX_ELEMENTS:
        raise InvalidRobotError(f"the robot has {len(links)} collision elements; at most {MAX_ELEMENTS} are accepted")
    return links, bodies, ends, rad


def _allowed_pairs(robot, srdf: str | None, allowed_collisions: Sequence[Sequence[str]]) -> set:
    """The link pairs never checked against each other: the SRDF's ``<disable_collisions>`` and
    ``allowed_collisions``, each checked to name two links of the URDF."""
    known = {lk.name for lk in robot.links}
    allowed = disabled_pairs(srdf)
    for pair in allowed_collisions:
        if len(pair) != 2 or not all(isinstance(p, str) for p in pair):
            raise InvalidRobotError(f"allowed_collisions holds link-name pairs, got {pair!r}")
        allowed.add(frozenset(pair))
    for fpair in allowed:
        unknown = sorted(fpair - known)
        if unknown:
            raise InvalidRobotError(f"allowed collision pair {sorted(fpair)} names links not in the URDF: {unknown}")
    return allowed


@dataclass(frozen=True, eq=False)
class _ChainParts:
    """What :func:`urdf_robot` read and checked, less the self-collision pairs (:meth:`robot` adds them)."""

    name: str
    task: Task
    base_link: str
    tip_link: str
    ch: Any
    tool_arr: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    continuous: np.ndarray
    velocities: np.ndarray | None
    digest: str
    links: tuple[str, ...]
    bodies: np.ndarray
    ends_arr: np.ndarray
    rad_arr: np.ndarray
    mesh_fit: str

    def robot(self, pairs: list[tuple[int, int]], allowed: set, defaults: tuple = ()) -> URDFRobot:
        """The :class:`URDFRobot` with these self-collision ``pairs`` (its key names ``allowed``)."""
        ch, tool_arr = self.ch, self.tool_arr
        pairs_arr = np.asarray(pairs, dtype=int).reshape(-1, 2)
        model_digest = hashlib.sha256(self.ends_arr.tobytes() + self.rad_arr.tobytes() + pairs_arr.tobytes()).hexdigest()
        key = (
            "urdf",
            self.digest,
            self.base_link,
            self.tip_link,
            self.task,
            tuple(float(v) for v in tool_arr),
            tuple(self.lower),
            tuple(self.upper),
            tuple(self.continuous),
            tuple(sorted(tuple(sorted(p)) for p in allowed)),
            model_digest,
        )
        return URDFRobot(
            name=self.name,
            task=self.task,
            lower=freeze(self.lower),
            upper=freeze(self.upper),
            continuous=freeze(self.continuous),
            key=key,
            joints=tuple(ChainJoint(j.name, freeze(O), None if a is None else freeze(a)) for j, O, a in zip(ch.joints, ch.origins, ch.axes)),
            tool=(float(tool_arr[0]), float(tool_arr[1]), float(tool_arr[2])),
            base_link=self.base_link,
            tip_link=self.tip_link,
            urdf_sha256=self.digest,
            element_link=self.links,
            element_body=freeze(self.bodies),
            element_ends=freeze(self.ends_arr),
            element_radius=freeze(self.rad_arr),
            element_pairs=freeze(pairs_arr),
            collision_defaults=defaults,
            mesh_fit=self.mesh_fit,
            velocity_limits=self.velocities,
        )


def collision_meshes(
    urdf: str, base_link: str, tip_link: str, mesh_dir: str | None = None, meshes: Mapping[str, bytes] | None = None
) -> list[tuple[str, int, np.ndarray, np.ndarray]]:
    """The collision meshes of the chain ``base_link`` -> ``tip_link`` as :func:`urdf_robot` reads them:
    (link, body, vertices (V, 3) in the body's frame, triangles (F, 3)) for every mesh of a chain link
    and of a link fixed to one (:meth:`URDFRobot.body_frames` places them; links hanging off the
    chain through moving joints are left out).  For checks of the collision model against the meshes
    themselves (exact distances, containment)."""
    robot = read_urdf(urdf)
    ch = find_chain(robot, base_link, tip_link)
    source = meshes if meshes is not None else mesh_dir
    by_name = {lk.name: lk for lk in robot.links}
    out: list[tuple[str, int, np.ndarray, np.ndarray]] = []

    def add(link: str, body: int, T: np.ndarray) -> None:
        for c in by_name[link].collisions:
            if c.geometry.mesh is None:
                continue
            V, F = mesh_geometry(c.geometry.mesh.filename, c.geometry.mesh.scale, source)
            M = T @ (np.eye(4) if c.origin is None else np.asarray(c.origin, dtype=float))
            out.append((link, body, V @ M[:3, :3].T + M[:3, 3], F))
        for j in ch.children.get(link, []):
            if j.child not in ch.links and j.type == "fixed":
                add(j.child, body, T @ (np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=float)))

    rel, body = np.eye(4), 0
    for k, link in enumerate(ch.links):
        if k > 0:
            rel = np.eye(4) if ch.axes[k - 1] is not None else rel @ ch.origins[k - 1]
            body += ch.axes[k - 1] is not None
        add(link, body, rel)
    return out


#: random joint states sampled by :func:`default_disabled_pairs`
DEFAULT_SAMPLES = 1000
#: a link pair in collision in at least this share of the samples is "always" in collision (the MoveIt
#: Setup Assistant's default "min. collisions for always-colliding pairs", 95 %)
ALWAYS_FRACTION = 0.95


def default_disabled_pairs(robot: URDFRobot, samples: int = DEFAULT_SAMPLES) -> tuple[tuple[str, tuple[tuple[str, str], ...]], ...]:
    """The self-collision pairs the MoveIt Setup Assistant would disable when neither an SRDF nor
    allowed pairs are given, beyond the adjacent ones (links of neighbouring bodies, never checked
    here): ``default`` (in collision at the default state: every joint at 0, or at the middle of its
    limits where 0 is outside them) and ``always`` (in collision in at least :data:`ALWAYS_FRACTION`
    of ``samples`` seeded random joint states, the Setup Assistant's default).  The Setup Assistant
    also disables pairs *never* seen in collision in its
    samples; ftplan keeps checking those (a pair unseen in samples may still touch along a path, and
    a guarantee must hold for the model as given).  Link pairs: one is disabled when some pair of
    its elements qualifies."""
    from ftplan.solver.geometry.distances import segment_segment_distance

    pairs = np.asarray(robot.element_pairs, dtype=int).reshape(-1, 2)
    if not len(pairs):
        return ()
    lo = np.where(robot.continuous, -math.pi, robot.lower)
    hi = np.where(robot.continuous, math.pi, robot.upper)
    home = np.where((lo <= 0) & (0 <= hi), 0.0, (lo + hi) / 2)
    Q = np.vstack([home[None], np.random.default_rng(0).uniform(lo, hi, (samples, robot.n))])
    W = robot.collision_segments(Q)  # (K, E, 2, 3)
    I, J = pairs[:, 0], pairs[:, 1]
    radius = np.asarray(robot.element_radius, dtype=float)
    hit = segment_segment_distance(W[:, I, 0], W[:, I, 1], W[:, J, 0], W[:, J, 1]) - radius[I] - radius[J] <= 0  # (K, P)
    by_link: dict[tuple[str, str], list[int]] = {}
    for k, (i, j) in enumerate(pairs):
        a, c = sorted((robot.element_link[i], robot.element_link[j]))
        by_link.setdefault((a, c), []).append(k)
    default_, always = [], []
    for lp, ks in sorted(by_link.items()):
        any_hit = hit[:, ks].any(axis=1)
        if any_hit[1:].mean() >= ALWAYS_FRACTION:
            always.append(lp)
        elif any_hit[0]:
            default_.append(lp)
    out = []
    if default_:
        out.append(("default", tuple(default_)))
    if always:
        out.append(("always", tuple(always)))
    return tuple(out)
