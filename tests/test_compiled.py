"""Compiled kinematics kernels (ftplan.solver.compiled): the same bits as CasADi's own evaluation,
the pure path when switched off, the disk cache."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from ftplan.solver import compiled, preset, self_motion
from ftplan.solver.kinematics import Kinematics, kinematics

needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler: only the pure path exists here")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FTPLAN_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("FTPLAN_NO_CODEGEN", raising=False)
    return tmp_path / "kernels"


def _both(monkeypatch, fn):
    """fn() on the compiled path, then on the pure path (FTPLAN_NO_CODEGEN=1)."""
    fast = fn()
    monkeypatch.setenv("FTPLAN_NO_CODEGEN", "1")
    pure = fn()
    monkeypatch.delenv("FTPLAN_NO_CODEGEN")
    return fast, pure


@needs_cc
@pytest.mark.parametrize("name", ["planar3-100", "puma560"])
def test_kernels_give_casadis_bits(name, cache, monkeypatch):
    robot = preset(name)
    kin = Kinematics(robot)  # a fresh instance: nothing compiled yet
    for f in ("res_jac", "residual", "jac", "_task_raw"):
        assert kin.kernel(f, wait=True) is not None
    rng = np.random.default_rng(1)
    Q = rng.uniform(-np.pi, np.pi, (37, robot.n))
    xp = kin.target_param(kin.task_vector(Q[:1])[0])

    def run():
        e, J = kin.residuals_jacobians(Q, xp)
        one = kin.at("res_jac", Q[3], xp)
        return [e, J, kin.residuals(Q, xp), kin.jacobians(Q), kin.task_vector(Q), one[0], one[1], kin.at("jac", Q[5])[0]]

    fast, pure = _both(monkeypatch, run)
    for a, b in zip(fast, pure):
        assert a.shape == b.shape and a.tobytes() == b.tobytes()
    # the Jacobian is the derivative of the task error (central differences; the error is x* - f)
    h = 1e-6
    for k in range(3):
        for i in range(robot.n):
            d = np.zeros(robot.n)
            d[i] = h
            fd = (kin.at("residual", Q[k] - d, xp)[0] - kin.at("residual", Q[k] + d, xp)[0]).ravel() / (2 * h)
            np.testing.assert_allclose(fast[1][k][:, i], fd, atol=1e-5 * max(robot.reach, 1))


@needs_cc
def test_traced_manifold_and_ik_identical_on_both_paths(cache, monkeypatch):
    robot = preset("planar3-100")
    kin = kinematics(robot)
    kin.warm()
    assert kin.kernel("trace:128") is not None and kin.kernel("newton_ik") is not None
    x = np.array([120.0, 35.0])
    starts = np.random.default_rng(2).uniform(-np.pi, np.pi, (20, 3))
    fast, pure = _both(monkeypatch, lambda: (self_motion(robot, x), kin.newton_ik_many(starts, kin.target_param(x))))
    assert len(fast[0].components) == len(pure[0].components)
    for a, b in zip(fast[0].components, pure[0].components):
        assert a.samples.tobytes() == b.samples.tobytes() and a.closed == b.closed
    assert fast[1].tobytes() == pure[1].tobytes()
    # the samples are on the manifold: forward kinematics at the target (independent of the tracer)
    for c in fast[0].components:
        pts = robot.joint_points(c.samples)[:, -1]
        assert np.max(np.linalg.norm(pts - x, axis=1)) < 1e-6


def test_switched_off_means_pure(cache, monkeypatch):
    monkeypatch.setenv("FTPLAN_NO_CODEGEN", "1")
    kin = Kinematics(preset("planar3-100"))
    assert kin.kernel("res_jac", wait=True) is None
    assert compiled.status().startswith("pure")
    assert not cache.exists() or not any(cache.iterdir())


def test_no_compiler_means_pure(cache, monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc-for-ftplan-tests")
    kin = Kinematics(preset("planar3-100"))
    assert kin.kernel("res_jac", wait=True) is None
    assert compiled.status() == "pure (no C compiler found)"
    e = kin.residuals(np.zeros((2, 3)), kin.target_param(np.array([300.0, 0.0])))
    np.testing.assert_allclose(e, 0.0, atol=1e-9)  # stretched out along x: the tip is at (300, 0)


@needs_cc
def test_disk_cache_reused(cache):
    fn = Kinematics(preset("planar3-100")).res_jac
    k1 = compiled.kernel(fn, wait=True)
    files = sorted(cache.iterdir())
    assert k1 is not None and len(files) == 1 and files[0].suffix == ".so"
    mtime = files[0].stat().st_mtime_ns
    fn2 = Kinematics(preset("planar3-100")).res_jac  # the same function built again: the same key
    k2 = compiled.kernel(fn2)
    assert k2 is not None and sorted(cache.iterdir()) == files and files[0].stat().st_mtime_ns == mtime


@needs_cc
def test_a_kernel_built_on_another_cpu_is_not_loaded(cache, monkeypatch):
    fn = Kinematics(preset("planar3-100")).res_jac
    assert compiled.kernel(fn, wait=True) is not None
    files = sorted(cache.iterdir())
    here = compiled._key(fn)
    # the same function, the same compiler and flags, a different CPU: a different file name
    monkeypatch.setattr(compiled, "_CPU", compiled._CPU + "\nflags: another instruction set")
    monkeypatch.setattr(compiled, "_KEYS", {})
    fn2 = Kinematics(preset("planar3-100")).res_jac
    assert compiled._key(fn2) != here
    assert compiled.kernel(fn2, wait=True) is not None and len(list(cache.iterdir())) == len(files) + 1


@needs_cc
def test_one_point_evaluation_gives_the_batch_values(cache):
    kin = Kinematics(preset("panda"))
    k = compiled.kernel(kin.res_jac, wait=True)
    th = np.random.default_rng(4).uniform(-2, 2, (5, 7))
    xp = kin.target_param(kin.task_vector(th[:1])[0])
    e, J = k.batch(th, xp)
    for i in range(len(th)):
        pe, pJ = k.point(th[i], xp)
        assert pe.flags.c_contiguous and pJ.flags.c_contiguous and pJ.shape == J.shape[1:]
        assert np.array_equal(pe, e[i]) and np.array_equal(pJ, J[i])
        ce, cJ = kin.res_jac(th[i], xp)  # CasADi's own evaluation
        assert np.array_equal(pe, np.asarray(ce)) and np.array_equal(pJ, np.asarray(cJ))
    with pytest.raises(ValueError):
        k.point(th[0][:3], xp)  # a wrong size goes through batch's shape check


@needs_cc
@pytest.mark.parametrize("name", ["planar3", "planar3-100", "panda-dh"])
def test_trace_loop_gives_the_chunk_paths_manifolds(name, monkeypatch):
    # the compiled step loop (trace_kernel.drive) against the chunk-by-chunk tracer: the same
    # samples bit for bit, in the same memory layout, and the same ends, on closed loops and on
    # arcs cut by the limits (planar3 and the Panda have limits)
    import ftplan.solver.manifolds as M

    robot = preset(name)
    kin = kinematics(robot)
    kin.warm()
    assert kin.kernel("null_step") is not None
    calls = []
    real_drive = M.drive

    def counted(*a, **k):
        calls.append(1)
        return real_drive(*a, **k)

    monkeypatch.setattr(M, "drive", counted)
    rng = np.random.default_rng(5)
    Q = M.random_configurations(robot, 12, rng)
    X = kin.task_vector(Q)
    orig = Kinematics.kernel

    def chunk_only(self, fname, wait=False):
        return None if fname == "null_step" else orig(self, fname, wait)

    ends = set()
    for x, st in zip(X, rng.choice([0.5, 2.0, 4.0], len(X))):
        fast = self_motion(robot, x, step_deg=float(st))
        monkeypatch.setattr(Kinematics, "kernel", chunk_only)
        slow = self_motion(robot, x, step_deg=float(st))
        monkeypatch.setattr(Kinematics, "kernel", orig)
        assert len(fast.components) == len(slow.components)
        for a, b in zip(fast.components, slow.components):
            assert a.samples.shape == b.samples.shape and a.samples.tobytes() == b.samples.tobytes()
            assert a.samples.flags.f_contiguous == b.samples.flags.f_contiguous
            assert (a.closed, a.ends_at_limit, a.step) == (b.closed, b.ends_at_limit, b.step)
            ends.add("closed" if a.closed else "limit" if any(a.ends_at_limit) else "other")
    assert calls
    assert ends >= {"planar3": {"closed", "limit"}, "planar3-100": {"closed"}, "panda-dh": {"limit"}}[name]


@needs_cc
@pytest.mark.parametrize("limits", [None, [None, (-2.0, 2.5), None], [(-3.0, 3.0)] * 3])
def test_near_polyline_is_numpys_verdict(limits):
    # the compiled verdicts (trace_kernel.near_polyline_native) against the numpy distances, with
    # points placed at the threshold itself (the undecided band: numpy decides those) and just off it
    from ftplan.solver import planar_robot
    from ftplan.solver.manifolds import _distance_to_polyline, near_polyline
    from ftplan.solver.trace_kernel import near_polyline_native

    robot = planar_robot([100, 80, 60], joint_limits=limits)
    rng = np.random.default_rng(8)
    thr = 0.05
    for closed in (True, False):
        for N in (1, 2, 40):
            S = rng.uniform(-3.5, 3.5, (N, 3))
            d0 = _distance_to_polyline(robot, S + 1e-3, S, closed)  # near the samples
            P = np.concatenate([rng.uniform(-3.5, 3.5, (30, 3)), S[: min(N, 5)] + 1e-3, S[:1] + np.array([thr, 0, 0])])
            d = _distance_to_polyline(robot, P, S, closed)
            v = near_polyline_native(P, S, closed, robot.continuous, thr)
            assert v is not None
            sure = v >= 0
            assert np.all((v[sure] == 1) == (d[sure] < thr))
            assert np.all(np.abs(d[~sure] - thr) <= 1e-9)  # undecided only within the band
            assert np.array_equal(near_polyline(robot, P, S, closed, thr), d < thr)
            assert d0.max() < 2e-3
