"""Independent geometry of planar3-100 for the tests (no solver code): joint points, brute-force
clearance, path densification.  The 002 scenarios themselves come from the solver's one generator,
:func:`ftplan.study.draw_scenario`."""

from __future__ import annotations

import numpy as np

LINKS = np.array([100.0, 100.0, 100.0])


def fk_points(q: np.ndarray) -> np.ndarray:
    """(K, 3) -> (K, 4, 2) joint points of planar3-100."""
    phi = np.cumsum(q, axis=1)
    steps = LINKS[None, :, None] * np.stack([np.cos(phi), np.sin(phi)], axis=2)
    return np.concatenate([np.zeros((len(q), 1, 2)), np.cumsum(steps, axis=1)], axis=1)


def min_clearance(q: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(K, 3) -> (K,) smallest distance from a link segment to an obstacle boundary (brute force)."""
    if len(centers) == 0:
        return np.full(len(q), np.inf)
    out = np.full(len(q), np.inf)
    for i0 in range(0, len(q), 20000):
        P = fk_points(q[i0 : i0 + 20000])
        a, b = P[:, :-1, None, :], P[:, 1:, None, :]
        c = centers[None, None, :, :]
        ab = b - a
        t = np.clip(np.sum((c - a) * ab, -1) / np.sum(ab * ab, -1), 0, 1)
        d = np.linalg.norm(a + t[..., None] * ab - c, axis=-1) - radii[None, None, :]
        out[i0 : i0 + 20000] = d.min(axis=(1, 2))
    return out


def densify(path: np.ndarray, step: float) -> np.ndarray:
    """Samples of a joint-space polyline with inf-norm spacing <= step."""
    d = np.diff(path, axis=0)
    m = np.maximum(1, np.ceil(np.abs(d).max(axis=1, initial=0.0) / step)).astype(int)
    # segment i gives the points a_i + (k / m_i) (b_i - a_i), k = 1..m_i
    i = np.repeat(np.arange(len(d)), m)
    k = np.concatenate([np.arange(1, mi + 1) for mi in m]) if len(m) else np.zeros(0)
    return np.concatenate([path[:1], path[i] + (k / m[i])[:, None] * d[i]])


def tip(q: np.ndarray) -> np.ndarray:
    return fk_points(np.atleast_2d(q))[:, -1]
