"""Bounding boxes of self-motion manifolds ([joint-constraints], Sec. II) from NLP extrema, and interval arithmetic.

For each component and each joint i the extrema of ``theta_i`` over the component are posed as

.. math::  \\min_\\theta \\; \\pm\\theta_i \\quad \\text{s.t.}\\quad e(\\theta, x^*) = 0,\\;
           \\theta^{lo} \\le \\theta \\le \\theta^{hi}

(IPOPT through ``casadi.nlpsol``; one solver per robot, with the target and the objective
direction ``c`` as parameters: ``min c^T theta``).  Each NLP is seeded from the extreme samples of
the traced curve or spiral (multi-start over the local extrema within a few steps of the best) and
confined to a trust box of a few steps around its seed, so that it refines *that* extremum of *that*
component (and, for continuous joints, stays in the unwrapped chart along the component).

Interval convention: per joint ``[lo, hi]`` in radians with ``lo <= hi``.  For a continuous joint
the interval is the arc from ``lo`` counter-clockwise to ``hi`` (``lo`` in ``[-pi, pi)``, ``hi`` may
exceed ``pi``); the whole circle is ``hi - lo = 2 pi``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ftplan.solver.deadline import check_deadline
from ftplan.solver.kinematics.cache import SlotView, robot_cache
from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.manifolds.types import Component, SelfMotion
from ftplan.solver.robots import Robot, wrap_angle
from ftplan.solver.units import TWO_PI

#: ``robot.key -> extremum NLP`` view of the robot cache (:mod:`ftplan.solver.kinematics.cache`)
_NLP_CACHE = SlotView("extremum_nlp")


def extremum_solver(robot: Robot) -> ca.Function:
    """The IPOPT solver ``min c^T theta s.t. e(theta, xp) = 0``, parameters ``p = [xp; c]``
    (built once per robot, kept in the robot cache)."""

    def build() -> ca.Function:
        kin = kinematics(robot)
        th = ca.SX.sym("theta", robot.n)
        xp = ca.SX.sym("xp", kin.xp_len)
        c = ca.SX.sym("c", robot.n)
        nlp = {"x": th, "p": ca.vertcat(xp, c), "f": ca.dot(c, th), "g": kin.residual(th, xp)}
        opts: dict[str, Any] = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-12,
            "ipopt.constr_viol_tol": 1e-12,
            "ipopt.max_iter": 200,
        }
        return ca.nlpsol("extremum", "ipopt", nlp, opts)

    return robot_cache(robot).get("extremum_nlp", build)


@dataclass
class Extremum:
    """One refined extremum: the value of theta_i [rad, in the component's chart], the configuration
    attaining it, whether IPOPT converged, and its task error."""

    value: float
    theta: np.ndarray
    refined: bool
    error: float


@dataclass
class BoundingBox:
    """Per-joint bounds of one component (radians, interval convention above)."""

    bounds: np.ndarray  # (n, 2)
    full_circle: np.ndarray  # (n,) bool
    minima: list[Extremum | None]
    maxima: list[Extremum | None]
    timing_ms: float
    nlp_solves: int

    @property
    def size(self) -> float:
        """Sum of the joint ranges [rad] (the joint-constraints paper's measure of the box size)."""
        return float(np.sum(self.bounds[:, 1] - self.bounds[:, 0]))


def _seed_indices(values: np.ndarray, closed: bool, dimension: int, tol: float, max_seeds: int = 4) -> list[int]:
    """Indices of samples that are local maxima of ``values`` within ``tol`` of the best."""
    best = values.max()
    if dimension == 1 and len(values) > 2:
        prev = np.roll(values, 1) if closed else np.concatenate([[-np.inf], values[:-1]])
        nxt = np.roll(values, -1) if closed else np.concatenate([values[1:], [-np.inf]])
        cand = np.flatnonzero((values >= prev) & (values >= nxt) & (values >= best - tol))
    else:
        cand = np.flatnonzero(values >= best - tol)
    order = cand[np.argsort(-values[cand], kind="stable")]
    return [int(i) for i in order[:max_seeds]]


def bounding_box(
    robot: Robot, sm: SelfMotion, comp: Component, refine: bool = True, joints: Sequence[int] | None = None
) -> BoundingBox:
    """Bounding box of one component: sampled extrema refined by the NLP (to ~1e-9 rad); with
    ``joints``, only those joints' extrema are refined (the others keep the sampled ones,
    ``Extremum.refined`` False).  The time budget (:mod:`ftplan.solver.deadline`) is checked
    before every NLP solve (each at most 200 IPOPT iterations)."""
    t0 = time.perf_counter()
    kin = kinematics(robot)
    n = robot.n
    xp = sm.xp
    winding = comp.winding(robot)
    window = 3 * comp.step if comp.dimension == 1 else 4 * comp.step + 0.1
    if comp.dimension == 1:
        chart = comp.unwrapped(robot)
        valid = np.ones(len(chart), dtype=bool)
    else:
        chart = comp.samples.copy()
        valid = comp.in_limits if comp.in_limits is not None else np.ones(len(chart), dtype=bool)
        if not np.any(valid):
            valid = np.ones(len(chart), dtype=bool)
        for i in map(int, np.flatnonzero(robot.continuous)):
            # the smallest arc covering the samples: start it after the largest gap
            v = np.sort(wrap_angle(chart[valid, i]))
            gaps = np.diff(np.concatenate([v, [v[0] + TWO_PI]]))
            k = int(np.argmax(gaps))
            start = v[(k + 1) % len(v)]
            if gaps[k] < 2 * window:
                winding[i] = 1  # no real gap: the samples cover the circle
            chart[:, i] = start + (chart[:, i] - start) % TWO_PI
    bounds = np.zeros((n, 2))
    full = np.zeros(n, dtype=bool)
    minima: list[Extremum | None] = [None] * n
    maxima: list[Extremum | None] = [None] * n
    solves = 0
    # an isolated point (dimension 0) is its own box: no NLP (its constraint Jacobian is singular there)
    solver = extremum_solver(robot) if refine and comp.dimension > 0 else None
    idx_valid = np.flatnonzero(valid)
    pts = chart[idx_valid]
    for i in range(n):
        ext = []
        for sign in (-1.0, 1.0):
            vals = sign * pts[:, i]
            seeds = _seed_indices(vals, comp.closed, comp.dimension, tol=2 * comp.step)
            best = Extremum(float(pts[seeds[0], i]), pts[seeds[0]].copy(), False, float("nan"))
            if solver is not None and (joints is None or i in joints):
                for si in seeds:
                    check_deadline("the bounding boxes' NLP solves")
                    s = pts[si]
                    lbx = s - window
                    ubx = s + window
                    lim = robot.limited
                    lbx[lim] = np.maximum(lbx[lim], robot.lower[lim])
                    ubx[lim] = np.minimum(ubx[lim], robot.upper[lim])
                    c = np.zeros(n)
                    c[i] = -sign
                    sol = solver(x0=s, p=np.concatenate([xp, c]), lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
                    solves += 1
                    ok = bool(solver.stats()["success"])
                    th = np.asarray(sol["x"]).ravel()
                    err = float(np.linalg.norm(np.asarray(kin.residual(th, xp)).ravel()))
                    if ok and err < 1e-8 * max(robot.reach, 1.0) and sign * th[i] >= sign * best.value - 1e-12:
                        best = Extremum(float(th[i]), th, True, err)
            ext.append(best)
        minima[i], maxima[i] = ext
        # the box holds every sample: an NLP optimum accepted within 1e-12 of the sampled extreme
        # (or rounding on a component where theta_i is constant) must not shrink it below them
        lo, hi = min(ext[0].value, float(pts[:, i].min())), max(ext[1].value, float(pts[:, i].max()))
        if robot.continuous[i] and (winding[i] != 0 or hi - lo >= TWO_PI - 1e-12):
            full[i] = True
            lo, hi = -math.pi, math.pi
        elif robot.continuous[i]:
            shift = float(wrap_angle(lo)) - lo
            lo, hi = lo + shift, hi + shift
        bounds[i] = (lo, hi)
    return BoundingBox(bounds, full, minima, maxima, (time.perf_counter() - t0) * 1e3, solves)


def manifold_boxes(robot: Robot, sm: SelfMotion, refine: bool = True, joints: Sequence[int] | None = None) -> list[BoundingBox]:
    """Bounding boxes of every component of a self-motion manifold (``joints``: as for
    :func:`bounding_box`)."""
    return [bounding_box(robot, sm, c, refine, joints) for c in sm.components]


# --------------------------------------------------------------------------------------------
# interval sets on the line and on the circle
# --------------------------------------------------------------------------------------------


def _merge(intervals: list[tuple[float, float]], tol: float = 1e-12) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    for lo, hi in sorted(intervals):
        if out and lo <= out[-1][1] + tol:
            out[-1] = (out[-1][0], max(out[-1][1], hi))
        else:
            out.append((lo, hi))
    return out


def _to_circle_pieces(lo: float, hi: float) -> list[tuple[float, float]]:
    """An arc ``[lo, hi]`` as pieces of ``[-pi, pi]``."""
    if hi - lo >= TWO_PI - 1e-12:
        return [(-math.pi, math.pi)]
    a = float(wrap_angle(lo))
    b = a + (hi - lo)
    if b <= math.pi:
        return [(a, b)]
    return [(a, math.pi), (-math.pi, b - TWO_PI)]


def union(intervals: list[tuple[float, float]], continuous: bool) -> list[tuple[float, float]]:
    """Union of intervals (arcs for a continuous joint), as sorted disjoint pieces.

    On the circle the pieces are in ``[-pi, pi]``; a piece touching ``pi`` and one touching ``-pi``
    are the same arc and are joined by :func:`as_arcs`.
    """
    if not continuous:
        return _merge(list(intervals))
    pieces: list[tuple[float, float]] = []
    for lo, hi in intervals:
        pieces += _to_circle_pieces(lo, hi)
    return _merge(pieces)


def intersect(a: list[tuple[float, float]], b: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Intersection of two sorted disjoint piece lists (same chart)."""
    out = []
    for lo1, hi1 in a:
        for lo2, hi2 in b:
            lo, hi = max(lo1, lo2), min(hi1, hi2)
            if lo <= hi:
                out.append((lo, hi))
    return _merge(out, tol=0.0)


def as_arcs(pieces: list[tuple[float, float]], continuous: bool) -> list[tuple[float, float]]:
    """Pieces -> intervals in the output convention (on the circle, joins across +-pi)."""
    if not continuous or not pieces:
        return list(pieces)
    if len(pieces) == 1 and pieces[0][1] - pieces[0][0] >= TWO_PI - 1e-12:
        return [(-math.pi, math.pi)]
    ps = list(pieces)
    if len(ps) > 1 and ps[0][0] <= -math.pi + 1e-12 and ps[-1][1] >= math.pi - 1e-12:
        first = ps.pop(0)
        last = ps.pop()
        ps.append((last[0], first[1] + TWO_PI))
    return ps


def contains(interval: tuple[float, float], value: float, continuous: bool, tol: float = 0.0) -> bool:
    """Whether ``value`` lies in ``[lo, hi]`` (on the circle for a continuous joint)."""
    lo, hi = interval
    if continuous:
        if hi - lo >= TWO_PI - 1e-12:
            return True
        value = lo + float((value - lo) % TWO_PI)
        if value > hi + tol and value - TWO_PI >= lo - tol:
            value -= TWO_PI
    return lo - tol <= value <= hi + tol
