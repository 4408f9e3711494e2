"""Compiled C loops of the collision model's clearance (:func:`ftplan.solver.native.compiled.library`),
each performing its numpy path's method (the same formulas, candidates, pruning and samples) in
IEEE double arithmetic summed in its own order, so both agree to rounding: a few ulps of the
coordinates' magnitude (tests/solver/native/test_collision_kernel.py compares them within ``1e-12 (1 + |x|)`` for
lengths of order 1 m, and against brute force and exact arithmetic).  Neither path relies on the
other's bits: the pruning of each is justified by its own values (a skipped pair's lower bound
exceeds a value that path computed), and each returns its own evaluation of the same clearance
or lower bound, which is all the proofs that use it need.  Every function returns None when no
compiled code is available; its caller then runs the numpy path.  All lengths are in the caller's
unit.

Notation (the C's own orders): ``dot(u, v) = (u0 v0 + u2 v2) + u1 v1`` (numpy:
:func:`ftplan.solver.geometry.distances.fixed_order_dot`, left to right), ``sum3(y) = (y0 + y1) + y2``, ``norm(u) =
sqrt(dot(u, u))``, ``clip(x) = min(max(x, 0), 1)``.

* :func:`element_segments` -- the world coordinates of the elements' core ends, body frame
  ``T = [R o]`` and body-frame end p: ``x_i = ((R_i0 p_0 + R_i2 p_2) + R_i1 p_1) + o_i``
  (numpy: ``R p + o`` by matmul in ``URDFRobot.collision_segments``).
* :func:`self_min` -- per configuration the smallest ``dist(segment_i, segment_j) - r_i - r_j``
  over the checked pairs, pruned as ``self_distance._block`` prunes (midpoint bounds ``l_ij``
  with ``sum3``; the pair of smallest ``l`` exactly, then every pair with ``l <= best + tol``):
  the minimum of its own exact values over all pairs.
* :func:`scene_lower_bound` -- ``Scene.distance_lower_bound`` for 3-D scenes, boxes and cylinders
  of any rotation R: the local coordinates ``q = R^T (x - c)`` summed as
  ``q_j = (v_0 R_0j + v_1 R_1j) + v_2 R_2j``, ``v = x - c`` (numpy: :func:`ftplan.solver.geometry.distances._local`,
  matmul; for a signed-permutation R both give ``+-v_{pi(j)}`` exactly, as any order does).  The
  same centre distances, upper bound, cheap rejection, axis-aligned-box pruning, sampled lower
  bounds (``_convex_segment_lb``: N = 9 samples per round at ``lo + w i / 8``, first minimiser,
  bracket ``clip(best - h, 0, max(1 - 2h, 0))``, Lipschitz cones ``0.5 ((g_i + g_{i+1}) - |ab| h)``)
  and exact capsule distances as the numpy path.  (Where two samples of a round tie to rounding the
  paths may keep different brackets; both bounds are then still within the method's
  ``|ab| / (16 4**rounds)`` of the distance, so the two may differ by that much there.)

Segment-segment distance (``distances.segment_segment_distance``): with ``d1 = p1 - p0``,
``d2 = q1 - q0``, ``r = p0 - q0`` and ``a, b, c, e, f`` their dots, ``det = a e - b b``; when
``det > (1e-14 a) e`` the interior candidate ``|(r + s d1) - t d2|``, ``s = clip((b f - c e) / det)``,
``t = clip((a f - b c) / det)``; then the four edge candidates (point-segment distances), the
minimum of all.  Compiled with the kernels' flags (``-ffp-contract=off -fno-fast-math``: no fused
multiply-adds, no reassociation), so a result does not depend on the CPU.
"""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np

from ftplan.solver.native.compiled import c_functions
from ftplan.solver.native.sources import native_source

__all__ = ["element_segments", "self_min", "scene_lower_bound", "signed_permutation"]

_SOURCE = native_source("collision.c")

_VP, _LL, _CI, _CD = ctypes.c_void_p, ctypes.c_longlong, ctypes.c_int, ctypes.c_double
#: symbol -> (argtypes, restype), and the names the callers use
_SIGS = {
    "ftplan_element_segments": ([_VP, _LL, _LL, _VP, _VP, _LL, _VP], None),
    "ftplan_self_min": ([_VP, _LL, _LL, _VP, _VP, _VP, _LL, _CD, _VP, _VP, _VP, _VP], None),
    "ftplan_scene_lb": ([_VP, _VP, _LL, _LL, _VP, _LL, *[_VP] * 11, _CI, _CD, *[_VP] * 6], None),
}
_NAMES = {"segments": "ftplan_element_segments", "self": "ftplan_self_min", "scene": "ftplan_scene_lb"}


