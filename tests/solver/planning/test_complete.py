"""The resolution-complete planner (issue 9): occupancy and slice labels against brute force,
recoveries checked independently (tests/scenarios.py geometry, no solver code) over 100 random 002
scenarios, a case the surface method cannot prove and the complete one can, and a constructed case
where the complete method finds none and a rigorous brute-force flood fill agrees."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest
from closed_form import preimage
from independent import dense, torus_labels
from scenarios import min_clearance, tip
from test_planning import _slice_connected

from ftplan.solver import InvalidInputError, TimeBudgetExceededError, planar_robot, preset
from ftplan.solver.geometry.arm import Obstacles
from ftplan.solver.planning import STATUS_GUARANTEED, STATUS_NC_FAILED, STATUS_NO_SURFACE, PlanOptions, plan, recovery_path
from ftplan.solver.planning.complete import plan_complete
from ftplan.solver.planning.grid import label, make_grid, occupancy
from ftplan.solver.planning.recovery import recover_complete
from ftplan.study import draw_scenario

ROBOT = preset("planar3-100")
LEVER = np.array([300.0, 200.0, 100.0])  # planar3-100: reach beyond each joint
TWO_PI = 2 * math.pi


def _obs(centers, radii):
    return Obstacles(np.asarray(centers, float).reshape(-1, 2), np.asarray(radii, float).reshape(-1))


def _point_at(path, s):
    """Point at arc-length fraction s of a polyline (independent of the solver)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    x = s * cum[-1]
    i = min(int(np.searchsorted(cum, x, side="right")) - 1, len(seg) - 1)
    u = 0.0 if seg[i] == 0 else (x - cum[i]) / seg[i]
    return path[i] + min(max(u, 0.0), 1.0) * (path[i + 1] - path[i])


def _check_recovery(p, rec, j, q_fail, centers, radii, scale=1.0):
    """The independent checks of one recovery: joint j exactly constant at the failure value, the
    path starts at the failure configuration, is collision-free on a 0.1-degree densification and
    ends with the tip at the goal (within 1e-6 of the reach)."""
    assert rec.locked_joint == j and abs(rec.locked_value - q_fail[j]) <= 1e-12
    assert np.all(rec.path[:, j] == rec.locked_value)
    assert np.max(np.abs(rec.path[0] - q_fail)) <= 1e-9
    assert np.linalg.norm(tip(rec.path[-1])[0] / scale - p.goal) <= 1e-6 * 300 / scale
    samples = dense(rec.path, math.radians(0.1))
    assert min_clearance(samples, centers * scale, radii * scale).min() > 0


def _check_plan(p, xs, centers, radii, points=20, scale=1.0):
    """Nominal path checks and recoveries for every joint at ``points`` failure positions."""
    path = p.path
    assert p.stats.method == "complete" and p.surface is None
    assert np.max(np.linalg.norm(np.diff(path, axis=0), axis=1)) <= math.radians(2.0) * (1 + 1e-9)
    assert np.linalg.norm(tip(p.start_configuration)[0] / scale - xs) <= 1e-6 * 300 / scale
    assert np.linalg.norm(tip(p.goal_configuration)[0] / scale - p.goal) <= 1e-6 * 300 / scale
    assert min_clearance(dense(path, math.radians(0.1)), centers * scale, radii * scale).min() > 0
    for j in range(3):
        for s in np.linspace(0.0, 1.0, points):
            q = _point_at(path, float(s))
            rec = recover_complete(p, j, at=float(s))
            _check_recovery(p, rec, j, q, centers, radii, scale)


def _plan(xs, g, c=(), r=(), **kw):
    return plan_complete(ROBOT, np.asarray(xs, float), np.asarray(g, float), _obs(c, r), **kw)


