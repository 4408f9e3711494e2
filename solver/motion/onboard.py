"""The recovery a robot computes on board: numpy only, from a guaranteed plan's recovery table.

This module imports nothing but numpy, so it can be copied onto a robot's computer beside a table
exported by :func:`ftplan.solver.motion.recovery_table.recovery_table` (JSON, or the ``.npz``
bytes of :func:`ftplan.solver.motion.recovery_table.table_bytes`).  When joint j locks at a point of
the nominal path (an arc-length fraction ``at`` or a configuration on it), :func:`recover` returns
the path the planner proved for that failure ("A Computational Feasibility Study of
Failure-Tolerant Path Planning"): the level set ``theta_j = v`` of the failure surface, marched
triangle by triangle over the surface's fan mesh (:func:`march`), then the locked-joint Newton
correction onto the goal self-motion manifold (:func:`correct`: the table carries the arm's
kinematic chain and task), densified to the plan's step.  The planner itself recovers with these
same functions (:mod:`ftplan.solver.planning.recovery`), so the two agree but for the Newton
correction, which the planner evaluates with its compiled kinematics and this module with
:class:`Chain`: within rounding (tests: 1e-9 rad).

Not on board: the planner's collision re-check of the path (the plan's proof already covers every
path of the surface) and, for arms with two or more degrees of redundancy, its shortcut (a straight
locked-joint motion, proven collision-free against the scene when asked); this module returns the
surface's recovery, which the plan proved.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Chain", "RecoveryError", "correct", "densify", "march", "nearest_on_path", "point_on_path", "recover"]


class RecoveryError(Exception):
    """The recovery cannot be computed (a failure point off the path, a correction that does not converge)."""


# ------------------------------------------------------------------------------ polylines
def densify(pts: np.ndarray, step: float) -> np.ndarray:
    """The polyline ``pts`` with every segment cut into pieces no longer than ``step`` [rad]
    (Euclidean in joint space); the given vertices are kept."""
    pts = np.asarray(pts, dtype=float)
    if len(pts) < 2:
        return pts[:1].copy()
    d = np.diff(pts, axis=0)
    pieces = np.maximum(1, np.ceil(np.sqrt(np.einsum("ij,ij->i", d, d)) / step)).astype(np.intp)
    seg = np.repeat(np.arange(len(d)), pieces)
    ends = np.cumsum(pieces)  # segment i's last piece is row ends[i] - 1
    # the k-th of a segment's m pieces ends at u = k / m (k = 1..m: u = 1 is the segment's end vertex)
    k = np.arange(1, len(seg) + 1) - np.repeat(ends - pieces, pieces)
    out = pts[seg] + (k / pieces[seg])[:, None] * d[seg]
    out[ends - 1] = pts[1:]  # the vertices exactly, not a + 1 * (b - a)
    return np.vstack([pts[:1], out])


def point_on_path(path: np.ndarray, s: float) -> tuple[np.ndarray, int, float]:
    """Point at arc-length fraction s in [0, 1] of a polyline; returns (point, segment index,
    local parameter in the segment)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    total = seg.sum()
    if total == 0:
        return path[0].copy(), 0, 0.0
    target = s * total
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    i = int(np.clip(np.searchsorted(cum, target, side="right") - 1, 0, len(seg) - 1))
    u = 0.0 if seg[i] == 0 else min(max((target - cum[i]) / seg[i], 0.0), 1.0)
    return path[i] + u * (path[i + 1] - path[i]), i, u


def nearest_on_path(path: np.ndarray, q: np.ndarray) -> tuple[float, int, float]:
    """The point of the polyline ``path`` nearest to q: (distance [rad], segment index i, local
    parameter u in [0, 1]); a one-vertex path is its vertex (0, 0.0)."""
    pairs = list(zip(path[:-1], path[1:])) if len(path) > 1 else [(path[0], path[0])]
    best = (np.inf, 0, 0.0)
    for i, (a, b) in enumerate(pairs):
        ab = b - a
        u = float(np.clip(np.dot(q - a, ab) / max(np.dot(ab, ab), 1e-300), 0, 1))
        dist = float(np.linalg.norm(a + u * ab - q))
        if dist < best[0]:
            best = (dist, i, u)
    return best


