"""Panda plans in generated work cells, checked independently of the solver.

For every guaranteed plan, every joint and 11 failure points along the nominal path, the recovery
is checked by a dense check written here: the locked joint stays constant, every joint stays
within the URDF's limits, the arm touches neither the cell's boxes and cylinders nor itself at
joint steps of at most 0.2 degrees, and the last configuration puts the flange at the goal pose.

The check's arm is the Panda's collision primitives (spheres and cylinders) read from the shipped
URDF with ``xml.etree`` (not yourdfpy), placed with the manufacturer's DH frames of
``tests/independent.py`` (the URDF's link frames are those DH frames; checked against the
solver's body frames below) and, for the hand and the fingers, the URDF's fixed and prismatic
joint origins (the fingers at several openings over their limits).  Each primitive's surface is
sampled (spacing ``SPACING``); a point's distance to a box or cylinder obstacle is by clamping,
and self-collision is the distance of one link's surface points to the other link's solid
primitives (both ways), for link pairs that are neither parent and child nor disabled in the
SRDF.  A primitive whose bounding sphere is clear is skipped (distances are 1-Lipschitz).

The cases are those where ``benchmarks/bench_panda_cells.py`` found the planner guaranteeing: the
one pick goal (of 80) that passes the necessary condition, from the start task point, and a short
move (the pose of the cell's start configuration after a joint move of 0.15 rad) from the start
configuration (from the configuration itself no pick goal meets the necessary condition).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pytest
from independent import box_point_distance, cylinder_point_distance, dense, panda_frames, point_at
from scipy.spatial.transform import Rotation

from ftplan.solver import InvalidInputError, kinematics, preset
from ftplan.solver.geometry.obstacles import Scene
from ftplan.solver.geometry.shapes import Box, Cylinder
from ftplan.solver.geometry.work_cells import generate_cell
from ftplan.solver.planning import STATUS_GUARANTEED, STATUS_NC_FAILED, PlanOptions, plan, recovery_path
from ftplan.solver.robots.presets import DATA_DIR

URDF = DATA_DIR / "panda" / "panda_collision.urdf"
SRDF = DATA_DIR / "panda" / "panda.srdf"
#: surface sample spacing of the collision primitives [m]
SPACING = 0.006
#: largest joint step of the densified paths [rad]
DENSE_STEP = math.radians(0.2)
#: finger openings checked, as fractions of the prismatic joints' range
FINGER_FRACTIONS = (0.0, 0.5, 1.0)
SHORT_MOVE = 0.15
OPTIONS = PlanOptions(time_limit_s=60.0, method="surface")
#: (cell kind, seed, goal: "short" or the index of a cell goal, plan from the start configuration?)
CASES = [("table", 1, "short", True), ("table", 4, 3, False)]


# ------------------------------------------------------------------ the URDF and SRDF, read here
def _origin(el: ET.Element | None) -> np.ndarray:
    T = np.eye(4)
    if el is not None:
        T[:3, :3] = Rotation.from_euler("xyz", [float(v) for v in el.get("rpy", "0 0 0").split()]).as_matrix()
        T[:3, 3] = [float(v) for v in el.get("xyz", "0 0 0").split()]
    return T


@dataclass
class Primitive:
    link: str
    kind: str  # "sphere" or "cylinder" (axis = local z)
    origin: np.ndarray  # (4, 4) in the link frame
    radius: float
    length: float
    points: np.ndarray  # (P, 3) surface samples in the primitive's frame

    @property
    def bound(self) -> float:
        """Radius of a sphere about the primitive's origin that holds it."""
        return math.hypot(self.radius, self.length / 2)


def _sphere_points(r: float) -> np.ndarray:
    k = max(8, math.ceil(4 * math.pi * r * r / SPACING**2))
    i = np.arange(k) + 0.5
    z = 1 - 2 * i / k
    phi = i * math.pi * (3 - math.sqrt(5))
    rho = np.sqrt(1 - z * z)
    return r * np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


