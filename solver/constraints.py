"""Critical-task joint constraints: the procedure of [joint-constraints], Sec. III, for any redundancy and among obstacles.

1. For each critical task point ``x_k`` the range of each joint over its pre-image M_k (within the
   limits; free of the obstacles when a scene is given): the point's *coverage* of joint i, a union
   of intervals, each *attained*: every value in it is the value of joint i of some configuration of
   M_k.  Two methods (``method``):

   - ``"paths"`` (default for r >= 2, the only one for r >= 3): :func:`ftplan.solver.manifolds.preimage.joint_ranges`,
     walks on M_k from multi-start IK seeds along which ``theta_i`` rises or falls to a local
     extremum (or a limit), each chord carrying a Kantorovich certificate that a continuous curve of
     M_k follows it, so every value between the ends of one connected part of the walks is attained
     (intermediate value theorem).  An inner estimate: a global extremum the walks miss (another
     component, or past a local extremum) is missing from the coverage, never a value not attained.
   - ``"traced"`` (default for r = 1; r = 2 on request): the joint-constraints paper's traced self-motion manifold and its
     NLP-refined component boxes (:mod:`ftplan.solver.manifolds.bounds`); the traced polylines are certified
     chord by chord afterwards (:func:`ftplan.solver.manifolds.preimage.polyline_ranges`) and
     ``PointAnalysis.certified`` says, per joint, whether the traced coverage is proven that way in
     full; where it is not, the coverage is cut down to the proven values (a 2-D component's
     samples within the limits may lie on several connected parts of M_k: the Panda's axis task at
     its ready pose claimed joint 2 over [-2.90, 2.90], while no configuration has it in
     (0.70, 2.40)).  Among obstacles the coverage is the certified, collision-free part.

2. The joint constraints are the intersection over the points of the coverages, per joint (when an
   intersection falls apart into several intervals, the combinations of one interval per joint are
   tried widest first and the first in which every point is reachable is kept).  If joint i fails and is
   locked at any value ``v`` inside the constraints, every point still has a configuration with
   ``theta_i = v`` on its manifold ([joint-constraints], Sec. III): proven (both methods; the coverages hold proven
   values only); a value just outside the constraints is not proven unreachable.
3. Each point is checked to be reachable *inside* the constraints with an NLP
   ``max t  s.t.  e(theta, x_k) = 0,  lo_i + t <= theta_i <= hi_i - t`` (constrained joints), seeded
   from the manifold samples with the best margin.  The optimum is a witness configuration as far
   from the faces as possible; ``t < 0`` means the point is not reachable inside the constraints.
   Among obstacles a witness must be free (clearance > 0, the planner's
   :class:`~ftplan.solver.planning.common.Environment`); an NLP optimum in collision is rejected
   for the free sample with the best margin.
4. Candidate task locations can be ranked by their failure tolerance: the best (and worst) ``k_fm``
   over their self-motion manifolds ([joint-constraints]: place critical tasks where ``k_fm`` is high).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ftplan.solver.errors import InvalidInputError, UnreachableTargetError
from ftplan.solver.kinematics.cache import SlotView, robot_cache
from ftplan.solver.kinematics.measures import failure_tolerance
from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.manifolds.bounds import BoundingBox, as_arcs, contains, intersect, manifold_boxes, union
from ftplan.solver.manifolds.components import self_motion
from ftplan.solver.manifolds.preimage import JointRange, joint_ranges, polyline_ranges
from ftplan.solver.manifolds.seeding import ik_solutions
from ftplan.solver.manifolds.types import SelfMotion
from ftplan.solver.robots import Robot
from ftplan.solver.units import TWO_PI

_BIG = 1e6
#: at most this many per-joint interval combinations are tried
_MAX_COMBOS = 64
#: the methods of :func:`analyse_point`
METHODS = ("auto", "traced", "paths")
#: at most this many samples per point enter its k_fm range
_KFM_SAMPLES = 1500
#: a traced coverage counts as certified when the certified ranges reach its ends to within this [rad]
CERTIFIED_TOL = 1e-9


@dataclass
class PointAnalysis:
    """One critical point: its manifold (traced method; None for the paths method), component
    boxes (traced), per-joint coverage (list of intervals, radians: values attained on the
    pre-image), the k_fm range over its samples, the method, the samples (configurations on the
    pre-image, for witnesses), per joint whether the coverage is proven by certified paths, and the
    certified ranges (:class:`~ftplan.solver.manifolds.preimage.JointRange`, per joint)."""

    target: np.ndarray
    manifold: SelfMotion | None
    boxes: list[BoundingBox]
    coverage: list[list[tuple[float, float]]]
    k_fm_max: float
    k_fm_min: float
    method: str = "traced"
    samples: np.ndarray | None = None
    certified: list[bool] = field(default_factory=list)
    ranges: list[list[JointRange]] = field(default_factory=list)
    timing_ms: float = 0.0

    @property
    def bounds(self) -> np.ndarray:
        """(n, 2) hull of the coverage per joint (the point's bounding box)."""
        out = np.zeros((len(self.coverage), 2))
        for i, pieces in enumerate(self.coverage):
            if not pieces:
                out[i] = (np.nan, np.nan)
            elif len(pieces) == 1:
                out[i] = pieces[0]
            else:  # hull of disjoint pieces on the line; on the circle the arcs are given in order
                out[i] = (pieces[0][0], pieces[-1][1])
        return out


@dataclass
class JointConstraints:
    """Result of :func:`joint_constraints` (radians; ``constraints`` None when empty).

    ``binding[i] = (lo_points, hi_points)``: the points whose coverage sets the lower and upper face
    of joint i (empty where the face is the joint's own limit); ``constrained[i]``: the face pair is
    narrower than the joint's limits; ``certified``: every point's coverage was proven as found (the
    traced boxes in full; always for the paths); the coverages, and so the constraints, hold proven
    values only either way; ``collision_checked``: the coverages and witnesses are free of the scene."""

    per_point: list[PointAnalysis]
    constraints: np.ndarray | None
    feasible: bool
    witnesses: list[np.ndarray | None]
    margins: list[float | None]
    unreachable: list[int]
    ranking: list[int]
    reason: str
    timing_ms: float
    binding: list[tuple[list[int], list[int]]] = field(default_factory=list)
    constrained: list[bool] = field(default_factory=list)
    certified: bool = False
    collision_checked: bool = False
    notes: list[str] = field(default_factory=list)


def coverage(robot: Robot, boxes: list[BoundingBox]) -> list[list[tuple[float, float]]]:
    """Per joint, the union of the components' ranges (interval convention of :mod:`ftplan.solver.manifolds.bounds`)."""
    out = []
    for i in range(robot.n):
        c = bool(robot.continuous[i])
        out.append(as_arcs(union([tuple(b.bounds[i]) for b in boxes], c), c))
    return out


def resolve_method(robot: Robot, method: str) -> str:
    """``"auto"`` -> ``"traced"`` for r = 1, ``"paths"`` otherwise; ``"traced"`` needs r <= 2."""
    if method not in METHODS:
        raise InvalidInputError(f"method must be one of {list(METHODS)}, got {method!r}")
    if method == "auto":
        return "traced" if robot.r == 1 else "paths"
    if method == "traced" and robot.r not in (1, 2):
        raise InvalidInputError(f"the traced method needs one or two degrees of redundancy, this robot has r = {robot.r}: use method 'paths'")
    return method


def _range_coverage(robot: Robot, ranges: list[list[JointRange]]) -> list[list[tuple[float, float]]]:
    """Per joint, the union of certified ranges (interval convention of :mod:`ftplan.solver.manifolds.bounds`)."""
    out = []
    for i in range(robot.n):
        c = bool(robot.continuous[i])
        ivs = [(-math.pi, math.pi) if r.full else (r.lo, r.hi) for r in ranges[i]]
        out.append(as_arcs(union(ivs, c), c))
    return out


def _covered(piece: tuple[float, float], pieces: list[tuple[float, float]], continuous: bool, tol: float = CERTIFIED_TOL) -> bool:
    """Whether ``piece`` (shrunk by ``tol`` at both ends) lies in the union of ``pieces``."""
    lo, hi = piece[0] + tol, piece[1] - tol
    if hi <= lo:
        return True
    a = union([(lo, hi)], continuous)
    got = intersect(a, union(pieces, continuous))
    return sum(h - l_ for l_, h in got) >= sum(h - l_ for l_, h in a) - 1e-12


def _traced_polylines(robot: Robot, sm: SelfMotion) -> list[tuple[np.ndarray, bool]]:
    """The traced samples as polylines in one chart: a 1-D component's curve; a 2-D component's
    spiral split into runs of consecutive samples within the limits (the spiral leaves them)."""
    out: list[tuple[np.ndarray, bool]] = []
    for c in sm.components:
        if c.dimension == 1:
            out.append((c.unwrapped(robot), bool(c.closed)))
        elif c.dimension == 2 and len(c.samples) > 1:
            S = c.samples
            inside = c.in_limits if c.in_limits is not None else np.ones(len(S), dtype=bool)
            d = np.diff(S, axis=0)
            d = np.where(robot.continuous, (d + math.pi) % TWO_PI - math.pi, d)
            near = np.linalg.norm(d, axis=1) <= 3 * c.step
            start = None
            for i in range(len(S)):
                joined = start is not None and inside[i] and near[i - 1]
                if joined:
                    continue
                if start is not None and i - start >= 2:
                    out.append((S[start] + np.concatenate([np.zeros((1, robot.n)), np.cumsum(d[start : i - 1], axis=0)]), False))
                start = i if inside[i] else None
            if start is not None and len(S) - start >= 2:
                out.append((S[start] + np.concatenate([np.zeros((1, robot.n)), np.cumsum(d[start:], axis=0)]), False))
    return out


def analyse_point(
    robot: Robot, target: np.ndarray, step_deg: float = 2.0, method: str = "auto", env: Any = None, seeds: int = 8,
    deadline: float | None = None,
) -> PointAnalysis:
    """Coverage (values of each joint attained on the pre-image), k_fm range and samples of one
    critical point by ``method`` (module docstring); ``env`` an
    :class:`~ftplan.solver.planning.common.Environment`: only free configurations count."""
    t0 = time.perf_counter()
    method = resolve_method(robot, method)
    x = np.asarray(target, float)
    env = env if env is not None and len(env) else None
    if method == "paths":
        pr = joint_ranges(robot, x, env=env, seeds=seeds, deadline=deadline)
        cov = _range_coverage(robot, pr.ranges)
        samples = pr.samples
        sm, boxes, certified, ranges = None, [], [True] * robot.n, pr.ranges
    else:
        sm = self_motion(robot, x, step_deg=step_deg)
        boxes = manifold_boxes(robot, sm)
        extra = [e.theta for b in boxes for e in b.minima + b.maxima if e is not None and e.refined]
        pr = polyline_ranges(robot, x, _traced_polylines(robot, sm), extra, env)
        proven = _range_coverage(robot, pr.ranges)
        ranges = pr.ranges
        if env is None:
            traced = coverage(robot, boxes)
            certified = [all(_covered(p, proven[i], bool(robot.continuous[i])) for p in traced[i]) for i in range(robot.n)]
            # where the traced box claims values that no certified path attains (a 2-D component's
            # samples within the limits may lie on several connected parts), only the proven ones count
            cov = [traced[i] if certified[i] else proven[i] for i in range(robot.n)]
            samples = np.concatenate([c.samples for c in sm.components])
        else:  # among obstacles only the certified, free parts of the traced curves count
            cov, certified, samples = proven, [True] * robot.n, pr.samples
    if len(samples) == 0:
        raise UnreachableTargetError("no configuration of the traced pre-image is free of the obstacles (every sample is in collision "
                                     "or no chord of them is certified)", target=x.tolist())
    pick = samples if len(samples) <= _KFM_SAMPLES else samples[np.linspace(0, len(samples) - 1, _KFM_SAMPLES).astype(int)]
    k = failure_tolerance(robot, pick).k_fm
    return PointAnalysis(x, sm, boxes, cov, float(k.max()), float(k.min()), method, samples, certified, ranges,
                         (time.perf_counter() - t0) * 1e3)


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


#: ``robot.key -> margin NLP`` view of the robot cache (:mod:`ftplan.solver.kinematics.cache`)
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
    robot: Robot, point: PointAnalysis, box: np.ndarray, tol: float = 1e-9, env: Any = None
) -> tuple[np.ndarray | None, float]:
    """A configuration reaching ``point`` inside ``box`` (n, 2), as far from the faces as possible
    (and free of ``env``'s obstacles when given: an optimum in collision gives way to the free
    sample of the pre-image with the best margin).

    Returns ``(theta, margin)``; ``theta`` is None when no such configuration was found (the best
    margin found is then negative).  Continuous joints are expressed in the box's chart.
    """
    kin = kinematics(robot)
    n, m = robot.n, robot.m
    xp = kin.target_param(point.target)
    env = env if env is not None and len(env) else None
    full = (box[:, 1] - box[:, 0]) >= TWO_PI - 1e-12
    lo = np.where(full, -_BIG, box[:, 0])
    hi = np.where(full, _BIG, box[:, 1])
    if point.samples is not None:
        samples = point.samples
    else:
        assert point.manifold is not None  # a traced point keeps its manifold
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
        free = env is None or float(env.clearance(th[None])[0]) > 0
        if err < 1e-8 * max(robot.reach, 1.0) and free and real_margin > best[1]:
            best = (th, real_margin)
        elif margin[k] > best[1] and margin[k] >= -tol:
            # IPOPT did not improve this feasible sample (or ended in collision): keep the sample
            # itself (the samples of a pre-image among obstacles are free)
            best = (chart[k].copy(), float(margin[k]))
    if best[0] is None or best[1] < -tol:
        return None, float(best[1])
    return best


