"""The surface method for arms with two or more degrees of redundancy (r >= 2).

For one start configuration theta_s (given, or chosen on M_s) the goal curve gamma_g of
:mod:`ftplan.solver.planning.goal_curve` takes the place of the path-planning paper's goal segment ("A Computational
Feasibility Study of Failure-Tolerant Path Planning", Sec. III-B): it is an :class:`Arc` on M_g
meeting every failure hyperplane, so the pair search, the fan of monotonic paths and its proofs
(:func:`ftplan.solver.planning.surface.sufficient_condition`) and the level-set recovery
(:mod:`ftplan.solver.planning.recovery`) run on it unchanged.

From a start task point, M_s is sampled by multi-start inverse kinematics (:data:`START_SAMPLES`
seeds, Newton-projected onto M_s; tracing the whole r-dimensional M_s costs seconds), the collision-free samples are scored by the joint-space
distance to the nearest goal sample (a short fan is likelier free) plus :data:`GAP_WEIGHT` times the
largest per-joint distance of theta_s,j to the goal samples' values of joint j (a hyperplane far
from every goal sample likely misses M_g) and the best
:data:`MAX_STARTS`, at least 10 degrees apart, are tried in that order.

Statuses.  ``necessary_condition_failed`` only where it is proven: joint j's failure hyperplane
misses M_g.  From a start configuration, for a joint without a goal configuration on its
hyperplane: the branch and bound of :mod:`ftplan.solver.planning.exclusion` proves that joint j
locked at theta_s,j cannot put the tool point at the goal's position (any r; for r <= 2 a short
first try, position tasks only), else (r <= 2) theta_s,j lies outside the projection of every
component of M_g onto theta_j.  From a start task point (r <= 2): the projections of M_s and M_g
onto theta_j are disjoint.  The projections are the joint-constraints paper's bounding boxes from NLP extrema
(:mod:`ftplan.solver.manifolds.bounds`, on the components the tracer finds; r <= 2 only, where M_g can be
traced).  Every other failure is ``no_failure_surface`` with the reason (the joint without a goal
configuration, the connection that failed, or the surface search's rejections).
"""

from __future__ import annotations

import time

import numpy as np

from ftplan.solver.deadline import check_deadline
from ftplan.solver.errors import TimeBudgetExceededError, UnreachableTargetError
from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.manifolds.bounds import contains, intersect, manifold_boxes, union
from ftplan.solver.manifolds.seeding import ik_solutions
from ftplan.solver.manifolds.types import SelfMotion
from ftplan.solver.planning import joint_box, near, pipeline
from ftplan.solver.planning.common import Environment
from ftplan.solver.planning.exclusion import locked_unreachable
from ftplan.solver.planning.goal_curve import goal_configurations, goal_curve
from ftplan.solver.planning.split import split_goal
from ftplan.solver.planning.steps import candidate_pairs, manifold
from ftplan.solver.planning.surface import REJECT_START, SurfaceFound, chords_free, sufficient_condition
from ftplan.solver.planning.types import (
    STATUS_GUARANTEED,
    STATUS_NC_FAILED,
    STATUS_NO_SURFACE,
    Arc,
    Diagnosis,
    FailedJoint,
    Plan,
    PlanOptions,
    Status,
    Surface,
    SurfaceStats,
)
from ftplan.solver.robots import Robot, joint_difference
from ftplan.solver.units import DEG

#: start configurations tried at most from a start task point
MAX_STARTS = 6
#: goal samples (inverse-kinematics solutions) used as NLP seeds
GOAL_SAMPLES = 64
#: weight of the largest per-joint gap to the goal samples' values in a start sample's score
GAP_WEIGHT = 5.0
#: start samples (inverse-kinematics solutions) scored from a start task point
START_SAMPLES = 256
#: tracing step of the manifolds whose bounding boxes prove the necessary condition false [deg]
PROOF_STEP_DEG = 5.0
#: a start value closer than this to a projection of M_g [rad] does not count as outside it
NC_TOLERANCE = 1e-6
#: time budget of one locked-joint exclusion proof (:mod:`.exclusion`) for r >= 3 [s]
EXCLUSION_BUDGET_S = 2.0
#: its budget for r <= 2, tried before the bounding boxes (position tasks only) [s]
EXCLUSION_FIRST_TRY_S = 0.25


