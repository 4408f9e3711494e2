"""A guarantee is proven, or not given: random start ~ goal pairs everywhere (at the +-pi seam of
joints limited to [-pi, pi], at joint limits, at folded and stretched singular configurations, at
the reach boundary), on presets and custom robots; every guaranteed plan's path and every joint's
recovery at many points checked by a forward kinematics and joint limits written here.

Regressions: planar3 start ~ goal in the left half-plane answered ``guaranteed`` with joint 0 at
pi + 3e-8 (outside [-pi, pi]) and recoveries that left the limits; planar3-100 with the elbow folded
(theta_1 = pi) answered ``guaranteed`` with locked-joint corrections that do not exist (the locked
arm's Jacobian is singular there)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from arms import FOUR_JOINTS, four_joint_urdf
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ftplan import solver
from ftplan.solver import FtplanError, PlanOptions, plan, recovery_path
from ftplan.solver.robots.urdf import urdf_robot

PI = math.pi

# ---------------------------------------------------------------- robots and their own kinematics
URDF4 = four_joint_urdf()
URDF4_AXES = [axis for axis, _, _ in FOUR_JOINTS]
URDF4_OFFSETS = [off for _, off, _ in FOUR_JOINTS]
URDF4_TOOL = (0.0, 0.0, 0.15)


def _axis_angle(axis, t: float) -> np.ndarray:
    """Rodrigues' rotation matrix about a unit axis."""
    a = np.asarray(axis, float)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(t) * K + (1 - math.cos(t)) * K @ K


def urdf4_tip(q: np.ndarray) -> np.ndarray:
    R, p = np.eye(3), np.zeros(3)
    for axis, off, t in zip(URDF4_AXES, URDF4_OFFSETS, q):
        p = p + R @ np.array([0.0, 0.0, off])
        R = R @ _axis_angle(axis, t)
    return p + R @ np.array(URDF4_TOOL)


def planar_tip(lengths):
    L = np.asarray(lengths, float)

    def tip(q: np.ndarray) -> np.ndarray:
        c = np.cumsum(q)
        return np.array([np.sum(L * np.cos(c)), np.sum(L * np.sin(c))])

    return tip


PLANAR4_LIMITS = [(-2.5, 2.5), (-2.0, 2.0), (-PI, PI), (-1.5, 1.5)]
ROBOTS = {
    "planar3": (lambda: solver.preset("planar3"), planar_tip([1, 1, 1]), [(-PI, PI)] * 3),
    "planar3-100": (lambda: solver.preset("planar3-100"), planar_tip([100] * 3), [None] * 3),
    "planar4": (
        lambda: solver.planar_robot([1.0, 0.8, 0.6, 0.4], joint_limits=PLANAR4_LIMITS), planar_tip([1.0, 0.8, 0.6, 0.4]), PLANAR4_LIMITS
    ),
    "urdf4": (lambda: urdf_robot(URDF4, "base", "l4", tool=URDF4_TOOL), urdf4_tip, [lim for _, _, lim in FOUR_JOINTS]),
}
_BUILT: dict[str, object] = {}


def _robot(name: str):
    if name not in _BUILT:
        _BUILT[name] = ROBOTS[name][0]()
    return _BUILT[name]


def _inside(Q: np.ndarray, limits) -> bool:
    return all(lim is None or (Q[:, i].min() >= lim[0] - 1e-9 and Q[:, i].max() <= lim[1] + 1e-9) for i, lim in enumerate(limits))


def _distance_to_polyline(x: np.ndarray, path: np.ndarray) -> float:
    if len(path) == 1:
        return float(np.linalg.norm(x - path[0]))
    a, b = path[:-1], path[1:]
    ab = b - a
    u = np.clip(np.einsum("ij,ij->i", x - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + u[:, None] * ab - x, axis=1)))


def check_guarantee(robot, tip, limits, start: np.ndarray, goal: np.ndarray, points: int = 9, options: PlanOptions | None = None) -> None:
    """Plan start -> goal; if guaranteed, check the path and every joint's recovery at ``points``
    points by the test's own kinematics and limits."""
    try:
        p = plan(robot, start, goal, None, options or PlanOptions(time_limit_s=30))
    except FtplanError:
        return  # unreachable start or goal: a clear error, no guarantee
    if p.status != "guaranteed":
        return
    tol = 1e-6 * robot.reach
    path = np.asarray(p.path)
    assert _inside(path, limits), "the guaranteed path leaves the joint limits"
    assert np.linalg.norm(tip(path[0]) - start) < tol and np.linalg.norm(tip(path[-1]) - goal) < tol
    for j in range(robot.n):
        for at in np.linspace(0.0, 1.0, points):
            rec = recovery_path(p, j, at=float(at))  # raises if the guarantee's recovery fails
            R = np.asarray(rec.path)
            assert np.ptp(R[:, j]) <= 1e-12, "the locked joint moves"
            assert _inside(R, limits), f"the recovery of joint {j} at {at} leaves the joint limits"
            assert np.linalg.norm(tip(R[-1]) - goal) < tol, f"the recovery of joint {j} at {at} misses the goal"
            assert _distance_to_polyline(R[0], path) < 1e-9, "the recovery does not start on the nominal path"
            if len(R) > 1:
                assert np.abs(np.diff(R, axis=0)).max() < 0.1, "the recovery jumps"


