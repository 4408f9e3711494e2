"""Compiled loops of the complete method's grid (:mod:`ftplan.solver.planning.grid`) through
:func:`ftplan.solver.compiled.library`, each with the same result as the numpy path it replaces
(integers and booleans only: no floating-point operation is moved into C).

- :func:`paint_rows`: the link-3 stage of :func:`.grid.occupancy`.  Row ``r`` of the grid
  ``(theta_0, theta_1)`` pair ``pairs[r]`` is set free, then every blocked interval
  ``[klo, khi]`` (cell indices of ``theta_2``, inclusive) of that row is cleared.  The numpy path
  counts interval starts minus ends and takes ``cumsum > 0``: a cell is blocked iff some interval
  holds it, which is what clearing the intervals one by one gives.
- :func:`slice_reach`: the failure slices of one locked joint j (complete method, steps 3-4).  The
  numpy path labels the free cells of every layer of joint j (8-connected in the other two joints,
  merged across the seams of continuous joints), keeps a transversal iff its cells are all free and
  carry one label, and keeps the free cells whose label holds a kept transversal.  Here the
  component of a transversal's first cell is flood-filled (unless an earlier transversal filled
  it), the transversal kept iff all its cells are free and in that fill; components without a
  transversal are never visited (they cannot be goal-reaching).  Same connectivity (the 8
  neighbours in the layer, indices of a wrapping axis taken modulo its size when it has at least 3
  cells, as the seam merge of :func:`.grid.label` does), hence the same components, kept
  transversals and cells.
- :func:`reach_3d`: the connectivity test of the search (step 6): which start cells share a
  26-connected (wrap-aware) component of F with some goal cell.  The numpy path labels all of F;
  here the components of the goal cells are flood-filled and the start cells looked up.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence

import numpy as np

from ..compiled import library

__all__ = ["paint_rows", "reach_3d", "slice_reach"]

_SOURCE = r"""
#include <stdint.h>
#include <string.h>

/* rows pairs[r] of free (each n2 cells) set to 1, then the intervals [klo, khi] of row rows[k] cleared */
void ftplan_paint_rows(uint8_t* free, long long n2, const long long* pairs, long long R, const long long* rows,
                       const long long* klo, const long long* khi, long long K) {
  long long r, k;
  for (r = 0; r < R; ++r) memset(free + pairs[r] * n2, 1, (size_t)n2);
  for (k = 0; k < K; ++k) {
    if (klo[k] > khi[k]) continue;
    memset(free + pairs[rows[k]] * n2 + klo[k], 0, (size_t)(khi[k] - klo[k] + 1));
  }
}

/* one step along an axis of n cells: index i + d, wrapped when w, else -1 outside */
static long long step(long long i, int d, long long n, int w) {
  long long k = i + d;
  if (k < 0) return w ? k + n : -1;
  if (k >= n) return w ? k - n : -1;
  return k;
}

/* flood fill of the free cells 8-connected to c0 in its layer of joint j, labelled id */
static void fill2(const uint8_t* free, int32_t* lab, int32_t* stack, long long c0, int32_t id, long long base,
                  long long Na, long long Nb, long long sa, long long sb, int wa, int wb) {
  long long top = 0;
  lab[c0] = id;
  stack[top++] = (int32_t)(((c0 / sa) % Na) * Nb + (c0 / sb) % Nb);
  while (top) {
    long long e = stack[--top], ia = e / Nb, ib = e % Nb;
    int da, db;
    for (da = -1; da <= 1; ++da) {
      long long na = step(ia, da, Na, wa);
      if (na < 0) continue;
      for (db = -1; db <= 1; ++db) {
        long long nb, f;
        if (!da && !db) continue;
        nb = step(ib, db, Nb, wb);
        if (nb < 0) continue;
        f = base + na * sa + nb * sb;
        if (free[f] && !lab[f]) {
          lab[f] = id;
          stack[top++] = (int32_t)(na * Nb + nb);
        }
      }
    }
  }
}

/* failure slices of joint j: valid[t] for every transversal (cells tcells[tptr[t]:tptr[t+1]], flat
   wrapped indices of one layer), F[c] &= (c's component holds a valid transversal); lab (all zero on
   entry and exit), stack (a layer's cells), good (T + 1, zero) are work arrays */
