"""Tests of solver.geometry against independent computations.

The reference computations here (dense sampling, a candidate-based point-to-segment
distance, loop-based forward kinematics, a spatial arm written from rotation
matrices) are written independently of the module under test.
"""
from __future__ import annotations

import os
import shutil
import time
import tracemalloc

import numpy as np
import pytest

from ftplan.solver.errors import InvalidShapeError
from ftplan.solver.geometry.arm import (
    MotionCheck,
    Obstacles,
    _clearance_chunked,
    clearance,
    in_collision,
    motion_bound,
    path_free,
    planar_joint_points,
    planar_lever_arms,
    segments_free,
)

LINKS3 = np.array([100.0, 100.0, 100.0])
LEVER3 = planar_lever_arms(LINKS3)


def fk3(th):
    return planar_joint_points(LINKS3, th)


# ----------------------------------------------------------------------------- references
def ref_clearance(points, centers, radii, rho=None):
    """Brute-force numpy clearance, fully broadcast (no chunking).

    Distance from center c to segment [a, b] as the minimum over candidates: the two
    endpoints, and the foot of the perpendicular when it falls strictly inside.
    """
    points = np.asarray(points, float)
    K, n_pts, d = points.shape
    L = n_pts - 1
    if len(radii) == 0:
        return np.full(K, np.inf)
    rho = np.zeros(L) if rho is None else np.broadcast_to(np.asarray(rho, float), (L,))
    a = points[:, :-1, None, :]
    b = points[:, 1:, None, :]
    c = centers[None, None, :, :]
    da = np.linalg.norm(c - a, axis=-1)
    db = np.linalg.norm(c - b, axis=-1)
    ab = b - a
    len2 = np.sum(ab**2, axis=-1)
    safe = np.where(len2 > 0, len2, 1.0)
    u = np.sum((c - a) * ab, axis=-1) / safe
    inside = (len2 > 0) & (u > 0) & (u < 1)
    foot = a + u[..., None] * ab
    dfoot = np.where(inside, np.linalg.norm(c - foot, axis=-1), np.inf)
    dist = np.minimum(np.minimum(da, db), dfoot)  # (K, L, P)
    val = dist - radii[None, None, :] - rho[None, :, None]
    return val.min(axis=(1, 2))


def ref_clearance_batched(points_fn, thetas, centers, radii, rho=None, batch=20000):
    out = np.empty(thetas.shape[0])
    for i in range(0, thetas.shape[0], batch):
        out[i : i + batch] = ref_clearance(points_fn(thetas[i : i + batch]), centers, radii, rho)
    return out


def sampled_segment_distance(a, b, c, n=20001):
    """min over n evenly spaced points of segment [a, b] of the distance to c.
    a, b: (M, d), c: (M, d) -> (M,)."""
    u = np.linspace(0.0, 1.0, n)
    pts = a[:, None, :] + u[None, :, None] * (b - a)[:, None, :]
    return np.linalg.norm(pts - c[:, None, :], axis=-1).min(axis=1)


def loop_planar_fk(lengths, theta):
    """Single configuration, complex numbers, Python loop."""
    z, phi, pts = 0j, 0.0, [0j]
    for l, th in zip(lengths, theta):
        phi += th
        z = z + l * np.exp(1j * phi)
        pts.append(z)
    return np.array([[p.real, p.imag] for p in pts])


def rot(axis, ang):
    """(K,) angles about fixed unit axis (3,) -> (K, 3, 3) rotation matrices (Rodrigues)."""
    kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    s, c = np.sin(ang)[:, None, None], np.cos(ang)[:, None, None]
    return np.eye(3)[None] + s * kx[None] + (1 - c) * (kx @ kx)[None]


def make_spatial_arm(rng, n):
    """Random spatial serial arm: joint i at p_i turns about local axis u_i; the link
    to p_{i+1} is the local vector v_i.  Returns (fk, lever_arms)."""
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    vecs = rng.normal(size=(n, 3)) * 40.0
    lever = np.cumsum(np.linalg.norm(vecs, axis=1)[::-1])[::-1]

    def fk(th):
        th = np.asarray(th, float)
        K = th.shape[0]
        R = np.broadcast_to(np.eye(3), (K, 3, 3))
        p = np.zeros((K, 3))
        pts = [p]
        for i in range(n):
            R = R @ rot(axes[i], th[:, i])
            p = p + R @ vecs[i]
            pts.append(p)
        return np.stack(pts, axis=1)

    return fk, lever


