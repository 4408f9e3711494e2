"""Certified paths on a pre-image, and the range of each joint over it, for any redundancy r.

The pre-image (self-motion manifold) of a task point x* within the joint limits, and free of the
obstacles when a scene is given, is ``M = {theta : lower <= theta <= upper, g(theta) = 0, c(theta) > 0}``
(``c`` the clearance of :class:`~ftplan.solver.planning.common.Environment`).  The joint-constraints paper's bounding box asks
for the range of each ``theta_j`` over M.  This module finds, from multi-start inverse-kinematics
seeds, paths along M on which ``theta_j`` rises (and falls) until it stops at a local extremum, a
joint limit or a certificate that fails, and *proves* each path: every chord between consecutive
nodes carries a Kantorovich certificate that a continuous curve of M follows it.  So the values of
``theta_j`` between the two ends of one seed's paths are each attained by a configuration of M
(intermediate value theorem along the certified curve) — the range found is an inner estimate of
the true range, never larger than it.

The certificates (the residual, the chords, the junctions, the rounding margins) are those of
:mod:`~ftplan.solver.manifolds.certificate`; the graph of certified chords is
:class:`~ftplan.solver.manifolds.graph.Graph`; the walks on it, :func:`~ftplan.solver.manifolds.walks.walk`.

What is not proven: that the path found the *global* extremum (the true range may be larger: a
path stops at a local extremum, or where a certificate fails, e.g. near a singularity); values
outside the range found are not proven unreachable here
(:func:`~ftplan.solver.planning.exclusion.locked_unreachable` can prove single values).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ftplan.solver.errors import UnreachableTargetError
from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.manifolds.certificate import NODE_TOL, Certificate, certificate, limits, project
from ftplan.solver.manifolds.graph import Graph
from ftplan.solver.manifolds.seeding import ik_solutions
from ftplan.solver.manifolds.walks import walk
from ftplan.solver.robots import Robot
from ftplan.solver.units import TWO_PI

#: steps (accepted or not) per path
MAX_ITERATIONS = 600
#: steps of a walk joining two seeds
CONNECT_ITERATIONS = 100

STOP_REASONS = ("extremum", "limit", "full_turn", "not_certified", "budget")


# ------------------------------------------------------------------------------------------
# joint ranges over a pre-image
# ------------------------------------------------------------------------------------------
@dataclass
class JointRange:
    """A certified range ``[lo, hi]`` [rad] of joint ``joint`` over one connected part of the
    pre-image (in the chart of the graph's nodes for a continuous joint: ``full`` when it spans a
    whole turn), the nodes attaining its ends, why each end stopped (:data:`STOP_REASONS`, or
    ``"path"`` when the end lies on another joint's path) and the part's label."""

    joint: int
    lo: float
    hi: float
    lo_theta: np.ndarray
    hi_theta: np.ndarray
    lo_reason: str
    hi_reason: str
    full: bool
    part: int


@dataclass
class PreimageRanges:
    """The result of :func:`joint_ranges` for one task point: per joint the certified ranges of
    the connected parts found, every certified node (configurations on the pre-image, within the
    limits and free of the obstacles when a scene was given), the seeds, and counts."""

    target: np.ndarray
    ranges: list[list[JointRange]]
    samples: np.ndarray
    seeds: np.ndarray
    parts: int
    timing_ms: float
    iterations: int
    chords: int
    rejected_seeds: int


def _spread(robot: Robot, sols: np.ndarray, count: int) -> np.ndarray:
    """``count`` rows of ``sols`` chosen far apart (farthest-point order from the first)."""
    if len(sols) <= count:
        return sols
    chosen = [0]
    dist = np.full(len(sols), np.inf)
    for _ in range(count - 1):
        diff = sols - sols[chosen[-1]]
        diff = np.where(robot.continuous, (diff + math.pi) % TWO_PI - math.pi, diff)
        dist = np.minimum(dist, np.linalg.norm(diff, axis=1))
        chosen.append(int(np.argmax(dist)))
    return sols[chosen]


def seeds_on(
    robot: Robot, cert: Certificate, x: np.ndarray, pg: np.ndarray, env: Any = None, count: int = 8, ik_samples: int = 64, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Multi-start IK configurations of ``x`` within the limits (and free when ``env``), polished
    onto the certificate residual, spread apart: (S, n), their residuals and Jacobians, and the
    number dropped for collisions."""
    kin = kinematics(robot)
    xp = kin.target_param(x)
    sols = ik_solutions(robot, x, count=ik_samples, seed=seed, kin=kin, xp=xp)
    n, m = robot.n, cert.rows
    empty = (np.zeros((0, n)), np.zeros((0, m)), np.zeros((0, m, n)), 0)
    if not len(sols):
        return empty
    lo, hi = limits(robot)
    sols, g, G = project(robot, cert, pg, np.clip(sols, lo, hi))
    good = (np.linalg.norm(g, axis=1) <= NODE_TOL * max(robot.reach, 1.0)) & _on_branch(robot, kin, sols, xp)
    sols, g, G = sols[good], g[good], G[good]
    dropped = 0
    if env is not None and len(env) and len(sols):
        free = env.clearance(sols) > 0
        dropped = int((~free).sum())
        sols, g, G = sols[free], g[free], G[free]
    if not len(sols):
        return empty[:3] + (dropped,)
    pick = _spread(robot, sols, count)
    idx = [int(np.flatnonzero(np.all(sols == p, axis=1))[0]) for p in pick]
    return sols[idx], g[idx], G[idx], dropped


def _on_branch(robot: Robot, kin: Any, th: np.ndarray, xp: np.ndarray) -> np.ndarray:
    """The configurations that reach the task itself (the kinematics' residual within 1e-6 of the
    reach), not another zero of the certificate residual (``z = -z*``, a half turn, ``phi* + pi``)."""
    if not len(th):
        return np.zeros(0, dtype=bool)
    err = np.linalg.norm(kin.residuals(th, xp), axis=1)
    return np.isfinite(err) & (err < 1e-6 * max(robot.reach, 1.0))


def joint_ranges(
    robot: Robot,
    x: np.ndarray,
    env: Any = None,
    seeds: int = 8,
    ik_samples: int = 64,
    seed: int = 0,
    max_iterations: int = MAX_ITERATIONS,
    deadline: float | None = None,
    connect: bool = True,
) -> PreimageRanges:
    """Certified ranges of each joint over the pre-image of task point ``x`` (module docstring):
    from each of ``seeds`` multi-start IK seeds a walk on which ``theta_j`` rises and one on which
    it falls (every joint), then (``connect``) walks joining seeds of different connected parts,
    each chord certified.  ``env`` restricts the pre-image to free configurations.  Raises
    :class:`UnreachableTargetError` when no seed is found, with the reason."""
    t0 = time.perf_counter()
    kin = kinematics(robot)
    xp = kin.target_param(x)
    cert = certificate(robot)
    pg = cert.param(xp)
    S, gS, GS, dropped = seeds_on(robot, cert, np.asarray(x, float), pg, env, seeds, ik_samples, seed)
    if not len(S):
        found = (f"every inverse-kinematics solution found ({dropped}) is in collision"
                 if dropped else f"no inverse-kinematics solution within the joint limits ({ik_samples} multi-start seeds)")
        raise UnreachableTargetError(f"no configuration of the pre-image found: {found}", target=np.asarray(x).tolist())
    n = robot.n
    graph = Graph(robot, cert, pg, env)
    sid = graph.add(S, gS, GS)
    # rising and falling walks, every seed and joint
    ws = np.repeat(sid, 2 * n)
    wj = np.tile(np.repeat(np.arange(n), 2), len(S))
    wsg = np.tile([-1.0, 1.0], n * len(S))
    ends, why, iterations = walk(graph, ws, wj, wsg, np.full(len(ws), -1), max_iterations, deadline)
    # walks joining seeds of different parts whose union would fill a gap in some joint's values
    # (merging two parts makes their ranges one), the nearest seeds of each pair of parts
    if connect and len(S) > 1:
        lab = graph.labels()
        now, _ = _graph_ranges(graph, {})
        span: dict[int, dict[int, tuple[float, float]]] = {}
        for j, rs in enumerate(now):
            for r in rs:
                span.setdefault(r.part, {})[j] = (r.lo, r.hi)
        best: dict[tuple[int, int], tuple[float, int, int]] = {}
        for a in range(len(S)):
            for b in range(a + 1, len(S)):
                pa, pb = int(lab[sid[a]]), int(lab[sid[b]])
                if pa == pb or min(pa, pb) < 0:
                    continue
                A, B = span.get(pa, {}), span.get(pb, {})
                if not any(j in B and max(A[j][0], B[j][0]) > min(A[j][1], B[j][1]) for j in A):
                    continue
                key = (min(pa, pb), max(pa, pb))
                d = float(np.linalg.norm(S[a] - S[b]))
                if key not in best or d < best[key][0]:
                    best[key] = (d, a, b)
        if best:
            froms = np.array([sid[a] for _, a, _ in best.values()])
            tos = np.array([sid[b] for _, _, b in best.values()])
            _, _, it2 = walk(graph, froms, np.zeros(len(froms), dtype=np.int64), np.ones(len(froms)), tos,
                             min(max_iterations, CONNECT_ITERATIONS), deadline)
            iterations += it2
    reasons: dict[tuple[int, int, float], str] = {}
    for w in range(len(ws)):
        reasons[(int(ends[w]), int(wj[w]), float(wsg[w]))] = str(why[w])
    ranges, parts = _graph_ranges(graph, reasons)
    return PreimageRanges(np.asarray(x, float), ranges, graph.theta[graph.ref_ok].copy(), S, parts,
                          (time.perf_counter() - t0) * 1e3, iterations, graph.chords, dropped)


def _graph_ranges(graph: Graph, reasons: dict[tuple[int, int, float], str]) -> tuple[list[list[JointRange]], int]:
    """Per joint, the certified range of every connected part of the graph with a chord: ``[min_b
    (b_j + rho_b), max_b (b_j - rho_b)]`` over its nodes b (``rho_b`` the distance of b's reference
    zero), and the number of such parts."""
    robot = graph.robot
    n = robot.n
    lab = graph.labels()
    ranges: list[list[JointRange]] = [[] for _ in range(n)]
    rho = np.where(graph.ref_ok, graph.ref_rho, np.inf)
    roots, counts = np.unique(lab[lab >= 0], return_counts=True)
    parts = [int(r) for r, c in zip(roots, counts) if c >= 2]
    for part in parts:
        idx = np.flatnonzero(lab == part)
        for j in range(n):
            vlo = graph.theta[idx, j] + rho[idx]
            vhi = graph.theta[idx, j] - rho[idx]
            a, b = idx[int(np.argmin(vlo))], idx[int(np.argmax(vhi))]
            lo_v, hi_v = float(vlo.min()), float(vhi.max())
            if not lo_v < hi_v:
                continue
            full = bool(robot.continuous[j] and hi_v - lo_v >= TWO_PI)
            ranges[j].append(JointRange(j, lo_v, hi_v, graph.theta[a].copy(), graph.theta[b].copy(),
                                        reasons.get((int(a), j, -1.0), "path"), reasons.get((int(b), j, 1.0), "path"), full, part))
    return ranges, len(parts)


def polyline_ranges(
    robot: Robot, x: np.ndarray, polylines: list[tuple[np.ndarray, bool]], extra: list[np.ndarray] | None = None, env: Any = None
) -> PreimageRanges:
    """Certified ranges from given samples of the pre-image (the traced curves or spirals of
    :mod:`~ftplan.solver.manifolds.tracing` and :mod:`~ftplan.solver.manifolds.spiral`): each polyline's
    nodes (ordered, ``closed`` for a loop; one continuous chart) are polished onto the certificate
    residual and consecutive nodes joined by certified chords; each of ``extra`` (e.g. refined
    extrema) is joined to its nearest node.  A chord whose certificate fails splits its polyline into
    parts."""
    t0 = time.perf_counter()
    kin = kinematics(robot)
    xp = kin.target_param(x)
    cert = certificate(robot)
    pg = cert.param(xp)
    graph = Graph(robot, cert, pg, env)
    lo, hi = limits(robot)
    ia, ib = [], []
    for nodes, closed in polylines:
        nodes = np.atleast_2d(np.asarray(nodes, dtype=float))
        if len(nodes) < 2:
            continue
        if closed:  # the loop's last chord, to the first node in the chart of the last
            diff = nodes[0] - nodes[-1]
            nodes = np.concatenate([nodes, (nodes[-1] + np.where(robot.continuous, (diff + math.pi) % TWO_PI - math.pi, diff))[None]])
        th = np.clip(nodes, lo, hi)
        th, g, G = project(robot, cert, pg, th, np.zeros(th.shape, dtype=bool))
        keep = _on_branch(robot, kin, th, xp)
        ids = graph.add(th, g, G)
        ids = np.where(keep, ids, -1)
        ia += ids[:-1].tolist()
        ib += ids[1:].tolist()
    for e in extra or []:
        if not graph.size:
            break
        base = graph.theta
        diff = np.asarray(e, float) - base
        diff = np.where(robot.continuous, (diff + math.pi) % TWO_PI - math.pi, diff)
        k = int(np.argmin(np.linalg.norm(diff, axis=1)))
        th, g, G = project(robot, cert, pg, np.clip(base[k] + diff[k], lo, hi)[None], np.zeros((1, robot.n), dtype=bool))
        if _on_branch(robot, kin, th, xp)[0]:
            ia.append(k)
            ib.append(int(graph.add(th, g, G)[0]))
    a_, b_ = np.array(ia, dtype=np.int64), np.array(ib, dtype=np.int64)
    use = (a_ >= 0) & (b_ >= 0)
    graph.connect(a_[use], b_[use])
    ranges, parts = _graph_ranges(graph, {})
    return PreimageRanges(np.asarray(x, float), ranges, graph.theta[graph.ref_ok].copy(), np.zeros((0, robot.n)), parts,
                          (time.perf_counter() - t0) * 1e3, 0, graph.chords, 0)



__all__ = ["STOP_REASONS", "JointRange", "PreimageRanges", "joint_ranges", "polyline_ranges", "seeds_on"]
