"""The segment-disc / segment-ball clearance of :func:`ftplan.solver.geometry.arm.segment_clearance`
as a compiled C loop (:func:`ftplan.solver.native.compiled.library`), equal to the numpy path's to rounding.

For every configuration k, link l (segment start ``a``, vector ``ab = b - a``, ``inv = 1 / |ab|^2``
or 0 for a zero-length link) and obstacle p (center ``c``, radius ``r_p``; capsule radius ``rho_l``)::

    t  = clip(((c_0 - a_0) ab_0 + (c_1 - a_1) ab_1 [+ (c_2 - a_2) ab_2]) inv, 0, 1)
    s  = (c_0 - a_0 - t ab_0)^2 + (c_1 - a_1 - t ab_1)^2 [+ ...]      (squared distance)
    out_k = min_{l, p} sqrt(s) - r_p - rho_l

the sums added left to right; with one radius for all obstacles and
one for all capsules (``uniform``) the minimum is taken over ``s`` and ``sqrt(min s) - r - rho``
returned (equal, since sqrt and the subtractions are correctly rounded and so monotonic).  A NaN
anywhere in a configuration's terms makes its clearance NaN, as numpy's ``min`` does.  Compiled
with ``-ffp-contract=off`` and without fast-math, each operation is an IEEE double operation, so
the result is within a few ulps of the lengths of the numpy path's (which evaluates the same
formula with elementwise operations); tests/solver/geometry/test_geometry.py compares them within ``1e-12 (1 +
|c|)`` and both with a brute-force reference.  The bits may differ, and nothing relies on them:
either path's value is the clearance up to its own rounding.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable

import numpy as np

from ftplan.solver.native.compiled import c_functions
from ftplan.solver.native.sources import native_source

__all__ = ["segment_clearance_native"]

_SOURCE = native_source("segment_clearance.c")

_VP, _LL = ctypes.c_void_p, ctypes.c_longlong
_SIG = {"ftplan_segment_clearance": ([_VP, _VP, _VP, _LL, _LL, _LL, _VP, _VP, _LL, _VP, ctypes.c_int, _VP], None)}


def _function() -> Callable[..., None] | None:
    fns = c_functions("segment_clearance", _SOURCE, _SIG)
    return None if fns is None else fns["ftplan_segment_clearance"]


def segment_clearance_native(
    a: np.ndarray, ab: np.ndarray, inv_ab2: np.ndarray, centers: np.ndarray, radii: np.ndarray, rho: np.ndarray, uniform: bool
) -> np.ndarray | None:
    """(K,) clearances (module docstring) of segments ``a`` (K, L, d), ``ab`` (K, L, d) with
    ``inv_ab2`` (K, L) among balls ``centers`` (P, d), ``radii`` (P,), capsule radii ``rho`` (L,);
    None when no compiled code is available (the caller runs its numpy path)."""
    K, L, d = a.shape
    fn = _function() if d in (1, 2, 3) else None
    if fn is None:
        return None
    arrs = [np.ascontiguousarray(x, dtype=np.float64) for x in (a, ab, inv_ab2, centers, radii, rho)]
    out = np.empty(K)
    fn(
        arrs[0].ctypes.data, arrs[1].ctypes.data, arrs[2].ctypes.data, K, L, d,
        arrs[3].ctypes.data, arrs[4].ctypes.data, centers.shape[0], arrs[5].ctypes.data, int(uniform), out.ctypes.data,
    )
    return out
