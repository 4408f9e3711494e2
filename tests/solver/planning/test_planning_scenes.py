"""The planner among real scenes (boxes, cylinders, rectangles), with self-collision, from a given
joint state, and batched recoveries; every guarantee is re-checked by geometry written here (own
forward kinematics, point-to-box and point-to-cylinder distances by clamping in the local frame,
link distances as sound lower bounds from dense points along each link)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
import pytest
from closed_form import preimage
from independent import box_point_distance, cylinder_point_distance, dense, point_at
from scipy.spatial.transform import Rotation

from ftplan.solver import DHLink, InvalidInputError, dh_robot, planar_robot
from ftplan.solver.geometry.obstacles import Scene
from ftplan.solver.geometry.shapes import Box, Circle, Cylinder, Rectangle
from ftplan.solver.planning import (
    STATUS_GUARANTEED,
    STATUS_NC_FAILED,
    Environment,
    PlanOptions,
    plan,
    recovery_path,
    recovery_paths,
)
from ftplan.solver.robots.base import CollisionModel
from ftplan.solver.robots.planar import PlanarRobot

TWO_PI = 2 * math.pi
#: the spatial arm: standard DH (a, alpha, d), position task, n = 4, r = 1, capsule radius 0.05,
#: joints 1 and 3 limited to +-2.5 and +-2.6 rad
DH_LINKS = [(0.1, math.pi / 2, 0.2), (0.3, 0.0, 0.0), (0.1, math.pi / 2, 0.0), (0.3, 0.0, 0.0)]
RHO = 0.05
DH_LOWER = np.array([-np.inf, -2.5, -np.inf, -2.6])
DH_UPPER = -DH_LOWER
ARM = dh_robot(
    [DHLink(a, al, d) for a, al, d in DH_LINKS], link_radii=[RHO] * 5, joint_limits=[None, [-2.5, 2.5], None, [-2.6, 2.6]], name="dh4-scene"
)
_Q45 = [0.0, 0.0, math.sin(math.pi / 8), math.cos(math.pi / 8)]  # 45 degrees about z
_QX45 = [math.sin(math.pi / 8), 0.0, 0.0, math.cos(math.pi / 8)]  # 45 degrees about x
BOXES = [([0.1, 0.1, -0.5], [0.25, 0.25, 0.05], [0, 0, 0, 1]), ([-0.4, -0.35, 0.3], [0.1, 0.1, 0.15], _Q45)]
CYLINDERS = [([0.45, 0.3, 0.0], 0.06, 1.0, _QX45)]
SCENE = Scene([Box(c, h, q) for c, h, q in BOXES] + [Cylinder(c, r, length, q) for c, r, length, q in CYLINDERS])
#: (start, goal) task points among SCENE (drawn from random configurations of ARM)
DH_CASES = [
    ([-0.0194307, -0.5254192, -0.0087716], [0.3661099, -0.2603138, 0.1872520]),
    ([0.3205260, -0.1120631, 0.5897486], [0.2281800, -0.2739556, 0.4651349]),
    ([-0.3565381, 0.0855260, 0.0729339], [-0.1996311, 0.3359053, 0.0365463]),
]
DH_OPTIONS = PlanOptions(method="surface", step_deg=3.0, max_pairs=6, time_limit_s=300.0)


# ------------------------------------------------------------------ independent geometry
def dh_points(q: np.ndarray) -> np.ndarray:
    """(K, 4) -> (K, 10, 3): base, then per link the frame origin after d and after a, then the
    tool point (the tool is the last frame's origin): 4x4 products Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    q = np.atleast_2d(q)
    out = np.zeros((len(q), 2 * len(DH_LINKS) + 2, 3))
    for k, th in enumerate(q):
        T = np.eye(4)
        pts = [T[:3, 3].copy()]
        for (a, al, d), t in zip(DH_LINKS, th):
            c, s = math.cos(t), math.sin(t)
            Rz = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
            Tz = np.eye(4)
            Tz[2, 3] = d
            T = T @ Rz @ Tz
            pts.append(T[:3, 3].copy())
            Tx = np.eye(4)
            Tx[0, 3] = a
            ca, sa = math.cos(al), math.sin(al)
            Rx = np.array([[1, 0, 0, 0], [0, ca, -sa, 0], [0, sa, ca, 0], [0, 0, 0, 1.0]])
            T = T @ Tx @ Rx
            pts.append(T[:3, 3].copy())
        pts.append(T[:3, 3].copy())
        out[k] = pts
    return out


def _link_samples(P: np.ndarray, spacing: float) -> tuple[np.ndarray, float]:
    """Points along every link segment of P (K, V, d), at most ``spacing`` apart, and the largest
    half gap h: every link point lies within h of a sample."""
    a, b = P[:, :-1], P[:, 1:]
    longest = float(np.linalg.norm(b - a, axis=-1).max())
    m = max(1, math.ceil(longest / spacing))
    u = np.linspace(0.0, 1.0, m + 1)
    pts = a[:, :, None, :] + u[None, None, :, None] * (b - a)[:, :, None, :]
    return pts, 0.5 * longest / m


def dh_clearance(q: np.ndarray, lower: bool = False) -> np.ndarray:
    """(K, 4) -> (K,) min over links and shapes of dist(link segment, shape) - RHO from points at
    most 2 mm apart along each link: the sampled minimum is an upper bound of the true clearance;
    with ``lower`` the half gap is subtracted, a lower bound (point distances are 1-Lipschitz)."""
    pts, h = _link_samples(dh_points(q), 0.002)
    best = np.full(len(q), np.inf)
    for c, half, quat in BOXES:
        rot = Rotation.from_quat(quat).as_matrix()
        best = np.minimum(best, box_point_distance(pts, c, half, rot).min(axis=(1, 2)))
    for c, r, length, quat in CYLINDERS:
        rot = Rotation.from_quat(quat).as_matrix()
        best = np.minimum(best, cylinder_point_distance(pts, c, r, length, rot).min(axis=(1, 2)))
    return best - RHO - (h if lower else 0.0)


def _check_recovery(rec, p, j: int, s: float, tip, goal, clear, lower, upper) -> None:
    """The recovery of joint j at fraction s: starts at the failure point, keeps joint j at its
    value there, stays within the limits, is collision-free under dense sampling (0.25 degrees in
    joint space, points along the links) and ends at the goal."""
    q0 = point_at(p.path, s)
    assert abs(rec.locked_value - q0[j]) < 1e-9
    assert np.max(np.abs(rec.path[0] - q0)) < 1e-6
    assert np.all(rec.path[:, j] == rec.locked_value)
    assert np.all(rec.path >= lower - 1e-9) and np.all(rec.path <= upper + 1e-9)
    D = dense(rec.path, math.radians(0.25))
    assert np.all(clear(D) > 0), (j, s, float(clear(D).min()))
    assert np.linalg.norm(tip(rec.path[-1]) - goal) < 1e-6


# ------------------------------------------------------------------ spatial arm among boxes and cylinders
@pytest.fixture(scope="module")
def dh_plans():
    return [plan(ARM, np.array(s), np.array(g), SCENE, DH_OPTIONS) for s, g in DH_CASES]


def test_own_dh_kinematics_matches_the_robot():
    """The test's forward kinematics is the robot's (so the checks below judge the right arm)."""
    q = np.random.default_rng(0).uniform(-np.pi, np.pi, (20, 4))
    assert np.allclose(dh_points(q), ARM.joint_points(q), atol=1e-12)


@pytest.mark.slow
def test_dh_scene_plans_recover_from_every_failure(dh_plans):
    """Every guaranteed plan among boxes and cylinders: nominal path free under dense sampling,
    and for every joint and 11 failure points a recovery that the independent checks accept."""
    guaranteed = [(p, g) for p, (_, g) in zip(dh_plans, DH_CASES) if p.status == STATUS_GUARANTEED]
    assert len(guaranteed) >= 2, [p.status for p in dh_plans]
    assert any(p.stats.surface is not None and p.stats.surface.Mg_obstacle_free_fraction < 1 for p in dh_plans)  # the scene matters

    def tip(q):
        return dh_points(q)[0, -1]

    for p, goal in guaranteed:
        assert np.all(p.path >= DH_LOWER - 1e-9) and np.all(p.path <= DH_UPPER + 1e-9)
        assert np.all(dh_clearance(dense(p.path, math.radians(0.25))) > 0)
        for j in range(ARM.n):
            for s in np.linspace(0.0, 1.0, 11):
                rec = recovery_path(p, j, at=float(s))
                _check_recovery(rec, p, j, float(s), tip, np.array(goal), dh_clearance, DH_LOWER, DH_UPPER)


def test_batch_recoveries_equal_the_single_ones(dh_plans):
    p = next(p for p in dh_plans if p.status == STATUS_GUARANTEED)
    cfg = point_at(p.path, 0.3)
    failures = [(0, 0.0), (1, 0.5), (2, cfg), (3, 1.0), (1, 0.5)]
    batch = recovery_paths(p, failures)
    assert len(batch) == len(failures)
    for (j, where), rec in zip(failures, batch):
        single = recovery_path(p, j, configuration=where) if isinstance(where, np.ndarray) else recovery_path(p, j, at=where)
        assert rec.locked_joint == single.locked_joint == j
        assert rec.locked_value == single.locked_value
        assert np.array_equal(rec.path, single.path) and rec.goal_error == single.goal_error


def test_batch_recovery_bad_failure_names_its_index(dh_plans):
    p = next(p for p in dh_plans if p.status == STATUS_GUARANTEED)
    with pytest.raises(InvalidInputError, match="failure 1"):
        recovery_paths(p, [(0, 0.5), (7, 0.5)])
    with pytest.raises(InvalidInputError, match="failure 0"):
        recovery_paths(p, [(0, 1.5)])


# ------------------------------------------------------------------ motion bound and sound motion checks
@pytest.mark.parametrize("seed", range(4))
def test_model_points_move_no_farther_than_the_bound(seed):
    """Random configurations and joint steps of a DH arm with link radii: no point of the capsule
    model's core segments moves farther than sum_i lever_i |dtheta_i| (dense in time)."""
    rng = np.random.default_rng(seed)
    lever = ARM.lever_arms()
    for _ in range(10):
        q0 = rng.uniform(-np.pi, np.pi, 4)
        dq = rng.uniform(-0.6, 0.6, 4)
        bound = float(np.abs(dq) @ lever)
        ts = np.linspace(0, 1, 101)
        P = dh_points(q0[None] + ts[:, None] * dq[None])  # (T, V, 3)
        u = rng.uniform(0, 1, 5)
        core = P[:, :-1, None, :] + u[None, None, :, None] * (P[:, 1:] - P[:, :-1])[:, :, None, :]
        moved = np.linalg.norm(core - core[:1], axis=-1)
        assert moved.max() <= bound + 1e-12


def _rotation_frames(q: np.ndarray) -> np.ndarray:
    """(T, 4) -> (T, 4, 3, 3) the rotation of each DH frame after link i (own products)."""
    out = np.zeros((len(q), 4, 3, 3))
    for k, th in enumerate(q):
        R = np.eye(3)
        for i, ((_a, al, _d), t) in enumerate(zip(DH_LINKS, th)):
            c, s = math.cos(t), math.sin(t)
            R = R @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
            ca, sa = math.cos(al), math.sin(al)
            R = R @ np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
            out[k, i] = R
    return out


@pytest.mark.parametrize("seed", range(3))
def test_capsule_surface_points_move_no_farther_than_the_bound(seed):
    """Points at distance RHO from a link's core, fixed in the link's frame, also move no farther
    than the lever-arm bound (the bound includes the largest radius)."""
    rng = np.random.default_rng(100 + seed)
    lever = ARM.lever_arms()
    for _ in range(10):
        q0 = rng.uniform(-np.pi, np.pi, 4)
        dq = rng.uniform(-0.6, 0.6, 4)
        bound = float(np.abs(dq) @ lever)
        ts = np.linspace(0, 1, 61)
        Q = q0[None] + ts[:, None] * dq[None]
        P = dh_points(Q)
        R = _rotation_frames(Q)
        e = rng.normal(size=3)
        e = RHO * e / np.linalg.norm(e)
        for link in range(4):
            end = P[:, 2 * link + 2]  # the frame origin after link
            x = end + R[:, link] @ e
            assert np.linalg.norm(x - x[:1], axis=1).max() <= bound + 1e-12


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(3))
def test_proven_free_motions_are_free_under_dense_sampling(seed):
    """segments_free with the environment of a scene of boxes and cylinders: every segment proven
    free has positive independent clearance at dense samples; some are proven, some refused."""
    rng = np.random.default_rng(200 + seed)
    env = Environment(ARM, SCENE)
    a = rng.uniform(-np.pi, np.pi, (40, 4))
    b = a + rng.uniform(-0.5, 0.5, (40, 4))
    chk = env.segments_free(a, b)
    assert chk.free.any()
    for k in np.flatnonzero(chk.free):
        ts = np.linspace(0, 1, 201)[:, None]
        assert np.all(dh_clearance(a[k] + ts * (b[k] - a[k])) > 0)
    # a contact is within the scene bound's slack (|link| / 256 < 1.2 mm) of a real collision
    assert chk.contact.any()
    for k in np.flatnonzero(chk.contact):
        ts = np.linspace(0, 1, 401)[:, None]
        assert np.min(dh_clearance(a[k] + ts * (b[k] - a[k]), lower=True)) <= 0.0015


