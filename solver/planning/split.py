"""Proofs that no connected part of the goal self-motion manifold meets every failure hyperplane.

the path-planning paper's necessary condition ("A Computational Feasibility Study of Failure-Tolerant Path Planning",
eq. (6)) asks for one collision-free *connected* part gamma_g of M_g = f^{-1}(x_g) (within the
joint limits) that every failure hyperplane ``H_j(theta_s) = {theta_j = theta_s,j}`` meets: a
failure surface ends on a connected goal curve.  The exclusion proofs of
:mod:`ftplan.solver.planning.exclusion` show that one hyperplane misses M_g altogether.  This
module proves the weaker, but as fatal, fact that the hyperplanes meet M_g on parts that are not
connected to each other:

1. *A cut.*  For a joint i and a value c inside its limits, no configuration with ``theta_i = c``
   (the other joints within their limits) puts the tool point at the goal's position
   (:func:`~ftplan.solver.planning.exclusion.locked_unreachable`: joint i locked at c).  Then M_g
   is the union of the two disjoint sets ``M^- = M_g ∩ {theta_i < c}`` and ``M^+ = M_g ∩ {theta_i >
   c}``, both open in M_g, and, theta_i being continuous on M_g, every connected part of M_g lies
   in one of them.
2. *Sides.*  A joint k1 whose hyperplane meets only ``M^-`` and a joint k2 whose hyperplane meets
   only ``M^+``: for ``k = i`` by its value (``theta_s,i < c`` or ``> c``), otherwise by the branch and
   bound with joint k locked at theta_s,k and joint i restricted to the other side (the range
   ``[c, upper_i]`` shows that H_k misses M^+; :func:`locked_unreachable`'s ``ranges``).

Which cuts to try comes from samples of M_g (multi-start inverse kinematics): the gaps between the
sorted values of a limited joint with goal configurations (the planner's g_j) on both sides, the
widest *relative to the spacing of the samples around them* first (a gap of 0.02 rad where the
samples lie 0.001 rad apart says more than one of 0.1 rad where they lie 0.03 apart), cut at
:data:`CUTS` of their width. The samples only choose what to prove; every claim is the branch and
bound's. The proofs' budgets are shares of the time the plan has left (at least
:data:`TOTAL_BUDGET_S`): a plan given more time tries harder cuts. On the Panda the gaps are those
of the shoulder (joint 1) about 0, where joints 0 and 2 are aligned: the goal is reached with the
shoulder leaning back (joint 1 locked at its start value, joint 0 turned about a quarter turn) and
with it leaning forward, but not upright.

Angles in radians.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ftplan.solver.errors import SolverFailedError, UnreachableTargetError
from ftplan.solver.manifolds.seeding import ik_solutions
from ftplan.solver.planning.exclusion import Exclusion, locked_unreachable
from ftplan.solver.robots import Robot

#: inverse-kinematics seeds whose solutions show the gaps of M_g's projections
SAMPLES = 1024
#: a gap between sorted sample values narrower than this [rad] is not tried
MIN_GAP_RAD = 0.01
#: sample spacings on each side of a gap that measure the local spacing (their median)
SPACING_NEIGHBOURS = 8
#: where a gap is cut (shares of its width, in this order)
CUTS = (0.5, 0.3, 0.7)
#: gaps tried at most (widest first)
MAX_GAPS = 4
#: time budget of a whole split attempt [s]: this, or :data:`PLAN_SHARE` of the time the plan has
#: left if that is more (the rest answers the plan)
TOTAL_BUDGET_S = 10.0
PLAN_SHARE = 0.9
#: a proof that returns None after this share of its budget ran out of time (one that finds the
#: goal reached returns sooner)
OUT_OF_TIME = 0.95
#: share of the split's budget given to the branch and bound of a cut (joint i locked at the cut: a
#: 5- or 6-joint box): 3.5 s of 10
CUT_SHARE = 0.35
#: share of the split's budget given to the branch and bound of a side: 2 s of 10
SIDE_SHARE = 0.2


@dataclass(frozen=True)
class Split:
    """The proof: no configuration of M_g has joint ``joint`` at ``cut`` (``cut_proof``); joint
    ``low`` locked at its start value meets M_g only below the cut, joint ``high`` only above it
    (``low_proof`` / ``high_proof``, None for the cut joint itself, whose value decides)."""

    joint: int
    cut: float
    cut_proof: Exclusion
    low: int
    low_value: float
    low_proof: Exclusion | None
    high: int
    high_value: float
    high_proof: Exclusion | None
    seconds: float

    def text(self, robot: Robot) -> str:
        """The argument in words, for a plan's reason."""

        def side(k: int, v: float, proof: Exclusion | None, where: str) -> str:
            why = (f"its value is {where} the cut" if proof is None else
                   f"on the other side the tool point stays at least {proof.bound:.3g} from the goal, branch and bound, "
                   f"{proof.boxes} boxes")
            return f"joint {k} locked at {v:.6g} rad{robot.joint_name(k)} meets only the part {where} the cut ({why})"

        return (f"no configuration of the goal self-motion manifold has joint {self.joint}{robot.joint_name(self.joint)} at "
                f"{self.cut:.6g} rad (the tool point stays at least {self.cut_proof.bound:.3g} from the goal, branch and "
                f"bound, {self.cut_proof.boxes} boxes), which cuts it in two; "
                f"{side(self.low, self.low_value, self.low_proof, 'below')}, {side(self.high, self.high_value, self.high_proof, 'above')}: "
                "no connected part of the goal self-motion manifold meets every failure hyperplane")