class AccumulatingClock(pipeline.Clock):
    """Step timings [ms], accumulated over the start configurations tried."""

    def lap(self, step: str) -> None:
        now = time.perf_counter()
        self.ms[step] += (now - self.last) * 1e3
        self.last = now
        self.ms["total"] = (now - self.t0) * 1e3


def _goal_samples(robot: Robot, goal: np.ndarray, env: Environment) -> np.ndarray:
    """Collision-free configurations of M_g (multi-start IK), the NLP's extra seeds."""
    try:
        Q = ik_solutions(robot, goal, GOAL_SAMPLES, seed=1)
    except UnreachableTargetError:
        Q = np.zeros((0, robot.n))
    if not len(Q):
        raise UnreachableTargetError(f"the goal {goal.tolist()} is not reachable within the joint limits", target=goal.tolist(), role="goal")
    return Q[env.clearance(Q) > 0]


def _start_candidates(
    robot: Robot, start: np.ndarray, env: Environment, targets: np.ndarray, box: joint_box.Box | None = None
) -> tuple[np.ndarray, int, int]:
    """The start configurations to try (at most :data:`MAX_STARTS`, best first), the number of
    M_s samples and of the collision-free ones (with joint constraints ``box`` the starts are inside it)."""
    S = ik_solutions(robot, start, START_SAMPLES, seed=2)
    if not len(S):
        raise UnreachableTargetError(f"the start {start.tolist()} is not reachable within the joint limits", target=start.tolist(), role="start")
    total = len(S)
    S = S[env.clearance(S) > 0]
    free = len(S)
    if box is not None:
        S = S[joint_box.inside(robot, box, S)]  # the nominal path starts at theta_s: inside the joint constraints
    if not len(S) or not len(targets):
        return S[:MAX_STARTS], total, free
    # per joint, how far theta_s,j is from the goal samples' values (H_j likely misses M_g when far),
    # then the joint-space distance to the nearest goal sample
    diff = joint_difference(robot, S[:, None, :], targets[None, :, :])  # (S, T, n)
    gap = np.abs(diff).min(axis=1).max(axis=1)
    d = np.linalg.norm(diff, axis=2).min(axis=1) + GAP_WEIGHT * gap
    out: list[np.ndarray] = []
    for i in np.argsort(d, kind="stable"):
        if all(np.linalg.norm(joint_difference(robot, S[i], q)) >= 10 * DEG for q in out):
            out.append(S[i])
        if len(out) == MAX_STARTS:
            break
    return np.array(out), total, free


def _projections(robot: Robot, sm: SelfMotion, joints: list[int] | None = None) -> list[list[tuple[float, float]]]:
    """Per joint, the union of the components' bounding intervals ([joint-constraints], :mod:`ftplan.solver.manifolds.bounds`),
    each end widened by :data:`NC_TOLERANCE` where the NLP refined the extremum and by the spiral's
    turn spacing (three steps: every point of the traced surface lies within it of a sample, and
    ``|d theta_j| <= |d theta|``) where it did not (e.g. at a singular extremum, where IPOPT's
    constraint qualification fails and the best sample stands).  With ``joints``, only their
    extrema are refined by the NLP; the other joints' intervals keep the widened sampled extrema."""
    boxes = manifold_boxes(robot, sm, joints=joints)
    out = []
    for i in range(robot.n):
        ivs = []
        for b in boxes:
            lo, hi = (float(v) for v in b.bounds[i])
            if not b.full_circle[i]:
                mn, mx = b.minima[i], b.maxima[i]
                w = 3 * max(c.step for c in sm.components)
                lo -= NC_TOLERANCE if mn is not None and mn.refined else w
                hi += NC_TOLERANCE if mx is not None and mx.refined else w
            ivs.append((lo, hi))
        out.append(union(ivs, bool(robot.continuous[i])))
    return out


