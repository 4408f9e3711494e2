"""Compiled kinematics kernels (ftplan.solver.native.compiled): CasADi's own evaluation to rounding (the
kernels perform its IEEE operations in its order; compared here within ``two_paths.LENGTH_TOL`` of
the robot's reach, the same tolerance as the collision loops, and with the same decisions: which
IK seeds converge, which manifold components close), the pure path when switched off, the disk
cache.  Within the compiled path (a point against the batch, four lanes against the scalar code,
the step loop against the chunk) the bits are compared."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from two_paths import LENGTH_TOL, assert_close

from ftplan.solver import preset, self_motion
from ftplan.solver.kinematics.model import Kinematics, kinematics
from ftplan.solver.native import compiled, isa, kernel_cache
from ftplan.solver.native.vectorize import vectorize

needs_cc = pytest.mark.skipif(
    shutil.which(os.environ.get("CC", "cc")) is None, reason="no C compiler: only the pure path exists here"
)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FTPLAN_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("FTPLAN_KERNEL_DIRS", "")  # nothing prebuilt: the cache under test builds everything
    monkeypatch.delenv("FTPLAN_NO_CODEGEN", raising=False)
    return tmp_path / "kernels"


def _both(monkeypatch, fn):
    """fn() on the compiled path, then on the pure path (FTPLAN_NO_CODEGEN=1)."""
    fast = fn()
    monkeypatch.setenv("FTPLAN_NO_CODEGEN", "1")
    pure = fn()
    monkeypatch.delenv("FTPLAN_NO_CODEGEN")
    return fast, pure


@pytest.mark.slow
@needs_cc
@pytest.mark.parametrize("name", ["planar3-100", "puma560"])
def test_kernels_give_casadis_values(name, cache, monkeypatch):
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
    for a, b in zip(fast, pure):  # task errors, positions [length] and Jacobians [length / rad]
        assert_close(a, b, scale=max(robot.reach, 1.0))
    # the Jacobian is the derivative of the task error (central differences; the error is x* - f)
    h = 1e-6
    for k in range(3):
        for i in range(robot.n):
            d = np.zeros(robot.n)
            d[i] = h
            fd = (kin.at("residual", Q[k] - d, xp)[0] - kin.at("residual", Q[k] + d, xp)[0]).ravel() / (2 * h)
            np.testing.assert_allclose(fast[1][k][:, i], fd, atol=1e-5 * max(robot.reach, 1))


@pytest.mark.slow
@needs_cc
def test_traced_manifold_and_ik_agree_on_both_paths(cache, monkeypatch):
    # the same components, closed alike, with as many samples; the samples within 1e-9 rad (the
    # corrector projects each step back onto the manifold, so rounding does not grow along the curve
    # beyond a few ulps per step); the IK seeds that converge alike, to within 1e-9 rad
    robot = preset("planar3-100")
    kin = kinematics(robot)
    kin.warm()
    assert kin.kernel("trace:128") is not None and kin.kernel("newton_ik") is not None
    x = np.array([120.0, 35.0])
    starts = np.random.default_rng(2).uniform(-np.pi, np.pi, (20, 3))
    fast, pure = _both(monkeypatch, lambda: (self_motion(robot, x), kin.newton_ik_many(starts, kin.target_param(x))))
    assert len(fast[0].components) == len(pure[0].components)
    for a, b in zip(fast[0].components, pure[0].components):
        assert a.samples.shape == b.samples.shape and a.closed == b.closed
        np.testing.assert_allclose(a.samples, b.samples, rtol=0, atol=1e-9)
    _same_ik(kin, fast[1], pure[1], kin.target_param(x))
    # the samples are on the manifold: forward kinematics at the target (independent of the tracer)
    for c in fast[0].components:
        pts = robot.joint_points(c.samples)[:, -1]
        assert np.max(np.linalg.norm(pts - x, axis=1)) < 1e-6


def _same_ik(kin, fast: np.ndarray, pure: np.ndarray, xp) -> None:
    """IK results of both paths: the same seeds converge (task error below 1e-9 reach), their
    solutions within 1e-9 rad; a seed that does not converge is compared by that alone (Newton's
    iteration far from a solution amplifies rounding)."""
    scale = 1e-9 * max(kin.robot.reach, 1.0)
    ok_f = np.linalg.norm(kin.residuals(fast, xp), axis=1) < scale
    ok_p = np.linalg.norm(kin.residuals(pure, xp), axis=1) < scale
    assert np.array_equal(ok_f, ok_p) and ok_f.any()
    np.testing.assert_allclose(fast[ok_f], pure[ok_f], rtol=0, atol=1e-9)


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
    assert compiled.status() == "pure (no C compiler found and no prebuilt kernels)"
    assert compiled.mode() == "pure"
    e = kin.residuals(np.zeros((2, 3)), kin.target_param(np.array([300.0, 0.0])))
    np.testing.assert_allclose(e, 0.0, atol=1e-9)  # stretched out along x: the tip is at (300, 0)


@pytest.mark.slow
@needs_cc
def test_disk_cache_reused(cache):
    fn = Kinematics(preset("planar3-100")).res_jac
    k1 = compiled.kernel(fn, wait=True)
    files = sorted(f for f in cache.iterdir() if not f.name.startswith("."))
    assert k1 is not None and [f.suffix for f in files] == [".so", ".sha256"]
    inode = files[0].stat().st_ino
    fn2 = Kinematics(preset("planar3-100")).res_jac  # the same function built again: the same key
    k2 = compiled.kernel(fn2)
    # loaded, not rebuilt: the same file (a rebuild renames a new one into place)
    assert k2 is not None and sorted(f for f in cache.iterdir() if not f.name.startswith(".")) == files
    assert files[0].stat().st_ino == inode


@pytest.mark.slow
@needs_cc
def test_a_kernel_built_for_another_architecture_is_not_loaded(cache, monkeypatch):
    """The flags are portable, so the key names the architecture, not the CPU model."""
    fn = Kinematics(preset("planar3-100")).res_jac
    assert compiled.kernel(fn, wait=True) is not None
    files = list(cache.glob("*.so"))
    here = compiled._key(fn)
    assert "model name" not in isa.arch() and "flags" not in isa.arch()
    # the same function, the same compiler and flags, another architecture: a different file name
    monkeypatch.setattr(isa, "_CPU", "riscv64")  # read by the key (isa.arch) at every call
    monkeypatch.setattr(compiled, "_KEYS", {})
    fn2 = Kinematics(preset("planar3-100")).res_jac
    assert compiled._key(fn2) != here
    assert compiled.kernel(fn2, wait=True) is not None and len(list(cache.glob("*.so"))) == len(files) + 1


@pytest.mark.slow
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
        ce, cJ = kin.res_jac(th[i], xp)  # CasADi's own evaluation (the pure path): to rounding
        assert_close(pe, np.asarray(ce), scale=max(kin.robot.reach, 1.0))
        assert_close(pJ, np.asarray(cJ), scale=max(kin.robot.reach, 1.0))
    with pytest.raises(ValueError):
        k.point(th[0][:3], xp)  # a wrong size goes through batch's shape check


@pytest.mark.slow
@needs_cc
@pytest.mark.parametrize("name", ["planar3", "planar3-100", "panda-dh"])
def test_trace_loop_gives_the_chunk_paths_manifolds(name, monkeypatch):
    # the compiled step loop (trace_kernel.drive) against the chunk-by-chunk tracer: the same
    # samples bit for bit, in the same memory layout, and the same ends, on closed loops and on
    # arcs cut by the limits (planar3 and the Panda have limits)
    import ftplan.solver.manifolds.tracing as T
    from ftplan.solver.manifolds.seeding import random_configurations

    robot = preset(name)
    kin = kinematics(robot)
    kin.warm()
    assert kin.kernel("null_step") is not None
    calls = []
    real_drive = T.drive

    def counted(*a, **k):
        calls.append(1)
        return real_drive(*a, **k)

    monkeypatch.setattr(T, "drive", counted)
    rng = np.random.default_rng(5)
    Q = random_configurations(robot, 12, rng)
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
    from ftplan.solver.manifolds.tracing import distance_to_polyline, near_polyline
    from ftplan.solver.native.trace import near_polyline_native

    robot = planar_robot([100, 80, 60], joint_limits=limits)
    rng = np.random.default_rng(8)
    thr = 0.05
    for closed in (True, False):
        for N in (1, 2, 40):
            S = rng.uniform(-3.5, 3.5, (N, 3))
            d0 = distance_to_polyline(robot, S + 1e-3, S, closed)  # near the samples
            P = np.concatenate([rng.uniform(-3.5, 3.5, (30, 3)), S[: min(N, 5)] + 1e-3, S[:1] + np.array([thr, 0, 0])])
            d = distance_to_polyline(robot, P, S, closed)
            v = near_polyline_native(P, S, closed, robot.continuous, thr)
            assert v is not None
            sure = v >= 0
            assert np.all((v[sure] == 1) == (d[sure] < thr))
            assert np.all(np.abs(d[~sure] - thr) <= 1e-9)  # undecided only within the band
            assert np.array_equal(near_polyline(robot, P, S, closed, thr), d < thr)
            assert d0.max() < 2e-3
    # long traced curves (the segments passed over by the arc-length bound): points on them, near
    # them at every scale, and on the threshold itself
    for x in (np.array([120.0, 35.0]), np.array([40.0, -150.0])):
        for comp in self_motion(robot, x).components:
            S = comp.samples
            k = len(S)
            P = S[rng.integers(0, k, 300)] + rng.normal(0, 1, (300, 3)) * rng.choice([1e-3, 0.03, 0.3, 2.0], (300, 1))
            P = np.concatenate([P, S[:3] + np.array([thr, 0, 0])])
            for closed in (comp.closed, not comp.closed):
                d = distance_to_polyline(robot, P, S, closed)
                v = near_polyline_native(P, S, closed, robot.continuous, thr)
                sure = v >= 0
                assert k > 100 and np.all((v[sure] == 1) == (d[sure] < thr)) and np.all(np.abs(d[~sure] - thr) <= 1e-9)
                assert 0 < np.count_nonzero(v == 1) < len(P) - 10


def _every_rule():
    """An SX function whose generated code holds the statements :func:`vectorize`
    rewrites: + - * /, casadi_sq, libm calls and casadi_fabs, the four comparisons, !, negation,
    if_else (``c ? x : 0`` twice and a sum, one branch a negative constant), positive and negative
    constants, and outputs that are inputs.  (CasADi folds -0.0 to ``0.`` and never writes a plain
    copy ``a = b;`` here, so those two rules go untested: both are the scalar statement itself.)"""
    import casadi as ca

    x = ca.SX.sym("x", 3)
    e = [x[0] + x[1], x[0] - x[1], x[0] * x[1], x[0] / x[1], x[0] ** 2, ca.sin(x[0]), ca.cos(x[1]), ca.sqrt(x[2]),
         ca.fabs(x[1]), x[0] < x[1], x[0] <= x[1], x[0] == x[1], x[0] != x[1], ca.logic_not(x[2]), -x[0],
         ca.if_else(x[2], x[0], x[1]), 2.5 + 0 * x[0], ca.SX(-0.0), x[1], ca.exp(x[0]), ca.log(x[1]),
         ca.floor(x[0]), ca.tanh(x[2]), ca.atan(x[1]), ca.sin(x[0] * x[2]) / (ca.cos(x[1]) + 2), x[0] * -2.5,
         ca.if_else(x[0] < x[1], x[2], -1.5)]
    return ca.Function("every_rule", [x], [ca.vertcat(*e)], {"cse": True})


@pytest.mark.slow
@needs_cc
def test_four_lane_batch_gives_the_scalar_bits(cache):
    # every rewritten statement, on special values (signed zeros, subnormals, huge, infinite, NaN)
    # and random ones, in every lane (K = 4 m + 3: the tail runs the scalar code)
    import casadi as ca

    f = _every_rule()
    k = compiled.kernel(f, wait=True, vector=True)
    assert k is not None and k.lanes == 4
    special = np.array([0.0, -0.0, 1.0, -1.0, 0.5, 5e-324, 1e-310, 1e300, -1e300, np.inf, -np.inf, np.nan, np.pi])
    grid = np.stack(np.meshgrid(special, special, special, indexing="ij"), axis=-1).reshape(-1, 3)
    X = np.concatenate([grid, np.random.default_rng(3).uniform(-4, 4, (400, 3))])
    X = X[: 4 * (len(X) // 4) - 1]
    with np.errstate(all="ignore"):
        (out,) = k.batch(X)
        for i in range(len(X)):
            one = k.point(X[i])[0]
            assert one.tobytes() == out[i].tobytes(), X[i]  # the scalar C code, bit for bit
            # CasADi's own evaluation (the pure path): NaN, the infinities and signed zeros alike
            # (each a single IEEE operation's special case), finite values within 4 ulps (the
            # same libm on this machine; another libm may round a transcendental an ulp apart)
            ref = np.asarray(f(ca.DM(X[i]))).ravel()
            got = out[i].ravel()
            np.testing.assert_allclose(got, ref, rtol=4 * np.finfo(float).eps, atol=0, err_msg=str(X[i]))
            zero = ref == 0
            assert np.array_equal(np.signbit(ref[zero]), np.signbit(got[zero])) or np.isnan(ref).any()
    assert vectorize("static int casadi_f0(const casadi_real** arg) {\n  a1=atan2(a0,a2);\n  return 0;\n}\n") is None
    scalar = compiled.kernel(f, wait=True)  # not asked for lanes: the plain batch
    assert scalar is not None and scalar.lanes == 1 and scalar.batch(X[:9])[0].tobytes() == out[:9].tobytes()


@pytest.mark.slow
@needs_cc
def test_code_outside_the_rules_keeps_the_scalar_batch(cache):
    import casadi as ca

    x = ca.SX.sym("x", 2)
    f = ca.Function("two_arg", [x], [ca.atan2(x[0], x[1]) + ca.fmin(x[0], x[1])])
    k = compiled.kernel(f, wait=True, vector=True)
    assert k is not None and k.lanes == 1
    X = np.random.default_rng(6).uniform(-2, 2, (9, 2))
    # libm's atan2 (the C) and numpy's (vectorised on CPUs with AVX-512) may differ by an ulp
    np.testing.assert_allclose(k.batch(X)[0][:, 0, 0], np.arctan2(X[:, 0], X[:, 1]) + np.minimum(X[:, 0], X[:, 1]), rtol=4e-16, atol=4e-16)


@needs_cc
@pytest.mark.parametrize("name", ["planar3-100", "panda"])
def test_kinematics_batches_four_points_per_call(name, monkeypatch):
    # the many-point functions get their four-lane copy; the multi-start IK of 256 seeds agrees
    # with CasADi's own evaluation (pure path: the same seeds converge, to the same solutions within
    # 1e-9 rad), the task errors and Jacobians at the solutions to rounding, and the solutions reach
    # the target by an independent forward kinematics
    from ftplan.solver.kinematics.model import _VECTOR
    from ftplan.solver.manifolds.seeding import random_configurations

    robot = preset(name)
    kin = kinematics(robot)
    kin.warm()
    for f in ("newton_ik", "residual", "jac", "res_jac", "_task_raw"):
        assert f in _VECTOR and kin.kernel(f).lanes == 4
    starts = random_configurations(robot, 258, np.random.default_rng(7))
    x = kin.task_vector(starts[:1])[0]
    xp = kin.target_param(x)

    def run():
        sols = kin.newton_ik_many(starts, xp)
        return sols, kin.residuals(sols, xp), kin.jacobians(sols)

    fast, pure = _both(monkeypatch, run)
    _same_ik(kin, fast[0], pure[0], xp)
    for a, b in zip(fast[1:], pure[1:]):  # at the same configurations only where they agree
        ok = np.linalg.norm(fast[1], axis=1) < 1e-9 * max(robot.reach, 1)
        assert a.shape == b.shape
        assert_close(a[ok], b[ok], tol=max(LENGTH_TOL, 1e-9), scale=max(robot.reach, 1.0))
    ok = np.linalg.norm(fast[1], axis=1) < 1e-9 * max(robot.reach, 1)
    assert ok.sum() > 10
    tip = robot.joint_points(fast[0][ok])[:, -1]  # numpy forward kinematics, not CasADi's
    assert np.max(np.linalg.norm(tip - x[: robot.dim], axis=1)) < 1e-6 * max(robot.reach, 1)


@pytest.mark.slow
@needs_cc
@pytest.mark.parametrize("name", ["planar3", "planar3-100", "panda-dh"])
def test_step_loops_block_test_is_the_tracers(name):
    # trace_kernel.drive decides the tracer's events in C: on manifolds of random targets (with
    # joint limits, and near the workspace boundary, where the corrector blows up or jumps), every
    # block it passes has no event by manifolds._block_event, and the last block's event is the one
    # _block_event finds (code -1: left to it)
    import ftplan.solver.manifolds.tracing as T
    from ftplan.solver.manifolds.projection import polish
    from ftplan.solver.manifolds.seeding import random_configurations
    from ftplan.solver.native.trace import drive

    robot = preset(name)
    kin = kinematics(robot)
    kin.warm()
    loop = kin.kernel("null_step")
    rng = np.random.default_rng(11)
    Q = random_configurations(robot, 40, rng)
    X = kin.task_vector(Q)
    if robot.dim == 2:  # targets within a hair of the reach: singular manifolds
        X[:10] *= (robot.reach * (1 - rng.uniform(1e-9, 1e-4, 10)) / np.linalg.norm(X[:10], axis=1))[:, None]
    seen = set()
    for x, q in zip(X, Q):
        xp = kin.target_param(x)
        seed = polish(kin, q, xp)
        t0 = T._null_vector(kin.at("jac", seed)[0])
        for sign in (1.0, -1.0):
            h = float(rng.choice([0.5, 2.0, 6.0])) * np.pi / 180
            state, prev, steps = np.concatenate([seed, sign * t0]), seed, 0
            for _ in range(6):
                states, code, at = drive(loop, state, xp, h, 4 * T._CHUNK, T._CHUNK, steps, seed, robot.lower, robot.upper, robot.continuous)
                blocks = states.shape[1] // T._CHUNK
                for b in range(blocks):
                    S = states[:, b * T._CHUNK : (b + 1) * T._CHUNK]
                    want = T._block_event(robot, S, prev, seed, steps + b * T._CHUNK, h)
                    if b < blocks - 1 or code == 0:
                        assert want == (0, 0)
                    elif code > 0:
                        assert want == (code, at)
                    prev = S[: robot.n, -1]
                seen.add(code)
                if code != 0:
                    break
                state, steps = states[:, -1], steps + states.shape[1]
    assert {"planar3": {3, 4}, "planar3-100": {4}, "panda-dh": {3}}[name] <= seen, seen
    if name == "planar3-100":
        assert seen & {1, 2}, seen  # the singular targets: a blow-up or a jump decided in C


# ---------------------------------------------------------------- a cache that cannot be poisoned or filled
_PROBE = """
import json, sys
import numpy as np
from ftplan.solver import preset
from ftplan.solver.native import compiled
from ftplan.solver.kinematics.model import Kinematics
robot = preset(sys.argv[1])
kin = Kinematics(robot)
k = kin.kernel("jac", wait=True)
Q = np.random.default_rng(0).uniform(-3, 3, (5, robot.n))
path = next((slot for slot, v in compiled._KERNELS.items() if v is k and k is not None), "")
print(json.dumps({"compiled": k is not None, "J": kin.jacobians(Q).tolist(), "path": path}))
"""


def _probe(name: str, env: dict) -> dict:
    import json
    import os
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _PROBE, name], capture_output=True, text=True, env={**os.environ, **env}, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
@needs_cc
@pytest.mark.parametrize("damage", ["swapped", "truncated", "empty"])
def test_the_cache_refuses_a_damaged_artefact_and_rebuilds_it(tmp_path, damage):
    """Copying one robot's kernel over another's made failure-tolerance answer 200 with a k_fm 100x
    wrong; a truncated file crashed the workers that loaded it; an empty one meant the pure path for
    ever.  Each artefact's SHA-256 is recorded at write and checked before it is loaded."""
    env = {"FTPLAN_CACHE_DIR": str(tmp_path), "FTPLAN_NO_CODEGEN": "0", "FTPLAN_KERNEL_DIRS": ""}
    small = _probe("planar3", env)  # links 1: one robot's kernel
    big = _probe("planar3-100", env)  # links 100: another's
    assert small["compiled"] and big["compiled"]
    path = Path(big["path"])
    if damage == "swapped":
        path.write_bytes(Path(small["path"]).read_bytes())
    elif damage == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 3])
    else:
        path.write_bytes(b"")
    again = _probe("planar3-100", env)
    assert again["compiled"]
    np.testing.assert_allclose(np.array(again["J"]), np.array(big["J"]), rtol=1e-13, atol=1e-12)
    assert kernel_cache.verified(path)  # rebuilt, with its record


