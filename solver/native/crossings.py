"""The hyperplane crossings of :func:`ftplan.solver.planning.steps.crossings_many` as a compiled C
loop (:func:`ftplan.solver.native.compiled.library`), with the same result: here the arithmetic itself
makes the two equal, not a rule that the paths share bits (below).

For a polyline ``values`` (N,) of joint i and levels ``v_r`` (R,) [rad]: the lifts
``k0 = ceil((lo - v) / 2 pi) .. k1 = floor((hi - v) / 2 pi)`` (``lo``, ``hi`` the polyline's range;
k = 0 only, when ``lo <= v <= hi``, for a limited joint) give the lines ``L = v + (2 pi) k``.  A
line crosses at sample z where ``values[z] = L`` (position z) and on segment s where
``d0 d1 < 0`` with ``d0 = values[s] - L``, ``d1 = values[s + 1] - L`` (position ``s + d0 / (d0 -
d1)``); only lines strictly between the segment's two values are tested (found by binary search in
the sorted lines; in floating point ``x - L > 0`` iff ``x > L``, so no other line passes the test).
The events ``(r, position, k)`` are sorted by r, position, k and repeats dropped.  Every value is
one correctly rounded IEEE operation on the same operands as on the numpy path, with no sum to
reorder and nothing to fuse (compiled with ``-ffp-contract=off``, without fast-math), and the
searches and the sort compare exactly, so both paths return the same arrays whatever their
summation orders elsewhere (tests/solver/native/test_crossings_paths.py compares them exactly for
that reason).  Non-finite input takes the numpy path.

The searches walk from the previous sample's bounds (consecutive samples are close), which ends on
the same index as a binary search.  :func:`windows_native` continues in C from one arc's
crossings to the three shortest windows per start (the merge, sweep and choice of
:func:`ftplan.solver.planning.steps.arc_pairs`).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable

import numpy as np

from ftplan.solver.native.compiled import c_functions
from ftplan.solver.native.sources import native_source

__all__ = ["crossings_native", "windows_native"]

_SOURCE = native_source("crossings.c")

_VP, _LL = ctypes.c_void_p, ctypes.c_longlong
_SIG = {
    "ftplan_crossings": ([_VP, _LL, _VP, _LL, ctypes.c_int, ctypes.c_double, _LL, _VP, _VP, _VP], _LL),
    "ftplan_windows": ([_LL, _VP, _VP, _VP, ctypes.c_double, _VP, _VP, _VP], _LL),
}


def _function() -> Callable[..., int] | None:
    fns = c_functions("crossings", _SOURCE, _SIG)
    return None if fns is None else fns["ftplan_crossings"]


def crossings_native(values: np.ndarray, levels: np.ndarray, continuous: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The events ``(r, position, k)`` of the module docstring for the polyline ``values`` (N,)
    and the levels (R,) [rad], or None when no compiled code is available or the input is empty or
    not finite (the caller runs its numpy path)."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    levels = np.ascontiguousarray(levels, dtype=np.float64)
    if not len(values) or not (np.isfinite(values).all() and np.isfinite(levels).all()):
        return None
    fn = _function()
    if fn is None:
        return None
    cap = 8 * len(levels) + 64
    while True:
        r = np.empty(cap, np.int64)
        p = np.empty(cap)
        k = np.empty(cap, np.int64)
        m = int(fn(values.ctypes.data, len(values), levels.ctypes.data, len(levels), int(bool(continuous)), 2 * math.pi, cap,
                   r.ctypes.data, p.ctypes.data, k.ctypes.data))
        if m < 0:
            return None
        if m <= cap:
            return r[:m], p[:m], k[:m]
        cap = m


def windows_native(
    found: list[tuple[np.ndarray, np.ndarray, np.ndarray]], max_len: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The first three windows per start row, ``(row, lo, hi)`` (rows in order, each row's windows
    by (length, lo, hi)), of the crossings ``found[j] = (r, position, k)`` of each joint j (as
    :func:`crossings_native` returns them): what :func:`ftplan.solver.planning.steps.arc_windows`
    and ``_three_shortest_arrays`` give (with the start rows for starts), from ``ftplan_windows``
    in C: the same merge order, the same sweep, the same comparisons and subtractions.  None
    (the caller's numpy path then decides) without compiled code, for more than 16 joints, for
    non-finite positions or window cap, for crossings not sorted by (row, position), when memory
    runs out, or when a row has two distinct windows tying in (length, lo)."""
    n = len(found)
    if not 1 <= n <= 16:
        return None
    fns = c_functions("crossings", _SOURCE, _SIG)
    if fns is None:
        return None
    r = np.ascontiguousarray(np.concatenate([f[0] for f in found]), dtype=np.int64)
    p = np.ascontiguousarray(np.concatenate([f[1] for f in found]), dtype=np.float64)
    if not (np.isfinite(p).all() and math.isfinite(max_len)):
        return None
    cnt = np.array([len(f[0]) for f in found], dtype=np.int64)
    cap = 3 * len(r) + 3
    rows, lo, hi = np.empty(cap, np.int64), np.empty(cap), np.empty(cap)
    fn = fns["ftplan_windows"]
    m = int(fn(n, cnt.ctypes.data, r.ctypes.data, p.ctypes.data, float(max_len), rows.ctypes.data, lo.ctypes.data, hi.ctypes.data))
    if m < 0:
        return None
    return rows[:m], lo[:m], hi[:m]