def _text(intervals: list[tuple[float, float]]) -> str:
    return ", ".join(f"[{lo:.6g}, {hi:.6g}]" for lo, hi in intervals)


def _excluded(robot: Robot, goal: np.ndarray, theta_s: np.ndarray, joints: list[int], deadline: float) -> tuple[int, str] | None:
    """A joint among ``joints`` that :func:`~ftplan.solver.planning.exclusion.locked_unreachable`
    proves unable to reach the goal's position locked at its start value, with the argument as
    text, or None.  For r <= 2 only for position tasks (the bounding boxes below use the whole
    task), with a shorter budget.  Past ``deadline`` :class:`TimeBudgetExceededError` (an untried
    proof is not a "not proven")."""
    if robot.r <= 2 and robot.task != "position":
        return None
    budget = EXCLUSION_BUDGET_S if robot.r > 2 else EXCLUSION_FIRST_TRY_S
    for j in joints:
        left = deadline - time.perf_counter()
        if left <= 0:  # not "nothing proven": the proof was not tried
            check_deadline("the necessary condition's exclusion proofs")
            raise TimeBudgetExceededError("planning ran past its time budget before the exclusion proofs", phase="exclusion")
        proof = locked_unreachable(robot, j, float(theta_s[j]), goal, min(budget, left))
        if proof is not None:
            return j, proof.text()
    return None


def _proven_outside(robot: Robot, goal: np.ndarray, theta_s: np.ndarray, joints: list[int], deadline: float) -> tuple[int, str] | None:
    """A joint among ``joints`` proven unable to reach the goal locked at its start value, with the
    argument as text: the exclusion of :func:`_excluded`, else (r <= 2) a start value outside the
    projection of M_g onto the joint; or None (nothing proven)."""
    excluded = _excluded(robot, goal, theta_s, joints, deadline)
    if excluded is not None or robot.r > 2:
        return excluded
    proj = _projections(robot, manifold(robot, goal, "goal", PROOF_STEP_DEG), joints)
    for j in joints:
        cont = bool(robot.continuous[j])
        if not any(contains(iv, float(theta_s[j]), cont) for iv in proj[j]):
            return j, f"the projection of the goal self-motion manifold onto joint {j} is {_text(proj[j])} ([joint-constraints] bounding boxes)"
    return None


def _disjoint_projection(robot: Robot, start: np.ndarray, goal: np.ndarray) -> tuple[int, str, str] | None:
    """A joint whose projections of M_s and M_g are disjoint (with both as text), or None."""
    if robot.r > 2:
        return None
    ps = _projections(robot, manifold(robot, start, "start", PROOF_STEP_DEG))
    pg = _projections(robot, manifold(robot, goal, "goal", PROOF_STEP_DEG))
    for j in range(robot.n):
        if not intersect(ps[j], pg[j]):
            return j, _text(ps[j]), _text(pg[j])
    return None