def _functions() -> dict[str, Any] | None:
    fns = c_functions("collision_kernel", _SOURCE, _SIGS)
    return None if fns is None else {k: fns[v] for k, v in _NAMES.items()}


def _c(x: np.ndarray, dtype: Any = np.float64) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=dtype)


def element_segments(frames: np.ndarray, body: np.ndarray, ends: np.ndarray) -> np.ndarray | None:
    """(K, B, 4, 4) body frames, (E,) element bodies, (E, 2, 3) body-frame core ends -> (K, E, 2, 3)
    world coordinates ``((R_i0 p_0 + R_i2 p_2) + R_i1 p_1) + o_i`` [length]; None without compiled code."""
    fns = _functions()
    if fns is None:
        return None
    T, bd, P = _c(frames), _c(body, np.int64), _c(ends)
    K, B, E = T.shape[0], T.shape[1], P.shape[0]
    out = np.empty((K, E, 2, 3))
    fns["segments"](T.ctypes.data, K, B, bd.ctypes.data, P.ctypes.data, E, out.ctypes.data)
    return out


def self_min(seg: np.ndarray, i: np.ndarray, j: np.ndarray, rr: np.ndarray, tol: float) -> np.ndarray | None:
    """(K, E, 2, 3) core segments, pairs (i, j) (P >= 1,), ``rr = r_i + r_j`` (P,), pruning allowance
    ``tol`` [length] -> (K,) smallest pair clearance, as ``self_distance._block``; None without
    compiled code or for other than 3 coordinates."""
    fns = _functions()
    if fns is None or seg.shape[-1] != 3 or not len(i):
        return None
    S, pi, pj, r = _c(seg), _c(i, np.int64), _c(j, np.int64), _c(rr)
    K, E = S.shape[0], S.shape[1]
    mid, half, low, out = np.empty(E * 3), np.empty(E), np.empty(len(pi)), np.empty(K)
    fns["self"](S.ctypes.data, K, E, pi.ctypes.data, pj.ctypes.data, r.ctypes.data, len(pi), float(tol),
                mid.ctypes.data, half.ctypes.data, low.ctypes.data, out.ctypes.data)
    return out


def signed_permutation(rot: np.ndarray) -> np.ndarray | None:
    """(3,) ``pi`` with ``|rot[pi[j], j]| = 1`` and every other entry of column j zero, when the
    rotation (3, 3) is a signed permutation (then ``(R^T (x - c))_j = +-(x - c)_{pi(j)}`` exactly, in
    any order of the sum and on both paths); else None.  (Kept for the tests of that exactness.)"""
    rot = np.asarray(rot, dtype=np.float64)
    if rot.shape != (3, 3) or not np.all((rot == 0.0) | (np.abs(rot) == 1.0)):
        return None
    nz = np.abs(rot) == 1.0
    if not (np.all(nz.sum(axis=0) == 1) and np.all(nz.sum(axis=1) == 1)):
        return None
    return np.argmax(nz, axis=0).astype(np.int64)


def scene_lower_bound(a: np.ndarray, b: np.ndarray, rho: np.ndarray, tables: dict[str, np.ndarray], allow: np.ndarray,
                      rounds: int) -> np.ndarray | None:
    """(K,) ``Scene.distance_lower_bound`` of segments a, b (K, L, 3) with radii rho (L,) among the
    shapes of ``tables`` (group order; keys kind, center, inner, bound, lo, hi, p0, p1, size, rot:
    module docstring) with ``allow`` (L, P) pairs left out; None without compiled code."""
    fns = _functions()
    if fns is None:
        return None
    A, B, r = _c(a), _c(b), _c(rho)
    K, L = A.shape[0], A.shape[1]
    t = tables
    P = int(t["kind"].shape[0])
    al = _c(allow, np.uint8)
    dc, ck, cc, out = np.empty(L * P), np.empty(L * P), np.empty(L * P), np.empty(K)
    cl, cp = np.empty(L * P, np.int64), np.empty(L * P, np.int64)  # work: the candidates' element, shape
    fns["scene"](
        A.ctypes.data, B.ctypes.data, K, L, r.ctypes.data, P, t["kind"].ctypes.data, t["center"].ctypes.data,
        t["inner"].ctypes.data, t["bound"].ctypes.data, t["lo"].ctypes.data, t["hi"].ctypes.data, t["p0"].ctypes.data,
        t["p1"].ctypes.data, t["size"].ctypes.data, t["rot"].ctypes.data, al.ctypes.data, int(rounds),
        16.0 * 4.0**rounds, dc.ctypes.data, cl.ctypes.data, cp.ctypes.data, ck.ctypes.data, cc.ctypes.data, out.ctypes.data,
    )
    return out
