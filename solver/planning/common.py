"""Helpers shared by the planners: clearances of configurations, the box lemma, polylines.

The box lemma: ``lever_arms[i]`` bounds the distance from joint i's axis to any distal arm point,
so a straight joint-space motion from a to b displaces no arm point by more than
``sum_i lever_arms[i] |b_i - a_i|``.  A box of configurations is therefore collision-free if one
configuration in it has clearance greater than ``sum_i lever_arms[i] W_i`` (``W`` the box widths).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..geometry import Obstacles, clearance
from ..kinematics import joint_points, kinematics
from ..robots import Robot


def points_fn(robot: Robot) -> Callable[[np.ndarray], np.ndarray]:
    """Configurations (K, n) -> arm polyline points (K, P, d), for the sound motion checks."""
    return lambda th: joint_points(robot, th)


def link_radii(robot: Robot) -> np.ndarray | None:
    """Radius [length] per segment of :func:`ftplan.solver.kinematics.joint_points`'s polyline
    (None: lines): the robot's :meth:`~ftplan.solver.robots.base.Robot.segment_radii`."""
    return robot.segment_radii()


def clearances(robot: Robot, thetas: np.ndarray, obstacles: Obstacles) -> np.ndarray:
    """(K, n) configurations -> (K,) clearance [length] of the arm to the obstacles (> 0: free;
    infinite without obstacles)."""
    if len(obstacles) == 0:
        return np.full(len(thetas), np.inf)
    return clearance(joint_points(robot, thetas), obstacles, link_radii(robot))


def box_free(robot: Robot, corners: np.ndarray, corner_clear: np.ndarray) -> np.ndarray:
    """(R, M, n) configurations per region and their clearances (R, M) -> (R,) bool: the box they
    span is proven free by the box lemma (module docstring)."""
    lever = kinematics(robot).lever_arms
    W = corners.max(axis=1) - corners.min(axis=1)
    need = W @ lever
    return np.max(corner_clear, axis=1) > need


def densify(pts: np.ndarray, step: float) -> np.ndarray:
    """The polyline ``pts`` with every segment cut into pieces no longer than ``step`` [rad]
    (Euclidean in joint space); the given vertices are kept."""
    out = [pts[:1]]
    for a, b in zip(pts[:-1], pts[1:]):
        m = max(1, math.ceil(float(np.linalg.norm(b - a)) / step))
        u = np.linspace(0, 1, m + 1)[1:, None]
        out.append(a + u * (b - a))
    return np.concatenate(out)


def point_on_path(path: np.ndarray, s: float) -> tuple[np.ndarray, int, float]:
    """Point at arc-length fraction s in [0, 1] of a polyline; returns (point, segment index,
    local parameter in the segment)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    total = seg.sum()
    if total == 0:
        return path[0].copy(), 0, 0.0
    target = s * total
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    i = int(np.clip(np.searchsorted(cum, target, side="right") - 1, 0, len(seg) - 1))
    u = 0.0 if seg[i] == 0 else min(max((target - cum[i]) / seg[i], 0.0), 1.0)
    return path[i] + u * (path[i + 1] - path[i]), i, u


def nearest_on_path(path: np.ndarray, q: np.ndarray) -> tuple[float, int, float]:
    """The point of the polyline ``path`` nearest to q: (distance [rad], segment index i, local
    parameter u in [0, 1]); a one-vertex path is its vertex (0, 0.0)."""
    pairs = list(zip(path[:-1], path[1:])) if len(path) > 1 else [(path[0], path[0])]
    best = (np.inf, 0, 0.0)
    for i, (a, b) in enumerate(pairs):
        ab = b - a
        u = float(np.clip(np.dot(q - a, ab) / max(np.dot(ab, ab), 1e-300), 0, 1))
        dist = float(np.linalg.norm(a + u * ab - q))
        if dist < best[0]:
            best = (dist, i, u)
    return best
