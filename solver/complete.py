"""Resolution-complete failure-tolerant planning for arms with one degree of redundancy (issue 9).

The 002 surface method (:mod:`ftplan.solver.planning`) proves a plan by one monotonic failure surface; when
it finds none the question stays open.  This module answers it on a grid: it finds a failure-tolerant
path whenever one exists *inside the grid's proven-free cells* (at the chosen resolution), and
otherwise says that none exists at that resolution.  Supported: planar three-joint arms with a tip
position task (r = 1; ``planar3-100``: continuous joints, the torus; ``planar3``: limited joints, a box).

Method
------
1. **Grid.**  Joint i is cut into ``N_i`` cells of width ``h_i`` (``resolution_deg``; a continuous
   joint: ``N_i = round(360 / resolution)`` cells round the circle, indices taken modulo ``N_i``; a
   limited joint: its interval cut into ``ceil(width / resolution)`` equal cells).  A cell is the
   *closed* box ``prod_i [lo_i + k_i h_i, lo_i + (k_i + 1) h_i]``.
2. **Occupancy.**  A cell is *free* iff the clearance at its centre exceeds the displacement margin
   ``sum_i lever_i h_i / 2`` (:attr:`ftplan.solver.kinematics.Kinematics.lever_arms`).  Every point of the
   closed box is reached from the centre by a straight motion of at most ``h_i / 2`` per joint, which
   moves no arm point further than the margin (the lemma of :func:`ftplan.solver.geometry.motion_bound`), so
   a free cell is collision-free *as a whole*.  Computed separably (link 1 per ``theta_0``, link 2 per
   ``(theta_0, theta_1)``, link 3 per cell only against obstacles within its reach of the elbow).
3. **Failure slices.**  For every joint j and every cell layer m of joint j (the slab
   ``theta_j in [lo_j + m h_j, lo_j + (m+1) h_j]``), the free cells of the layer are labelled into
   8-connected components of the other two joints (one ``scipy.ndimage.label`` call per joint labels
   all its layers; the torus seams are merged with a union-find).  Two free cells of a layer that
   touch (by a face, an edge or a corner) are joined at any fixed ``theta_j = v`` of the slab by the
   straight segment between their centres, which lies in the union of the two closed boxes.
4. **Goal transversals.**  The goal manifold M_g is traced finely (``resolution / 4``).  A
   *transversal* of layer m is a run of samples strictly inside the slab whose neighbours on both
   sides lie on opposite faces (or beyond): the manifold arc between them takes *every* value of
   ``theta_j`` in the slab (intermediate value theorem).  Every cell of the layer that the arc may
   touch (the chords' boxes widened by twice the measured chord sag) must be free and in one
   component; that component then holds, for every v in the slab, a goal configuration with
   ``theta_j = v``.  Such components are *goal-reaching* for (j, m).
5. **F** = the free cells whose component is goal-reaching in the failure slices of all joints.
6. **Search.**  Start cells are the cells of F holding a (finely traced) sample of M_s, goal cells
   those of F holding a sample of M_g.  A 26-connectivity labelling of F rules out a path at once;
   otherwise a breadth-first search over 26 neighbours (wrap-aware) gives a cell path.  The nominal
   path ``theta_s -> centres -> theta_g`` is shortened greedily by straight shortcuts that stay in F
   (checked exactly: every piece of the segment between grid planes lies in a cell of F), densified
   to ``step_deg``, and re-checked with :func:`ftplan.solver.geometry.segments_free`.

Why every failure, anywhere on the path, can be recovered (soundness between grid values)
------------------------------------------------------------------------------------------
A 26-neighbour move between two centres crosses every changing coordinate's cell boundary at the same
parameter 1/2, so each half lies in one closed box; a shortcut is accepted only if each of its pieces
lies in a closed box of F.  Hence *every* point p of the nominal path, including points whose
``theta_j`` lies strictly between two grid values, lies in the closed box of some cell c of F.  Let
joint j lock at ``v = p_j``; v lies in the slab of c's layer ``m = c_j``.  Because cells are proven
free as whole boxes and components are taken per *layer* (not per grid value), the slice
``{theta_j = v}`` of every free cell of that layer is collision-free, for every v in the slab: the
failure value is covered by the layer's proof, however it falls between grid values, and no
bracketing by neighbouring slices is needed.  c's component is goal-reaching for (j, m), so it
holds a goal configuration g with ``g_j = v`` (step 4).  The recovery moves from p to c's centre
(inside c's box), along an 8-connected path of centres in the layer (each move inside the union of
two free boxes), to the centre of g's cell and on to g (inside that box), all at ``theta_j = v``.
:func:`recovery_complete` builds exactly this path, shortens it by shortcuts that stay in free cells
of the layer, finds g by Newton with the locked joint fixed and re-proves the result with
:func:`ftplan.solver.geometry.segments_free`; the goal manifold's polyline enters only through the widened
cell sets of step 4, and any inaccuracy there could only make a recovery raise, never return an
unproven path.

Completeness and its limits.  If some path of cells of F joins a start cell to a goal cell, the
search finds one.  What the method cannot see: cells lost to the margin (clearance between 0 and the
margin at the centre: at 2 degrees the margin of ``planar3-100`` is 10.5 length units, so an obstacle
closer than that to the start or goal point, or to the arm all along every way, hides the answer;
the adaptive triangles of the surface method see closer), layers where M_g turns in ``theta_j``
without crossing the slab (no transversal), and transversals touching a blocked cell of the
widened set.  So "no failure surface" from this method means: none exists at this resolution, with
these margins.  Finer cells shrink the margin; the grid is capped at :data:`MAX_CELLS` cells.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .errors import InvalidInputError, SolverFailedError, TimeBudgetExceededError
from .geometry import Obstacles, clearance, segments_free
from .kinematics import joint_points, kinematics
from .manifolds import DEG, _polish
from .planning import (
    STATUS_GUARANTEED,
    STATUS_NC_FAILED,
    STATUS_NO_SURFACE,
    Plan,
    PlanOptions,
    Recovery,
    _densify,
    _link_radii,
    _manifold,
    _point_on_path,
)
from .robots import Robot

METHOD = "complete"
#: closed-box membership tolerance [cell widths] when locating a configuration in the grid
_BOX_EPS = 1e-9
#: candidate end vertices tried per shortcut
_SHORTCUT_WINDOW = 48


# ------------------------------------------------------------------------------- the grid
@dataclass(frozen=True)
class Grid:
    """Cells ``prod_i [lo_i + k_i h_i, lo_i + (k_i + 1) h_i]``, ``0 <= k_i < N_i``; indices of a
    continuous joint (``wrap[i]``) are taken modulo ``N_i`` (unwrapped indices name lifts)."""

    lo: np.ndarray
    h: np.ndarray
    N: tuple[int, ...]
    wrap: np.ndarray

    @property
    def shape(self) -> tuple[int, ...]:
        return self.N

    def coords(self, q: np.ndarray) -> np.ndarray:
        """Configurations -> continuous cell coordinates ``(q - lo) / h`` (unwrapped)."""
        return (np.asarray(q, float) - self.lo) / self.h

    def centers(self, idx: np.ndarray) -> np.ndarray:
        """Unwrapped integer indices (..., n) -> cell centres (radians, same chart)."""
        return self.lo + (np.asarray(idx, float) + 0.5) * self.h

    def wrapped(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unwrapped indices -> (indices modulo N on continuous joints, valid mask: inside the box
        on limited joints)."""
        idx = np.asarray(idx, dtype=np.int64)
        N = np.asarray(self.N)
        out = np.where(self.wrap, np.mod(idx, N), idx)
        ok = np.all((out >= 0) & (out < N), axis=-1)
        return out, ok