def _binding(robot: Robot, box: np.ndarray, analyses: list[PointAnalysis]) -> tuple[list[tuple[list[int], list[int]]], list[bool]]:
    """Per joint: which points' coverage sets the lower and the upper face of ``box`` (none where
    the face is the joint's limit or the joint is free all round), and whether the joint is
    constrained (narrower than its limits)."""
    out, constrained = [], []
    for i in range(robot.n):
        lo, hi = box[i]
        c = bool(robot.continuous[i])
        width = hi - lo
        if c:
            is_free = width >= TWO_PI - 1e-9
        else:
            is_free = lo <= robot.lower[i] + 1e-9 and hi >= robot.upper[i] - 1e-9
        constrained.append(not is_free)
        lows, highs = [], []
        if not is_free:
            for k, a in enumerate(analyses):
                for plo, phi in a.coverage[i]:
                    if not contains((plo, phi), lo + 0.5 * width, c, 1e-12):
                        continue
                    if c:  # the piece in the box's chart: its start at or below lo
                        shift = (lo - ((lo - plo) % TWO_PI)) - plo
                        plo, phi = plo + shift, phi + shift
                    at_limit_lo = not c and lo <= robot.lower[i] + 1e-9
                    at_limit_hi = not c and hi >= robot.upper[i] - 1e-9
                    if abs(plo - lo) <= 1e-12 and not at_limit_lo:
                        lows.append(k)
                    if abs(phi - hi) <= 1e-12 and not at_limit_hi:
                        highs.append(k)
                    break
        out.append((lows, highs))
    return out, constrained


