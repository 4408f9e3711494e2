"""ftplan solver: failure-tolerant analysis and planning for kinematically redundant arms.

Pure computation (numpy, CasADi, qpsolvers/OSQP); no HTTP, no pydantic.  The pipeline of the
papers, module by module:

- :mod:`ftplan.solver.robots`       the robot protocol, planar and DH chains, task kinds, joint limits, presets
- :mod:`ftplan.solver.units`        units and limits (DEG, TWO_PI, default step, MAX_JOINTS, ...)
- :mod:`ftplan.solver.kinematics.cache`        the bounded cache of compiled per-robot functions
- :mod:`ftplan.solver.kinematics.model`   CasADi FK / Jacobians (cached), numpy batch FK of joint points
- :mod:`ftplan.solver.kinematics.measures`     k_fm ([joint-constraints], eq. (5)), workspace maps
- :mod:`ftplan.solver.manifolds.components`    self-motion manifolds (``self_motion``): 1-D tracing ([ft-path-planning];
  :mod:`~ftplan.solver.manifolds.tracing`), 2-D spiral ([joint-constraints], eqs. (7)-(10); :mod:`~ftplan.solver.manifolds.spiral`)
- :mod:`ftplan.solver.manifolds.bounds`       NLP extrema -> bounding boxes; interval arithmetic
- :mod:`ftplan.solver.constraints`  critical-task joint constraints ([joint-constraints], Sec. III)
- :mod:`ftplan.solver.geometry.arm`     obstacles, collision checks, sound motion checks
- :mod:`ftplan.solver.planning`     [ft-path-planning]: the pipeline of steps, failure surface, complete grid method, recovery
- :mod:`ftplan.solver.control`      OSQP null-space velocity control inside the joint constraints; locked joints
- :mod:`ftplan.solver.motion`       timed trajectories of a plan's paths (TOPP-RA along the proven polyline; not
  re-exported here: ``from ftplan.solver.motion import time_plan``)
"""

from ftplan.solver.constraints import JointConstraints, joint_constraints, rank_task_locations
from ftplan.solver.control import Trajectory, trajectory
from ftplan.solver.errors import (
    FtplanError,
    InvalidInputError,
    InvalidRobotError,
    InvalidShapeError,
    MissingDependencyError,
    NotGuaranteedError,
    SolverFailedError,
    TimeBudgetExceededError,
    UnreachableTargetError,
)
from ftplan.solver.geometry.obstacles import Obstacles, Scene
from ftplan.solver.geometry.shapes import Box, Capsule, Circle, Cylinder, Rectangle, Sphere
from ftplan.solver.kinematics.cache import CacheInfo, cache_info, clear_cache, robot_cache
from ftplan.solver.kinematics.measures import FailureTolerance, WorkspaceMap, failure_tolerance, workspace_map
from ftplan.solver.kinematics.model import Kinematics, joint_points, kinematics
from ftplan.solver.manifolds.bounds import BoundingBox, bounding_box, manifold_boxes
from ftplan.solver.manifolds.components import self_motion
from ftplan.solver.manifolds.types import Component, SelfMotion
from ftplan.solver.planning import Environment, Plan, PlanOptions, Recovery, plan, recovery_path, recovery_paths
from ftplan.solver.robots import (
    PRESET_NOTES,
    PRESET_TASKS,
    PRESETS,
    DHLink,
    DHRobot,
    PlanarRobot,
    Robot,
    TaskKind,
    dh_robot,
    planar_robot,
    preset,
    urdf_robot,
)
from ftplan.solver.robots.base import CollisionModel

__all__ = [
    "BoundingBox",
    "Box",
    "Capsule",
    "Circle",
    "CollisionModel",
    "Cylinder",
    "Environment",
    "Rectangle",
    "Scene",
    "Sphere",
    "CacheInfo",
    "Component",
    "DHLink",
    "DHRobot",
    "FailureTolerance",
    "FtplanError",
    "InvalidInputError",
    "InvalidRobotError",
    "InvalidShapeError",
    "JointConstraints",
    "Kinematics",
    "MissingDependencyError",
    "NotGuaranteedError",
    "Obstacles",
    "Plan",
    "PlanarRobot",
    "PlanOptions",
    "Recovery",
    "Trajectory",
    "PRESETS",
    "PRESET_NOTES",
    "PRESET_TASKS",
    "Robot",
    "SelfMotion",
    "SolverFailedError",
    "TaskKind",
    "TimeBudgetExceededError",
    "UnreachableTargetError",
    "WorkspaceMap",
    "bounding_box",
    "cache_info",
    "clear_cache",
    "dh_robot",
    "failure_tolerance",
    "joint_constraints",
    "joint_points",
    "kinematics",
    "manifold_boxes",
    "plan",
    "planar_robot",
    "preset",
    "urdf_robot",
    "rank_task_locations",
    "robot_cache",
    "recovery_path",
    "recovery_paths",
    "self_motion",
    "trajectory",
    "workspace_map",
]