@pytest.mark.slow
@needs_cc
def test_the_cache_stays_under_its_size_setting(cache, monkeypatch):
    import casadi as ca

    monkeypatch.setenv("FTPLAN_KERNEL_CACHE_MB", "0.05")
    x = ca.SX.sym("x", 3)
    for i in range(8):  # distinct functions: distinct artefacts
        fn = ca.Function(f"probe{i}", [x], [ca.sin(x) * (i + 1) + ca.cos(x[0] * x[1])])
        assert compiled.kernel(fn, wait=True) is not None
        sizes = [f.stat().st_size for f in cache.glob("*.so")]
        assert sum(sizes) <= 0.05e6 or len(sizes) == 1, sizes
        assert any(f.name.startswith(f"probe{i}-") for f in cache.glob("*.so"))  # the newest is kept
    assert len(list(cache.glob("*.so"))) < 8  # some were evicted
    assert all(kernel_cache.verified(f) for f in cache.glob("*.so"))


def test_orphan_build_directories_are_removed(cache):
    import subprocess

    cache.mkdir(parents=True, exist_ok=True)
    dead = subprocess.Popen(["true"])
    dead.wait()
    orphan = cache / f"tmp{dead.pid}-abc"
    orphan.mkdir()
    (orphan / "built.so").write_bytes(b"x" * 100)
    mine = cache / f"tmp{__import__('os').getpid()}-def"
    mine.mkdir()
    assert kernel_cache.remove_orphan_builds(cache) == 1
    assert not orphan.exists() and mine.exists()