def joint_constraints(
    robot: Robot,
    task_points: np.ndarray,
    step_deg: float = 2.0,
    method: str = "auto",
    env: Any = None,
    seeds: int = 8,
    time_limit_s: float | None = None,
) -> JointConstraints:
    """The procedure of [joint-constraints], Sec. III, for critical points ``task_points`` (K, x_len) (task vectors):
    ``method`` of :func:`analyse_point`; ``env`` an :class:`~ftplan.solver.planning.common.Environment`
    whose obstacles the coverages and the witnesses must keep clear of (None: no collision check)."""
    t0 = time.perf_counter()
    pts, resolved = _checked_points(robot, task_points, method, seeds)
    env = env if env is not None and len(env) else None
    deadline = None if time_limit_s is None else t0 + float(time_limit_s)
    analyses = _analyse_points(robot, pts, step_deg, resolved, env, seeds, deadline)
    certified = all(all(a.certified) for a in analyses)
    notes = _notes(robot, analyses, resolved, env is not None)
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
            certified=certified,
            collision_checked=env is not None,
            notes=notes,
        )
    box, found, unreachable = _witnessed_box(robot, analyses, inter, env)
    witnesses = [th for th, _ in found]
    margins = [mg if th is not None else None for th, mg in found]
    feasible = not unreachable
    free = " and free of the obstacles" if env is not None else ""
    reason = (
        f"every critical point is reachable inside the joint constraints{free}"
        if feasible
        else f"task point(s) {unreachable} cannot be reached inside the joint constraints{free}"
    )
    binding, constrained = _binding(robot, box, analyses)
    return JointConstraints(
        analyses, box, feasible, witnesses, margins, unreachable, ranking, reason, (time.perf_counter() - t0) * 1e3,
        binding, constrained, certified, env is not None, notes,
    )


