"""The vectorised steps of the failure surface (``ftplan.solver.planning.surface``, [ft-path-planning]
Sec. III-B) checked against the mathematics they compute, worked out here without solver code: the
planar arms' forward kinematics (the sum of the link vectors), the locked-joint goal configurations
in closed form (two circles meeting), the distance from a link segment to a disc, and dense samples
of the chords, corrections and triangles the proofs cover.  The inputs are the windows, chords and
fans that real [ft-path-planning] plans build (planar 3R, r = 1) and planar 4R plans (r = 2, the goal
curve), captured from the planner's calls; the solver is called through its public functions only.

What each test checks, and what it leaves to others:

- :func:`surface.node_configs`: every node reaches the goal (own kinematics), a crossing node lies on
  its hyperplane (``theta_i = theta_s,i`` within 1e-12), the nodes are the window's samples and
  crossings in order along the arc (positions computed here), and None exactly where a hyperplane
  has no crossing in the window (a scan of the arc's polyline).  Not checked: None from a crossing
  node whose projection fails (no captured window has one).
- :func:`surface.locked_project_many`: the locked joint keeps its value, a converged row reaches the
  goal and is the nearest locked-joint goal configuration (r = 1; all of them in closed form) or as
  near as the nearest to within 0.1 % (r = 2, the least-norm correction; the nearest found on a
  dense parametrisation of the 1-D locked-joint set).
- :func:`surface.chords_free`: a chord it proved in the plans has, at 17 points of it (the proof samples 9), for
  every locked joint a goal configuration within 0.5 rad whose straight correction (as the recovery
  moves) is clear of every disc (own distance, 9 points along it).  A chord it does not prove is no
  claim (the proof is sufficient only); both answers occur.
- :func:`surface.failure_surface`: a returned surface's paths run monotonically from ``theta_s`` to the
  nodes, every joint has a node on its hyperplane, every triangle of the mesh is clear of every disc
  at 10 points (the proof evaluates its corners), and locking any joint at sampled points of the
  surface, the level set's far edge holds a goal configuration reached by a free correction.  Run on
  the plans' fans, on fans with configurations next to a straight path blocked (curved paths
  replace it) and with the clearance understated (the triangle proof subdivides).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftplan.solver import planar_robot, preset
from ftplan.solver.geometry.arm import Obstacles
from ftplan.solver.planning import PlanOptions, plan, surface
from ftplan.solver.planning.common import Environment
from ftplan.solver.planning.types import SurfaceStats
from ftplan.study import draw_scenario

ARMS = {"3R": [100.0, 100.0, 100.0], "4R": [75.0, 75.0, 75.0, 75.0]}
TWO_PI = 2 * math.pi


# ------------------------------------------------------------------ own geometry of planar arms
def wrap(a):
    """Angles to [-pi, pi)."""
    return (np.asarray(a) + math.pi) % TWO_PI - math.pi


def joint_points(links, Q: np.ndarray) -> np.ndarray:
    """(..., n) -> (..., n + 1, 2): base, joints and tip, the sum of the link vectors l_i e(phi_i),
    phi_i = theta_0 + ... + theta_i."""
    phi = np.cumsum(Q, axis=-1)
    steps = np.asarray(links) * np.stack([np.cos(phi), np.sin(phi)], axis=-1).swapaxes(-1, -2)
    pts = np.cumsum(steps.swapaxes(-1, -2), axis=-2)
    return np.concatenate([np.zeros((*Q.shape[:-1], 1, 2)), pts], axis=-2)


def tip_error(links, Q: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.linalg.norm(joint_points(links, Q)[..., -1, :] - x, axis=-1)


def disc_clearance(links, Q: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(K, n) -> (K,) least distance from a link segment to a disc's boundary (negative inside; +inf
    without discs)."""
    Q = np.atleast_2d(Q)
    out = np.full(len(Q), np.inf)
    for k0 in range(0, len(Q), 8192):
        q = Q[k0 : k0 + 8192]
        if len(centers):
            P = joint_points(links, q)
            a, b = P[:, :-1, None, :], P[:, 1:, None, :]
            ab = b - a
            t = np.clip(np.sum((centers - a) * ab, axis=-1) / np.sum(ab * ab, axis=-1), 0.0, 1.0)
            d = np.linalg.norm(a + t[..., None] * ab - centers, axis=-1) - radii
            out[k0 : k0 + 8192] = d.min(axis=(1, 2))
    return out


