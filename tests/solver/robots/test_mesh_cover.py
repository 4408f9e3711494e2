"""The tight mesh cover (``mesh_fit="split"``, :mod:`ftplan.solver.robots.mesh_cover`): it contains
the meshes (vertices, dense surface samples and, for closed meshes, interior samples) of synthetic
shapes and of every xArm 7 mesh; the xArm 7's named poses (its SRDF's group states) are free; and,
with python-fcl (skipped without it), the model is never more optimistic than the exact mesh
distances and accepts at least 99 % of random configurations clear of themselves by 5 mm."""

from __future__ import annotations

import numpy as np
import pytest

from ftplan.solver import preset, urdf_robot
from ftplan.solver.errors import InvalidRobotError
from ftplan.solver.geometry.self_distance import min_pair_clearance
from ftplan.solver.robots import mesh_cover as mc
from ftplan.solver.robots.collision_fit import point_segment_distance
from ftplan.solver.robots.presets import DATA_DIR
from ftplan.solver.robots.urdf import collision_meshes
from ftplan.solver.robots.urdf_parse import group_states

trimesh = pytest.importorskip("trimesh")

XARM = DATA_DIR / "xarm7"


def outside(X: np.ndarray, els) -> np.ndarray:
    """How far each point lies outside the union of the capsules (<= 0: inside)."""
    return np.min([point_segment_distance(X, p0, p1) - r for p0, p1, r in els], axis=0)


def surface_samples(V: np.ndarray, F: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """``k`` points uniform on the triangles by area (and every triangle's centroid and edge midpoints)."""
    T = V[F]
    A = 0.5 * np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
    mids = np.concatenate([T.mean(axis=1), 0.5 * (T + np.roll(T, -1, axis=1)).reshape(-1, 3)])
    if not A.sum() > 0:
        return mids
    idx = rng.choice(len(T), k, p=A / A.sum())
    w = rng.dirichlet(np.ones(3), k)
    return np.concatenate([np.einsum("ni,nij->nj", w, T[idx]), mids])


def shapes():
    """Closed test meshes: a box, a cylinder, an L of two boxes, a ring (annulus: a hole through it),
    a torus (a bent tube), two disjoint spheres, a thin plate."""
    up = trimesh.transformations.translation_matrix([0.12, 0, 0.155])
    L = trimesh.util.concatenate([trimesh.creation.box([0.3, 0.06, 0.06]), trimesh.creation.box([0.06, 0.06, 0.25], transform=up)])
    two = trimesh.util.concatenate([trimesh.creation.icosphere(2, 0.04), trimesh.creation.icosphere(2, 0.02).apply_translation([0.2, 0.05, 0])])
    return {
        "box": trimesh.creation.box([0.2, 0.1, 0.05]),
        "cylinder": trimesh.creation.cylinder(0.05, 0.12, sections=24),
        "L": L,
        "ring": trimesh.creation.annulus(0.03, 0.07, 0.04, sections=24),
        "two spheres": two,
        "torus": trimesh.creation.torus(0.08, 0.02, major_sections=24, minor_sections=12),
        "plate": trimesh.creation.box([0.2, 0.15, 0.004]),
    }


@pytest.mark.slow
@pytest.mark.parametrize("name", list(shapes()))
def test_cover_contains_surface_and_solid(name):
    m = shapes()[name]
    rng = np.random.default_rng(3)
    V, F = np.asarray(m.vertices), np.asarray(m.faces)
    for k in (1, 2, 5, 8):
        els = mc.mesh_cover(V, F, k)
        assert 1 <= len(els) <= k
        assert np.max(outside(V, els)) <= 1e-9, (name, k)
        assert np.max(outside(surface_samples(V, F, 3000, rng), els)) <= 1e-9, (name, k)
        if m.is_watertight:  # the solid: uniform interior samples (rejection against the mesh)
            inner = trimesh.sample.volume_mesh(m, 4000)
            assert len(inner) > 100
            assert np.max(outside(inner, els)) <= 1e-9, (name, k)


@pytest.mark.slow
def test_cover_of_open_and_degenerate_meshes():
    rng = np.random.default_rng(4)
    half = trimesh.creation.icosphere(2, 0.05)
    keep = half.triangles_center[:, 2] > 0  # an open bowl
    V, F = np.asarray(half.vertices), np.asarray(half.faces)[keep]
    els = mc.mesh_cover(V, F, 6)
    assert np.max(outside(surface_samples(V, F, 3000, rng), els)) <= 1e-9
    # one triangle; a flat fan; repeated vertices; a triangle with two equal corners
    tri = np.array([[0.0, 0, 0], [0.1, 0, 0], [0, 0.05, 0]])
    for V, F in [(tri, np.array([[0, 1, 2]])),
                 (np.array([[0.0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]]), np.array([[0, 1, 2], [0, 2, 3]])),
                 (np.concatenate([tri, tri]), np.array([[0, 1, 2], [3, 4, 5]])),
                 (np.array([[0.0, 0, 0], [0.0, 0, 0], [0.1, 0, 0]]), np.array([[0, 1, 2]]))]:
        els = mc.mesh_cover(V, F, 4)
        assert np.max(outside(np.concatenate([V, surface_samples(V, F, 200, rng)]), els)) <= 1e-9


def test_clip_triangles_partitions_each_triangle():
    rng = np.random.default_rng(5)
    T = rng.normal(size=(300, 3, 3))
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    a, b = mc.clip_triangles(T, n, 0.1), mc.clip_triangles(T, -n, -0.1)
    area = lambda X: 0.5 * np.linalg.norm(np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]), axis=1).sum()  # noqa: E731
    assert area(a) + area(b) == pytest.approx(area(T), rel=1e-12)
    assert np.all(a.reshape(-1, 3) @ n <= 0.1 + 1e-12) and np.all(b.reshape(-1, 3) @ n >= 0.1 - 1e-12)