# ------------------------------------------------------------------------------ the fan mesh
def nearest_on_hyperplane(crossing: np.ndarray, nominal: int, j: int) -> int:
    """Index of the window node on ``H_j`` nearest (by index) to the nominal path."""
    hs = np.flatnonzero(crossing == j)
    if len(hs) == 0:
        raise RecoveryError(f"the surface has no node on H_{j}")
    return int(hs[np.argmin(np.abs(hs - nominal))])


def march(V: np.ndarray, j: int, v: float, p: np.ndarray, k0: int, i0: int, crossing: np.ndarray) -> np.ndarray:
    """March the level set ``theta_j = v`` over the fan mesh ``V`` (K, T, n) from p (on path k0,
    segment i0) to the far edge (parameter index T-1).  Vertices above the level are those with
    ``theta_j >= v``; quad (k, l) of paths k, k+1 and parameters l, l+1 is cut into the triangles
    ((k,l), (k+1,l), (k+1,l+1)) and ((k,l), (k+1,l+1), (k,l+1)), and the level set crosses each
    triangle it enters through one edge and leaves it through another."""
    K, T, n = V.shape
    val = V[..., j]
    up = val >= v

    def cross(a: tuple[int, int], b: tuple[int, int]) -> np.ndarray:
        va, vb = val[a], val[b]
        if va == vb:
            return V[a].copy()
        q = V[a] + (v - va) / (vb - va) * (V[b] - V[a])
        q[j] = v
        return q

    cands = [(abs(i - i0), i) for i in range(T - 1) if up[k0, i] != up[k0, i + 1]]
    if not cands:
        raise RecoveryError("the level set does not cross the nominal path")
    _, ie = min(cands)  # the entry edge on the nominal path: the crossed segment nearest p
    direction = 1 if nearest_on_hyperplane(crossing, k0, j) > k0 else -1  # toward the nearest node on H_j
    pts = [p.copy()]
    edge = ((k0, ie), (k0, ie + 1))
    k = k0 if direction > 0 else k0 - 1
    if not 0 <= k < K - 1:
        raise RecoveryError("the level set leaves the surface")
    tri: tuple[int, int, int] | None = (k, ie, 1 if direction > 0 else 0)
    for _ in range(4 * K * T + 10):
        assert tri is not None
        kq, l, w = tri
        A, B, C, D = (kq, l), (kq + 1, l), (kq + 1, l + 1), (kq, l + 1)
        verts = (A, B, C) if w == 0 else (A, C, D)
        nxt = next((e for e in ((verts[0], verts[1]), (verts[1], verts[2]), (verts[2], verts[0]))
                    if set(e) != set(edge) and up[e[0]] != up[e[1]]), None)
        if nxt is None:
            raise RecoveryError("lost the level set")
        pts.append(cross(*nxt))
        a, b = sorted(nxt)
        edge = nxt
        if a[1] == T - 1 and b[1] == T - 1:  # the far edge
            return np.array(pts)
        tri = _neighbour(tri, set(nxt), K)
        if tri is None:
            break
    raise RecoveryError("the level set left the surface before the goal segment")


def _neighbour(tri: tuple[int, int, int], edge: set, K: int) -> tuple[int, int, int] | None:
    """The triangle across ``edge`` of triangle ``tri`` (None: the surface's border)."""
    kq, l, w = tri
    A, B, C, D = (kq, l), (kq + 1, l), (kq + 1, l + 1), (kq, l + 1)
    if w == 0:
        if edge == {A, B}:  # rung l: quad (kq, l-1), triangle 1
            return None if l == 0 else (kq, l - 1, 1)
        if edge == {B, C}:  # path kq+1: the next strip, triangle 1
            return None if kq + 1 >= K - 1 else (kq + 1, l, 1)
        return (kq, l, 1)  # the diagonal
    if edge == {C, D}:  # rung l+1
        return (kq, l + 1, 0)
    if edge == {A, D}:  # path kq: the previous strip, triangle 0
        return None if kq == 0 else (kq - 1, l, 0)
    return (kq, l, 0)


# ------------------------------------------------------------------------------ kinematics
def _rot(axis: np.ndarray, t: float) -> np.ndarray:
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(t) * K + (1.0 - math.cos(t)) * (K @ K)


