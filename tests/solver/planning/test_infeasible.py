"""Per-link grid margins, the infeasibility certificate and method "auto"'s answers: the margins
against the displacement of densely sampled configurations of each cell, the per-link occupancy
against brute-force clearances, the certificate against a dense flood fill of the locked-joint slice
(independent geometry of tests/scenarios.py) and against plans that are guaranteed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from closed_form import preimage
from independent import torus_labels
from scenarios import fk_points, min_clearance

from ftplan.solver import preset
from ftplan.solver.geometry.arm import Obstacles
from ftplan.solver.planning import STATUS_GUARANTEED, STATUS_NO_SURFACE, PlanOptions, plan
from ftplan.solver.planning.common import Environment
from ftplan.solver.planning.grid import link_margins, make_grid, occupancy
from ftplan.solver.planning.infeasible import KIND_START_SLICE, certify_infeasible
from ftplan.study import draw_scenario
from ftplan.study.protocol import StudyOptions, run_scenario
from ftplan.study.scenarios import scenario, study_robot

ROBOT = preset("planar3-100")
TWO_PI = 2 * math.pi


def _obs(c, r):
    return Obstacles(np.asarray(c, float).reshape(-1, 2), np.asarray(r, float).reshape(-1))


def _constructed():
    """The case of tests/solver/planning/test_complete.py: start near full reach along +x, goal up-left, two discs
    60 from the elbow p1 = (100, 0) at 50 and -90 degrees: with joint 0 locked, link 2 cannot turn
    past either disc, while every goal configuration needs it on the other side."""
    xs, g = np.array([290.0, 0.0]), np.array([0.0, 150.0])
    c = np.array([[100 + 60 * math.cos(math.radians(50)), 60 * math.sin(math.radians(50))], [100.0, -60.0]])
    return xs, g, c, np.array([20.0, 20.0])


def _link_clearance(q, centers, radii):
    """(K, 3) -> (K, 3) per-link distance from the link segment to the nearest disc boundary."""
    P = fk_points(q)
    a, b = P[:, :-1, None, :], P[:, 1:, None, :]
    ab = b - a
    t = np.clip(np.sum((centers[None, None] - a) * ab, -1) / np.sum(ab * ab, -1), 0, 1)
    d = np.linalg.norm(a + t[..., None] * ab - centers[None, None], axis=-1) - radii[None, None]
    return d.min(axis=2)


def test_link_margins_bound_every_links_displacement_in_its_cell():
    """For 300 random cells of a 6-degree grid and 200 configurations each (corners included), no
    point of link k (11 points along it) moves further from its place at the cell centre than link
    k's margin; the margins never exceed the uniform sum lever_i h_i / 2."""
    grid = make_grid(ROBOT, 6.0)
    m1, m2, m3 = link_margins(ROBOT, grid)
    uniform = np.sum(np.array([300.0, 200.0, 100.0]) * grid.h) / 2
    assert m1 <= uniform and np.all(m2 <= uniform + 1e-12) and np.all(m3 <= uniform + 1e-12)
    rng = np.random.default_rng(5)
    s = np.linspace(0, 1, 11)
    corners = np.array(list(np.ndindex(2, 2, 2)), float) - 0.5
    worst = np.zeros(3)
    for _ in range(300):
        idx = np.array([rng.integers(n) for n in grid.N])
        c = grid.lo + (idx + 0.5) * grid.h
        Q = c + np.vstack([corners, rng.uniform(-0.5, 0.5, (192, 3))]) * grid.h
        P, P0 = fk_points(Q), fk_points(c[None])
        for k, m in enumerate((m1, m2[idx[1]], m3[idx[1]])):
            pts = P[:, k, None] + s[None, :, None] * (P[:, k + 1, None] - P[:, k, None])
            pts0 = P0[:, k, None] + s[None, :, None] * (P0[:, k + 1, None] - P0[:, k, None])
            disp = np.linalg.norm(pts - pts0, axis=-1).max()
            assert disp <= m + 1e-9, (k, idx, disp, m)
            worst[k] = max(worst[k], disp / m)
    assert np.all(worst > 0.5)  # the bound is not loose by more than a factor of two somewhere


def test_occupancy_with_link_margins_matches_brute_force():
    """occupancy with per-link margins (positive and negative) agrees with brute-force per-link
    clearances at 20000 random cell centres of three random 002 scenarios."""
    rng = np.random.default_rng(11)
    grid = make_grid(ROBOT, 3.0)
    m1, m2, m3 = link_margins(ROBOT, grid)
    for sign in (1.0, -1.0):
        for _ in range(3):
            _, _, c, r = draw_scenario(rng, 10)
            free = occupancy(ROBOT, grid, _obs(c, r), (sign * m1, sign * m2, sign * m3))
            idx = np.stack([rng.integers(0, n, 20000) for n in grid.N], axis=1)
            q = grid.lo + (idx + 0.5) * grid.h
            d = _link_clearance(q, c, r)
            want = (d[:, 0] > sign * m1) & (d[:, 1] > sign * m2[idx[:, 1]]) & (d[:, 2] > sign * m3[idx[:, 1]])
            assert np.array_equal(free[tuple(idx.T)], want)
            assert 0.05 < want.mean() < 0.99