def _cylinder_points(r: float, length: float) -> np.ndarray:
    ang = np.linspace(0, 2 * math.pi, max(8, math.ceil(2 * math.pi * r / SPACING)), endpoint=False)
    zs = np.linspace(-length / 2, length / 2, max(2, math.ceil(length / SPACING) + 1))
    A, Z = np.meshgrid(ang, zs)
    side = np.stack([r * np.cos(A), r * np.sin(A), Z], axis=-1).reshape(-1, 3)
    caps = []
    for rho in np.linspace(0, r, max(2, math.ceil(r / SPACING) + 1)):
        a = np.linspace(0, 2 * math.pi, max(1, math.ceil(2 * math.pi * rho / SPACING)), endpoint=False)
        for z in (-length / 2, length / 2):
            caps.append(np.stack([rho * np.cos(a), rho * np.sin(a), np.full_like(a, z)], axis=1))
    return np.concatenate([side, *caps])


@dataclass
class Joint:
    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float


def read_panda() -> tuple[list[Primitive], dict[str, Joint], set[frozenset[str]]]:
    """The collision primitives, the joints by child link and the SRDF's disabled link pairs."""
    root = ET.parse(URDF).getroot()
    prims = []
    for link in root.findall("link"):
        for c in link.findall("collision"):
            g = c.find("geometry")
            assert g is not None
            sphere, cyl = g.find("sphere"), g.find("cylinder")
            if sphere is not None:
                r = float(sphere.get("radius", "nan"))
                prims.append(Primitive(link.get("name", ""), "sphere", _origin(c.find("origin")), r, 0.0, _sphere_points(r)))
            elif cyl is not None:
                r, length = float(cyl.get("radius", "nan")), float(cyl.get("length", "nan"))
                prims.append(Primitive(link.get("name", ""), "cylinder", _origin(c.find("origin")), r, length, _cylinder_points(r, length)))
            else:
                raise AssertionError(f"unexpected geometry in {link.get('name')}")
    joints = {}
    for j in root.findall("joint"):
        lim = j.find("limit")
        parent, child = j.find("parent"), j.find("child")
        assert parent is not None and child is not None
        axis = j.find("axis")
        joints[child.get("link", "")] = Joint(
            j.get("name", ""), j.get("type", ""), parent.get("link", ""), child.get("link", ""), _origin(j.find("origin")),
            np.array([float(v) for v in (axis.get("xyz", "1 0 0") if axis is not None else "1 0 0").split()]),
            float(lim.get("lower", "0")) if lim is not None else 0.0, float(lim.get("upper", "0")) if lim is not None else 0.0,
        )
    disabled = {frozenset((d.get("link1", ""), d.get("link2", ""))) for d in ET.parse(SRDF).getroot().findall("disable_collisions")}
    return prims, joints, disabled


PRIMS, JOINTS, DISABLED = read_panda()
ARM_JOINTS = [JOINTS[f"panda_link{k}"] for k in range(1, 8)]
LOWER = np.array([j.lower for j in ARM_JOINTS])
UPPER = np.array([j.upper for j in ARM_JOINTS])


def link_frames(q: np.ndarray, finger: float) -> dict[str, np.ndarray]:
    """World frames of every link at q (7,) [rad]: links 1-7 from the DH table, the others from
    the URDF's joint origins; prismatic joints at ``finger`` (fraction of their range)."""
    dh = panda_frames(q)
    frames = {"panda_link0": np.eye(4), **{f"panda_link{k}": dh[k - 1] for k in range(1, 8)}}
    pending = [j for j in JOINTS.values() if j.child not in frames]
    while pending:
        j = next(j for j in pending if j.parent in frames)
        T = frames[j.parent] @ j.origin
        if j.kind == "prismatic":
            shift = np.eye(4)
            shift[:3, 3] = j.axis * (j.lower + finger * (j.upper - j.lower))
            T = T @ shift
        else:
            assert j.kind == "fixed", j.name
        frames[j.child] = T
        pending.remove(j)
    return frames


def _place(frames: list[dict[str, np.ndarray]], p: Primitive) -> np.ndarray:
    """(K, 4, 4) world frames of a primitive over K configurations."""
    return np.array([f[p.link] for f in frames]) @ p.origin