def test_winding_numbers_and_enclosing_circle():
    m = trimesh.creation.icosphere(3, 1.0)
    w = mc.winding_numbers(np.array([[0, 0, 0], [0.5, 0.2, 0.1], [2, 0, 0], [0, 0, -1.5]]), np.asarray(m.triangles))
    np.testing.assert_allclose(w, [1, 1, 0, 0], atol=1e-9)
    rng = np.random.default_rng(6)
    for _ in range(100):
        Y = rng.normal(size=(int(rng.integers(1, 60)), 2))
        c, r = mc.enclosing_circle(Y)
        assert np.max(np.linalg.norm(Y - c, axis=1)) <= r * (1 + 1e-12)
        # no smaller circle: every circle of the points' pairs and triples that holds them all is at least as large
        k = len(Y)
        if k >= 2:
            d = np.linalg.norm(Y[:, None] - Y[None], axis=2)
            assert r >= d.max() / 2 - 1e-12


@pytest.mark.slow
def test_shipped_covers_are_the_current_fit():
    """The preset's mesh_covers.json holds the current version's cover of every xArm 7 mesh (digests
    of the meshes as read), and one of them (the smallest) equals a fit made now."""
    import json

    from ftplan.solver.robots.presets import XARM7_COVERS
    from ftplan.solver.robots.urdf_parse import mesh_digest, mesh_geometry, read_urdf

    doc = json.loads((XARM / XARM7_COVERS).read_text())
    assert doc["method"] == "split" and doc["version"] == mc.COVER_VERSION and doc["elements"] == 8
    shipped = {e["digest"]: e["capsules"] for e in doc["covers"]}
    robot = read_urdf((XARM / "xarm7.urdf").read_text())
    meshes = [mesh_geometry(c.geometry.mesh.filename, c.geometry.mesh.scale, str(XARM)) for lk in robot.links for c in lk.collisions]
    assert len(meshes) == 8 and all(mesh_digest(V, F) in shipped for V, F in meshes)
    V, F = min(meshes, key=lambda m: len(m[1]))
    now = mc.mesh_cover(V, F, doc["elements"])
    np.testing.assert_array_equal(np.array([[*p0, *p1, r] for p0, p1, r in now]), np.array(shipped[mesh_digest(V, F)]))


def test_unknown_mesh_fit_is_refused():
    urdf = (XARM / "xarm7.urdf").read_text()
    with pytest.raises(InvalidRobotError, match="mesh_fit"):
        urdf_robot(urdf, "link_base", "link_eef", mesh_dir=str(XARM), mesh_fit="hull")
    with pytest.raises(InvalidRobotError, match="mesh_elements"):
        urdf_robot(urdf, "link_base", "link_eef", mesh_dir=str(XARM), mesh_elements=0)


# ------------------------------------------------------------------------ the xArm 7 preset
@pytest.fixture(scope="module")
def xarm():
    return preset("xarm7")


@pytest.fixture(scope="module")
def xarm_meshes():
    return collision_meshes((XARM / "xarm7.urdf").read_text(), "link_base", "link_eef", str(XARM))


def test_xarm7_cover_contains_every_mesh(xarm, xarm_meshes):
    """Every vertex and 2,000 surface samples of every collision mesh of the xArm 7 lie in the union
    of its link's elements (in the link's frame: each xArm link is its own body), and interior samples
    of the closed ones."""
    rng = np.random.default_rng(7)
    assert len(xarm_meshes) == 8
    for link, body, V, F in xarm_meshes:
        sel = np.array(xarm.element_link) == link
        assert sel.any() and set(xarm.element_body[sel]) == {body}
        els = [(e[0], e[1], r) for e, r in zip(xarm.element_ends[sel], xarm.element_radius[sel])]
        assert np.max(outside(V, els)) <= 1e-9, link
        assert np.max(outside(surface_samples(V, F, 2000, rng), els)) <= 1e-9, link
        solid = trimesh.Trimesh(V, F)  # vertices merged
        if solid.is_watertight:  # and the solid (7 of the 8 meshes are closed)
            assert np.max(outside(trimesh.sample.volume_mesh(solid, 3000), els)) <= 1e-9, link


