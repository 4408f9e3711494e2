"""The hyperplane crossings of :func:`ftplan.solver.planning.steps.crossings_many` as a compiled C
loop (:func:`ftplan.solver.compiled.library`), with the same result bit for bit.

For a polyline ``values`` (N,) of joint i and levels ``v_r`` (R,) [rad]: the lifts
``k0 = ceil((lo - v) / 2 pi) .. k1 = floor((hi - v) / 2 pi)`` (``lo``, ``hi`` the polyline's range;
k = 0 only, when ``lo <= v <= hi``, for a limited joint) give the lines ``L = v + (2 pi) k``.  A
line crosses at sample z where ``values[z] = L`` (position z) and on segment s where
``d0 d1 < 0`` with ``d0 = values[s] - L``, ``d1 = values[s + 1] - L`` (position ``s + d0 / (d0 -
d1)``); only lines strictly between the segment's two values are tested (found by binary search in
the sorted lines; in floating point ``x - L > 0`` iff ``x > L``, so no other line passes the test).
The events ``(r, position, k)`` are sorted by r, position, k and repeats dropped.  Every value is
one IEEE operation of the numpy path on the same operands (compiled with ``-ffp-contract=off``,
without fast-math), the searches and the sort compare exactly, so both paths return the same
arrays (tests/test_surface_fast.py compares them).  Non-finite input takes the numpy path.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable

import numpy as np

from ..compiled import c_functions

__all__ = ["crossings_native"]

_SOURCE = r"""
#include <math.h>
#include <stdlib.h>

typedef struct { double L; long long r, k; } ftplan_line;
typedef struct { long long r; double p; long long k; } ftplan_event;

static int ftplan_event_cmp(const void* x, const void* y) {
  const ftplan_event* a = (const ftplan_event*)x;
  const ftplan_event* b = (const ftplan_event*)y;
  if (a->r != b->r) return a->r < b->r ? -1 : 1;
  if (a->p != b->p) return a->p < b->p ? -1 : 1;
  if (a->k != b->k) return a->k < b->k ? -1 : 1;
  return 0;
}

/* lines sorted by L: a bottom-up merge sort with the comparison inline (the order among equal L
   does not matter: the events are sorted again by (r, p, k)); 1 when memory ran out */
static int ftplan_sort_lines(ftplan_line* a, long long n) {
  long long w, i, l, r, e, o;
  ftplan_line* buf = (ftplan_line*)malloc((size_t)(n ? n : 1) * sizeof(ftplan_line));
  ftplan_line *src = a, *dst = buf, *t;
  if (!buf) return 1;
  for (w = 1; w < n; w *= 2) {
    for (i = 0; i < n; i += 2 * w) {
      l = i, r = i + w < n ? i + w : n, e = i + 2 * w < n ? i + 2 * w : n, o = i;
      {
        long long m = r;
        while (l < m && r < e) dst[o++] = src[r].L < src[l].L ? src[r++] : src[l++];
        while (l < m) dst[o++] = src[l++];
        while (r < e) dst[o++] = src[r++];
      }
    }
    t = src, src = dst, dst = t;
  }
  if (src != a)
    for (i = 0; i < n; ++i) a[i] = src[i];
  free(buf);
  return 0;
}

/* first index with lines[j].L > x (strict: 1) or >= x (strict: 0) */
static long long ftplan_bound(const ftplan_line* lines, long long n, double x, int strict) {
  long long lo = 0, hi = n;
  while (lo < hi) {
    long long mid = lo + (hi - lo) / 2;
    int before = strict ? (lines[mid].L <= x) : (lines[mid].L < x);
    if (before) lo = mid + 1; else hi = mid;
  }
  return lo;
}

static int ftplan_push(ftplan_event** ev, long long* n, long long* cap, long long r, double p, long long k) {
  if (*n == *cap) {
    long long c = *cap ? 2 * *cap : 256;
    ftplan_event* grown = (ftplan_event*)realloc(*ev, (size_t)c * sizeof(ftplan_event));
    if (!grown) return 1;
    *ev = grown;
    *cap = c;
  }
  (*ev)[*n].r = r;
  (*ev)[*n].p = p;
  (*ev)[*n].k = k;
  ++*n;
  return 0;
}

/* the lifts k0..k1 of a level v whose lines v + 2 pi k meet the polyline's range [lo, hi] (a limited
   joint: k = 0 only, when lo <= v <= hi; none: k1 < k0) */
static void ftplan_lifts(double v, double lo, double hi, int continuous, double twopi, long long* k0, long long* k1) {
  if (continuous) {
    *k0 = (long long)ceil((lo - v) / twopi);
    *k1 = (long long)floor((hi - v) / twopi);
  } else {
    *k0 = 0;
    *k1 = (lo <= v && v <= hi) ? 0 : -1;
  }
}

