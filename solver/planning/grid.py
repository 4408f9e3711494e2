"""The grid of the resolution-complete method (:mod:`ftplan.solver.planning.complete`): cells,
occupancy, connected components, breadth-first search and the exact segment-in-cells test.

A cell is the closed box ``prod_i [lo_i + k_i h_i, lo_i + (k_i + 1) h_i]`` (radians); indices of a
continuous joint are taken modulo ``N_i``.  A cell is *free* when the clearance at its centre
exceeds the displacement margin ``sum_i lever_i h_i / 2`` (length units): every point of the box is
reached from the centre by a straight motion of at most ``h_i / 2`` per joint, which moves no arm
point further than that margin, so the whole box is collision-free.

:func:`link_margins` gives tighter margins, one per link and cell (the same argument per link: a
point of link k moves at ``|dp/dt| <= sum_i |delta_i| |p - J_i|`` along the straight motion, with
``|p - J_i|`` bounded over the cell), which :func:`occupancy` accepts in place of the one number.

With a C compiler the heavy loops of :func:`occupancy` (link 2 per pair and disc, link 3's reach
test and the painting of its blocked intervals) run in :mod:`.grid_kernel` with the same
floating-point formulas (the inverse trigonometric functions stay in numpy), so both paths give the
same cells but where a clearance lies within rounding of its margin (each path's free cells are
free by its own clearances).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ftplan.solver.geometry.obstacles import Obstacles
from ftplan.solver.native import grid as grid_kernel
from ftplan.solver.robots import Robot
from ftplan.solver.units import DEG

#: closed-box membership tolerance [cell widths] when locating a configuration in the grid
BOX_EPS = 1e-9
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


#: per-link margins of a planar 3R grid [length]: link 1 (scalar), links 2 and 3 per theta_1 cell (N1,)
LinkMargins = tuple[float, np.ndarray, np.ndarray]


def _link_lengths(robot: Robot) -> np.ndarray:
    """Link lengths of the planar chain, from the robot protocol (the polyline at theta = 0)."""
    return np.linalg.norm(np.diff(robot.joint_points(np.zeros((1, 3)))[0], axis=0), axis=1)


def link_margins(robot: Robot, grid: Grid) -> LinkMargins:
    """Per-link displacement margins of the cells of a planar 3R arm [length] (module docstring).

    With joint points ``J_0 = 0, J_1 = p1, J_2 = p2`` and links ``L_0, L_1, L_2``: a point of link 1
    is within ``L_0`` of ``J_0``; of link 2 within ``max(L_0, |p2|)`` of ``J_0`` and ``L_1`` of
    ``J_1``; of link 3 within ``|p2| + L_2`` of ``J_0``, ``L_1 + L_2`` of ``J_1`` and ``L_2`` of
    ``J_2``.  ``|p2|^2 = L_0^2 + L_1^2 + 2 L_0 L_1 cos theta_1`` is bounded by its largest value over
    the cell's ``theta_1`` interval.  Margin of link k = ``sum_i (h_i / 2) * bound_i``; each is at
    most the uniform margin ``sum_i lever_i h_i / 2``."""
    L = _link_lengths(robot)
    h = grid.h
    t1 = grid.lo[1] + (np.arange(grid.N[1]) + 0.5) * h[1]
    a, b = t1 - h[1] / 2, t1 + h[1] / 2
    two_pi = 2 * math.pi
    has_zero = np.ceil(a / two_pi) <= np.floor(b / two_pi)
    cmax = np.where(has_zero, 1.0, np.maximum(np.cos(a), np.cos(b)))
    p2 = np.sqrt(np.maximum(L[0] ** 2 + L[1] ** 2 + 2 * L[0] * L[1] * cmax, 0.0))
    m1 = float(L[0] * h[0] / 2)
    m2 = np.maximum(L[0], p2) * h[0] / 2 + L[1] * h[1] / 2
    m3 = (p2 + L[2]) * h[0] / 2 + (L[1] + L[2]) * h[1] / 2 + L[2] * h[2] / 2
    return m1, m2, m3


def _margins_per_link(grid: Grid, margin: float | LinkMargins) -> tuple[float, np.ndarray, np.ndarray]:
    """The margins of :func:`occupancy` per link: link 1's, links 2's and 3's per ``theta_1`` cell."""
    if isinstance(margin, tuple):
        return float(margin[0]), np.asarray(margin[1], float), np.asarray(margin[2], float)
    return float(margin), np.full(grid.N[1], float(margin)), np.full(grid.N[1], float(margin))


