"""A MuJoCo model (MJCF text) of a robot's kinematic chain, its collision model and a plan's obstacles.

No MuJoCo here: the text is built from the robot alone and compiled by :mod:`.simulate`.

*The chain.*  One MuJoCo body per moving joint, nested base to tip, each with a hinge joint at its
origin.  URDF robots (:class:`~ftplan.solver.robots.urdf.URDFRobot`): body k's frame is the URDF's
body k (the child of the k-th moving joint, fixed joints folded in), placed in its parent by the
product of the chain joints' ``origin`` transforms since the previous moving joint, its hinge
about the joint's ``axis`` in that frame.  Polyline robots (planar and DH chains, whose collision
model is the polyline of :meth:`~ftplan.solver.robots.base.Robot.joint_points`): every body frame
is parallel to the world's at theta = 0, its origin at the vertex on joint k's axis, its hinge
about that axis at theta = 0 (z for planar arms; the chain's joint axes for DH arms).  A serial
revolute chain's forward kinematics is the product of exponentials of its joint screws at theta = 0,
which is what these nested hinges compute.  A polyline segment belongs to the body of the last
joint whose axis vertex is at or before its first vertex (every joint moves the vertices after its
axis vertex, none before).

*The collision model.*  Each element of the robot's collision model is a capsule geom ``fromto``
its core ends with its radius, on its body (body 0, the base, is the world body); an element
whose core is a point is a sphere.  MuJoCo needs sizes > 0: an element radius below
:data:`THIN` x reach is raised to it and the difference kept as the geom's ``pad``, added back
to every distance and contact depth MuJoCo reports for it (so distances are the model's); an
obstacle size below it is raised to it (a change of at most that much in any distance).

*The scene.*  Obstacles are static geoms of the world body: boxes, cylinders (axis local z),
spheres and capsules as they are; a planar scene's circles are cylinders and its rectangles boxes
along z, ``PLANAR_HEIGHT`` x reach tall (the planar arm moves in z = 0).

*What is checked.*  Every geom has ``contype = conaffinity = 0``: MuJoCo makes no contact on its
own.  The checked pairs are explicit ``<pair>`` s, exactly the planner's: every element against every
obstacle (less the allowed pairs of a MoveIt scene) and the robot's checked self pairs
(:attr:`~ftplan.solver.planning.common.Environment.pairs`).  Pairs are frictionless (``condim 1``)
with margin 0: a contact is a touch or a penetration.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.spatial.transform import Rotation

from ftplan.solver.errors import InvalidInputError, InvalidRobotError
from ftplan.solver.geometry.obstacles import Scene
from ftplan.solver.geometry.shapes import shape_kind
from ftplan.solver.robots import DHRobot, PlanarRobot, Robot, URDFRobot

#: the smallest geom size handed to MuJoCo, times the robot's reach (MuJoCo refuses sizes of 0)
THIN = 1e-6
#: half-height of a planar scene's obstacles along z, times the reach
PLANAR_HEIGHT = 1.0
#: most checked pairs of one model
MAX_PAIRS = 50_000


@dataclass(frozen=True)
class ArmChain:
    """The chain in MuJoCo's terms: per moving body k (n,): origin ``pos`` in its parent's frame
    (body 0, the base, is the world), ``quat`` (w, x, y, z) of its frame in the parent's, hinge
    ``axis`` in its own frame; ``tool`` the task point in body n's frame; the collision elements'
    ``body`` (E,) (0: base), core ``ends`` (E, 2, 3) in their body's frame and ``radius`` (E,)."""

    pos: np.ndarray
    quat: np.ndarray
    axis: np.ndarray
    tool: np.ndarray
    body: np.ndarray
    ends: np.ndarray
    radius: np.ndarray


@dataclass(frozen=True)
class Pair:
    """A checked pair: geom names, ``kind`` ("obstacle" or "self") and the labels of both sides."""

    geom1: str
    geom2: str
    kind: str
    label1: str
    label2: str


@dataclass(frozen=True)
class Mjcf:
    """The model text and what the simulation needs to read it back: element and obstacle geom
    names in order, their pads [length], the checked pairs, the joints' names, the tool site's."""

    xml: str
    element_geoms: tuple[str, ...]
    obstacle_geoms: tuple[str, ...]
    pads: dict[str, float]
    pairs: tuple[Pair, ...]
    joints: tuple[str, ...]
    tool_site: str = "tool"


def _quat(R: np.ndarray) -> np.ndarray:
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def _urdf_chain(robot: URDFRobot) -> ArmChain:
    T = np.eye(4)
    pos, quat, axis = [], [], []
    for j in robot.joints:
        T = T @ j.origin
        if j.axis is not None:
            pos.append(T[:3, 3])
            quat.append(_quat(T[:3, :3]))
            axis.append(np.asarray(j.axis, dtype=float))
            T = np.eye(4)
    tool = T[:3, :3] @ np.asarray(robot.tool, dtype=float) + T[:3, 3]
    return ArmChain(np.array(pos), np.array(quat), np.array(axis), tool, np.asarray(robot.element_body, dtype=int),
                    np.asarray(robot.element_ends, dtype=float), np.asarray(robot.element_radius, dtype=float))


