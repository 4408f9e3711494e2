"""Compiled loops of the complete method's grid (:mod:`ftplan.solver.planning.grid`) through
:func:`ftplan.solver.native.compiled.library`, each computing what the numpy path it replaces computes:
the floating-point operations moved into C are the IEEE basic operations (``+ - * /``, ``sqrt``,
``floor``, ``ceil``, compiled with ``-ffp-contract=off`` and without fast-math), written in the
numpy path's order; the trigonometric functions stay in numpy.  The two agree to rounding, so a
cell's verdict may differ between them only where its clearance lies within rounding of its margin
(tests/solver/native/test_complete_kernels.py allows exactly that, and sees no such cell); each path's free cells
are free by that path's own clearances.  The integer work (slices, labels, searches) is exact.
Every function returns None / False when no compiled code runs (``FTPLAN_NO_CODEGEN=1``, no C
compiler): the caller then runs its numpy path.

- :func:`link2_ok`: link 2 of :func:`.grid.occupancy` (which ``(theta_0, theta_1)`` pairs are
  clear): the arithmetic of ``grid._seg_clear`` per pair and disc, stopping at
  the first disc that blocks (the numpy path's ``min > m2`` fails iff some term fails, a NaN
  included).
- :func:`link3_candidates`: a superset of the (elbow, disc) pairs within link 3's reach, from
  squared distances with a relative slack of 1e-9 (far above the few ulps by which they and
  numpy's ``hypot`` can differ: this superset relies on the paths agreeing within that tolerance,
  not on their bits); the caller applies the numpy path's ``hypot`` test to them, which selects
  the same pairs in the same (row-major) order.
- :func:`paint_link3`: the link-3 stage of :func:`.grid.occupancy`.  Row ``r`` of the grid
  (the ``(theta_0, theta_1)`` pair ``pairs[r]``) is set free, then every blocked interval
  ``[klo, khi]`` (cell indices of ``theta_2``, inclusive, from the cone's start and half-width
  [rad] by the numpy path's operations) of that row is cleared.  The numpy path counts interval
  starts minus ends and takes ``cumsum > 0``: a cell is blocked iff some interval holds it, which
  is what clearing the intervals one by one gives.
- :func:`slice_reach`: the failure slices of one locked joint j (complete method, steps 3-4).  The
  numpy path labels the free cells of every layer of joint j (8-connected in the other two joints,
  merged across the seams of continuous joints), keeps a transversal iff its cells are all free and
  carry one label, and keeps the free cells whose label holds a kept transversal.  Here, in each
  layer holding a transversal, the runs of free cells along one axis are joined by union-find
  (two runs of adjacent rows touch by a face, an edge or a corner iff their index ranges overlap
  after widening one by a cell; a wrapping axis of at least 3 cells also joins its first and last
  cells, as the seam merge of :func:`.grid.label` does): the same components, hence the same kept
  transversals; layers without a transversal hold no goal-reaching component and are cleared.
- :func:`reach_3d`: the connectivity test of the search (step 6): which start cells share a
  26-connected (wrap-aware) component of F with some goal cell.  The numpy path labels all of F;
  here the runs of F along the last axis are joined by union-find with those of the 8 neighbouring
  rows (the same overlap test as the slices'), and the start and goal cells' runs compared.
- :func:`bfs_parents`: the loop of :func:`.grid.bfs` (bidirectional breadth-first search): the
  smaller front expands (the source side on a tie), offset by offset in ``np.ndindex`` order and
  frontier cell by frontier cell, each unvisited cell of the mask taking the first cell that reaches
  it as parent (what ``np.unique(..., return_index=True)`` picks), the new front sorted, the
  meeting cell the smallest one the other side has visited: the same parents and meeting cell.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ftplan.solver.native.compiled import c_functions
from ftplan.solver.native.sources import native_source

__all__ = ["bfs_parents", "link2_ok", "link3_candidates", "paint_link3", "reach_3d", "slice_reach"]

_SOURCE = native_source("complete_grid.c")

_VP, _LL, _INT = ctypes.c_void_p, ctypes.c_longlong, ctypes.c_int
_DBL = ctypes.c_double
_SIGS = {
    "ftplan_paint_link3": [_VP, _LL, _VP, _LL, _VP, _VP, _VP, _LL, _DBL, _DBL, _DBL, _DBL, _DBL],
    "ftplan_link2_ok": [_VP, _VP, _VP, _VP, _LL, _LL, _VP, _VP, _VP, _LL, _DBL, _VP, _VP, _VP],
    "ftplan_link3_candidates": [_VP, _VP, _VP, _LL, _VP, _VP, _VP, _LL, _DBL, _DBL, _VP, _VP],
    "ftplan_slice_reach": [_VP, _VP, _VP, _INT, _VP, _VP, _VP, _VP, _VP, _VP, _VP, _VP, _VP, _VP, _VP, _VP],
    "ftplan_reach_runs": [_VP, _VP, _VP, _VP, _LL, _VP, _LL, _VP, _VP, _VP, _VP, _VP, _VP, _VP],
    "ftplan_bfs": [_VP, _INT, _VP, _VP, _VP, _LL, _VP, _LL, _VP, _VP, _VP, _VP],
}


def _functions() -> dict[str, Callable[..., Any]] | None:
    sigs = {k: (v, _LL if k in ("ftplan_link3_candidates", "ftplan_bfs") else None) for k, v in _SIGS.items()}
    return c_functions("complete_grid", _SOURCE, sigs)


def available() -> bool:
    """Whether the compiled loops run (else the callers take their numpy paths)."""
    return _functions() is not None


def _i64(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.int64)


def _wrap_flags(shape: Sequence[int], wrap: np.ndarray) -> np.ndarray:
    """Per axis: indices taken modulo the size (a continuous joint of at least 3 cells, as in
    :func:`.grid.label`'s seam merge)."""
    return np.array([bool(w) and n >= 3 for w, n in zip(wrap, shape)], dtype=np.intc)


def _f64(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float64)


def link2_ok(p1x, p1y, p2x, p2y, cx, cy, R, rho: float, m2, ok1) -> np.ndarray | None:
    """(N0, N1) bool of :func:`.grid.occupancy`'s link 2 (``ok1`` and every disc's clearance of
    the segment ``p1 -> p2`` above ``m2``), the numpy path's verdicts but where a clearance lies
    within rounding of ``m2``; None when no compiled code runs."""
    fns = _functions()
    if fns is None:
        return None
    N0, N1 = p2x.shape
    a = [_f64(x) for x in (p1x, p1y, p2x, p2y, cx, cy, R, m2)]
    o1 = np.ascontiguousarray(ok1, dtype=np.uint8)
    out = np.empty((N0, N1), dtype=np.bool_)
    fns["ftplan_link2_ok"](
        a[0].ctypes.data, a[1].ctypes.data, a[2].ctypes.data, a[3].ctypes.data, N0, N1, a[4].ctypes.data, a[5].ctypes.data,
        a[6].ctypes.data, len(a[6]), float(rho), a[7].ctypes.data, o1.ctypes.data, out.ctypes.data,
    )
    return out


def link3_candidates(ex, ey, m3, cx, cy, R, rho: float, L3: float) -> tuple[np.ndarray, np.ndarray] | None:
    """(elbow, disc) index pairs, row-major, that may satisfy ``hypot(c_p - e_k) <= (R_p + rho) +
    m3_k + L3`` (a superset: the caller applies the exact test); None when no compiled code runs."""
    fns = _functions()
    if fns is None:
        return None
    a = [_f64(x) for x in (ex, ey, m3, cx, cy, R)]
    K, P = len(a[0]), len(a[5])
    kk = np.empty(K * P, dtype=np.int64)
    pp = np.empty(K * P, dtype=np.int64)
    n = fns["ftplan_link3_candidates"](
        a[0].ctypes.data, a[1].ctypes.data, a[2].ctypes.data, K, a[3].ctypes.data, a[4].ctypes.data, a[5].ctypes.data, P,
        float(rho), float(L3), kk.ctypes.data, pp.ctypes.data,
    )
    return kk[:n], pp[:n]


def paint_link3(free: np.ndarray, pairs, pp, s0, half, lo2: float, h2: float, hi2: float, two_pi: float) -> bool:
    """Link 3 of :func:`.grid.occupancy`: rows ``pairs`` of ``free`` (C-contiguous bool (..., n2))
    set free but for the blocked intervals of every (row ``pp[k]``, start ``s0[k]``, half-width
    ``half[k]``) (module docstring); False (nothing done) when no compiled code runs or an input is
    not finite (the numpy path then decides)."""
    fns = _functions()
    if fns is None:
        return False
    a, b = _f64(s0), _f64(half)
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        return False
    assert free.dtype == np.bool_ and free.flags.c_contiguous
    p, k = _i64(pairs), _i64(pp)
    fns["ftplan_paint_link3"](
        free.ctypes.data, free.shape[-1], p.ctypes.data, len(p), k.ctypes.data, a.ctypes.data, b.ctypes.data, len(k),
        float(lo2), float(h2), float(hi2), float(two_pi), float(np.pi),
    )
    return True


class SliceReach:
    """Work arrays of :func:`slice_reach` for one grid (reused for the three joints)."""

    def __init__(self, free: np.ndarray, wrap: np.ndarray) -> None:
        self.free = np.ascontiguousarray(free)
        self.N = _i64(free.shape)
        self.wrap = _wrap_flags(free.shape, wrap)
        rows = free.size // min(free.shape)  # rows of a joint's layers: at most N_j N_a
        n = free.size // 2 + rows + 1  # runs: at most half the cells plus one per row (np.empty: pages touched as used)
        self.rs, self.re, self.up = (np.empty(n, dtype=np.int32) for _ in range(3))
        self.rb, self.rn = np.empty(rows, dtype=np.int32), np.empty(rows, dtype=np.int32)
        self.good = np.empty(n, dtype=np.uint8)


def slice_reach(work: SliceReach | None, F: np.ndarray, j: int, cells: list[np.ndarray], layers: Sequence[int]) -> np.ndarray | None:
    """Failure slices of joint j (module docstring): ``F`` (C-contiguous bool, the grid's shape)
    keeps the cells whose component holds a valid transversal; returns the (T,) bool valid flags of
    the transversals (``cells[t]``: wrapped (k, 3) indices of layer ``layers[t]`` of joint j), or
    None (F untouched) when no compiled code runs."""
    fns = _functions()
    if fns is None or work is None:
        return None
    assert F.dtype == np.bool_ and F.flags.c_contiguous and F.shape == work.free.shape
    T = len(cells)
    sizes = np.array([len(c) for c in cells], dtype=np.int64)
    tptr = _i64(np.concatenate([[0], np.cumsum(sizes)]))
    flat = _i64(np.ravel_multi_index(tuple(np.concatenate(cells).T), work.free.shape)) if T else np.zeros(0, np.int64)
    lay = np.asarray(layers, dtype=np.int64).reshape(-1)
    order = _i64(np.argsort(lay, kind="stable"))
    lptr = _i64(np.searchsorted(lay[order], np.arange(work.free.shape[j] + 1)))
    valid = np.zeros(T, dtype=np.uint8)
    fns["ftplan_slice_reach"](
        work.free.ctypes.data, F.ctypes.data, work.N.ctypes.data, j, work.wrap.ctypes.data, tptr.ctypes.data, flat.ctypes.data,
        order.ctypes.data, lptr.ctypes.data, work.rs.ctypes.data, work.re.ctypes.data, work.up.ctypes.data, work.rb.ctypes.data,
        work.rn.ctypes.data,
        work.good.ctypes.data, valid.ctypes.data,
    )
    return valid.astype(bool)


def reach_3d(F: np.ndarray, wrap: np.ndarray, seeds: np.ndarray, query: np.ndarray) -> np.ndarray | None:
    """(k,) bool: whether each ``query`` cell (k, 3) is in ``F`` and shares a 26-connected component
    of ``F`` (wrap-aware) with some ``seeds`` cell of F (runs along the last axis joined by union-find:
    module docstring); None when no compiled code runs."""
    fns = _functions()
    if fns is None:
        return None
    F = np.ascontiguousarray(F)
    N = _i64(F.shape)
    w = _wrap_flags(F.shape, wrap)
    s = _i64(np.ravel_multi_index(tuple(np.asarray(seeds).T), F.shape))
    q = _i64(np.ravel_multi_index(tuple(np.asarray(query).T), F.shape))
    rows = F.shape[0] * F.shape[1]
    n = F.size // 2 + rows + 1
    rs, re, up = (np.empty(n, dtype=np.int32) for _ in range(3))
    rb, rn = np.empty(rows, dtype=np.int32), np.empty(rows, dtype=np.int32)
    good = np.empty(n, dtype=np.uint8)
    out = np.zeros(len(q), dtype=np.uint8)
    fns["ftplan_reach_runs"](
        F.ctypes.data, N.ctypes.data, w.ctypes.data, s.ctypes.data, len(s), q.ctypes.data, len(q), rs.ctypes.data, re.ctypes.data,
        up.ctypes.data, rb.ctypes.data, rn.ctypes.data, good.ctypes.data, out.ctypes.data,
    )
    return out.astype(bool)

def bfs_parents(mask: np.ndarray, wrap: np.ndarray, src: np.ndarray, dst: np.ndarray) -> tuple[int, list[np.ndarray]] | None:
    """The search of :func:`.grid.bfs` between the sorted unique flat cells ``src`` and ``dst`` of
    ``mask``: (meeting cell or -1, the two int32 parent arrays, parents plus 2) as the numpy loop
    leaves them (module docstring); None when no compiled code runs or ``mask`` has more than 3
    axes."""
    fns = _functions()
    if fns is None or mask.ndim > 3 or mask.size >= 2**31:
        return None
    m = np.ascontiguousarray(mask)
    shape = _i64(m.shape)
    w = np.array([bool(x) for x in wrap], dtype=np.intc)
    f0 = np.empty(m.size, dtype=np.int32)
    f1 = np.empty(m.size, dtype=np.int32)
    f0[: len(src)] = src
    f1[: len(dst)] = dst
    par = [np.zeros(m.size, dtype=np.int32), np.zeros(m.size, dtype=np.int32)]
    nw = np.empty(m.size, dtype=np.int32)
    co = np.empty(3 * m.size, dtype=np.int32)
    meet = fns["ftplan_bfs"](
        m.ctypes.data, m.ndim, shape.ctypes.data, w.ctypes.data, f0.ctypes.data, len(src), f1.ctypes.data, len(dst),
        par[0].ctypes.data, par[1].ctypes.data, nw.ctypes.data, co.ctypes.data,
    )
    return int(meet), par
