"""The proven path as TOPP-RA sees it: the polyline through the path's samples, parametrised by
joint-space arc length, its collinear pieces merged.

A plan's path (and a recovery's) is proven as the polyline through its samples: straight motions
between consecutive configurations.  :func:`merge_collinear` drops the vertices that lie within
:data:`MERGE_TOL` rad of the chord of their neighbours (Douglas-Peucker with that tolerance: the
densified recoveries' many collinear pieces become one); every vertex left is a corner, where the
direction changes and the timing comes to rest.  The merged polyline is within :data:`MERGE_TOL` of
the original everywhere (each chord's points project onto it from the original's connected
sub-polyline, whose points lie within the tolerance of the chord).

:class:`Polyline` is ``s -> q(s)`` with ``s`` the cumulative arc length: on piece k,
``q(s) = V_k + (s - S_k) U_k``, ``q'(s) = U_k`` (unit, constant per piece) and ``q''(s) = 0``.
:func:`gridpoints` puts TOPP-RA's grid on it with every vertex a gridpoint, so each grid interval
lies on one piece.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: a vertex within this distance [rad] of the chord of its neighbours is dropped (the pieces merged)
MERGE_TOL = 1e-12
#: TOPP-RA grid intervals over a whole path (at least; see :func:`gridpoints`)
GRID = 400
#: grid intervals per piece at least (even: the middle of a piece is a gridpoint)
MIN_PIECE_INTERVALS = 8


def segment_distances(X: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(m,) distances of the points X (m, n) to the segment [a, b] (a point when a == b)."""
    d = b - a
    dd = float(d @ d)
    t = np.zeros(len(X)) if dd == 0.0 else np.clip((X - a) @ d / dd, 0.0, 1.0)
    return np.linalg.norm(X - a - t[:, None] * d, axis=1)


def merge_collinear(path: np.ndarray, tol: float = MERGE_TOL) -> np.ndarray:
    """The corners of the polyline through ``path`` (P, n): the first and last configuration and
    every vertex farther than ``tol`` from the chord of the vertices kept around it (Douglas-Peucker,
    iterative); vertices closer than ``tol`` to the previous kept one are dropped too.  (M + 1, n)."""
    P = np.asarray(path, dtype=float)
    keep = np.zeros(len(P), dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, len(P) - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        d = segment_distances(P[i + 1 : j], P[i], P[j])
        k = int(np.argmax(d))
        if d[k] > tol:
            keep[i + 1 + k] = True
            stack += [(i, i + 1 + k), (i + 1 + k, j)]
    out = [P[0]]
    for v in P[keep][1:]:
        if np.linalg.norm(v - out[-1]) > tol:
            out.append(v)
    if len(out) > 1:
        out[-1] = P[-1]  # the path still ends at its last configuration (moved by <= tol at most)
    return np.array(out)


@dataclass(frozen=True)
class Polyline:
    """``s -> q(s)`` along the vertices V (M + 1, n): pieces of lengths L (M,), unit directions U
    (M, n), starting at arc lengths S[:-1] (S (M + 1,), S[-1] the total length)."""

    V: np.ndarray
    L: np.ndarray
    U: np.ndarray
    S: np.ndarray

    @classmethod
    def through(cls, vertices: np.ndarray) -> Polyline:
        V = np.asarray(vertices, dtype=float)
        D = np.diff(V, axis=0)
        L = np.linalg.norm(D, axis=1)
        return cls(V, L, D / L[:, None], np.concatenate([[0.0], np.cumsum(L)]))

    @property
    def length(self) -> float:
        return float(self.S[-1])

    def piece(self, s: np.ndarray) -> np.ndarray:
        """The piece holding each arc length (the later piece at a vertex)."""
        return np.clip(np.searchsorted(self.S, s, side="right") - 1, 0, len(self.L) - 1)

    def at(self, s: np.ndarray, piece: np.ndarray) -> np.ndarray:
        """q(s) on the given pieces: ``V_k + (s - S_k) U_k``."""
        return self.V[piece] + (s - self.S[piece])[:, None] * self.U[piece]


def gridpoints(line: Polyline, grid: int = GRID, per_piece: int = MIN_PIECE_INTERVALS) -> tuple[np.ndarray, np.ndarray]:
    """TOPP-RA's gridpoints (N + 1,) on the polyline and the piece of each grid interval (N,):
    piece k is cut into ``max(per_piece, ceil(L_k / h))`` equal intervals (rounded up to even),
    ``h = length / grid``, so every vertex is a gridpoint."""
    h = line.length / grid
    counts = [max(per_piece, math.ceil(L / h)) for L in line.L]
    counts = [c + c % 2 for c in counts]
    s = [line.S[k] + line.L[k] * np.arange(c) / c for k, c in enumerate(counts)]
    return np.concatenate([*s, line.S[-1:]]), np.repeat(np.arange(len(counts)), counts)
