"""URDF robots: forward kinematics against an independent transform product, the collision model's
covering and lever arms against dense samples, self-collision pairs, presets, bad input."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from ftplan.solver import kinematics, preset, urdf_robot
from ftplan.solver.errors import InvalidRobotError
from ftplan.solver.robots import collision_fit as cf
from ftplan.solver.robots.presets import DATA_DIR
from ftplan.solver.robots.tasks import rotation_vector_to_matrix

# ------------------------------------------------------------------------------------ test robot
# chain base -j1- l1 -j2- l2 =jf= l2b -j3- l3 -j4- l4 =jt= tip ; tip =jh= hand -jfinger(prismatic)- finger
JOINTS = [  # name, type, parent, child, xyz, rpy, axis
    ("j1", "revolute", "base", "l1", (0, 0, 0.3), (0, 0, 0.2), (0, 0, 1)),
    ("j2", "revolute", "l1", "l2", (0.05, 0, 0.1), (0.3, -0.2, 0.1), (0, 1, 0)),
    ("jf", "fixed", "l2", "l2b", (0, 0.02, 0.35), (0.1, 0.2, -0.3), None),
    ("j3", "continuous", "l2b", "l3", (0.0, 0, 0.05), (-0.4, 0.1, 0), (0.6, 0, 0.8)),
    ("j4", "revolute", "l3", "l4", (0.02, 0.01, 0.3), (0, 0.5, 0), (0.2, 0.3, 0.9)),
    ("jt", "fixed", "l4", "tip", (0, 0, 0.12), (0, 0, 0.7), None),
    ("jh", "fixed", "tip", "hand", (0, 0, 0.03), (0, 0, 0.3), None),
    ("jfinger", "prismatic", "hand", "finger", (0, 0, 0.02), (0, 0, 0), (0, 1, 0)),
]
LIMITS = {"j1": (-2.5, 2.5), "j2": (-2.0, 2.0), "j4": (-2.2, 1.9), "jfinger": (0.0, 0.03)}
# link -> list of (kind, dims, xyz, rpy)
COLLISIONS = {
    "base": [("box", (0.2, 0.15, 0.1), (0, 0, 0.05), (0, 0, 0))],
    "l1": [("cylinder", (0.05, 0.3), (0, 0, 0.15), (0.1, 0, 0))],
    "l2": [("box", (0.06, 0.08, 0.3), (0, 0, 0.17), (0.2, 0.1, 0.3))],
    "l2b": [("sphere", (0.04,), (0.01, 0, 0.02), (0, 0, 0))],
    "l3": [("mesh", ("package://testpkg/meshes/link3.stl",), (0, 0, 0.15), (0.1, -0.1, 0))],
    "l4": [("cylinder", (0.035, 0.1), (0, 0, 0.06), (0, 0.2, 0))],
    "hand": [("box", (0.04, 0.12, 0.05), (0, 0, 0.02), (0, 0, 0))],
    "finger": [("sphere", (0.01,), (0, 0.02, 0.03), (0, 0, 0))],
}
TOOL = (0.01, 0.0, 0.05)
BODY = {"base": 0, "l1": 1, "l2": 2, "l2b": 2, "l3": 3, "l4": 4, "tip": 4, "hand": 4, "finger": 4}


def _v(t) -> str:
    return " ".join(repr(float(x)) for x in t)


def make_urdf(joints=JOINTS, collisions=COLLISIONS, extra: str = "") -> str:
    links = sorted({j[2] for j in joints} | {j[3] for j in joints})
    out = ['<?xml version="1.0"?>', '<robot name="test">']
    for lk in links:
        out.append(f'<link name="{lk}">')
        for kind, dims, xyz, rpy in collisions.get(lk, []):
            if kind == "box":
                g = f'<box size="{_v(dims)}"/>'
            elif kind == "cylinder":
                g = f'<cylinder radius="{dims[0]}" length="{dims[1]}"/>'
            elif kind == "sphere":
                g = f'<sphere radius="{dims[0]}"/>'
            else:
                g = f'<mesh filename="{dims[0]}"/>'
            out.append(f'<collision><origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/><geometry>{g}</geometry></collision>')
        out.append("</link>")
    for name, typ, parent, child, xyz, rpy, axis in joints:
        body = f'<parent link="{parent}"/><child link="{child}"/><origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>'
        if axis is not None:
            body += f'<axis xyz="{_v(axis)}"/>'
        if name in LIMITS:
            body += f'<limit lower="{LIMITS[name][0]}" upper="{LIMITS[name][1]}" effort="1" velocity="1"/>'
        out.append(f'<joint name="{name}" type="{typ}">{body}</joint>')
    out.append(extra + "</robot>")
    return "\n".join(out)


def mesh_for_test() -> trimesh.Trimesh:
    """A closed, non-convex mesh: an elongated torus-like ring, slightly bent."""
    m = trimesh.creation.annulus(r_min=0.02, r_max=0.045, height=0.22, sections=24)
    V = m.vertices.copy()
    V[:, 0] += 0.3 * V[:, 2] ** 2  # bend
    return trimesh.Trimesh(V, m.faces, process=False)


@pytest.fixture(scope="module")
def mesh_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("meshes")
    (root / "meshes").mkdir()
    mesh_for_test().export(root / "meshes" / "link3.stl")
    return root


@pytest.fixture(scope="module")
def robot(mesh_dir):
    srdf = '<robot name="test"><disable_collisions link1="l1" link2="l4" reason="Never"/></robot>'
    return urdf_robot(
        make_urdf(), "base", "tip", task="position", tool=TOOL, allowed_collisions=[("base", "l3")], srdf=srdf, mesh_dir=str(mesh_dir)
    )


# ------------------------------------------------------------------------ independent kinematics
def homog(xyz, rpy) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()  # extrinsic x, y, z = Rz(y) Ry(p) Rx(r)
    T[:3, 3] = xyz
    return T


def rot(axis, q) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(a * q).as_matrix()
    return T


def link_frames(theta: np.ndarray, finger: float = 0.0) -> dict[str, np.ndarray]:
    """World transform of every link of the test robot at joint angles theta (4,) and finger slide."""
    F = {"base": np.eye(4)}
    i = 0
    for _, typ, parent, child, xyz, rpy, axis in JOINTS:
        T = F[parent] @ homog(xyz, rpy)
        if typ in ("revolute", "continuous"):
            T = T @ rot(axis, theta[i])
            i += 1
        elif typ == "prismatic":
            a = np.asarray(axis, float) / np.linalg.norm(axis)
            S = np.eye(4)
            S[:3, 3] = finger * a
            T = T @ S
        F[child] = T
    return F


def random_thetas(robot, K: int, rng) -> np.ndarray:
    return rng.uniform(robot.lower, robot.upper, size=(K, robot.n))


def test_fk_matches_transform_product(robot):
    rng = np.random.default_rng(1)
    th = random_thetas(robot, 100, rng)
    tv = kinematics(robot).task_vector(th)
    P = robot.joint_points(th)
    for k in range(len(th)):
        F = link_frames(th[k])
        tool = F["tip"] @ np.array([*TOOL, 1.0])
        np.testing.assert_allclose(tv[k], tool[:3], atol=1e-12)
        np.testing.assert_allclose(P[k, -1], tool[:3], atol=1e-12)
        # polyline vertices 1.. are the joint origins, in chain order
        origins = [(F[p] @ homog(xyz, rpy))[:3, 3] for _, _, p, _, xyz, rpy, _ in JOINTS[:6]]
        np.testing.assert_allclose(P[k, 1:-1], np.array(origins), atol=1e-12)


def test_jacobian_matches_finite_differences(robot):
    rng = np.random.default_rng(2)
    kin = kinematics(robot)
    th = random_thetas(robot, 20, rng)
    J = kin.jacobians(th)
    h = 1e-6
    for k in range(len(th)):
        fd = np.stack([(kin.task_vector(th[k] + h * e)[0] - kin.task_vector(th[k] - h * e)[0]) / (2 * h) for e in np.eye(robot.n)], axis=1)
        np.testing.assert_allclose(J[k], fd, atol=1e-8)


def test_limits_axes_and_description(robot, mesh_dir):
    assert robot.n == 4 and robot.joint_names == ("j1", "j2", "j3", "j4")
    np.testing.assert_array_equal(robot.continuous, [False, False, True, False])
    np.testing.assert_allclose(robot.lower[[0, 1, 3]], [-2.5, -2.0, -2.2])
    np.testing.assert_allclose(robot.upper[[0, 1, 3]], [2.5, 2.0, 1.9])
    d = robot.describe()
    assert d["type"] == "urdf" and d["base_link"] == "base" and d["tip_link"] == "tip"
    srdf = '<robot name="test"><disable_collisions link1="l4" link2="l1"/></robot>'
    same = urdf_robot(make_urdf(), "base", "tip", tool=TOOL, allowed_collisions=[("l3", "base")], srdf=srdf, mesh_dir=str(mesh_dir))
    assert robot == same and hash(robot) == hash(same)
    assert robot != urdf_robot(
        make_urdf(), "base", "tip", tool=(0.0, 0.0, 0.06), allowed_collisions=[("l3", "base")], srdf=srdf, mesh_dir=str(mesh_dir)
    )
    assert robot != urdf_robot(make_urdf(), "base", "tip", tool=TOOL, srdf=srdf, mesh_dir=str(mesh_dir))


# ------------------------------------------------------------------------ covering by elements
def seg_dist(P: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points P (N, 3) to segment [a, b] (clamped projection)."""
    d = b - a
    dd = float(d @ d)
    t = np.zeros(len(P)) if dd == 0 else np.clip((P - a) @ d / dd, 0, 1)
    return np.linalg.norm(P - a - t[:, None] * d, axis=1)


