"""What the 3-D figures of spatial plans and recoveries need, computed in the worker from the
solver's robot and obstacles (the drawing itself is :func:`ftplan.service.figures.draw.plan_spatial`,
in the server): the capsule cores of the arm's collision model at poses along a path, the tool
point along it, and the obstacles as API objects.  Lengths in the robot's unit, angles [rad]."""

from __future__ import annotations

from typing import cast

import numpy as np

from ftplan.service import schemas as S
from ftplan.solver import Robot, kinematics
from ftplan.solver.geometry.obstacles import Scene

#: poses of the arm drawn along a path (evenly spaced by sample index, both ends included)
FIGURE_POSES = 5


def obstacles_out(scene: Scene) -> list[S.Obstacle]:
    """The scene's shapes as API obstacles, in order: each shape's plain dict (the solver's shape
    registry, :func:`~ftplan.solver.geometry.shapes.shape_to_dict`) as its schema class."""
    return [cast(S.Obstacle, S.OBSTACLE_MODELS[kind.name].model_validate(kind.to_dict(shape))) for kind, shape in zip(scene.kinds, scene.shapes)]


def arm_sweep(robot: Robot, path: np.ndarray, poses: int = FIGURE_POSES) -> S.ArmSweep:
    """The collision model's capsule cores (E, 2, 3) at up to ``poses`` configurations of ``path``
    (K, n) [rad], and the tool point (first three task coordinates) at every configuration."""
    path = np.asarray(path, dtype=float).reshape(-1, robot.n)
    if not len(path):
        return S.ArmSweep(poses=[], tool_path=[])
    idx = np.unique(np.linspace(0, len(path) - 1, min(len(path), poses)).round().astype(int))
    segments = robot.collision_segments(path[idx])
    tool = kinematics(robot).task_vector(path)[:, :3]
    return S.ArmSweep(poses=segments.tolist(), tool_path=tool.tolist())


def spatial_scene(robot: Robot, obstacles: Scene, path: np.ndarray, recoveries: list[np.ndarray]) -> S.SpatialScene:
    """The figure data of a spatial plan (nominal ``path``) and its recovery paths."""
    model = robot.collision_model()
    names = getattr(robot, "joint_names", None)
    return S.SpatialScene(
        links=list(model.link),
        radii=np.asarray(model.radius, dtype=float).tolist(),
        joint_names=list(names) if names else [f"joint {i}" for i in range(robot.n)],
        reach=float(robot.reach),
        obstacles=obstacles_out(obstacles),
        nominal=arm_sweep(robot, path),
        recoveries=[arm_sweep(robot, p) for p in recoveries],
    )
