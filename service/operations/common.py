"""What every operation shares: the solver's robot of a request, its task vectors, its obstacles or MoveIt
scene, its failures; list conversions."""

from __future__ import annotations

import base64
import binascii
import math
from typing import TypeAlias

import numpy as np

from ftplan import solver
from ftplan.service import robot_store
from ftplan.service import schemas as S
from ftplan.solver.errors import InvalidInputError
from ftplan.solver.geometry.obstacles import Scene
from ftplan.solver.geometry.planning_scene import AllowedPairs, frames_for, scene_document, scene_from_moveit
from ftplan.solver.geometry.shapes import Shape, shape_from_dict


def _base64(name: str, data: str) -> bytes:
    try:
        return base64.b64decode(data, validate=True)
    except (binascii.Error, ValueError):
        raise solver.InvalidRobotError(f"mesh {name!r} is not valid base64") from None


#: the robot the last request built (in a worker: the request being answered), for the kernel path it reports
LAST_ROBOT: list[solver.Robot] = []


def kernel_path() -> tuple[str, str] | None:
    """(path, why) of the kinematics kernels of the robot the last request built, or None."""
    if not LAST_ROBOT:
        return None
    return solver.kinematics(LAST_ROBOT[0]).kernel_path()


AnyRobot: TypeAlias = S.PresetRobot | S.RegisteredRobot | S.PlanarRobot | S.DHRobot | S.URDFRobot


def build_robot(spec: AnyRobot) -> solver.Robot:
    """The solver's robot from its API description (raises InvalidRobotError; for a registered
    robot: its built model from the store, or UnknownRobotError)."""
    robot = _build_robot(spec)
    LAST_ROBOT[:] = [robot]
    return robot


def _from_description(description: dict) -> solver.Robot:
    return _build_robot(S.RegistrationRequest.model_validate({"robot": description}).robot)


def _build_robot(spec: AnyRobot) -> solver.Robot:
    if isinstance(spec, S.PresetRobot):
        return solver.preset(spec.preset, spec.task)
    if isinstance(spec, S.RegisteredRobot):
        return robot_store.store().robot(spec.robot_id, _from_description)
    if isinstance(spec, S.URDFRobot):  # no mesh_dir: a request cannot make the server read its files
        meshes = None if spec.meshes is None else {name: _base64(name, data) for name, data in spec.meshes.items()}
        return solver.urdf_robot(
            spec.urdf,
            spec.base_link,
            spec.tip_link,
            task=spec.task,
            tool=spec.tool,
            joint_limits=spec.joint_limits,
            allowed_collisions=[(a, b) for a, b in spec.allowed_collisions],
            srdf=spec.srdf,
            name="urdf",
            meshes=meshes,
            mesh_fit=spec.mesh_fit,
        )
    if isinstance(spec, S.PlanarRobot):
        return solver.planar_robot(
            spec.link_lengths, joint_limits=spec.joint_limits, task=spec.task, link_radii=spec.link_radii
        )
    links = [solver.DHLink(lk.a, lk.alpha, lk.d, lk.offset) for lk in spec.links]
    return solver.dh_robot(
        links,
        convention=spec.convention,
        tool=spec.tool,
        joint_limits=spec.joint_limits,
        task=spec.task,
        link_radii=spec.link_radii,
    )


def rows(a: np.ndarray) -> list[list[float]]:
    return np.asarray(a, dtype=float).tolist()


def opt(v: float) -> float | None:
    return None if not math.isfinite(v) else float(v)


def check_target(robot: solver.Robot, target: list[float], what: str = "target") -> np.ndarray:
    x_len = robot.task_kind.x_len
    if len(target) != x_len:
        raise InvalidInputError(f"{what} has {len(target)} values but this robot's {robot.task} task takes {x_len} (m = {robot.m})")
    return np.asarray(target, dtype=float)


def _shape(robot: solver.Robot, k: int, o: S.Obstacle) -> Shape:
    """The solver shape of obstacle k in the robot's workspace (the solver's shape registry,
    :func:`~ftplan.solver.geometry.shapes.shape_from_dict`); InvalidInputError names it."""
    try:
        return shape_from_dict(o.model_dump(), robot.dim)
    except InvalidInputError as exc:
        raise InvalidInputError(f"obstacle {k} ({o.type}): {exc.message}") from None


def moveit_scene(robot: solver.Robot, scene: dict | str, base_pose: S.BasePose | None) -> tuple[Scene, AllowedPairs]:
    """A request's MoveIt scene (a mapping, or scene text) in the robot's base frame: objects in the
    base link's frame (or none) as they are, in ``world`` through ``base_pose``, others refused."""
    doc = scene_document(scene) if isinstance(scene, str) else scene
    pose = None if base_pose is None else (base_pose.position, base_pose.orientation)
    return scene_from_moveit(doc, frames_for(str(getattr(robot, "base_link", "")), pose))


def request_obstacles(
    robot: solver.Robot, req: S.PlanRequest | S.FTWorkspaceRequest | S.TaskLocationsRequest | S.JointConstraintsRequest
) -> tuple[Scene, AllowedPairs | None]:
    """The request's obstacles as a scene (the planner takes one of circles or spheres only as discs /
    balls), or its MoveIt scene with its allowed collision pairs."""
    d = robot.dim
    if req.moveit_scene is not None:
        if req.obstacles:
            raise InvalidInputError("give either obstacles or moveit_scene, not both")
        scene, allowed = moveit_scene(robot, req.moveit_scene, req.base_pose)
        if len(scene) > S.MAX_SCENE_OBSTACLES:
            raise InvalidInputError(f"the MoveIt scene has {len(scene)} primitives; at most {S.MAX_SCENE_OBSTACLES} are accepted")
        if len(scene) and scene.dim != d:
            raise InvalidInputError(f"the MoveIt scene is {scene.dim}-D but the robot's workspace is {d}-D")
        return scene, allowed
    obstacles = req.obstacles
    if all(o.type in ("circle", "sphere") for o in obstacles):
        wrong = [k for k, o in enumerate(obstacles) if len(o.center) != d]
        if wrong:
            kind = "circle" if d == 2 else "sphere"
            raise InvalidInputError(f"obstacles {wrong[:5]} do not match the robot's {d}-D workspace (use {kind}s)")
    return Scene([_shape(robot, k, o) for k, o in enumerate(obstacles)], dim=d), None

def failure_of(robot: solver.Robot | int, f: S.Failure, what: str) -> tuple[int, float | np.ndarray]:
    """(joint, at) or (joint, configuration) of a failure of the request, for the robot or its
    number of joints; InvalidInputError names it."""
    n = robot if isinstance(robot, int) else robot.n
    if (f.at is None) == (f.configuration is None):
        raise InvalidInputError(f"{what} needs exactly one of 'at' (fraction of the nominal path) or 'configuration'")
    if f.joint >= n:
        raise InvalidInputError(f"{what} joint {f.joint} does not exist: the robot has joints 0..{n - 1}")
    if f.configuration is not None and len(f.configuration) != n:
        raise InvalidInputError(f"{what} configuration needs n = {n} joint values")
    return (f.joint, f.at) if f.at is not None else (f.joint, np.array(f.configuration, float))