def _checked_points(robot: Robot, task_points: np.ndarray, method: str, seeds: int) -> tuple[np.ndarray, str]:
    """Check :func:`joint_constraints`' arguments: the task points as a (K, x_len) array (K >= 1),
    the resolved ``method`` (:func:`resolve_method`)."""
    pts = np.atleast_2d(np.asarray(task_points, dtype=float))
    x_len = robot.task_kind.x_len
    if pts.shape[1] != x_len:
        raise InvalidInputError(f"task points need {x_len} values each (m = {robot.m}), got {pts.shape[1]}")
    if len(pts) == 0:
        raise InvalidInputError("at least one task point is needed")
    resolved = resolve_method(robot, method)
    if not (isinstance(seeds, int) and 1 <= seeds <= 64):
        raise InvalidInputError(f"seeds must be an integer in [1, 64], got {seeds!r}")
    return pts, resolved


def _analyse_points(
    robot: Robot, pts: np.ndarray, step_deg: float, resolved: str, env: Any, seeds: int, deadline: float | None
) -> list[PointAnalysis]:
    """:func:`analyse_point` of every task point, after checking that each is reachable (cheap,
    before any manifold is traced); an unreachable point's error names its index."""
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
            analyses.append(analyse_point(robot, x, step_deg, resolved, env, seeds, deadline))
        except UnreachableTargetError as exc:
            raise UnreachableTargetError(
                f"task point {k} {x.tolist()} is not reachable: {exc.message}", target=x.tolist(), index=k
            ) from None
    return analyses


