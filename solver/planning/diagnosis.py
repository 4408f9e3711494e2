"""Why a plan is not guaranteed: the :class:`~ftplan.solver.planning.types.Diagnosis` of a plan
that stops at the path-planning paper's necessary condition or finds no failure surface ("A Computational Feasibility
Study of Failure-Tolerant Path Planning", Sec. III).

The necessary condition (eq. (6)) asks that every failure hyperplane ``H_j(theta_s) = {theta_j =
theta_s,j}`` of a start configuration meet one collision-free part ``gamma_g`` of the goal
self-motion manifold ``M_g``.  When it fails, the diagnosis takes the start configuration and the
part with the most hyperplanes met (the closest), and classifies each joint j whose hyperplane
misses that part:

- ``unreachable``: ``H_j`` meets no component of ``M_g`` at all (ignoring obstacles): with joint j
  locked at ``theta_s,j`` the goal cannot be reached within the joint limits;
- ``in_collision``: ``H_j`` meets ``M_g`` only where the arm collides (the obstacles hit at the
  crossings are the blocking ones);
- ``other_segment``: ``H_j`` meets another collision-free part, but not the one the others meet.

When the condition holds but no failure surface is proven, the last candidate pair is built again
(the planner is deterministic) for its rejection reason, and the obstacle nearest to the arm at the
least clear configuration of its straight fan is named.  Angles in radians.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ftplan.solver.geometry.obstacles import Obstacles
from ftplan.solver.manifolds.types import SelfMotion
from ftplan.solver.planning.common import Environment
from ftplan.solver.planning.steps import Pair, crossings, hyperplanes_met, manifolds
from ftplan.solver.planning.surface import MIN_WINDOW_RAD, failure_surface, node_configs
from ftplan.solver.planning.types import Arc, Diagnosis, FailedJoint, LockReason, PlanOptions, SurfaceStats
from ftplan.solver.robots import Robot, joint_difference
from ftplan.solver.units import DEG


# --------------------------------------------------------------------------- obstacles
def obstacle_clearances(env: Environment, thetas: np.ndarray) -> np.ndarray:
    """(K, n) configurations [rad] -> (K, P) clearance [length] of the arm to each obstacle alone
    (the obstacle part of :meth:`Environment.clearance`, one obstacle at a time)."""
    thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
    P = len(env.obstacles)
    discs = env.disc_obstacles
    if discs is not None and P and len(thetas):
        if env._polyline:
            pts = env.robot.joint_points(thetas)
            a, b = pts[:, :-1], pts[:, 1:]
        else:
            seg = env.robot.collision_segments(thetas)
            a, b = seg[:, :, 0], seg[:, :, 1]
        return disc_clearances(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64), discs, env.radius)
    out = np.full((len(thetas), P), np.inf)
    for k in range(P):
        out[:, k] = env.only(k).clearance(thetas)
    return out


def contacts(env: Environment, theta: np.ndarray, limit: int = 3) -> list[tuple[str, str, float]]:
    """The collisions of the configuration ``theta`` (n,) [rad], deepest first (at most ``limit``):
    ``(link, link or obstacle name, penetration depth [length])``.  The depth is the real one:
    ``r_a + r_b - dist`` for two checked links (as in :meth:`Environment.clearance`), and
    for an obstacle hit (:func:`obstacle_clearances`) its certified bound against each element;
    per link pair, the deepest of its elements'."""
    from ftplan.solver.geometry.arm import segment_clearance
    from ftplan.solver.geometry.distances import segment_segment_distance

    model = env.robot.collision_model()
    q = np.asarray(theta, dtype=float).reshape(1, -1)
    seg = env.robot.collision_segments(q)[0]  # (E, 2, d)
    out: list[tuple[str, str, float]] = []
    for i, j in env.pairs:
        d = float(segment_segment_distance(seg[i, 0], seg[i, 1], seg[j, 0], seg[j, 1])) - env.radius[i] - env.radius[j]
        if d <= 0:
            out.append((model.link[i], model.link[j], -d))
    obs, discs = env.obstacles, env.disc_obstacles
    for k in np.flatnonzero(obstacle_clearances(env, q)[0] <= 0) if len(obs) else []:
        for e in range(len(seg)):
            a, b, r = seg[None, e : e + 1, 0], seg[None, e : e + 1, 1], env.radius[e : e + 1]
            if discs is not None:
                c = float(segment_clearance(a, b, Obstacles(discs.centers[k : k + 1], discs.radii[k : k + 1]), r)[0])
                name = f"obstacle {k}"
            elif env.skip is not None and env.skip[e, k]:
                continue
            else:
                c = float(obs.subset([int(k)]).distance_lower_bound(a, b, r)[0])
                name = obs.names[k]
            if c <= 0:
                out.append((model.link[e], name, -c))
    deepest: dict[tuple[str, str], float] = {}
    for a_, b_, depth in out:
        deepest[(a_, b_)] = max(depth, deepest.get((a_, b_), 0.0))
    return sorted(((a_, b_, d) for (a_, b_), d in deepest.items()), key=lambda t: -t[2])[:limit]