def _lift(P: np.ndarray) -> np.ndarray:
    """Planar points (..., 2) in the plane z = 0 (..., 3); spatial ones as they are."""
    return np.concatenate([P, np.zeros(P.shape[:-1] + (1,))], axis=-1) if P.shape[-1] == 2 else P


def _axes_at_zero(robot: Robot) -> np.ndarray:
    """(n, 3) world joint axes at theta = 0: z for a planar arm, the chain's axes otherwise."""
    if robot.dim == 2:
        return np.tile([0.0, 0.0, 1.0], (robot.n, 1))
    q = ca.SX.sym("q", robot.n)
    z = robot.chain(q).z_axes
    if not z:
        raise InvalidRobotError(f"a {robot.kind} robot gives no joint axes: it cannot be simulated")
    return np.asarray(ca.Function("axes", [q], [ca.horzcat(*z)])(np.zeros(robot.n))).T


def _polyline_chain(robot: Robot) -> ArmChain:
    zero = np.zeros((1, robot.n))
    P = _lift(robot.joint_points(zero)[0])
    at = np.asarray(robot.axis_point_index(), dtype=int)
    origin = np.vstack([np.zeros(3), P[at]])  # world origins of the bodies 0..n at theta = 0
    seg = _lift(robot.collision_segments(zero)[0])
    body = np.array([int(np.sum(at <= s)) for s in range(len(seg))], dtype=int)
    radius = np.asarray(robot.collision_model().radius, dtype=float)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (robot.n, 1))
    return ArmChain(np.diff(origin, axis=0), quat, _axes_at_zero(robot), P[-1] - origin[-1], body,
                    seg - origin[body][:, None, :], radius)


def arm_chain(robot: Robot) -> ArmChain:
    """The robot's chain for MuJoCo (module docstring); InvalidRobotError for a kind it cannot build."""
    if isinstance(robot, URDFRobot):
        return _urdf_chain(robot)
    if isinstance(robot, PlanarRobot | DHRobot) and type(robot).collision_segments is Robot.collision_segments:
        return _polyline_chain(robot)
    raise InvalidRobotError(f"a robot of kind {robot.kind!r} cannot be simulated: MuJoCo models are built for planar, DH and URDF chains")


# ------------------------------------------------------------------------------ text
def _v(a) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(a))


def _element_geom(name: str, ends: np.ndarray, r: float, thin: float) -> tuple[str, float]:
    size = float(max(r, thin))
    if np.linalg.norm(ends[1] - ends[0]) <= thin:
        return f'<geom name="{name}" type="sphere" pos="{_v(ends.mean(axis=0))}" size="{size!r}" rgba="0.9 0.5 0.1 0.6"/>', size - r
    return f'<geom name="{name}" type="capsule" fromto="{_v(ends)}" size="{size!r}" rgba="0.9 0.5 0.1 0.6"/>', size - r


def _shape_geom(name: str, s, thin: float, height: float) -> str:
    """The static geom of a scene shape: its solid primitive (the shape registry's
    :attr:`~ftplan.solver.geometry.shapes.ShapeKind.solid`; a planar shape's prism ``height`` high
    on each side of z = 0), sizes at least ``thin``."""
    kind, center, quat, sizes = shape_kind(s).solid(s)
    where = f'pos="{_v(center)}"' + ("" if quat is None else f' quat="{_v(quat)}"')
    size = [height if v is None else max(v, thin) for v in sizes]
    return f'<geom name="{name}" type="{kind}" {where} size="{_v(size)}" rgba="0.5 0.5 0.6 0.5"/>'


def _shapes(obstacles: Scene) -> tuple[list, tuple[str, ...]]:
    """The obstacles as shapes and their labels (the scene's names; ``obstacle<k>`` for discs / balls)."""
    return list(obstacles.shapes), obstacles.names


def _inertial(ends: np.ndarray, extra: np.ndarray, floor: float) -> str:
    """Unit mass at the centroid of the body's points, the isotropic inertia of a rod as long as
    their spread (at least ``floor``): ftplan keeps no inertias, the servos are tuned to these."""
    pts = np.vstack([ends.reshape(-1, 3), extra.reshape(-1, 3)])
    c = pts.mean(axis=0)
    ext = max(float(np.linalg.norm(pts - c, axis=1).max()), floor)
    inertia = ext * ext / 12.0
    return f'<inertial pos="{_v(c)}" mass="1" diaginertia="{_v([inertia] * 3)}"/>'


@dataclass(frozen=True)
class _Parts:
    """The pieces of the text: base geoms, per moving body its geoms, the pads."""

    base: list[str]
    bodies: list[list[str]]
    pads: dict[str, float]
    names: tuple[str, ...]


