"""Independent geometry of planar3-100 for the tests (no solver code): joint points and brute-force
clearance (paths are sampled by :func:`independent.dense`).  The 002 scenarios themselves come from
the solver's one generator, :func:`ftplan.study.draw_scenario`."""

from __future__ import annotations

import numpy as np

LINKS = np.array([100.0, 100.0, 100.0])


def fk_points(q: np.ndarray) -> np.ndarray:
    """(K, 3) -> (K, 4, 2) joint points of planar3-100."""
    phi = np.cumsum(q, axis=1)
    steps = LINKS[None, :, None] * np.stack([np.cos(phi), np.sin(phi)], axis=2)
    return np.concatenate([np.zeros((len(q), 1, 2)), np.cumsum(steps, axis=1)], axis=1)


def min_clearance(q: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(K, 3) -> (K,) smallest distance from a link segment to an obstacle boundary (brute force:
    every link against every disc, ``|c - a - t (b - a)| - r`` with t the clipped projection; the
    coordinates kept apart, x and y arrays, which numpy handles far faster than a last axis of 2)."""
    out = np.full(len(q), np.inf)
    if len(centers) == 0:
        return out
    cx, cy, r = centers[None, :, 0], centers[None, :, 1], radii[None, :]
    for i0 in range(0, len(q), 20000):
        P = fk_points(q[i0 : i0 + 20000])
        best = np.full(len(P), np.inf)
        for i in range(P.shape[1] - 1):
            ax, ay = P[:, i, 0, None], P[:, i, 1, None]
            ux, uy = P[:, i + 1, 0, None] - ax, P[:, i + 1, 1, None] - ay
            vx, vy = cx - ax, cy - ay
            t = np.clip((vx * ux + vy * uy) / (ux * ux + uy * uy), 0.0, 1.0)
            dx, dy = vx - t * ux, vy - t * uy
            np.minimum(best, (np.sqrt(dx * dx + dy * dy) - r).min(axis=1), out=best)
        out[i0 : i0 + 20000] = best
    return out


def tip(q: np.ndarray) -> np.ndarray:
    return fk_points(np.atleast_2d(q))[:, -1]