@dataclass(frozen=True)
class Chain:
    """A serial chain of revolute joints as steps walked from the base: ``("fixed", R (3, 3), p (3,))``
    moves the frame, ``("joint", axis (3,), offset)`` turns it by ``theta_i + offset`` about the unit
    axis (in the current frame); the tool point is ``tool`` (3,) in the last frame.  ``task`` is one
    of ``position``, ``pose`` (spatial: position and rotation; planar: position and the sum of the
    angles), ``axis`` (position and the tool's z-axis); ``dim`` 2 for planar arms (their first two
    coordinates)."""

    steps: tuple[tuple[Any, ...], ...]
    tool: np.ndarray
    task: str
    dim: int
    pole_zone: float = 1e-6
    pole_offset: float = 1e4

    @property
    def n(self) -> int:
        return sum(1 for s in self.steps if s[0] == "joint")

    def frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray], list[np.ndarray]]:
        """(tool point (3,), tool rotation (3, 3), joint axes (n, 3) in the base frame, axis points)."""
        R, o = np.eye(3), np.zeros(3)
        axes: list[np.ndarray] = []
        origins: list[np.ndarray] = []
        i = 0
        for step in self.steps:
            if step[0] == "fixed":
                o = o + R @ step[2]
                R = R @ step[1]
            else:
                axes.append(R @ step[1])
                origins.append(o)
                R = R @ _rot(step[1], float(q[i]) + step[2])
                i += 1
        tip = o + R @ self.tool
        return tip, R, np.array(axes).reshape(-1, 3), origins, axes

    def residual_jacobian(self, q: np.ndarray, xp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The task error ``e = x* (-) f(q)`` and the Jacobian J (m, n) of the planner's task
        (the same definitions: position ``p* - p``; planar pose adds the wrapped angle error; spatial
        pose ``vee((R* R^T - R R*^T) / 2)`` with the joint axes; axis the stereographic error of the
        tool z-axis with its pole offset)."""
        tip, R, W, origins, _ = self.frames(q)
        Jv = np.cross(W, tip[None, :] - np.array(origins).reshape(-1, 3)).T  # (3, n)
        d = self.dim
        e_pos, J_pos = xp[:d] - tip[:d], Jv[:d]
        if self.task == "position":
            return e_pos, J_pos
        if self.task == "pose" and d == 2:
            dphi = xp[2] - float(np.sum(q))
            return np.append(e_pos, math.atan2(math.sin(dphi), math.cos(dphi))), np.vstack([J_pos, np.ones(len(q))])
        if self.task == "pose":
            M = xp[3:12].reshape(3, 3) @ R.T
            e_rot = 0.5 * np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])
            return np.concatenate([e_pos, e_rot]), np.vstack([J_pos, W.T])
        x, y, z = R[:, 0], R[:, 1], R[:, 2]
        zs = xp[3:6]
        c1 = 1.0 + float(z @ zs)
        u = np.array([x @ zs, y @ zs])
        e_dir = 2.0 * u / max(c1, self.pole_zone) + np.array([self.pole_offset if c1 < self.pole_zone else 0.0, 0.0])
        return np.concatenate([e_pos, e_dir]), np.vstack([J_pos, y @ W.T, -x @ W.T])


def correct(chain: Chain, q: np.ndarray, xp: np.ndarray, joint: int, tol: float, iters: int = 20) -> np.ndarray:
    """The locked-joint Newton projection of q onto the goal manifold: ``iters`` least-norm steps
    ``theta_free += lstsq(J_free, e)`` with ``theta_joint`` kept, stopping once ``|e| < tol``."""
    th = np.array(q, dtype=float)
    free = [i for i in range(len(th)) if i != joint]
    for _ in range(iters):
        e, J = chain.residual_jacobian(th, xp)
        if np.linalg.norm(e) < tol:
            break
        th[free] += np.linalg.lstsq(J[:, free], e, rcond=None)[0]
    return th


# ------------------------------------------------------------------------------ the recovery
def load(table: dict) -> dict:
    """A recovery table (the JSON of ``recovery_table``, or the mapping read from its ``.npz``) with
    its arrays as numpy arrays and its chain as a :class:`Chain`."""
    if table.get("format") != "ftplan-recovery-table/1":
        raise RecoveryError(f"not an ftplan recovery table (format {table.get('format')!r})")
    c = table["chain"]
    steps = tuple(("fixed", np.asarray(s["R"], float).reshape(3, 3), np.asarray(s["p"], float)) if s["kind"] == "fixed"
                  else ("joint", np.asarray(s["axis"], float), float(s["offset"])) for s in c["steps"])
    chain = Chain(steps, np.asarray(c["tool"], float), str(c["task"]), int(c["dim"]), float(c["pole_zone"]), float(c["pole_offset"]))
    out = dict(table)
    out.update(chain=chain, vertices=np.asarray(table["vertices"], float), crossing=np.asarray(table["crossing"], int),
               xp=np.asarray(table["xp"], float), lower=np.asarray(table["lower"], float), upper=np.asarray(table["upper"], float),
               continuous=np.asarray(table["continuous"], bool))
    return out


def recover(table: dict, joint: int, at: float | None = None, configuration: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """The recovery path (P, n) [rad] after joint ``joint`` (0-based) locks at arc-length fraction
    ``at`` in [0, 1] of the nominal path, or at a ``configuration`` on it, and its end's task error;
    ``table`` as :func:`load` returns it.  Raises RecoveryError (the path's end must converge onto
    the goal manifold and every configuration lie inside the joint limits, as the planner checks)."""
    V, crossing, k0 = table["vertices"], table["crossing"], int(table["nominal"])
    K, T, n = V.shape
    if not 0 <= joint < n:
        raise RecoveryError(f"joint must be in 0..{n - 1}, got {joint}")
    if configuration is not None:
        dist, i, u = nearest_on_path(V[k0], np.asarray(configuration, float))
        if dist > 1e-6:
            raise RecoveryError(f"the failure configuration is {dist:.3g} rad from the nominal path")
        pos = i + u
        i = min(int(pos), T - 2)
        p = V[k0, i] + (pos - i) * (V[k0, i + 1] - V[k0, i])
    else:
        if at is None or not 0.0 <= at <= 1.0:
            raise RecoveryError(f"failure 'at' must be in [0, 1], got {at}")
        p, i, _ = point_on_path(V[k0], at)
    v = float(p[joint])
    if table["trivial"]:
        pts = p[None]
    elif np.max(np.abs(p - V[k0, 0])) == 0.0:  # at the start: the path of a node on H_j
        pts = V[nearest_on_hyperplane(crossing, k0, joint)]
    elif np.all(V[k0, i + 1 :, joint] == v):
        pts = np.vstack([p, V[k0, i + 1 :]])
    elif np.all(V[k0, : i + 1, joint] == v):  # still at its start value: back to the start, then a node on H_j
        pts = np.vstack([p, V[k0, i::-1], V[nearest_on_hyperplane(crossing, k0, joint)]])
    else:
        pts = march(V, joint, v, p, k0, i, crossing)
    q, err = _corrected(table, pts[-1], joint, v)
    pts = np.vstack([pts, q])
    if len(pts) == 2 and np.max(np.abs(q - p)) <= 1e-12:  # a trivial plan failing at the goal
        pts = p[None].copy()
    keep = np.concatenate([[True], np.max(np.abs(np.diff(pts, axis=0)), axis=1) > 1e-12])
    dense = densify(pts[keep], float(table["step"]))
    dense[:, joint] = v
    inside = table["continuous"] | ((dense >= table["lower"] - 1e-9) & (dense <= table["upper"] + 1e-9))
    if not inside.all():
        raise RecoveryError("the recovery path leaves the joint limits")
    return dense, err


def _corrected(table: dict, end: np.ndarray, joint: int, v: float) -> tuple[np.ndarray, float]:
    """:func:`correct` of ``end`` with ``theta_joint = v`` and its convergence checks."""
    chain, xp = table["chain"], table["xp"]
    start = end.copy()
    start[joint] = v
    q = correct(chain, start, xp, joint, float(table["newton_tolerance"]))
    q[joint] = v
    err = float(np.linalg.norm(chain.residual_jacobian(q, xp)[0]))
    if not np.isfinite(err) or err > float(table["accept_error"]) or np.max(np.abs(q - start)) > 0.5:
        raise RecoveryError(f"the locked-joint correction onto the goal manifold did not converge (error {err:.3g})")
    return q, err