# ------------------------------------------------------------------ planar 3R among rectangles
PLANAR = planar_robot([100.0, 100.0, 100.0], link_radii=[4.0, 4.0, 4.0], name="planar3-rect")
RECTS = [([150.0, 120.0], [30.0, 15.0], 0.4), ([-120.0, 140.0], [20.0, 40.0], -0.3)]
CIRCLES = [([60.0, -170.0], 20.0)]
PSCENE = Scene([Rectangle(c, h, a) for c, h, a in RECTS] + [Circle(c, r) for c, r in CIRCLES])
#: (start, goal) tip points among PSCENE (drawn at random; the scene blocks parts of M_s and M_g)
PLANAR_CASES = [([9.8, 182.1], [51.6, 100.3]), ([55.1, 62.8], [151.5, -148.7]), ([176.4, -126.1], [232.8, 80.9]), ([33.0, -50.8], [-92.6, 44.9])]


def planar_points(q: np.ndarray) -> np.ndarray:
    q = np.atleast_2d(q)
    phi = np.cumsum(q, axis=1)
    steps = 100.0 * np.stack([np.cos(phi), np.sin(phi)], axis=2)
    return np.concatenate([np.zeros((len(q), 1, 2)), np.cumsum(steps, axis=1)], axis=1)


def planar_clearance(q: np.ndarray) -> np.ndarray:
    """(K, 3) -> (K,) sampled clearance of the planar arm (link points 0.5 apart) to PSCENE."""
    pts, _ = _link_samples(planar_points(q), 0.5)
    best = np.full(len(q), np.inf)
    for c, half, ang in RECTS:
        rot = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
        best = np.minimum(best, box_point_distance(pts, c, half, rot).min(axis=(1, 2)))
    for c, r in CIRCLES:
        best = np.minimum(best, (np.linalg.norm(pts - np.asarray(c), axis=-1) - r).min(axis=(1, 2)))
    return best - 4.0


