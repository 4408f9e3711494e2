"""Robots: the :class:`Robot` protocol and its implementations (planar chains, DH chains, URDF chains), presets.

A robot is an immutable description; its CasADi kinematics are built by
:mod:`ftplan.solver.kinematics` (cached per robot).  Angles are radians everywhere.  See
:mod:`ftplan.solver.robots.base` for what a robot provides and :mod:`ftplan.solver.robots.tasks`
for the task vectors (planar position/pose, spatial position/pose).
"""

from ..units import DEG, MAX_LENGTH
from .base import Robot, Task, fold_into_limits, joint_difference, normalize, within_limits, wrap_angle
from .dh import Convention, DHLink, DHRobot, dh_robot
from .planar import PlanarRobot, planar_robot
from .presets import PRESET_NOTES, PRESET_TASKS, PRESETS, PUMA560_TOOL_OFFSET, preset
from .tasks import Chain, TaskKind, matrix_to_rotation_vector, rotation_vector_to_matrix, task_kind
from .urdf import URDFRobot, urdf_robot

__all__ = [
    "DEG",
    "MAX_LENGTH",
    "PRESETS",
    "PRESET_NOTES",
    "PRESET_TASKS",
    "PUMA560_TOOL_OFFSET",
    "Chain",
    "Convention",
    "DHLink",
    "DHRobot",
    "PlanarRobot",
    "Robot",
    "Task",
    "TaskKind",
    "URDFRobot",
    "dh_robot",
    "fold_into_limits",
    "joint_difference",
    "matrix_to_rotation_vector",
    "normalize",
    "planar_robot",
    "preset",
    "rotation_vector_to_matrix",
    "task_kind",
    "urdf_robot",
    "within_limits",
    "wrap_angle",
]