def _element_parts(chain: ArmChain, n: int, thin: float) -> _Parts:
    base: list[str] = []
    bodies: list[list[str]] = [[] for _ in range(n)]
    pads: dict[str, float] = {}
    names = tuple(f"element{e}" for e in range(len(chain.body)))
    for e, name in enumerate(names):
        text, pad = _element_geom(name, chain.ends[e], float(chain.radius[e]), thin)
        pads[name] = pad
        (base if chain.body[e] == 0 else bodies[chain.body[e] - 1]).append(text)
    return _Parts(base, bodies, pads, names)


def _bodies(chain: ArmChain, parts: _Parts, joints: tuple[str, ...], floor: float) -> str:
    """The nested bodies, base to tip, the tool site in the last."""
    n = len(chain.pos)
    out = []
    for k in range(n):
        mine = chain.ends[chain.body == k + 1]
        tool = chain.tool if k == n - 1 else np.zeros(3)
        out.append(f'<body name="body{k + 1}" pos="{_v(chain.pos[k])}" quat="{_v(chain.quat[k])}">'
                   + _inertial(mine, np.vstack([np.zeros(3), tool]), floor)
                   + f'<joint name="{joints[k]}" type="hinge" axis="{_v(chain.axis[k])}"/>' + "".join(parts.bodies[k]))
    out.append(f'<site name="tool" pos="{_v(chain.tool)}" size="{float(floor / 5)!r}"/>')
    return "".join(out) + "</body>" * n


def _pairs(robot: Robot, elements: tuple[str, ...], obstacles: tuple[str, ...], labels: tuple[str, ...],
           self_pairs: np.ndarray, skip: np.ndarray | None) -> tuple[Pair, ...]:
    link = robot.collision_model().link
    el = [f"{link[e]}#{e}" for e in range(len(elements))]
    out = [Pair(elements[e], obstacles[o], "obstacle", el[e], labels[o])
           for e in range(len(elements)) for o in range(len(obstacles)) if skip is None or not skip[e, o]]
    out += [Pair(elements[i], elements[j], "self", el[i], el[j]) for i, j in np.asarray(self_pairs, dtype=int).reshape(-1, 2)]
    if len(out) > MAX_PAIRS:
        raise InvalidInputError(f"the model would check {len(out)} geom pairs; at most {MAX_PAIRS} are simulated (fewer obstacles)")
    return tuple(out)


def mjcf(robot: Robot, obstacles: Scene, self_pairs: np.ndarray, skip: np.ndarray | None, dt: float,
         kp: np.ndarray, kv: np.ndarray) -> Mjcf:
    """The MJCF of ``robot`` among ``obstacles`` (module docstring): gravity off, implicit-in-velocity
    integration (``implicitfast``) with step ``dt`` [s], a position servo per joint with gains
    ``kp``, ``kv`` (n,), and per joint an inactive joint-equality lock (``lock<k>``, switched on by
    the simulation when the joint fails).  ``self_pairs`` (Q, 2) and ``skip`` (E, O: allowed element /
    obstacle pairs, or None) as in :class:`~ftplan.solver.planning.common.Environment`."""
    chain = arm_chain(robot)
    thin = THIN * robot.reach
    parts = _element_parts(chain, robot.n, thin)
    shapes, labels = _shapes(obstacles)
    obst = tuple(f"obstacle{k}" for k in range(len(shapes)))
    joints = tuple(f"joint{k}" for k in range(robot.n))
    height = PLANAR_HEIGHT * robot.reach
    pairs = _pairs(robot, parts.names, obst, labels, self_pairs, skip)
    world = "".join(_shape_geom(nm, s, thin, height) for nm, s in zip(obst, shapes)) + "".join(parts.base)
    contact = "".join(f'<pair geom1="{p.geom1}" geom2="{p.geom2}" condim="1" margin="0" gap="0"/>' for p in pairs)
    solref = f"{float(2 * dt)!r} 1"
    locks = "".join(f'<joint name="lock{k}" joint1="{j}" polycoef="0 0 0 0 0" active="false" solref="{solref}" solimp="0.99 0.999 0.001"/>'
                    for k, j in enumerate(joints))
    servos = "".join(f'<position name="servo{k}" joint="{j}" kp="{float(kp[k])!r}" kv="{float(kv[k])!r}"/>' for k, j in enumerate(joints))
    xml = (f'<mujoco model="ftplan-{robot.kind}"><compiler angle="radian"/>'
           f'<option timestep="{float(dt)!r}" gravity="0 0 0" integrator="implicitfast"/>'
           '<default><geom contype="0" conaffinity="0"/></default>'
           f"<worldbody>{world}{_bodies(chain, parts, joints, 0.05 * robot.reach)}</worldbody>"
           f"<contact>{contact}</contact><equality>{locks}</equality><actuator>{servos}</actuator></mujoco>")
    pads = {**parts.pads, **dict.fromkeys(obst, 0.0)}
    return Mjcf(xml, parts.names, obst, pads, pairs, joints)