def two_free(links, Q: np.ndarray, a: int, b: int, x: np.ndarray) -> np.ndarray:
    """Every (theta_a, theta_b), a < b, that puts the tip at x, the other joints as in Q: (K, 2, n),
    NaN where there is none, in Q's chart (each angle within pi of Q's).  With theta_a = theta_b = 0
    the arm has joint a at P_a, the vector W from joint a to joint b and D from joint b to the tip;
    the tip is P_a + R(alpha) W + R(alpha + beta) D, so u = R(alpha) W lies on the circle |u| = |W|
    and on |x - P_a - u| = |D|: the two circles meet at angle +-gamma from y = x - P_a."""
    Q0 = np.array(Q, dtype=float)
    Q0[:, a] = 0.0
    Q0[:, b] = 0.0
    P = joint_points(links, Q0)
    W, D, y = P[:, b] - P[:, a], P[:, -1] - P[:, b], x - P[:, a]
    A, B, d = np.linalg.norm(W, axis=1), np.linalg.norm(D, axis=1), np.linalg.norm(y, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cg = (A * A + d * d - B * B) / (2 * A * d)
        gamma = np.where(np.abs(cg) <= 1, np.arccos(np.clip(cg, -1, 1)), np.nan)
    out = np.repeat(np.array(Q, dtype=float)[:, None], 2, axis=1)
    ang_y = np.arctan2(y[:, 1], y[:, 0])
    for s, sign in enumerate((1.0, -1.0)):
        u = A[:, None] * np.stack([np.cos(ang_y + sign * gamma), np.sin(ang_y + sign * gamma)], axis=1)
        alpha = np.arctan2(u[:, 1], u[:, 0]) - np.arctan2(W[:, 1], W[:, 0])
        ab = np.arctan2(y[:, 1] - u[:, 1], y[:, 0] - u[:, 0]) - np.arctan2(D[:, 1], D[:, 0])
        out[:, s, a] = Q[:, a] + wrap(alpha - Q[:, a])
        out[:, s, b] = Q[:, b] + wrap(ab - alpha - Q[:, b])
        out[np.isnan(gamma), s] = np.nan
    return out


def nearest_locked(links, C: np.ndarray, j: int, x: np.ndarray, half: float = 0.6, grid: int = 241):
    """The goal configuration with theta_j = C_j nearest each row of C (Euclidean, in C's chart):
    ((K, n), (K,) distance; NaN / inf where there is none).  Three joints: the two free joints in
    closed form (:func:`two_free`, every solution).  Four: the 1-D set of solutions sampled by the
    first free joint on ``grid`` values within ``half`` of C's (the other two in closed form, both
    branches), then a ternary search of the distance on the nearest sample's branch between its
    neighbours (to below 1e-9 rad)."""
    K, n = C.shape
    free = [i for i in range(n) if i != j]
    if n == 3:
        S = two_free(links, C, free[0], free[1], x)
        dist = np.nan_to_num(np.linalg.norm(S - C[:, None], axis=2), nan=np.inf)
        best = np.argmin(dist, axis=1)
        return S[np.arange(K), best], dist[np.arange(K), best]
    f0, a, b = free

    def at(values, branch=None):  # (K, G) values of joint f0 -> solutions (K, G, 2, n) or (K, G, n), distances
        G = values.shape[1]
        Qg = np.repeat(C[:, None], G, axis=1)
        Qg[:, :, f0] = values
        S = two_free(links, Qg.reshape(-1, n), a, b, x).reshape(K, G, 2, n)
        if branch is not None:
            S = S[np.arange(K), :, branch]
            return S, np.nan_to_num(np.linalg.norm(S - C[:, None], axis=2), nan=np.inf)
        return S, np.nan_to_num(np.linalg.norm(S - C[:, None, None], axis=3), nan=np.inf)

    h = 2 * half / (grid - 1)
    g = C[:, f0, None] + np.linspace(-half, half, grid)[None]
    _, dist = at(g)
    best = np.argmin(dist.reshape(K, -1), axis=1)
    gi, branch = best // 2, best % 2
    lo_, hi_ = g[np.arange(K), gi] - h, g[np.arange(K), gi] + h
    for _ in range(60):
        m1, m2 = lo_ + (hi_ - lo_) / 3, hi_ - (hi_ - lo_) / 3
        _, d = at(np.stack([m1, m2], axis=1), branch)
        left = d[:, 0] <= d[:, 1]
        hi_, lo_ = np.where(left, m2, hi_), np.where(left, lo_, m1)
    S, d = at(np.stack([lo_, 0.5 * (lo_ + hi_), hi_, g[np.arange(K), gi]], axis=1), branch)
    k = np.argmin(d, axis=1)
    return S[np.arange(K), k], d[np.arange(K), k]


def free_segments(links, c: np.ndarray, q: np.ndarray, centers, radii, points: int = 9) -> np.ndarray:
    """(K,) the straight segments c -> q clear of every disc at ``points`` points."""
    u = np.linspace(0.0, 1.0, points)
    S = c[:, None] + u[None, :, None] * (q - c)[:, None]
    return np.all(disc_clearance(links, S.reshape(-1, c.shape[1]), centers, radii).reshape(len(c), -1) > 0, axis=1)


# ------------------------------------------------------------------ the calls of real plans
def _robot(arm):
    return preset("planar3-100") if arm == "3R" else planar_robot(ARMS["4R"], joint_limits=None, name="planar4-75")


def _capture(arm, counts, seed, per):
    """The arguments and results of node_configs, chords_free, locked_project_many and
    failure_surface in the surface plans of [ft-path-planning] scenarios (their obstacles and goal too)."""
    names = ("node_configs", "chords_free", "locked_project_many", "failure_surface")
    calls: dict[str, list] = {nm: [] for nm in names}
    original = {nm: getattr(surface, nm) for nm in names}
    scene: dict = {}

    def keep(nm):
        def call(*args, **kw):
            out = original[nm](*args, **kw)
            calls[nm].append((args, kw, out, dict(scene)))
            return out

        return call

    robot = _robot(arm)
    for nm in names:
        setattr(surface, nm, keep(nm))
    try:
        rng = np.random.default_rng(seed)
        for count in counts:
            for _ in range(per):
                xs, g, c, r = draw_scenario(rng, count)
                scene.update(goal=g, centers=c.reshape(-1, 2), radii=r)
                try:
                    plan(robot, xs, g, Obstacles(c.reshape(-1, 2), r), PlanOptions(method="surface", time_limit_s=60, max_pairs=8))
                except Exception:
                    pass
    finally:
        for nm in names:
            setattr(surface, nm, original[nm])
    return calls


_RUNS: dict = {}


def runs(arm):
    if arm not in _RUNS:
        _RUNS[arm] = _capture(arm, (0, 6, 12, 20), 3, 4)
    return _RUNS[arm]


# ------------------------------------------------------------------ nodes of a window
def _polyline_crossings(values: np.ndarray, level: float, lo: float, hi: float) -> list[tuple[float, int]]:
    """Positions in [lo, hi] (fractional sample index) where the polyline ``values`` equals
    ``level + 2 pi k``, with k: each segment solved for every lift its range holds."""
    out = []
    s0, s1 = max(int(math.floor(lo)) - 1, 0), min(int(math.ceil(hi)) + 1, len(values) - 1)
    for s in range(s0, s1):
        v0, v1 = values[s], values[s + 1]
        for k in range(math.ceil((min(v0, v1) - level) / TWO_PI), math.floor((max(v0, v1) - level) / TWO_PI) + 1):
            L = level + TWO_PI * k
            p = float(s) if v1 == v0 else s + (L - v0) / (v1 - v0)
            if lo <= p <= hi:
                out.append((p, k))
    return out


def _window_variants(calls):
    """The planner's windows, and windows cut just inside a first or last crossing (a hyperplane
    may then have none), widened and shifted (other samples, crossings near the ends)."""
    out = []
    for (robot, arc, theta_s, (lo, hi), xp), _kw, _res, scene in calls:
        out.append((robot, arc, theta_s, (lo, hi), xp, scene))
        for w in ((lo + 1e-6, hi), (lo, hi - 1e-6), (lo + 0.5, hi + 0.25), (max(lo - 1.0, 0.0), hi)):
            out.append((robot, arc, theta_s, w, xp, scene))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["3R", "4R"])
