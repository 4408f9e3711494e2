"""The 1-D tracer's step loop as compiled C: many predictor-corrector steps in one call.

The tracer (:func:`ftplan.solver.manifolds._trace_direction`) walks a self-motion curve in blocks of
``B`` = :data:`~ftplan.solver.kinematics.TRACE_CHUNK` steps of :attr:`Kinematics.null_step
<ftplan.solver.kinematics.Kinematics.null_step>` and, after each block, checks the block for the
events that end the walk: a non-finite state (singular Jacobian), a jump ``|theta_k - theta_{k-1}|
> 3h`` (the corrector changed branch), a return to the start (``|theta_k - theta_0| <= h (1 +
1e-9)`` after at least 3 steps, continuous joints wrapped) or a limited joint outside its limits.
Those checks are a few dozen numpy calls per block, which cost more than the block's arithmetic.

:func:`drive` runs the steps here, in C, from the compiled step of the same CasADi function: each
step is the same generated code as a step of the chunk (``mapaccum`` calls the step's code once per
step), so the states have the same bits.  After every block it tests the block's states against the
same four events with *looser* thresholds (``3h (1 - 1e-6)``, ``h (1 + 1e-9)(1 + 1e-6)``, the
limits themselves, any non-finite component): a block with no such flag has none of the tracer's
events (each loose test holds wherever the tracer's holds, whatever the last-bit rounding of the
norms), so the tracer may append it unchecked.  A flagged block gets the tracer's own test
(:func:`ftplan.solver.manifolds._block_event`: the same priorities, the same elementwise
arithmetic, the norms summed in C's order) wherever each distance is further than a relative
1e-12 from its threshold, far more than the few ulps the two summation orders can differ by; a
false alarm lets the loop go on, an event ends it, and a distance within that band hands the
block back to the tracer, which tests it with numpy.  The tracer's answer is therefore the one it
gives on the chunk path, bit for bit (tests/test_compiled.py compares both, and the C test with
``_block_event`` block by block).
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable

import numpy as np

__all__ = ["TRACE_DRIVER_C", "drive", "near_polyline_native"]

#: the wrap of continuous joints' differences in both C sources below
_WRAP_C = r"""
#include <math.h>
/* x wrapped to [-pi, pi): the operations of robots.base.wrap_angle */
static double ftplan_wrap(double x) { return x - 6.283185307179586 * floor((x + 3.141592653589793) * (0.5 / 3.141592653589793)); }
"""

#: appended to the compiled :attr:`null_step` (``%(name)s`` is its C name; see
#: :func:`ftplan.solver.compiled.kernel`)
TRACE_DRIVER_C = _WRAP_C + r"""
/* |x - t| within a relative 1e-12 of t: a test of x against t that the caller's numpy arithmetic
   (the same terms, perhaps summed in another order: a few ulps apart) might decide otherwise */
static int ftplan_near(double x, double t) { return fabs(x - t) <= 1e-12 * fabs(t); }

/* The tracer's exact test of one flagged block (manifolds._trace_direction), columns b0..b0+B-1
   of out, prev the theta before the block: returns 1 (a non-finite state first at column
   *idx), 2 (a jump |theta_c - theta_{c-1}| > jump_x first at *idx), 3 (a limited joint outside
   its limits first at *idx, before any return to the start), 4 (a return to the start,
   |wrap(theta_c - theta0)| <= close_x after travelled0 + c + 1 >= 3 steps, *idx the samples kept:
   c + 1 when that distance exceeds keep_x, else c), 0 (none) or -1 when a distance lies within
   ftplan_near of its threshold (the caller decides the block).  The priorities are the
   tracer's: non-finite, then jump, then whichever of limit and return comes first. */
