#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* link 2 of the occupancy: ok2[i0 N1 + i1] = ok1[i0] and, for every disc p, the clearance of the
   segment p1(i0) -> p2(i0, i1) exceeds m2[i1]: the operations of grid._seg_clear in its order
   (t = clip(((c - a) . ab) inv, 0, 1), d = |c - a - t ab|, (d - R_p) - rho), stopping at the first
   disc that fails (numpy's min > m2 is false at a NaN too: so is !(v > m2)) */
void ftplan_link2_ok(const double* p1x, const double* p1y, const double* p2x, const double* p2y, long long N0, long long N1,
                     const double* cx, const double* cy, const double* R, long long P, double rho, const double* m2,
                     const uint8_t* ok1, uint8_t* ok2) {
  long long i0, i1, p;
  for (i0 = 0; i0 < N0; ++i0) {
    double ax = p1x[i0], ay = p1y[i0];
    for (i1 = 0; i1 < N1; ++i1) {
      long long k = i0 * N1 + i1;
      double abx, aby, ab2, inv;
      uint8_t ok = ok1[i0] ? 1 : 0;
      abx = p2x[k] - ax;
      aby = p2y[k] - ay;
      ab2 = abx * abx + aby * aby;
      inv = ab2 > 0 ? 1.0 / ab2 : 0.0;
      for (p = 0; ok && p < P; ++p) {
        double acx = cx[p] - ax, acy = cy[p] - ay, t, dx, dy, v;
        t = (acx * abx + acy * aby) * inv;
        if (t != t) { ok = 0; break; }
        t = t > 0.0 ? t : 0.0;
        t = t < 1.0 ? t : 1.0;
        dx = acx - t * abx;
        dy = acy - t * aby;
        v = (sqrt(dx * dx + dy * dy) - R[p]) - rho;
        if (!(v > m2[i1])) ok = 0;
      }
      ok2[k] = ok;
    }
  }
}

/* candidate (elbow k, disc p) pairs of link 3, row-major: a superset of hypot(c_p - e_k) <= lim_kp with
   lim_kp = (R_p + rho) + m3_k + L3 (squared distances against lim^2 (1 + 1e-9): hypot and the squares
   are within a few ulps); returns the count written to kk, pp */
long long ftplan_link3_candidates(const double* ex, const double* ey, const double* m3, long long K, const double* cx,
                                  const double* cy, const double* R, long long P, double rho, double L3, long long* kk,
                                  long long* pp) {
  long long k, p, n = 0;
  for (k = 0; k < K; ++k) {
    for (p = 0; p < P; ++p) {
      double lim = ((R[p] + rho) + m3[k]) + L3, dx = cx[p] - ex[k], dy = cy[p] - ey[k];
      if (!(lim >= 0.0)) continue;
      if (dx * dx + dy * dy <= lim * lim * (1.0 + 1e-9)) {
        kk[n] = k;
        pp[n] = p;
        ++n;
      }
    }
  }
  return n;
}

/* link 3 of the occupancy: rows pairs[r] set free, then for every (row pp[k], start s0[k], half-width
   half[k]) and lift q = 0, 1, 2 the cells of the blocked interval cleared, with the numpy path's
   operations: s = s0 + 2 pi q, e = s + 2 half, klo = ceil((s - lo2) / h2 - 0.5) clipped to [0, N2],
   khi = floor((e - lo2) / h2 - 0.5) clipped to [-1, N2 - 1] (the whole row when half >= pi, at q = 0
   only), kept when klo <= khi, s <= hi2 and e >= lo2 */
void ftplan_paint_link3(uint8_t* free, long long n2, const long long* pairs, long long R, const long long* pp,
                        const double* s0, const double* half, long long K, double lo2, double h2, double hi2,
                        double two_pi, double pi) {
  long long r, k;
  int q;
  for (r = 0; r < R; ++r) memset(free + pairs[r] * n2, 1, (size_t)n2);
  for (k = 0; k < K; ++k) {
    uint8_t* row = free + pairs[pp[k]] * n2;
    int full = half[k] >= pi;
    if (full) {
      memset(row, 0, (size_t)n2);
      continue;
    }
    for (q = 0; q < 3; ++q) {
      double s = s0[k] + two_pi * (double)q, e = s + 2.0 * half[k];
      double lo = ceil((s - lo2) / h2 - 0.5), hi = floor((e - lo2) / h2 - 0.5);
      long long klo, khi;
      lo = lo > 0.0 ? lo : 0.0;
      lo = lo < (double)n2 ? lo : (double)n2;
      hi = hi > -1.0 ? hi : -1.0;
      hi = hi < (double)(n2 - 1) ? hi : (double)(n2 - 1);
      klo = (long long)lo;
      khi = (long long)hi;
      if (klo <= khi && s <= hi2 && e >= lo2) memset(row + klo, 0, (size_t)(khi - klo + 1));
    }
  }
}

/* one step along an axis of n cells: index i + d, wrapped when w, else -1 outside */
static long long step(long long i, int d, long long n, int w) {
  long long k = i + d;
  if (k < 0) return w ? k + n : -1;
  if (k >= n) return w ? k - n : -1;
  return k;
}

/* union-find over the runs of one layer (path halving) */
static int32_t root(int32_t* up, int32_t x) {
  while (up[x] != x) {
    up[x] = up[up[x]];
    x = up[x];
  }
  return x;
}
static void join(int32_t* up, int32_t x, int32_t y) {
  x = root(up, x);
  y = root(up, y);
  if (x < y) up[y] = x;
  else if (y < x) up[x] = y;
}

/* the run of row w (runs rb[w] .. re_[w] - 1) holding cell ib (-1: not free) */
static int32_t run_of(const int32_t* rs, const int32_t* re, const int32_t* rb, const int32_t* rn, long long w, long long ib) {
  int32_t lo = rb[w], hi = rn[w] - 1;
  while (lo <= hi) {
    int32_t mid = (lo + hi) / 2;
    if (re[mid] < ib) lo = mid + 1;
    else if (rs[mid] > ib) hi = mid - 1;
    else return mid;
  }
  return -1;
}

/* 8-connectivity between the runs of rows A and B (adjacent rows of a layer; Nb cells, wrapping when wb) */
static void join_rows(int32_t* up, const int32_t* rs, const int32_t* re, const int32_t* rb, const int32_t* rn, long long A,
                      long long B, long long Nb, int wb) {
  int32_t p = rb[A], q = rb[B], pe = rn[A], qe = rn[B];
  while (p < pe && q < qe) {
    if (rs[p] <= re[q] + 1 && rs[q] <= re[p] + 1) join(up, p, q);
    if (re[p] < re[q]) ++p;
    else ++q;
  }
  if (wb && pe > rb[A] && qe > rb[B]) { /* diagonals across the seam: cell Nb - 1 of one row, 0 of the other */
    if (re[pe - 1] == Nb - 1 && rs[rb[B]] == 0) join(up, pe - 1, rb[B]);
    if (re[qe - 1] == Nb - 1 && rs[rb[A]] == 0) join(up, qe - 1, rb[A]);
  }
}

/* failure slices of joint j: valid[t] for every transversal t (cells tcells[tptr[t]:tptr[t+1]], flat
   wrapped indices of layer tlayer[t] of joint j); F[c] &= (c's component holds a valid transversal).
   Layer m of joint j: rows ia along axis a, each of Nb cells along axis b (the two other axes, b the
   faster); row w = m Na + ia.  1. The runs of free cells of every row of the layers holding
   transversals (torder: the transversals sorted by layer, lptr: per layer).  2. Per such layer, the
   runs joined by union-find (within a row across the seam of a wrapping axis b; between adjacent
   rows, wrapping along a), the transversals looked up.  3. F cleared on the runs whose component
   holds no valid transversal and on the layers without transversals.  Rows are visited layer by
   layer for j = 0, 1 (contiguous rows) and, for j = 2, theta_0-slab by slab (each slab's N1 x N2
   cells stay in cache while its rows of every layer are scanned).  Work arrays: rs, re, up, good
   (the runs: at most half the cells plus one per row), rb, rn (a run range per row). */
void ftplan_slice_reach(const uint8_t* free, uint8_t* F, const long long* N, int j, const int* wrap,
                        const long long* tptr, const long long* tcells, const long long* torder, const long long* lptr,
                        int32_t* rs, int32_t* re, int32_t* up, int32_t* rb, int32_t* rn, uint8_t* good, uint8_t* valid) {
  long long s[3], m, ia, ib, u, it;
  int a = j == 0 ? 1 : 0, b = j == 2 ? 1 : 2;
  long long Na, Nb, Nj, sa, sb, sj;
  int wa, wb;
  int32_t R = 0;
  s[0] = N[1] * N[2];
  s[1] = N[2];
  s[2] = 1;
  Na = N[a]; Nb = N[b]; Nj = N[j]; sa = s[a]; sb = s[b]; sj = s[j];
  wa = wrap[a]; wb = wrap[b];
  /* 1. runs */
  for (it = 0; it < Nj * Na; ++it) {
    long long w;
    const uint8_t* row;
    if (j == 2) { ia = it / Nj; m = it % Nj; }
    else { m = it / Na; ia = it % Na; }
    w = m * Na + ia;
    rb[w] = R;
    if (lptr[m] < lptr[m + 1]) {
      row = free + m * sj + ia * sa;
      ib = 0;
      while (ib < Nb) {
        if (sb == 1) { /* contiguous row: 8 cells at a time through blocked and free stretches (bytes 0 / 1) */
          uint64_t w8;
          while (ib + 8 <= Nb) {
            memcpy(&w8, row + ib, 8);
            if (w8) break;
            ib += 8;
          }
          while (ib < Nb && !row[ib]) ++ib;
          if (ib >= Nb) break;
          rs[R] = (int32_t)ib;
          while (ib + 8 <= Nb) {
            memcpy(&w8, row + ib, 8);
            if (w8 != 0x0101010101010101ULL) break;
            ib += 8;
          }
          while (ib < Nb && row[ib]) ++ib;
        } else {
          if (!row[ib * sb]) { ++ib; continue; }
          rs[R] = (int32_t)ib;
          while (ib < Nb && row[ib * sb]) ++ib;
        }
        re[R] = (int32_t)(ib - 1);
        up[R] = R;
        good[R] = 0;
        ++R;
      }
    }
    rn[w] = R;
  }
  /* 2. components and transversals */
  for (m = 0; m < Nj; ++m) {
    long long w0 = m * Na;
    if (lptr[m] == lptr[m + 1]) continue;
    for (ia = 0; ia < Na; ++ia) {
      int32_t f = rb[w0 + ia], l = rn[w0 + ia] - 1;
      if (wb && l > f && rs[f] == 0 && re[l] == Nb - 1) join(up, f, l); /* the row's seam */
      if (ia + 1 < Na) join_rows(up, rs, re, rb, rn, w0 + ia, w0 + ia + 1, Nb, wb);
    }
    if (wa && Na >= 2) join_rows(up, rs, re, rb, rn, w0 + Na - 1, w0, Nb, wb);
    for (u = lptr[m]; u < lptr[m + 1]; ++u) {
      long long t = torder[u], k;
      int32_t id = -1;
      int ok = tptr[t] < tptr[t + 1];
      for (k = tptr[t]; ok && k < tptr[t + 1]; ++k) {
        long long c = tcells[k];
        int32_t r = run_of(rs, re, rb, rn, w0 + (c / sa) % Na, (c / sb) % Nb);
        if (r < 0) { ok = 0; break; }
        r = root(up, r);
        if (id < 0) id = r;
        else if (r != id) ok = 0;
      }
      valid[t] = (uint8_t)ok;
      if (ok) good[id] = 1;
    }
  }
  /* 3. F */
  for (it = 0; it < Nj * Na; ++it) {
    long long w;
    uint8_t* row;
    int32_t r;
    if (j == 2) { ia = it / Nj; m = it % Nj; }
    else { m = it / Na; ia = it % Na; }
    w = m * Na + ia;
    row = F + m * sj + ia * sa;
    if (lptr[m] == lptr[m + 1]) {
      if (sb == 1) memset(row, 0, (size_t)Nb);
      else for (ib = 0; ib < Nb; ++ib) row[ib * sb] = 0;
      continue;
    }
    for (r = rb[w]; r < rn[w]; ++r) {
      if (good[root(up, r)]) continue;
      if (sb == 1) memset(row + rs[r], 0, (size_t)(re[r] - rs[r] + 1));
      else for (ib = rs[r]; ib <= re[r]; ++ib) row[ib * sb] = 0;
    }
  }
}

/* bidirectional breadth-first search of grid.bfs over the 3^d - 1 neighbours (d <= 3; offsets in
   np.ndindex order; a wrapping axis modulo its size, else cut at the edges).  P0, P1 (zero) receive
   the parents plus 2 (1: a root); fronts f0 (src, sorted), f1 (dst, sorted), nw: work of the grid's
   size.  One level expands the smaller front (the first on a tie): offset by offset, frontier cell
   by frontier cell, every free unvisited neighbour takes the first cell that reaches it as parent
   (as np.unique's first index does), the new front sorted; the meeting cell is the smallest cell
   of a front that the other side has visited.  Returns it, or -1. */
/* ascending sort of n non-negative int32 (LSD radix, 11 bits a pass; tmp: n ints) */
static void sort_i32(int32_t* x, int32_t* tmp, long long n) {
  long long cnt[2048], i;
  int shift, pass;
  int32_t *src = x, *dst = tmp, *t;
  int32_t mx = 0;
  for (i = 0; i < n; ++i) mx = x[i] > mx ? x[i] : mx;
  for (pass = 0, shift = 0; pass < 3 && (shift == 0 || (mx >> shift)); ++pass, shift += 11) {
    long long sum = 0;
    memset(cnt, 0, sizeof cnt);
    for (i = 0; i < n; ++i) ++cnt[(src[i] >> shift) & 2047];
    for (i = 0; i < 2048; ++i) { long long c = cnt[i]; cnt[i] = sum; sum += c; }
    for (i = 0; i < n; ++i) dst[cnt[(src[i] >> shift) & 2047]++] = src[i];
    t = src; src = dst; dst = t;
  }
  if (src != x) memcpy(x, src, (size_t)n * sizeof(int32_t));
}

long long ftplan_bfs(const uint8_t* mask, int d, const long long* shape, const int* wrap, int32_t* f0, long long n0,
                     int32_t* f1, long long n1, int32_t* P0, int32_t* P1, int32_t* nw, int32_t* co) {
  long long st[3] = {1, 1, 1}, sh[3] = {1, 1, 1}, i, k, a;
  int wr[3] = {0, 0, 0}, offs[27][3], no = 0, o;
  long long p = 0, q = 0, meet = -1;
  for (a = 0; a < d; ++a) { sh[a] = shape[a]; wr[a] = wrap[a]; }
  for (a = d - 1; a >= 0; --a) st[a] = (a == d - 1) ? 1 : st[a + 1] * sh[a + 1];
  for (o = 0; o < 27; ++o) { /* np.ndindex(3, ..., 3) - 1 without the zero offset */
    int v[3], nz = 0, t = o, lim = 1;
    for (a = 0; a < d; ++a) lim *= 3;
    if (o >= lim) break;
    for (a = d - 1; a >= 0; --a) { v[a] = t % 3 - 1; t /= 3; nz |= v[a] != 0; }
    if (!nz) continue;
    for (a = 0; a < d; ++a) offs[no][a] = v[a];
    ++no;
  }
  for (i = 0; i < n0; ++i) P0[f0[i]] = 1;
  for (i = 0; i < n1; ++i) P1[f1[i]] = 1;
  while (p < n0 && q < n1) { /* the smallest common cell of the sorted fronts */
    if (f0[p] == f1[q]) { meet = f0[p]; break; }
    if (f0[p] < f1[q]) ++p;
    else ++q;
  }
  while (meet < 0 && n0 && n1) {
    int side = n0 <= n1 ? 0 : 1;
    int32_t *P = side ? P1 : P0, *Q = side ? P0 : P1, *fr = side ? f1 : f0;
    long long nf = side ? n1 : n0, nn = 0;
    for (i = 0; i < nf; ++i) { /* coordinates of the front; co[3 i + 2] < 0 marks an interior cell */
      long long c = fr[i];
      int inner = 1;
      co[i * 3 + 2] = 0;
      for (a = 0; a < d; ++a) {
        co[i * 3 + a] = (int32_t)((c / st[a]) % sh[a]);
        inner &= co[i * 3 + a] > 0 && co[i * 3 + a] < sh[a] - 1;
      }
      if (inner) co[i * 3 + 2] = -1;
    }
    for (o = 0; o < no; ++o) {
      long long fo = 0;
      for (a = 0; a < d; ++a) fo += offs[o][a] * st[a];
      for (i = 0; i < nf; ++i) {
        long long f = 0;
        int ok = 1;
        if (co[i * 3 + 2] < 0) { /* interior: no edge, no wrap */
          f = fr[i] + fo;
          if (!mask[f] || P[f]) continue;
          P[f] = fr[i] + 2;
          nw[nn++] = (int32_t)f;
          continue;
        }
        for (a = 0; a < d; ++a) {
          long long y = co[i * 3 + a] + offs[o][a];
          if (y < 0 || y >= sh[a]) {
            if (!wr[a]) { ok = 0; break; }
            y = ((y % sh[a]) + sh[a]) % sh[a];
          }
          f += y * st[a];
        }
        if (!ok || !mask[f] || P[f]) continue;
        P[f] = fr[i] + 2;
        nw[nn++] = (int32_t)f;
      }
    }
    sort_i32(nw, co, nn); /* co (3 ints a cell) is free again: the front's coordinates are used up */
    for (k = 0; k < nn; ++k) {
      fr[k] = nw[k];
      if (meet < 0 && Q[nw[k]]) meet = nw[k];
    }
    if (side) n1 = nn;
    else n0 = nn;
  }
  return meet;
}

/* the search's connectivity test by runs: the runs of F along axis 2 (row w = i0 N1 + i1), joined by
   union-find with the runs of the 8 neighbouring rows (rows i0 + d0, i1 + d1, |d| <= 1, wrapping
   axes modulo their sizes; each pair of rows once: offsets (0, -1), (-1, -1), (-1, 0), (-1, 1)) and
   across the seam of a wrapping axis 2 (join_rows: two runs touch iff their ranges overlap after
   widening one by a cell, or meet across that seam): the 26-connected components of F.  out[k]:
   query cell k is in F and shares a component with a seed cell of F.  Work arrays: rs, re, up,
   good (runs: at most half the cells plus one per row), rb, rn (rows). */
static int32_t find_run(const uint8_t* F, const int32_t* rs, const int32_t* re, const int32_t* rb, const int32_t* rn,
                        long long c, long long N2) {
  if (!F[c]) return -1;
  return run_of(rs, re, rb, rn, c / N2, c % N2);
}

void ftplan_reach_runs(const uint8_t* F, const long long* N, const int* wrap, const long long* seeds, long long S,
                       const long long* query, long long Qn, int32_t* rs, int32_t* re, int32_t* up, int32_t* rb,
                       int32_t* rn, uint8_t* good, uint8_t* out) {
  long long N0 = N[0], N1 = N[1], N2 = N[2], i0, i1, ib, k;
  int32_t R = 0;
  static const int d0s[4] = {0, -1, -1, -1}, d1s[4] = {-1, -1, 0, 1};
  for (i0 = 0; i0 < N0; ++i0) {
    for (i1 = 0; i1 < N1; ++i1) {
      long long w = i0 * N1 + i1;
      const uint8_t* row = F + w * N2;
      uint64_t w8;
      rb[w] = R;
      ib = 0;
      while (ib < N2) {
        while (ib + 8 <= N2) {
          memcpy(&w8, row + ib, 8);
          if (w8) break;
          ib += 8;
        }
        while (ib < N2 && !row[ib]) ++ib;
        if (ib >= N2) break;
        rs[R] = (int32_t)ib;
        while (ib + 8 <= N2) {
          memcpy(&w8, row + ib, 8);
          if (w8 != 0x0101010101010101ULL) break;
          ib += 8;
        }
        while (ib < N2 && row[ib]) ++ib;
        re[R] = (int32_t)(ib - 1);
        up[R] = R;
        good[R] = 0;
        ++R;
      }
      rn[w] = R;
    }
  }
  for (i0 = 0; i0 < N0; ++i0) {
    for (i1 = 0; i1 < N1; ++i1) {
      long long w = i0 * N1 + i1;
      int32_t f = rb[w], l = rn[w] - 1;
      int t;
      if (f > l) continue;
      if (wrap[2] && l > f && rs[f] == 0 && re[l] == N2 - 1) join(up, f, l);
      for (t = 0; t < 4; ++t) {
        long long j0 = step(i0, d0s[t], N0, wrap[0]), j1;
        if (j0 < 0) continue;
        j1 = step(i1, d1s[t], N1, wrap[1]);
        if (j1 < 0) continue;
        join_rows(up, rs, re, rb, rn, w, j0 * N1 + j1, N2, wrap[2]);
      }
    }
  }
  for (k = 0; k < S; ++k) {
    int32_t r = find_run(F, rs, re, rb, rn, seeds[k], N2);
    if (r >= 0) good[root(up, r)] = 1;
  }
  for (k = 0; k < Qn; ++k) {
    int32_t r = find_run(F, rs, re, rb, rn, query[k], N2);
    out[k] = r >= 0 && good[root(up, r)];
  }
}