# ------------------------------------------------------------------ building blocks
@pytest.mark.slow
def test_occupancy_matches_brute_force():
    """A cell is free iff the clearance at its centre exceeds sum_i lever_i h_i / 2: the separable
    occupancy agrees with a brute-force clearance at 30000 random cell centres per scenario."""
    rng = np.random.default_rng(9)
    grid = make_grid(ROBOT, 2.0)
    h = math.radians(2.0)
    margin = LEVER.sum() * h / 2
    for n_obs in (1, 10, 20):
        _, _, c, r = draw_scenario(rng, n_obs)
        free = occupancy(ROBOT, grid, _obs(c, r), margin)
        idx = np.stack([rng.integers(0, 180, 30000) for _ in range(3)], axis=1)
        q = -math.pi + (idx + 0.5) * h
        assert np.array_equal(free[tuple(idx.T)], min_clearance(q, c, r) > margin)
    # limited joints (a box): links of 1, obstacles scaled down by 100
    box = planar_robot([1, 1, 1], joint_limits=[(-2.5, 2.5), (-2.8, 2.8), (-3.0, 3.0)])
    grid = make_grid(box, 2.0)
    assert not grid.wrap.any() and grid.N == (144, 161, 172)
    margin = float(np.sum(np.array([3.0, 2.0, 1.0]) * grid.h) / 2)
    _, _, c, r = draw_scenario(rng, 20)
    free = occupancy(box, grid, _obs(c / 100, r / 100), margin)
    idx = np.stack([rng.integers(0, n, 30000) for n in grid.N], axis=1)
    q = grid.lo + (idx + 0.5) * grid.h
    assert np.array_equal(free[tuple(idx.T)], min_clearance(q, c, r) > 100 * margin)


def _flood(mask, wrap, axes):
    """Brute-force component ids by breadth-first search (wrap-aware), connectivity along axes."""
    lab = np.zeros(mask.shape, int)
    offs = [o for o in np.ndindex(*([3] * mask.ndim)) if any(o[a] != 1 for a in range(mask.ndim))]
    offs = [tuple(x - 1 for x in o) for o in offs if all(o[a] == 1 for a in range(mask.ndim) if a not in axes)]
    k = 0
    for s in zip(*np.nonzero(mask)):
        if lab[s]:
            continue
        k += 1
        lab[s] = k
        dq = deque([s])
        while dq:
            c = dq.popleft()
            for o in offs:
                nb = []
                for a, (x, d) in enumerate(zip(c, o)):
                    y = x + d
                    if wrap[a]:
                        y %= mask.shape[a]
                    elif not 0 <= y < mask.shape[a]:
                        break
                    nb.append(y)
                else:
                    nb = tuple(nb)
                    if mask[nb] and not lab[nb]:
                        lab[nb] = k
                        dq.append(nb)
    return lab


def _same_partition(a, b):
    assert np.array_equal(a > 0, b > 0)
    m = a > 0
    pairs = set(zip(a[m].tolist(), b[m].tolist()))
    assert len(pairs) == len(set(a[m].tolist())) == len(set(b[m].tolist()))


def test_slice_labels_match_flood_fill_across_seams():
    rng = np.random.default_rng(4)
    for trial in range(6):
        mask = rng.random((7, 9, 8)) < 0.35
        wrap = np.array([trial % 2 == 0, True, trial % 3 != 0])
        for axes in ((1, 2), (0, 2), (0, 1), (0, 1, 2)):
            _same_partition(label(mask, wrap, axes), _flood(mask, wrap, axes))


# ----------------------------------------------------------------- recoveries at scale
def _random_recoveries(seed, count, resolution_deg):
    rng = np.random.default_rng(seed)
    guaranteed = 0
    for k in range(count):
        xs, g, c, r = draw_scenario(rng, (k % 11) * 2)
        p = _plan(xs, g, c, r, resolution_deg=resolution_deg)
        assert p.status in (STATUS_GUARANTEED, STATUS_NO_SURFACE, STATUS_NC_FAILED)
        if p.status != STATUS_GUARANTEED:
            continue
        guaranteed += 1
        _check_plan(p, xs, c, r, points=20)
    return guaranteed


@pytest.mark.slow
def test_recoveries_over_100_random_scenarios():
    """Every guaranteed complete plan of 100 random 002 scenarios (0-20 obstacles, 3-degree cells to
    keep the suite short): each joint, 20 failure points along the path, checked apart from the
    solver."""
    assert _random_recoveries(2009, 100, 3.0) >= 40


@pytest.mark.slow
def test_recoveries_random_scenarios_default_resolution():
    """The same at the default 2-degree cells, over 22 more scenarios."""
    assert _random_recoveries(2010, 22, 2.0) >= 8


