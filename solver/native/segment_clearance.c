#include <math.h>
/* one (configuration, link) against all obstacles; D coordinates (sums added left to right) */
#define FTPLAN_LINK(D)                                                                         \
  for (p = 0; p < P; ++p) {                                                                    \
    const double* C = c + p * D;                                                               \
    double w[3], e, s, t, v, dot;                                                              \
    for (i = 0; i < D; ++i) w[i] = C[i] - A[i];                                                \
    dot = w[0] * B[0];                                                                         \
    for (i = 1; i < D; ++i) dot = dot + w[i] * B[i];                                           \
    t = dot * iv;                                                                              \
    nan |= t != t; /* numpy's clip keeps a NaN: then so does the clearance */                 \
    t = t > 0.0 ? t : 0.0; /* maxsd, minsd */                                                  \
    t = t < 1.0 ? t : 1.0;                                                                     \
    e = w[0] - t * B[0];                                                                       \
    s = e * e;                                                                                 \
    for (i = 1; i < D; ++i) {                                                                  \
      e = w[i] - t * B[i];                                                                     \
      s = s + e * e;                                                                           \
    }                                                                                          \
    v = uniform ? s : (sqrt(s) - r[p]) - rho[l];                                               \
    nan |= v != v;                                                                             \
    best = v < best ? v : best;                                                                \
  }

void ftplan_segment_clearance(const double* a, const double* ab, const double* inv, long long K, long long L,
                              long long d, const double* c, const double* r, long long P, const double* rho,
                              int uniform, double* out) {
  long long k, l, p, i;
  for (k = 0; k < K; ++k) {
    double best = INFINITY;
    int nan = 0;
    for (l = 0; l < L; ++l) {
      const double* A = a + (k * L + l) * d;
      const double* B = ab + (k * L + l) * d;
      double iv = inv[k * L + l];
      if (d == 2) {
        FTPLAN_LINK(2)
      } else if (d == 3) {
        FTPLAN_LINK(3)
      } else {
        FTPLAN_LINK(1)
      }
    }
    if (nan) out[k] = NAN;
    else out[k] = uniform ? (sqrt(best) - r[0]) - rho[0] : best;
  }
}
