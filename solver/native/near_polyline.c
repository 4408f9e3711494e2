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