def _slice_reaches_goal(j_fixed_value, start_q, goal, centers, radii, step_deg=0.5):
    """Joint 0 locked at ``j_fixed_value``: flood fill (8-connected, torus) of the collision-free
    grid points (clearance > 0 at the point) of the (theta_1, theta_2) slice from the grid point
    nearest ``start_q``; True when it reaches the grid point nearest a goal configuration of the
    slice (closed-form two-link inverse kinematics from the elbow p1), None when a start or goal
    grid point is itself in collision (undecided at this step)."""
    h = math.radians(step_deg)
    n = int(round(TWO_PI / h))
    g = -math.pi + (np.arange(n) + 0.5) * h
    A, B = np.meshgrid(g, g, indexing="ij")
    Q = np.stack([np.full(A.size, j_fixed_value), A.ravel(), B.ravel()], axis=1)
    free = (min_clearance(Q, centers, radii) > 0).reshape(n, n)
    lab, find = torus_labels(free)

    def point(q1, q2):
        return int(((q1 + math.pi) % TWO_PI) // h) % n, int(((q2 + math.pi) % TWO_PI) // h) % n

    s_lab = lab[point(start_q[1], start_q[2])]
    if s_lab == 0:
        return None
    p1 = 100 * np.array([math.cos(j_fixed_value), math.sin(j_fixed_value)])
    d = goal - p1
    dist = float(np.linalg.norm(d))
    if dist > 200:
        return False
    reached = False
    for sign in (1, -1):
        q2 = sign * math.acos(np.clip((dist**2 - 2 * 100**2) / (2 * 100**2), -1, 1))
        q1 = math.atan2(d[1], d[0]) - math.atan2(100 * math.sin(q2), 100 + 100 * math.cos(q2)) - j_fixed_value
        gq = np.array([j_fixed_value, q1, q2])
        assert np.linalg.norm(fk_points(gq[None])[0, -1] - goal) < 1e-6
        if min_clearance(gq[None], centers, radii)[0] <= 0:
            continue
        gl = lab[point(q1, q2)]
        if gl == 0:
            return None
        reached |= bool(find(gl) == find(s_lab))
    return reached


@pytest.mark.slow
def test_certificate_proves_the_constructed_case_and_a_dense_flood_fill_agrees():
    """The certificate (2-degree grid) proves the constructed case infeasible by the start slices,
    joint 0 refuting every start cell; for 16 collision-free start configurations (closed form,
    spread over M_s) a 0.5-degree flood fill of the joint-0 slice never reaches a goal configuration."""
    xs, g, c, r = _constructed()
    cert = certify_infeasible(ROBOT, xs, g, Environment(ROBOT, _obs(c, r)), 2.0)
    assert cert is not None and cert.kind == KIND_START_SLICE
    assert cert.joint_shares.get(0) == 1.0 and "proven infeasible" in cert.reason
    ms, _ = preimage((100, 100, 100), tuple(xs), 2001)
    S = np.concatenate(ms)
    S = S[min_clearance(S, c, r) > 0]
    decided = 0
    for q in S[np.linspace(0, len(S) - 1, 16).astype(int)]:
        res = _slice_reaches_goal(q[0], q, g, c, r)
        assert res is not True, q
        decided += res is False
    assert decided >= 12
    # without the obstacles the same flood fill does reach the goal (the check can fail)
    assert _slice_reaches_goal(float(S[0][0]), S[0], g, np.zeros((0, 2)), np.zeros(0)) is not False


@pytest.mark.slow
def test_certificate_never_contradicts_a_guarantee():
    """Where a plan is guaranteed (the complete method's seeded case of tests/solver/planning/test_complete.py, a
    study scenario guaranteed by the surface method, one by the complete method with link margins),
    the certificate proves nothing, at 2 and 3 degrees."""
    cases = [draw_scenario(np.random.default_rng(19), 12)[:3]]
    robot = study_robot("continuous")
    for count, index in ((0, 0), (18, 2)):
        sc = scenario(0, count, index)
        cases.append((sc.start, sc.goal, sc.centers))
    for xs, g, c in cases:
        obs = _obs(c, np.full(len(c), 20.0))
        assert plan(robot, xs, g, obs, PlanOptions(time_limit_s=60)).status == STATUS_GUARANTEED
        for res in (2.0, 3.0):
            assert certify_infeasible(robot, xs, g, Environment(robot, obs), res) is None


@pytest.mark.slow
def test_auto_answers_proven_infeasible_with_the_certificate():
    """Method auto on the constructed case: no_failure_surface, the reason says "proven
    infeasible", the stats carry the certificate, and the study row marks it."""
    xs, g, c, r = _constructed()
    p = plan(ROBOT, xs, g, _obs(c, r), PlanOptions(time_limit_s=120))
    assert p.status == STATUS_NO_SURFACE and p.reason.startswith("proven infeasible")
    assert p.stats.infeasibility is not None and p.stats.infeasibility.kind == KIND_START_SLICE
    d = p.stats.to_dict()["proven_infeasible"]
    assert d["kind"] == KIND_START_SLICE and d["joint_shares"]["0"] == 1.0


@pytest.mark.slow
def test_auto_says_when_the_margin_hides_the_goal():
    """Study scenario c10-i00002: its goal point lies 1.45 from an obstacle, closer than any grid's
    margin the budget allows; auto answers no_failure_surface and says that the margin decides."""
    sc = scenario(0, 10, 2)
    d = float(np.min(np.linalg.norm(sc.centers - sc.goal, axis=1)) - 20.0)
    assert 1.0 < d < 2.0
    row = run_scenario(sc, study_robot("continuous"), "continuous", StudyOptions(method="auto", time_limit_s=60))
    assert row["status"] == STATUS_NO_SURFACE and "undecided (margin)" in row["message"]
    assert row["proven_infeasible"] is False