def test_the_reported_seam_case_keeps_its_guarantee_inside_the_limits():
    """The reported request: planar3, start ~ goal at the +-pi seam of joint 0."""
    name = "planar3"
    check_guarantee(_robot(name), ROBOTS[name][1], ROBOTS[name][2], np.array([-1.8292562583836889, 0.9152423866738422]),
                    np.array([-1.8292564413093149, 0.9152422951496035]), points=17)


def test_a_complete_plan_at_a_joint_limit_recovers_or_is_not_guaranteed():
    """A near pair (found by this file's property test in CI): the complete method's one-cell path
    has joint 1 at its limit -pi, where the recovery of a failure at the start found no goal
    configuration in its component.  The plan must recover from every failure, checked by the test's
    kinematics and limits, or not claim the guarantee."""
    name = "planar3"
    check_guarantee(_robot(name), ROBOTS[name][1], ROBOTS[name][2], np.array([-0.7648421853834281, -0.6442176877521005]),
                    np.array([-0.7648421695877314, -0.6442176922310879]), points=17)


def test_the_complete_recovery_at_a_folded_elbow_stays_local(monkeypatch):
    """The same near pair with the complete method's guard switched off: every recovery must be built
    by the grid argument itself.  With joint 1 locked at -pi (the elbow folded) joints 0 and 2 move
    the tip alike, and the goal search's Newton step used to divide a 1e-8 task error by a 1e-9
    singular value and land radians outside the limits (no goal configuration found)."""
    import ftplan.solver.planning.complete as complete

    monkeypatch.setattr(complete, "GUARD_POINTS", 0)
    name = "planar3"
    robot, tip, limits = _robot(name), ROBOTS[name][1], ROBOTS[name][2]
    start, goal = np.array([-0.7648421853834281, -0.6442176877521005]), np.array([-0.7648421695877314, -0.6442176922310879])
    p = plan(robot, start, goal, None, PlanOptions(method="complete", time_limit_s=30))
    assert p.status == "guaranteed"
    assert abs(abs(np.asarray(p.path)[0, 1]) - PI) < 1e-6  # the case: joint 1 at its limit
    check_guarantee(robot, tip, limits, start, goal, points=17, options=PlanOptions(method="complete", time_limit_s=30))


@pytest.mark.parametrize("off", [1e-5, 1e-4, 1e-3])
def test_the_goal_search_projection_stays_local_at_a_folded_elbow(off):
    """The projection the complete recovery's goal search uses (``polish`` with ``rcond`` and
    ``max_step``), from points 5e-6 to 5e-4 off the goal (beyond the task tolerance, so the crossing
    itself cannot be taken) with joint 1 held at -pi + 1.8e-9: it reaches the goal (the test's own
    kinematics) within a few steps of the start, inside the limits.  The plain minimum-norm step
    lands more than 100 rad away there (joints 0 and 2 move the tip alike)."""
    from ftplan.solver.kinematics.model import kinematics
    from ftplan.solver.manifolds.projection import polish

    robot, tip = _robot("planar3"), ROBOTS["planar3"][1]
    kin = kinematics(robot)
    goal = np.array([-0.7648421695877314, -0.6442176922310879])
    xp = kin.target_param(goal)
    q0 = np.array([0.7000041605756 + off, -PI + 1.8e-9, -4.145355928298e-06 - 0.5 * off])
    assert np.linalg.norm(tip(q0) - goal) > 1e-6 * robot.reach
    h = math.radians(2.0)  # the recovery caps a step at a quarter of the 2-degree cell
    q = polish(kin, q0, xp, fixed=1, iters=30, rcond=1e-8, max_step=0.25 * h)
    assert q[1] == q0[1]
    assert np.linalg.norm(tip(q) - goal) < 1e-6 * robot.reach
    assert np.abs(q - q0).max() < 2 * off + 1e-9 and _inside(q[None], ROBOTS["planar3"][2])
    plain = polish(kin, q0, xp, fixed=1, iters=30)
    assert np.abs(plain - q0).max() > 100.0


