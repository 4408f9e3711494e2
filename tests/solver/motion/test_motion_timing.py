"""Timed trajectories (ftplan.solver.motion), checked against computations written here: the
distance of every sample to the proven polyline (nearest segment), the limits at every sample, and
the closed form of the time-optimal rest-to-rest straight motion under per-joint limits.

Closed form: along a straight segment of length L and unit direction u, the joint limits bound the
path speed by ``v = min_i vmax_i / |u_i|`` and the path acceleration by ``a = min_i amax_i / |u_i|``;
the fastest rest-to-rest motion is bang-bang, ``T = 2 sqrt(L / a)`` when ``L <= v^2 / a``, else the
trapezoid ``T = L / v + v / a``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from arms import four_joint_urdf

from ftplan.solver import InvalidInputError, NotGuaranteedError, kinematics, preset, urdf_robot
from ftplan.solver.motion import (
    DEFAULT_ACCELERATION,
    DEFAULT_VELOCITY,
    Limits,
    joint_trajectory,
    merge_collinear,
    motion_limits,
    parametrize,
    time_path,
    time_plan,
)
from ftplan.solver.planning import STATUS_GUARANTEED, PlanOptions, plan

TOL = 1e-6  # relative slack on the limits


def closed_form(a: np.ndarray, b: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> float:
    L = float(np.linalg.norm(b - a))
    u = np.abs(b - a) / L
    moving = u > 0
    v = float(np.min(vmax[moving] / u[moving]))
    acc = float(np.min(amax[moving] / u[moving]))
    return 2 * math.sqrt(L / acc) if L <= v * v / acc else L / v + v / acc


def polyline_distance(Q: np.ndarray, path: np.ndarray) -> np.ndarray:
    """(K,) distance of each configuration to the nearest segment of the polyline through path."""
    if len(path) == 1:
        return np.linalg.norm(Q - path[0], axis=1)
    A, B = path[:-1], path[1:]
    D = B - A
    dd = np.maximum(np.einsum("sj,sj->s", D, D), 1e-300)
    t = np.clip(np.einsum("ksj,sj->ks", Q[:, None] - A[None], D) / dd, 0.0, 1.0)
    X = A[None] + t[..., None] * D[None]
    return np.linalg.norm(Q[:, None] - X, axis=2).min(axis=1)


def check_trajectory(tp, path: np.ndarray, lim: Limits) -> None:
    """On the polyline (1e-9 rad), within the limits, rest to rest, time increasing, from the
    path's first configuration to its last."""
    assert polyline_distance(tp.q, path).max() <= 1e-9
    assert np.all(np.abs(tp.qd) <= lim.velocity * (1 + TOL))
    assert np.all(np.abs(tp.qdd) <= lim.acceleration * (1 + TOL))
    assert tp.t[0] == 0.0 and np.all(np.diff(tp.t) > 0) and tp.t[-1] == pytest.approx(tp.duration, abs=1e-12)
    assert np.all(tp.qd[[0, -1]] == 0.0)
    assert np.max(np.abs(tp.q[0] - path[0])) <= 1e-12 and np.max(np.abs(tp.q[-1] - path[-1])) <= 1e-12
    check_from_positions(tp, lim)


def check_from_positions(tp, lim: Limits) -> None:
    """The positions alone keep the limits (a divided difference is a mean of the derivative), and
    the velocities integrate to the positions (trapezoid rule, exact up to a switch of the
    piecewise-constant acceleration inside an interval)."""
    if len(tp.t) < 3:
        return
    h = np.diff(tp.t)[:, None]
    v = np.diff(tp.q, axis=0) / h
    assert np.all(np.abs(v) <= lim.velocity * (1 + TOL))
    wide = (h[:-1, 0] > 1e-4) & (h[1:, 0] > 1e-4)
    a = 2 * np.diff(v, axis=0) / (h[:-1] + h[1:])
    assert np.all(np.abs(a[wide]) <= lim.acceleration * (1 + TOL))
    trapezoid = 0.5 * (tp.qd[:-1] + tp.qd[1:]) * h
    assert np.all(np.abs(np.diff(tp.q, axis=0) - trapezoid) <= lim.acceleration * h**2 + 1e-12)