def make_grid(robot: Robot, resolution_deg: float) -> Grid:
    lo, h, N = [], [], []
    res = resolution_deg * DEG
    for i in range(robot.n):
        if robot.continuous[i]:
            n_i = max(4, int(round(2 * math.pi / res)))
            lo.append(-math.pi)
            h.append(2 * math.pi / n_i)
        else:
            width = float(robot.upper[i] - robot.lower[i])
            n_i = max(1, int(math.ceil(width / res - 1e-9)))
            lo.append(float(robot.lower[i]))
            h.append(width / n_i)
        N.append(n_i)
    return Grid(np.array(lo), np.array(h), tuple(N), np.asarray(robot.continuous, bool).copy())


# -------------------------------------------------------------------------- occupancy
def _seg_clear(ax, ay, bx, by, cx, cy):
    """Distance from points c to segments [a, b] (broadcast arrays), as in geometry.clearance."""
    abx, aby = bx - ax, by - ay
    acx, acy = cx - ax, cy - ay
    ab2 = abx * abx + aby * aby
    inv = np.where(ab2 > 0, 1.0 / np.where(ab2 > 0, ab2, 1.0), 0.0)
    t = np.clip((acx * abx + acy * aby) * inv, 0.0, 1.0)
    dx, dy = acx - t * abx, acy - t * aby
    return np.sqrt(dx * dx + dy * dy)