def dense_thetas(a, b, step=np.radians(0.01)):
    """Samples of the straight motion a -> b with inf-norm spacing <= step."""
    n = int(np.ceil(np.max(np.abs(b - a)) / step)) + 1
    t = np.linspace(0.0, 1.0, max(n, 2))
    return a[None, :] + t[:, None] * (b - a)[None, :]


def dense_min_clearance(fn, a, b, centers, radii, rho=None, step=np.radians(0.01)):
    return ref_clearance_batched(fn, dense_thetas(a, b, step), centers, radii, rho).min()


# ----------------------------------------------------------------------------- obstacles
def test_obstacles_basic():
    ob = Obstacles(np.array([[1.0, 2.0]]), np.array([3.0]))
    assert len(ob) == 1 and ob.dim == 2
    e = Obstacles.empty(3)
    assert len(e) == 0 and e.centers.shape == (0, 3) and e.radii.shape == (0,)
    with pytest.raises(InvalidShapeError) as err:
        Obstacles(np.zeros((2, 2)), np.zeros(3))
    assert err.value.argument == "radii" and err.value.expected == [2] and err.value.got == [3]
    assert err.value.data["argument"] == "radii" and err.value.code == "invalid-input"


# ----------------------------------------------------------------------------- clearance
@pytest.mark.slow
@pytest.mark.parametrize("d", [2, 3])
def test_point_segment_distance_vs_dense_sampling(d):
    rng = np.random.default_rng(10 + d)
    M = 400
    a = rng.uniform(-50, 50, (M, d))
    b = a + rng.uniform(-30, 30, (M, d))
    b[:20] = a[:20]  # degenerate (zero-length) segments
    c = rng.uniform(-60, 60, (M, d))
    c[20:40] = a[20:40] + rng.uniform(0, 1, (20, 1)) * (b[20:40] - a[20:40])  # on segment
    pts = np.stack([a, b], axis=1)  # (M, 2, d): one link per configuration
    got = np.array(
        [clearance(pts[i : i + 1], Obstacles(c[i : i + 1], np.zeros(1)))[0] for i in range(M)]
    )
    n = 20001
    samp = sampled_segment_distance(a, b, c, n)
    h = np.linalg.norm(b - a, axis=1) / (n - 1)
    assert np.all(got <= samp + 1e-9)  # sampling never beats the exact minimum
    assert np.all(samp - got <= h / 2 + 1e-9)  # nearest sample is within h/2
    assert np.allclose(got[20:40], 0.0, atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("d", [2, 3])
def test_clearance_multi_link_capsules_vs_dense(d):
    rng = np.random.default_rng(20 + d)
    K, L, P = 30, 4, 6
    pts = np.cumsum(rng.uniform(-40, 40, (K, L + 1, d)), axis=1)
    centers = rng.uniform(-100, 100, (P, d))
    radii = rng.uniform(0, 15, P)
    rho = rng.uniform(0, 5, L)
    ob = Obstacles(centers, radii)
    got = clearance(pts, ob, rho)
    # brute force: sample every link densely, subtract both radii
    n = 4001
    u = np.linspace(0, 1, n)
    a, b = pts[:, :-1], pts[:, 1:]
    s = a[:, :, None, :] + u[None, None, :, None] * (b - a)[:, :, None, :]  # (K, L, n, d)
    dist = np.linalg.norm(s[:, :, :, None, :] - centers[None, None, None], axis=-1).min(axis=2)
    brute = (dist - radii[None, None, :] - rho[:, None][None]).min(axis=(1, 2))
    h = np.linalg.norm(b - a, axis=-1).max() / (n - 1)
    assert np.all(got <= brute + 1e-9) and np.all(brute - got <= h / 2 + 1e-9)
    assert np.array_equal(in_collision(pts, ob, rho), got <= 0)
    # scalar link radius = same radius on all links
    assert np.allclose(clearance(pts, ob, 2.5), clearance(pts, ob, np.full(L, 2.5)))
    # capsules only make clearance smaller, by at most max rho
    bare = clearance(pts, ob)
    assert np.all(got <= bare + 1e-12) and np.all(bare - got <= rho.max() + 1e-9)


def test_capsule_contact_exact():
    # horizontal link from (0,0) to (10,0); obstacle radius 1 at (5, 3): distance 3
    pts = np.array([[[0.0, 0.0], [10.0, 0.0]]])
    ob = Obstacles(np.array([[5.0, 3.0]]), np.array([1.0]))
    assert clearance(pts, ob)[0] == pytest.approx(2.0)
    assert clearance(pts, ob, [1.5])[0] == pytest.approx(0.5)
    assert clearance(pts, ob, [2.0])[0] == pytest.approx(0.0)
    assert in_collision(pts, ob, [2.0])[0]
    assert not in_collision(pts, ob, [1.9])[0]
    # beyond the end: nearest point is the endpoint
    ob2 = Obstacles(np.array([[13.0, 4.0]]), np.array([1.0]))
    assert clearance(pts, ob2)[0] == pytest.approx(4.0)


def test_skip_first_link():
    pts = np.array([[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]])
    ob = Obstacles(np.array([[5.0, 0.0]]), np.array([1.0]))  # on link 0 only
    assert clearance(pts, ob)[0] < 0
    assert clearance(pts, ob, skip_first_link=True)[0] == pytest.approx(5.0 - 1.0)
    assert clearance(pts[:, :2], ob, skip_first_link=True)[0] == np.inf


def test_no_obstacles():
    rng = np.random.default_rng(3)
    for d in (2, 3):
        pts = rng.normal(size=(7, 4, d))
        c = clearance(pts, Obstacles.empty(d), np.ones(3))
        assert c.shape == (7,) and np.all(np.isinf(c)) and np.all(c > 0)
        assert not in_collision(pts, Obstacles.empty(d)).any()
    assert clearance(np.zeros((0, 4, 2)), Obstacles(np.zeros((1, 2)), np.ones(1))).shape == (0,)
    th = rng.uniform(-3, 3, (5, 3))
    r = segments_free(th, th + 0.5, fk3, LEVER3, Obstacles.empty(2))
    assert r.free.all() and not r.contact.any()


@pytest.mark.slow
@pytest.mark.parametrize("d", [2, 3])
def test_chunking_matches_unchunked_bruteforce(d, monkeypatch):
    monkeypatch.setenv("FTPLAN_NO_CODEGEN", "1")  # the numpy path, whose chunking is under test
    rng = np.random.default_rng(40 + d)
    K, L, P = 257, 3, 23
    pts = np.cumsum(rng.uniform(-50, 50, (K, L + 1, d)), axis=1)
    pts[:5, 2] = pts[:5, 1]  # some zero-length links
    centers = rng.uniform(-120, 120, (P, d))
    radii = rng.uniform(0, 20, P)
    rho = rng.uniform(0, 3, L)
    ob = Obstacles(centers, radii)
    ref = ref_clearance(pts, centers, radii, rho)
    results = [_clearance_chunked(pts, ob, rho, chunk_elems=ce) for ce in (1, 7, 100, 5000, 10**9)]
    for r in results:
        assert np.array_equal(r, results[0])  # chunking never changes a bit
    np.testing.assert_allclose(results[0], ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(clearance(pts, ob, rho), ref, rtol=0, atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("d", [2, 3])
def test_clearance_with_one_radius_for_all_vs_bruteforce(d, monkeypatch):
    # one obstacle radius and one capsule radius: the kernel minimises squared distances first
    monkeypatch.setenv("FTPLAN_NO_CODEGEN", "1")
    rng = np.random.default_rng(60 + d)
    K, L, P = 300, 3, 17
    pts = np.cumsum(rng.uniform(-50, 50, (K, L + 1, d)), axis=1)
    pts[:5, 2] = pts[:5, 1]  # some zero-length links
    centers = rng.uniform(-120, 120, (P, d))
    for radius, rho in ((20.0, 0.0), (7.5, 2.0)):
        ob = Obstacles(centers, np.full(P, radius))
        ref = ref_clearance(pts, centers, np.full(P, radius), np.full(L, rho))
        results = [_clearance_chunked(pts, ob, np.full(L, rho), chunk_elems=ce) for ce in (1, 100, 10**9)]
        for r in results:
            assert np.array_equal(r, results[0])
        np.testing.assert_allclose(results[0], ref, rtol=0, atol=1e-9)


@pytest.mark.skipif(shutil.which(os.environ.get("CC", "cc")) is None, reason="no C compiler: only the numpy path exists here")
@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("uniform", [True, False])
def test_compiled_clearance_agrees_with_numpy(d, uniform, tmp_path, monkeypatch):
    # the compiled loop of clearance_kernel against the numpy path (the same formula: within
    # two_paths.LENGTH_TOL relative, lengths of order 100 here, with the same signs off the tolerance
    # of 0) and the brute-force reference; zero-length links, touching and NaN configurations included
    from two_paths import assert_close, assert_same_decisions

    monkeypatch.setenv("FTPLAN_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("FTPLAN_NO_CODEGEN", raising=False)
    rng = np.random.default_rng(80 + d + 2 * uniform)
    K, L, P = 411, 3, 19
    pts = np.cumsum(rng.uniform(-50, 50, (K, L + 1, d)), axis=1)
    pts[:5, 2] = pts[:5, 1]
    pts[7, 1:] = pts[7, 0]  # a fully folded arm: every link of length zero
    centers = rng.uniform(-120, 120, (P, d))
    pts[9, 3] = centers[4]  # a tip exactly on a center
    radii = np.full(P, 12.5) if uniform else rng.uniform(0, 20, P)
    rho = np.full(L, 1.5) if uniform else rng.uniform(0, 3, L)
    ob = Obstacles(centers, radii)
    nan_pts = pts.copy()
    nan_pts[11, 2, 0] = np.nan
    fast = [clearance(pts, ob, rho), clearance(nan_pts, ob, rho), clearance(pts[:1], ob, rho)]
    monkeypatch.setenv("FTPLAN_NO_CODEGEN", "1")
    pure = [clearance(pts, ob, rho), clearance(nan_pts, ob, rho), clearance(pts[:1], ob, rho)]
    for f, p in zip(fast, pure):
        assert_close(f, p, scale=100.0)
        assert_same_decisions(f, p, scale=100.0)
    assert fast[2].tobytes() == fast[0][:1].tobytes() and pure[2].tobytes() == pure[0][:1].tobytes()  # a row alone, each path
    assert np.isnan(fast[1][11]) and np.isfinite(np.delete(fast[1], 11)).all()
    np.testing.assert_allclose(fast[0], ref_clearance(pts, centers, radii, rho), rtol=0, atol=1e-9)


@pytest.mark.slow
def test_clearance_large_batch_memory():
    rng = np.random.default_rng(5)
    K, L, P = 100_000, 3, 20  # unchunked (K, L, P, 2) temporaries would be 96 MB each
    th = rng.uniform(-np.pi, np.pi, (K, L))
    pts = fk3(th)
    centers = rng.uniform(-300, 300, (P, 2))
    radii = np.full(P, 20.0)
    ob = Obstacles(centers, radii)
    tracemalloc.start()
    try:
        got = clearance(pts, ob)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 50e6, f"peak {peak / 1e6:.1f} MB"
    ref = np.concatenate([ref_clearance(pts[i : i + 10000], centers, radii) for i in range(0, K, 10000)])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)


# ----------------------------------------------------------------------------- kinematics
def test_planar_fk_vs_loop():
    rng = np.random.default_rng(6)
    for n in (1, 2, 3, 5):
        lengths = rng.uniform(1, 100, n)
        th = rng.uniform(-4, 4, (20, n))
        got = planar_joint_points(lengths, th)
        assert got.shape == (20, n + 1, 2)
        ref = np.stack([loop_planar_fk(lengths, t) for t in th])
        np.testing.assert_allclose(got, ref, atol=1e-9)


def test_planar_lever_arms():
    np.testing.assert_allclose(planar_lever_arms([1.0, 2.0, 3.0]), [6.0, 5.0, 3.0])
    np.testing.assert_allclose(planar_lever_arms([1.0, 2.0, 3.0], [0.5, 0.1, 0.2]), [6.5, 5.2, 3.2])
    np.testing.assert_allclose(planar_lever_arms([1.0, 2.0], 0.3), [3.3, 2.3])


# ----------------------------------------------------------------------------- motion bound
def _arm_sample_points(pts, u_lin, offsets):
    """Points on links (fractions u_lin along each link) offset perpendicular by
    `offsets` (capsule surface points).  pts: (T, n+1, 2) -> (T, n, m, 2)."""
    a, b = pts[:, :-1], pts[:, 1:]
    ab = b - a
    nrm = np.stack([-ab[..., 1], ab[..., 0]], axis=-1)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=-1, keepdims=True), 1e-300)
    return (a[:, :, None] + u_lin[None, :, :, None] * ab[:, :, None]
            + offsets[None, :, :, None] * nrm[:, :, None])


def test_motion_bound_formula():
    assert motion_bound(np.array([0.1, -0.2, 0.3]), np.array([3.0, 2.0, 1.0])) == pytest.approx(1.0)
    out = motion_bound(np.ones((4, 5, 3)), np.array([1.0, 2.0, 3.0]))
    assert out.shape == (4, 5) and np.allclose(out, 6.0)


def test_motion_bound_bounds_planar_displacement():
    rng = np.random.default_rng(7)
    T = 801
    t = np.linspace(0.0, 1.0, T)
    for trial in range(60):
        n = int(rng.integers(1, 6))
        lengths = rng.uniform(5, 100, n)
        rho = rng.uniform(0, 10, n) if trial % 2 else None
        lever = planar_lever_arms(lengths, rho)
        a = rng.uniform(-np.pi, np.pi, n)
        delta = rng.uniform(-np.pi, np.pi, n) * (rng.uniform() ** 2)
        bound = motion_bound(delta, lever)
        th = a[None] + t[:, None] * delta[None]
        pts = planar_joint_points(lengths, th)  # (T, n+1, 2)
        u = rng.uniform(0, 1, (n, 5))
        off = (rng.uniform(-1, 1, (n, 5)) * rho[:, None]) if rho is not None else np.zeros((n, 5))
        xs = np.concatenate([pts, _arm_sample_points(pts, u, off).reshape(T, -1, 2)], axis=1)
        disp = np.linalg.norm(xs - xs[:1], axis=-1).max()
        path_len = np.linalg.norm(np.diff(xs, axis=0), axis=-1).sum(axis=0).max()
        assert disp <= bound + 1e-9
        assert path_len <= bound * (1 + 1e-12) + 1e-9
        # sub-motions: |x(t) - x(t')| <= |t - t'| * bound
        i, j = rng.integers(0, T, 50), rng.integers(0, T, 50)
        sub = np.linalg.norm(xs[i] - xs[j], axis=-1).max(axis=1)
        assert np.all(sub <= np.abs(t[i] - t[j]) * bound + 1e-9)


def test_motion_bound_tight_for_single_joint():
    # only joint 0 of a straight arm moves: the tip travels an arc of length 300*|delta|
    delta = np.array([0.4, 0.0, 0.0])
    th = np.linspace(0, 1, 2001)[:, None] * delta
    tip = fk3(th)[:, -1]
    arc = np.linalg.norm(np.diff(tip, axis=0), axis=-1).sum()
    assert arc == pytest.approx(motion_bound(delta, LEVER3), rel=1e-6)


def test_motion_bound_bounds_spatial_displacement():
    rng = np.random.default_rng(8)
    t = np.linspace(0.0, 1.0, 601)
    for _ in range(30):
        n = int(rng.integers(1, 6))
        fk, lever = make_spatial_arm(rng, n)
        a = rng.uniform(-np.pi, np.pi, n)
        delta = rng.uniform(-np.pi, np.pi, n)
        pts = fk(a[None] + t[:, None] * delta[None])  # (T, n+1, 3)
        u = rng.uniform(0, 1, (n, 4))
        on_links = pts[:, :-1, None] + u[None, :, :, None] * (pts[:, 1:] - pts[:, :-1])[:, :, None]
        xs = np.concatenate([pts, on_links.reshape(len(t), -1, 3)], axis=1)
        path_len = np.linalg.norm(np.diff(xs, axis=0), axis=-1).sum(axis=0).max()
        assert path_len <= motion_bound(delta, lever) * (1 + 1e-12) + 1e-9


# ----------------------------------------------------------------------------- segments_free
def _random_planar_scene(rng, P, r=20.0, reach=320.0):
    ang = rng.uniform(-np.pi, np.pi, P)
    dist = rng.uniform(60, reach, P)
    centers = np.stack([dist * np.cos(ang), dist * np.sin(ang)], axis=1)
    return centers, np.full(P, r)


@pytest.mark.slow
def test_segments_free_sound_random_planar():
    rng = np.random.default_rng(9)
    centers, radii = _random_planar_scene(rng, 8)
    ob = Obstacles(centers, radii)
    S = 150
    a = rng.uniform(-np.pi, np.pi, (S, 3))
    b = a + rng.uniform(-0.35, 0.35, (S, 3))
    res = segments_free(a, b, fk3, LEVER3, ob)
    assert isinstance(res, MotionCheck)
    dense = np.array([dense_min_clearance(fk3, a[s], b[s], centers, radii) for s in range(S)])
    collide = dense <= 0
    assert collide.sum() >= 20 and (~collide).sum() >= 20  # both kinds present
    assert np.all(dense[res.free] > 0)  # reported free -> dense sampling finds no contact
    assert not np.any(res.free & collide)  # dense collision -> never free
    assert not np.any(res.free & res.contact)
    assert np.all(res.point_sample_free[res.free])
    # a reported contact is a real collision: dense min within sampling slack of 0
    slack = np.radians(0.01) * LEVER3.sum() / 2
    assert np.all(dense[res.contact] <= slack)
    # completeness on robust cases: clearly free segments are proven free
    assert np.all(res.free[dense > 1.0])


def test_segments_free_adversarial_tiny_penetration():
    """For random segments, inflate one obstacle so that it just reaches the closest
    densely sampled configuration (+1e-3 penetration): a genuine but tiny collision."""
    rng = np.random.default_rng(11)
    found_not_free = 0
    for _ in range(25):
        a = rng.uniform(-np.pi, np.pi, 3)
        b = a + rng.uniform(-0.4, 0.4, 3)
        c = _random_planar_scene(rng, 1)[0]
        dmin = dense_min_clearance(fk3, a, b, c, np.zeros(1))  # min distance arm-center
        if dmin < 5:
            continue
        radius = dmin + 1e-3
        ob = Obstacles(c, np.array([radius]))
        res = segments_free(a[None], b[None], fk3, LEVER3, ob)
        assert not res.free[0]
        found_not_free += 1
        # and with a slightly smaller obstacle (robust clearance) it is proven free
        slack = np.radians(0.01) * LEVER3.sum() / 2
        ob2 = Obstacles(c, np.array([dmin - slack - 0.05]))
        assert segments_free(a[None], b[None], fk3, LEVER3, ob2).free[0]
    assert found_not_free >= 15


@pytest.mark.slow
def test_segments_free_sound_random_spatial():
    rng = np.random.default_rng(12)
    fk, lever = make_spatial_arm(rng, 3)
    P = 6
    centers = rng.normal(size=(P, 3)) * 60.0
    radii = np.full(P, 15.0)
    ob = Obstacles(centers, radii)
    S = 40
    a = rng.uniform(-np.pi, np.pi, (S, 3))
    b = a + rng.uniform(-0.3, 0.3, (S, 3))
    res = segments_free(a, b, fk, lever, ob)
    dense = np.array([dense_min_clearance(fk, a[s], b[s], centers, radii) for s in range(S)])
    assert res.free.any() and (dense <= 0).any()
    assert np.all(dense[res.free] > 0)
    assert np.all(res.free[dense > 1.0])


@pytest.mark.parametrize("rho", [None, 5.0])
def test_grazing_not_free(rho):
    # straight arm rotating about the base: the tip (or capsule end) touches the
    # obstacle tangentially at phi = 0 only (reached at t = 0.31/0.51, not a sample)
    extra = 0.0 if rho is None else rho
    center = np.array([[300.0 + 20.0 + extra, 0.0]])
    ob = Obstacles(center, np.array([20.0]))
    radii = None if rho is None else np.full(3, rho)
    lever = planar_lever_arms(LINKS3, radii)
    a, b = np.array([[-0.31, 0.0, 0.0]]), np.array([[0.2, 0.0, 0.0]])
    ref = ref_clearance(fk3(np.array([[0.0, 0.0, 0.0]])), center, np.array([20.0]), radii)
    assert abs(ref[0]) < 1e-9
    res = segments_free(a, b, fk3, lever, ob, radii)
    assert not res.free[0]
    assert res.evaluations < 2_000_000
    # moving the obstacle out by 1e-3 gives a clearance-1e-3 pass: decided free
    ob2 = Obstacles(center + [[1e-3, 0.0]], np.array([20.0]))
    res2 = segments_free(a, b, fk3, lever, ob2, radii)
    assert res2.free[0] and not res2.contact[0]
    print(f"grazing: {res.evaluations} evaluations; clearance 1e-3 pass: {res2.evaluations}")


def test_point_sampling_misses_thin_obstacle():
    # base joint sweeps 0 -> 0.2 rad in 6 initial pieces (samples every 0.0333 rad);
    # a thin obstacle (radius 1) at distance 250 sits midway between two samples.
    a, b = np.array([[0.0, 0.0, 0.0]]), np.array([[0.2, 0.0, 0.0]])
    phi = 2.5 * 0.2 / 6
    center = np.array([[250 * np.cos(phi), 250 * np.sin(phi)]])
    ob = Obstacles(center, np.array([1.0]))
    samples = np.linspace(0, 1, 7)[:, None] * b
    assert np.all(ref_clearance(fk3(samples), center, np.array([1.0])) > 0)  # coarse check: free
    res = segments_free(a, b, fk3, LEVER3, ob)
    assert res.point_sample_free[0]
    assert not res.free[0] and res.contact[0]


def test_budget_and_min_piece_are_conservative():
    center = np.array([[320.0 + 1e-3, 0.0]])
    ob = Obstacles(center, np.array([20.0]))
    a, b = np.array([[-0.31, 0.0, 0.0]]), np.array([[0.2, 0.0, 0.0]])
    full = segments_free(a, b, fk3, LEVER3, ob)
    assert full.free[0]
    starved = segments_free(a, b, fk3, LEVER3, ob, max_evaluations=full.evaluations - 1)
    assert not starved.free[0] and not starved.contact[0] and starved.undecided[0]
    assert starved.evaluations <= full.evaluations - 1
    coarse = segments_free(a, b, fk3, LEVER3, ob, min_piece=1e-2)
    assert not coarse.free[0] and not coarse.contact[0]


def test_undecided_segment_does_not_block_others():
    ob = Obstacles(np.array([[320.0, 0.0]]), np.array([20.0]))  # grazed by segment 0
    a = np.array([[-0.31, 0.0, 0.0], [2.0, 0.3, 0.1], [0.5, 0.5, 0.5], [0.0, 0.0, 0.0]])
    b = np.array([[0.2, 0.0, 0.0], [2.2, 0.1, 0.3], [0.5, 0.5, 0.5], [0.0, 0.0, 0.0]])
    res = segments_free(a, b, fk3, LEVER3, ob)
    assert not res.free[0]
    assert res.free[1] and res.free[2]  # clearly free; zero-length free configuration
    assert res.contact[3] and not res.free[3]  # zero-length, starts in contact (tip on circle)


def test_path_free():
    ob = Obstacles(np.array([[0.0, 200.0]]), np.array([20.0]))
    free_path = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.5, 0.5, 0.0]])
    assert path_free(free_path, fk3, LEVER3, ob)
    blocked = np.array([[0.0, 0.0, 0.0], [np.pi / 2, 0.0, 0.0]])  # sweeps through (0, 200)
    assert not path_free(blocked, fk3, LEVER3, ob)
    assert path_free(free_path[:1], fk3, LEVER3, ob)
    assert not path_free(np.array([[np.pi / 2, 0.0, 0.0]]), fk3, LEVER3, ob)


