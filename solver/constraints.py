"""Critical-task joint constraints: the procedure of 000, Sec. III.

1. For each critical task point ``x_k`` its self-motion manifold and the bounding box of each
   component (:mod:`ftplan.solver.bounds`); the point's *coverage* of joint i is the union of its
   components' ranges of ``theta_i``.
2. The joint constraints are the intersection over the points of the coverages, per joint (when an
   intersection falls apart into several intervals, the combinations of one interval per joint are
   tried widest first and the first in which every point is reachable is kept).  If joint i fails and is
   locked at any value ``v`` inside the constraints, every point still has a configuration with
   ``theta_i = v`` on its manifold (000, Sec. III).
3. Each point is checked to be reachable *inside* the constraints with an NLP
   ``max t  s.t.  e(theta, x_k) = 0,  lo_i + t <= theta_i <= hi_i - t`` (constrained joints), seeded
   from the manifold samples with the best margin.  The optimum is a witness configuration as far
   from the faces as possible; ``t < 0`` means the point is not reachable inside the constraints.
4. Candidate task locations can be ranked by their failure tolerance: the best (and worst) ``k_fm``
   over their self-motion manifolds (000: place critical tasks where ``k_fm`` is high).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .bounds import BoundingBox, as_arcs, intersect, manifold_boxes, union
from .cache import SlotView, robot_cache
from .errors import InvalidInputError, UnreachableTargetError
from .kinematics import kinematics
from .manifolds import SelfMotion, ik_solutions, self_motion
from .measures import failure_tolerance
from .robots import Robot
from .units import TWO_PI

_BIG = 1e6
#: at most this many per-joint interval combinations are tried
_MAX_COMBOS = 64


@dataclass
class PointAnalysis:
    """One critical point: its manifold, component boxes, per-joint coverage (list of intervals,
    radians) and the k_fm range over its manifold samples."""

    target: np.ndarray
    manifold: SelfMotion
    boxes: list[BoundingBox]
    coverage: list[list[tuple[float, float]]]
    k_fm_max: float
    k_fm_min: float

    @property
    def bounds(self) -> np.ndarray:
        """(n, 2) hull of the coverage per joint (the point's bounding box)."""
        out = np.zeros((len(self.coverage), 2))
        for i, pieces in enumerate(self.coverage):
            if len(pieces) == 1:
                out[i] = pieces[0]
            else:  # hull of disjoint pieces on the line; on the circle the arcs are given in order
                out[i] = (pieces[0][0], pieces[-1][1])
        return out


@dataclass
class JointConstraints:
    """Result of :func:`joint_constraints` (radians; ``constraints`` None when empty)."""

    per_point: list[PointAnalysis]
    constraints: np.ndarray | None
    feasible: bool
    witnesses: list[np.ndarray | None]
    margins: list[float | None]
    unreachable: list[int]
    ranking: list[int]
    reason: str
    timing_ms: float


def coverage(robot: Robot, boxes: list[BoundingBox]) -> list[list[tuple[float, float]]]:
    """Per joint, the union of the components' ranges (interval convention of :mod:`ftplan.solver.bounds`)."""
    out = []
    for i in range(robot.n):
        c = bool(robot.continuous[i])
        out.append(as_arcs(union([tuple(b.bounds[i]) for b in boxes], c), c))
    return out


def analyse_point(robot: Robot, target: np.ndarray, step_deg: float = 2.0) -> PointAnalysis:
    """Manifold, boxes, coverage and k_fm range of one critical point."""
    sm = self_motion(robot, target, step_deg=step_deg)
    boxes = manifold_boxes(robot, sm)
    samples = np.concatenate([c.samples for c in sm.components])
    k = failure_tolerance(robot, samples).k_fm
    return PointAnalysis(np.asarray(target, float), sm, boxes, coverage(robot, boxes), float(k.max()), float(k.min()))


def intersect_coverages(robot: Robot, covs: list[list[list[tuple[float, float]]]]) -> list[list[tuple[float, float]]]:
    """Per joint, the intersection of several points' coverages (interval lists)."""
    out = []
    for i in range(robot.n):
        c = bool(robot.continuous[i])
        acc = union(covs[0][i], c)
        for cov in covs[1:]:
            acc = intersect(acc, union(cov[i], c))
        out.append(as_arcs(acc, c))
    return out


#: ``robot.key -> margin NLP`` view of the robot cache (:mod:`ftplan.solver.cache`)
_MARGIN_NLP_CACHE = SlotView("margin_nlp")


def margin_nlp(robot: Robot) -> ca.Function:
    """IPOPT (built once per robot, kept in the robot cache): ``min -w_m t + w_d/2 |theta - ref|^2
    s.t.  e(theta, xp) = 0, lo + t <= theta <= hi - t``; variables ``[theta, t]``, parameters
    ``[xp, lo, hi, ref, w_m, w_d]``.

    With ``w_m = 1, w_d = 0`` it is the witness NLP (as far from the faces as possible); the
    controller adds a pull toward a reference configuration."""

    def build() -> ca.Function:
        kin = kinematics(robot)
        n = robot.n
        th = ca.SX.sym("theta", n)
        t = ca.SX.sym("t")
        xp = ca.SX.sym("xp", kin.xp_len)
        lo, hi, ref = ca.SX.sym("lo", n), ca.SX.sym("hi", n), ca.SX.sym("ref", n)
        wm, wd = ca.SX.sym("wm"), ca.SX.sym("wd")
        f = -wm * t + 0.5 * wd * ca.sumsqr(th - ref)
        g = ca.vertcat(kin.residual(th, xp), th - t - lo, hi - th - t)
        nlp = {"x": ca.vertcat(th, t), "p": ca.vertcat(xp, lo, hi, ref, wm, wd), "f": f, "g": g}
        opts: dict[str, Any] = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-10, "ipopt.max_iter": 300}
        return ca.nlpsol("margin", "ipopt", nlp, opts)

    return robot_cache(robot).get("margin_nlp", build)


