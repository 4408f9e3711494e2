"""Robots: planar serial chains and Denavit-Hartenberg spatial chains of revolute joints.

A :class:`Robot` is an immutable description; its kinematics are built by
:mod:`ftplan.solver.kinematics` (CasADi, cached per robot).  Angles are radians everywhere.

Joints are either *limited* (``lower[i] <= theta_i <= upper[i]``) or *continuous*
(``continuous[i]``: the angle lives on the circle, ``lower = -pi``, ``upper = pi`` only
name the chart used for sampling).

Task vectors
------------
=========  ========  ===============================================================
kind       task      x
=========  ========  ===============================================================
planar     position  ``(x, y)`` of the tip (m = 2)
planar     pose      ``(x, y, phi)``, ``phi = sum(theta)`` the tip's absolute angle (m = 3)
dh         position  ``(x, y, z)`` of the tool point (m = 3)
dh         pose      ``(x, y, z, rx, ry, rz)``: tool point and rotation vector of the tool
                     frame (axis * angle, radians) (m = 6)
=========  ========  ===============================================================
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .errors import InvalidRobotError

Task = Literal["position", "pose"]
Convention = Literal["standard", "modified"]

DEG = math.pi / 180.0
#: largest link length / offset accepted (keeps every computation far from overflow)
MAX_LENGTH = 1e6


@dataclass(frozen=True)
class DHLink:
    """One revolute DH link.  Lengths in the robot's length unit, angles in radians.

    Standard convention (Corke's ``SerialLink``): ``A_i = Rz(theta_i + offset) Tz(d) Tx(a) Rx(alpha)``.
    Modified convention (Craig): ``A_i = Rx(alpha) Tx(a) Rz(theta_i + offset) Tz(d)``, where ``a`` and
    ``alpha`` are Craig's ``a_{i-1}``, ``alpha_{i-1}``.
    """

    a: float
    alpha: float
    d: float
    offset: float = 0.0


@dataclass(frozen=True, eq=False)
class Robot:
    """An n-joint revolute serial chain with base at the origin.

    Use :func:`planar_robot`, :func:`dh_robot` or :func:`preset` to build one; they validate.
    """

    name: str
    kind: Literal["planar", "dh"]
    task: Task
    lower: np.ndarray
    upper: np.ndarray
    continuous: np.ndarray
    link_lengths: tuple[float, ...] = ()
    links: tuple[DHLink, ...] = ()
    convention: Convention = "standard"
    tool: tuple[float, float, float] = (0.0, 0.0, 0.0)
    link_radii: tuple[float, ...] | None = None
    key: tuple = field(default=(), compare=False)

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.lower)

    @property
    def m(self) -> int:
        """Task dimension."""
        if self.kind == "planar":
            return 2 if self.task == "position" else 3
        return 3 if self.task == "position" else 6

    @property
    def r(self) -> int:
        """Degree of redundancy ``n - m``."""
        return self.n - self.m

    @property
    def dim(self) -> int:
        """Workspace dimension (2 for planar arms, 3 for spatial ones)."""
        return 2 if self.kind == "planar" else 3

    @property
    def reach(self) -> float:
        """An upper bound of the distance from the base to any point of the arm."""
        if self.kind == "planar":
            return float(sum(self.link_lengths))
        return float(sum(abs(lk.a) + abs(lk.d) for lk in self.links) + float(np.linalg.norm(self.tool)))

    @property
    def limited(self) -> np.ndarray:
        """Boolean mask of limited (non-continuous) joints."""
        return ~self.continuous

    def __hash__(self) -> int:
        return hash(self.key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Robot) and self.key == other.key

    def describe(self) -> dict:
        """Plain-data description (JSON-ready) of the robot's parameters."""
        out: dict = {
            "name": self.name,
            "type": self.kind,
            "task": self.task,
            "n": self.n,
            "m": self.m,
            "joint_limits": [
                None if c else [float(lo), float(hi)]
                for lo, hi, c in zip(self.lower, self.upper, self.continuous)
            ],
        }
        if self.kind == "planar":
            out["link_lengths"] = list(self.link_lengths)
        else:
            out["convention"] = self.convention
            out["links"] = [
                {"a": lk.a, "alpha": lk.alpha, "d": lk.d, "offset": lk.offset} for lk in self.links
            ]
            out["tool"] = list(self.tool)
        if self.link_radii is not None:
            out["link_radii"] = list(self.link_radii)
        return out


def _finite(values: Sequence[float], what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise InvalidRobotError(f"{what} must be finite numbers, got {list(values)}")
    return arr


def _limits(
    n: int, joint_limits: Sequence[Sequence[float] | None] | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lower = np.full(n, -math.pi)
    upper = np.full(n, math.pi)
    continuous = np.ones(n, dtype=bool)
    if joint_limits is None:
        return lower, upper, continuous
    if len(joint_limits) != n:
        raise InvalidRobotError(
            f"joint_limits has {len(joint_limits)} entries but the robot has {n} joints"
        )
    for i, lim in enumerate(joint_limits):
        if lim is None:
            continue
        lo, hi = _finite(lim, f"joint_limits[{i}]")
        if not lo < hi:
            raise InvalidRobotError(f"joint_limits[{i}] = [{lo}, {hi}] needs lo < hi")
        lower[i], upper[i], continuous[i] = lo, hi, False
    return lower, upper, continuous


def _freeze(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


def planar_robot(
    link_lengths: Sequence[float],
    joint_limits: Sequence[Sequence[float] | None] | None = None,
    task: Task = "position",
    name: str = "planar",
    link_radii: Sequence[float] | None = None,
) -> Robot:
    """A planar chain of ``n >= 2`` revolute joints with positive link lengths.

    ``joint_limits`` is ``None`` (all continuous) or one ``[lo, hi]`` (radians) or ``None`` per joint.
    """
    lengths = _finite(link_lengths, "link_lengths")
    n = len(lengths)
    if n < 2:
        raise InvalidRobotError(f"a planar robot needs at least 2 joints, got {n}")
    if np.any(lengths <= 0) or np.any(lengths > MAX_LENGTH):
        raise InvalidRobotError(f"link lengths must be in (0, {MAX_LENGTH:g}], got {list(link_lengths)}")
    if task not in ("position", "pose"):
        raise InvalidRobotError(f"task must be 'position' or 'pose', got {task!r}")
    m = 2 if task == "position" else 3
    if n <= m:
        raise InvalidRobotError(
            f"a planar {task} task (m = {m}) needs more than {m} joints to be redundant, got {n}"
        )
    radii = _radii(link_radii, n)
    lower, upper, continuous = _limits(n, joint_limits)
    key = ("planar", tuple(lengths), tuple(lower), tuple(upper), tuple(continuous), task, radii)
    return Robot(
        name=name,
        kind="planar",
        task=task,
        lower=_freeze(lower),
        upper=_freeze(upper),
        continuous=_freeze(continuous),
        link_lengths=tuple(float(v) for v in lengths),
        link_radii=radii,
        key=key,
    )


def _radii(link_radii: Sequence[float] | None, n_links: int) -> tuple[float, ...] | None:
    if link_radii is None:
        return None
    radii = _finite(link_radii, "link_radii")
    if len(radii) != n_links or np.any(radii < 0):
        raise InvalidRobotError(f"link_radii needs {n_links} non-negative values, got {list(link_radii)}")
    return tuple(float(v) for v in radii)


def dh_robot(
    links: Sequence[DHLink],
    convention: Convention = "standard",
    tool: Sequence[float] = (0.0, 0.0, 0.0),
    joint_limits: Sequence[Sequence[float] | None] | None = None,
    task: Task = "position",
    name: str = "dh",
    link_radii: Sequence[float] | None = None,
) -> Robot:
    """A spatial chain of revolute joints from DH parameters (standard or modified convention).

    ``tool`` is the task point in the last link's frame.  Task ``position`` (m = 3) or ``pose`` (m = 6).
    """
    n = len(links)
    if convention not in ("standard", "modified"):
        raise InvalidRobotError(f"convention must be 'standard' or 'modified', got {convention!r}")
    if task not in ("position", "pose"):
        raise InvalidRobotError(f"task must be 'position' or 'pose', got {task!r}")
    m = 3 if task == "position" else 6
    if n <= m:
        raise InvalidRobotError(
            f"a spatial {task} task (m = {m}) needs more than {m} joints to be redundant, got {n}"
        )
    if n > 12:
        raise InvalidRobotError(f"at most 12 joints are supported, got {n}")
    for i, lk in enumerate(links):
        _finite([lk.a, lk.alpha, lk.d, lk.offset], f"links[{i}]")
        if max(abs(lk.a), abs(lk.d)) > MAX_LENGTH or max(abs(lk.alpha), abs(lk.offset)) > 100:
            raise InvalidRobotError(f"links[{i}]: |a|, |d| must be <= {MAX_LENGTH:g} and |alpha|, |offset| <= 100 rad")
    tool_arr = _finite(tool, "tool")
    if tool_arr.shape == (3,) and np.any(np.abs(tool_arr) > MAX_LENGTH):
        raise InvalidRobotError(f"tool coordinates must be within +-{MAX_LENGTH:g}")
    if tool_arr.shape != (3,):
        raise InvalidRobotError(f"tool must be [x, y, z], got {list(tool)}")
    radii = _radii(link_radii, n + 1)
    lower, upper, continuous = _limits(n, joint_limits)
    frozen_links = tuple(DHLink(float(lk.a), float(lk.alpha), float(lk.d), float(lk.offset)) for lk in links)
    key = (
        "dh",
        convention,
        tuple((lk.a, lk.alpha, lk.d, lk.offset) for lk in frozen_links),
        tuple(tool_arr),
        tuple(lower),
        tuple(upper),
        tuple(continuous),
        task,
        radii,
    )
    return Robot(
        name=name,
        kind="dh",
        task=task,
        lower=_freeze(lower),
        upper=_freeze(upper),
        continuous=_freeze(continuous),
        links=frozen_links,
        convention=convention,
        tool=(float(tool_arr[0]), float(tool_arr[1]), float(tool_arr[2])),
        link_radii=radii,
        key=key,
    )


# --------------------------------------------------------------------------------------------
# Presets
# --------------------------------------------------------------------------------------------

#: Corke's ``mdl_puma560`` (standard DH, SI units), joint limits of the same model (Wang & Chen 1991).
_PUMA560_LINKS = (
    DHLink(a=0.0, alpha=math.pi / 2, d=0.0),
    DHLink(a=0.4318, alpha=0.0, d=0.0),
    DHLink(a=0.0203, alpha=-math.pi / 2, d=0.15005),
    DHLink(a=0.0, alpha=math.pi / 2, d=0.4318),
    DHLink(a=0.0, alpha=-math.pi / 2, d=0.0),
    DHLink(a=0.0, alpha=0.0, d=0.0),
)
_PUMA560_LIMITS_DEG = ((-160, 160), (-45, 225), (-225, 45), (-110, 170), (-100, 100), (-266, 266))
#: tool point on joint 6's axis (z of frame 5), 0.1 m past the wrist centre
PUMA560_TOOL_OFFSET = 0.1

#: Franka Emika Panda, Craig's (modified) DH from the manufacturer's documentation, flange 0.107 m.
_PANDA_LINKS = (
    DHLink(a=0.0, alpha=0.0, d=0.333),
    DHLink(a=0.0, alpha=-math.pi / 2, d=0.0),
    DHLink(a=0.0, alpha=math.pi / 2, d=0.316),
    DHLink(a=0.0825, alpha=math.pi / 2, d=0.0),
    DHLink(a=-0.0825, alpha=-math.pi / 2, d=0.384),
    DHLink(a=0.0, alpha=math.pi / 2, d=0.0),
    DHLink(a=0.088, alpha=math.pi / 2, d=0.0),
)
_PANDA_LIMITS = (
    (-2.8973, 2.8973),
    (-1.7628, 1.7628),
    (-2.8973, 2.8973),
    (-3.0718, -0.0698),
    (-2.8973, 2.8973),
    (-0.0175, 3.7525),
    (-2.8973, 2.8973),
)


def _puma560() -> Robot:
    # Joint 6 rotates about z5; a tool point (0, 0, t) in frame 5 lies on that axis, so the
    # position task depends on joints 1-5 only: the task is posed on those five (r = 2).
    limits = [(lo * DEG, hi * DEG) for lo, hi in _PUMA560_LIMITS_DEG[:5]]
    return dh_robot(
        _PUMA560_LINKS[:5],
        convention="standard",
        tool=(0.0, 0.0, PUMA560_TOOL_OFFSET),
        joint_limits=limits,
        task="position",
        name="puma560",
    )


def _panda() -> Robot:
    return dh_robot(
        _PANDA_LINKS,
        convention="modified",
        tool=(0.0, 0.0, 0.107),
        joint_limits=_PANDA_LIMITS,
        task="pose",
        name="panda",
    )


PRESETS = {
    "planar3": lambda: planar_robot(
        [1.0, 1.0, 1.0], joint_limits=[(-math.pi, math.pi)] * 3, name="planar3"
    ),
    "planar3-100": lambda: planar_robot([100.0, 100.0, 100.0], joint_limits=None, name="planar3-100"),
    "puma560": _puma560,
    "panda": _panda,
}

PRESET_NOTES = {
    "planar3": "planar 3R, links 1, 1, 1 (000, Fig. 1), joints limited to [-pi, pi], tip position task",
    "planar3-100": "planar 3R, links 100, 100, 100, continuous joints (002), tip position task",
    "puma560": "PUMA 560 (Corke's standard DH and limits), joints 1-5, tool point 0.1 m along joint 6's "
    "axis past the wrist centre, position task: 2-D self-motion surfaces (000, Fig. 4)",
    "panda": "Franka Emika Panda (modified DH, manufacturer's limits), flange pose task (r = 1)",
}


def preset(name: str) -> Robot:
    """A robot by preset name: one of :data:`PRESETS`."""
    try:
        return PRESETS[name]()
    except KeyError:
        raise InvalidRobotError(
            f"unknown preset {name!r}; valid presets: {', '.join(sorted(PRESETS))}"
        ) from None


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Wrap angles to ``[-pi, pi)``."""
    a = np.asarray(a, dtype=float)
    return a - (2 * math.pi) * np.floor((a + math.pi) * (0.5 / math.pi))


def joint_difference(robot: Robot, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``b - a`` per joint, wrapped to ``[-pi, pi)`` on continuous joints (the shortest way round)."""
    d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    return np.where(robot.continuous, wrap_angle(d), d)


def normalize(robot: Robot, theta: np.ndarray) -> np.ndarray:
    """Continuous joints wrapped to ``[-pi, pi)``; limited joints unchanged."""
    theta = np.asarray(theta, dtype=float)
    return np.where(robot.continuous, wrap_angle(theta), theta)


def within_limits(robot: Robot, theta: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Boolean (...,) : every limited joint inside ``[lower - tol, upper + tol]``."""
    theta = np.asarray(theta, dtype=float)
    ok = (theta >= robot.lower - tol) & (theta <= robot.upper + tol)
    return np.all(ok | robot.continuous, axis=-1)


def fold_into_limits(robot: Robot, theta: np.ndarray) -> np.ndarray:
    """The same physical configurations with continuous joints wrapped to ``[-pi, pi)`` and limited
    joints that are outside their limits shifted by a multiple of 2 pi into ``[lower, upper]`` where
    that is possible (the smallest value >= lower; values that no shift brings inside stay)."""
    theta = np.asarray(theta, dtype=float)
    two_pi = 2 * math.pi
    inside = (theta >= robot.lower) & (theta <= robot.upper)
    cand = theta + np.ceil((robot.lower - theta) / two_pi) * two_pi
    folded = np.where(inside, theta, np.where(cand <= robot.upper, cand, theta))
    return np.where(robot.continuous, wrap_angle(theta), folded)