def test_empty_segment_batch():
    res = segments_free(np.zeros((0, 3)), np.zeros((0, 3)), fk3, LEVER3, Obstacles.empty(2))
    assert res.free.shape == (0,) and res.evaluations == 0


def test_performance_sanity_10k_segments():
    rng = np.random.default_rng(13)
    centers, radii = _random_planar_scene(rng, 20, reach=600.0)
    ob = Obstacles(centers, radii)
    S = 10_000
    a = rng.uniform(-np.pi, np.pi, (S, 3))
    b = a + rng.uniform(-0.3, 0.3, (S, 3))
    t0 = time.perf_counter()
    res = segments_free(a, b, fk3, LEVER3, ob)
    dt = time.perf_counter() - t0
    assert res.free.shape == (S,)
    print(
        f"10k segments: {res.evaluations} evaluations, {dt:.2f} s, free {res.free.sum()}, "
        f"contact {res.contact.sum()}, undecided {res.undecided.sum()}"
    )


# ----------------------------------------------------------------------------- capsule sets and scenes
def test_segment_clearance_is_clearance_on_consecutive_points():
    """segment_clearance on the polyline's consecutive points gives clearance's values bit for bit
    (the disc fast path of the planner), and both agree with the brute-force reference."""
    from ftplan.solver.geometry.arm import segment_clearance

    rng = np.random.default_rng(11)
    th = rng.uniform(-np.pi, np.pi, (300, 3))
    P = fk3(th)
    obs = Obstacles(rng.uniform(-250, 250, (7, 2)), rng.uniform(5, 40, 7))
    rho = np.array([3.0, 2.0, 1.0])
    a = clearance(P, obs, rho)
    b = segment_clearance(P[:, :-1], P[:, 1:], obs, rho)
    assert np.array_equal(a, b)
    assert np.allclose(a, ref_clearance(P, obs.centers, obs.radii, rho), atol=1e-9)