def inside_union(P: np.ndarray, segs: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Per point: min over elements of (distance to core - radius) (<= 0: inside)."""
    return np.min([seg_dist(P, s[0], s[1]) - r for s, r in zip(segs, radii)], axis=0)


def unit_vectors(N: int, rng) -> np.ndarray:
    u = rng.normal(size=(N, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def surface_samples(kind: str, dims, rng, N: int = 4000) -> np.ndarray:
    """Dense samples of a primitive's surface in its own frame."""
    if kind == "sphere":
        return dims[0] * unit_vectors(N, rng)
    if kind == "box":
        h = np.asarray(dims, float) / 2
        P = rng.uniform(-h, h, size=(N, 3))
        face = rng.integers(0, 3, N)
        P[np.arange(N), face] = np.where(rng.random(N) < 0.5, -1, 1) * h[face]
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
        return np.concatenate([P, corners])
    if kind == "cylinder":
        r, L = dims
        phi = rng.uniform(0, 2 * math.pi, N)
        z = rng.uniform(-L / 2, L / 2, N)
        rho = np.where(rng.random(N) < 0.5, r, r * np.sqrt(rng.random(N)))  # side, or a cap disc
        z = np.where(rho < r, np.where(rng.random(N) < 0.5, -L / 2, L / 2), z)
        rim = np.stack([r * np.cos(phi), r * np.sin(phi), np.where(rng.random(N) < 0.5, -L / 2, L / 2)], 1)
        return np.concatenate([np.stack([rho * np.cos(phi), rho * np.sin(phi), z], 1), rim])
    if kind == "capsule":
        r, L = dims
        u = unit_vectors(N, rng)
        z = np.where(u[:, 2] > 0, L / 2, -L / 2) * (rng.random(N) < 0.5)
        side = rng.random(N) < 0.5
        phi = rng.uniform(0, 2 * math.pi, N)
        zs = rng.uniform(-L / 2, L / 2, N)
        P = np.where(
            side[:, None], np.stack([r * np.cos(phi), r * np.sin(phi), zs], 1), r * u + np.stack([0 * z, 0 * z, np.sign(u[:, 2]) * L / 2], 1)
        )
        return P
    raise AssertionError(kind)


def apply(T: np.ndarray, P: np.ndarray) -> np.ndarray:
    return P @ T[:3, :3].T + T[:3, 3]


@pytest.mark.parametrize(
    "kind,dims",
    [
        ("sphere", (0.3,)),
        ("box", (0.5, 0.2, 0.9)),
        ("box", (0.1, 0.1, 0.1)),
        ("cylinder", (0.2, 0.7)),
        ("cylinder", (0.4, 0.05)),
        ("capsule", (0.15, 0.6)),
    ],
)
def test_primitive_covering_at_random_origins(kind, dims):
    rng = np.random.default_rng(3)
    fit = {
        "sphere": lambda T: cf.sphere(T, *dims),
        "box": lambda T: cf.box(T, np.array(dims)),
        "cylinder": lambda T: cf.cylinder(T, *dims),
        "capsule": lambda T: cf.capsule(T, *dims),
    }[kind]
    for _ in range(10):
        T = homog(rng.uniform(-1, 1, 3), rng.uniform(-math.pi, math.pi, 3))
        p0, p1, r = fit(T)
        P = apply(T, surface_samples(kind, dims, rng))
        assert np.max(seg_dist(P, p0, p1) - r) <= 1e-12
        if kind in ("sphere", "capsule"):  # exact: samples lie on the element's surface
            assert np.max(np.abs(seg_dist(P, p0, p1) - r)) <= 1e-12


def test_mesh_covering_vertices_surface_and_solid():
    rng = np.random.default_rng(4)
    m = mesh_for_test()
    V = m.vertices
    tri = V[m.faces]
    w = rng.dirichlet(np.ones(3), size=len(tri) * 20)
    idx = np.repeat(np.arange(len(tri)), 20)
    S = np.einsum("ni,nij->nj", w, tri[idx])  # dense samples of the surface
    for slabs in (1, 3, 6):
        els = cf.mesh_capsules(V, m.faces, slabs)
        segs = np.array([[e[0], e[1]] for e in els])
        radii = np.array([e[2] for e in els])
        assert np.max(inside_union(V, segs, radii)) <= 1e-12
        assert np.max(inside_union(S, segs, radii)) <= 1e-12
        if slabs == 1:  # one capsule contains the convex hull: random convex combinations of vertices
            C = rng.dirichlet(np.ones(len(V)) * 0.05, size=2000) @ V
            assert np.max(inside_union(C, segs, radii)) <= 1e-12
    # points of the closed mesh's solid: the 24-gon ring between radii 0.02 and 0.045 * cos(pi / 24),
    # |z| <= 0.11, shifted by 0.3 * 0.11^2 in x (the "bend" moves both vertex rings alike)
    r = np.sqrt(rng.uniform(0.0201**2, 0.0446**2, 3000))
    phi = rng.uniform(0, 2 * math.pi, 3000)
    z = rng.uniform(-0.11, 0.11, 3000)
    X = np.stack([r * np.cos(phi) + 0.3 * 0.11**2, r * np.sin(phi), z], 1)
    for slabs in (1, 3, 6):
        els = cf.mesh_capsules(V, m.faces, slabs)
        segs = np.array([[e[0], e[1]] for e in els])
        assert np.max(inside_union(X, segs, np.array([e[2] for e in els]))) <= 1e-12


def test_sweep_covers_every_translation():
    rng = np.random.default_rng(5)
    for _ in range(20):
        el = (rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), float(rng.uniform(0, 0.3)))
        if rng.random() < 0.3:
            el = (el[0], el[0].copy(), el[2])
        a = unit_vectors(1, rng)[0]
        lo, hi = sorted(rng.uniform(-2, 2, 2))
        p0, p1, r = cf.sweep_translation(el, a, lo, hi)
        u = rng.uniform(lo, hi, 500)
        s = rng.random(500)
        X = el[0] + s[:, None] * (el[1] - el[0]) + el[2] * unit_vectors(500, rng) + u[:, None] * a
        assert np.max(seg_dist(X, p0, p1) - r) <= 1e-12
        c, _, R = cf.sweep_rotation(el)
        Rm = Rotation.from_rotvec(unit_vectors(500, rng) * rng.uniform(-4, 4, (500, 1))).as_matrix()
        Y = np.einsum("nij,nj->ni", Rm, X - u[:, None] * a)
        assert np.max(np.linalg.norm(Y - c, axis=1) - R) <= 1e-12