static int ftplan_block_event(const casadi_real* out, long long kmax, long long b0, long long B, long long n, const casadi_real* prev,
                              const casadi_real* th0, const casadi_real* lo, const casadi_real* hi, const long long* cont,
                              long long travelled0, double jump_x, double close_x, double keep_x, long long* idx) {
  long long c, i, first_jump = -1, first_close = B, first_out = B;
  double d_close = 0.0;
  for (c = 0; c < B; ++c)
    for (i = 0; i < 2 * n; ++i)
      if (!isfinite(out[i * kmax + b0 + c])) { *idx = c; return 1; }
  for (c = 0; c < B; ++c) {
    double jj = 0.0, dd = 0.0, dj, d;
    int inside = 1;
    for (i = 0; i < n; ++i) {
      double x = out[i * kmax + b0 + c], xp = c ? out[i * kmax + b0 + c - 1] : prev[i], d0 = x - th0[i];
      dj = x - xp;
      jj += dj * dj;
      if (cont[i]) d0 = ftplan_wrap(d0);
      else if (!(x >= lo[i] && x <= hi[i])) inside = 0;
      dd += d0 * d0;
    }
    dj = sqrt(jj), d = sqrt(dd);
    if (ftplan_near(dj, jump_x)) return -1;
    if (dj > jump_x && first_jump < 0) first_jump = c;
    if (travelled0 + b0 + c + 1 >= 3) {
      if (ftplan_near(d, close_x)) return -1;
      if (d <= close_x && first_close == B) first_close = c, d_close = d;
    }
    if (!inside && first_out == B) first_out = c;
  }
  if (first_jump >= 0) { *idx = first_jump; return 2; }
  if (first_out < first_close) { *idx = first_out; return 3; }
  if (first_close < B) {
    if (ftplan_near(d_close, keep_x)) return -1;
    *idx = d_close > keep_x ? first_close + 1 : first_close;
    return 4;
  }
  return 0;
}

/* Steps s_{k+1} = step(s_k, xp, h) for k = 0, 1, ..., writing s_1, s_2, ... as the columns of
   out (ns rows of kmax values: out[i * kmax + k] is component i of s_{k+1}, the layout of the
   chunk's (ns, B) output), in blocks of B steps (kmax a multiple of B).  theta = the first n of a
   state.  A block is flagged when a state in it has a non-finite component, |theta_k -
   theta_{k-1}| > jump, |wrap(theta_k - theta0)| <= close once travelled0 + k >= 3 (k from 1), or
   a limited joint (cont[i] == 0) outside [lo_i, hi_i] (loose thresholds: an unflagged block holds
   none of the tracer's events).  A flagged block gets the tracer's exact test
   (ftplan_block_event): an event, or an undecided test, ends the loop after that block with
   info = {code, index}; a false alarm lets it go on.  Returns the number of steps written (info
   = {0, 0} when the loop reached kmax with no event), or -1 when the step function fails. */
long long ftplan_trace_drive(const casadi_real* s0, const casadi_real* xp, casadi_real h, long long n, long long kmax,
                             long long B, long long travelled0, const casadi_real* th0, const casadi_real* lo,
                             const casadi_real* hi, const long long* cont, casadi_real jump, casadi_real close,
                             casadi_real* out, casadi_int* iw, casadi_real* w, casadi_real jump_x, casadi_real close_x,
                             casadi_real keep_x, long long* info) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  long long k, i, ns = 2 * n;
  %(name)s_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  info[0] = 0, info[1] = 0;
  {
    const casadi_real* arg[sz_arg > 3 ? sz_arg : 3];
    casadi_real* res[sz_res > 1 ? sz_res : 1];
    casadi_real buf[2][ns], before[ns];
    int flagged = 0;
    for (i = 0; i < ns; ++i) buf[0][i] = s0[i], before[i] = s0[i];
    for (k = 0; k < kmax; ++k) {
      const casadi_real* prev = buf[k & 1];
      casadi_real* cur = buf[(k + 1) & 1];
      double jj = 0.0, dd = 0.0;
      arg[0] = prev;
      arg[1] = xp;
      arg[2] = &h;
      res[0] = cur;
      if (%(name)s(arg, res, iw, w, 0)) return -1;
      for (i = 0; i < ns; ++i) {
        out[i * kmax + k] = cur[i];
        if (!isfinite(cur[i])) flagged = 1;
      }
      for (i = 0; i < n; ++i) {
        double dj = cur[i] - prev[i], d0 = cur[i] - th0[i];
        jj += dj * dj;
        if (cont[i]) d0 = ftplan_wrap(d0);
        else if (!(cur[i] >= lo[i] && cur[i] <= hi[i])) flagged = 1;
        dd += d0 * d0;
      }
      if (sqrt(jj) > jump) flagged = 1;
      if (travelled0 + k + 1 >= 3 && sqrt(dd) <= close) flagged = 1;
      if ((k + 1) %% B == 0) {
        if (flagged) {
          long long idx = 0;
          int code = ftplan_block_event(out, kmax, k + 1 - B, B, n, before, th0, lo, hi, cont, travelled0, jump_x, close_x, keep_x, &idx);
          if (code) {
            info[0] = code, info[1] = idx;
            return k + 1;
          }
          flagged = 0;
        }
        for (i = 0; i < ns; ++i) before[i] = cur[i];
      }
    }
    return kmax;
  }
}
"""

_FNS: dict[int, tuple[ctypes.CDLL, Callable[..., int]]] = {}


def _function(lib: ctypes.CDLL) -> Callable[..., int]:
    """``ftplan_trace_drive`` of a :attr:`null_step` kernel's library, typed (once per library)."""
    got = _FNS.get(id(lib))
    if got is None or got[0] is not lib:
        fn = lib.ftplan_trace_drive
        vp, ll, d = ctypes.c_void_p, ctypes.c_longlong, ctypes.c_double
        fn.argtypes = [vp, vp, d, ll, ll, ll, ll, vp, vp, vp, vp, d, d, vp, vp, vp, d, d, d, vp]
        fn.restype = ll
        got = _FNS[id(lib)] = (lib, fn)
    return got[1]