def witness(
    robot: Robot, point: PointAnalysis, box: np.ndarray, tol: float = 1e-9
) -> tuple[np.ndarray | None, float]:
    """A configuration reaching ``point`` inside ``box`` (n, 2), as far from the faces as possible.

    Returns ``(theta, margin)``; ``theta`` is None when no such configuration was found (the best
    margin found is then negative).  Continuous joints are expressed in the box's chart.
    """
    kin = kinematics(robot)
    n, m = robot.n, robot.m
    xp = point.manifold.xp
    full = (box[:, 1] - box[:, 0]) >= TWO_PI - 1e-12
    lo = np.where(full, -_BIG, box[:, 0])
    hi = np.where(full, _BIG, box[:, 1])
    samples = np.concatenate([c.samples for c in point.manifold.components])
    chart = samples.copy()
    for i in np.flatnonzero(robot.continuous & ~full):
        chart[:, i] = lo[i] + (samples[:, i] - lo[i]) % TWO_PI
    margin = np.min(np.minimum(chart - lo, hi - chart), axis=1)
    order = np.argsort(-margin, kind="stable")[:3]
    solver = margin_nlp(robot)
    lbx = np.concatenate([np.where(robot.continuous, -np.inf, robot.lower), [-10.0]])
    ubx = np.concatenate([np.where(robot.continuous, np.inf, robot.upper), [math.pi]])
    best: tuple[np.ndarray | None, float] = (None, -np.inf)
    for k in order:
        x0 = np.concatenate([chart[k], [min(margin[k], math.pi)]])
        sol = solver(
            x0=x0,
            p=np.concatenate([xp, lo, hi, np.zeros(n), [1.0, 0.0]]),
            lbx=lbx,
            ubx=ubx,
            lbg=np.zeros(m + 2 * n),
            ubg=np.concatenate([np.zeros(m), np.full(2 * n, np.inf)]),
        )
        x = np.asarray(sol["x"]).ravel()
        th = x[:n]
        err = float(np.linalg.norm(np.asarray(kin.residual(th, xp)).ravel()))
        real_margin = float(np.min(np.minimum(th - lo, hi - th)))
        if err < 1e-8 * max(robot.reach, 1.0) and real_margin > best[1]:
            best = (th, real_margin)
        elif margin[k] > best[1] and margin[k] >= -tol:
            # IPOPT did not improve this feasible sample: keep the sample itself as witness
            best = (chart[k].copy(), float(margin[k]))
    if best[0] is None or best[1] < -tol:
        return None, float(best[1])
    return best