def world_samples(theta: np.ndarray, rng, finger: float = 0.0) -> dict[str, np.ndarray]:
    """Per link: dense surface samples of its collision primitives in world coordinates (test FK)."""
    F = link_frames(theta, finger)
    out = {}
    m = mesh_for_test()
    for link, items in COLLISIONS.items():
        pts = []
        for kind, dims, xyz, rpy in items:
            T = F[link] @ homog(xyz, rpy)
            if kind == "mesh":
                tri = m.vertices[m.faces]
                w = rng.dirichlet(np.ones(3), size=len(tri) * 3)
                P = np.einsum("ni,nij->nj", w, tri[np.repeat(np.arange(len(tri)), 3)])
                P = np.concatenate([P, m.vertices])
            else:
                P = surface_samples(kind, dims, rng, 1500)
            pts.append(apply(T, P))
        out[link] = np.concatenate(pts)
    return out


def test_urdf_model_contains_the_geometry(robot):
    rng = np.random.default_rng(6)
    mdl = robot.collision_model()
    links = np.array(mdl.link)
    for theta in random_thetas(robot, 15, rng):
        segs = robot.collision_segments(theta[None])[0]
        for finger in (0.0, 0.013, 0.03):
            for link, P in world_samples(theta, rng, finger).items():
                sel = links == link
                assert sel.any(), link
                assert np.max(inside_union(P, segs[sel], mdl.radius[sel])) <= 1e-12, link
        # each element lies in one polyline capsule of segment_radii (today's planner checks those)
        P = robot.joint_points(theta[None])[0]
        rad = robot.segment_radii()
        for (e0, e1), r in zip(segs, mdl.radius):
            need = min(max(seg_dist(e0[None], P[s], P[s + 1])[0], seg_dist(e1[None], P[s], P[s + 1])[0]) + r - rad[s] for s in range(len(rad)))
            assert need <= 1e-12


