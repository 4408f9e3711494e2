"""A memo of results: joint constraints and self-motion manifolds are expensive and reused across
failure simulations.  It holds *results* per (robot, task points / target), not compiled functions
(those are in the robot cache of :mod:`ftplan.solver.cache`), so it is a separate LRU of
``_CACHE_SIZE`` entries, safe to use from several threads.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import numpy as np

from ..constraints import JointConstraints, joint_constraints
from ..manifolds import SelfMotion, self_motion
from ..robots import Robot

_CACHE: OrderedDict = OrderedDict()
_CACHE_LOCK = threading.Lock()
_CACHE_SIZE = 64


def _cached(key: tuple, make):
    with _CACHE_LOCK:
        if key in _CACHE:
            _CACHE.move_to_end(key)
            return _CACHE[key]
    value = make()
    with _CACHE_LOCK:
        _CACHE[key] = value
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return value


def cached_joint_constraints(robot: Robot, task_points: np.ndarray) -> JointConstraints:
    """:func:`ftplan.solver.constraints.joint_constraints`, memoized per (robot, points)."""
    pts = np.ascontiguousarray(task_points, dtype=float)
    return _cached(("jc", robot.key, pts.shape, pts.tobytes()), lambda: joint_constraints(robot, pts))


def cached_self_motion(robot: Robot, target: np.ndarray) -> SelfMotion:
    """:func:`ftplan.solver.manifolds.self_motion` (default step), memoized per (robot, target)."""
    x = np.ascontiguousarray(target, dtype=float)
    return _cached(("sm", robot.key, x.tobytes()), lambda: self_motion(robot, x))
