"""The vectorised steps of the failure surface (``ftplan.solver.planning.surface``) against their
one-at-a-time references (``tests/reference_loops.py``): the same bits, the same None, the same
exceptions, on the windows that real 002 plans (planar 3R, r = 1) and planar 4R plans (r = 2, the
goal curve) build."""

from __future__ import annotations

import numpy as np
import pytest
from ftplan.solver import planar_robot, preset
from ftplan.solver.geometry import Obstacles
from ftplan.solver.planning import PlanOptions, plan, surface
from ftplan.solver.study import draw_scenario
from reference_loops import node_configs_loop


def _captured_node_calls(robot, count_list, seed, per):
    calls = []
    original = surface.node_configs

    def keep(*args):
        calls.append(args)
        return original(*args)

    surface.node_configs = keep
    try:
        rng = np.random.default_rng(seed)
        for count in count_list:
            for _ in range(per):
                xs, g, c, r = draw_scenario(rng, count)
                try:
                    plan(robot, xs, g, Obstacles(c.reshape(-1, 2), r), PlanOptions(method="surface", time_limit_s=60, max_pairs=8))
                except Exception:
                    pass
    finally:
        surface.node_configs = original
    return calls


def _same(got, want):
    if want is None:
        return got is None
    return got is not None and all(np.array_equal(x, y) and x.dtype == y.dtype and x.shape == y.shape for x, y in zip(got, want))


@pytest.mark.parametrize("arm", ["3R", "4R"])
def test_node_configs_equal_the_node_by_node_loop(arm):
    robot = preset("planar3-100") if arm == "3R" else planar_robot([75.0] * 4, joint_limits=None, name="planar4-75")
    calls = _captured_node_calls(robot, (0, 6, 12, 20), 3, 4)
    assert len(calls) > 8
    extra = []
    for robot_, arc, theta_s, (lo, hi), xp in calls[:6]:  # windows shifted: other samples, nodes near the ends
        extra += [(robot_, arc, theta_s, (lo + 0.5, hi + 0.25), xp), (robot_, arc, theta_s, (max(lo - 1.0, 0.0), hi), xp)]
    for args in calls + extra:
        try:
            want = node_configs_loop(*args)
        except Exception as exc:  # the same exception type from the same node
            with pytest.raises(type(exc)):
                surface.node_configs(*args)
            continue
        assert _same(surface.node_configs(*args), want)


def _captured_projection_calls(count_list, seed, per):
    calls = []
    original = surface.locked_project_many

    def keep(*args, **kw):
        calls.append((args, kw))
        return original(*args, **kw)

    surface.locked_project_many = keep
    try:
        robot = preset("planar3-100")
        rng = np.random.default_rng(seed)
        for count in count_list:
            for _ in range(per):
                xs, g, c, r = draw_scenario(rng, count)
                try:
                    plan(robot, xs, g, Obstacles(c.reshape(-1, 2), r), PlanOptions(method="surface", time_limit_s=60, max_pairs=8))
                except Exception:
                    pass
    finally:
        surface.locked_project_many = original
    return calls


def test_locked_projections_equal_the_full_iteration():
    """r = 1: the iteration with gathered Jacobians and scattered steps gives the bits of the
    per-joint-batch iteration on the chords of real plans, for every iteration count, with exactly
    singular systems (the arm stretched out) among the rows and alone."""
    from reference_loops import locked_project_many_loop

    calls = _captured_projection_calls((0, 8, 20), 5, 4)
    assert len(calls) >= 5
    robot = preset("planar3-100")
    for args, kw in calls:
        for iters in (1, 2, 5, 12, 20):
            a = (*args[:4], iters)
            assert np.array_equal(surface.locked_project_many(*a), locked_project_many_loop(*a), equal_nan=True)
    # singular systems: the stretched arm (sin 0 = 0: a zero row in J_free) among moving rows, and alone
    _, Q, xp, joints = calls[0][0][:4]
    Q2 = np.concatenate([Q[:7], np.zeros((2, 3)), Q[7:20]])
    for QQ in (Q2, np.zeros((1, 3)), Q[:1]):
        for iters in (1, 3, 12):
            got = surface.locked_project_many(robot, QQ, xp, joints, iters)
            assert np.array_equal(got, locked_project_many_loop(robot, QQ, xp, joints, iters), equal_nan=True)
    # a singular state reached only after some rows are retired: rows that converge, plus a row
    # started next to the stretched arm
    near = np.concatenate([Q[:10], [[1e-9, 0.0, 0.0]]])
    assert np.array_equal(
        surface.locked_project_many(robot, near, xp, joints, 12), locked_project_many_loop(robot, near, xp, joints, 12), equal_nan=True
    )


def test_locked_projections_when_a_system_turns_singular_on_the_way():
    """A row reaching a singular system at the 5th step, after other rows have converged: the
    batch's fallback (NaN for several configurations) as in the per-batch iteration (with a task
    map whose Jacobian is made singular at that one state, deterministically)."""
    from ftplan.solver.kinematics import kinematics
    from reference_loops import _locked_solve_all_loop

    robot = preset("planar3-100")
    kin = kinematics(robot)
    xp = np.array([150.0, 80.0])
    rng = np.random.default_rng(0)
    Q = rng.uniform(-3, 3, (30, 3))
    joints = [0, 1, 2]
    Q[15:] = surface.locked_project_many(robot, Q[15:], xp, [0], 12)[0] + 1e-7  # these settle within a few steps
    frees = [[i for i in range(3) if i != j] for j in joints]

    def full(kin_, iters):
        out = np.repeat(Q[None], 3, axis=0)
        for _ in range(iters):
            e, J = kin_.residuals_jacobians(out.reshape(-1, 3), xp)
            e, J = e.reshape(3, 30, -1), J.reshape(3, 30, J.shape[1], 3)
            for b, (free, st) in enumerate(zip(frees, _locked_solve_all_loop(J, e, frees))):
                out[b][:, free] += st
        return out

    states = [full(kin, t) for t in range(6)]
    moving = np.flatnonzero(np.any(states[4][0] != states[5][0], axis=1))
    assert len(moving) and np.any(np.all(states[3] == states[4], axis=2))  # some rows converged by then
    trap = states[4][0, moving[0]].copy()

    class Trapped:
        def residuals_jacobians(self, thetas, xp_):
            e, J = kin.residuals_jacobians(thetas, xp_)
            J = J.copy()
            J[np.all(thetas == trap, axis=1)] = 0.0
            return e, J

    for iters in (4, 5, 6, 12):
        want = full(Trapped(), iters)
        got = surface._locked_newton_square(Trapped(), np.repeat(Q[None], 3, axis=0), xp, frees, iters)
        assert np.array_equal(got, want, equal_nan=True)
    assert np.isnan(full(Trapped(), 12)).any()