def drive(
    kernel,
    s0: np.ndarray,
    xp: np.ndarray,
    h: float,
    kmax: int,
    block: int,
    travelled0: int,
    theta0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    continuous: np.ndarray,
) -> tuple[np.ndarray, int, int] | None:
    """The steps from ``s0`` = [theta; t_prev] at step ``h`` [rad] up to the tracer's first event:
    ``(states, code, index)``, states (2n, k) one column per step, ``k <= kmax`` a multiple of
    ``block``; ``travelled0`` steps were taken before ``s0``.  ``code`` (module docstring): 0 no
    event in any of the k steps (k = kmax); 1 a non-finite state, 2 a jump, 3 a joint limit, each
    first at column ``index`` of the last block; 4 a return to the start, ``index`` the last
    block's samples kept; -1 the last block is for the caller to test.  ``kernel`` is the compiled
    :attr:`null_step` with :data:`TRACE_DRIVER_C`; None if its step failed (the caller then takes
    the chunk path)."""
    n = len(theta0)
    fn = _function(kernel.lib)
    out = np.empty((2 * n, kmax))
    info = np.zeros(2, dtype=np.int64)
    _, _, _, _, (_, _, iw, w) = kernel._work()
    args = [np.ascontiguousarray(a, dtype=np.float64) for a in (s0, xp, theta0, lower, upper)]
    cont = np.ascontiguousarray(continuous, dtype=np.int64)
    k = fn(
        args[0].ctypes.data, args[1].ctypes.data, float(h), n, kmax, block, travelled0,
        args[2].ctypes.data, args[3].ctypes.data, args[4].ctypes.data, cont.ctypes.data,
        3 * h * (1 - 1e-6), h * (1 + 1e-9) * (1 + 1e-6), out.ctypes.data, iw.ctypes.data, w.ctypes.data,
        3 * h, h * (1 + 1e-9), 1e-3 * h, info.ctypes.data,
    )  # fmt: skip
    if k < 0:
        return None
    return out[:, :k], int(info[0]), int(info[1])


# --------------------------------------------------------------------------------------------
# which points lie on a traced curve
# --------------------------------------------------------------------------------------------

