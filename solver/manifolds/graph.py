"""The certified graph on a pre-image: nodes on M, chords with curves of M, junctions at the nodes
(:class:`Graph`: the certificates of :mod:`~ftplan.solver.manifolds.certificate`, a union-find of the
connected parts).  Over one connected part the values of each joint between the extremes of its
nodes' reference zeros are attained on M: the joint-constraints paper's ranges
(:func:`~ftplan.solver.manifolds.preimage.joint_ranges`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.manifolds.certificate import H_MAX, NODE_TOL, Certificate, certify_chords, margins, sigma_min_sq
from ftplan.solver.robots import Robot

__all__ = ["Graph"]


class Graph:
    """Nodes (configurations with ``|g| <= NODE_TOL reach``) and certified chords between them.

    Each node b has a *reference zero*: the Kantorovich zero of ``g(b + A delta)`` with the joints
    ``ref_free`` corrected, within ``ref_rho`` of b.  A chord is attached only when its curve's zero
    at each end is joined to that end's reference zero (the junction of :mod:`~ftplan.solver.manifolds.certificate` with
    ``F1`` the chord's joints, ``F2`` the reference's, ``F1`` a subset of ``F2``).  So the reference
    zeros of the nodes of one connected part of the graph lie on one connected subset of M, and
    every value of ``theta_j`` between their extremes is attained there."""

    def __init__(self, robot: Robot, cert: Certificate, pg: np.ndarray, env: Any = None) -> None:
        self.robot, self.cert, self.pg = robot, cert, pg
        self.env = env if env is not None and len(env) else None
        self.size = 0
        self.chords = 0
        self.lever = kinematics(robot).lever_arms
        self._grow(256)

    _FIELDS = ("_theta", "_g", "_G", "_clear", "_ref_ok", "_ref_rho", "_ref_free", "_parent")
    _theta: np.ndarray
    _g: np.ndarray
    _G: np.ndarray
    _clear: np.ndarray
    _ref_ok: np.ndarray
    _ref_rho: np.ndarray
    _ref_free: np.ndarray
    _parent: np.ndarray

    def _grow(self, cap: int) -> None:
        n, m = self.robot.n, self.cert.rows
        new = {
            "_theta": np.zeros((cap, n)), "_g": np.zeros((cap, m)), "_G": np.zeros((cap, m, n)), "_clear": np.zeros(cap),
            "_ref_ok": np.zeros(cap, dtype=bool), "_ref_rho": np.zeros(cap), "_ref_free": np.zeros((cap, n), dtype=bool),
            "_parent": np.arange(cap, dtype=np.int64),
        }
        for name, arr in new.items():
            if hasattr(self, name):
                arr[: self.size] = getattr(self, name)[: self.size]
            setattr(self, name, arr)

    theta = property(lambda self: self._theta[: self.size])
    g = property(lambda self: self._g[: self.size])
    G = property(lambda self: self._G[: self.size])
    clear = property(lambda self: self._clear[: self.size])
    ref_ok = property(lambda self: self._ref_ok[: self.size])
    ref_rho = property(lambda self: self._ref_rho[: self.size])
    ref_free = property(lambda self: self._ref_free[: self.size])
    parent = property(lambda self: self._parent[: self.size])

    def __len__(self) -> int:
        return self.size

    def add(self, th: np.ndarray, g: np.ndarray, G: np.ndarray, clear: np.ndarray | None = None) -> np.ndarray:
        """Add nodes (their residual and Jacobian given); returns their ids.  Nodes whose residual
        is too large, or that are not free, get no reference (no chord can attach to them)."""
        th = np.atleast_2d(th)
        k0, k = self.size, len(th)
        if clear is None:
            clear = self.env.clearance(th) if self.env is not None else np.full(k, np.inf)
        ok, rho, free = self._references(th, g, G, clear)
        if k0 + k > len(self._theta):
            self._grow(max(2 * len(self._theta), k0 + k))
        sl = slice(k0, k0 + k)
        self._theta[sl], self._g[sl], self._G[sl], self._clear[sl] = th, g, G, clear
        self._ref_ok[sl], self._ref_rho[sl], self._ref_free[sl] = ok, rho, free
        self._parent[sl] = np.arange(k0, k0 + k)
        self.size = k0 + k
        return np.arange(k0, k0 + k)

    def _references(self, th: np.ndarray, g: np.ndarray, G: np.ndarray, clear: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        robot, L = self.robot, self.cert.lipschitz
        gn = np.linalg.norm(g, axis=1)
        margin = margins(robot, th)
        free = margin > 0
        ok = np.zeros(len(th), dtype=bool)
        rho = np.full(len(th), np.inf)
        todo = (gn <= NODE_TOL * max(robot.reach, 1.0)) & (clear > 0)
        for _ in range(robot.n + 1):
            if not todo.any():
                break
            sq = sigma_min_sq(G * free[:, None, :])
            s = np.sqrt(np.maximum(sq, 0.0))
            good = todo & (sq > 0) & (L * gn <= H_MAX * s * s)
            r = np.where(good, 2 * gn / np.where(s > 0, s, 1.0), np.inf)
            short = free & (margin < r[:, None])
            done = good & ~short.any(axis=1)
            if self.env is not None:
                done &= clear > np.linalg.norm(np.where(free, self.lever, 0.0), axis=1) * np.where(done, r, 0.0)
            ok |= done
            rho = np.where(done, r, rho)
            retry = good & short.any(axis=1)
            free = np.where(retry[:, None], free & ~short, free)
            todo = retry
        return ok, rho, free

    def junctions(self, ids: np.ndarray, free: np.ndarray) -> np.ndarray:
        """Per (node, chord joints ``free``): the chord's zero at the node is joined to its reference zero."""
        robot, L = self.robot, self.cert.lipschitz
        ids = np.asarray(ids, dtype=np.int64)
        if not len(ids):
            return np.zeros(0, dtype=bool)
        g, G, th = self.g[ids], self.G[ids], self.theta[ids]
        ref = self.ref_free[ids]
        gn = np.linalg.norm(g, axis=1)
        sq = sigma_min_sq(G * free[:, None, :])
        s = np.sqrt(np.maximum(sq, 0.0))
        ok = self.ref_ok[ids] & np.all(~free | ref, axis=1) & (sq > 0) & (L * gn <= H_MAX * s * s)
        rho = np.where(ok, 2 * gn / np.where(s > 0, s, 1.0), 0.0)
        ok &= np.all(~ref | (margins(robot, th) >= rho[:, None]), axis=1)
        if self.env is not None:
            ok &= self.clear[ids] > np.linalg.norm(np.where(ref, self.lever, 0.0), axis=1) * rho
        return ok

    def connect(self, ia: np.ndarray, ib: np.ndarray, s_start: np.ndarray | None = None) -> np.ndarray:
        """Certify and attach the chords ``ia[k] -> ib[k]`` (node ids); returns (K,) bool."""
        ia, ib = np.asarray(ia, dtype=np.int64), np.asarray(ib, dtype=np.int64)
        if not len(ia):
            return np.zeros(0, dtype=bool)
        ok = self.ref_ok[ia] & self.ref_ok[ib]
        out = np.zeros(len(ia), dtype=bool)
        k = np.flatnonzero(ok)
        if not len(k):
            return out
        if s_start is None:
            s_start = np.sqrt(np.maximum(sigma_min_sq(self.G[ia[k]] * self.ref_free[ia[k]][:, None, :]), 0.0))
        else:
            s_start = np.asarray(s_start)[k]
        ch = certify_chords(self.robot, self.cert, self.pg, self.theta[ia[k]], self.theta[ib[k]], self.env,
                            self.clear[ia[k]], self.clear[ib[k]], s_start)
        self.chords += len(k)
        good = ch.ok.copy()
        if good.any():
            sel = np.flatnonzero(good)
            good[sel] &= self.junctions(ia[k[sel]], ch.free[sel]) & self.junctions(ib[k[sel]], ch.free[sel])
        out[k] = good
        for a_, b_ in zip(ia[out], ib[out]):
            self._union(int(a_), int(b_))
        return out

    def find(self, i: int) -> int:
        p = self._parent
        root = i
        while p[root] != root:
            root = int(p[root])
        while p[i] != root:
            p[i], i = root, int(p[i])
        return root

    def _union(self, a: int, b: int) -> None:
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self._parent[max(ra, rb)] = min(ra, rb)

    def labels(self) -> np.ndarray:
        """(N,) the root of each node's connected part (-1: a node without a reference)."""
        p = self._parent[: self.size].copy()
        while True:
            q = p[p]
            if np.array_equal(q, p):
                break
            p = q
        return np.where(self.ref_ok, p, -1)