@pytest.mark.slow
def test_failures_strictly_between_grid_values():
    """Failures where the locked joint's value lies strictly inside a cell layer (between two grid
    values), given as configurations on the path's segments."""
    rng = np.random.default_rng(31)
    xs, g, c, r = draw_scenario(rng, 12)
    while True:
        p = _plan(xs, g, c, r)
        if p.status == STATUS_GUARANTEED and len(p.path) > 4:
            break
        xs, g, c, r = draw_scenario(rng, 12)
    grid = p.complete.grid
    path = p.path
    for i in range(len(path) - 1):
        for u in (0.13, 0.5, 0.77):
            q = path[i] + u * (path[i + 1] - path[i])
            for j in range(3):
                w = (q[j] - grid.lo[j]) / grid.h[j]
                assert w != math.floor(w)
                rec = recover_complete(p, j, configuration=q)
                _check_recovery(p, rec, j, q, c, r)


@pytest.mark.slow
def test_brute_force_slices_never_contradict_a_complete_guarantee():
    """The flood fill of the planner tests (1-degree slices, margin-free cells) finds the goal from
    the failure cell wherever it can decide."""
    rng = np.random.default_rng(78)
    checked = 0
    for k in range(40):
        xs, g, c, r = draw_scenario(rng, 4 + 2 * (k % 8))
        p = _plan(xs, g, c, r)
        if p.status != STATUS_GUARANTEED:
            continue
        for j in range(3):
            for s in (0.0, 0.5, 1.0):
                q = _point_at(p.path, s)
                res = _slice_connected(p, j, q[j], q, c, r)
                assert res is not False, (k, j, s)
                checked += res is True
        if checked >= 12:
            break
    assert checked >= 8


# ------------------------------------------------------------------- constructed cases
@pytest.mark.slow
def test_surface_method_fails_where_complete_succeeds():
    """Seeded 002 scenario (found by search): the surface method proves no failure surface; the
    complete method finds a failure-tolerant path, and its recoveries pass the checks."""
    xs, g, c, r = draw_scenario(np.random.default_rng(19), 12)
    surf = plan(ROBOT, xs, g, _obs(c, r), PlanOptions(method="surface"))
    assert surf.status == STATUS_NO_SURFACE
    p = _plan(xs, g, c, r)
    assert p.status == STATUS_GUARANTEED
    _check_plan(p, xs, c, r, points=25)
    # method "auto" (the default) falls back to the complete search here, and says so
    auto = plan(ROBOT, xs, g, _obs(c, r))
    assert auto.status == STATUS_GUARANTEED and auto.stats.method == "complete"
    rec = recovery_path(auto, 1, at=0.5)
    assert np.all(rec.path[:, 1] == rec.locked_value)



