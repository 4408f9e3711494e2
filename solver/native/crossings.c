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

/* ftplan_bound, found by walking from the index ``g`` (the bound of a nearby x): the predicate
   "lines[j].L before x" is monotone in j (the lines are sorted), so the first j where it fails is
   unique and the walk ends on it; consecutive samples of a polyline are close, so the walk is
   mostly a step or two where the search takes log2(n) */
static long long ftplan_bound_from(const ftplan_line* lines, long long n, double x, int strict, long long g) {
  if (g < 0) g = 0;
  if (g > n) g = n;
  if (strict) {
    while (g < n && lines[g].L <= x) ++g;
    while (g > 0 && !(lines[g - 1].L <= x)) --g;
  } else {
    while (g < n && lines[g].L < x) ++g;
    while (g > 0 && !(lines[g - 1].L < x)) --g;
  }
  return g;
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
  long long ga = ftplan_bound(lines, n_lines, values[0], 0), gb = ga, gf = ga, gl = ga;
  for (z = 0; z < N; ++z) { /* zeros: lines equal to a sample value */
    long long a = ga = ftplan_bound_from(lines, n_lines, values[z], 0, ga), b = gb = ftplan_bound_from(lines, n_lines, values[z], 1, gb);
    for (j = a; j < b; ++j)
      if (ftplan_push(&ev, &n_ev, &ev_cap, lines[j].r, (double)z, lines[j].k)) { free(lines); free(ev); return -1; }
  }
  for (s = 0; s + 1 < N; ++s) { /* sign changes: lines strictly inside the segment's range */
    double a = values[s], b = values[s + 1];
    double mn = a < b ? a : b, mx = a < b ? b : a;
    long long first = gf = ftplan_bound_from(lines, n_lines, mn, 1, gf), last = gl = ftplan_bound_from(lines, n_lines, mx, 0, gl);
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

/* ---- the windows of one arc (steps.arc_windows + steps._three_shortest_arrays) ---- */

typedef struct { double len, lo, hi; } ftplan_window;

static int ftplan_window_cmp(const ftplan_window* a, const ftplan_window* b) {
  if (a->len != b->len) return a->len < b->len ? -1 : 1;
  if (a->lo != b->lo) return a->lo < b->lo ? -1 : 1;
  if (a->hi != b->hi) return a->hi < b->hi ? -1 : 1;
  return 0;
}

/* a[0..n) sorted by (len, lo, hi): bottom-up merge sort through buf (n entries) */
static void ftplan_sort_windows(ftplan_window* a, ftplan_window* buf, long long n) {
  long long w, i;
  ftplan_window *src = a, *dst = buf, *t;
  for (w = 1; w < n; w *= 2) {
    for (i = 0; i < n; i += 2 * w) {
      long long l = i, m = i + w < n ? i + w : n, r = m, e = i + 2 * w < n ? i + 2 * w : n, o = i;
      while (l < m && r < e) dst[o++] = ftplan_window_cmp(&src[r], &src[l]) < 0 ? src[r++] : src[l++];
      while (l < m) dst[o++] = src[l++];
      while (r < e) dst[o++] = src[r++];
    }
    t = src, src = dst, dst = t;
  }
  if (src != a)
    for (i = 0; i < n; ++i) a[i] = src[i];
}

/* The crossings of n joints with the start rows (joint j: cnt[j] events, rows r and positions p,
   each list sorted by (r, p), concatenated joint after joint) merged into the order of
   lexsort((joint, p, r)) (stable: equal (r, p) by joint, then by place in the joint's list); swept
   into windows as steps.window_sweep does (per row, for every left end l the nearest right end r
   with [l, r] holding every joint, kept when p_r - p_l <= max_len); then per row, its windows
   sorted by (p_r - p_l, p_l, p_r), repeats dropped, the first three written to out_row, out_lo,
   out_hi (rows in order).  Returns their number; -1 when out of memory, -2 when a row has two
   distinct windows tying in (length, lo) (the caller's own loop then decides), -3 when n is not
   in 1..16 or the events are not sorted as promised. */
long long ftplan_windows(long long n, const long long* cnt, const long long* r, const double* p, double max_len,
                         long long* out_row, double* out_lo, double* out_hi) {
  long long m = 0, j, i, q, head[16], end[16], last[16], row_start = 0, lmax_prev = -1, n_out = 0, n_win = 0, win_cap;
  long long *er, *ej, ret = -1;
  double* ep;
  ftplan_window *win, *tmp;
  if (n < 1 || n > 16) return -3;
  for (j = 0; j < n; ++j) head[j] = m, m += cnt[j], end[j] = m, last[j] = -1;
  er = (long long*)malloc((size_t)(m ? m : 1) * sizeof(long long));
  ej = (long long*)malloc((size_t)(m ? m : 1) * sizeof(long long));
  ep = (double*)malloc((size_t)(m ? m : 1) * sizeof(double));
  win_cap = 4 * m + 16;
  win = (ftplan_window*)malloc((size_t)win_cap * sizeof(ftplan_window));
  tmp = (ftplan_window*)malloc((size_t)win_cap * sizeof(ftplan_window)); /* the sort's buffer, as long as win */
  if (!er || !ej || !ep || !win || !tmp) goto done;
  for (j = 0; j < n; ++j)
    for (i = head[j] + 1; i < end[j]; ++i)
      if (r[i] < r[i - 1] || (r[i] == r[i - 1] && p[i] < p[i - 1])) { ret = -3; goto done; }
  for (i = 0; i < m; ++i) { /* n-way merge: the least (r, p), the lowest joint on ties */
    long long b = -1;
    for (j = 0; j < n; ++j) {
      if (head[j] == end[j]) continue;
      if (b < 0 || r[head[j]] < r[head[b]] || (r[head[j]] == r[head[b]] && p[head[j]] < p[head[b]])) b = j;
    }
    er[i] = r[head[b]], ep[i] = p[head[b]], ej[i] = b;
    ++head[b];
  }
  /* the sweep, one row's windows at a time, each row's sorted and its first three kept */
  {
    long long run_first = 0;
    for (i = 0; i <= m; ++i) {
      if (i == m || (i > 0 && er[i] != er[i - 1])) { /* the row of events run_first..i-1 is complete */
        long long k, kept = 0;
        ftplan_sort_windows(win, tmp, n_win);
        for (k = 0; k < n_win && kept < 3; ++k) {
          if (k && ftplan_window_cmp(&win[k], &win[k - 1]) == 0) continue;
          out_row[n_out] = er[run_first], out_lo[n_out] = win[k].lo, out_hi[n_out] = win[k].hi;
          ++n_out, ++kept;
        }
        for (k = 1; k < n_win; ++k)
          if (win[k].len == win[k - 1].len && win[k].lo == win[k - 1].lo && win[k].hi != win[k - 1].hi) {
            ret = -2;
            goto done;
          }
        n_win = 0;
        run_first = i;
        if (i == m) break;
      }
      if (i == 0 || er[i] != er[i - 1]) row_start = i;
      last[ej[i]] = i;
      {
        long long lmax = last[0], before, c;
        int covered = 1;
        for (j = 0; j < n; ++j) {
          if (last[j] < row_start) covered = 0;
          if (last[j] < lmax) lmax = last[j];
        }
        if (!covered) lmax = row_start - 1;
        before = row_start == i ? row_start - 1 : lmax_prev;
        lmax_prev = lmax;
        c = lmax - before;
        if (c < 0) { ret = -3; goto done; }
        for (q = before + 1; q <= lmax; ++q) {
          double lo = ep[q], hi = ep[i];
          if (!(hi - lo <= max_len)) continue;
          if (n_win == win_cap) {
            ftplan_window* grown = (ftplan_window*)realloc(win, (size_t)(2 * win_cap) * sizeof(ftplan_window));
            if (!grown) goto done;
            win = grown;
            grown = (ftplan_window*)realloc(tmp, (size_t)(2 * win_cap) * sizeof(ftplan_window));
            if (!grown) goto done;
            tmp = grown, win_cap *= 2;
          }
          win[n_win].len = hi - lo, win[n_win].lo = lo, win[n_win].hi = hi;
          ++n_win;
        }
      }
    }
  }
  ret = n_out;
done: /* every exit after the allocations: free them all (free(0) does nothing) */
  free(er); free(ej); free(ep); free(win); free(tmp);
  return ret;
}