def test_a_failure_while_the_locked_joint_is_still_at_its_start_value_recovers():
    """A near pair (found by this file's property test): the nominal path keeps joint 0 at its start
    value over its first segments, so the level set of a joint-0 failure there lies along the path
    and crosses none of its segments; the recovery goes back to the start and along the path of the
    node on H_0 (both proven).  Every recovery checked by the test's kinematics and limits, and the
    on-board recovery gives the same paths."""
    from ftplan.solver.motion import onboard
    from ftplan.solver.motion.recovery_table import recovery_table
    from ftplan.solver.planning.recovery import recover_on_surface

    name = "urdf4"
    start = np.array([0.20027566011821624, 0.0, 0.16727776644159612])
    goal = np.array([0.20027566011821624, 0.0, 0.1654994892332645])
    check_guarantee(_robot(name), ROBOTS[name][1], ROBOTS[name][2], start, goal, points=17)
    p = plan(_robot(name), start, goal, None, PlanOptions(time_limit_s=30))
    assert p.status == "guaranteed", p.reason  # the case needs this plan (check_guarantee checked it)
    table = onboard.load(recovery_table(p))
    for at in np.linspace(0.0, 1.0, 17):
        a = np.asarray(recover_on_surface(p, 0, at=float(at), shortcut=False).path)
        b, _ = onboard.recover(table, 0, at=float(at))
        assert a.shape == b.shape and np.max(np.abs(a - b)) <= 1e-9


@pytest.mark.slow
@pytest.mark.parametrize(
    "q",
    [
        [1.4599661990481847, PI, -1.3344505277563043],
        [-2.7529968979564754, -2.557306731609128, PI],
        [-2.344792089977312, 1.9248471254171005, -PI],
    ],
)
def test_folded_joints_give_no_guarantee_that_cannot_recover(q):
    """planar3-100 with a joint folded at pi: found by the fuzz below; the locked elbow at pi keeps
    the tip on a circle, so its corrections to a goal 1e-6 off it do not exist."""
    name = "planar3-100"
    tip = ROBOTS[name][1]
    s = tip(np.array(q))
    d = np.array([0.6, 0.8])
    check_guarantee(_robot(name), tip, ROBOTS[name][2], s, s + 1e-8 * 300 * d)


@st.composite
def near_pairs(draw, name: str):
    """A joint state (uniform, or one joint at a limit / at +-pi, or stretched), its tip as the
    start and a goal 1e-9 to 3e-2 reach away in a random direction."""
    robot = _robot(name)
    limits = ROBOTS[name][2]
    box = [lim or (-PI, PI) for lim in limits]
    q = np.array([draw(st.floats(lo, hi)) for lo, hi in box])
    kind = draw(st.sampled_from(["uniform", "at-limit", "stretched"]))
    if kind == "at-limit":
        i = draw(st.integers(0, len(q) - 1))
        q[i] = box[i][draw(st.integers(0, 1))]
    elif kind == "stretched":
        q[1:] *= draw(st.floats(0.0, 0.05))
    start = ROBOTS[name][1](q)
    off = 10 ** draw(st.floats(-9.0, -1.5)) * robot.reach
    direction = np.array([draw(st.floats(-1.0, 1.0)) for _ in start])
    if np.linalg.norm(direction) < 1e-3:
        direction = np.eye(len(start))[0]
    return start, start + off * direction / np.linalg.norm(direction)


@pytest.mark.parametrize("name", sorted(ROBOTS))
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_random_near_pairs_are_guaranteed_only_when_every_recovery_succeeds(name, data):
    start, goal = data.draw(near_pairs(name))
    check_guarantee(_robot(name), ROBOTS[name][1], ROBOTS[name][2], start, goal)