def _try_start(
    robot: Robot,
    theta_s: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    xp: np.ndarray,
    env: Environment,
    samples: np.ndarray,
    options: PlanOptions,
    stats: SurfaceStats,
    deadline: float,
    clock: AccumulatingClock,
    unjoined: list[np.ndarray],
) -> tuple[SurfaceFound | None, str, list[int]]:
    """One start configuration: goal configurations, goal curve, surface.  Returns the surface
    found (or None), the reason, and the joints without a goal configuration; when every joint has
    a goal configuration but no goal curve joins them, they are appended to ``unjoined``."""
    if near.may_apply(robot, start, goal, options.step_deg):
        trivial = _trivial(robot, theta_s, xp, env, options, stats)
        if trivial is not None:
            return trivial, "", []
    gc = goal_configurations(robot, theta_s, xp, env, samples)
    missing = gc.missing
    if missing:
        clock.lap("obstacle_free")
        names = ", ".join(f"joint {j} at {float(theta_s[j]):.6g} rad{robot.joint_name(j)}" for j in missing)
        return None, f"no collision-free goal configuration found on the failure hyperplane of {names}", missing
    stats.Ms_nc_fraction += 1.0
    curve = goal_curve(robot, [g for g in gc.configs if g is not None], xp, env, options.step_deg * DEG)
    clock.lap("obstacle_free")
    if curve.arc is None:
        unjoined.extend(g for g in gc.configs if g is not None)
        return None, curve.reason, []
    stats.nc_arcs = max(stats.nc_arcs, 1)
    stats.gamma_g_nc_length_deg = stats.gamma_g_nc_length_deg or curve.arc.lap_length_deg(closing=False)
    arcs = [curve.arc]
    pairs = candidate_pairs(robot, theta_s[None], arcs, np.ones((1, 1), bool))
    tried = stats.pairs_tried
    try:
        found = sufficient_condition(robot, theta_s[None], arcs, pairs, xp, env, options, stats, deadline)
    except TimeBudgetExceededError as exc:
        stats.pairs_tried += tried
        clock.attach_to(exc, stats, replace=True)
        raise
    stats.pairs_tried += tried
    clock.lap("sufficient")
    if found is None:
        why = ", ".join(f"{k}: {v}" for k, v in sorted(stats.rejections.items())) or "no window"
        return None, f"no proven failure surface onto the goal curve ({len(pairs)} windows; rejections {why})", []
    return found, "", []


def _diagnosis(theta_s: np.ndarray, missing: list[int], rejections_before: dict[str, int], stats: SurfaceStats) -> Diagnosis:
    """The diagnosis of one start configuration that gave no surface: the joints without a found
    goal configuration (step ``necessary``), or the surface search's most frequent new rejection
    (step ``sufficient``; None when the goal curve could not be connected)."""
    if missing:
        return Diagnosis("necessary", theta_s.copy(), tuple(FailedJoint(j, float(theta_s[j]), "not_found") for j in missing))
    new = {k: v - rejections_before.get(k, 0) for k, v in stats.rejections.items()}
    new = {k: v for k, v in new.items() if v > 0}
    rejection = max(sorted(new), key=lambda k: new[k]) if new else None
    return Diagnosis("sufficient", theta_s.copy(), (), (), False, rejection)


def _trivial(
    robot: Robot, theta_s: np.ndarray, xp: np.ndarray, env: Environment, options: PlanOptions, stats: SurfaceStats
) -> SurfaceFound | None:
    """Start and goal closer than one step: the chord from theta_s to its least-norm projection onto
    M_g as a one-path surface, when every locked-joint correction from it is proven free
    (:mod:`ftplan.solver.planning.near`, whose argument holds for any r)."""
    h = options.step_deg * DEG
    P = near.projections(robot, theta_s[None], xp)
    gap = float(np.linalg.norm(P[0] - theta_s))
    if not (np.isfinite(gap) and gap < h):
        return None
    box = options.joint_constraints
    if box is not None and not joint_box.path_inside(robot, box, np.stack([theta_s, P[0]])):
        chord = np.stack([theta_s, P[0]])
        stats.box_violation = stats.box_violation or joint_box.describe(robot, box, chord, "the straight path to the goal manifold")
        return None
    stats.paths_tried += 1
    stats.pairs_tried += 1
    if not chords_free(robot, theta_s[None], P, xp, env, certify=True)[0]:
        stats.reject("near_corrections_not_proven")
        return None
    g = P[0]
    surface = Surface(np.stack([theta_s, g])[None], np.ones(1, bool), g[None].copy(), np.full(1, -1), 0, trivial=True)
    return SurfaceFound(surface, theta_s.copy(), Arc(g[None].copy(), env.clearance(g[None]), 1, False), gap / DEG)