/* Returns the number of events (after dropping repeats), the first min(count, cap) written to
   out_r, out_p, out_k; -1 when memory ran out. */
long long ftplan_crossings(const double* values, long long N, const double* levels, long long R, int continuous,
                           double twopi, long long cap, long long* out_r, double* out_p, long long* out_k) {
  long long i, j, z, s, n_lines = 0, n_ev = 0, ev_cap = 0, m;
  double lo = values[0], hi = values[0];
  ftplan_line* lines;
  ftplan_event* ev = 0;
  for (i = 1; i < N; ++i) {
    if (values[i] < lo) lo = values[i];
    if (values[i] > hi) hi = values[i];
  }
  for (i = 0; i < R; ++i) {
    long long k0, k1;
    ftplan_lifts(levels[i], lo, hi, continuous, twopi, &k0, &k1);
    if (k1 >= k0) n_lines += k1 - k0 + 1;
  }
  lines = (ftplan_line*)malloc((size_t)(n_lines ? n_lines : 1) * sizeof(ftplan_line));
  if (!lines) return -1;
  n_lines = 0;
  for (i = 0; i < R; ++i) {
    long long k0, k1, k;
    ftplan_lifts(levels[i], lo, hi, continuous, twopi, &k0, &k1);
    for (k = k0; k <= k1; ++k) {
      lines[n_lines].L = levels[i] + twopi * (double)k;
      lines[n_lines].r = i;
      lines[n_lines].k = k;
      ++n_lines;
    }
  }
  if (ftplan_sort_lines(lines, n_lines)) { free(lines); return -1; }
  for (z = 0; z < N; ++z) { /* zeros: lines equal to a sample value */
    long long a = ftplan_bound(lines, n_lines, values[z], 0), b = ftplan_bound(lines, n_lines, values[z], 1);
    for (j = a; j < b; ++j)
      if (ftplan_push(&ev, &n_ev, &ev_cap, lines[j].r, (double)z, lines[j].k)) { free(lines); free(ev); return -1; }
  }
  for (s = 0; s + 1 < N; ++s) { /* sign changes: lines strictly inside the segment's range */
    double a = values[s], b = values[s + 1];
    double mn = a < b ? a : b, mx = a < b ? b : a;
    long long first = ftplan_bound(lines, n_lines, mn, 1), last = ftplan_bound(lines, n_lines, mx, 0);
    for (j = first; j < last; ++j) {
      double d0 = a - lines[j].L, d1 = b - lines[j].L;
      if (d0 * d1 < 0)
        if (ftplan_push(&ev, &n_ev, &ev_cap, lines[j].r, (double)s + d0 / (d0 - d1), lines[j].k)) { free(lines); free(ev); return -1; }
    }
  }
  free(lines);
  /* sort by (r, p, k): a counting sort by r (0 <= r < R), then each level's few events by (p, k)
     by insertion (the order is total up to repeats, which are dropped: any sort gives it) */
  {
    long long* start = (long long*)calloc((size_t)R + 1, sizeof(long long));
    ftplan_event* sorted = (ftplan_event*)malloc((size_t)(n_ev ? n_ev : 1) * sizeof(ftplan_event));
    if (!start || !sorted) { free(start); free(sorted); free(ev); return -1; }
    for (i = 0; i < n_ev; ++i) ++start[ev[i].r + 1];
    for (i = 0; i < R; ++i) start[i + 1] += start[i];
    for (i = 0; i < n_ev; ++i) sorted[start[ev[i].r]++] = ev[i];
    free(ev);
    ev = sorted;
    for (i = 1; i < n_ev; ++i) { /* insertion within each level's run (the runs are in order of r) */
      ftplan_event x = ev[i];
      for (j = i; j > 0 && ev[j - 1].r == x.r && ftplan_event_cmp(&ev[j - 1], &x) > 0; --j) ev[j] = ev[j - 1];
      ev[j] = x;
    }
    free(start);
  }
  m = 0;
  for (i = 0; i < n_ev; ++i) {
    if (m && ev[i].r == ev[m - 1].r && ev[i].p == ev[m - 1].p && ev[i].k == ev[m - 1].k) continue;
    ev[m++] = ev[i];
  }
  for (i = 0; i < m && i < cap; ++i) {
    out_r[i] = ev[i].r;
    out_p[i] = ev[i].p;
    out_k[i] = ev[i].k;
  }
  free(ev);
  return m;
}
"""

_VP, _LL = ctypes.c_void_p, ctypes.c_longlong
_SIG = {"ftplan_crossings": ([_VP, _LL, _VP, _LL, ctypes.c_int, ctypes.c_double, _LL, _VP, _VP, _VP], _LL)}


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
