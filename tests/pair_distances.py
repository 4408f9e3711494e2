"""The self-collision clearance by brute force: every pair of capsule cores, one at a time, then
the minimum (shared by the self-distance and collision-kernel tests)."""

from __future__ import annotations

import numpy as np

from ftplan.solver.geometry.distances import segment_segment_distance


def brute_force(seg: np.ndarray, pairs: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Every pair, one at a time, then the minimum."""
    out = np.full(seg.shape[0], np.inf)
    for i, j in pairs:
        d = segment_segment_distance(seg[:, i, 0], seg[:, i, 1], seg[:, j, 0], seg[:, j, 1]) - (radius[i] + radius[j])
        out = np.minimum(out, d)
    return out
