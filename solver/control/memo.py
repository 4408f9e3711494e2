"""A memo of results: joint constraints and self-motion manifolds are expensive and reused across
failure simulations.  It holds *results* per (robot, task points / target), not compiled functions
(those are in the robot cache of :mod:`ftplan.solver.kinematics.cache`), so it is a separate
:class:`~ftplan.solver.kinematics.cache.LRU` of :data:`MEMO_SIZE` entries, safe to use from several threads.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Any

import numpy as np

from ftplan.solver.constraints import JointConstraints, joint_constraints
from ftplan.solver.kinematics.cache import LRU
from ftplan.solver.manifolds.components import self_motion
from ftplan.solver.manifolds.types import SelfMotion
from ftplan.solver.robots import Robot

#: results kept (joint constraints and self-motion manifolds together)
MEMO_SIZE = 64
_MEMO: LRU[Hashable, Any] = LRU(MEMO_SIZE)


def _cached(key: Hashable, make: Callable[[], Any]) -> Any:
    return _MEMO.get_or_build(key, make)


def cached_joint_constraints(robot: Robot, task_points: np.ndarray) -> JointConstraints:
    """:func:`ftplan.solver.constraints.joint_constraints`, memoized per (robot, points)."""
    pts = np.ascontiguousarray(task_points, dtype=float)
    return _cached(("jc", robot.key, pts.shape, pts.tobytes()), lambda: joint_constraints(robot, pts))


def cached_self_motion(robot: Robot, target: np.ndarray) -> SelfMotion:
    """:func:`ftplan.solver.manifolds.components.self_motion` (default step), memoized per (robot, target)."""
    x = np.ascontiguousarray(target, dtype=float)
    return _cached(("sm", robot.key, x.tobytes()), lambda: self_motion(robot, x))