def _gaps(robot: Robot, Q: np.ndarray, G: np.ndarray) -> list[tuple[float, int, float, float]]:
    """(width, joint, lower end, upper end) of the gaps of at least :data:`MIN_GAP_RAD` between the
    sorted sample values of each limited joint with goal configurations ``G`` on both sides; the
    :data:`MAX_GAPS` widest relative to the local spacing (the median of the
    :data:`SPACING_NEIGHBOURS` spacings on either side), in that order."""
    ranked = []
    k = SPACING_NEIGHBOURS
    for i in range(robot.n):
        if robot.continuous[i] or not len(Q):
            continue
        v = np.unique(np.concatenate([Q[:, i], G[:, i]]))
        w = np.diff(v)
        for m in np.flatnonzero(w >= MIN_GAP_RAD):
            a, b = float(v[m]), float(v[m + 1])
            if np.any(G[:, i] <= a) and np.any(G[:, i] >= b):
                around = np.concatenate([w[max(0, m - k) : m], w[m + 1 : m + 1 + k]])
                spacing = float(np.median(around)) if len(around) else float(w[m])
                ranked.append((float(w[m]) / max(spacing, 1e-12), float(w[m]), i, a, b))
    ranked.sort(reverse=True)
    return [(width, i, a, b) for _, width, i, a, b in ranked[:MAX_GAPS]]


def split_goal(
    robot: Robot, theta_s: np.ndarray, goal: np.ndarray, configs: list[np.ndarray], deadline: float,
    unfinished: list[str] | None = None,
) -> Split | None:
    """A :class:`Split` for the start configuration theta_s (n,) and the goal (a task vector),
    tried on the gaps between ``configs`` (the goal configurations found on the failure
    hyperplanes, one per joint, every joint's), or None (nothing proven; also past ``deadline``,
    ``time.perf_counter()`` seconds).  ``unfinished``, when given, gets a sentence for each proof
    that ran out of its time (rather than finding the goal reached), in the order tried: where a
    longer time limit may decide."""
    t0 = time.perf_counter()
    G = np.array(configs, dtype=float)
    try:
        Q = ik_solutions(robot, goal, SAMPLES, seed=7)
    except (UnreachableTargetError, SolverFailedError):
        return None

    total = max(TOTAL_BUDGET_S, PLAN_SHARE * (deadline - t0)) if math.isfinite(deadline) else TOTAL_BUDGET_S
    deadline = min(deadline, t0 + total)

    def prove(j: int, v: float, ranges: dict[int, tuple[float, float]]) -> Exclusion | None:
        left = deadline - time.perf_counter()
        budget = min((SIDE_SHARE if ranges else CUT_SHARE) * total, left)
        if budget <= 0:
            late = f"the split's {total:.3g} s ran out before every gap was tried"
            if unfinished is not None and late not in unfinished:
                unfinished.append(late)
            return None
        t = time.perf_counter()
        proof = locked_unreachable(robot, j, v, goal, budget, ranges)
        if proof is None and unfinished is not None and time.perf_counter() - t >= OUT_OF_TIME * budget:
            if ranges:
                (i, (a, b)), = ranges.items()
                unfinished.append(f"joint {j} locked at {v:.6g} rad{robot.joint_name(j)} was not proven out of reach with "
                                  f"joint {i} in [{a:.6g}, {b:.6g}] rad in its {budget:.3g} s")
            else:
                unfinished.append(f"a cut of joint {j}{robot.joint_name(j)} at {v:.6g} rad was not proven in its {budget:.3g} s")
        return proof

    for _, i, ga, gb in _gaps(robot, Q, G):
        for m in CUTS:
            c = ga + m * (gb - ga)
            cut = prove(i, c, {})
            if cut is None:
                continue
            # a joint shown to meet one side only: the cut joint by its value, the others by a proof
            low = _one_side(robot, theta_s, G, i, c, True, prove)
            high = None if low is None else _one_side(robot, theta_s, G, i, c, False, prove)
            if low is not None and high is not None:
                return Split(i, c, cut, low[0], float(theta_s[low[0]]), low[1], high[0], float(theta_s[high[0]]), high[1],
                             time.perf_counter() - t0)
            break  # the cut holds but the sides do not: another cut of this gap would not help
    return None


def _one_side(
    robot: Robot, theta_s: np.ndarray, G: np.ndarray, i: int, c: float, below: bool,
    prove: Callable[[int, float, dict[int, tuple[float, float]]], Exclusion | None],
) -> tuple[int, Exclusion | None] | None:
    """A joint whose failure hyperplane meets M_g only below the cut ``theta_i = c`` (``below``) or
    only above it, among those whose goal configuration (row of ``G``) lies there: joint i by its
    start value, another joint k by ``prove`` (k locked at theta_s,k, joint i restricted to the
    other side); (joint, proof or None), or None."""
    lo, hi = float(robot.lower[i]), float(robot.upper[i])
    joints = [k for k in range(robot.n) if (G[k, i] < c if below else G[k, i] > c)]
    for k in sorted(joints, key=lambda k: k != i):
        if k == i:
            if (float(theta_s[i]) < c) if below else (float(theta_s[i]) > c):
                return i, None
            continue
        proof = prove(k, float(theta_s[k]), {i: (c, hi) if below else (lo, c)})
        if proof is not None:
            return k, proof
    return None