#: (configuration, capsule, obstacle) terms per chunk of :func:`disc_clearances`
_TERMS = 50_000


def disc_clearances(a: np.ndarray, b: np.ndarray, obstacles: Obstacles, rho: np.ndarray) -> np.ndarray:
    """(K, L, d) capsule core segments ``a -> b`` with radii ``rho`` (L,) among P discs / balls ->
    (K, P) clearance [length] to each obstacle alone: column p is, bit for bit, the clearance of
    :func:`ftplan.solver.geometry.arm.segment_clearance`'s numpy path with obstacle p alone (which
    :func:`obstacle_clearances` computed one obstacle at a time), and within rounding its compiled
    path's (a report: it attributes contacts, it proves nothing).

    Per term: ``w = c_p - a_l``, ``t = clip((w_0 ab_0 + w_1 ab_1 [+ w_2 ab_2]) inv_l, 0, 1)`` with
    ``inv_l = 1 / |ab_l|^2`` (0 for a zero-length core), ``s = (w_0 - t ab_0)^2 + ...`` (sums left
    to right, the same IEEE operations as that function).  With one obstacle the radii are uniform,
    so with one capsule radius for all links the value is ``(sqrt(min_l s) - r_p) - rho_0``, else
    ``min_l ((sqrt(s) - r_p) - rho_l)``, as there; a NaN term makes the entry NaN (numpy's ``min``)."""
    K, L, d = a.shape
    centers, radii = obstacles.centers, obstacles.radii
    P = centers.shape[0]
    out = np.full((K, P), np.inf)
    if K == 0 or L == 0 or P == 0:
        return out
    ab = b - a
    ab2 = np.sum(ab * ab, axis=-1)
    with np.errstate(divide="ignore"):
        inv_ab2 = np.where(ab2 > 0.0, 1.0 / np.where(ab2 > 0.0, ab2, 1.0), 0.0)
    uniform = bool(np.all(rho == rho[0]))
    kc = max(1, _TERMS // (L * P))
    for k0 in range(0, K, kc):
        k1 = min(K, k0 + kc)
        w = [centers[None, None, :, c] - a[k0:k1, :, c, None] for c in range(d)]  # d x (k, L, P)
        B = [ab[k0:k1, :, c, None] for c in range(d)]
        t = w[0] * B[0]
        for c in range(1, d):
            t = t + w[c] * B[c]
        t = np.clip(t * inv_ab2[k0:k1, :, None], 0.0, 1.0)
        e = w[0] - t * B[0]
        s = e * e
        for c in range(1, d):
            e = w[c] - t * B[c]
            s = s + e * e
        if uniform:
            out[k0:k1] = (np.sqrt(s.min(axis=1)) - radii[None, :]) - rho[0]
        else:
            out[k0:k1] = ((np.sqrt(s) - radii[None, None, :]) - rho[None, :, None]).min(axis=1)
    return out


def self_colliding(env: Environment, thetas: np.ndarray) -> np.ndarray:
    """(K,) bool: the arm touches itself (a checked link pair at distance <= 0)."""
    thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
    if not len(env.pairs):
        return np.zeros(len(thetas), dtype=bool)
    return np.asarray(env.self_clearance(env.robot.collision_segments(thetas)) <= 0)


def colliding_obstacles(env: Environment, thetas: np.ndarray) -> tuple[tuple[int, ...], bool]:
    """The obstacles that some of the configurations ``thetas`` hit (clearance <= 0), those hit by
    the most configurations first (then by index), and whether some configuration self-collides."""
    if not len(np.atleast_2d(thetas)):
        return (), False
    hit = obstacle_clearances(env, thetas) <= 0
    counts = hit.sum(axis=0)
    order = sorted((k for k in range(len(counts)) if counts[k] > 0), key=lambda k: (-int(counts[k]), k))
    return tuple(order), bool(self_colliding(env, thetas).any())


def nearest_obstacles(env: Environment, thetas: np.ndarray) -> tuple[tuple[int, ...], bool]:
    """At the least clear of the configurations ``thetas`` (smallest :meth:`Environment.clearance`):
    the obstacles it hits, or the nearest obstacle when it hits none; and whether it self-collides."""
    thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
    if not len(thetas) or len(env) == 0:
        return (), False
    q = thetas[int(np.argmin(env.clearance(thetas)))][None]
    oc = obstacle_clearances(env, q)[0]
    hit = tuple(int(k) for k in np.flatnonzero(oc <= 0))
    if not hit and len(oc):
        hit = (int(np.argmin(oc)),)
    return hit, bool(self_colliding(env, q)[0])


# ------------------------------------------------------------------ the necessary condition
def component_arcs(robot: Robot, mg: SelfMotion) -> list[Arc]:
    """Every component of ``M_g`` as one arc (collisions ignored; a closed loop with its closing
    sample), for the hyperplane test of :func:`~ftplan.solver.planning.steps.hyperplanes_met`."""
    out = []
    for comp in mg.components:
        U = comp.unwrapped(robot)
        if comp.closed and len(U) > 1:
            U = np.concatenate([U, U[-1:] + joint_difference(robot, comp.samples[-1], comp.samples[0])])
        out.append(Arc(U, np.zeros(len(U)), len(U), False))
    return out


def _crossing_samples(robot: Robot, arcs: list[Arc], j: int, level: float) -> np.ndarray:
    """The samples next to the crossings of ``theta_j = level`` (mod 2 pi) along the arcs."""
    out = []
    for arc in arcs:
        for p, _ in crossings(robot, arc.samples[:, j], level, j):
            out += [arc.samples[int(np.floor(p))], arc.samples[min(int(np.ceil(p)), len(arc.samples) - 1)]]
    return np.array(out).reshape(-1, robot.n)


def necessary_diagnosis(robot: Robot, starts: np.ndarray, arcs: list[Arc], mg: SelfMotion, env: Environment) -> Diagnosis:
    """The diagnosis of a failed necessary condition: the collision-free start configuration
    ``starts[s]`` and free goal arc ``arcs[a]`` with the most hyperplanes met (the first such pair
    in start order), the joints missed there with their :data:`LockReason`, and the obstacles hit
    at the crossings of the ``in_collision`` joints."""
    met = hyperplanes_met(robot, starts, arcs)  # (S, A, n)
    counts = met.sum(axis=2)
    s, a = np.unravel_index(int(np.argmax(counts)), counts.shape)
    theta_s = starts[s]
    whole = component_arcs(robot, mg)
    on_manifold = hyperplanes_met(robot, theta_s[None], whole)[0].any(axis=0)  # (n,)
    on_free = met[s].any(axis=0)
    failed: list[FailedJoint] = []
    blocking: list[int] = []
    self_hit = False
    for j in np.flatnonzero(~met[s, a]):
        reason: LockReason = "unreachable" if not on_manifold[j] else ("in_collision" if not on_free[j] else "other_segment")
        failed.append(FailedJoint(int(j), float(theta_s[j]), reason))
        if reason == "in_collision":
            obs, sc = colliding_obstacles(env, _crossing_samples(robot, whole, int(j), float(theta_s[j])))
            blocking += [k for k in obs if k not in blocking]
            self_hit |= sc
    return Diagnosis("necessary", theta_s.copy(), tuple(failed), tuple(blocking), self_hit)


def no_free_diagnosis(env: Environment, samples: np.ndarray, start_configuration: np.ndarray | None = None) -> Diagnosis:
    """The diagnosis of a manifold without a collision-free sample: the obstacles its samples hit."""
    obs, sc = colliding_obstacles(env, samples)
    return Diagnosis("obstacle_free", start_configuration, (), obs, sc)


# ------------------------------------------------------------------ the sufficient condition
def last_tried(pairs: Sequence[Pair], max_pairs: int) -> Pair | None:
    """The last pair :func:`~ftplan.solver.planning.surface.sufficient_condition` tried (the same
    cap and the same skipping of repeated pairs), or None when it tried none."""
    last, key0, tried = None, None, 0
    for p in pairs:
        if tried >= max_pairs:
            break
        key = (p[1], p[2], round(p[3][0], 9), round(p[3][1], 9))
        if key == key0:
            continue
        key0, tried, last = key, tried + 1, p
    return last


def surface_diagnosis(
    robot: Robot, starts: np.ndarray, arcs: list[Arc], pairs: Sequence[Pair], xp: np.ndarray, env: Environment, options: PlanOptions
) -> Diagnosis:
    """The diagnosis of ``no_failure_surface``: the last candidate pair built again, its rejection
    reason, and the obstacle(s) at the least clear configuration of its straight fan (the goal
    segment's nodes for a rejected goal segment)."""
    pair = last_tried(pairs, options.max_pairs)
    if pair is None:
        return Diagnosis("sufficient")
    L, s, a, w = pair
    theta_s = starts[s]
    if L < MIN_WINDOW_RAD:
        return Diagnosis("sufficient", theta_s.copy(), rejection="window_degenerate")
    built = node_configs(robot, arcs[a], theta_s, w, xp)
    if built is None:
        return Diagnosis("sufficient", theta_s.copy(), rejection="goal_segment_not_proven")
    nodes, labels = built
    if not np.all(np.isin(np.arange(robot.n), labels)):
        return Diagnosis("sufficient", theta_s.copy(), rejection="hyperplane_without_node")
    trial = SurfaceStats()
    failure_surface(robot, theta_s, nodes, labels, xp, env, options, trial)
    rejection = next(iter(trial.rejections), None)
    if rejection == "goal_segment_not_proven":
        where = nodes
    else:
        step = options.step_deg * DEG
        N = max(1, int(np.ceil(np.linalg.norm(nodes - theta_s, axis=1).max() / step)))
        t = np.linspace(0.0, 1.0, N + 1)
        where = (theta_s + t[None, :, None] * (nodes - theta_s)[:, None, :]).reshape(-1, robot.n)
    obs, sc = nearest_obstacles(env, where)
    return Diagnosis("sufficient", theta_s.copy(), (), obs, sc, rejection)


# ---------------------------------------------------------------------------- the sentence
_WHY = {
    "unreachable": "cannot reach the goal within the joint limits",
    "in_collision": "reaches the goal only in collision",
    "other_segment": "reaches another collision-free part of the goal self-motion manifold only",
    "not_found": "reaches no collision-free goal configuration that the search found (none proven to exist or not)",
}


def describe(d: Diagnosis) -> str:
    """The diagnosis as a clause for the plan's reason (the same joints, values and obstacles)."""
    parts = []
    if d.start_configuration is not None:
        q = "[" + ", ".join(f"{v:.4g}" for v in d.start_configuration) + "] rad"
        lead = {"necessary": "closest start configuration ", "sufficient": "last candidate's start configuration "}
        parts.append(lead.get(d.step, "the surface attempt's last start configuration ") + q)
    for f in d.failed_joints:
        parts.append(f"joint {f.joint} locked at {f.locked_value_rad:.6g} rad {_WHY[f.reason]}")
    if d.rejection is not None:
        parts.append(f"last candidate surface rejected: {d.rejection.replace('_', ' ')}")
    if d.blocking_obstacles:
        parts.append("blocking obstacle(s) " + ", ".join(str(k) for k in d.blocking_obstacles))
    if d.self_collision:
        parts.append("the arm's own links collide")
    return "; ".join(parts)


def with_diagnosis(reason: str, d: Diagnosis) -> str:
    """``reason`` followed by the diagnosis clause (when it says anything)."""
    clause = describe(d)
    return f"{reason} ({clause})" if clause else reason


def complete_diagnosis(
    robot: Robot, start: np.ndarray, goal: np.ndarray, env: Environment, options: PlanOptions, status: str, surface: Diagnosis | None
) -> Diagnosis:
    """The diagnosis of a complete-method answer that is not guaranteed: a manifold without a
    collision-free sample (``necessary_condition_failed``, built again from the manifolds), or
    ``step="complete"`` for no path at the grid's resolution, carrying the surface attempt's start
    configuration, obstacles and rejection when ``method="auto"`` ran one (``surface``)."""
    if status == "necessary_condition_failed":
        ms, mg = manifolds(robot, start, goal, options.step_deg)
        S = np.concatenate([c.samples for c in ms.components])
        if not np.any(env.clearance(S) > 0):
            return no_free_diagnosis(env, S)
        return no_free_diagnosis(env, np.concatenate([c.samples for c in mg.components]))
    if surface is None:
        return Diagnosis("complete")
    return Diagnosis("complete", surface.start_configuration, (), surface.blocking_obstacles, surface.self_collision, surface.rejection)
