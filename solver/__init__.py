"""ftplan solver: failure-tolerant analysis and planning for kinematically redundant arms.

Pure computation (numpy, CasADi, qpsolvers/OSQP); no HTTP, no pydantic.  The pipeline of the
papers, module by module:

- :mod:`solver.robots`       robots, joint limits, presets
- :mod:`solver.kinematics`   CasADi FK / Jacobians (cached), numpy batch FK of joint points
- :mod:`solver.measures`     k_fm (000, eq. (5)), workspace maps
- :mod:`solver.manifolds`    self-motion manifolds: 1-D tracing, 2-D spiral (000, eqs. (7)-(10))
- :mod:`solver.bounds`       NLP extrema -> bounding boxes; interval arithmetic
- :mod:`solver.constraints`  critical-task joint constraints (000, Sec. III)
- :mod:`solver.geometry`     obstacles, collision checks, sound motion checks
"""

from .bounds import BoundingBox, bounding_box, manifold_boxes
from .constraints import JointConstraints, joint_constraints, rank_task_locations
from .errors import (
    FtplanError,
    InvalidInputError,
    InvalidRobotError,
    SolverFailedError,
    TimeBudgetExceededError,
    UnreachableTargetError,
)
from .kinematics import Kinematics, joint_points, kinematics
from .manifolds import Component, SelfMotion, self_motion
from .measures import FailureTolerance, WorkspaceMap, failure_tolerance, workspace_map
from .robots import PRESET_NOTES, PRESETS, DHLink, Robot, dh_robot, planar_robot, preset

__all__ = [
    "BoundingBox",
    "Component",
    "DHLink",
    "FailureTolerance",
    "FtplanError",
    "InvalidInputError",
    "InvalidRobotError",
    "JointConstraints",
    "Kinematics",
    "PRESETS",
    "PRESET_NOTES",
    "Robot",
    "SelfMotion",
    "SolverFailedError",
    "TimeBudgetExceededError",
    "UnreachableTargetError",
    "WorkspaceMap",
    "bounding_box",
    "dh_robot",
    "failure_tolerance",
    "joint_constraints",
    "joint_points",
    "kinematics",
    "manifold_boxes",
    "planar_robot",
    "preset",
    "rank_task_locations",
    "self_motion",
    "workspace_map",
]