def test_nodes_of_a_window_are_its_samples_and_crossings_on_the_goal_manifold(arm):
    links = ARMS[arm]
    reach = sum(links)
    cases = _window_variants(runs(arm)["node_configs"])
    assert len(cases) > 40
    nones = found = 0
    for robot, arc, theta_s, (lo, hi), xp, scene in cases:
        U = arc.samples
        n = U.shape[1]
        assert np.array_equal(xp, scene["goal"])
        got = surface.node_configs(robot, arc, theta_s, (lo, hi), xp)
        inside = [_polyline_crossings(U[:, i], theta_s[i], lo + 1e-9, hi - 1e-9) for i in range(n)]
        near = [_polyline_crossings(U[:, i], theta_s[i], lo - 1e-9, hi + 1e-9) for i in range(n)]
        if got is None:
            # None: some hyperplane has no crossing in the window
            assert not all(inside), (lo, hi)
            nones += 1
            continue
        found += 1
        assert all(near), "nodes although a hyperplane has no crossing in the window"
        nodes, labels = got
        assert nodes.shape[1] == n and len(nodes) == len(labels)
        # on M_g: the tip at the goal (node_configs' bound, 1e-7 of the reach)
        assert np.all(tip_error(links, nodes, xp) <= 1e-7 * reach)
        # a crossing node lies on its hyperplane, and every hyperplane has a node
        lab = labels >= 0
        assert np.all(np.abs(nodes[lab, labels[lab]] - theta_s[labels[lab]]) <= 1e-12)
        on = np.abs(nodes - theta_s) <= 1e-12  # (K, n)
        assert on.any(axis=0).all()
        # the lift: per joint the one with the smallest |k| among those crossing in the window
        # (node - sample = -2 pi k for the samples), and each of its crossings is a node
        samples = [s for s in range(math.ceil(lo), math.floor(hi) + 1) if s < len(U)]
        shift = None
        for s in samples:
            hit = np.flatnonzero(np.max(np.abs(wrap(nodes - U[s])), axis=1) <= 1e-11)
            assert len(hit), f"sample {s} of the window is no node"
            sh = nodes[hit[0]] - U[s]
            assert np.allclose(sh / TWO_PI, np.round(sh / TWO_PI), atol=1e-9, rtol=0)
            shift = np.round(sh / TWO_PI) if shift is None else shift
            assert np.array_equal(np.round(sh / TWO_PI), shift)
        pos = np.full(len(nodes), np.nan)
        for i in range(n):
            ks = sorted({k for _, k in near[i]}, key=abs)
            allowed = {k for k in ks if abs(k) == abs(ks[0])}  # a tie of k and -k: either
            if shift is not None:
                assert -int(shift[i]) in allowed
            k = -int(shift[i]) if shift is not None else ks[0]
            for p, kk in near[i]:
                if kk != k:
                    continue
                # the node at p: on H_i, its position along the arc p (below)
                cand = np.flatnonzero(on[:, i])
                assert len(cand), f"crossing of joint {i} at {p} is no node"
        # the nodes in order along the window: own positions (a sample node s; a crossing node of
        # joint i where the arc's joint i equals theta_s,i between the samples around it)
        Ush = U + (TWO_PI * shift if shift is not None else 0.0)
        s0, s1 = max(int(math.floor(lo)) - 1, 0), min(int(math.ceil(hi)) + 2, len(U))
        for kx, q in enumerate(nodes):
            d = np.max(np.abs(Ush[s0:s1] - q), axis=1)
            s = s0 + int(np.argmin(d))
            d = np.max(np.abs(Ush - q), axis=1)
            if d[s] <= 1e-11:
                pos[kx] = s
                continue
            i = int(labels[kx]) if labels[kx] >= 0 else int(np.flatnonzero(on[kx])[0])
            cands = [p for p, _ in _polyline_crossings(Ush[:, i], theta_s[i], lo - 1e-9, hi + 1e-9) if abs(p - s) <= 1.5]
            assert cands, f"node {kx} lies neither at a sample nor at a crossing of joint {i}"
            pos[kx] = min(cands, key=lambda p: abs(p - s))
            a = int(math.floor(pos[kx]))
            chord = Ush[a] + (pos[kx] - a) * (Ush[min(a + 1, len(U) - 1)] - Ush[a])
            assert np.max(np.abs(q - chord)) < 1e-2  # the projection stays next to its chord point
        assert np.all(np.diff(pos) >= -1e-9), "nodes out of order along the arc"
        assert lo - 1e-9 <= pos[0] and pos[-1] <= hi + 1e-9
    assert nones > 5 and found > 20