@pytest.mark.parametrize("name", ["planar3", "planar3-100", "planar4", "urdf4", "puma560", "panda"])
def test_the_jacobian_lipschitz_bound_holds(name):
    """The certificate's L: ``|J(a) - J(b)|_2 <= L |a - b|_2`` over random pairs, near and far (the
    spectral norm by numpy's SVD, the Jacobians by finite differences of the tip written here for
    the position tasks, by the solver's for the others)."""
    from ftplan.solver.kinematics.model import kinematics

    robot = _robot(name) if name in ROBOTS else solver.preset(name)
    kin = kinematics(robot)
    L = robot.task_kind.jacobian_lipschitz(kin.lever_arms)
    rng = np.random.default_rng(3)
    A = rng.uniform(-PI, PI, (300, robot.n))
    B = A + rng.normal(size=A.shape) * rng.choice([1e-3, 1e-1, 1.0], size=(300, 1))
    JA, JB = kin.jacobians(A), kin.jacobians(B)
    if name in ROBOTS:  # the solver's Jacobian is the derivative of the tip (central differences here)
        tip = ROBOTS[name][1]
        for k in range(5):
            fd = np.stack([(tip(A[k] + d) - tip(A[k] - d)) / 2e-6 for d in np.eye(robot.n) * 1e-6], axis=1)
            np.testing.assert_allclose(JA[k][: fd.shape[0]], fd, atol=1e-6 * robot.reach)
    gap = np.linalg.norm(JA - JB, ord=2, axis=(1, 2))
    dist = np.linalg.norm(A - B, axis=1)
    assert np.all(gap <= L * dist * (1 + 1e-9) + 1e-12), float(np.max(gap / dist) / L)
    assert float(np.max(gap / dist)) > 0.1 * L  # the bound is not vacuous (within a factor of ten)


def test_a_start_in_collision_names_the_pair_and_the_real_depth():
    """The error said only 'clearance -0.0104678 <= 0' (half the real self-overlap), named no pair
    and gave no way out.  It names the pairs, their real depths, and how to allow a pair."""
    from ftplan.solver.errors import InvalidInputError

    arm = solver.planar_robot([1.0, 1.0, 1.0], link_radii=[0.05, 0.05, 0.05])
    q = np.array([0.0, 0.0, 0.0])  # stretched along x
    center, radius = np.array([1.5, 0.08]), 0.1
    depth = radius + 0.05 - 0.08  # the link on the x axis: distance from the disc's centre 0.08
    with pytest.raises(InvalidInputError) as err:
        plan(arm, None, np.array([2.0, 1.0]), solver.Obstacles(center[None], np.array([radius])), start_configuration=q)
    msg = str(err.value)
    assert "link1 and obstacle 0 overlap by" in msg
    assert float(msg.split("link1 and obstacle 0 overlap by ")[1].split(";")[0].split()[0]) == pytest.approx(depth, rel=1e-3)
    panda = solver.preset("panda")
    with pytest.raises(InvalidInputError, match=r'panda_link\d and panda_link\d overlap by .*"allowed_collisions": \[\["panda_link'):
        plan(panda, None, np.array([0.3, 0.0, 0.5, 3.14, 0.0, 0.0]), None, start_configuration=np.array([0, 0, 0, -3.0, 0, 0.0, 0]))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["panda", "xarm7"])
def test_self_distances_are_one_lipschitz_in_the_motion_bound(name):
    """Every proof takes ``c = min(c_obs, c_self)`` as 1-Lipschitz in ``D = sum_i lever_i |dtheta_i|``
    (``planning.common.Environment``): a distance between two links moves by at most the lever
    arms of the joints between them, not 2 D.  Checked on sampled straight segments for every checked
    pair: the change of each pair's distance never exceeds D, and comes close to it (the bound is not
    loose by the factor the old ``c_self / 2`` rule paid)."""
    from ftplan.solver.geometry.distances import segment_segment_distance
    from ftplan.solver.kinematics.model import kinematics

    robot = solver.preset(name, "position")
    lever = kinematics(robot).lever_arms
    pairs = np.asarray(robot.element_pairs)
    I, J = pairs[:, 0], pairs[:, 1]
    rng = np.random.default_rng(5)
    lo, hi = robot.lower, robot.upper
    worst = 0.0
    for _ in range(200):
        q0 = rng.uniform(lo, hi)
        u = rng.normal(size=robot.n)
        u[rng.random(robot.n) < 0.5] = 0.0  # often only some joints move (those between a pair, say)
        q1 = np.clip(q0 + rng.uniform(0.01, 0.4) * u / max(np.linalg.norm(u), 1e-12), lo, hi)
        t = np.linspace(0.0, 1.0, 9)[:, None]
        Q = q0 + t * (q1 - q0)
        W = robot.collision_segments(Q)  # (9, E, 2, 3)
        d = segment_segment_distance(W[:, I, 0], W[:, I, 1], W[:, J, 0], W[:, J, 1])  # (9, P)
        D = np.abs(Q - q0) @ lever  # (9,)
        change = np.abs(d - d[0]).max(axis=1)
        assert np.all(change <= D * (1 + 1e-9) + 1e-12), (q0, q1, change, D)
        moved = D[1:] > 0
        if moved.any():
            worst = max(worst, float(np.max(change[1:][moved] / D[1:][moved])))
    assert worst > 0.5  # some pair moves at more than half the bound: c_self / 2 would not have been tight
