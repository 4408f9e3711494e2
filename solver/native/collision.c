#include <math.h>
#define DOT(u, v) (((u)[0] * (v)[0] + (u)[2] * (v)[2]) + (u)[1] * (v)[1])

static double clip01(double x) {
  x = x > 0.0 ? x : 0.0;
  return x < 1.0 ? x : 1.0;
}
static double fmin_(double a, double b) { return b < a ? b : a; }
static double fmax0(double x) { return x > 0.0 ? x : 0.0; }

/* distances.segment_segment_distance, one pair */
static double segseg(const double* p0, const double* p1, const double* q0, const double* q1) {
  double d1[3], d2[3], r[3], v[3], x[3];
  double a, b, c, e, f, det, best = INFINITY, u;
  int i;
  for (i = 0; i < 3; ++i) {
    d1[i] = p1[i] - p0[i];
    d2[i] = q1[i] - q0[i];
    r[i] = p0[i] - q0[i];
  }
  a = DOT(d1, d1); b = DOT(d1, d2); c = DOT(d1, r); e = DOT(d2, d2); f = DOT(d2, r);
  det = a * e - b * b;
  if (det > 1e-14 * a * e) {
    double s = clip01((b * f - c * e) / det), t = clip01((a * f - b * c) / det);
    for (i = 0; i < 3; ++i) v[i] = (r[i] + s * d1[i]) - t * d2[i];
    best = sqrt(DOT(v, v));
  }
  u = e > 0.0 ? clip01(f / e) : 0.0;
  for (i = 0; i < 3; ++i) v[i] = r[i] - u * d2[i];
  best = fmin_(best, sqrt(DOT(v, v)));
  for (i = 0; i < 3; ++i) x[i] = p1[i] - q0[i];
  u = e > 0.0 ? clip01(DOT(x, d2) / e) : 0.0;
  for (i = 0; i < 3; ++i) v[i] = x[i] - u * d2[i];
  best = fmin_(best, sqrt(DOT(v, v)));
  u = a > 0.0 ? clip01(-c / a) : 0.0;
  for (i = 0; i < 3; ++i) v[i] = r[i] + u * d1[i];
  best = fmin_(best, sqrt(DOT(v, v)));
  for (i = 0; i < 3; ++i) x[i] = q1[i] - p0[i];
  u = a > 0.0 ? clip01(DOT(x, d1) / a) : 0.0;
  for (i = 0; i < 3; ++i) v[i] = x[i] - u * d1[i];
  best = fmin_(best, sqrt(DOT(v, v)));
  return best;
}

/* URDFRobot.collision_segments: T (K, B, 4, 4), body (E,), ends (E, 2, 3) -> out (K, E, 2, 3) */
void ftplan_element_segments(const double* T, long long K, long long B, const long long* body, const double* ends,
                             long long E, double* out) {
  long long k, e;
  int p, i;
  for (k = 0; k < K; ++k)
    for (e = 0; e < E; ++e) {
      const double* M = T + (k * B + body[e]) * 16;
      for (p = 0; p < 2; ++p) {
        const double* P = ends + (e * 2 + p) * 3;
        double* o = out + ((k * E + e) * 2 + p) * 3;
        for (i = 0; i < 3; ++i) o[i] = ((M[4 * i] * P[0] + M[4 * i + 2] * P[2]) + M[4 * i + 1] * P[1]) + M[4 * i + 3];
      }
    }
}

/* self_distance._block: seg (K, E, 2, 3), pairs pi, pj (P,), rr (P,), tol; work: mid (E, 3), half (E,), low (P,) */
void ftplan_self_min(const double* seg, long long K, long long E, const long long* pi, const long long* pj,
                     const double* rr, long long P, double tol, double* mid, double* half, double* low, double* out) {
  long long k, e, p, q;
  int i;
  for (k = 0; k < K; ++k) {
    const double* S = seg + k * E * 6;
    double best, thr;
    for (e = 0; e < E; ++e) {
      const double* A = S + e * 6;
      double ab[3], s;
      for (i = 0; i < 3; ++i) {
        mid[e * 3 + i] = 0.5 * (A[i] + A[3 + i]);
        ab[i] = A[3 + i] - A[i];
      }
      s = (ab[0] * ab[0] + ab[1] * ab[1]) + ab[2] * ab[2];
      half[e] = 0.5 * sqrt(s);
    }
    q = 0;
    for (p = 0; p < P; ++p) {
      const double* mi = mid + pi[p] * 3;
      const double* mj = mid + pj[p] * 3;
      double dm0 = mi[0] - mj[0], dm1 = mi[1] - mj[1], dm2 = mi[2] - mj[2];
      low[p] = ((sqrt((dm0 * dm0 + dm1 * dm1) + dm2 * dm2) - half[pi[p]]) - half[pj[p]]) - rr[p];
      if (low[p] < low[q]) q = p;
    }
    best = segseg(S + pi[q] * 6, S + pi[q] * 6 + 3, S + pj[q] * 6, S + pj[q] * 6 + 3) - rr[q];
    thr = best + tol;
    for (p = 0; p < P; ++p) {
      double v;
      if (p == q || !(low[p] <= thr)) continue;
      v = segseg(S + pi[p] * 6, S + pi[p] * 6 + 3, S + pj[p] * 6, S + pj[p] * 6 + 3) - rr[p];
      if (v < best) {
        best = v;
        thr = best + tol;
      }
    }
    out[k] = best;
  }
}

