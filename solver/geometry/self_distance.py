"""The smallest self-collision clearance of an arm's capsule elements, with cheap pruning of pairs.

For elements with core segments ``[a_e, b_e]`` and radii ``r_e`` the clearance of a checked pair
(i, j) is ``c_ij = dist([a_i, b_i], [a_j, b_j]) - r_i - r_j`` (exact,
:func:`~ftplan.solver.geometry.distances.segment_segment_distance`), and the self clearance of a configuration
is ``min_ij c_ij``.

Pruning without changing the result.  A segment lies in the ball about its midpoint m of radius
h = |b - a| / 2, so by the triangle inequality

    dist([a_i, b_i], [a_j, b_j]) >= |m_i - m_j| - h_i - h_j,   l_ij = |m_i - m_j| - h_i - h_j - r_i - r_j <= c_ij.

Per configuration the pair q with the smallest l is computed exactly, U = c_q.  A pair with
l_ij > U cannot hold the minimum (its c_ij >= l_ij > U >= min), so only the pairs with
``l_ij <= U + tol`` are computed exactly and the result is the minimum of these computed values:
the same number as the minimum over all pairs.  ``tol`` covers rounding: every computed
distance is the length of a difference of two points of the segments (up to a few units in the
last place of the coordinates) and l is rounded likewise, so with the coordinates and radii at
most S in magnitude both err by far less than ``tol = 1e-12 S`` [length].

With a C compiler the block runs as a compiled loop of the same method
(:func:`~ftplan.solver.native.collision.self_min`, its dot products summed in its own order) that
lowers the threshold to ``U' + tol`` as the computed minimum U' falls: a pair it leaves out has
``c_ij >= l_ij - tol > U'`` (all three the C's own values), so the result is the minimum of the C's
values over all pairs, within a few ulps of the numpy path's.
"""

from __future__ import annotations

import numpy as np

from ftplan.solver.geometry.distances import segment_segment_distance
from ftplan.solver.native.collision import self_min

__all__ = ["min_pair_clearance"]

#: configurations per block (temporaries of about block x pairs float64)
_BLOCK = 2048
#: relative rounding allowance of the pruning test (module docstring)
_TOL = 1e-12
#: coordinates beyond this magnitude [length] (squares near overflow) are computed without pruning
_MAX_SCALE = 1e100


def min_pair_clearance(seg: np.ndarray, pairs: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """(K, E, 2, d) element core segments, (P, 2) checked pairs, (E,) radii [length] -> (K,)
    ``min over pairs (i, j) of dist(segment_i, segment_j) - r_i - r_j`` [length] (``+inf``
    without pairs); on the numpy path equal, bit for bit, to the minimum of
    :func:`segment_segment_distance` over all pairs (module docstring); on the compiled path to the
    minimum of the C's own pair distances, which agree with those to rounding."""
    seg = np.asarray(seg, dtype=np.float64)
    K = seg.shape[0]
    out = np.full(K, np.inf)
    if not len(pairs):
        return out
    i, j = pairs[:, 0], pairs[:, 1]
    rr = radius[i] + radius[j]
    for k0 in range(0, K, _BLOCK):
        out[k0 : k0 + _BLOCK] = _block(seg[k0 : k0 + _BLOCK], i, j, rr)
    return out


def _all_pairs(seg: np.ndarray, i: np.ndarray, j: np.ndarray, rr: np.ndarray) -> np.ndarray:
    """(K, E, 2, d) segments -> (K,) the minimum over every pair (i, j) of its clearance, unpruned."""
    d = segment_segment_distance(seg[:, i, 0], seg[:, i, 1], seg[:, j, 0], seg[:, j, 1])
    return np.min(d - rr, axis=1)


def _block(s: np.ndarray, i: np.ndarray, j: np.ndarray, rr: np.ndarray) -> np.ndarray:
    scale = float(np.max(np.abs(s), initial=0.0)) + float(np.max(rr))
    if not np.isfinite(scale) or scale > _MAX_SCALE:
        return _all_pairs(s, i, j, rr)
    got = self_min(s, i, j, rr, _TOL * scale)  # the compiled loop of the same operations
    if got is not None:
        return got
    a, b = s[:, :, 0], s[:, :, 1]
    mid = 0.5 * (a + b)  # (k, E, d)
    ab = b - a
    half = 0.5 * np.sqrt(np.sum(ab * ab, axis=-1))  # (k, E)
    dm = mid[:, i] - mid[:, j]
    low = np.sqrt(np.sum(dm * dm, axis=-1)) - half[:, i] - half[:, j] - rr  # (k, P) lower bounds l_ij
    k = np.arange(s.shape[0])
    q = np.argmin(low, axis=1)
    best = segment_segment_distance(a[k, i[q]], b[k, i[q]], a[k, j[q]], b[k, j[q]]) - rr[q]
    cand = low <= (best + _TOL * scale)[:, None]
    cand[k, q] = False
    kc, pc = np.nonzero(cand)
    if len(kc):
        vals = segment_segment_distance(a[kc, i[pc]], b[kc, i[pc]], a[kc, j[pc]], b[kc, j[pc]]) - rr[pc]
        np.minimum.at(best, kc, vals)
    return best