def occupancy(robot: Robot, grid: Grid, obstacles: Obstacles, margin: float, chunk: int = 4_000_000) -> np.ndarray:
    """(N0, N1, N2) bool: clearance at the cell centre > ``margin`` (a planar 3R arm).

    Separable: link 1 depends on ``theta_0`` only, link 2 on ``(theta_0, theta_1)``; link 3 is
    evaluated per cell only for elbow positions whose links 1-2 are clear and only against the
    obstacles that link 3 can reach from that elbow (closer than ``l_3 + r_p + rho_3 + margin``)."""
    N0, N1, N2 = grid.N
    if len(obstacles) == 0:
        return np.ones(grid.N, dtype=bool)
    L = np.asarray(robot.link_lengths, float)
    rho = np.zeros(3) if robot.link_radii is None else np.asarray(robot.link_radii, float)
    C, R = obstacles.centers, obstacles.radii
    t = [grid.lo[i] + (np.arange(n) + 0.5) * grid.h[i] for i, n in enumerate(grid.N)]
    cx, cy = C[:, 0], C[:, 1]
    # link 1: base -> p1(theta_0)
    p1x, p1y = L[0] * np.cos(t[0]), L[0] * np.sin(t[0])
    d1 = _seg_clear(0.0, 0.0, p1x[:, None], p1y[:, None], cx[None], cy[None]) - R[None] - rho[0]
    ok1 = d1.min(axis=1) > margin  # (N0,)
    # link 2: p1 -> p2(theta_0, theta_1)
    phi2 = t[0][:, None] + t[1][None, :]
    p2x = p1x[:, None] + L[1] * np.cos(phi2)
    p2y = p1y[:, None] + L[1] * np.sin(phi2)
    d2 = _seg_clear(p1x[:, None, None], p1y[:, None, None], p2x[..., None], p2y[..., None], cx, cy) - R - rho[1]
    ok2 = (d2.min(axis=2) > margin) & ok1[:, None]  # (N0, N1)
    free = np.zeros(grid.N, dtype=bool)
    pairs = np.flatnonzero(ok2.ravel())
    if not len(pairs):
        return free
    ex, ey, ph = p2x.ravel()[pairs], p2y.ravel()[pairs], phi2.ravel()[pairs]
    # link 3 from the elbow p2, direction phi2 + theta_2: only obstacles it can reach matter
    acx, acy = cx[None] - ex[:, None], cy[None] - ey[:, None]
    rho_c = np.hypot(acx, acy)  # elbow-centre distances (pairs, P)
    Reff = R[None] + rho[2] + margin  # blocked iff dist(centre, link 3) <= Reff
    pp, oo = np.nonzero(rho_c <= Reff + L[2])
    r_ = rho_c[pp, oo]
    Rr = Reff[0, oo]
    alpha = np.arctan2(acy[pp, oo], acx[pp, oo])
    # half-width of the blocked cone of directions (exact point-segment distance <= Reff):
    # the elbow inside the disc -> every direction; the tangent point within reach -> the
    # tangent cone asin(R/rho); else the tip must enter the disc: cos d >= kappa
    with np.errstate(invalid="ignore", divide="ignore"):
        tang = np.sqrt(np.maximum(r_ * r_ - Rr * Rr, 0.0))
        kappa = (r_ * r_ + L[2] ** 2 - Rr * Rr) / (2 * r_ * L[2])
        half = np.where(
            r_ <= Rr,
            np.pi,
            np.where(tang <= L[2], np.arcsin(np.clip(Rr / r_, 0.0, 1.0)), np.where(kappa <= 1, np.arccos(np.clip(kappa, -1, 1)), -1.0)),
        )
    keep = half >= 0
    pp, alpha, half = pp[keep], alpha[keep], half[keep]
    lo2, h2 = grid.lo[2], grid.h[2]
    hi2 = lo2 + N2 * h2
    two_pi = 2 * np.pi
    start = alpha - ph[pp] - half  # blocked theta_2 in [start, start + 2 half] (mod 2 pi)
    s0 = lo2 + np.mod(start - lo2, two_pi) - two_pi
    diff = np.zeros((len(pairs), N2 + 1), dtype=np.int32)
    flat = diff.ravel()
    full = half >= np.pi
    rows_k = []
    for q in range(3):
        s_ = s0 + two_pi * q
        e_ = s_ + 2 * half
        klo = np.ceil((s_ - lo2) / h2 - 0.5)
        khi = np.floor((e_ - lo2) / h2 - 0.5)
        klo = np.where(full, 0, np.clip(klo, 0, N2)).astype(np.int64)
        khi = np.where(full, N2 - 1, np.clip(khi, -1, N2 - 1)).astype(np.int64)
        ok = (klo <= khi) & ((s_ <= hi2) | full) & ((e_ >= lo2) | full)
        if q and np.any(full):
            ok &= ~full
        rows_k.append((pp[ok], klo[ok], khi[ok]))
    for r_i, klo, khi in rows_k:
        flat += np.bincount(r_i * (N2 + 1) + klo, minlength=flat.size).astype(np.int32)
        flat -= np.bincount(r_i * (N2 + 1) + khi + 1, minlength=flat.size).astype(np.int32)
    blocked = np.cumsum(diff, axis=1)[:, :N2] > 0
    free.reshape(N0 * N1, N2)[pairs] = ~blocked
    return free


# ------------------------------------------------------------------------- labelling
def _label(mask: np.ndarray, wrap: np.ndarray, axes: tuple[int, ...]) -> np.ndarray:
    """Connected components of ``mask`` with full connectivity (faces, edges, corners) along
    ``axes`` only (other axes do not connect: their layers are labelled apart), merged across the
    seams of the wrapping axes.  Returns integer ids (0 = not in mask), equal ids = one component."""
    d = mask.ndim
    st = np.zeros((3,) * d, dtype=bool)
    sl = tuple(slice(None) if a in axes else 1 for a in range(d))
    st[sl] = True
    lab, nlab = ndimage.label(mask, structure=st)
    if nlab == 0:
        return lab
    us, vs = [], []
    for a in axes:
        if not wrap[a] or mask.shape[a] < 3:
            continue
        A = lab.take(0, axis=a)
        B = lab.take(mask.shape[a] - 1, axis=a)
        others = [b for b in axes if b != a]
        oth_red = [b if b < a else b - 1 for b in others]  # axis numbers after removing a
        for offs in np.ndindex(*([3] * len(others))):
            Bs = B
            okmask = np.ones(B.shape, dtype=bool)
            for b, br, o in zip(others, oth_red, offs):
                s = o - 1
                if s == 0:
                    continue
                Bs = np.roll(Bs, -s, axis=br)  # Bs[x] = B[x + s]
                if not wrap[b]:
                    idx = [slice(None)] * Bs.ndim
                    idx[br] = slice(-1, None) if s > 0 else slice(0, 1)
                    okmask[tuple(idx)] = False
            m = (A > 0) & (Bs > 0) & okmask
            us.append(A[m])
            vs.append(Bs[m])
    u = np.concatenate(us) if us else np.zeros(0, np.int64)
    v = np.concatenate(vs) if vs else np.zeros(0, np.int64)
    if len(u) == 0:
        return lab
    g = coo_matrix((np.ones(len(u), dtype=np.int8), (u, v)), shape=(nlab + 1, nlab + 1))
    _, cc = connected_components(g, directed=False)
    ids = cc.astype(lab.dtype) + 1
    ids[0] = 0
    return ids[lab]


# ------------------------------------------------------------------------------ BFS
def _offsets(d: int) -> np.ndarray:
    o = np.array(list(np.ndindex(*([3] * d)))) - 1
    return o[np.any(o != 0, axis=1)]


class _Neighbours:
    """Flat indices of the full-connectivity neighbours of many cells of a grid (wrap-aware)."""

    def __init__(self, shape: tuple[int, ...], wrap: np.ndarray) -> None:
        self.shape = shape
        self.strides = np.cumprod((shape[1:] + (1,))[::-1])[::-1].astype(np.int64)
        self.tables = []
        for a, n in enumerate(shape):
            x = np.arange(n)
            t = []
            for o in (-1, 0, 1):
                y = x + o
                y = np.mod(y, n) if wrap[a] else np.where((y >= 0) & (y < n), y, -1)
                t.append(y)
            self.tables.append(np.stack(t))
        self.offsets = _offsets(len(shape))

    def __call__(self, flat: np.ndarray):
        """Yields (neighbour flat indices, mask of the cells that have that neighbour) per offset."""
        co = np.unravel_index(flat, self.shape)
        parts = []
        for a in range(len(self.shape)):
            sh = self.tables[a][:, co[a]]  # (3, k)
            parts.append((np.where(sh >= 0, sh * self.strides[a], 0), sh >= 0))
        for o in self.offsets:
            f = parts[0][0][o[0] + 1].copy()
            ok = parts[0][1][o[0] + 1].copy()
            for a in range(1, len(self.shape)):
                f += parts[a][0][o[a] + 1]
                ok &= parts[a][1][o[a] + 1]
            yield f, ok


