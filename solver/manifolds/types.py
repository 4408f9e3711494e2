"""The self-motion manifold's result types: :class:`Component` (one connected component of a
pre-image: samples along a 1-D curve, a 2-D spiral's samples, or an isolated point) and
:class:`SelfMotion` (all components of one target, :func:`ftplan.solver.manifolds.components.self_motion`).

Samples are reported with continuous joints wrapped to ``[-pi, pi)``; :meth:`Component.unwrapped`
gives them in one continuous chart along the curve.  Lengths are Euclidean in joint space.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ftplan.solver.robots import Robot, joint_difference
from ftplan.solver.units import TWO_PI

__all__ = ["Component", "SelfMotion"]


@dataclass
class Component:
    """One connected component of a pre-image.

    ``samples`` (N, n) ordered along the curve (1-D) or in spiral order (2-D); ``closed`` for a
    loop (the last sample connects back to the first); ``length_deg`` is the polyline length in
    degrees (1-D; for 2-D the spiral's length; 0 for a point); ``max_error`` the largest task error
    of a sample; ``dimension`` = r, or 0 for an isolated point (one sample); ``step`` the joint-space
    step used [rad]; ``ends_at_limit`` which ends of an open curve stopped at a joint limit (rather
    than at a singularity).
    """

    samples: np.ndarray
    closed: bool
    length_deg: float
    max_error: float
    dimension: int
    step: float
    in_limits: np.ndarray | None = None
    ends_at_limit: tuple[bool, bool] = (False, False)

    def unwrapped(self, robot: Robot) -> np.ndarray:
        """Samples in one continuous chart: continuous joints unwrapped along the sample order."""
        s = self.samples.copy()
        if self.dimension == 1 and len(s) > 1:
            d = joint_difference(robot, s[:-1], s[1:])
            s = s[0] + np.concatenate([np.zeros((1, robot.n)), np.cumsum(d, axis=0)])
        return s

    def winding(self, robot: Robot) -> np.ndarray:
        """Per joint, how many times a closed 1-D component winds around the circle (0 if open)."""
        if not self.closed or self.dimension != 1:
            return np.zeros(robot.n, dtype=int)
        u = self.unwrapped(robot)
        total = u[-1] - u[0] + joint_difference(robot, self.samples[-1], self.samples[0])
        return np.rint(total / TWO_PI).astype(int)


@dataclass
class SelfMotion:
    """All components of the pre-image of ``target`` (timings in ms)."""

    robot: Robot
    target: np.ndarray
    components: list[Component]
    timing_ms: float
    seeds: int
    xp: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))

    @property
    def total_length_deg(self) -> float:
        return float(sum(c.length_deg for c in self.components))

    @property
    def max_error(self) -> float:
        return max((c.max_error for c in self.components), default=0.0)