# ------------------------------------------------------------------ locked-joint projections
@pytest.mark.slow
@pytest.mark.parametrize("arm", ["3R", "4R"])
def test_locked_projections_keep_the_joint_and_reach_the_nearest_goal_configuration(arm):
    links = ARMS[arm]
    reach = sum(links)
    calls = runs(arm)["locked_project_many"]
    assert len(calls) >= 5
    rng = np.random.default_rng(4)
    checked = 0
    for num, ((robot, Q, xp, joints), kw, _out, _scene) in enumerate(calls[:6]):
        Qs = Q[rng.choice(len(Q), min(len(Q), 40 if robot.n == 3 else 16), replace=False)]
        inputs = [Qs]
        if num == 0:
            # the stretched arm (a singular locked-joint system: its batch may come back NaN) among
            # the rows, alone, and next to it: what converges must still be right
            inputs += [np.concatenate([Qs[:7], np.zeros((2, robot.n)), Qs[7:]]), np.zeros((1, robot.n)), np.full((1, robot.n), 1e-9)]
        for QQ in inputs:
            out = surface.locked_project_many(robot, QQ, xp, joints, kw.get("iters", 12))
            assert out.shape == (len(joints), len(QQ), robot.n)
            for b, j in enumerate(joints):
                assert np.array_equal(out[b][:, j], QQ[:, j])  # the locked joint keeps its value exactly
                err = tip_error(links, out[b], xp)
                conv = np.isfinite(err) & (err <= 1e-6 * reach)
                if QQ is Qs:
                    assert conv.mean() > 0.9  # chord points next to M_g: the corrections converge
                if not conv.any():
                    continue
                q_near, d_near = nearest_locked(links, QQ[conv], j, xp)
                moved = np.linalg.norm(out[b][conv] - QQ[conv], axis=1)
                # (from the stretched arm or next to it Newton may land on any lift: on M_g, no nearness claimed)
                stretched = np.max(np.abs(QQ[conv]), axis=1) < 1e-6
                if robot.r == 1:
                    # the nearest of the (at most two) locked-joint goal configurations, in Q's chart
                    assert np.all(np.max(np.abs(out[b][conv] - q_near), axis=1)[~stretched] <= 1e-8)
                else:
                    # the least-norm correction: as short as the nearest goal configuration's to 0.1 %
                    assert np.all((moved <= d_near * (1 + 1e-3) + 1e-7)[~stretched])
                assert np.all((d_near <= moved + 1e-7)[~stretched])  # the nearest is no further than a solution
                checked += int(conv.sum())
    assert checked > 250