def _bfs(mask: np.ndarray, wrap: np.ndarray, sources: np.ndarray, targets: np.ndarray) -> np.ndarray | None:
    """Bidirectional breadth-first search over the full-connectivity neighbours (3^d - 1) of the
    cells of ``mask`` (wrap-aware) between the ``sources`` (k, d) cells and the cells of the bool
    array ``targets``: a shortest cell path (in steps), as wrapped indices, source first; or None."""
    flat_mask = mask.ravel()
    nb = _Neighbours(mask.shape, wrap)
    src = np.unique(np.ravel_multi_index(tuple(np.asarray(sources).T), mask.shape))
    src = src[flat_mask[src]]
    dst = np.flatnonzero(targets.ravel() & flat_mask)
    if not len(src) or not len(dst):
        return None
    par = [np.full(mask.size, -2, dtype=np.int64), np.full(mask.size, -2, dtype=np.int64)]  # -2 unvisited, -1 root
    par[0][src] = -1
    par[1][dst] = -1
    front = [src, dst]
    meet = None
    both = np.intersect1d(src, dst)
    if len(both):
        meet = int(both.min())
    while meet is None and len(front[0]) and len(front[1]):
        side = 0 if len(front[0]) <= len(front[1]) else 1
        P, Q = par[side], par[1 - side]
        fr = front[side]
        cands, pas = [], []
        for f, ok in nb(fr):
            keep = ok.copy()
            keep[ok] = flat_mask[f[ok]] & (P[f[ok]] == -2)
            cands.append(f[keep])
            pas.append(fr[keep])
        cand = np.concatenate(cands)
        pa = np.concatenate(pas)
        new, first = np.unique(cand, return_index=True)
        P[new] = pa[first]
        front[side] = new
        hit = new[Q[new] != -2]
        if len(hit):
            meet = int(hit.min())
    if meet is None:
        return None
    chains = []
    for side in (0, 1):
        c = [meet]
        while par[side][c[-1]] >= 0:
            c.append(int(par[side][c[-1]]))
        chains.append(c)
    chain = chains[0][::-1] + chains[1][1:]
    return np.stack(np.unravel_index(np.array(chain), mask.shape), axis=1)


def _unwrap_cells(grid: Grid, cells: np.ndarray, first: np.ndarray, axes: list[int]) -> np.ndarray:
    """Wrapped cell path (k, len(axes)) -> unwrapped indices continuing from ``first`` (steps of
    -1, 0, 1 per axis)."""
    N = np.asarray(grid.N)[axes]
    w = grid.wrap[axes]
    d = np.diff(cells, axis=0)
    d = np.where(w, np.mod(d + 1, N) - 1, d)
    return first + np.concatenate([np.zeros((1, len(axes)), dtype=np.int64), np.cumsum(d, axis=0)])


# ---------------------------------------------------------------- exact segment-in-cells test
def _segments_in(grid: Grid, mask: np.ndarray, A: np.ndarray, B: np.ndarray, fixed: tuple[int, int] | None = None) -> np.ndarray:
    """(S, n) segment ends (one chart) -> (S,) bool: every piece of the segment between
    consecutive grid-plane crossings lies in a cell of ``mask`` (closed boxes, so the whole
    segment does).  ``fixed = (axis, index)``: the segment keeps that joint constant and is
    assigned to that layer (its coordinate may sit on the layer's face)."""
    S, n = A.shape
    if S == 0:
        return np.zeros(0, bool)
    wa, wb = grid.coords(A), grid.coords(B)
    lo_w, hi_w = np.minimum(wa, wb), np.maximum(wa, wb)
    kmin = np.floor(lo_w).astype(np.int64) + 1
    kmax = np.ceil(hi_w).astype(np.int64) - 1
    cnt = np.maximum(0, kmax - kmin + 1)
    if fixed is not None:
        cnt[:, fixed[0]] = 0
    seg_ids, ts = [np.arange(S), np.arange(S)], [np.zeros(S), np.ones(S)]
    for i in range(n):
        c = cnt[:, i]
        tot = int(c.sum())
        if not tot:
            continue
        sid = np.repeat(np.arange(S), c)
        off = np.arange(tot) - np.repeat(np.cumsum(c) - c, c)
        k = kmin[sid, i] + off
        den = wb[sid, i] - wa[sid, i]
        seg_ids.append(sid)
        ts.append((k - wa[sid, i]) / den)
    sid = np.concatenate(seg_ids)
    t = np.clip(np.concatenate(ts), 0.0, 1.0)
    order = np.lexsort((t, sid))
    sid, t = sid[order], t[order]
    same = sid[1:] == sid[:-1]
    length = np.linalg.norm(B - A, axis=1)
    piece = same & ((t[1:] > t[:-1]) | (length[sid[:-1]] == 0))
    ps = sid[:-1][piece]
    tm = 0.5 * (t[:-1][piece] + t[1:][piece])
    w = wa[ps] + tm[:, None] * (wb[ps] - wa[ps])
    idx = np.floor(w).astype(np.int64)
    if fixed is not None:
        idx[:, fixed[0]] = fixed[1]
    wi, ok = grid.wrapped(idx)
    inside = np.zeros(len(ps), dtype=bool)
    inside[ok] = mask[tuple(wi[ok].T)]
    bad = np.bincount(ps[~inside], minlength=S)
    return bad == 0


