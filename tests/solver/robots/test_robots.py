"""Tests of solver.robots: presets, validation and the angle helpers.

Expected parameter values are written out here from the published sources (Corke's
``mdl_puma560``, Franka's DH table and joint limits), not read back from the module.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from ftplan.solver.errors import InvalidInputError, InvalidRobotError
from ftplan.solver.robots import (
    DHLink,
    dh_robot,
    fold_into_limits,
    joint_difference,
    normalize,
    planar_robot,
    preset,
    within_limits,
    wrap_angle,
)

PI = math.pi
D = PI / 180.0

# (a, alpha, d) of Corke's standard-DH Puma 560, links 1..5
PUMA_DH = [
    (0.0, PI / 2, 0.0),
    (0.4318, 0.0, 0.0),
    (0.0203, -PI / 2, 0.15005),
    (0.0, PI / 2, 0.4318),
    (0.0, -PI / 2, 0.0),
]
PUMA_LIMITS_DEG = [(-160, 160), (-45, 225), (-225, 45), (-110, 170), (-100, 100)]

# (a, alpha, d) of the Panda, Craig's convention
PANDA_DH = [
    (0.0, 0.0, 0.333),
    (0.0, -PI / 2, 0.0),
    (0.0, PI / 2, 0.316),
    (0.0825, PI / 2, 0.0),
    (-0.0825, -PI / 2, 0.384),
    (0.0, PI / 2, 0.0),
    (0.088, PI / 2, 0.0),
]
PANDA_LIMITS = [
    (-2.8973, 2.8973),
    (-1.7628, 1.7628),
    (-2.8973, 2.8973),
    (-3.0718, -0.0698),
    (-2.8973, 2.8973),
    (-0.0175, 3.7525),
    (-2.8973, 2.8973),
]


# ----------------------------------------------------------------------------- presets
def test_planar3():
    r = preset("planar3")
    assert r.kind == "planar" and r.task == "position"
    assert r.link_lengths == (1.0, 1.0, 1.0)
    assert (r.n, r.m, r.r, r.dim) == (3, 2, 1, 2)
    assert not r.continuous.any()
    np.testing.assert_array_equal(r.lower, [-PI] * 3)
    np.testing.assert_array_equal(r.upper, [PI] * 3)
    assert r.reach == pytest.approx(3.0)
    assert r.describe()["joint_limits"] == [[-PI, PI]] * 3


def test_planar3_100():
    r = preset("planar3-100")
    assert r.kind == "planar" and r.task == "position"
    assert r.link_lengths == (100.0, 100.0, 100.0)
    assert r.continuous.all()
    assert (r.n, r.m, r.r) == (3, 2, 1)
    assert r.reach == pytest.approx(300.0)
    assert r.describe()["joint_limits"] == [None, None, None]


def test_puma560():
    r = preset("puma560")
    assert r.kind == "dh" and r.convention == "standard" and r.task == "position"
    assert (r.n, r.m, r.r, r.dim) == (5, 3, 2, 3)
    assert len(r.links) == 5
    for lk, (a, alpha, d) in zip(r.links, PUMA_DH):
        assert (lk.a, lk.alpha, lk.d, lk.offset) == pytest.approx((a, alpha, d, 0.0), abs=1e-15)
    assert r.tool == pytest.approx((0.0, 0.0, 0.1))
    assert not r.continuous.any()
    np.testing.assert_allclose(r.lower, [lo * D for lo, _ in PUMA_LIMITS_DEG], rtol=1e-14)
    np.testing.assert_allclose(r.upper, [hi * D for _, hi in PUMA_LIMITS_DEG], rtol=1e-14)


def test_panda():
    r = preset("panda-dh")
    assert r.kind == "dh" and r.convention == "modified" and r.task == "pose"
    assert (r.n, r.m, r.r) == (7, 6, 1)
    for lk, (a, alpha, d) in zip(r.links, PANDA_DH):
        assert (lk.a, lk.alpha, lk.d, lk.offset) == pytest.approx((a, alpha, d, 0.0), abs=1e-15)
    assert r.tool == pytest.approx((0.0, 0.0, 0.107))
    assert not r.continuous.any()
    np.testing.assert_allclose(r.lower, [lo for lo, _ in PANDA_LIMITS], rtol=1e-14)
    np.testing.assert_allclose(r.upper, [hi for _, hi in PANDA_LIMITS], rtol=1e-14)


def test_presets_are_equal_and_hashable():
    assert preset("panda") == preset("panda")
    assert hash(preset("puma560")) == hash(preset("puma560"))
    assert preset("planar3") != preset("planar3-100")


def test_unknown_preset_lists_valid_names():
    with pytest.raises(InvalidRobotError) as ei:
        preset("ur5")
    msg = str(ei.value)
    assert "ur5" in msg
    for name in ("planar3", "planar3-100", "puma560", "panda"):
        assert name in msg


# -------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "kwargs",
    [
        dict(link_lengths=[1.0]),  # n < 2
        dict(link_lengths=[]),
        dict(link_lengths=[1.0, 0.0, 1.0]),  # non-positive
        dict(link_lengths=[1.0, -2.0, 1.0]),
        dict(link_lengths=[1.0, float("nan"), 1.0]),
        dict(link_lengths=[1.0, float("inf"), 1.0]),
        dict(link_lengths=[1, 1, 1], joint_limits=[(0.5, 0.5), None, None]),  # lo == hi
        dict(link_lengths=[1, 1, 1], joint_limits=[None, (1.0, -1.0), None]),  # lo > hi
        dict(link_lengths=[1, 1, 1], joint_limits=[None, None, (float("nan"), 1.0)]),
        dict(link_lengths=[1, 1, 1], joint_limits=[(-1, 1)] * 2),  # wrong length
        dict(link_lengths=[1, 1, 1], joint_limits=[(-1, 1)] * 4),
        dict(link_lengths=[1, 1]),  # n = m: not redundant
        dict(link_lengths=[1, 1, 1], task="pose"),  # n = m = 3
        dict(link_lengths=[1, 1, 1], task="orientation"),
        dict(link_lengths=[1, 1, 1], link_radii=[0.1, 0.1]),
        dict(link_lengths=[1, 1, 1], link_radii=[0.1, -0.1, 0.1]),
    ],
)
def test_planar_validation(kwargs):
    with pytest.raises(InvalidRobotError):
        planar_robot(**kwargs)


def _links(k):
    return [DHLink(0.1 * (i + 1), PI / 2 * (-1) ** i, 0.05) for i in range(k)]


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(links=_links(3)),  # position, n = m
        dict(links=_links(6), task="pose"),  # pose, n = m
        dict(links=[DHLink(0.1, float("nan"), 0.0)] + _links(3)),
        dict(links=_links(4), tool=(0.0, 0.0)),
        dict(links=_links(4), tool=(0.0, float("nan"), 0.0)),
        dict(links=_links(4), joint_limits=[(-1, 1)] * 3),
        dict(links=_links(4), joint_limits=[(1, -1)] * 4),
        dict(links=_links(4), convention="craig"),
        dict(links=_links(13)),
    ],
)
def test_dh_validation(kwargs):
    with pytest.raises(InvalidRobotError):
        dh_robot(**kwargs)


def test_validation_errors_are_input_errors():
    assert issubclass(InvalidRobotError, InvalidInputError)


def test_valid_construction_mixed_limits():
    r = planar_robot([2.0, 1.0, 0.5, 0.25], joint_limits=[(-1.0, 2.0), None, (-0.5, 0.5), None])
    np.testing.assert_array_equal(r.continuous, [False, True, False, True])
    np.testing.assert_array_equal(r.lower, [-1.0, -PI, -0.5, -PI])
    np.testing.assert_array_equal(r.upper, [2.0, PI, 0.5, PI])
    assert r.r == 2 and r.reach == pytest.approx(3.75)


# ---------------------------------------------------------------------- angle helpers
def test_wrap_angle_hand_values():
    np.testing.assert_allclose(
        wrap_angle(np.array([0.0, 1.0, 7.0, -7.0, 3 * PI / 2, -3 * PI / 2, 10 * PI + 0.5])),
        [0.0, 1.0, 7.0 - 2 * PI, -7.0 + 2 * PI, -PI / 2, PI / 2, 0.5],
        atol=1e-12,
    )
    # the interval is half-open: pi maps to -pi, -pi stays
    assert wrap_angle(PI) == pytest.approx(-PI)
    assert wrap_angle(-PI) == pytest.approx(-PI)


def test_wrap_angle_random():
    rng = np.random.default_rng(1)
    a = rng.uniform(-50, 50, 1000)
    w = wrap_angle(a)
    assert np.all(w >= -PI) and np.all(w < PI)
    k = (a - w) / (2 * PI)
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)


def _mixed():
    # joint 0 limited to [-pi/2, pi/2], joint 1 continuous, joint 2 limited to [0, 3 pi] (wider than 2 pi)
    return planar_robot([1.0, 1.0, 1.0], joint_limits=[(-PI / 2, PI / 2), None, (0.0, 3 * PI)])


def test_joint_difference():
    r = _mixed()
    a = np.array([3.0, 3.0, 3.0])
    b = np.array([-3.0, -3.0, -3.0])
    # limited joints: plain difference; continuous: the short way round (through pi)
    np.testing.assert_allclose(joint_difference(r, a, b), [-6.0, 2 * PI - 6.0, -6.0], atol=1e-12)
    np.testing.assert_allclose(joint_difference(r, b, a), [6.0, 6.0 - 2 * PI, 6.0], atol=1e-12)
    np.testing.assert_allclose(joint_difference(r, [0.1, 0.2, 0.3], [0.4, -0.1, 0.3]), [0.3, -0.3, 0.0], atol=1e-12)
    # batched
    out = joint_difference(r, np.zeros((4, 3)), np.tile([0.0, 5.0, 5.0], (4, 1)))
    np.testing.assert_allclose(out, np.tile([0.0, 5.0 - 2 * PI, 5.0], (4, 1)), atol=1e-12)


def test_fold_into_limits_hand_cases():
    r = _mixed()
    cases = [
        # (input, expected)
        ([0.3, 0.3, 0.3], [0.3, 0.3, 0.3]),  # inside: unchanged
        # joint 2: 0.3 - 2 pi < 0 -> the smallest shift >= 0 is 0.3
        ([0.3 + 2 * PI, 0.3 + 2 * PI, 0.3 - 2 * PI], [0.3, 0.3, 0.3]),
        ([-0.3 - 4 * PI, 3 * PI / 2, -0.5], [-0.3, -PI / 2, 2 * PI - 0.5]),
        # joint 0: pi is outside and no shift brings it inside -> stays; joint 2: 10 > 3 pi -> 10 - 2 pi
        ([PI, PI, 10.0], [PI, -PI, 10.0 - 2 * PI]),
        # joint 2: 8 is inside [0, 3 pi]: not moved even though 8 - 2 pi is also inside
        ([-2.0, -PI, 8.0], [-2.0, -PI, 8.0]),
    ]
    for inp, exp in cases:
        np.testing.assert_allclose(fold_into_limits(r, np.array(inp)), exp, atol=1e-12, err_msg=str(inp))
    # batched input gives the same rows
    X = np.array([c[0] for c in cases])
    np.testing.assert_allclose(fold_into_limits(r, X), [c[1] for c in cases], atol=1e-12)


def test_fold_into_limits_random_properties():
    r = _mixed()
    rng = np.random.default_rng(2)
    X = rng.uniform(-20, 20, (2000, 3))
    F = fold_into_limits(r, X)
    k = (X - F) / (2 * PI)
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)  # same physical configuration
    assert np.all((F[:, 1] >= -PI) & (F[:, 1] < PI))
    # joint 0 (width pi): inside exactly when some shift lands inside
    lo, hi = -PI / 2, PI / 2
    shifted = lo + np.mod(X[:, 0] - lo, 2 * PI)
    can = shifted <= hi
    assert np.all((F[can, 0] >= lo - 1e-12) & (F[can, 0] <= hi + 1e-12))
    np.testing.assert_array_equal(F[~can, 0], X[~can, 0])
    # joint 2 (width 3 pi): always possible; values already inside stay, others take the smallest >= 0
    assert np.all((F[:, 2] >= -1e-12) & (F[:, 2] <= 3 * PI + 1e-12))
    inside = (X[:, 2] >= 0) & (X[:, 2] <= 3 * PI)
    np.testing.assert_array_equal(F[inside, 2], X[inside, 2])
    np.testing.assert_allclose(F[~inside, 2], np.mod(X[~inside, 2], 2 * PI), atol=1e-9)


def test_normalize_and_within_limits():
    r = _mixed()
    np.testing.assert_allclose(normalize(r, [4.0, 4.0, 4.0]), [4.0, 4.0 - 2 * PI, 4.0])
    assert within_limits(r, np.array([1.0, 100.0, 9.0]))
    assert not within_limits(r, np.array([1.6, 0.0, 1.0]))
    assert not within_limits(r, np.array([0.0, 0.0, -0.1]))
    assert within_limits(r, np.array([PI / 2 + 1e-10, 0.0, 0.0]))  # inside the tolerance
    np.testing.assert_array_equal(within_limits(r, np.array([[0, 0, 0], [2, 0, 0]])), [True, False])


# ------------------------------------------------------------------ the robot protocol
def test_describe_is_unchanged_plain_data():
    assert preset("planar3").describe() == {
        "name": "planar3",
        "type": "planar",
        "task": "position",
        "n": 3,
        "m": 2,
        "joint_limits": [[-PI, PI]] * 3,
        "link_lengths": [1.0, 1.0, 1.0],
    }
    r = dh_robot(_links(4), tool=(0.0, 0.0, 0.1), link_radii=[0.1] * 5)
    assert list(r.describe()) == ["name", "type", "task", "n", "m", "joint_limits", "convention", "links", "tool", "link_radii"]
    assert r.describe()["links"][1] == {"a": 0.2, "alpha": -PI / 2, "d": 0.05, "offset": 0.0}


def test_implementations_provide_the_protocol():
    from ftplan.solver.robots import DHRobot, PlanarRobot, Robot

    planar, dh = preset("planar3-100"), preset("puma560")
    assert isinstance(planar, PlanarRobot) and isinstance(dh, DHRobot)
    assert isinstance(planar, Robot) and isinstance(dh, Robot)
    assert (planar.dim, planar.m, planar.r) == (2, 2, 1) and (dh.dim, dh.m, dh.r) == (3, 3, 2)
    with pytest.raises(AttributeError):
        planar.kind = "dh"  # read-only
    # joint_points: the stretched planar arm lies on the x axis at 0, 100, 200, 300
    np.testing.assert_allclose(planar.joint_points(np.zeros((1, 3)))[0], [[0, 0], [100, 0], [200, 0], [300, 0]], atol=1e-12)
    # lever arms of a planar arm: suffix sums of the link lengths
    np.testing.assert_allclose(planar.lever_arms(), [300.0, 200.0, 100.0])
    # DH segment radii: two segments per link, the last radius on the tool segment
    r = dh_robot(_links(4), link_radii=[1.0, 2.0, 3.0, 4.0, 5.0])
    np.testing.assert_allclose(r.segment_radii(), [1, 1, 2, 2, 3, 3, 4, 4, 5])
    assert len(r.segment_radii()) == r.joint_points(np.zeros((1, 4))).shape[1] - 1


def test_preset_names_are_defined_once():
    from ftplan.solver.robots import PRESETS
    from ftplan.solver.units import PRESET_NAMES

    assert tuple(PRESETS) == PRESET_NAMES


def test_dh_length_ratio_beyond_the_bound_is_refused():
    with pytest.raises(InvalidRobotError, match="times the shortest"):
        dh_robot([DHLink(1.0, 0.0, 0.0), DHLink(1e-5, 0.0, 0.0), DHLink(1.0, 0.0, 0.0), DHLink(1.0, 0.0, 0.0)])
    # zero lengths do not count (DH tables are full of them); the ratio 1e4 itself is accepted
    dh_robot([DHLink(1.0, 0.0, 0.0), DHLink(1e-4, 0.0, 0.0), DHLink(0.0, PI / 2, 0.0), DHLink(1.0, 0.0, 0.0)])


def test_errors_carry_typed_attributes_and_data():
    from ftplan import solver
    from ftplan.solver.errors import FtplanError, SolverFailedError, TimeBudgetExceededError, UnreachableTargetError

    e = UnreachableTargetError("no", target=[1.0, 2.0], index=3, role="goal")
    assert (e.target, e.index, e.role) == ([1.0, 2.0], 3, "goal")
    assert e.data == {"target": [1.0, 2.0], "index": 3, "role": "goal"} and e.code == "unreachable-target"
    s = SolverFailedError("x", status="nan", target=[0.0])
    assert s.status == "nan" and s.data == {"status": "nan", "target": [0.0]}
    t = TimeBudgetExceededError("late", time_limit_s=2.0)
    assert t.time_limit_s == 2.0 and t.data == {"time_limit_s": 2.0}
    for name in ("FtplanError", "InvalidInputError", "InvalidRobotError", "InvalidShapeError", "NotGuaranteedError",
                 "SolverFailedError", "TimeBudgetExceededError", "UnreachableTargetError"):
        assert issubclass(getattr(solver, name), FtplanError)