/* distances.point_segment_distance: point x to segment [a, b] */
static double point_segment(const double* x, const double* a, const double* b) {
  double ab[3], w[3], diff[3], ab2, t = 0.0;
  int i;
  for (i = 0; i < 3; ++i) {
    ab[i] = b[i] - a[i];
    w[i] = x[i] - a[i];
  }
  ab2 = DOT(ab, ab);
  if (ab2 > 0.0) t = clip01(DOT(w, ab) / ab2);
  for (i = 0; i < 3; ++i) diff[i] = w[i] - t * ab[i];
  return sqrt(DOT(diff, diff));
}

/* exact distance of x to a box (kind 1) or cylinder (kind 2) with rotation R (row-major, R[3 i + j] =
   R_ij): local coordinates q_j = (v_0 R_0j + v_1 R_1j) + v_2 R_2j, v = x - c (this loop's own order;
   numpy's distances._local takes matmul's: the two agree to rounding) */
static double convex_point(int kind, const double* x, const double* c, const double* R, const double* size) {
  double v[3], q[3];
  int i;
  for (i = 0; i < 3; ++i) v[i] = x[i] - c[i];
  for (i = 0; i < 3; ++i) q[i] = (v[0] * R[i] + v[1] * R[3 + i]) + v[2] * R[6 + i];
  if (kind == 1) {
    double e[3];
    for (i = 0; i < 3; ++i) e[i] = fmax0(fabs(q[i]) - size[i]);
    return sqrt(DOT(e, e));
  }
  return hypot(fmax0(hypot(q[0], q[1]) - size[0]), fmax0(fabs(q[2]) - size[1]));
}

/* distances._convex_segment_lb, one segment [a, b] and one shape */
static double convex_lb(int kind, const double* a, const double* b, const double* c, const double* R,
                        const double* size, int rounds) {
  double ab[3], x[3], g[9], lo = 0.0, w = 1.0, h, lip, m;
  int r, i, j, arg;
  for (i = 0; i < 3; ++i) ab[i] = b[i] - a[i];
  lip = sqrt(DOT(ab, ab));
  for (r = 0; r < rounds; ++r) {
    double gbest = 0.0, best, top;
    h = w / 8.0;
    arg = 0;
    for (j = 0; j < 9; ++j) {
      double t = lo + w * (0.125 * j), gj;
      for (i = 0; i < 3; ++i) x[i] = a[i] + t * ab[i];
      gj = convex_point(kind, x, c, R, size);
      if (j == 0 || gj < gbest) {
        gbest = gj;
        arg = j;
      }
    }
    best = lo + h * (double)arg;
    top = 1.0 - 2.0 * h;
    top = top > 0.0 ? top : 0.0;
    lo = best - h;
    lo = lo > 0.0 ? lo : 0.0;
    lo = lo < top ? lo : top;
    w = 2.0 * h;
  }
  for (j = 0; j < 9; ++j) {
    double t = lo + w * (0.125 * j);
    for (i = 0; i < 3; ++i) x[i] = a[i] + t * ab[i];
    g[j] = convex_point(kind, x, c, R, size);
  }
  h = w / 8.0;
  m = INFINITY;
  for (j = 0; j < 8; ++j) m = fmin_(m, 0.5 * ((g[j] + g[j + 1]) - lip * h));
  return fmax0(m);
}

/* one candidate's value max(lb, cheap) - rho (the numpy path's val) */
static double pair_value(const double* A, const double* B, double rho, double cheap, long long p, const int* kind,
                         const double* center, const double* p0, const double* p1, const double* size,
                         const double* rot, int rounds) {
  double lb;
  if (kind[p] != 0)
    lb = convex_lb(kind[p], A, B, center + p * 3, rot + p * 9, size + p * 3, rounds);
  else
    lb = fmax0(segseg(A, B, p0 + p * 3, p1 + p * 3) - size[p * 3]);
  return (lb > cheap ? lb : cheap) - rho;
}