def plan_redundant(
    robot: Robot,
    start: np.ndarray,
    goal: np.ndarray,
    env: Environment,
    options: PlanOptions,
    deadline: float,
    start_configuration: np.ndarray | None = None,
) -> Plan:
    """The surface method for r >= 2 (module docstring): ``guaranteed`` with its surface, or
    ``necessary_condition_failed`` / ``no_failure_surface`` with the reason.  Raises
    :class:`UnreachableTargetError` for a start or goal outside the workspace and
    :class:`TimeBudgetExceededError` past ``deadline`` (``time.perf_counter()`` seconds; checked in
    every phase, :mod:`ftplan.solver.deadline`), carrying the partial ``stats`` and ``timings_ms``."""
    clock = AccumulatingClock()
    stats = SurfaceStats()
    with pipeline.planning_budget(options, deadline, clock, stats):
        return _plan_redundant(robot, start, goal, env, options, deadline, start_configuration, clock, stats)


def _no_start_verdict(options: PlanOptions, ms_free: int) -> pipeline.Verdict:
    """The answer when no start configuration is left to try: none collision-free on M_s, or (with
    joint constraints) none of the ``ms_free`` collision-free ones inside them."""
    if options.joint_constraints is not None and ms_free:
        why = joint_box.reason(f"none of the {ms_free} collision-free start configurations found on the start self-motion manifold "
                               "is inside them", "")
        return STATUS_NO_SURFACE, why, Diagnosis("sufficient", rejection=REJECT_START)
    return STATUS_NO_SURFACE, "no collision-free start configuration found on the start self-motion manifold", Diagnosis("obstacle_free")


def _check_time(deadline: float, options: PlanOptions, clock: AccumulatingClock, stats: SurfaceStats) -> None:
    """The time-budget check before each start configuration (carrying the partial ``stats`` and ``timings_ms``)."""
    if time.perf_counter() > deadline:
        exc = TimeBudgetExceededError(f"planning ran past its time budget of {options.time_limit_s:g} s", time_limit_s=options.time_limit_s)
        clock.attach_to(exc, stats)
        raise exc


def _found_reason(robot: Robot, found: SurfaceFound) -> str:
    """The reason of a guaranteed plan: the trivial chord (start and goal closer than one step) or the fan onto a goal curve."""
    if found.surface.trivial:
        return (f"start and goal are closer than one step: the straight path from the start configuration to the goal self-motion "
                f"manifold ({found.window_length_deg * DEG:.3g} rad), every locked-joint correction from it proven collision-free")
    return (f"failure surface found: {len(found.surface.nodes)} monotonic paths from the start configuration to a goal "
            f"curve on the {robot.r}-dimensional goal self-motion manifold, proven collision-free")


def _given_start_verdict(
    robot: Robot,
    goal: np.ndarray,
    theta_s: np.ndarray,
    missing: list[int],
    unjoined: list[np.ndarray],
    deadline: float,
    clock: AccumulatingClock,
    unfinished: list[str] | None = None,
) -> pipeline.Verdict | None:
    """The necessary condition proven false from a given start configuration that gave no surface:
    a joint without a goal configuration (``missing``) proven unable to reach the goal locked at its
    start value, or the goal configurations of every joint (``unjoined``) split into parts that are
    not connected; or None (nothing proven; the split's proofs that ran out of time are put in
    ``unfinished``, :func:`split_goal`)."""
    if missing:
        proof = _proven_outside(robot, goal, theta_s, missing, deadline)
        clock.lap("necessary")
        if proof is not None:
            j, why = proof
            return (
                STATUS_NC_FAILED,
                f"from the given start configuration, joint {j} locked at {float(theta_s[j]):.6g} rad{robot.joint_name(j)} "
                f"cannot reach the goal: {why}",
                Diagnosis("necessary", theta_s.copy(), (FailedJoint(j, float(theta_s[j]), "unreachable"),)),
            )
    if unjoined:
        split = split_goal(robot, theta_s, goal, unjoined, deadline, unfinished)
        clock.lap("necessary")
        if split is not None:
            return (
                STATUS_NC_FAILED,
                f"from the given start configuration, the failure hyperplanes of joints {split.low} and {split.high} meet the "
                f"goal self-motion manifold only on parts that are not connected: {split.text(robot)}",
                Diagnosis("necessary", theta_s.copy(), (
                    FailedJoint(split.low, split.low_value, "other_segment"),
                    FailedJoint(split.high, split.high_value, "other_segment"),
                )),
            )
    return None