def _running(fragment: str) -> list[int]:
    """Pids of live processes whose command line holds ``fragment`` (read from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                state = next((ln for ln in (d / "status").read_text().splitlines() if ln.startswith("State:")), "")
            except OSError:
                continue
            if fragment in cmd and "zombie" not in state:
                out.append(int(d.name))
    return out


def _compile_forever(cache: str, cc: str) -> None:  # runs in a spawned child, like a pool worker
    import os

    os.environ["FTPLAN_CACHE_DIR"] = cache
    os.environ["CC"] = cc
    os.environ.pop("FTPLAN_NO_CODEGEN", None)
    os.setpgid(0, 0)
    from ftplan.solver.native import compiled as c

    c.library("forever", "int f(void) { return 1; }\n")


@pytest.mark.slow
def test_a_killed_worker_leaves_no_compiler_and_no_build_directory(tmp_path):
    """A worker killed at its budget left its cc1 running with parent 1 and its kernels/tmp* behind."""
    import multiprocessing as mp
    import os
    import time

    from ftplan.service.pool import _kill_group

    cc = tmp_path / "slow-cc"
    cc.write_text("#!/bin/sh\nsleep 120\n")
    cc.chmod(0o755)
    cache = tmp_path / "cache"
    proc = mp.get_context("spawn").Process(target=_compile_forever, args=(str(cache), str(cc)))
    proc.start()
    kernels = cache / "kernels"
    for _ in range(600):
        if list(kernels.glob("tmp*")) and _running(str(cc)):
            break
        time.sleep(0.05)
    assert list(kernels.glob("tmp*")), "the compilation did not start"
    assert os.getpgid(proc.pid) == proc.pid
    _kill_group(proc)
    proc.join(10)
    time.sleep(0.5)
    assert not _running(str(cc)), "the compiler outlived its worker"
    assert kernel_cache.remove_orphan_builds(kernels) == 1 and not list(kernels.glob("tmp*"))


@pytest.mark.slow
@needs_cc
def test_prebuilt_kernels_run_where_no_compiler_is(tmp_path):
    """Kernels built where a compiler is (here: a first run) and shipped in a directory load on a host
    without one (CC pointing nowhere, an empty cache): the compiled path, CasADi's values; a damaged
    prebuilt artefact is not loaded (and, the directory being read-only to ftplan, not removed)."""
    built = _probe("planar3-100", {"FTPLAN_CACHE_DIR": str(tmp_path / "build"), "FTPLAN_NO_CODEGEN": "0", "FTPLAN_KERNEL_DIRS": ""})
    shipped = tmp_path / "shipped"
    shipped.mkdir()
    for f in (tmp_path / "build" / "kernels").glob("*.so*"):
        shutil.copy2(f, shipped / f.name)
    nocc = {"FTPLAN_CACHE_DIR": str(tmp_path / "empty"), "FTPLAN_NO_CODEGEN": "0", "CC": str(tmp_path / "no-such-cc"),
            "FTPLAN_KERNEL_DIRS": str(shipped)}
    there = _probe("planar3-100", nocc)
    assert there["compiled"] and Path(there["path"]).name == Path(built["path"]).name
    np.testing.assert_allclose(np.array(there["J"]), np.array(built["J"]), rtol=1e-13, atol=1e-12)
    assert not (tmp_path / "empty" / "kernels").exists() or not list((tmp_path / "empty" / "kernels").glob("*.so"))
    # a damaged prebuilt kernel: the pure path answers (the same values to rounding), the file stays
    victim = shipped / Path(built["path"]).name
    victim.write_bytes(victim.read_bytes()[:1000])
    damaged = _probe("planar3-100", nocc)
    assert not damaged["compiled"] and victim.exists()
    np.testing.assert_allclose(np.array(damaged["J"]), np.array(built["J"]), rtol=1e-13, atol=1e-12)