@pytest.mark.slow
def test_lever_arms_bound_motion(robot):
    rng = np.random.default_rng(7)
    lever = robot.lever_arms()
    ends, radii, body = robot.element_ends, robot.element_radius, robot.element_body
    # dense samples of each element's surface, in its body frame
    E = len(radii)
    s = rng.random((E, 200))
    local = (
        ends[:, None, 0]
        + s[..., None] * (ends[:, None, 1] - ends[:, None, 0])
        + radii[:, None, None] * unit_vectors(E * 200, rng).reshape(E, 200, 3)
    )
    for _ in range(30):
        th = random_thetas(robot, 1, rng)[0]
        dth = rng.normal(size=robot.n) * rng.choice([1e-3, 1e-2, 0.2])
        bound = float(np.sum(lever * np.abs(dth)))
        A, B = robot.body_frames(th[None])[0], robot.body_frames((th + dth)[None])[0]
        xa = np.einsum("eij,epj->epi", A[body, :3, :3], local) + A[body, None, :3, 3]
        xb = np.einsum("eij,epj->epi", B[body, :3, :3], local) + B[body, None, :3, 3]
        assert np.max(np.linalg.norm(xb - xa, axis=2)) <= bound * (1 + 1e-12)
        # the geometry itself, moved by the test's FK (the finger at any slide)
        f = float(rng.uniform(0, 0.03))
        Pa = world_samples(th, np.random.default_rng(11), f)  # same seed: the same body-fixed samples
        Pb = world_samples(th + dth, np.random.default_rng(11), f)
        for link in Pa:
            assert np.max(np.linalg.norm(Pb[link] - Pa[link], axis=1)) <= bound * (1 + 1e-12), link
    # the reach bounds every point of the model
    for th in random_thetas(robot, 20, rng):
        for P in world_samples(th, rng, 0.03).values():
            assert np.max(np.linalg.norm(P, axis=1)) <= robot.reach


