"""Independent geometry for the tests: dense samples of joint-space paths, distances to boxes and cylinders by clamping, and the Panda's
forward kinematics from the manufacturer's DH table (Craig's convention), written out here apart
from the solver's URDF chain and CasADi code; connected components of a grid on the torus."""

from __future__ import annotations

import math

import numpy as np


def box_point_distance(x: np.ndarray, center, half, rot: np.ndarray) -> np.ndarray:
    """Distance from points x (..., d) to a solid box: clamp the local coordinates to the box."""
    local = (x - np.asarray(center)) @ rot  # rows: R^T (x - c)
    nearest = np.clip(local, -np.asarray(half), np.asarray(half))
    return np.linalg.norm(local - nearest, axis=-1)


def cylinder_point_distance(x: np.ndarray, center, radius, length, rot: np.ndarray) -> np.ndarray:
    """Distance from points x (..., 3) to a solid cylinder (axis = local z): clamp the radial and
    the axial coordinate."""
    local = (x - np.asarray(center)) @ rot
    rr = np.linalg.norm(local[..., :2], axis=-1)
    radial = np.maximum(rr - radius, 0.0)
    axial = np.maximum(np.abs(local[..., 2]) - length / 2, 0.0)
    return np.hypot(radial, axial)


#: the Panda's (a, d, alpha) per joint [m, m, rad], Craig's (modified) convention, and the flange offset [m]
PANDA_DH = [(0.0, 0.333, 0.0), (0.0, 0.0, -math.pi / 2), (0.0, 0.316, math.pi / 2), (0.0825, 0.0, math.pi / 2),
            (-0.0825, 0.384, -math.pi / 2), (0.0, 0.0, math.pi / 2), (0.088, 0.0, math.pi / 2)]
PANDA_FLANGE = 0.107


def panda_frames(q: np.ndarray) -> list[np.ndarray]:
    """The frames (4, 4) of the Panda's links 1-7 and the flange at joint angles q (7,) [rad]."""
    T = np.eye(4)
    out = []
    for (a, d, alpha), th in zip(PANDA_DH, q):
        ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(th), math.sin(th)
        T = T @ np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa], [st * sa, ct * sa, ca, d * ca], [0, 0, 0, 1]])
        out.append(T)
    out.append(T @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, PANDA_FLANGE], [0, 0, 0, 1.0]]))
    return out


def panda_flange(q: np.ndarray) -> np.ndarray:
    """The flange frame (4, 4) of the Panda at q (7,) [rad]."""
    return panda_frames(q)[-1]


def rot_x(t: float) -> np.ndarray:
    """The homogeneous rotation (4, 4) by t [rad] about x."""
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def trans(x: float, y: float, z: float) -> np.ndarray:
    """The homogeneous translation (4, 4) by (x, y, z)."""
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


# ------------------------------------------------------------------ paths
def dense(path: np.ndarray, step: float) -> np.ndarray:
    """Samples of a joint-space polyline, inf-norm spacing <= step [rad]."""
    d = np.diff(path, axis=0)
    m = np.maximum(1, np.ceil(np.abs(d).max(axis=1, initial=0.0) / step)).astype(int)
    # segment i gives the points a_i + (k / m_i) (b_i - a_i), k = 1..m_i
    i = np.repeat(np.arange(len(d)), m)
    k = np.concatenate([np.arange(1, mi + 1) for mi in m]) if len(m) else np.zeros(0)
    return np.concatenate([path[:1], path[i] + (k / m[i])[:, None] * d[i]])


def point_at(path: np.ndarray, s: float) -> np.ndarray:
    """The configuration at arc-length fraction s of a polyline (Euclidean in joint space)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    if seg.sum() == 0:
        return path[0]
    target = s * seg.sum()
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    i = min(int(np.searchsorted(cum, target, side="right")) - 1, len(seg) - 1)
    u = 0.0 if seg[i] == 0 else min(max((target - cum[i]) / seg[i], 0.0), 1.0)
    return path[i] + u * (path[i + 1] - path[i])


# ------------------------------------------------------------------ grids on the torus
def torus_labels(mask: np.ndarray, diagonal_seams: bool = True):
    """8-connected components of a 2-D bool grid whose both axes wrap (scipy's ``label``, then the
    labels across the two seams merged by union-find): ``(lab, find)``, ``find(label)`` the
    component's root.  ``diagonal_seams=False`` merges only cells facing each other across a seam."""
    from scipy import ndimage

    lab, _ = ndimage.label(mask, structure=np.ones((3, 3)))
    parent: dict = {}

    def find(x):
        while parent.get(x, x) != x:
            x = parent[x]
        return x

    for s in (-1, 0, 1) if diagonal_seams else (0,):
        for a_, b_ in list(zip(lab[0], np.roll(lab[-1], -s))) + list(zip(lab[:, 0], np.roll(lab[:, -1], -s))):
            if a_ and b_ and find(a_) != find(b_):
                parent[find(a_)] = find(b_)
    return lab, find