def _rect_distance(x, center, half, angle):
    """Point-to-rectangle distance by clamping in the rectangle's frame (independent)."""
    c, s = np.cos(angle), np.sin(angle)
    d = np.asarray(x) - np.asarray(center)
    local = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)
    return np.linalg.norm(local - np.clip(local, -np.asarray(half), np.asarray(half)), axis=-1)


@pytest.mark.slow
def test_segments_free_with_a_scene_of_rectangles_is_sound():
    """segments_free among rectangles (a Scene): every segment proven free is free at dense
    samples (points 0.5 apart along the links, 2000 configurations per segment)."""
    from ftplan.solver.geometry.obstacles import Scene
    from ftplan.solver.geometry.shapes import Rectangle

    rects = [([150.0, 60.0], [25.0, 10.0], 0.5), ([-80.0, -160.0], [15.0, 40.0], -1.0)]
    scene = Scene([Rectangle(c, h, a) for c, h, a in rects])
    rng = np.random.default_rng(12)
    ta = rng.uniform(-np.pi, np.pi, (60, 3))
    tb = ta + rng.uniform(-0.8, 0.8, (60, 3))
    chk = segments_free(ta, tb, fk3, LEVER3, scene, 2.0)
    assert chk.free.any() and (~chk.free).any()
    u = np.linspace(0, 1, 201)
    for k in np.flatnonzero(chk.free):
        th = ta[k] + np.linspace(0, 1, 2000)[:, None] * (tb[k] - ta[k])
        P = fk3(th)
        pts = P[:, :-1, None, :] + u[None, None, :, None] * (P[:, 1:] - P[:, :-1])[:, :, None, :]
        for c, h, a in rects:
            assert np.all(_rect_distance(pts, c, h, a) > 2.0)
