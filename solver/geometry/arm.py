"""Collision geometry and sound motion checks for serial arms among round obstacles (and, in
the motion check, the shapes of :mod:`ftplan.solver.geometry.shapes`).

Obstacles are a :class:`~ftplan.solver.geometry.obstacles.Scene` (:class:`Obstacles`, re-exported
here, is the scene of discs / balls built from arrays); the clearance functions below take any
scene whose shapes are all discs or balls and work on its vectorised ``round_view()``.

Conventions
-----------
* Workspace dimension ``d`` is 2 (planar arms, circular obstacles) or 3 (spatial
  arms, spherical obstacles).  All lengths (link lengths, radii, clearances, motion
  bounds) are in the same workspace length unit, whatever the caller uses.
* Joint angles are in radians.
* An arm configuration is described by its joint points ``points[k]`` of shape
  ``(L+1, d)``: ``points[k, 0]`` is the base, ``points[k, -1]`` the tip.  Link ``l``
  is the line segment ``[points[k, l], points[k, l+1]]``; with a link radius
  ``rho_l`` it is the capsule of all points within ``rho_l`` of that segment.
* The *clearance* of a configuration is
  ``min over links l and obstacles p of dist(segment l, center p) - radius p - rho_l``:
  positive means free, ``<= 0`` means touching or penetrating.

Everything is vectorized with numpy; Python loops only run over memory chunks and
over rounds of subdivision.  The segment clearance also has a compiled C loop of the same formula
(:mod:`ftplan.solver.native.clearance`), used when a C compiler is there; the two agree to
rounding (a few ulps of the lengths), each exact to its own rounding, so a proof built on the
clearances holds on either path.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ftplan.solver.errors import InvalidInputError, InvalidShapeError
from ftplan.solver.geometry.obstacles import Obstacles, Scene
from ftplan.solver.native.clearance import segment_clearance_native

__all__ = [
    "Obstacles",
    "clearance",
    "segment_clearance",
    "in_collision",
    "motion_bound",
    "MotionCheck",
    "segments_free",
    "segments_free_by",
    "path_free",
    "planar_joint_points",
    "planar_lever_arms",
]

# Number of float64 elements of one (K, L, P, d) temporary inside ``clearance`` (numpy path).
# About five such temporaries are alive at once: 5e4 elements ~ 2 MB, which stays in the caches
# (ten times more ran about twice slower).
_CHUNK_ELEMS = 50_000
# Configurations passed to ``points_fn`` at once inside ``segments_free``.
_EVAL_BLOCK = 65_536


# --------------------------------------------------------------------------- clearance
def _link_radii_array(link_radii, n_links: int) -> np.ndarray:
    if link_radii is None:
        return np.zeros(n_links)
    r = np.asarray(link_radii, dtype=np.float64)
    if r.ndim == 0:
        return np.full(n_links, float(r))
    r = r.reshape(-1)
    if r.shape[0] != n_links:
        raise InvalidShapeError(f"link_radii must have {n_links} entries, got {r.shape[0]}", "link_radii", n_links, r.shape[0])
    return r


def _clearance_chunked(
    points: np.ndarray,
    obstacles: Scene,
    link_radii=None,
    skip_first_link: bool = False,
    chunk_elems: int = _CHUNK_ELEMS,
) -> np.ndarray:
    """Implementation of :func:`clearance` with an explicit chunk size.

    ``chunk_elems`` bounds the number of elements of each (k, l, p, d) temporary.
    The per-element arithmetic does not depend on the chunking, so results are
    bit-identical for every chunk size.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 3:
        raise InvalidShapeError(f"points must have shape (K, L+1, d), got {points.shape}", "points", "(K, L+1, d)", list(points.shape))
    n_links = points.shape[1] - 1
    rho = _link_radii_array(link_radii, max(n_links, 0))
    first = 1 if skip_first_link else 0
    if n_links - first <= 0:
        return np.full(points.shape[0], np.inf)
    return _segment_clearance(points[:, first:-1, :], points[:, first + 1 :, :], obstacles, rho[first:], chunk_elems)