def _solid_distance(x: np.ndarray, p: Primitive, T: np.ndarray) -> np.ndarray:
    """Distances of points x (..., 3) to the solid primitive p at frame T (4, 4)."""
    if p.kind == "sphere":
        return np.linalg.norm(x - T[:3, 3], axis=-1) - p.radius
    return cylinder_point_distance(x, T[:3, 3], p.radius, p.length, T[:3, :3])


def _obstacle_distance(x: np.ndarray, shape) -> np.ndarray:
    rot = Rotation.from_quat(shape.orientation).as_matrix()
    if isinstance(shape, Box):
        return box_point_distance(x, shape.center, shape.half_extents, rot)
    if isinstance(shape, Cylinder):
        return cylinder_point_distance(x, shape.center, shape.radius, shape.length, rot)
    raise AssertionError(f"unexpected shape {shape}")


def _pairs() -> list[tuple[Primitive, Primitive]]:
    """Primitive pairs of links that may not touch: not parent and child, not disabled."""
    out = []
    for a, pa in enumerate(PRIMS):
        for pb in PRIMS[a + 1:]:
            la, lb = pa.link, pb.link
            neighbours = JOINTS.get(la, None) is not None and JOINTS[la].parent == lb or JOINTS.get(lb) is not None and JOINTS[lb].parent == la
            if la != lb and not neighbours and frozenset((la, lb)) not in DISABLED:
                out.append((pa, pb))
    return out


PAIRS = _pairs()


def gaps(Q: np.ndarray, scene) -> tuple[float, float]:
    """(smallest scene gap, smallest self gap) [m] over the configurations Q (K, 7) and the
    finger openings: sampled surface points against solid obstacles and solid primitives."""
    scene_gap, self_gap = math.inf, math.inf
    for finger in FINGER_FRACTIONS:
        frames = [link_frames(q, finger) for q in Q]
        placed = {id(p): _place(frames, p) for p in PRIMS}
        for p in PRIMS:
            T = placed[id(p)]
            for shape in scene.shapes:
                near = _obstacle_distance(T[:, :3, 3], shape) - p.bound <= 0.0
                if not near.any():
                    scene_gap = min(scene_gap, float(np.min(_obstacle_distance(T[:, :3, 3], shape) - p.bound)))
                    continue
                X = np.einsum("kij,pj->kpi", T[near, :3, :3], p.points) + T[near, None, :3, 3]
                scene_gap = min(scene_gap, float(np.min(_obstacle_distance(X, shape))))
        for pa, pb in PAIRS:
            Ta, Tb = placed[id(pa)], placed[id(pb)]
            centre = np.linalg.norm(Ta[:, :3, 3] - Tb[:, :3, 3], axis=1) - pa.bound - pb.bound
            for k in np.flatnonzero(centre <= 0.0):
                Xa = Ta[k, :3, :3] @ pa.points.T + Ta[k, :3, 3:]
                Xb = Tb[k, :3, :3] @ pb.points.T + Tb[k, :3, 3:]
                d = min(float(np.min(_solid_distance(Xa.T, pb, Tb[k]))), float(np.min(_solid_distance(Xb.T, pa, Ta[k]))))
                self_gap = min(self_gap, d)
    return scene_gap, self_gap


# ------------------------------------------------------------------ paths
def pose(q: np.ndarray) -> np.ndarray:
    """The flange pose (position, rotation vector) at q by the independent DH kinematics."""
    T = panda_frames(q)[-1]
    return np.concatenate([T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_rotvec()])


def short_goal(start: np.ndarray, seed: int) -> np.ndarray:
    """The pose after a joint move of SHORT_MOVE rad from ``start`` in a seeded random direction
    (the first that stays within the limits)."""
    rng = np.random.default_rng([seed, 7])
    while True:
        d = rng.normal(size=7)
        q = start + SHORT_MOVE * d / np.linalg.norm(d)
        if np.all(q >= LOWER) and np.all(q <= UPPER):
            return pose(q)