def _links_1_2(
    L: np.ndarray, rho: np.ndarray, t: list[np.ndarray], cx: np.ndarray, cy: np.ndarray, R: np.ndarray, m1: float, m2: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Links 1 and 2 of :func:`occupancy` (separable: link 1 per ``theta_0``, link 2 per
    ``(theta_0, theta_1)``); returns (the (N0, N1) pairs whose links 1-2 are clear, the elbow
    positions p2 (x, y), the direction ``phi2 = theta_0 + theta_1`` of link 2)."""
    # link 1: base -> p1(theta_0)
    p1x, p1y = L[0] * np.cos(t[0]), L[0] * np.sin(t[0])
    d1 = _seg_clear(0.0, 0.0, p1x[:, None], p1y[:, None], cx[None], cy[None]) - R[None] - rho[0]
    ok1 = d1.min(axis=1) > m1  # (N0,)
    # link 2: p1 -> p2(theta_0, theta_1)
    phi2 = t[0][:, None] + t[1][None, :]
    p2x = p1x[:, None] + L[1] * np.cos(phi2)
    p2y = p1y[:, None] + L[1] * np.sin(phi2)
    ok2 = grid_kernel.link2_ok(p1x, p1y, p2x, p2y, cx, cy, R, rho[1], m2, ok1)
    if ok2 is None:
        d2 = _seg_clear(p1x[:, None, None], p1y[:, None, None], p2x[..., None], p2y[..., None], cx, cy) - R - rho[1]
        ok2 = (d2.min(axis=2) > m2[None, :]) & ok1[:, None]  # (N0, N1)
    return ok2, p2x, p2y, phi2


def _link3_reach(
    ex: np.ndarray, ey: np.ndarray, m3p: np.ndarray, cx: np.ndarray, cy: np.ndarray, R: np.ndarray, rho3: float, L3: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Link 3 of :func:`occupancy`, from the elbows ``(ex, ey)``: the (elbow, obstacle) pairs it can
    reach (closer than ``l_3 + r_p + rho_3 + margin``); returns (elbow index, elbow-centre distance,
    the blocking radius ``r_p + rho_3 + margin``, the direction of the centre)."""
    cand = grid_kernel.link3_candidates(ex, ey, m3p, cx, cy, R, rho3, L3)
    if cand is None:
        acx, acy = cx[None] - ex[:, None], cy[None] - ey[:, None]
        rho_c = np.hypot(acx, acy)  # elbow-centre distances (pairs, P)
        Reff = R[None] + rho3 + m3p[:, None]  # blocked iff dist(centre, link 3) <= Reff
        pp, oo = np.nonzero(rho_c <= Reff + L3)
        return pp, rho_c[pp, oo], Reff[pp, oo], np.arctan2(acy[pp, oo], acx[pp, oo])
    # the same test on a superset of the pairs it selects (grid_kernel.link3_candidates)
    pp, oo = cand
    acx_c, acy_c = cx[oo] - ex[pp], cy[oo] - ey[pp]
    rho_c = np.hypot(acx_c, acy_c)
    Reff_c = R[oo] + rho3 + m3p[pp]
    sel = rho_c <= Reff_c + L3
    return pp[sel], rho_c[sel], Reff_c[sel], np.arctan2(acy_c[sel], acx_c[sel])


def _blocked_half_widths(r_: np.ndarray, Rr: np.ndarray, L3: float) -> np.ndarray:
    """Link 3 of :func:`occupancy`: the half-width of the blocked cone of directions per (elbow,
    obstacle) pair, -1 where none is blocked (exact point-segment distance <= Rr)."""
    # the elbow inside the disc -> every direction; the tangent point within reach -> the
    # tangent cone asin(R/rho); else the tip must enter the disc: cos d >= kappa
    # (each inverse sine / cosine evaluated only where its branch is taken: elementwise, the same values)
    with np.errstate(invalid="ignore", divide="ignore"):
        tang = np.sqrt(np.maximum(r_ * r_ - Rr * Rr, 0.0))
        kappa = (r_ * r_ + L3**2 - Rr * Rr) / (2 * r_ * L3)
        inside = r_ <= Rr
        by_tangent = ~inside & (tang <= L3)
        by_tip = ~inside & ~(tang <= L3) & (kappa <= 1)
        half = np.full(len(r_), -1.0)
        half[inside] = np.pi
        half[by_tangent] = np.arcsin(np.clip(Rr[by_tangent] / r_[by_tangent], 0.0, 1.0))
        half[by_tip] = np.arccos(np.clip(kappa[by_tip], -1, 1))
    return half


def _paint_blocked(free: np.ndarray, grid: Grid, pairs: np.ndarray, pp: np.ndarray, s0: np.ndarray, half: np.ndarray) -> None:
    """Link 3 of :func:`occupancy` without the compiled kernel: the free ``theta_2`` cells of each
    pair ``pairs`` (in ``free``), those outside every blocked interval ``[s0, s0 + 2 half]`` of the
    pair (its lifts by one and two turns included)."""
    N0, N1, N2 = grid.N
    lo2, h2 = grid.lo[2], grid.h[2]
    hi2 = lo2 + N2 * h2
    two_pi = 2 * np.pi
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
    r_all = np.concatenate([r for r, _, _ in rows_k])
    klo_all = np.concatenate([k for _, k, _ in rows_k])
    khi_all = np.concatenate([k for _, _, k in rows_k])
    # a cell is blocked iff some interval [klo, khi] of its row holds it: (starts - ends) summed along the row > 0
    size = len(pairs) * (N2 + 1)
    diff = np.bincount(r_all * (N2 + 1) + klo_all, minlength=size) - np.bincount(r_all * (N2 + 1) + khi_all + 1, minlength=size)
    blocked = np.cumsum(diff.reshape(len(pairs), N2 + 1), axis=1)[:, :N2] > 0
    free.reshape(N0 * N1, N2)[pairs] = ~blocked


def occupancy(robot: Robot, grid: Grid, obstacles: Obstacles, margin: float | LinkMargins) -> np.ndarray:
    """(N0, N1, N2) bool: clearance at the cell centre > ``margin`` (a planar 3R arm); ``margin``
    is one number for every link, or :data:`LinkMargins` (link k's clearance against its own
    margin; margins may be negative, as long as every disc radius plus the link radius exceeds
    minus link 3's margin).

    Separable: link 1 depends on ``theta_0`` only, link 2 on ``(theta_0, theta_1)``; link 3 is
    evaluated per cell only for elbow positions whose links 1-2 are clear and only against the
    obstacles that link 3 can reach from that elbow (closer than ``l_3 + r_p + rho_3 + margin``)."""
    N0, N1, N2 = grid.N
    if len(obstacles) == 0:
        return np.ones(grid.N, dtype=bool)
    m1, m2, m3 = _margins_per_link(grid, margin)
    L = _link_lengths(robot)
    radii = robot.segment_radii()
    rho = np.zeros(3) if radii is None else np.asarray(radii, dtype=float)
    C, R = obstacles.centers, obstacles.radii
    t = [grid.lo[i] + (np.arange(n) + 0.5) * grid.h[i] for i, n in enumerate(grid.N)]
    cx, cy = C[:, 0], C[:, 1]
    ok2, p2x, p2y, phi2 = _links_1_2(L, rho, t, cx, cy, R, m1, m2)
    free = np.zeros(grid.N, dtype=bool)
    pairs = np.flatnonzero(ok2.ravel())
    if not len(pairs):
        return free
    ex, ey, ph = p2x.ravel()[pairs], p2y.ravel()[pairs], phi2.ravel()[pairs]
    # link 3 from the elbow p2, direction phi2 + theta_2: only obstacles it can reach matter
    pp, r_, Rr, alpha = _link3_reach(ex, ey, m3[pairs % N1], cx, cy, R, rho[2], L[2])
    half = _blocked_half_widths(r_, Rr, L[2])
    keep = half >= 0
    pp, alpha, half = pp[keep], alpha[keep], half[keep]
    lo2, h2 = grid.lo[2], grid.h[2]
    hi2 = lo2 + N2 * h2
    two_pi = 2 * np.pi
    start = alpha - ph[pp] - half  # blocked theta_2 in [start, start + 2 half] (mod 2 pi)
    s0 = lo2 + np.mod(start - lo2, two_pi) - two_pi
    if not grid_kernel.paint_link3(free, pairs, pp, s0, half, lo2, h2, hi2, two_pi):
        _paint_blocked(free, grid, pairs, pp, s0, half)
    return free


# ------------------------------------------------------------------------- labelling
def label(mask: np.ndarray, wrap: np.ndarray, axes: tuple[int, ...]) -> np.ndarray:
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


def bfs(mask: np.ndarray, wrap: np.ndarray, sources: np.ndarray, targets: np.ndarray) -> np.ndarray | None:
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
    # parents stored plus 2 in zero-filled int32 arrays (0 unvisited, 1 root, p + 2 parent p): np.zeros maps
    # fresh pages, touched only where the search goes (flat indices < 2^31: the grid is capped far below)
    got = grid_kernel.bfs_parents(mask, wrap, src, dst)
    if got is not None:  # the same loop in C (grid_kernel.bfs_parents)
        meet_c, par = got
        return None if meet_c < 0 else _chain(par, meet_c, mask.shape)
    par = [np.zeros(mask.size, dtype=np.int32), np.zeros(mask.size, dtype=np.int32)]
    par[0][src] = 1
    par[1][dst] = 1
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
            keep[ok] = flat_mask[f[ok]] & (P[f[ok]] == 0)
            cands.append(f[keep])
            pas.append(fr[keep])
        cand = np.concatenate(cands)
        pa = np.concatenate(pas)
        new, first = np.unique(cand, return_index=True)
        P[new] = pa[first] + 2
        front[side] = new
        hit = new[Q[new] != 0]
        if len(hit):
            meet = int(hit.min())
    if meet is None:
        return None
    return _chain(par, meet, mask.shape)


def _chain(par: list[np.ndarray], meet: int, shape: tuple[int, ...]) -> np.ndarray:
    """The cell path source -> meet -> target of a bidirectional search's parents (plus 2)."""
    chains = []
    for side in (0, 1):
        c = [meet]
        while par[side][c[-1]] >= 2:
            c.append(int(par[side][c[-1]]) - 2)
        chains.append(c)
    chain = chains[0][::-1] + chains[1][1:]
    return np.stack(np.unravel_index(np.array(chain), shape), axis=1)


def unwrap_cells(grid: Grid, cells: np.ndarray, first: np.ndarray, axes: list[int]) -> np.ndarray:
    """Wrapped cell path (k, len(axes)) -> unwrapped indices continuing from ``first`` (steps of
    -1, 0, 1 per axis)."""
    N = np.asarray(grid.N)[axes]
    w = grid.wrap[axes]
    d = np.diff(cells, axis=0)
    d = np.where(w, np.mod(d + 1, N) - 1, d)
    return first + np.concatenate([np.zeros((1, len(axes)), dtype=np.int64), np.cumsum(d, axis=0)])


# ---------------------------------------------------------------- exact segment-in-cells test
def segments_in(grid: Grid, mask: np.ndarray, A: np.ndarray, B: np.ndarray, fixed: tuple[int, int] | None = None) -> np.ndarray:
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


def shortcut(grid: Grid, mask: np.ndarray, V: np.ndarray, fixed=None, passes: int = 2) -> np.ndarray:
    """Greedy shortening: from each kept vertex jump to the farthest of the next vertices (within
    a window) whose straight segment stays in ``mask`` (:func:`_segments_in`)."""
    for _ in range(passes):
        out = [0]
        i = 0
        K = len(V)
        while i < K - 1:
            ks = np.arange(i + 1, min(K, i + 1 + _SHORTCUT_WINDOW))
            ok = segments_in(grid, mask, np.repeat(V[i : i + 1], len(ks), axis=0), V[ks], fixed)
            good = ks[ok]
            i = int(good.max()) if len(good) else i + 1
            out.append(i)
        if len(out) == len(V):
            break
        V = V[out]
    return V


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


def containing_cells(grid: Grid, q: np.ndarray, eps: float = BOX_EPS) -> np.ndarray:
    """Unwrapped indices of the cells whose closed boxes (widened by ``eps`` cell widths) contain
    q, the floor cell first (then the neighbours in ``np.ndindex`` order of their offsets)."""
    w = grid.coords(q)
    base = np.floor(w).astype(np.int64)
    c = base + _neighbour_offsets(len(w))
    keep = np.all((w >= c - eps) & (w <= c + 1 + eps), axis=1)
    return np.vstack([base[None], c[keep]])


@functools.cache
def _neighbour_offsets(n: int) -> np.ndarray:
    """The ``3**n - 1`` non-zero offsets in {-1, 0, 1}^n, in ``np.ndindex`` order."""
    o = np.array(list(np.ndindex(*([3] * n))), dtype=np.int64) - 1
    o = o[o.any(axis=1)]
    o.setflags(write=False)
    return o