@pytest.mark.slow
def test_planar_rectangles_plans_recover_from_every_failure():
    plans = [plan(PLANAR, np.array(s), np.array(g), PSCENE, PlanOptions(method="surface", max_pairs=20)) for s, g in PLANAR_CASES]
    guaranteed = [(p, g) for p, (_, g) in zip(plans, PLANAR_CASES) if p.status == STATUS_GUARANTEED]
    assert len(guaranteed) >= 2, [(p.status, p.reason) for p in plans]
    assert all(p.stats.surface is not None and p.stats.surface.Mg_obstacle_free_fraction < 1 for p, _ in guaranteed)

    def tip(q):
        return planar_points(q)[0, -1]

    inf = np.full(3, np.inf)
    for p, goal in guaranteed:
        assert np.all(planar_clearance(dense(p.path, math.radians(0.25))) > 0)
        for j in range(3):
            for s in np.linspace(0.0, 1.0, 11):
                rec = recovery_path(p, j, at=float(s))
                _check_recovery(rec, p, j, float(s), tip, np.array(goal), planar_clearance, -inf, inf)


def test_complete_method_refuses_rectangles():
    with pytest.raises(InvalidInputError, match="circular obstacles only"):
        plan(PLANAR, np.array([200.0, 0.0]), np.array([0.0, 200.0]), PSCENE, PlanOptions(method="complete"))