# ------------------------------------------------------------------ tests
def test_urdf_link_frames_are_the_dh_frames():
    """The URDF link frames the check places primitives with equal the solver's body frames, and
    the flange equals the solver's pose task vector, on random configurations."""
    robot = preset("panda")
    kin = kinematics(robot)
    Q = np.random.default_rng(3).uniform(LOWER, UPPER, (6, 7))
    B = robot.body_frames(Q)
    for q, bodies in zip(Q, B):
        frames = link_frames(q, 0.0)
        for k in range(1, 8):
            assert np.allclose(frames[f"panda_link{k}"], bodies[k], atol=1e-12)
        assert np.allclose(pose(q)[:3], kin.task_vector(q[None])[0][:3], atol=1e-12)
    assert len(PRIMS) == 39 and len(PAIRS) > 20


def test_the_check_sees_collisions():
    """The dense check is not vacuous: a small box at a sphere of link 4 and a folded arm are found."""
    q = np.array([0.0, 0.0, 0.0, -0.1, 0.0, 0.0, 0.0])
    sphere = next(p for p in PRIMS if p.link == "panda_link4" and p.kind == "sphere")
    at = _place([link_frames(q, 0.0)], sphere)[0, :3, 3] + np.array([0.0, 0.0, sphere.radius])

    hit = Scene([Box(at, np.array([0.01, 0.01, 0.01]), np.array([0.0, 0.0, 0.0, 1.0]))])
    assert gaps(q[None], hit)[0] <= 0
    folded = np.array([0.0, 1.2, 0.0, -3.0, 0.0, 3.7, 0.0])  # the hand folded back onto link 0-2
    assert gaps(folded[None], Scene([], dim=3))[1] <= 0


def _check_recovery(rec, p, j: int, s: float, goal: np.ndarray, scene) -> None:
    q0 = point_at(p.path, s)
    assert rec.locked_joint == j and abs(rec.locked_value - q0[j]) < 1e-9
    assert np.max(np.abs(rec.path[0] - q0)) < 1e-6
    assert np.all(rec.path[:, j] == rec.locked_value)
    assert np.all(rec.path >= LOWER - 1e-9) and np.all(rec.path <= UPPER + 1e-9)
    scene_gap, self_gap = gaps(dense(rec.path, DENSE_STEP), scene)
    assert scene_gap > 0 and self_gap > 0, (j, s, scene_gap, self_gap)
    T = panda_frames(rec.path[-1])[-1]
    assert np.linalg.norm(T[:3, 3] - goal[:3]) < 1e-6
    assert np.allclose(T[:3, :3], Rotation.from_rotvec(goal[3:]).as_matrix(), atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize(("kind", "seed", "which", "from_configuration"), CASES)
def test_panda_cell_plan_recovers_from_every_failure(kind, seed, which, from_configuration):
    robot = preset("panda")
    cell = generate_cell(robot, kind, seed, goals=4)
    goal = short_goal(cell.start_configuration, seed) if which == "short" else cell.goals[which]
    if from_configuration:
        p = plan(robot, None, goal, cell.scene, OPTIONS, start_configuration=cell.start_configuration)
    else:
        p = plan(robot, pose(cell.start_configuration), goal, cell.scene, OPTIONS)
    assert p.status == STATUS_GUARANTEED, p.reason
    if from_configuration:
        assert np.array_equal(p.path[0], cell.start_configuration)
    else:
        assert np.allclose(pose(p.path[0]), pose(cell.start_configuration), atol=1e-6)
    assert np.all(p.path >= LOWER - 1e-9) and np.all(p.path <= UPPER + 1e-9)
    assert min(gaps(dense(p.path, DENSE_STEP), cell.scene)) > 0
    for j in range(robot.n):
        for s in np.linspace(0.0, 1.0, 11):
            _check_recovery(recovery_path(p, j, at=float(s)), p, j, float(s), goal, cell.scene)


def test_panda_pick_from_the_start_configuration_is_not_guaranteed():
    """A pick goal of a table cell from the cell's start joint state: the necessary condition
    fails for that configuration, the plan says so, and no recovery is offered."""
    robot = preset("panda")
    cell = generate_cell(robot, "table", 0, goals=1)
    p = plan(robot, None, cell.goals[0], cell.scene, OPTIONS, start_configuration=cell.start_configuration)
    assert p.status == STATUS_NC_FAILED
    assert "start configuration" in p.reason and "locked" in p.reason
    with pytest.raises(InvalidInputError, match="not guaranteed|no failure surface"):
        recovery_path(p, 0, at=0.5)