/* Scene.distance_lower_bound for K configurations of L elements (a, b (K, L, 3), rho (L,)) among P
   shapes in group order: kind 0 capsule (p0, p1, size[0] = radius), 1 box (size = half extents),
   2 cylinder (size = radius, half length); center, inner, bound (P,) as the groups'; lo, hi (P, 3)
   axis-aligned boxes; rot (P, 3, 3) rotations; allow (L, P) 1 = pair left out; work dc (L, P). */
void ftplan_scene_lb(const double* a, const double* b, long long K, long long L, const double* rho, long long P,
                     const int* kind, const double* center, const double* inner, const double* bound, const double* lo,
                     const double* hi, const double* p0, const double* p1, const double* size, const double* rot,
                     const unsigned char* allow, int rounds, double tol_div, double* dc, long long* cl, long long* cp,
                     double* ck, double* cc, double* out) {
  long long k, l, p, n;
  int i;
  for (k = 0; k < K; ++k) {
    double upper = INFINITY, best = INFINITY;
    for (l = 0; l < L; ++l) {
      const double* A = a + (k * L + l) * 3;
      const double* B = b + (k * L + l) * 3;
      for (p = 0; p < P; ++p) {
        double d = point_segment(center + p * 3, A, B), up;
        dc[l * P + p] = d;
        up = allow[l * P + p] ? INFINITY : fmax0(d - inner[p]) - rho[l];
        upper = fmin_(upper, up);
      }
    }
    /* the candidates of the numpy path (cheap rejection, axis-aligned boxes), each with a lower
       bound key of its value: cheap - rho, and for boxes / cylinders also (gap - rho) - slack */
    n = 0;
    for (l = 0; l < L; ++l) {
      const double* A = a + (k * L + l) * 3;
      const double* B = b + (k * L + l) * 3;
      double ba[3], tol = -1.0, slack = 0.0, slo[3], shi[3];
      for (p = 0; p < P; ++p) {
        double cheap, key;
        if (allow[l * P + p]) continue;
        cheap = fmax0(dc[l * P + p] - bound[p]);
        if (!(cheap - rho[l] <= upper)) continue;
        key = cheap - rho[l];
        if (kind[p] != 0) {
          double gap[3], glb;
          if (tol < 0.0) {
            for (i = 0; i < 3; ++i) {
              ba[i] = B[i] - A[i];
              slo[i] = A[i] < B[i] ? A[i] : B[i];
              shi[i] = A[i] > B[i] ? A[i] : B[i];
            }
            tol = sqrt(DOT(ba, ba)) / tol_div;
            slack = 2.0 * tol + 1e-9 * (1.0 + fabs(upper));
          }
          for (i = 0; i < 3; ++i) {
            double g1 = lo[p * 3 + i] - shi[i], g2 = slo[i] - hi[p * 3 + i];
            gap[i] = fmax0(g1 > g2 ? g1 : g2);
          }
          glb = sqrt(DOT(gap, gap));
          if (!((glb - rho[l]) - slack <= upper)) continue;
          key = key > (glb - rho[l]) - slack ? key : (glb - rho[l]) - slack;
        }
        cl[n] = l;
        cp[n] = p;
        ck[n] = key;
        cc[n] = cheap;
        ++n;
      }
    }
    /* the value max(lb, cheap) - rho of every candidate whose key is <= the smallest value found so
       far, the candidate of smallest key first: a skipped candidate's value exceeds a value found
       (key <= value, see pair_value), so the minimum is the one over every candidate, as on the
       numpy path (to rounding) */
    if (n) {
      long long first = 0, c;
      for (c = 1; c < n; ++c)
        if (ck[c] < ck[first]) first = c;
      best = pair_value(a + (k * L + cl[first]) * 3, b + (k * L + cl[first]) * 3, rho[cl[first]], cc[first], cp[first],
                        kind, center, p0, p1, size, rot, rounds);
      for (c = 0; c < n; ++c) {
        if (c == first || !(ck[c] <= best)) continue;
        best = fmin_(best, pair_value(a + (k * L + cl[c]) * 3, b + (k * L + cl[c]) * 3, rho[cl[c]], cc[c], cp[c],
                                      kind, center, p0, p1, size, rot, rounds));
      }
    }
    out[k] = best;
  }
}