def _slab_cut_off(j, lo, width, starts, goal, centers, radii, h):
    """Rigorous: no collision-free path with joint j locked anywhere in [lo, lo + width] joins any
    of ``starts`` to a goal configuration.  Cells (width x h x h boxes) are *surely blocked* when the
    clearance at the centre is at most -margin (clearance is 1-Lipschitz in the displacement, so the
    whole box collides); every collision-free path runs through the 8-connected remaining cells, and
    every goal configuration of the slab lies in a cell whose centre's tip is within the margin."""
    others = [i for i in range(3) if i != j]
    g = np.arange(-math.pi, math.pi - 1e-12, h) + h / 2
    A, B = np.meshgrid(g, g, indexing="ij")
    Q = np.zeros((A.size, 3))
    Q[:, j] = lo + width / 2
    Q[:, others[0]], Q[:, others[1]] = A.ravel(), B.ravel()
    margin = LEVER[j] * width / 2 + (LEVER[others[0]] + LEVER[others[1]]) * h / 2
    possible = (min_clearance(Q, centers, radii) > -margin).reshape(A.shape)
    lab, find = torus_labels(possible)
    near_goal = (np.linalg.norm(tip(Q) - goal, axis=1) <= margin).reshape(A.shape)
    goal_roots = {find(v) for v in lab[near_goal & possible]}
    ia = (((starts[:, others[0]] + math.pi) % TWO_PI) // h).astype(int) % len(g)
    ib = (((starts[:, others[1]] + math.pi) % TWO_PI) // h).astype(int) % len(g)
    assert np.all(lab[ia, ib] > 0)
    return not ({find(v) for v in lab[ia, ib].tolist()} & goal_roots)


@pytest.mark.slow
def test_complete_finds_none_and_a_rigorous_flood_fill_agrees():
    """Constructed: start near full reach along +x, goal up-left, two obstacles 60 from the
    elbow p1 = (100, 0) at directions 50 and -90 degrees.  With joint 0 locked, link 2 cannot turn
    past either obstacle, so it stays in the sector around +x while every goal configuration needs
    it in the other sector.  The surface method (necessary condition met) proves no surface; the
    complete method says none exists; a brute-force over-approximating flood fill shows, for every
    collision-free start configuration (closed form, dense), that a failure of joint 0 at the start
    cannot be recovered by any collision-free motion."""
    xs, g = np.array([290.0, 0.0]), np.array([0.0, 150.0])
    c = np.array([[100 + 60 * math.cos(math.radians(50)), 60 * math.sin(math.radians(50))], [100.0, -60.0]])
    r = np.array([20.0, 20.0])
    assert plan(ROBOT, xs, g, Obstacles.empty(2)).status == STATUS_GUARANTEED  # the obstacles make the difference
    assert plan(ROBOT, xs, g, _obs(c, r)).status == STATUS_NO_SURFACE
    p = _plan(xs, g, c, r)
    assert p.status == STATUS_NO_SURFACE and "resolution" in p.reason
    assert p.stats.method == "complete"
    with pytest.raises(InvalidInputError):
        recover_complete(p, 0, at=0.5)
    ms, _ = preimage((100, 100, 100), tuple(xs), 2001)
    S = np.concatenate(ms)
    S = S[min_clearance(S, c, r) > 0]
    assert len(S) > 1000
    h = math.radians(2.0)
    k = np.floor((S[:, 0] + math.pi) / h).astype(int)
    for kk in np.unique(k):
        assert _slab_cut_off(0, -math.pi + kk * h, h, S[k == kk], g, c, r, h), kk


@pytest.mark.slow
def test_limited_joints_box():
    """Limited joints (no wrap): the path and every recovery stay inside the limits and pass the
    same independent checks (a 1-1-1 arm is the 100-100-100 arm scaled by 1/100)."""
    box = planar_robot([1, 1, 1], joint_limits=[(-2.5, 2.5), (-2.8, 2.8), (-3.0, 3.0)])
    rng = np.random.default_rng(12)
    done = 0
    for k in range(12):
        xs, g, c, r = draw_scenario(rng, 4 * (k % 4))
        p = plan_complete(box, xs / 100, g / 100, _obs(c / 100, r / 100))
        if p.status != STATUS_GUARANTEED:
            continue
        assert np.all((p.path >= box.lower) & (p.path <= box.upper))
        _check_plan(p, xs / 100, c / 100, r / 100, points=8, scale=100.0)
        for j in range(3):
            for s in np.linspace(0, 1, 8):
                rec = recover_complete(p, j, at=float(s))
                assert np.all((rec.path >= box.lower) & (rec.path <= box.upper))
        done += 1
        if done >= 3:
            break
    assert done >= 2


# --------------------------------------------------------------------- contract
def test_necessary_condition_failed_and_errors():
    p = _plan([150, 0], [0, 150], [[0, 150]], [30])
    assert p.status == STATUS_NC_FAILED and "goal" in p.reason
    p = _plan([150, 0], [0, 150], [[0, 0]], [10])
    assert p.status == STATUS_NC_FAILED and "start" in p.reason
    with pytest.raises(InvalidInputError, match="planar three-joint"):
        plan_complete(preset("panda"), np.zeros(6), np.zeros(6), Obstacles.empty(3))
    with pytest.raises(InvalidInputError, match="resolution"):
        _plan([150, 0], [0, 150], resolution_deg=0.0)
    with pytest.raises(InvalidInputError, match="cells"):
        _plan([150, 0], [0, 150], resolution_deg=0.5)
    p = _plan([150, 0], [100, 120])
    assert p.status == STATUS_GUARANTEED
    with pytest.raises(InvalidInputError):
        recover_complete(p, 3, at=0.5)
    with pytest.raises(InvalidInputError):
        recover_complete(p, 0, at=1.5)
    with pytest.raises(InvalidInputError):
        recover_complete(p, 0, configuration=p.path[0] + 0.1)
    with pytest.raises(TimeBudgetExceededError):
        _plan([150, 0], [100, 120], [[-150, 50]], [20], time_limit_s=1e-4)


def test_deterministic():
    xs, g, c, r = draw_scenario(np.random.default_rng(5), 8)
    a, b = _plan(xs, g, c, r), _plan(xs, g, c, r)
    assert a.status == b.status and a.reason == b.reason and np.array_equal(a.path, b.path)
    assert a.stats == b.stats