def _witnessed_box(
    robot: Robot, analyses: list[PointAnalysis], inter: list, env: Any
) -> tuple[np.ndarray, list[tuple[np.ndarray | None, float]], list[int]]:
    """One interval per joint from the coverages' intersection ``inter``: when an intersection falls
    apart (several branches), the combinations are tried widest first and the first in which every
    point has a witness is kept; else the first with the fewest points without one.  Returns the box,
    each point's (witness, margin) and the points without a witness."""
    combos = sorted(itertools.product(*inter), key=lambda c: -sum(p[1] - p[0] for p in c))[:_MAX_COMBOS]
    tried = []
    for combo in combos:
        box = np.array(combo, dtype=float)
        found = [witness(robot, a, box, env=env) for a in analyses]
        unreachable = [k for k, (th, _) in enumerate(found) if th is None]
        tried.append((box, found, unreachable))
        if not unreachable:
            break
    # the first combination with the fewest points without a witness
    return min(tried, key=lambda t: len(t[2]))


def _notes(robot: Robot, analyses: list[PointAnalysis], method: str, collisions: bool) -> list[str]:
    """What the answer guarantees and what not (plain sentences)."""
    out = []
    if method == "paths":
        out.append("each coverage interval is attained on the point's pre-image: certified paths (Kantorovich) join "
                   "configurations at its ends; an inner estimate: the true range may be larger")
    else:
        out.append("each coverage interval is attained on the point's pre-image: the traced samples are certified chord by chord")
        bad = [(k, i) for k, a in enumerate(analyses) for i, ok in enumerate(a.certified) if not ok]
        if bad:
            out.append(f"the traced boxes claim values no certified chord attains for (point, joint) {bad[:12]}: there the "
                       "coverage is cut down to the proven values (the traced box is not a proof: the samples within the limits "
                       "may lie on several connected parts)")
    if collisions:
        out.append("coverages and witnesses are restricted to collision-free configurations (the planner's clearance)")
    else:
        out.append("no obstacles given: collisions (and self-collision) are not checked")
    out.append("values outside the constraints are not proven unreachable")
    return out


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
    best first ([joint-constraints], Sec. III: critical tasks go where ``k_fm`` over the manifold is high), over
    :func:`preimage_samples` (planar and spatial arms; r > 2: multi-start IK samples).  Raises
    :class:`UnreachableTargetError` for a candidate without a configuration."""
    out = []
    for k, x in enumerate(np.atleast_2d(candidates)):
        kf = failure_tolerance(robot, preimage_samples(robot, x, step_deg, ik_samples)).k_fm
        out.append((k, float(kf.max()), float(kf.min())))
    return sorted(out, key=lambda r: -r[1])
