"""Generated work cells for spatial arms: a table, a shelf, a bin or a wall in front of the arm,
with a collision-free start joint state and goal configurations in the places a pick task puts the
hand.

The cells are sized for a 7-DOF arm of the Panda's size (base at the origin, z up, reach about
0.85 m); lengths are metres.  Everything is drawn from ``numpy.random.default_rng(seed)``, so a
(robot, kind, seed) triple always gives the same cell.

What each kind holds (all boxes and cylinders, :mod:`ftplan.solver.geometry.shapes`):

- ``table``: a table top (0.04 m slab) 0.35-0.95 m in front, its top at z in [0, 0.1], with one to
  three cans (cylinders) and blocks (boxes) on it; goals above the table, tool axis pointing down.
- ``shelf``: a shelf 0.6-0.75 m in front (back, two sides, three boards); goals inside a
  compartment, tool axis pointing into the shelf (+x).
- ``bin``: an open bin (bottom and four walls) beside the arm's front; goals inside it, tool axis
  pointing down.
- ``wall``: a table with a wall along one side of the cell; goals above the table.

The start is a configuration near a home pose (the Panda's ready pose for 7-joint arms whose limits
hold it and where it is free, else a free configuration with the tool near ``HOME_TOOL``), perturbed by up to ``START_NOISE_RAD`` per joint, and
the goals are inverse-kinematics solutions of target tool frames in the cell's goal region (damped
Newton from seeds near the start, the solution nearest the start kept).  Every start and goal has a
clearance of at least ``MIN_CLEARANCE`` under :class:`ftplan.solver.planning.common.Environment`
(the scene and the arm's own links).  The goal *configurations* are returned; the goal task
vectors are their forward kinematics for the robot's task (position, axis or pose), so the same
cell serves every task kind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ftplan.solver.errors import InvalidInputError
from ftplan.solver.geometry.obstacles import Scene
from ftplan.solver.geometry.shapes import Box, Cylinder, Shape
from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.manifolds.seeding import random_configurations
from ftplan.solver.robots import Robot
from ftplan.solver.robots.base import within_limits

#: the kinds of generated cell
CELL_KINDS = ("table", "shelf", "bin", "wall")
#: the smallest clearance [m] of a generated start or goal configuration
MIN_CLEARANCE = 0.01
#: the largest perturbation [rad] of each joint of the start around the home pose
START_NOISE_RAD = 0.2
#: the Panda's ready pose [rad] (franka_ros), the home of 7-joint arms whose limits hold it
READY_7 = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
#: the tool point [m] of the home pose of arms other than the Panda (near the Panda's ready pose's)
HOME_TOOL = (0.3, 0.0, 0.5)
#: target frames tried per requested goal before the generator gives up on it
_TRIES_PER_GOAL = 60
#: inverse-kinematics seeds per target frame
_SEEDS = 16


@dataclass(frozen=True)
class Region:
    """Where the goals of a cell lie: tool points in the axis-aligned box ``[lo, hi]`` [m] with the
    tool axis ``approach`` (unit, 3) turned by a random angle about it."""

    lo: np.ndarray
    hi: np.ndarray
    approach: np.ndarray


@dataclass(frozen=True)
class Cell:
    """A generated cell: its ``scene`` (named boxes and cylinders), the ``start_configuration``
    (n,) [rad] and ``goal_configurations`` (k, n) [rad] of ``robot``; ``goals`` (k, m) are the goal
    task vectors (forward kinematics for the robot's task)."""

    kind: str
    seed: int
    scene: Scene
    start_configuration: np.ndarray
    goal_configurations: np.ndarray
    goals: np.ndarray
    description: str


def _box(center, half, yaw: float = 0.0) -> Box:
    q = np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    return Box(np.asarray(center, float), np.asarray(half, float), q)


def _upright_cylinder(center, radius: float, length: float) -> Cylinder:
    return Cylinder(np.asarray(center, float), float(radius), float(length))


def _table(rng: np.random.Generator) -> tuple[list[tuple[str, Shape]], Region, str]:
    top = float(rng.uniform(0.0, 0.1))
    x0, y0 = float(rng.uniform(0.55, 0.65)), float(rng.uniform(-0.1, 0.1))
    shapes: list[tuple[str, Shape]] = [("table", _box([x0, y0, top - 0.02], [0.3, 0.5, 0.02]))]
    for k in range(int(rng.integers(1, 4))):
        x, y = float(rng.uniform(x0 - 0.15, x0 + 0.25)), float(rng.uniform(y0 - 0.4, y0 + 0.4))
        if rng.random() < 0.5:
            h = float(rng.uniform(0.06, 0.14))
            shapes.append((f"can{k}", _upright_cylinder([x, y, top + h / 2], rng.uniform(0.025, 0.045), h)))
        else:
            half = rng.uniform([0.02, 0.02, 0.02], [0.05, 0.05, 0.06])
            shapes.append((f"block{k}", _box([x, y, top + half[2]], half, float(rng.uniform(-math.pi, math.pi)))))
    region = Region(np.array([x0 - 0.2, y0 - 0.35, top + 0.16]), np.array([x0 + 0.1, y0 + 0.35, top + 0.3]), np.array([0.0, 0.0, -1.0]))
    return shapes, region, f"a table top at z = {top:.3f} m with {len(shapes) - 1} object(s) on it"


def _shelf(rng: np.random.Generator) -> tuple[list[tuple[str, Shape]], Region, str]:
    x0 = float(rng.uniform(0.6, 0.75))  # the shelf's front edge
    y0 = float(rng.uniform(-0.15, 0.15))
    depth, half_w, t = 0.3, 0.4, 0.015
    boards = [0.1, float(rng.uniform(0.4, 0.5)), 0.85]
    shapes: list[tuple[str, Shape]] = [("back", _box([x0 + depth + t, y0, 0.45], [t, half_w, 0.45]))]
    for side, s in (("left", 1.0), ("right", -1.0)):
        shapes.append((f"side_{side}", _box([x0 + depth / 2, y0 + s * (half_w + t), 0.45], [depth / 2 + t, t, 0.45])))
    for k, z in enumerate(boards):
        shapes.append((f"board{k}", _box([x0 + depth / 2, y0, z], [depth / 2 + t, half_w, t])))
    k = int(rng.integers(0, 2))  # the lower or the upper compartment
    zlo, zhi = boards[k] + 0.12, boards[k + 1] - 0.12
    region = Region(np.array([x0 - 0.15, y0 - 0.2, zlo]), np.array([x0 + 0.03, y0 + 0.2, max(zhi, zlo)]), np.array([1.0, 0.0, 0.0]))
    return shapes, region, f"a shelf {x0:.2f} m in front, boards at z = {', '.join(f'{b:.2f}' for b in boards)} m"


def _bin(rng: np.random.Generator) -> tuple[list[tuple[str, Shape]], Region, str]:
    side = 1.0 if rng.random() < 0.5 else -1.0
    x0, y0 = float(rng.uniform(0.45, 0.55)), side * float(rng.uniform(0.25, 0.35))
    z0, hx, hy, h, t = float(rng.uniform(0.0, 0.1)), 0.15, 0.12, 0.12, 0.01
    shapes: list[tuple[str, Shape]] = [
        ("bin_bottom", _box([x0, y0, z0 - t], [hx + t, hy + t, t])),
        ("bin_front", _box([x0 + hx + t, y0, z0 + h / 2], [t, hy + t, h / 2])),
        ("bin_back", _box([x0 - hx - t, y0, z0 + h / 2], [t, hy + t, h / 2])),
        ("bin_left", _box([x0, y0 + hy + t, z0 + h / 2], [hx, t, h / 2])),
        ("bin_right", _box([x0, y0 - hy - t, z0 + h / 2], [hx, t, h / 2])),
    ]
    region = Region(np.array([x0 - 0.06, y0 - 0.05, z0 + h + 0.1]), np.array([x0 + 0.06, y0 + 0.05, z0 + h + 0.2]), np.array([0.0, 0.0, -1.0]))
    return shapes, region, f"an open bin at ({x0:.2f}, {y0:.2f}) m, {h:.2f} m high"


def _wall(rng: np.random.Generator) -> tuple[list[tuple[str, Shape]], Region, str]:
    shapes, region, text = _table(rng)
    side = 1.0 if rng.random() < 0.5 else -1.0
    y = side * float(rng.uniform(0.55, 0.7))
    shapes.append(("wall", _box([0.3, y, 0.5], [0.8, 0.02, 0.6])))
    return shapes, region, f"{text}, a wall at y = {y:.2f} m"


_KINDS = {"table": _table, "shelf": _shelf, "bin": _bin, "wall": _wall}


def _home(robot: Robot, env) -> np.ndarray:
    """The Panda's ready pose when the limits hold it and it is free in ``env``; else, among 2,000
    uniform configurations (fixed seed), the free one whose tool point is nearest ``HOME_TOOL``."""
    ready = np.array(READY_7)
    if robot.n == 7 and bool(within_limits(robot, ready[None])[0]) and env.clearance(ready[None])[0] >= 2 * MIN_CLEARANCE:
        return ready
    Q = random_configurations(robot, 2000, np.random.default_rng(0))
    free = Q[env.clearance(Q) >= 2 * MIN_CLEARANCE]
    if not len(free):
        raise InvalidInputError("no collision-free configuration found for this arm in this cell")
    tool = kinematics(robot).task_vector(free)[:, :3]
    return free[int(np.argmin(np.linalg.norm(tool - np.array(HOME_TOOL), axis=1)))]


def _frame(approach: np.ndarray, yaw: float) -> np.ndarray:
    """A rotation whose z-axis is ``approach``, turned by ``yaw`` about it."""
    z = approach / np.linalg.norm(approach)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.stack([c * x + s * y, -s * x + c * y, z], axis=1)


def _target(robot: Robot, p: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The task vector of the tool frame (p, R) for the robot's task kind."""
    kind = robot.task_kind.name
    if kind == "position":
        return p
    if kind == "axis":
        return np.concatenate([p, R[:, 2]])
    return np.concatenate([p, Rotation.from_matrix(R).as_rotvec()])  # robust at angle pi (tool down)


def generate_cell(robot: Robot, kind: str, seed: int = 0, goals: int = 4) -> Cell:
    """A generated cell of ``kind`` (one of :data:`CELL_KINDS`) for the spatial ``robot``, with up
    to ``goals`` (1-32) goal configurations (fewer when the region is hard to reach without
    collision; none is an :class:`InvalidInputError`).  Raises :class:`InvalidInputError` for a
    planar robot, an unknown kind or a goal count out of range."""
    if kind not in _KINDS:
        raise InvalidInputError(f"unknown cell kind {kind!r}; the kinds are {', '.join(CELL_KINDS)}")
    if robot.dim != 3:
        raise InvalidInputError("generated cells are for spatial arms; this robot is planar")
    if not 1 <= goals <= 32:
        raise InvalidInputError(f"goals must be between 1 and 32, got {goals}")
    from ftplan.solver.planning.common import Environment  # the planner's clearance; planning imports nothing from here

    rng = np.random.default_rng(seed)
    named, region, text = _KINDS[kind](rng)
    scene = Scene([s for _, s in named], names=[n for n, _ in named])
    env = Environment(robot, scene)
    kin = kinematics(robot)
    home = _home(robot, env)
    start = None
    for _ in range(200):
        q = np.clip(home + rng.uniform(-START_NOISE_RAD, START_NOISE_RAD, robot.n), robot.lower, robot.upper)
        if env.clearance(q[None])[0] >= MIN_CLEARANCE:
            start = q
            break
    if start is None:
        raise InvalidInputError(f"no collision-free start near the home pose in this {kind} cell (seed {seed})")
    found: list[np.ndarray] = []
    for _ in range(goals * _TRIES_PER_GOAL):
        if len(found) == goals:
            break
        p = region.lo + (region.hi - region.lo) * rng.random(3)
        R = _frame(region.approach, float(rng.uniform(-math.pi, math.pi)))
        x = _target(robot, p, R)
        xp = kin.target_param(x)
        seeds = start + rng.normal(0.0, 0.5, (_SEEDS, robot.n))
        seeds[0] = start
        sols = kin.newton_ik_many(seeds, xp)
        err = np.linalg.norm(kin.residuals(sols, xp), axis=1)
        ok = np.isfinite(err) & (err < 1e-9) & within_limits(robot, sols)
        if not ok.any():
            continue
        sols = sols[ok]
        sols = sols[np.argsort(np.linalg.norm(sols - start, axis=1))]
        clear = env.clearance(sols)
        good = np.flatnonzero(clear >= MIN_CLEARANCE)
        if len(good):
            found.append(sols[good[0]])
    if not found:
        raise InvalidInputError(f"no collision-free goal configuration found in this {kind} cell (seed {seed})")
    G = np.array(found)
    return Cell(kind, seed, scene, start, G, kin.task_vector(G), text)