def limits(vmax, amax) -> Limits:
    return Limits(np.asarray(vmax, float), np.asarray(amax, float), {"velocity": "test", "acceleration": "test"})


# ------------------------------------------------------------------ straight segments
@pytest.mark.parametrize("seed", range(6))
def test_straight_segment_is_time_optimal(seed):
    """TOPP-RA on one segment: within 0.1 % of the closed form at a fine grid, 2 % at the default,
    never below it; every sample on the segment and within the limits."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-2, 2, 7)
    b = a + rng.normal(size=7) * rng.uniform(0.05, 2.0)
    lim = limits(rng.uniform(0.5, 2.5, 7), rng.uniform(0.5, 15.0, 7))
    T0 = closed_form(a, b, lim.velocity, lim.acceleration)
    fine = time_path(np.vstack([a, b]), lim, grid=4000)
    default = time_path(np.vstack([a, b]), lim)
    assert T0 * (1 - 1e-6) <= fine.duration <= T0 * 1.001
    assert T0 * (1 - 1e-6) <= default.duration <= T0 * 1.02
    for tp in (fine, default):
        check_trajectory(tp, np.vstack([a, b]), lim)
        assert tp.corners == 0


def test_both_regimes_of_the_closed_form():
    """A short move never reaches the speed limit (bang-bang), a long one cruises (trapezoid)."""
    lim = limits([1.0, 1.0], [2.0, 2.0])
    short = time_path(np.array([[0.0, 0.0], [0.2, 0.0]]), lim, grid=4000)
    assert short.duration == pytest.approx(2 * math.sqrt(0.2 / 2.0), rel=1e-3) and np.abs(short.qd).max() < 1.0 - 1e-3
    long = time_path(np.array([[0.0, 0.0], [3.0, 0.0]]), lim, grid=4000)
    assert long.duration == pytest.approx(3.0 / 1.0 + 1.0 / 2.0, rel=1e-3) and np.abs(long.qd).max() == pytest.approx(1.0, rel=1e-6)


def test_collinear_pieces_are_merged():
    """A densified straight motion (many collinear pieces) is one piece: no rest inside, the time of
    the single segment; an idle joint keeps its value exactly."""
    a, b = np.array([0.3, -1.0, 0.5]), np.array([1.1, 0.2, 0.5])
    dense = a + np.linspace(0, 1, 61)[:, None] * (b - a)
    assert len(merge_collinear(dense)) == 2
    lim = limits([1.0, 0.7, 1.5], [2.0, 3.0, 1.0])
    tp = time_path(dense, lim, grid=4000)
    assert tp.corners == 0
    assert tp.duration == pytest.approx(closed_form(a, b, lim.velocity, lim.acceleration), rel=1e-3)
    assert np.all(tp.q[:, 2] == 0.5) and np.all(tp.qd[:, 2] == 0.0)
    check_trajectory(tp, dense, lim)


# ------------------------------------------------------------------ corners
def test_a_corner_is_passed_at_rest():
    """An L-shaped path rests at its corner: the duration is the sum of the two straight motions'
    closed forms, and the corner itself is a sample, at rest."""
    path = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.0], [1.0, 0.5, -0.8]])
    lim = limits([1.0, 0.5, 0.8], [2.0, 1.0, 4.0])
    tp = time_path(path, lim, grid=4000)
    T1 = closed_form(path[0], path[1], lim.velocity, lim.acceleration)
    T2 = closed_form(path[1], path[2], lim.velocity, lim.acceleration)
    assert tp.corners == 1
    assert T1 + T2 <= tp.duration * (1 + 1e-6) and tp.duration <= (T1 + T2) * 1.001
    k = int(np.flatnonzero(np.all(tp.q == path[1], axis=1))[0])
    assert tp.t[k] == pytest.approx(T1, rel=1e-3) and np.all(tp.qd[k] == 0.0)
    check_trajectory(tp, path, lim)


def test_a_small_kink_is_still_a_corner():
    """Only pieces collinear to 1e-12 rad are merged: a kink of 1e-7 rad at the middle is a rest."""
    path = np.array([[0.0, 0.0], [1.0, 1e-7], [2.0, 0.0]])
    tp = time_path(path, limits([1.0, 1.0], [2.0, 2.0]))
    assert tp.corners == 1 and len(merge_collinear(path)) == 3
    check_trajectory(tp, path, limits([1.0, 1.0], [2.0, 2.0]))


def test_between_samples_no_corner_is_cut():
    """Every corner is a sample, so the chord between consecutive samples stays on the polyline."""
    rng = np.random.default_rng(4)
    path = np.cumsum(rng.normal(size=(12, 4)) * 0.3, axis=0)
    tp = time_path(path, limits([1.0] * 4, [2.0] * 4), dt=0.05)
    assert tp.corners == 10
    mid = 0.5 * (tp.q[:-1] + tp.q[1:])
    assert polyline_distance(mid, path).max() <= 1e-9
    check_trajectory(tp, path, limits([1.0] * 4, [2.0] * 4))


def test_a_path_that_does_not_move():
    tp = time_path(np.array([[0.1, 0.2, 0.3]] * 3), limits([1.0] * 3, [1.0] * 3))
    assert tp.duration == 0.0 and len(tp.t) == 1 and np.all(tp.q[0] == [0.1, 0.2, 0.3]) and np.all(tp.qd == 0)


def test_joint_trajectory_shape():
    path = np.array([[0.0, 0.0], [1.0, 0.5]])
    tp = time_path(path, limits([1.0, 1.0], [2.0, 2.0]), dt=0.1)
    msg = joint_trajectory(tp, ["a", "b"])
    assert msg["joint_names"] == ["a", "b"] and len(msg["points"]) == len(tp.t)
    stamps = [p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in msg["points"]]
    assert np.allclose(stamps, tp.t, atol=1e-9) and np.all(np.diff(stamps) > 0)
    assert all(0 <= p["time_from_start"]["nanosec"] < 10**9 for p in msg["points"])
    last = msg["points"][-1]
    assert last["positions"] == path[-1].tolist() and last["velocities"] == [0.0, 0.0]


# ------------------------------------------------------------------ limits
def test_limits_from_the_urdf_the_request_and_defaults():
    panda = preset("panda")
    lim = motion_limits(panda)
    assert lim.velocity.tolist() == [2.175] * 4 + [2.61] * 3 and lim.source["velocity"] == "urdf"
    assert np.all(lim.acceleration == DEFAULT_ACCELERATION) and "no acceleration limits in the URDF" in lim.source["acceleration"]
    planar = motion_limits(preset("planar3"))
    assert np.all(planar.velocity == DEFAULT_VELOCITY) and planar.source["velocity"].startswith("default: 1 rad/s")
    given = motion_limits(panda, [1.0] * 7, [3.0] * 7)
    assert given.source == {"velocity": "request", "acceleration": "request"} and np.all(given.acceleration == 3.0)


def test_a_urdf_joint_without_velocity_defaults_alone():
    text = four_joint_urdf().replace('effort="1" velocity="1"', 'effort="1" velocity="0.5"', 1)
    text = text.replace('<limit lower="-2.5" upper="2.5" effort="1" velocity="1"/>', '<limit lower="-2.5" upper="2.5" effort="1"/>')
    robot = urdf_robot(text, "base", "l4")
    assert np.array_equal(robot.velocity_limits, [0.5, 1.0, np.nan, 1.0], equal_nan=True)
    lim = motion_limits(robot)
    assert lim.velocity.tolist() == [0.5, 1.0, DEFAULT_VELOCITY, 1.0] and "joints 2 (j3)" in lim.source["velocity"]


@pytest.mark.parametrize("bad", [[1.0, 1.0], [1.0, 0.0, 1.0], [1.0, -2.0, 1.0], [1.0, math.nan, 1.0], [math.inf, 1.0, 1.0]])
def test_bad_limits_are_refused(bad):
    robot = preset("planar3")
    with pytest.raises(InvalidInputError, match="velocity_limits"):
        motion_limits(robot, bad)
    with pytest.raises(InvalidInputError, match="acceleration_limits"):
        motion_limits(robot, None, bad)


# ------------------------------------------------------------------ plans
@pytest.fixture(scope="module")
def planar_plan():
    p = plan(preset("planar3-100"), np.array([150.0, 0.0]), np.array([100.0, 120.0]), [])
    assert p.status == STATUS_GUARANTEED
    return p


#: a guaranteed Panda plan without obstacles: from this start configuration to the flange pose of GOAL_Q
PANDA_START = np.array([1.954, -1.384, -0.841, -1.88, -1.189, 1.031, 1.664])
GOAL_Q = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8]) + 0.3 * np.array([0.3, 0.5, -0.2, 0.4, 0.3, -0.3, 0.5])


@pytest.fixture(scope="module")
def panda_plan():
    robot = preset("panda")
    goal = kinematics(robot).task_vector(GOAL_Q[None])[0]
    p = plan(robot, None, goal, [], PlanOptions(method="surface", time_limit_s=60), start_configuration=PANDA_START)
    assert p.status == STATUS_GUARANTEED, p.reason
    return p


def test_planar_plan_and_recoveries_are_timed_on_their_paths(planar_plan):
    failures = [(j, at) for j in range(3) for at in (0.0, 0.6, 1.0)]
    pt = time_plan(planar_plan, failures, dt=0.02)
    assert pt.joint_names == ("joint0", "joint1", "joint2")
    check_trajectory(pt.nominal, planar_plan.path, pt.limits)
    assert len(pt.recoveries) == len(failures)
    for (j, _), r in zip(failures, pt.recoveries):
        check_trajectory(r.trajectory, r.recovery.path, pt.limits)
        assert np.all(r.trajectory.q[:, j] == r.recovery.locked_value) and np.all(r.trajectory.qd[:, j] == 0.0)


@pytest.mark.slow
def test_panda_plan_and_recoveries_within_the_urdf_limits(panda_plan):
    pt = time_plan(panda_plan, [(j, 0.5) for j in range(7)], acceleration=[5.0] * 7)
    assert pt.joint_names == tuple(f"panda_joint{k}" for k in range(1, 8))
    assert pt.limits.source == {"velocity": "urdf", "acceleration": "request"}
    check_trajectory(pt.nominal, panda_plan.path, pt.limits)
    for j, r in enumerate(pt.recoveries):
        check_trajectory(r.trajectory, r.recovery.path, pt.limits)
        assert np.all(r.trajectory.q[:, j] == r.recovery.locked_value)
        # no faster than the closed form of each piece between rests, run one after another
        V = merge_collinear(r.recovery.path)
        bound = sum(closed_form(V[k], V[k + 1], pt.limits.velocity, pt.limits.acceleration) for k in range(len(V) - 1))
        assert bound * (1 - 1e-6) <= r.trajectory.duration <= bound * 1.02
        assert r.trajectory.corners == len(V) - 2


def test_too_many_samples_are_refused(planar_plan):
    with pytest.raises(InvalidInputError, match="samples"):
        time_plan(planar_plan, velocity=[1e-3] * 3, dt=1e-3)


def test_a_plan_that_is_not_guaranteed_is_refused():
    from ftplan.solver.geometry.shapes import Circle

    p = plan(preset("planar3-100"), np.array([150.0, 0.0]), np.array([100.0, 120.0]), [Circle(np.zeros(2), 10.0)])
    assert p.status != STATUS_GUARANTEED
    with pytest.raises(NotGuaranteedError):
        time_plan(p)


def test_the_grid_has_every_vertex(planar_plan):
    law = parametrize(planar_plan.path, motion_limits(planar_plan.robot))
    assert np.all(np.isin(law.line.S, law.s)) and np.all(law.sd[law.rest] == 0.0)