def _disjoint_verdict(
    robot: Robot, start: np.ndarray, goal: np.ndarray, starts: np.ndarray, clock: AccumulatingClock
) -> pipeline.Verdict | None:
    """The necessary condition proven false from a start task point whose every start configuration
    tried missed some joint's goal configuration: a joint whose projections of M_s and M_g are
    disjoint; or None."""
    disjoint = _disjoint_projection(robot, start, goal)
    clock.lap("necessary")
    if disjoint is None:
        return None
    j, s_iv, g_iv = disjoint
    q = starts[0]  # any start on M_s loses the goal; the first one tried is the one named
    return (
        STATUS_NC_FAILED,
        f"joint {j} takes the values {s_iv} on the start self-motion manifold and {g_iv} on the goal self-motion "
        "manifold (the joint-constraints paper's bounding boxes): locked anywhere on M_s it cannot reach the goal",
        Diagnosis("necessary", q.copy(), (FailedJoint(j, float(q[j]), "unreachable"),)),
    )


def _plan_redundant(
    robot: Robot,
    start: np.ndarray,
    goal: np.ndarray,
    env: Environment,
    options: PlanOptions,
    deadline: float,
    start_configuration: np.ndarray | None,
    clock: AccumulatingClock,
    stats: SurfaceStats,
) -> Plan:
    kin = kinematics(robot)
    xp = kin.target_param(goal)
    if start_configuration is None:
        kin.target_param(start)
    samples = _goal_samples(robot, goal, env)
    if start_configuration is not None:
        starts, ms_samples, ms_free = np.asarray(start_configuration, float)[None], 1, 1
    else:
        starts, ms_samples, ms_free = _start_candidates(robot, start, env, samples, options.joint_constraints)
    stats.Ms_samples, stats.Ms_obstacle_free_fraction = ms_samples, ms_free / max(ms_samples, 1)
    tried = 0
    clock.lap("manifolds")

    def finish(status: Status, reason: str, found: SurfaceFound | None = None, diagnosis: Diagnosis | None = None) -> Plan:
        stats.Ms_nc_fraction /= max(tried, 1)
        # plan_result appends the diagnosis clause to the reason (once)
        return pipeline.plan_result(robot, goal, env, options, status, reason, stats, clock, found, diagnosis)

    if not len(starts):
        status, why, d = _no_start_verdict(options, ms_free)
        return finish(status, why, diagnosis=d)
    reasons: list[str] = []
    first: Diagnosis | None = None  # the diagnosis of the first (best scored) start configuration
    all_missing = True
    for theta_s in starts:
        _check_time(deadline, options, clock, stats)
        tried += 1
        rejections_before = dict(stats.rejections)
        unjoined: list[np.ndarray] = []
        found, reason, missing = _try_start(robot, theta_s, start, goal, xp, env, samples, options, stats, deadline, clock, unjoined)
        if found is not None:
            return finish(STATUS_GUARANTEED, _found_reason(robot, found), found)
        reasons.append(reason)
        if first is None:
            first = _diagnosis(theta_s, missing, rejections_before, stats)
        all_missing &= bool(missing)
        if start_configuration is not None:
            unfinished: list[str] = []
            verdict = _given_start_verdict(robot, goal, theta_s, missing, unjoined, deadline, clock, unfinished)
            if verdict is not None:
                return finish(verdict[0], verdict[1], diagnosis=verdict[2])
            if unfinished:
                more = f" (and {len(unfinished) - 1} more)" if len(unfinished) > 1 else ""
                reasons[-1] += f"; undecided for lack of time: {unfinished[0]}{more}, a longer time limit may decide"
    if start_configuration is None and all_missing:
        verdict = _disjoint_verdict(robot, start, goal, starts, clock)
        if verdict is not None:
            return finish(verdict[0], verdict[1], diagnosis=verdict[2])
    head = reasons[0] if len(reasons) == 1 else f"{len(reasons)} start configurations tried; the first: {reasons[0]}"
    return finish(STATUS_NO_SURFACE, head, diagnosis=first)