_NEAR_SOURCE = _WRAP_C + r"""
/* The distance from p to segment i of the polyline through the samples s_0..s_{N-1} (closed: also
   s_{N-1} -> s_0), with a = s_i, ab = wrap(s_{i+1} - s_i), ap = wrap(p - a) (wrap on continuous
   joints, cont[c] != 0, to [-pi, pi)):  t = clip(ap.ab / max(ab.ab, 1e-300), 0, 1),
   d_i = |ap - t ab|  (N == 1: d = |wrap(p - s_0)|). */
static double seg_dist(const double* p, const double* S, long long N, long long n, long long i, const long long* cont) {
  const double* a = S + i * n;
  const double* b = S + ((i + 1) % N) * n;
  double ap[16], ab[16], aa = 0.0, pb = 0.0, t, s = 0.0;
  long long c;
  for (c = 0; c < n; ++c) {
    double u = p[c] - a[c], v = N == 1 ? 0.0 : b[c] - a[c];
    if (cont[c]) {
      u = ftplan_wrap(u);
      v = ftplan_wrap(v);
    }
    ap[c] = u;
    ab[c] = v;
    aa += v * v;
    pb += u * v;
  }
  t = N == 1 ? 0.0 : pb / (aa > 1e-300 ? aa : 1e-300);
  t = t > 0.0 ? t : 0.0;
  t = t < 1.0 ? t : 1.0;
  for (c = 0; c < n; ++c) {
    double e = ap[c] - t * ab[c];
    s += e * e;
  }
  return sqrt(s);
}

/* For each point p_j (k of them, n values each): out_j = 1 when some d_i < thr - guard, 0 when
   every d_i > thr + guard, -1 otherwise (the caller decides those points with its own
   arithmetic).  The segments are visited in order, skipping those that cannot come near: with
   |ap_i| the (wrapped) distance from p to the sample s_i and c_i the polyline's length up to s_i,
   every point of a segment i' >= i is within c_{i'+1} - c_i of s_i along the polyline, so
   d_{i'} >= |ap_i| - (c_{i'+1} - c_i) (the triangle inequality of the wrapped distance); the
   segments i' with c_{i'+1} - c_i < |ap_i| - thr - 2 guard are passed over (then d_{i'} >
   thr + guard, rounding included: the sums' rounding is far below guard).  The verdict does not
   depend on the order the segments are visited in.  Returns 1 on success, 0 without samples or when
   out of memory. */
#include <stdlib.h>
int ftplan_near_polyline(const double* P, long long k, const double* S, long long N, long long n, int closed,
                         const long long* cont, double thr, double guard, signed char* out) {
  const double pi = 3.141592653589793;
  long long j, i, c, segs = N == 1 ? 1 : (closed ? N : N - 1);
  double* cum;
  if (N < 1) return 0; /* no samples: the caller decides */
  cum = malloc(sizeof(double) * (size_t)(segs + 1));
  if (!cum) return 0;
  cum[0] = 0.0;
  for (i = 0; i < segs; ++i) {
    double s = 0.0;
    if (N > 1)
      for (c = 0; c < n; ++c) {
        double v = S[((i + 1) % N) * n + c] - S[i * n + c];
        if (cont[c]) v = ftplan_wrap(v);
        s += v * v;
      }
    cum[i + 1] = cum[i] + sqrt(s);
  }
  for (j = 0; j < k; ++j) {
    const double* p = P + j * n;
    int verdict = 0;
    i = 0;
    while (i < segs && verdict != 1) {
      double s = 0.0, need, d;
      for (c = 0; c < n; ++c) {
        double u = p[c] - S[i * n + c];
        if (cont[c] && (u >= pi || u < -pi)) u = ftplan_wrap(u);
        s += u * u;
      }
      need = sqrt(s) - (thr + 2.0 * guard);
      if (cum[i + 1] - cum[i] < need) { /* segment i is far: pass every segment i' with c_{i'+1} < c_i + need */
        long long lo = i + 1, hi = segs;
        double reach = cum[i] + need;
        while (lo < hi) {
          long long mid = lo + (hi - lo) / 2;
          if (cum[mid + 1] < reach) lo = mid + 1; else hi = mid;
        }
        i = lo;
        continue;
      }
      d = seg_dist(p, S, N, n, i, cont);
      if (d < thr - guard) verdict = 1;
      else if (!(d > thr + guard)) verdict = -1;
      ++i;
    }
    out[j] = (signed char)verdict;
  }
  free(cum);
  return 1;
}
"""

#: the band around the threshold where the compiled verdict defers to numpy [rad]: far wider than
#: the rounding differences of the two evaluations (a few 1e-16 of |ap| <= 2 pi sqrt(n))
_GUARD = 1e-9


def near_polyline_native(points: np.ndarray, samples: np.ndarray, closed: bool, continuous: np.ndarray, thr: float) -> np.ndarray | None:
    """(k,) int8 verdicts (1: within ``thr`` of the polyline, 0: not, -1: within :data:`_GUARD`
    of ``thr``, undecided) of points (k, n) against the sampled curve (N, n), or None without
    compiled code (see :func:`ftplan.solver.manifolds.near_polyline`)."""
    from .compiled import c_functions

    n = points.shape[1]
    fns = c_functions("near_polyline", _NEAR_SOURCE, _NEAR_SIG) if n <= 16 and len(samples) else None
    if fns is None:
        return None
    P = np.ascontiguousarray(points, dtype=np.float64)
    S = np.ascontiguousarray(samples, dtype=np.float64)
    cont = np.ascontiguousarray(continuous, dtype=np.int64)
    out = np.empty(len(P), dtype=np.int8)
    near = fns["ftplan_near_polyline"]
    ok = near(P.ctypes.data, len(P), S.ctypes.data, len(S), n, int(closed), cont.ctypes.data, float(thr), _GUARD, out.ctypes.data)
    return out if ok else None


_NEAR_SIG = {
    "ftplan_near_polyline": (
        [ctypes.c_void_p, ctypes.c_longlong, ctypes.c_void_p, ctypes.c_longlong, ctypes.c_longlong, ctypes.c_int,
         ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_void_p],
        ctypes.c_int,
    )
}