void ftplan_slice_reach(const uint8_t* free, uint8_t* F, const long long* N, int j, const int* wrap,
                        const long long* tptr, const long long* tcells, long long T, int32_t* lab, int32_t* stack,
                        uint8_t* good, uint8_t* valid) {
  long long s[3], total = N[0] * N[1] * N[2], c, t, k;
  int a = j == 0 ? 1 : 0, b = j == 2 ? 1 : 2;
  int32_t next = 0;
  s[0] = N[1] * N[2];
  s[1] = N[2];
  s[2] = 1;
  for (t = 0; t < T; ++t) {
    int ok = 1;
    int32_t id;
    valid[t] = 0;
    if (tptr[t] >= tptr[t + 1]) continue;
    for (k = tptr[t]; k < tptr[t + 1]; ++k)
      if (!free[tcells[k]]) { ok = 0; break; }
    if (!ok) continue;
    c = tcells[tptr[t]];
    if (!lab[c])
      fill2(free, lab, stack, c, ++next, ((c / s[j]) % N[j]) * s[j], N[a], N[b], s[a], s[b], wrap[a], wrap[b]);
    id = lab[c];
    for (k = tptr[t]; k < tptr[t + 1]; ++k)
      if (lab[tcells[k]] != id) { ok = 0; break; }
    if (ok) { valid[t] = 1; good[id] = 1; }
  }
  for (c = 0; c < total; ++c) {
    if (F[c]) F[c] = good[lab[c]];
    lab[c] = 0;
  }
}