# ------------------------------------------------------------------ the goal-segment corrections
@pytest.mark.slow
@pytest.mark.parametrize("arm", ["3R", "4R"])
def test_proven_chords_have_free_corrections_from_every_point(arm):
    """Soundness of chords_free: 17 points per proven chord (the proof samples 9), each locked
    joint, the nearest goal configuration and the straight correction to it clear of every disc."""
    links = ARMS[arm]
    calls = runs(arm)["chords_free"]
    rng = np.random.default_rng(5)
    answers, checked = set(), 0
    budget = 300 if arm == "3R" else 24  # chords (the 4R nearest point is a search)
    per_call = max(1, budget // len(calls))
    for (robot, a, b, xp, _env), _kw, got, scene in calls:  # the planner's answers
        answers |= set(got.tolist())
        idx = np.flatnonzero(got)
        idx = rng.choice(idx, min(len(idx), per_call), replace=False) if len(idx) else idx
        if not len(idx):
            continue
        u = np.linspace(0.0, 1.0, 17)
        C = (a[idx, None] + u[None, :, None] * (b[idx] - a[idx])[:, None]).reshape(-1, robot.n)
        assert np.all(disc_clearance(links, C, scene["centers"], scene["radii"]) > 0)
        for j in range(robot.n):
            q, d = nearest_locked(links, C, j, xp)
            assert np.all(np.isfinite(d)), f"no goal configuration with joint {j} locked next to a proven chord"
            assert np.all(np.max(np.abs(q - C), axis=1) <= 0.5)
            assert np.all(free_segments(links, C, q, scene["centers"], scene["radii"])), f"a correction of joint {j} meets a disc"
        checked += len(idx)
    assert answers == {True, False} or (arm == "4R" and True in answers)
    assert checked >= (100 if arm == "3R" else 12)


# ------------------------------------------------------------------ the failure surface
class Bumped(Environment):
    """The discs, and every configuration within ``radius_rad`` of ``mid`` (joint space) taken as
    blocked (clearance -1): a device that makes the straight path through ``mid`` fail so that
    curved paths replace it.  It only removes configurations (the disc clearance elsewhere is
    unchanged), so what the surface's proofs establish about the discs still has to hold, and the
    test checks the discs alone."""

    mid = np.zeros(3)
    radius_rad = 0.0

    def clearance(self, thetas):
        c = super().clearance(thetas)
        return np.where(np.linalg.norm(np.atleast_2d(thetas) - self.mid, axis=1) < self.radius_rad, -1.0, c)


class Understated(Environment):
    """The discs' clearance times 0.3: still a lower bound of the distance, 0.3-Lipschitz in the motion
    bound, so the proofs stay sound, but the triangles' box lemma fails more often (subdivision)."""

    def clearance(self, thetas):
        return 0.3 * super().clearance(thetas)


def _surface_cases(arm):
    """failure_surface's arguments in the plans, and the same fans with a configuration next to the
    middle of a straight path blocked (curved paths replace it) or the clearance understated 3x (the
    triangle proof subdivides)."""
    cases = []
    calls = runs(arm)["failure_surface"]
    for args, _kw, _res, scene in calls if arm == "3R" else calls[:6]:  # (4R: the fans are large)
        robot, theta_s, nodes, labels, xp, env, options = args[:7]
        obs = Obstacles(scene["centers"], scene["radii"])
        cases.append((args[:7], scene, None))
        for k, rad in ((len(nodes) // 2, 0.004), (len(nodes) // 3, 0.02))[: 2 if arm == "3R" else 1]:
            env2 = Bumped(robot, obs)
            env2.mid, env2.radius_rad = 0.5 * (theta_s + nodes[k]), rad
            cases.append(((robot, theta_s, nodes, labels, xp, env2, options), scene, "bumped"))
        cases.append(((robot, theta_s, nodes, labels, xp, Understated(robot, obs), options), scene, "understated"))
    return cases


def _far_edge_recoveries(surf, theta_s, rng, points):
    """Lock each joint j at sampled points p of the surface (v = p_j) and follow the argument of the
    surface module: walk the node index from p's path k toward a node on H_j until g_m,j - v changes
    sign; every path on the way crosses the level v once (monotonic), the apex never (v strictly
    between theta_s,j and the node's value); the far edge between nodes m-1 and m holds the point c
    with c_j = v.  Returns the far-edge points and their joints (checked by the caller)."""
    V, nodes = surf.vertices, surf.nodes
    K, T, n = V.shape
    ends, joints = [], []
    for _ in range(points):
        k, t = int(rng.integers(K)), int(rng.integers(1, T))
        p = V[k, t]
        for j in range(n):
            v = p[j]
            h_all = np.flatnonzero(np.abs(nodes[:, j] - theta_s[j]) <= 1e-12)
            h = int(h_all[np.argmin(np.abs(h_all - k))])
            if abs(nodes[k, j] - v) <= 1e-12 or v == theta_s[j]:
                continue  # p at its node's value, or on H_j: the path itself leads to the far edge
            side = np.sign(nodes[k, j] - v)
            step = 1 if h > k else -1
            m = k
            while np.sign(nodes[m, j] - v) == side:
                lo_, hi_ = sorted((theta_s[j], nodes[m, j]))
                assert lo_ < v < hi_, "the level set would reach the apex"
                path = V[m, :, j]
                assert np.all(np.diff(path) * np.sign(nodes[m, j] - theta_s[j]) >= -1e-12)
                m += step
                assert 0 <= m < K, "the walk passed the node on H_j"
            g0, g1 = nodes[m - step], nodes[m]
            s = (v - g0[j]) / (g1[j] - g0[j])
            assert -1e-12 <= s <= 1 + 1e-12
            c = g0 + s * (g1 - g0)
            c[j] = v
            ends.append(c)
            joints.append(j)
    return np.array(ends), np.array(joints)


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["3R", "4R"])
def test_a_guaranteed_surface_is_free_and_every_locked_joint_reaches_the_goal(arm):
    links = ARMS[arm]
    reach = sum(links)
    rng = np.random.default_rng(6)
    counts = {"surfaces": 0, "curved": 0, "none": 0, "recoveries": 0}
    for (robot, theta_s, nodes, labels, xp, env, options), scene, kind in _surface_cases(arm):
        stats = SurfaceStats()
        surf = surface.failure_surface(robot, theta_s, nodes, labels, xp, env, options, stats, {})
        if surf is None:
            counts["none"] += 1
            continue
        counts["surfaces"] += 1
        counts["curved"] += int((~surf.straight).sum())
        counts[kind or "plain"] = counts.get(kind or "plain", 0) + 1
        V = surf.vertices
        K, T, n = V.shape
        step = options.step_deg * math.pi / 180
        # the fan: every path from theta_s to its node, monotonic in every joint, steps <= step
        assert np.array_equal(surf.nodes, nodes) and np.array_equal(surf.crossing, labels)
        assert np.all(V[:, 0] == theta_s) and np.max(np.abs(V[:, -1] - nodes)) <= 1e-12
        assert np.all(np.diff(V, axis=1) * np.sign(nodes - theta_s)[:, None, :] >= -1e-12)
        assert np.all(np.linalg.norm(np.diff(V, axis=1), axis=2) <= step * (1 + 1e-9))
        # the nodes on M_g, a node on every hyperplane
        assert np.all(tip_error(links, nodes, xp) <= 1e-7 * reach)
        lab = labels >= 0
        assert np.all(np.abs(nodes[lab, labels[lab]] - theta_s[labels[lab]]) <= 1e-12)
        assert set(labels[lab].tolist()) == set(range(n))
        # every triangle (A, B, C), (A, C, D) of every strip clear at 10 points (barycentric grid)
        A, B, Cc, D = V[:-1, :-1], V[1:, :-1], V[1:, 1:], V[:-1, 1:]
        tri = np.concatenate([np.stack([A, B, Cc], axis=2).reshape(-1, 3, n), np.stack([A, Cc, D], axis=2).reshape(-1, 3, n)])
        w = np.array([(i, jj, 3 - i - jj) for i in range(4) for jj in range(4 - i)], dtype=float) / 3  # (10, 3)
        pts = np.einsum("wc,rcn->rwn", w, tri).reshape(-1, n)
        cl = disc_clearance(links, pts, scene["centers"], scene["radii"])
        assert np.all(cl > 0), f"a point of the surface meets an obstacle (clearance {cl.min():.3g})"
        # the recoveries: far-edge points of the level sets, their corrections to M_g free
        ends, joints = _far_edge_recoveries(surf, theta_s, rng, 6)
        for j in range(n):
            c = ends[joints == j]
            if not len(c):
                continue
            q, d = nearest_locked(links, c, j, xp)
            assert np.all(np.isfinite(d)) and np.all(np.max(np.abs(q - c), axis=1) <= 0.5)
            assert np.all(free_segments(links, c, q, scene["centers"], scene["radii"]))
            counts["recoveries"] += len(c)
    assert counts["surfaces"] >= (20 if arm == "3R" else 5) and (counts["none"] > 0 or arm == "4R"), counts
    assert counts["curved"] > 0 and counts.get("bumped", 0) > 0, counts
    assert counts.get("understated", 0) > 0, counts
    assert counts["recoveries"] > 200, counts