def _shortcut(grid: Grid, mask: np.ndarray, V: np.ndarray, fixed=None, passes: int = 2) -> np.ndarray:
    """Greedy shortening: from each kept vertex jump to the farthest of the next vertices (within
    a window) whose straight segment stays in ``mask`` (:func:`_segments_in`)."""
    for _ in range(passes):
        out = [0]
        i = 0
        K = len(V)
        while i < K - 1:
            ks = np.arange(i + 1, min(K, i + 1 + _SHORTCUT_WINDOW))
            ok = _segments_in(grid, mask, np.repeat(V[i : i + 1], len(ks), axis=0), V[ks], fixed)
            good = ks[ok]
            i = int(good.max()) if len(good) else i + 1
            out.append(i)
        if len(out) == len(V):
            break
        V = V[out]
    return V


# ------------------------------------------------------------------- goal transversals
@dataclass
class Transversal:
    """An arc of M_g crossing the slab of layer ``layer`` of ``joint`` from face to face: its
    samples (one chart; first and last on or beyond opposite faces), the unwrapped layer index of
    the slab in that chart, and the (wrapped) cells of the layer the arc may touch."""

    joint: int
    layer: int
    layer_unwrapped: int
    samples: np.ndarray
    cells: np.ndarray


def _chord_cells(grid: Grid, P: np.ndarray, Q: np.ndarray, tol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cells (unwrapped indices) whose boxes meet the chords' boxes widened by ``tol`` [rad];
    returns (cells (k, n), chord id (k,))."""
    lo = np.floor(grid.coords(np.minimum(P, Q) - tol)).astype(np.int64)
    hi = np.floor(grid.coords(np.maximum(P, Q) + tol)).astype(np.int64)
    span = hi - lo + 1
    out, ids = [], []
    smax = int(span.max()) if len(span) else 1
    for off in np.ndindex(*([smax] * P.shape[1])):
        o = np.array(off)
        ok = np.all(o < span, axis=1)
        out.append(lo[ok] + o)
        ids.append(np.flatnonzero(ok))
    return np.concatenate(out), np.concatenate(ids)


def _goal_transversals(robot: Robot, grid: Grid, comps: list[np.ndarray], closed: list[bool], sag: float) -> list[Transversal]:
    """Every transversal of every layer of every joint (module docstring, step 4).  A closed
    component is walked twice round (one chart) so that arcs through its closing sample are seen;
    each arc is kept once (its first sample in the first lap)."""
    out: list[Transversal] = []
    tol = np.full(robot.n, 2 * sag + 1e-9)
    for U, is_closed in zip(comps, closed):
        if len(U) < 2:
            continue
        N = len(U)
        if is_closed:
            last = U[-1] + _wrap_diff(robot, U[-1], U[0])
            ext = np.concatenate([U, U + (last - U[0])])
        else:
            ext = U
        L = len(ext)
        # the cells every chord may touch, grouped by chord
        cells, cid = _chord_cells(grid, ext[:-1], ext[1:], tol)
        order = np.argsort(cid, kind="stable")
        cells, cid = cells[order], cid[order]
        ptr = np.searchsorted(cid, np.arange(L))
        for j in range(robot.n):
            w = (ext[:, j] - grid.lo[j]) / grid.h[j]
            on_face = w == np.floor(w)
            layer = np.floor(w).astype(np.int64)
            # runs of consecutive samples strictly inside one layer: [i, k]
            inner = ~on_face
            brk = np.ones(L, dtype=bool)
            brk[1:] = on_face[:-1] | (layer[1:] != layer[:-1])
            i_s = np.flatnonzero(inner & brk)
            endm = np.ones(L, dtype=bool)
            endm[:-1] = on_face[1:] | (layer[1:] != layer[:-1])
            k_s = np.flatnonzero(inner & endm)
            m = layer[i_s]
            a, b = i_s - 1, k_s + 1
            ok = (a >= 0) & (b < L) & (b - a <= N)
            if is_closed:
                ok &= a < N
            a, b, m = a[ok], b[ok], m[ok]
            wa, wb = w[a], w[b]
            cross = ((wa <= m) & (wb >= m + 1)) | ((wa >= m + 1) & (wb <= m))
            for aa, bb, mm in zip(a[cross], b[cross], m[cross]):
                cs = cells[ptr[aa] : ptr[bb]]
                cs = cs[cs[:, j] == mm]
                wc, okc = grid.wrapped(cs)
                mw = int(mm % grid.N[j]) if grid.wrap[j] else int(mm)
                if 0 <= mw < grid.N[j] and okc.any():
                    out.append(Transversal(j, mw, int(mm), ext[aa : bb + 1].copy(), wc[okc]))
    return out


def _wrap_diff(robot: Robot, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    return np.where(robot.continuous, d - 2 * math.pi * np.round(d / (2 * math.pi)), d)


def _unwrapped(robot: Robot, S: np.ndarray) -> np.ndarray:
    if len(S) < 2:
        return S.copy()
    d = _wrap_diff(robot, S[:-1], S[1:])
    return S[0] + np.concatenate([np.zeros((1, robot.n)), np.cumsum(d, axis=0)])


def _project(kin, Q: np.ndarray, xp: np.ndarray, iters: int = 5) -> np.ndarray:
    """Batched minimum-norm Newton steps onto the manifold."""
    Q = np.array(Q, float)
    for _ in range(iters):
        e = kin.residuals(Q, xp)
        J = kin.jacobians(Q)
        y = np.linalg.solve(np.einsum("kmi,kli->kml", J, J), e[..., None])[..., 0]
        Q += np.einsum("kmi,km->ki", J, y)
    return Q


def _chord_sag(robot: Robot, comps: list[np.ndarray], closed: list[bool], xp: np.ndarray) -> float:
    """Largest distance from a chord midpoint of the traced polyline to the manifold (the chord's
    sag, measured by projecting the midpoints)."""
    kin = kinematics(robot)
    mids = []
    for U, c in zip(comps, closed):
        if len(U) < 2:
            continue
        V = np.vstack([U, U[-1] + _wrap_diff(robot, U[-1], U[0])]) if c else U
        mids.append(0.5 * (V[:-1] + V[1:]))
    if not mids:
        return 0.0
    M = np.concatenate(mids)
    P = _project(kin, M, xp)
    d = np.linalg.norm(P - M, axis=1)
    d = d[np.isfinite(d)]
    return float(d.max()) if len(d) else 0.0


# ------------------------------------------------------------------------------- results
@dataclass
class CompleteData:
    """What :func:`recovery_complete` needs: the grid, the free cells, F, the goal transversals,
    the goal's task parameter and the margin."""

    grid: Grid
    free: np.ndarray
    F: np.ndarray
    transversals: list[Transversal]
    xp: np.ndarray
    margin: float
    path_cells: np.ndarray


@dataclass
class CompletePlan(Plan):
    """A :class:`ftplan.solver.planning.Plan` from the complete method (``surface`` is None,
    ``stats["method"] == "complete"``); ``complete_data`` is set for guaranteed plans."""

    complete_data: CompleteData | None = field(repr=False, default=None)


#: largest grid the complete method builds (cells); 1.5-degree cells on the torus are 13.8 million
MAX_CELLS = 25_000_000


def supports(robot: Robot) -> bool:
    """Whether :func:`plan_complete` handles this robot (planar 3R, tip position task)."""
    return robot.kind == "planar" and robot.n == 3 and robot.task == "position"


def _check_robot(robot: Robot, obstacles: Obstacles) -> None:
    if robot.r != 1:
        raise InvalidInputError(f"failure-tolerant planning needs one degree of redundancy; this robot has r = {robot.r}")
    if not supports(robot):
        raise InvalidInputError("the complete method supports planar three-joint arms with a position task")
    if len(obstacles) and obstacles.dim != robot.dim:
        raise InvalidInputError(f"obstacles are {obstacles.dim}-D but the robot's workspace is {robot.dim}-D")


def plan_complete(
    robot: Robot,
    start: np.ndarray,
    goal: np.ndarray,
    obstacles: Obstacles,
    resolution_deg: float = 2.0,
    time_limit_s: float = 10.0,
    step_deg: float = 2.0,
) -> CompletePlan:
    """Resolution-complete failure-tolerant plan (module docstring).  Status ``guaranteed``
    (path, recovery data), ``necessary_condition_failed`` (no collision-free configuration on M_s
    or on M_g) or ``no_failure_surface`` (no failure-tolerant path exists at this resolution)."""
    _check_robot(robot, obstacles)
    if not (math.isfinite(resolution_deg) and 0.25 <= resolution_deg <= 30):
        raise InvalidInputError(f"resolution_deg must be in [0.25, 30], got {resolution_deg}")
    grid = make_grid(robot, resolution_deg)
    if math.prod(grid.N) > MAX_CELLS:
        raise InvalidInputError(
            f"resolution_deg = {resolution_deg:g} gives {math.prod(grid.N)} cells, more than the {MAX_CELLS} the complete method builds"
        )
    t0 = time.perf_counter()
    deadline = t0 + time_limit_s
    timings = {"manifolds": 0.0, "occupancy": 0.0, "slices": 0.0, "search": 0.0, "total": 0.0}
    start = np.asarray(start, float)
    goal = np.asarray(goal, float)
    kin = kinematics(robot)
    options = PlanOptions(step_deg=step_deg, time_limit_s=time_limit_s)
    result = dict(robot=robot, goal=goal, obstacles=obstacles, options=options)
    n = robot.n

    def check_time(what: str) -> None:
        if time.perf_counter() > deadline:
            raise TimeBudgetExceededError(
                f"complete planning ran past its time budget of {time_limit_s:g} s ({what})", time_limit_s=time_limit_s
            )

    trace = min(0.5, resolution_deg / 4)
    ms = _manifold(robot, start, "start", trace)
    mg = _manifold(robot, goal, "goal", trace)
    S_s = np.concatenate([c.samples for c in ms.components])
    S_g = np.concatenate([c.samples for c in mg.components])
    g_comps = [_unwrapped(robot, c.samples) for c in mg.components]
    g_closed = [c.closed for c in mg.components]
    t1 = time.perf_counter()
    timings["manifolds"] = (t1 - t0) * 1e3
    lever = kin.lever_arms
    margin = float(np.sum(lever * grid.h) / 2)
    stats: dict = {
        "method": METHOD,
        "resolution_deg": float(resolution_deg),
        "grid": list(grid.N),
        "margin": margin,
        "free_fraction": 0.0,
        "F_fraction": 0.0,
        "transversals": 0,
        "start_cells": 0,
        "goal_cells": 0,
        "path_cells": 0,
    }

    def done(status, reason, path=None, data=None):
        t_end = time.perf_counter()
        timings["total"] = (t_end - t0) * 1e3
        if path is None:
            return CompletePlan(status, reason, None, None, np.zeros((0, n)), np.zeros((0, n)), None, None, stats, timings, **result)
        # no failure box: recoveries may use any free cell of their slice, not a box around the path
        return CompletePlan(
            status,
            reason,
            path[0].copy(),
            path[-1].copy(),
            path,
            path[-1:].copy(),
            None,
            None,
            stats,
            timings,
            **result,
            complete_data=data,
        )

    # collision-free samples of the manifolds (point check, as the surface method's step 2)
    radii = _link_radii(robot)

    def clear(Q):
        return np.full(len(Q), np.inf) if len(obstacles) == 0 else clearance(joint_points(robot, Q), obstacles, radii)

    if not np.any(clear(S_s) > 0):
        return done(STATUS_NC_FAILED, "no collision-free configuration on the start self-motion manifold")
    if not np.any(clear(S_g) > 0):
        return done(STATUS_NC_FAILED, "no collision-free configuration on the goal self-motion manifold")
    check_time("manifolds")

    free = occupancy(robot, grid, obstacles, margin)
    t2 = time.perf_counter()
    timings["occupancy"] = (t2 - t1) * 1e3
    stats["free_fraction"] = float(free.mean())
    check_time("occupancy")

    sag = _chord_sag(robot, g_comps, g_closed, kin.target_param(goal))
    trans = _goal_transversals(robot, grid, g_comps, g_closed, sag)
    F = free.copy()
    valid: list[Transversal] = []
    for j in range(n):
        comp = _label(free, grid.wrap, tuple(a for a in range(n) if a != j))
        ids = []
        for tr in (t for t in trans if t.joint == j):
            c = comp[tuple(tr.cells.T)]
            if np.all(c > 0) and np.all(c == c[0]):
                ids.append(int(c[0]))
                valid.append(tr)
        lut = np.zeros(int(comp.max()) + 1, dtype=bool)
        lut[ids] = True
        lut[0] = False
        F &= lut[comp]
        del comp
        check_time("failure slices")
    t3 = time.perf_counter()
    timings["slices"] = (t3 - t2) * 1e3
    stats["transversals"] = len(valid)
    stats["F_fraction"] = float(F.mean())
    stats["goal_chord_sag_rad"] = sag

    # start and goal cells
    cs, oks = grid.wrapped(np.floor(grid.coords(S_s)).astype(np.int64))
    cg, okg = grid.wrapped(np.floor(grid.coords(S_g)).astype(np.int64))
    in_s = np.zeros(len(S_s), bool)
    in_s[oks] = F[tuple(cs[oks].T)]
    in_g = np.zeros(len(S_g), bool)
    in_g[okg] = F[tuple(cg[okg].T)]
    stats["start_cells"] = int(len(np.unique(cs[in_s], axis=0))) if in_s.any() else 0
    stats["goal_cells"] = int(len(np.unique(cg[in_g], axis=0))) if in_g.any() else 0

    def none(why: str):
        timings["search"] = (time.perf_counter() - t3) * 1e3
        return done(STATUS_NO_SURFACE, f"no failure-tolerant path exists at {resolution_deg:g} degree resolution: {why}")

    if not in_s.any():
        return none("no start configuration lies in a cell from which every single-joint failure still reaches the goal")
    if not in_g.any():
        return none("no goal configuration lies in a cell from which every single-joint failure still reaches the goal")
    # one labelling of F rules out the search when no start cell shares a component with a goal cell
    lab = _label(F, grid.wrap, tuple(range(n)))
    gl = np.unique(lab[tuple(cg[in_g].T)])
    sl = lab[tuple(cs[in_s].T)]
    reach = np.isin(sl, gl)
    del lab
    if not reach.any():
        return none("the cells of F holding start configurations are not connected to those holding goal configurations")
    check_time("search")
    targets = np.zeros(grid.N, dtype=bool)
    targets[tuple(cg[in_g].T)] = True
    src = cs[in_s][reach]
    cells = _bfs(F, grid.wrap, src, targets)
    if cells is None:  # pragma: no cover - the labelling said they are connected
        raise SolverFailedError("internal error: the search found no path between connected cells", status="search")
    # start and goal configurations inside the end cells, path in one chart
    s_idx = np.flatnonzero(in_s & np.all(cs == cells[0], axis=1))
    g_idx = np.flatnonzero(in_g & np.all(cg == cells[-1], axis=1))
    c0 = grid.centers(cells[0])
    theta_s = S_s[s_idx[np.argmin(np.linalg.norm(S_s[s_idx] - c0, axis=1))]]
    first = np.floor(grid.coords(theta_s)).astype(np.int64)
    U = _unwrap_cells(grid, cells, first, list(range(n)))
    cK = grid.centers(U[-1])
    gi = g_idx[np.argmin(np.linalg.norm(_wrap_diff(robot, cK, S_g[g_idx]), axis=1))]
    theta_g = cK + _wrap_diff(robot, cK, S_g[gi])
    # lift exactly: a lift by whole turns keeps the configuration
    theta_g = np.where(robot.continuous, S_g[gi] + 2 * math.pi * np.round((theta_g - S_g[gi]) / (2 * math.pi)), S_g[gi])
    V = np.vstack([theta_s, grid.centers(U), theta_g])
    V = _shortcut(grid, F, V)
    path = _densify(V, step_deg * DEG)
    chk = segments_free(path[:-1], path[1:], lambda th: joint_points(robot, th), lever, obstacles, radii)
    if len(path) > 1 and not chk.free.all():  # pragma: no cover - F cells are free boxes
        raise SolverFailedError("internal error: the complete path is not proven collision-free", status="complete")
    stats["path_cells"] = int(len(cells))
    timings["search"] = (time.perf_counter() - t3) * 1e3
    data = CompleteData(grid, free, F, valid, kin.target_param(goal), margin, cells)
    return done(
        STATUS_GUARANTEED,
        f"failure-tolerant path through {len(cells)} grid cells ({resolution_deg:g} degree cells) from each of which every "
        "single-joint failure has a proven collision-free way to the goal",
        path,
        data,
    )


# ------------------------------------------------------------------------------ recovery
def _containing_cells(grid: Grid, q: np.ndarray, eps: float = _BOX_EPS) -> np.ndarray:
    """Unwrapped indices of the cells whose closed boxes (widened by ``eps`` cell widths) contain
    q, the floor cell first."""
    w = grid.coords(q)
    base = np.floor(w).astype(np.int64)
    out = [base]
    for off in np.ndindex(*([3] * len(q))):
        o = np.array(off) - 1
        if not o.any():
            continue
        c = base + o
        if np.all((w >= c - eps) & (w <= c + 1 + eps)):
            out.append(c)
    return np.array(out)


def recovery_complete(plan: Plan, joint: int, at: float | None = None, configuration: np.ndarray | None = None) -> Recovery:
    """The recovery after ``joint`` locks at a point of the nominal path (``at`` in [0, 1] by arc
    length, or a ``configuration`` on the path): a path at ``theta_j = v`` through free cells of
    the failure cell's layer to a goal configuration with ``theta_j = v`` (module docstring),
    proven with :func:`ftplan.solver.geometry.segments_free`."""
    data = getattr(plan, "complete_data", None)
    if plan.status != STATUS_GUARANTEED or data is None:
        raise InvalidInputError(f"there is no complete plan to recover on (plan status: {plan.status})")
    robot = plan.robot
    n = robot.n
    if not 0 <= joint < n:
        raise InvalidInputError(f"joint must be in 0..{n - 1} (0-based), got {joint}")
    path = plan.path
    if configuration is not None:
        q = np.asarray(configuration, float)
        best = (np.inf, path[0])
        for a, b in zip(path[:-1], path[1:]) if len(path) > 1 else [(path[0], path[0])]:
            ab = b - a
            u = float(np.clip(np.dot(q - a, ab) / max(np.dot(ab, ab), 1e-300), 0, 1))
            pt = a + u * ab
            dist = float(np.linalg.norm(pt - q))
            if dist < best[0]:
                best = (dist, pt)
        if best[0] > 1e-6:
            raise InvalidInputError(f"the failure configuration is {best[0]:.3g} rad from the nominal path; give a point of the path")
        p = best[1]
    else:
        if at is None or not math.isfinite(at) or not (0.0 <= at <= 1.0):
            raise InvalidInputError(f"failure 'at' must be in [0, 1], got {at}")
        p, _, _ = _point_on_path(path, at)
    j = joint
    v = float(p[j])
    kin = kinematics(robot)
    xp = data.xp
    grid = data.grid
    tol_goal = 1e-6 * robot.reach
    err0 = float(np.linalg.norm(np.asarray(kin.residual(p, xp)).ravel()))
    if err0 <= 1e-9 * robot.reach:  # failed at the goal
        return Recovery(j, v, p[None].copy(), err0)
    # the cell of F holding p
    cand = _containing_cells(grid, p)
    wc, ok = grid.wrapped(cand)
    inF = np.zeros(len(cand), bool)
    inF[ok] = data.F[tuple(wc[ok].T)]
    if not inF.any():
        raise SolverFailedError("internal error: the failure point lies in no cell of F", status="recovery")
    c_un = cand[int(np.argmax(inF))]
    c = wc[int(np.argmax(inF))]
    m = int(c[j])
    others = [i for i in range(n) if i != j]
    layer = data.free.take(m, axis=j)
    lab = _label(layer, grid.wrap[others], tuple(range(n - 1)))
    comp = lab[tuple(c[others])]
    frac = float(np.clip(grid.coords(p)[j] - c_un[j], 0.0, 1.0))
    goal_cell = g = None
    for tr in data.transversals:
        if tr.joint != j or tr.layer != m or lab[tuple(tr.cells[0][others])] != comp:
            continue
        target = grid.lo[j] + (tr.layer_unwrapped + frac) * grid.h[j]
        vals = tr.samples[:, j] - target
        for i in np.flatnonzero(vals[:-1] * vals[1:] <= 0):
            a, b = tr.samples[i], tr.samples[i + 1]
            u = 0.5 if vals[i] == vals[i + 1] else vals[i] / (vals[i] - vals[i + 1])
            q0 = a + u * (b - a)
            q0[j] = v
            qg = _polish(kin, q0, xp, fixed=j, iters=30)
            qg[j] = v
            err = float(np.linalg.norm(np.asarray(kin.residual(qg, xp)).ravel()))
            if not np.isfinite(err) or err > tol_goal:
                continue
            cc = _containing_cells(grid, qg)
            cw, okc = grid.wrapped(cc)
            for k in np.flatnonzero(okc):
                if layer[tuple(cw[k][others])] and lab[tuple(cw[k][others])] == comp:
                    goal_cell, g = cc[k], qg
                    break
            if g is not None:
                break
        if g is not None:
            break
    if g is None:
        raise SolverFailedError(
            f"internal error: no goal configuration with joint {j} at {v:.6g} found in the failure cell's component",
            status="recovery",
        )
    tgt = np.zeros(layer.shape, bool)
    gw, _ = grid.wrapped(goal_cell)
    tgt[tuple(gw[others])] = True
    cells2 = _bfs(layer, grid.wrap[others], c[others][None], tgt)
    if cells2 is None:  # pragma: no cover - same component
        raise SolverFailedError("internal error: no grid path in the failure slice", status="recovery")
    U2 = _unwrap_cells(grid, cells2, c_un[others], others)
    C = np.zeros((len(U2), n))
    C[:, others] = grid.centers(np.insert(U2, j, 0, axis=1))[:, others]
    C[:, j] = v
    # lift g into the last cell of the chart
    assert goal_cell is not None
    shift = U2[-1] - goal_cell[others]
    g = g.copy()
    g[others] += np.where(grid.wrap[others], 2 * math.pi * np.round(shift / np.asarray(grid.N)[others]), 0.0)
    V = np.vstack([p, C, g])
    V[:, j] = v
    V = _shortcut(grid, data.free, V, fixed=(j, m))
    dense = _densify(V, plan.options.step_deg * DEG)
    dense[:, j] = v
    dense[-1] = g
    err = float(np.linalg.norm(np.asarray(kin.residual(dense[-1], xp)).ravel()))
    chk = segments_free(dense[:-1], dense[1:], lambda th: joint_points(robot, th), kin.lever_arms, plan.obstacles, _link_radii(robot))
    if len(dense) > 1 and not chk.free.all():
        raise SolverFailedError("internal error: the recovery path is not proven collision-free", status="recovery")
    return Recovery(j, v, dense, err)