def segment_clearance(a: np.ndarray, b: np.ndarray, obstacles: Scene, radii=None) -> np.ndarray:
    """Signed clearance (K,) of K sets of L capsules among discs / balls (workspace units).

    a, b: (K, L, d) core-segment ends of the capsules; radii: None (0), a scalar or (L,) capsule
    radii.  Returns ``min_{l, p} dist([a_l, b_l], c_p) - r_p - rho_l`` (``+inf`` without obstacles
    or capsules), computed as in :func:`clearance` (which is this function on consecutive joint
    points, with identical arithmetic).
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim != 3 or a.shape != b.shape:
        raise InvalidShapeError(f"a and b must both have shape (K, L, d), got {a.shape} and {b.shape}", "b", list(a.shape), list(b.shape))
    return _segment_clearance(a, b, obstacles, _link_radii_array(radii, a.shape[1]), _CHUNK_ELEMS)


def _segment_clearance(
    a: np.ndarray, b: np.ndarray, obstacles: Scene, rho: np.ndarray, chunk_elems: int, native: bool = True
) -> np.ndarray:
    """The chunked kernel of :func:`segment_clearance` (rho: (L,) radii).

    The compiled loop of :mod:`ftplan.solver.native.clearance` when it is available (and
    ``native``), else numpy: coordinates kept as d separate (k, L', p) arrays (no reductions over a
    short last axis), the temporaries reused in place.  With one obstacle radius r and one capsule
    radius rho for all, the minimum is taken over the squared distances: ``sqrt`` and the
    subtractions are correctly rounded, hence monotonic, so ``min sqrt(s) - r - rho = sqrt(min s) -
    r - rho`` exactly.  The compiled loop evaluates the same formula in the order written here, in
    IEEE double arithmetic without fused multiply-adds; the paths agree to rounding, within a few
    ulps of the lengths involved (tests/solver/geometry/test_geometry.py: ``1e-12 (1 + |c|)`` in units of order 100),
    and need not give the same bits.  Each path's value is an exact distance up to its own
    rounding, so a proof built on either (``segments_free``: ``c0 + c1 > D``) is as sound on one
    as on the other."""
    K, Lp, d = a.shape
    out = np.full(K, np.inf)
    if len(obstacles) and obstacles.dim != d:
        raise InvalidShapeError(f"obstacles are {obstacles.dim}-D but points are {d}-D", "obstacles", d, obstacles.dim)
    view = obstacles.round_view()
    if view is None:
        raise InvalidInputError("the signed clearance is for discs / balls; a scene of other shapes has Scene.distance_lower_bound")
    if K == 0 or Lp == 0 or len(obstacles) == 0:
        return out
    ab = b - a  # (K, L', d) link vectors
    ab2 = np.sum(ab * ab, axis=-1)  # (K, L') squared link lengths
    with np.errstate(divide="ignore"):
        inv_ab2 = np.where(ab2 > 0.0, 1.0 / np.where(ab2 > 0.0, ab2, 1.0), 0.0)

    centers, radii = view
    P = centers.shape[0]
    uniform = bool(np.all(radii == radii[0]) and np.all(rho == rho[0]))
    if native:
        got = segment_clearance_native(a, ab, inv_ab2, centers, radii, rho, uniform)
        if got is not None:
            return got
    chunk_elems = max(int(chunk_elems), 1)
    pc = int(max(1, min(P, chunk_elems // max(Lp * d, 1))))
    kc = int(max(1, min(K, chunk_elems // max(Lp * pc * d, 1))))
    cols = [np.ascontiguousarray(centers[:, c]) for c in range(d)]

    for k0 in range(0, K, kc):
        k1 = min(K, k0 + kc)
        A = [a[k0:k1, :, c, None] for c in range(d)]  # d x (k, L', 1)
        AB = [ab[k0:k1, :, c, None] for c in range(d)]
        inv = inv_ab2[k0:k1, :, None]  # (k, L', 1)
        best = out[k0:k1]
        for p0 in range(0, P, pc):
            p1 = min(P, p0 + pc)
            AC = [np.subtract(cols[c][None, None, p0:p1], A[c]) for c in range(d)]  # d x (k, L', p)
            # parameter of the closest point of the segment to the center, in [0, 1]:
            # t = clip((AC_0 AB_0 + AC_1 AB_1 [+ AC_2 AB_2]) inv, 0, 1), added left to right
            t = np.multiply(AC[0], AB[0])
            tmp = np.empty_like(t)
            for c in range(1, d):
                np.add(t, np.multiply(AC[c], AB[c], out=tmp), out=t)
            np.clip(np.multiply(t, inv, out=t), 0.0, 1.0, out=t)
            for c in range(d):  # AC becomes the center minus the closest point
                np.subtract(AC[c], np.multiply(t, AB[c], out=tmp), out=AC[c])
            sq = np.multiply(AC[0], AC[0], out=t)  # squared distances (k, L', p)
            for c in range(1, d):
                np.add(sq, np.multiply(AC[c], AC[c], out=tmp), out=sq)
            if uniform:
                np.minimum(best, np.sqrt(sq.min(axis=(1, 2))) - radii[0] - rho[0], out=best)
            else:
                val = np.subtract(np.subtract(np.sqrt(sq, out=sq), radii[None, None, p0:p1], out=sq), rho[None, :, None], out=sq)
                np.minimum(best, val.min(axis=(1, 2)), out=best)
    return out


def clearance(
    points: np.ndarray,
    obstacles: Scene,
    link_radii: np.ndarray | None = None,
    skip_first_link: bool = False,
) -> np.ndarray:
    """Signed clearance of K arm configurations (workspace length units).

    points: (K, L+1, d) joint points of K configurations (points[:, 0] is the base,
        points[:, -1] the tip); link l is the segment points[:, l] -> points[:, l+1].
    obstacles: P discs / balls.
    link_radii: None (links are segments), a scalar, or (L,) capsule radii rho_l.
    skip_first_link: ignore link 0 (e.g. a fixed base link allowed to overlap things).

    Returns (K,): ``min_{l, p} dist(segment_l, c_p) - r_p - rho_l``.  Positive = free.
    ``+inf`` when there are no obstacles (or no links).

    Point-to-segment distance: with a = segment start, b = end,
    ``t* = clip(<c - a, b - a> / |b - a|^2, 0, 1)`` and the distance is
    ``|c - a - t* (b - a)|`` (for a zero-length segment, ``t* = 0``).  This is exact:
    ``|c - a - t (b - a)|^2`` is a convex quadratic in t whose minimizer over [0, 1]
    is the clipped unconstrained minimizer.

    Computation is a compiled loop (:mod:`ftplan.solver.native.clearance`) or, on the pure path,
    numpy chunked over configurations and obstacles so that each (K, L, P, d) temporary holds at
    most ~5e4 float64; the two agree to rounding (:func:`_segment_clearance`), and on the numpy path
    the chunking changes no bit.
    """
    return _clearance_chunked(points, obstacles, link_radii, skip_first_link)


def in_collision(points, obstacles, link_radii=None) -> np.ndarray:
    """(K,) bool: clearance <= 0 (touching counts as collision)."""
    return clearance(points, obstacles, link_radii) <= 0.0


# --------------------------------------------------------------------------- motion bound
def motion_bound(delta: np.ndarray, lever_arms: np.ndarray) -> np.ndarray:
    """Upper bound on how far any arm point moves along a straight joint-space motion.

    delta: (..., n) joint displacement (radians) of the motion
        ``theta(t) = theta_a + t * delta, t in [0, 1]``.
    lever_arms: (n,) with lever_arms[i] >= the largest distance from joint i's axis
        to any point of the arm distal to joint i (workspace units; supplied by the
        caller, e.g. :func:`planar_lever_arms`).

    Returns (...,): ``sum_i lever_arms[i] * |delta_i|`` (workspace units).

    Why it is a bound (revolute joints): take any point x of the arm, attached to
    link l.  Along the motion joint i turns with angular velocity
    ``omega_i = delta_i * u_i(t)`` (u_i the unit axis), and only joints proximal to
    the point move it, so ``dx/dt = sum_{i moves x} omega_i x r_i(t)`` where r_i is
    the vector from (any point of) joint i's axis to x.  Hence
    ``|dx/dt| <= sum_i |delta_i| |r_i| <= sum_i |delta_i| lever_arms[i]`` for all t,
    and the displacement |x(1) - x(0)| is at most the path length
    ``int_0^1 |dx/dt| dt <= sum_i lever_arms[i] |delta_i|``.  The same holds between
    any two times t < t' with ``(t' - t) * bound``, because the sub-motion has
    displacement (t' - t) * delta and the bound is positively homogeneous.
    """
    delta = np.asarray(delta, dtype=np.float64)
    lever_arms = np.asarray(lever_arms, dtype=np.float64)
    return np.sum(np.abs(delta) * lever_arms, axis=-1)


# --------------------------------------------------------------------------- motion check
@dataclass
class MotionCheck:
    """Result of :func:`segments_free` for S segments.

    free: (S,) bool, segment proven free (sound: every configuration on it has
        clearance > 0).
    contact: (S,) bool, a sampled configuration with clearance <= 0 was found
        (the segment certainly collides).
    evaluations: configurations evaluated in all (calls of points_fn rows).
    point_sample_free: (S,) bool, what a plain point-sampled check at the initial
        samples (spacing <= max_step) would say: all initial samples clearance > 0.

    Segments neither free nor contact are *undecided* (a piece shorter than
    min_piece could not be proven, or the evaluation budget ran out); callers must
    treat them as not free.
    """

    free: np.ndarray
    contact: np.ndarray
    evaluations: int
    point_sample_free: np.ndarray

    @property
    def undecided(self) -> np.ndarray:
        """(S,) bool: neither proven free nor a contact found."""
        return ~self.free & ~self.contact


def segments_free(
    theta_a: np.ndarray,
    theta_b: np.ndarray,
    points_fn: Callable[[np.ndarray], np.ndarray],
    lever_arms,
    obstacles: Scene,
    link_radii=None,
    max_step: float = np.radians(2.0),
    min_piece: float = 1e-7,
    max_evaluations: int = 2_000_000,
) -> MotionCheck:
    """Soundly check S straight joint-space segments of an arm polyline (``points_fn``) among the
    shapes of a :class:`~ftplan.solver.geometry.obstacles.Scene`: discs / balls by their signed
    clearance (:func:`clearance`, on the scene's ``round_view()``), other shapes by the certified
    lower bound ``Scene.distance_lower_bound`` on the polyline's capsules; the conservative
    advancement of :func:`segments_free_by` (its docstring has the lemma; a lower bound of the
    clearance keeps it sound, see :mod:`ftplan.solver.geometry.distances`)."""
    scene = obstacles
    if scene.round_view() is None:

        def clearance_fn(th: np.ndarray) -> np.ndarray:
            P = points_fn(th)
            return scene.distance_lower_bound(P[:, :-1], P[:, 1:], link_radii)

    else:

        def clearance_fn(th: np.ndarray) -> np.ndarray:
            return clearance(points_fn(th), scene, link_radii)

    return segments_free_by(theta_a, theta_b, clearance_fn, lever_arms, max_step, min_piece, max_evaluations)


def segments_free_by(
    theta_a: np.ndarray,
    theta_b: np.ndarray,
    clearance_fn: Callable[[np.ndarray], np.ndarray],
    lever_arms,
    max_step: float = np.radians(2.0),
    min_piece: float = 1e-7,
    max_evaluations: int = 2_000_000,
) -> MotionCheck:
    """Soundly check S straight joint-space segments by conservative advancement.

    theta_a, theta_b: (S, n) segment ends in radians, already unwrapped: the motion
        is ``theta(t) = theta_a + t (theta_b - theta_a)``, t in [0, 1].
    clearance_fn: thetas (K, n) -> (K,) clearance, or a lower bound of it, that is
        1-Lipschitz in the displacement bound: when no model point moves farther than D
        between two configurations, their clearances differ by at most D (true of
        :func:`clearance` and of ``ftplan.solver.planning.common.Environment.clearance``).
    lever_arms: (n,) see :func:`motion_bound`.
    max_step: initial piece length, radians, inf-norm in joint space.
    min_piece: smallest piece length (radians, inf-norm) that may still be split.
    max_evaluations: configuration budget for the refinement (the initial samples
        are always evaluated, even if they alone exceed it).

    Soundness lemma.  Let D = motion_bound(theta_b - theta_a) be the bound for the
    whole segment and consider a piece [t0, t1] with end clearances c0, c1 > 0 and
    ``delta = motion_bound((t1 - t0)(theta_b - theta_a)) = (t1 - t0) D``.  For any
    t, t' every point of every link moves by at most ``|t' - t| D`` between
    theta(t) and theta(t') (see motion_bound).  Each term
    ``dist(segment_l, c_p) - r_p - rho_l`` therefore changes by at most that much
    (the distance from a fixed point to a set changes by at most the Hausdorff
    distance between the sets, which is at most the largest displacement of
    corresponding segment points), and so does their minimum, the clearance c(t).
    With s = (t - t0)/(t1 - t0) in [0, 1]:
        c(t) >= max(c0 - delta s, c1 - delta (1 - s)) >= (c0 + c1 - delta) / 2,
    the last step because the max of a decreasing and an increasing line is
    smallest where they cross.  So the piece is free when ``c0 + c1 > delta``.

    Algorithm (vectorized over all pieces of all segments, in rounds): split each
    segment into m = max(1, ceil(|theta_b - theta_a|_inf / max_step)) equal pieces and
    evaluate the clearance at the m+1 piece ends.  Each round drops proven pieces
    (c0 + c1 > delta) and splits every other piece at its midpoint (one new
    evaluation per piece).  A segment is
      * contact   as soon as an evaluated configuration has clearance <= 0;
      * undecided when an unproven piece cannot be split without producing halves
        shorter than min_piece, or when the next round would exceed
        max_evaluations;
      * free      when all its pieces are proven.
    Once a segment is contact or undecided its other pieces are no longer refined.
    Non-finite clearances are never proven free.
    """
    theta_a, theta_b, lever_arms = _segment_ends(theta_a, theta_b, lever_arms, max_step)
    S, n = theta_a.shape
    if S == 0:
        empty = np.zeros(0, dtype=bool)
        return MotionCheck(empty, empty.copy(), 0, empty.copy())

    delta = theta_b - theta_a  # (S, n)
    seg_len = np.max(np.abs(delta), axis=1) if n else np.zeros(S)  # inf-norm, radians
    seg_bound = motion_bound(delta, lever_arms)  # (S,) workspace units

    def evaluate(seg: np.ndarray, t: np.ndarray) -> np.ndarray:
        return _clearance_along(clearance_fn, theta_a, delta, seg, t)

    contact, point_sample_free, pieces, evaluations = _initial_pieces(seg_len, max_step, evaluate)
    undecided = np.zeros(S, dtype=bool)
    evaluations = _refine_pieces(pieces, seg_len, seg_bound, contact, undecided, evaluate, evaluations, min_piece, max_evaluations)
    free = ~contact & ~undecided
    return MotionCheck(
        free=free,
        contact=contact,
        evaluations=evaluations,
        point_sample_free=point_sample_free,
    )


#: the unproven pieces of the segments: (segment index, t0, t1, clearance at t0, clearance at t1), each (P,)
_Pieces = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _segment_ends(theta_a, theta_b, lever_arms, max_step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step 1 of :func:`segments_free_by`: check its arguments and return the segment ends as (S, n)
    float64 arrays and the lever arms as an (n,) one."""
    theta_a = np.atleast_2d(np.asarray(theta_a, dtype=np.float64))
    theta_b = np.atleast_2d(np.asarray(theta_b, dtype=np.float64))
    if theta_a.shape != theta_b.shape or theta_a.ndim != 2:
        raise InvalidShapeError(
            f"theta_a and theta_b must both have shape (S, n), got {theta_a.shape} and {theta_b.shape}",
            "theta_b",
            list(theta_a.shape),
            list(theta_b.shape),
        )
    if not max_step > 0:
        raise InvalidInputError(f"max_step must be > 0, got {max_step}", max_step=max_step)
    n = theta_a.shape[1]
    lever_arms = np.asarray(lever_arms, dtype=np.float64).reshape(-1)
    if lever_arms.shape[0] != n:
        raise InvalidShapeError(f"lever_arms must have {n} entries, got {lever_arms.shape[0]}", "lever_arms", n, lever_arms.shape[0])
    if not np.all(np.isfinite(theta_a)) or not np.all(np.isfinite(theta_b)):
        raise InvalidInputError("segment ends must be finite")
    return theta_a, theta_b, lever_arms


def _clearance_along(clearance_fn, theta_a: np.ndarray, delta: np.ndarray, seg: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Evaluate ``clearance_fn`` at ``theta_a[seg] + t delta[seg]`` (one configuration per entry of
    ``seg`` and ``t``), in blocks of :data:`_EVAL_BLOCK` configurations."""
    out = np.empty(seg.shape[0])
    for i0 in range(0, seg.shape[0], _EVAL_BLOCK):
        i1 = min(seg.shape[0], i0 + _EVAL_BLOCK)
        s = seg[i0:i1]
        th = theta_a[s] + t[i0:i1, None] * delta[s]
        out[i0:i1] = clearance_fn(th)
    return out


def _initial_pieces(seg_len: np.ndarray, max_step: float, evaluate) -> tuple[np.ndarray, np.ndarray, _Pieces, int]:
    """Step 2 of :func:`segments_free_by`: split each segment into ``max(1, ceil(seg_len / max_step))``
    equal pieces and evaluate the clearance at their ends.  Returns the segments in contact (an end of
    clearance <= 0), the point-sample verdict (every end's clearance > 0), the pieces of the segments
    not in contact, and the number of evaluations."""
    S = seg_len.shape[0]
    m = np.maximum(1, np.ceil(seg_len / max_step)).astype(np.int64)  # pieces per segment
    n_samp = m + 1
    samp_off = np.concatenate(([0], np.cumsum(n_samp)[:-1]))
    samp_seg = np.repeat(np.arange(S), n_samp)
    k = np.arange(samp_seg.shape[0]) - samp_off[samp_seg]
    samp_t = k / m[samp_seg]
    c = evaluate(samp_seg, samp_t)
    evaluations = int(c.shape[0])

    min_init = np.minimum.reduceat(c, samp_off)
    point_sample_free = min_init > 0.0  # NaN -> False
    contact = min_init <= 0.0

    piece_off = np.concatenate(([0], np.cumsum(m)[:-1]))
    p_seg = np.repeat(np.arange(S), m)
    kp = np.arange(p_seg.shape[0]) - piece_off[p_seg]
    first = samp_off[p_seg] + kp
    t0, t1 = samp_t[first], samp_t[first + 1]
    c0, c1 = c[first], c[first + 1]

    keep = ~contact[p_seg]
    return contact, point_sample_free, (p_seg[keep], t0[keep], t1[keep], c0[keep], c1[keep]), evaluations


def _refine_pieces(
    pieces: _Pieces,
    seg_len: np.ndarray,
    seg_bound: np.ndarray,
    contact: np.ndarray,
    undecided: np.ndarray,
    evaluate,
    evaluations: int,
    min_piece: float,
    max_evaluations: int,
) -> int:
    """Step 3 of :func:`segments_free_by`: the rounds of refinement.  Each round drops the proven pieces
    (``c0 + c1 > (t1 - t0) seg_bound``), marks ``undecided`` the segments with a piece too small to
    split or, when the round would exceed ``max_evaluations``, with any piece left, and splits the
    others at their midpoints, marking ``contact`` the segments with a midpoint of clearance <= 0
    (``contact`` and ``undecided`` are updated in place).  Returns the number of evaluations."""
    p_seg, t0, t1, c0, c1 = pieces
    while p_seg.shape[0]:
        width = t1 - t0
        proven = c0 + c1 > width * seg_bound[p_seg]  # NaN -> not proven
        keep = ~proven
        p_seg, t0, t1, c0, c1, width = (
            p_seg[keep], t0[keep], t1[keep], c0[keep], c1[keep], width[keep]
        )
        if not p_seg.shape[0]:
            break
        too_small = (0.5 * width * seg_len[p_seg] < min_piece) | (width <= 4 * np.finfo(float).eps)
        if np.any(too_small):
            undecided[p_seg[too_small]] = True
        keep = ~(contact[p_seg] | undecided[p_seg])
        p_seg, t0, t1, c0, c1 = p_seg[keep], t0[keep], t1[keep], c0[keep], c1[keep]
        n_new = p_seg.shape[0]
        if not n_new:
            break
        if evaluations + n_new > max_evaluations:
            undecided[p_seg] = True
            break
        tm = 0.5 * (t0 + t1)
        cm = evaluate(p_seg, tm)
        evaluations += n_new
        hit = cm <= 0.0
        if np.any(hit):
            contact[p_seg[hit]] = True
        p_seg = np.concatenate((p_seg, p_seg))
        t0, t1 = np.concatenate((t0, tm)), np.concatenate((tm, t1))
        c0, c1 = np.concatenate((c0, cm)), np.concatenate((cm, c1))
        keep = ~contact[p_seg]
        p_seg, t0, t1, c0, c1 = p_seg[keep], t0[keep], t1[keep], c0[keep], c1[keep]
    return evaluations


def path_free(path: np.ndarray, points_fn, lever_arms, obstacles, link_radii=None, **kw) -> bool:
    """path: (N, n) joint-space polyline (radians, unwrapped).  True iff every
    consecutive segment path[i] -> path[i+1] is proven free by :func:`segments_free`
    (keyword arguments are passed on).  A single-configuration path is checked as a
    zero-length segment (free iff its clearance > 0)."""
    path = np.asarray(path, dtype=np.float64)
    if path.ndim != 2 or path.shape[0] == 0:
        raise InvalidShapeError(f"path must have shape (N, n) with N >= 1, got {path.shape}", "path", "(N, n), N >= 1", list(path.shape))
    if path.shape[0] == 1:
        a = b = path
    else:
        a, b = path[:-1], path[1:]
    res = segments_free(a, b, points_fn, lever_arms, obstacles, link_radii, **kw)
    return bool(np.all(res.free))


# --------------------------------------------------------------------------- planar arms
def planar_joint_points(link_lengths: np.ndarray, thetas: np.ndarray) -> np.ndarray:
    """Forward kinematics of a planar serial arm with revolute joints.

    link_lengths: (n,) workspace units.  thetas: (K, n) (or (..., n)) relative joint
    angles in radians.  Returns (K, n+1, 2) joint points with the base at the
    origin: absolute angle ``phi_k = sum_{j<=k} theta_j`` and
    ``p_{k+1} = p_k + l_k (cos phi_k, sin phi_k)``.
    """
    lengths = np.asarray(link_lengths, dtype=np.float64).reshape(-1)
    thetas = np.asarray(thetas, dtype=np.float64)
    if thetas.shape[-1] != lengths.shape[0]:
        raise InvalidShapeError(
            f"thetas must end in {lengths.shape[0]} joints, got {thetas.shape}", "thetas", lengths.shape[0], list(thetas.shape)
        )
    phi = np.cumsum(thetas, axis=-1)
    steps = np.stack((lengths * np.cos(phi), lengths * np.sin(phi)), axis=-1)  # (..., n, 2)
    pts = np.zeros(thetas.shape[:-1] + (lengths.shape[0] + 1, 2))
    np.cumsum(steps, axis=-2, out=pts[..., 1:, :])
    return pts


def planar_lever_arms(link_lengths, link_radii=None) -> np.ndarray:
    """Lever arms of a planar arm for :func:`motion_bound`.

    lever_arms[i] = sum_{j >= i} l_j + max_{j >= i} rho_j: by the triangle
    inequality every point of links j >= i (their capsules included) lies within
    that distance of joint i (which sits at joint point p_i, on its axis).
    The capsule term is not needed for soundness of :func:`segments_free` (capsule
    radii enter the clearance as constants) but makes the bound valid for every
    point of the capsules.
    """
    lengths = np.asarray(link_lengths, dtype=np.float64).reshape(-1)
    n = lengths.shape[0]
    reach = np.cumsum(lengths[::-1])[::-1]
    if link_radii is None:
        return reach
    rho = _link_radii_array(link_radii, n)
    return reach + np.maximum.accumulate(rho[::-1])[::-1]