def test_xarm7_named_poses_are_free(xarm):
    """The SRDF's group states (home, hold-up) are free in the model."""
    states = group_states((XARM / "xarm7.srdf").read_text())
    assert {"home", "hold-up"} <= set(states)
    m = xarm.collision_model()
    for name, values in states.items():
        q = np.array([[values.get(j, 0.0) for j in xarm.joint_names]])
        assert min_pair_clearance(xarm.collision_segments(q), m.pairs, np.asarray(m.radius))[0] > 0, name


def exact_and_model(robot, meshes, k: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """(exact, model) self-clearances of ``k`` seeded random configurations: python-fcl's distance of
    the BVH models of every link pair the model checks (smallest), and the capsule model's."""
    fcl = pytest.importorskip("fcl")
    objects: dict[str, list] = {}
    for link, body, V, F in meshes:
        bvh = fcl.BVHModel()
        bvh.beginModel(len(V), len(F))
        bvh.addSubModel(V, F.astype(np.int64))
        bvh.endModel()
        centre = V.mean(axis=0)  # a ball around the mesh: its centre and the farthest vertex
        ball = float(np.linalg.norm(V - centre, axis=1).max())
        objects.setdefault(link, []).append((body, fcl.CollisionObject(bvh, fcl.Transform()), centre, ball))
    el = robot.element_link
    pairs = sorted({tuple(sorted((el[i], el[j]))) for i, j in robot.element_pairs})
    mesh_pairs = [(oa, ob) for a, b in pairs for oa in objects[a] for ob in objects[b]]
    lo = np.where(robot.continuous, -np.pi, robot.lower)
    hi = np.where(robot.continuous, np.pi, robot.upper)
    Q = np.random.default_rng(0).uniform(lo, hi, (k, robot.n))
    m = robot.collision_model()
    model = min_pair_clearance(robot.collision_segments(Q), m.pairs, np.asarray(m.radius))
    exact = np.empty(len(Q))
    for i, q in enumerate(Q):
        T = robot.body_frames(q[None])[0]
        for objs in objects.values():
            for body, o, _, _ in objs:
                o.setTransform(fcl.Transform(T[body, :3, :3], T[body, :3, 3]))
        # the pairs in the order of their balls' gaps, a lower bound of their distance: once that
        # bound reaches the smallest exact distance so far, no later pair can be nearer
        gaps = [float(np.linalg.norm(T[ba][:3, :3] @ ca + T[ba][:3, 3] - T[bb][:3, :3] @ cb - T[bb][:3, 3])) - ra - rb
                for (ba, _, ca, ra), (bb, _, cb, rb) in mesh_pairs]
        best = np.inf
        for g, ((_, oa, _, _), (_, ob, _, _)) in sorted(zip(gaps, mesh_pairs), key=lambda t: t[0]):
            if g >= best:
                break
            best = min(best, fcl.distance(oa, ob, fcl.DistanceRequest(), fcl.DistanceResult()))
        exact[i] = best
    return exact, model


@pytest.mark.slow
def test_xarm7_agrees_with_exact_mesh_distances(xarm, xarm_meshes):
    """On seeded random configurations: model clearance <= exact mesh clearance (python-fcl) for every
    one, and the model accepts at least 99 % of those clear by 5 mm or more."""
    exact, model = exact_and_model(xarm, xarm_meshes)
    assert np.all(model <= exact + 1e-9)
    clear = exact >= 0.005
    assert clear.sum() > 1500
    assert np.mean(model[clear] > 0) >= 0.99


@pytest.mark.slow
@pytest.mark.parametrize("chain", ["ARM7", "ARM6"])
def test_mesh_arms_agree_with_exact_mesh_distances(chain):
    """The same for the mesh arms of tests/service/api/test_mesh_arms.py (cylinders, no SRDF), covered with
    ``mesh_fit="split"``; with the default slabs, never optimistic either."""
    import base64

    import mesh_arms as arms

    text, meshes = arms.arm_urdf(getattr(arms, chain))
    files = {k: base64.b64decode(v) for k, v in meshes.items()}
    tip = f"l{len(getattr(arms, chain))}"
    mesh_list = collision_meshes(text, "base", tip, meshes=files)
    for fit in ("split", "slabs"):
        robot = urdf_robot(text, "base", tip, meshes=files, mesh_fit=fit)
        exact, model = exact_and_model(robot, mesh_list)
        assert np.all(model <= exact + 1e-9), fit
        if fit == "split":
            clear = exact >= 0.005
            assert clear.sum() > 1500
            assert np.mean(model[clear] > 0) >= 0.99