/* vis[c] = 1 for the cells of F 26-connected (wrap-aware) to a seed cell of F; stack: F's size */
void ftplan_reach_3d(const uint8_t* F, const long long* N, const int* wrap, const long long* seeds, long long S,
                     uint8_t* vis, int32_t* stack) {
  long long top = 0, k, n1n2 = N[1] * N[2];
  for (k = 0; k < S; ++k) {
    long long c = seeds[k];
    if (F[c] && !vis[c]) { vis[c] = 1; stack[top++] = (int32_t)c; }
  }
  while (top) {
    long long e = stack[--top], i0 = e / n1n2, i1 = (e / N[2]) % N[1], i2 = e % N[2];
    int d0, d1, d2;
    for (d0 = -1; d0 <= 1; ++d0) {
      long long m0 = step(i0, d0, N[0], wrap[0]);
      if (m0 < 0) continue;
      for (d1 = -1; d1 <= 1; ++d1) {
        long long m1 = step(i1, d1, N[1], wrap[1]);
        if (m1 < 0) continue;
        for (d2 = -1; d2 <= 1; ++d2) {
          long long m2, f;
          if (!d0 && !d1 && !d2) continue;
          m2 = step(i2, d2, N[2], wrap[2]);
          if (m2 < 0) continue;
          f = m0 * n1n2 + m1 * N[2] + m2;
          if (F[f] && !vis[f]) { vis[f] = 1; stack[top++] = (int32_t)f; }
        }
      }
    }
  }
}
"""

_VP, _LL, _INT = ctypes.c_void_p, ctypes.c_longlong, ctypes.c_int
_SIGS = {
    "ftplan_paint_rows": [_VP, _LL, _VP, _LL, _VP, _VP, _VP, _LL],
    "ftplan_slice_reach": [_VP, _VP, _VP, _INT, _VP, _VP, _VP, _LL, _VP, _VP, _VP, _VP],
    "ftplan_reach_3d": [_VP, _VP, _VP, _VP, _LL, _VP, _VP],
}
_FNS: dict[int, tuple[ctypes.CDLL, dict[str, ctypes._CFuncPtr]]] = {}


def _functions() -> dict[str, ctypes._CFuncPtr] | None:
    lib = library("complete_grid", _SOURCE)
    if lib is None:
        return None
    got = _FNS.get(id(lib))
    if got is None or got[0] is not lib:
        fns = {}
        for name, sig in _SIGS.items():
            fn = getattr(lib, name)
            fn.argtypes = sig
            fn.restype = None
            fns[name] = fn
        got = _FNS[id(lib)] = (lib, fns)
    return got[1]


def available() -> bool:
    """Whether the compiled loops run (else the callers take their numpy paths)."""
    return _functions() is not None


def _i64(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.int64)


def _wrap_flags(shape: Sequence[int], wrap: np.ndarray) -> np.ndarray:
    """Per axis: indices taken modulo the size (a continuous joint of at least 3 cells, as in
    :func:`.grid.label`'s seam merge)."""
    return np.array([bool(w) and n >= 3 for w, n in zip(wrap, shape)], dtype=np.intc)


def paint_rows(free: np.ndarray, pairs: np.ndarray, rows: np.ndarray, klo: np.ndarray, khi: np.ndarray) -> bool:
    """Rows ``pairs`` of ``free`` (C-contiguous bool (..., n2), viewed as rows of n2 cells) set to
    True except the cells ``klo[k] .. khi[k]`` of row ``pairs[rows[k]]``; False (nothing done) when
    no compiled code runs."""
    fns = _functions()
    if fns is None:
        return False
    assert free.dtype == np.bool_ and free.flags.c_contiguous
    p, r, lo, hi = _i64(pairs), _i64(rows), _i64(klo), _i64(khi)
    fns["ftplan_paint_rows"](free.ctypes.data, free.shape[-1], p.ctypes.data, len(p), r.ctypes.data, lo.ctypes.data, hi.ctypes.data, len(r))
    return True


class SliceReach:
    """Work arrays of :func:`slice_reach` for one grid (reused for the three joints)."""

    def __init__(self, free: np.ndarray, wrap: np.ndarray) -> None:
        self.free = np.ascontiguousarray(free)
        self.N = _i64(free.shape)
        self.wrap = _wrap_flags(free.shape, wrap)
        self.lab = np.zeros(free.size, dtype=np.int32)
        self.stack = np.empty(max(free.size // min(free.shape), 1), dtype=np.int32)


def slice_reach(work: SliceReach, F: np.ndarray, j: int, cells: list[np.ndarray]) -> np.ndarray | None:
    """Failure slices of joint j (module docstring): ``F`` (C-contiguous bool, the grid's shape)
    keeps the cells whose component holds a valid transversal; returns the (T,) bool valid flags of
    the transversals (``cells[t]``: wrapped (k, 3) indices of one layer of joint j), or None (F
    untouched) when no compiled code runs."""
    fns = _functions()
    if fns is None:
        return None
    assert F.dtype == np.bool_ and F.flags.c_contiguous and F.shape == work.free.shape
    T = len(cells)
    sizes = np.array([len(c) for c in cells], dtype=np.int64)
    tptr = _i64(np.concatenate([[0], np.cumsum(sizes)]))
    flat = _i64(np.ravel_multi_index(tuple(np.concatenate(cells).T), work.free.shape)) if T else np.zeros(0, np.int64)
    good = np.zeros(T + 1, dtype=np.uint8)
    valid = np.zeros(T, dtype=np.uint8)
    fns["ftplan_slice_reach"](
        work.free.ctypes.data, F.ctypes.data, work.N.ctypes.data, j, work.wrap.ctypes.data, tptr.ctypes.data, flat.ctypes.data, T,
        work.lab.ctypes.data, work.stack.ctypes.data, good.ctypes.data, valid.ctypes.data,
    )
    return valid.astype(bool)


def reach_3d(F: np.ndarray, wrap: np.ndarray, seeds: np.ndarray, query: np.ndarray) -> np.ndarray | None:
    """(k,) bool: whether each ``query`` cell (k, 3) shares a 26-connected component of ``F``
    (wrap-aware) with some ``seeds`` cell of F; None when no compiled code runs."""
    fns = _functions()
    if fns is None:
        return None
    F = np.ascontiguousarray(F)
    N = _i64(F.shape)
    w = _wrap_flags(F.shape, wrap)
    s = _i64(np.ravel_multi_index(tuple(np.asarray(seeds).T), F.shape))
    vis = np.zeros(F.size, dtype=np.uint8)
    stack = np.empty(F.size, dtype=np.int32)
    fns["ftplan_reach_3d"](F.ctypes.data, N.ctypes.data, w.ctypes.data, s.ctypes.data, len(s), vis.ctypes.data, stack.ctypes.data)
    return vis[np.ravel_multi_index(tuple(np.asarray(query).T), F.shape)].astype(bool)