@pytest.mark.slow
def test_lever_arms_bound_rates_and_are_not_vacuous(robot):
    """|dx/dtheta_i| = dist(x, axis_i) <= lever_i for every sampled point distal to joint i (test FK);
    and lever_i is within 30 % of the largest |x - o_i| seen (the quantity it bounds along the chain)."""
    rng = np.random.default_rng(10)
    lever = robot.lever_arms()
    moving = [j for j in JOINTS if j[1] in ("revolute", "continuous")]
    rate, far = np.zeros(robot.n), np.zeros(robot.n)
    for th in random_thetas(robot, 100, rng):
        S = world_samples(th, rng, float(rng.uniform(0, 0.03)))
        F = link_frames(th)
        for i, (_, _, parent, _, xyz, rpy, axis) in enumerate(moving):
            Tj = F[parent] @ homog(xyz, rpy)
            o, a = Tj[:3, 3], Tj[:3, :3] @ (np.asarray(axis, float) / np.linalg.norm(axis))
            v = np.concatenate([S[link] for link in S if BODY[link] >= i + 1]) - o
            rate[i] = max(rate[i], float(np.max(np.linalg.norm(v - np.outer(v @ a, a), axis=1))))
            far[i] = max(far[i], float(np.max(np.linalg.norm(v, axis=1))))
    assert np.all(rate <= lever)
    assert np.all(lever <= 1.3 * far)