def joint_constraints(robot: Robot, task_points: np.ndarray, step_deg: float = 2.0) -> JointConstraints:
    """The procedure of 000, Sec. III, for critical points ``task_points`` (K, x_len) (task vectors)."""
    t0 = time.perf_counter()
    pts = np.atleast_2d(np.asarray(task_points, dtype=float))
    x_len = robot.task_kind.x_len
    if pts.shape[1] != x_len:
        raise InvalidInputError(f"task points need {x_len} values each (m = {robot.m}), got {pts.shape[1]}")
    if len(pts) == 0:
        raise InvalidInputError("at least one task point is needed")
    kin = kinematics(robot)
    for k, x in enumerate(pts):  # cheap reachability checks first, before any manifold is traced
        try:
            kin.target_param(x)
        except UnreachableTargetError as exc:
            raise UnreachableTargetError(
                f"task point {k} {x.tolist()} is not reachable: {exc.message}", target=x.tolist(), index=k
            ) from None
    analyses = []
    for k, x in enumerate(pts):
        try:
            analyses.append(analyse_point(robot, x, step_deg))
        except UnreachableTargetError as exc:
            raise UnreachableTargetError(
                f"task point {k} {x.tolist()} is not reachable: {exc.message}", target=x.tolist(), index=k
            ) from None
    ranking = sorted(range(len(pts)), key=lambda k: -analyses[k].k_fm_max)
    inter = intersect_coverages(robot, [a.coverage for a in analyses])
    empty = [i for i, pieces in enumerate(inter) if not pieces]
    if empty:
        return JointConstraints(
            analyses,
            None,
            False,
            [None] * len(pts),
            [None] * len(pts),
            list(range(len(pts))),
            ranking,
            f"the bounding boxes do not intersect on joint(s) {empty} (0-based)",
            (time.perf_counter() - t0) * 1e3,
        )
    # One interval per joint: when an intersection falls apart (several branches), try the
    # combinations widest first and keep the first in which every point has a witness.
    combos = sorted(itertools.product(*inter), key=lambda c: -sum(p[1] - p[0] for p in c))[:_MAX_COMBOS]
    tried = []
    for combo in combos:
        box = np.array(combo, dtype=float)
        found = [witness(robot, a, box) for a in analyses]
        unreachable = [k for k, (th, _) in enumerate(found) if th is None]
        tried.append((box, found, unreachable))
        if not unreachable:
            break
    # the first combination with the fewest points without a witness
    box, found, unreachable = min(tried, key=lambda t: len(t[2]))
    witnesses = [th for th, _ in found]
    margins = [mg if th is not None else None for th, mg in found]
    feasible = not unreachable
    reason = (
        "every critical point is reachable inside the joint constraints"
        if feasible
        else f"task point(s) {unreachable} cannot be reached inside the joint constraints"
    )
    return JointConstraints(
        analyses, box, feasible, witnesses, margins, unreachable, ranking, reason, (time.perf_counter() - t0) * 1e3
    )


def preimage_samples(robot: Robot, x: np.ndarray, step_deg: float = 2.0, ik_samples: int = 256, seed: int = 0) -> np.ndarray:
    """Configurations reaching the task point x within the limits: the traced self-motion manifold
    (r = 1, 2: every component, step ``step_deg`` [deg]) or, for r > 2 where no tracing exists,
    ``ik_samples`` multi-start inverse-kinematics solutions (a sample of the pre-image, not all of
    it).  Raises :class:`UnreachableTargetError` when none is found."""
    if robot.r in (1, 2):
        sm = self_motion(robot, x, step_deg=step_deg)
        return np.concatenate([c.samples for c in sm.components])
    sols = ik_solutions(robot, x, count=ik_samples, seed=seed)
    if not len(sols):
        raise UnreachableTargetError(f"target {np.asarray(x).tolist()} has no inverse-kinematics solution within the joint limits "
                                     f"({ik_samples} multi-start Newton seeds failed)", target=np.asarray(x).tolist())
    return sols


def rank_task_locations(
    robot: Robot, candidates: np.ndarray, step_deg: float = 2.0, ik_samples: int = 256
) -> list[tuple[int, float, float]]:
    """Candidate task locations sorted by failure tolerance: ``(index, best k_fm, worst k_fm)``,
    best first (000, Sec. III: critical tasks go where ``k_fm`` over the manifold is high), over
    :func:`preimage_samples` (planar and spatial arms; r > 2: multi-start IK samples).  Raises
    :class:`UnreachableTargetError` for a candidate without a configuration."""
    out = []
    for k, x in enumerate(np.atleast_2d(candidates)):
        kf = failure_tolerance(robot, preimage_samples(robot, x, step_deg, ik_samples)).k_fm
        out.append((k, float(kf.max()), float(kf.min())))
    return sorted(out, key=lambda r: -r[1])