@pytest.mark.slow
def test_scene_of_circles_plans_as_discs():
    """A scene of circles only is the legacy disc case: the same plan as with Obstacles."""
    from ftplan.solver.geometry.arm import Obstacles

    xs, g = np.array([150.0, 0.0]), np.array([0.0, 150.0])
    discs = Obstacles(np.array([[100.0, 100.0]]), np.array([20.0]))
    a = plan(PLANAR, xs, g, discs, PlanOptions(method="surface"))
    b = plan(PLANAR, xs, g, Scene([Circle([100.0, 100.0], 20.0)]), PlanOptions(method="surface"))
    assert a.status == b.status and np.array_equal(a.path, b.path)


# ------------------------------------------------------------------ start configuration
NO_OBSTACLES = Scene([], dim=2)
P100 = planar_robot([100.0, 100.0, 100.0], name="planar3-start")


def _in_goal_projection(comp: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Whether the angles v (K, 3) lie, per joint, in the circular range of the closed curve comp."""
    ok = np.ones(len(v), bool)
    for i in range(3):
        u = np.sort((comp[:, i] + np.pi) % TWO_PI - np.pi)
        gaps = np.diff(np.concatenate([u, [u[0] + TWO_PI]]))
        k = int(np.argmax(gaps))
        if gaps[k] < 1e-3:
            continue
        lo = u[(k + 1) % len(u)]
        ok &= ((v[:, i] - lo) % TWO_PI) <= TWO_PI - gaps[k]
    return ok


def test_start_configuration_nc_from_bad_and_good_joint_states():
    """Closed form: a start configuration whose joint values lie (with margin) in the projection
    of a goal component meets the necessary condition; one outside every projection fails it, and
    the reason names the locked joint."""
    xs, g = (150.0, 50.0), (-50.0, 180.0)
    ms, _ = preimage((100, 100, 100), xs, 4001)
    mg, _ = preimage((100, 100, 100), g, 20001)
    S = np.concatenate(ms)
    inside = np.zeros(len(S), bool)
    margin_in = np.zeros(len(S), bool)
    for comp in mg:
        inside |= _in_goal_projection(comp, S)
        ok = np.ones(len(S), bool)
        for dv in (-0.03, 0.03):
            ok &= _in_goal_projection(comp, S + dv)
        margin_in |= ok
    clearly_out = ~inside
    for dv in (-0.03, 0.03):
        for comp in mg:
            clearly_out &= ~_in_goal_projection(comp, S + dv)
    assert margin_in.any() and clearly_out.any()
    good = S[np.flatnonzero(margin_in)[0]]
    bad = S[np.flatnonzero(clearly_out)[0]]
    opts = PlanOptions(method="surface")
    pg = plan(P100, None, np.array(g), NO_OBSTACLES, opts, start_configuration=good)
    assert pg.status != STATUS_NC_FAILED and pg.stats.surface is not None and pg.stats.surface.Ms_samples == 1
    if pg.status == STATUS_GUARANTEED:
        assert np.allclose(pg.path[0], good, atol=1e-12)
    pb = plan(P100, None, np.array(g), NO_OBSTACLES, opts, start_configuration=bad)
    assert pb.status == STATUS_NC_FAILED
    assert "from the given start configuration" in pb.reason and "joint" in pb.reason


def test_start_configuration_plan_starts_there_and_recovers():
    xs, g = np.array([150.0, 50.0]), np.array([-50.0, 180.0])
    p0 = plan(P100, xs, g, NO_OBSTACLES, PlanOptions(method="surface"))
    assert p0.status == STATUS_GUARANTEED
    theta = p0.start_configuration
    p = plan(P100, None, g, NO_OBSTACLES, PlanOptions(method="surface"), start_configuration=theta)
    assert p.status == STATUS_GUARANTEED and np.array_equal(p.path[0], theta)
    assert np.linalg.norm(planar_points(theta)[0, -1] - xs) < 1e-6
    for j in range(3):
        rec = recovery_path(p, j, at=0.5)
        assert np.all(rec.path[:, j] == rec.locked_value)
        assert np.linalg.norm(planar_points(rec.path[-1])[0, -1] - g) < 1e-6


@pytest.mark.parametrize(
    ("theta", "needle"),
    [
        ([0.1, 0.2], "3 joint values"),
        ([0.1, float("nan"), 0.2], "finite"),
        ([0.1, 2.0, 0.2], "joint 1 = 2 rad is outside its limits"),
        ([0.0, 0.0, 0.0], "in collision"),
    ],
)
def test_start_configuration_is_validated(theta, needle):
    limited = planar_robot([100.0, 100.0, 100.0], joint_limits=[None, [-1.5, 1.5], None], name="planar3-limited")
    wall = Scene([Rectangle([150.0, 0.0], [10.0, 10.0])])
    with pytest.raises(InvalidInputError, match=needle):
        plan(limited, None, np.array([0.0, 200.0]), wall, PlanOptions(method="surface"), start_configuration=np.array(theta))


def test_start_and_start_configuration_exclusive():
    with pytest.raises(InvalidInputError, match="exactly one"):
        plan(P100, np.array([150.0, 0.0]), np.array([0.0, 150.0]), NO_OBSTACLES, start_configuration=np.zeros(3) + 0.3)
    with pytest.raises(InvalidInputError, match="exactly one"):
        plan(P100, None, np.array([0.0, 150.0]), NO_OBSTACLES)


# ------------------------------------------------------------------ self-collision
@dataclass(frozen=True, eq=False)
class SelfCheckedPlanar(PlanarRobot):
    """A planar 3R whose first and last links are checked against each other."""

    def collision_model(self) -> CollisionModel:
        m = super().collision_model()
        return CollisionModel(m.link, m.radius, np.array([[0, 2]]))


def _self_checked(radius: float) -> SelfCheckedPlanar:
    base = planar_robot([100.0, 100.0, 100.0], link_radii=[radius] * 3, name=f"planar3-self-{radius:g}")
    return SelfCheckedPlanar(**{f.name: getattr(base, f.name) for f in fields(base)})


def _point_segment(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K, 2) points, segments [a, b] -> (K,) exact distances (the nearest point a + t (b - a), t clipped)."""
    ab = b - a
    t = np.clip(np.einsum("kd,kd->k", x - a, ab) / np.maximum(np.einsum("kd,kd->k", ab, ab), 1e-300), 0.0, 1.0)
    return np.linalg.norm(a + t[:, None] * ab - x, axis=1)


def self_distance(q: np.ndarray, radius: float) -> np.ndarray:
    """dist(link 0, link 2) - 2 radius, exactly: in the plane two segments that do not cross are
    nearest at an end of one of them, so the distance is 0 if they cross (each one's ends on
    opposite sides of the other's line) and else the least of the four end-to-segment distances."""
    P = planar_points(q)
    a, b, c, d = P[:, 0], P[:, 1], P[:, 2], P[:, 3]

    def side(p, u, v):  # the sign of the cross product (v - u) x (p - u)
        return np.sign((v[:, 0] - u[:, 0]) * (p[:, 1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (p[:, 0] - u[:, 0]))

    cross = (side(c, a, b) * side(d, a, b) < 0) & (side(a, c, d) * side(b, c, d) < 0)
    ends = np.min([_point_segment(a, c, d), _point_segment(b, c, d), _point_segment(c, a, b), _point_segment(d, a, b)], axis=0)
    return np.where(cross, 0.0, ends) - 2 * radius


def test_self_collision_clearance_is_the_link_distance():
    r = _self_checked(30.0)
    env = Environment(r, Scene([], dim=2))
    folded = np.array([[0.0, 2.6, 2.6]])  # link 2 folds back across link 0
    stretched = np.array([[0.0, 0.3, 0.3]])
    assert self_distance(folded, 30.0)[0] < 0 < env.clearance(stretched)[0]
    assert env.clearance(folded)[0] <= 0
    # against the closed form of two segments: c = dist - r0 - r2 (not halved: the distance moves
    # only with the joints between the two links, planning.common.Environment)
    P = planar_points(stretched)[0]
    from ftplan.solver.geometry.distances import segment_segment_distance

    expected = float(segment_segment_distance(P[0], P[1], P[2], P[3])) - 60.0
    assert env.clearance(stretched)[0] == pytest.approx(expected, rel=1e-12)
    with pytest.raises(InvalidInputError, match="in collision"):
        plan(r, None, np.array([0.0, 150.0]), Scene([], dim=2), start_configuration=folded[0])


@pytest.mark.slow
def test_self_collision_never_guaranteed_through_a_self_colliding_path():
    """Start and goal whose self-motions pass through folded (self-colliding) configurations: any
    guaranteed plan keeps links 0 and 2 apart along the path and along its recoveries."""
    radius = 25.0
    r = _self_checked(radius)
    cases = [([60.0, 20.0], [-20.0, 70.0]), ([120.0, 0.0], [0.0, 120.0]), ([80.0, -40.0], [40.0, 90.0])]
    seen_guaranteed = False
    for s, g in cases:
        ms, _ = preimage((100, 100, 100), tuple(s), 4001)
        assert np.any(self_distance(np.concatenate(ms), radius) < -1.0)  # the self-motion does fold
        p = plan(r, np.array(s), np.array(g), Scene([], dim=2), PlanOptions(method="surface"))
        if p.status != STATUS_GUARANTEED:
            continue
        seen_guaranteed = True
        assert np.all(self_distance(dense(p.path, math.radians(0.25)), radius) > 0)
        for j in range(3):
            for at in (0.0, 0.5, 1.0):
                rec = recovery_path(p, j, at=at)
                assert np.all(self_distance(dense(rec.path, math.radians(0.25)), radius) > 0)
    assert seen_guaranteed


def test_default_collision_model_is_the_polyline():
    """Planar and DH robots: one element per polyline segment, named link0..., with the segment
    radii (0 without them), no self-collision pairs; segments are consecutive joint points."""
    q = np.random.default_rng(5).uniform(-np.pi, np.pi, (6, 4))
    m = ARM.collision_model()
    assert m.link == tuple(f"link{i}" for i in range(9)) and m.pairs.shape == (0, 2)
    assert np.array_equal(m.radius, np.full(9, RHO))
    seg = ARM.collision_segments(q)
    P = dh_points(q)
    assert seg.shape == (6, 9, 2, 3)
    assert np.allclose(seg[:, :, 0], P[:, :-1], atol=1e-12) and np.allclose(seg[:, :, 1], P[:, 1:], atol=1e-12)
    bare = planar_robot([1.0, 1.0, 1.0]).collision_model()
    assert bare.link == ("link0", "link1", "link2") and np.array_equal(bare.radius, np.zeros(3)) and bare.pairs.shape == (0, 2)


def test_a_recovery_bug_surfaces_as_solver_failed(dh_plans, monkeypatch):
    """Should a recovery ever break on a guaranteed plan, the caller gets SolverFailedError (a
    typed solver error naming the joint), never a bare exception."""
    from ftplan.solver import SolverFailedError, planning

    def broken(*_args, **_kw):
        raise IndexError("index 7 is out of bounds")

    monkeypatch.setattr(planning, "recover_on_surface", broken)
    p = next(p for p in dh_plans if p.status == STATUS_GUARANTEED)
    with pytest.raises(SolverFailedError, match="recovery of joint 2"):
        recovery_paths(p, [(2, 0.5)])