# ------------------------------------------------------------------------ self-collision pairs
def segseg(p0, p1, q0, q1) -> float:
    """Exact distance of two segments: the interior stationary point if inside [0, 1]^2, else the
    smallest point-segment distance of the four ends (the minimum of a convex quadratic on a square)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, b, c, f = d1 @ d1, d2 @ d2, d1 @ d2, d1 @ r, d2 @ r
    cands = [
        seg_dist(p0[None], q0, q1)[0],
        seg_dist(p1[None], q0, q1)[0],
        seg_dist(q0[None], p0, p1)[0],
        seg_dist(q1[None], p0, p1)[0],
    ]
    den = a * e - b * b
    if den > 1e-14:
        s, t = (b * f - c * e) / den, (a * f - b * c) / den
        if 0 <= s <= 1 and 0 <= t <= 1:
            cands.append(float(np.linalg.norm(p0 + s * d1 - q0 - t * d2)))
    return float(min(cands))


def self_distance(robot, theta) -> float:
    S = robot.collision_segments(np.asarray(theta, float)[None])[0]
    m = robot.collision_model()
    return min(segseg(*S[i], *S[j]) - m.radius[i] - m.radius[j] for i, j in m.pairs)


def test_pairs_exclude_neighbours_and_allowed(robot):
    m = robot.collision_model()
    names = {frozenset((m.link[i], m.link[j])) for i, j in m.pairs}
    assert all(i < j for i, j in m.pairs)
    for i, j in m.pairs:
        assert abs(BODY[m.link[i]] - BODY[m.link[j]]) > 1
    assert frozenset(("base", "l3")) not in names  # allowed_collisions
    assert frozenset(("l1", "l4")) not in names  # SRDF
    expected = {frozenset((a, b)) for a in COLLISIONS for b in COLLISIONS if abs(BODY[a] - BODY[b]) > 1} - {
        frozenset(("base", "l3")),
        frozenset(("l1", "l4")),
    }
    assert names == expected


FOLD_JOINTS = [(f"q{k}", "continuous", f"s{k}", f"s{k + 1}", (0, 0, 0.0 if k == 0 else 0.3), (0, 0, 0), (0, 1, 0)) for k in range(4)] + [
    ("qt", "fixed", "s4", "stip", (0, 0, 0.3), (0, 0, 0), None)
]
FOLD_COLL = {f"s{k}": [("cylinder", (0.04, 0.3), (0, 0, 0.15), (0, 0, 0))] for k in range(1, 5)}


def test_folded_configuration_collides_straight_is_free():
    r = urdf_robot(make_urdf(FOLD_JOINTS, FOLD_COLL), "s0", "stip", task="position")
    assert len(r.collision_model().pairs) == 3  # (s1, s3), (s1, s4), (s2, s4)
    assert self_distance(r, [0, 0, 0, 0]) > 0.2
    assert self_distance(r, [0.3, 2.8, 2.8, 0.0]) < 0  # s3 folded back across s1
    assert self_distance(r, [0.0, 1.2, 0.0, 0.0]) > 0


# ------------------------------------------------------------------------ presets
def test_panda_urdf_equals_dh():
    u, d = preset("panda"), preset("panda-dh")
    assert u.kind == "urdf" and d.kind == "dh" and u.task == d.task == "pose"
    np.testing.assert_array_equal(u.lower, d.lower)
    np.testing.assert_array_equal(u.upper, d.upper)
    th = random_thetas(d, 200, np.random.default_rng(8))
    ku, kd = kinematics(u), kinematics(d)
    tu, td = ku.task_vector(th), kd.task_vector(th)
    np.testing.assert_allclose(tu[:, :3], td[:, :3], atol=1e-9)
    for a, b in zip(tu[:, 3:], td[:, 3:]):
        np.testing.assert_allclose(rotation_vector_to_matrix(a), rotation_vector_to_matrix(b), atol=1e-9)
    np.testing.assert_allclose(ku.jacobians(th), kd.jacobians(th), atol=1e-9)
    # SRDF pairs are excluded; the hand and fingers belong to link 7's body
    m = u.collision_model()
    names = {frozenset((m.link[i], m.link[j])) for i, j in m.pairs}
    assert frozenset(("panda_link0", "panda_link2")) not in names and frozenset(("panda_hand", "panda_link5")) not in names
    assert frozenset(("panda_link1", "panda_link5")) in names
    assert self_distance(u, [0, -0.785, 0, -2.356, 0, 1.571, 0.785]) > 0  # the SRDF's default pose


def test_xarm7_loads():
    r = preset("xarm7")
    assert r.kind == "urdf" and r.n == 7 and r.task == "pose"
    root = ET.parse(DATA_DIR / "xarm7" / "xarm7.urdf").getroot()
    lim = {j.get("name"): j.find("limit") for j in root.iter("joint") if j.get("type") == "revolute"}
    for k, name in enumerate(r.joint_names):
        assert name == f"joint{k + 1}"
        assert r.lower[k] == float(lim[name].get("lower")) and r.upper[k] == float(lim[name].get("upper"))
    th = random_thetas(r, 50, np.random.default_rng(9))
    assert np.all(np.isfinite(kinematics(r).task_vector(th))) and np.all(np.isfinite(kinematics(r).jacobians(th)))
    mesh = trimesh.load(DATA_DIR / "xarm7/meshes/xarm7/visual/link4.stl", force="mesh", process=False)
    F = link_frames_xarm(r, th[0])
    m = r.collision_model()
    sel = np.array(m.link) == "link4"
    segs = r.collision_segments(th[:1])[0]
    assert np.max(inside_union(apply(F, mesh.vertices), segs[sel], m.radius[sel])) <= 1e-12


def test_xarm7_mesh_cover_contains_every_mesh():
    """Each shipped xArm 7 mesh: its vertices and dense samples of its surface lie in the union
    of the 4 capsules that cover it (the per-slab choice of mesh_capsules)."""
    rng = np.random.default_rng(11)
    meshes = sorted((DATA_DIR / "xarm7/meshes/xarm7/visual").glob("*.stl"))
    assert len(meshes) == 8
    for path in meshes:
        m = trimesh.load(path, force="mesh", process=False)
        tri = m.vertices[m.faces]
        w = rng.dirichlet(np.ones(3), size=len(tri) * 4)
        S = np.einsum("ni,nij->nj", w, tri[np.repeat(np.arange(len(tri)), 4)])
        els = cf.mesh_capsules(m.vertices, m.faces, 4)
        segs, radii = np.array([[e[0], e[1]] for e in els]), np.array([e[2] for e in els])
        assert np.max(inside_union(np.concatenate([m.vertices, S]), segs, radii)) <= 1e-12, path.name


@pytest.mark.slow
def test_xarm7_cells_have_free_starts():
    """With the tighter mesh cover the xArm 7 has configurations clear of itself by more than a
    generated cell needs, so cells exist (with the axis-only slabs link2-link4 stayed within 6.5 mm)."""
    from ftplan.solver.geometry.work_cells import MIN_CLEARANCE, generate_cell
    from ftplan.solver.planning import Environment

    r = preset("xarm7")
    cell = generate_cell(r, "table", 0, goals=1)
    assert Environment(r, cell.scene).clearance(cell.start_configuration[None])[0] >= MIN_CLEARANCE


def link_frames_xarm(r, theta) -> np.ndarray:
    """World frame of xArm's link4 from the URDF's origins (read here with ElementTree)."""
    root = ET.parse(DATA_DIR / "xarm7" / "xarm7.urdf").getroot()
    T = np.eye(4)
    for k in range(4):
        j = next(j for j in root.iter("joint") if j.get("name") == f"joint{k + 1}" and j.get("type") == "revolute")
        o = j.find("origin")
        xyz = [float(v) for v in o.get("xyz").split()]
        rpy = [float(v) for v in o.get("rpy").split()]
        T = T @ homog(xyz, rpy) @ rot([float(v) for v in j.find("axis").get("xyz").split()], theta[k])
    return T


# ------------------------------------------------------------------------ bad input
def _err(match: str, *args, **kw) -> None:
    with pytest.raises(InvalidRobotError, match=match):
        urdf_robot(*args, **kw)


def test_bad_input(mesh_dir, tmp_path):
    text = make_urdf()
    md = str(mesh_dir)
    _err("not well-formed XML", '<robot name="x"><link name="a"></robot>', "a", "a")
    _err("DOCTYPE or ENTITY", '<!DOCTYPE r [<!ENTITY a "aaaa">]><robot name="x">&a;</robot>', "a", "b")
    _err("'nowhere' is not a link", text, "nowhere", "tip", mesh_dir=md)
    _err("not below base_link", text, "l3", "l1", mesh_dir=md)
    _err("no revolute or continuous joint", text, "l4", "tip", mesh_dir=md)
    _err("'jfinger' on the chain is prismatic", text, "base", "finger", mesh_dir=md)
    _err(
        "joint 'j2'.*non-finite",
        make_urdf([*JOINTS[:1], (*JOINTS[1][:4], (math.nan, 0, 0), JOINTS[1][5], JOINTS[1][6]), *JOINTS[2:]]),
        "base",
        "tip",
        mesh_dir=md,
    )
    _err("link3.stl.*cannot be read.*primitive", text, "base", "tip")
    _err("link3.stl.*cannot be read.*primitive", text, "base", "tip", mesh_dir=str(tmp_path))
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "link3.stl").write_bytes(b"solid x\nthis is not an stl\n")
    _err("link3.stl.*primitive", text, "base", "tip", mesh_dir=str(tmp_path))
    _err("2000000", text.replace("</robot>", "<!--" + "x" * 2_000_001 + "--></robot>"), "base", "tip", mesh_dir=md)
    many = "".join(f'<link name="x{k}"/>' for k in range(200))
    _err("at most 200", text.replace("</robot>", many + "</robot>"), "base", "tip", mesh_dir=md)
    long = [(f"f{k}", "fixed" if k % 8 else "revolute", f"c{k}", f"c{k + 1}", (0, 0, 0.1), (0, 0, 0), (0, 0, 1)) for k in range(33)]
    _err("33 joints; at most 32", make_urdf(long, {}), "c0", "c33")
    spheres = {**COLLISIONS, "l1": [("sphere", (0.01,), (0, 0, 0.001 * k), (0, 0, 0)) for k in range(2001)]}
    _err("at most 2000|more than 2000", make_urdf(JOINTS, spheres), "base", "tip", mesh_dir=md)
    _err(
        "mimics",
        make_urdf(JOINTS).replace('<joint name="j2" type="revolute">', '<joint name="j2" type="revolute"><mimic joint="j1"/>'),
        "base",
        "tip",
        mesh_dir=md,
    )
    capsule = '<link name="l1"><collision><geometry><capsule radius="0.1" length="0.2"/></geometry></collision>'
    _err("could not be read.*capsule", text.replace('<link name="l1">', capsule), "base", "tip", mesh_dir=md)
    _err("at most 12", make_urdf(long, {}).replace('"fixed"', '"continuous"'), "c0", "c20")
    _err("names links not in the URDF", text, "base", "tip", mesh_dir=md, allowed_collisions=[("base", "ghost")])
    _err("redundant", text, "base", "tip", task="pose", mesh_dir=md)
