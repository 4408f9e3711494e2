"""Two arms that are not presets, with mesh collision geometry made here: a 7-joint and a 6-joint
chain whose link meshes are trimesh cylinders written as STL (no third-party files), their URDF and
meshes as a request sends them, a forward kinematics written from the URDF's numbers and the
clearance of densely sampled mesh surfaces to an obstacle box (distances by clamping,
:mod:`independent`).  Shared by the HTTP tests of mesh arms, the registered robots and the mesh
covers' accuracy test."""

from __future__ import annotations

import base64
import io
import math

import numpy as np
import pytest
from independent import box_point_distance

trimesh = pytest.importorskip("trimesh")

# (joint axis in the parent frame, origin xyz of the joint in the parent frame, link length along z)
ARM7 = [((0, 0, 1), (0, 0, 0.10), 0.20), ((0, 1, 0), (0, 0, 0.20), 0.30), ((0, 0, 1), (0, 0, 0.30), 0.10),
        ((0, 1, 0), (0, 0, 0.10), 0.25), ((0, 0, 1), (0, 0, 0.25), 0.10), ((0, 1, 0), (0, 0, 0.10), 0.10),
        ((0, 0, 1), (0, 0, 0.10), 0.08)]
ARM6 = [((0, 0, 1), (0, 0, 0.10), 0.20), ((0, 1, 0), (0, 0, 0.20), 0.35), ((0, 1, 0), (0, 0, 0.35), 0.30),
        ((0, 0, 1), (0, 0, 0.30), 0.10), ((0, 1, 0), (0, 0, 0.10), 0.10), ((1, 0, 0), (0, 0, 0.10), 0.08)]
RADIUS = 0.03
LIMIT = 2.8


def _mesh(length: float) -> trimesh.Trimesh:
    """A link: a cylinder of RADIUS along z from 0.02 to length - 0.02 (gaps at the joints)."""
    m = trimesh.creation.cylinder(radius=RADIUS, height=length - 0.04, sections=16)
    m.apply_translation([0, 0, length / 2])
    return m


def arm_urdf(chain) -> tuple[str, dict[str, str]]:
    links = ['<link name="base"/>']
    joints = []
    meshes = {}
    for i, (axis, xyz, length) in enumerate(chain):
        name = f"package://meshbot/meshes/link{i + 1}.stl"
        buf = io.BytesIO()
        _mesh(length).export(buf, file_type="stl")
        meshes[name] = base64.b64encode(buf.getvalue()).decode()
        links.append(f'<link name="l{i + 1}"><collision><geometry><mesh filename="{name}"/></geometry></collision></link>')
        parent = "base" if i == 0 else f"l{i}"
        joints.append(f'<joint name="j{i + 1}" type="revolute"><parent link="{parent}"/><child link="l{i + 1}"/>'
                      f'<origin xyz="{" ".join(map(str, xyz))}"/><axis xyz="{" ".join(map(str, axis))}"/>'
                      f'<limit lower="{-LIMIT}" upper="{LIMIT}" effort="1" velocity="1"/></joint>')
    return f'<robot name="meshbot">{"".join(links)}{"".join(joints)}</robot>', meshes


def _rot(axis, t):
    a = np.asarray(axis, float)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(t) * K + (1 - math.cos(t)) * K @ K


def frames(chain, q):
    """World pose (R, p) of every link frame at q (the test's own forward kinematics)."""
    R, p, out = np.eye(3), np.zeros(3), []
    for (axis, xyz, _), t in zip(chain, q):
        p = p + R @ np.asarray(xyz, float)
        R = R @ _rot(axis, t)
        out.append((R.copy(), p.copy()))
    return out


def tip(chain, q, tool):
    R, p = frames(chain, q)[-1]
    return p + R @ np.asarray(tool, float)


BOX = {"type": "box", "center": [0.35, -0.25, 0.35], "half_extents": [0.08, 0.08, 0.08]}
_SAMPLES: dict[int, list[np.ndarray]] = {}


def mesh_clearance(chain, q) -> float:
    """The smallest distance of densely sampled mesh surface points (and vertices) to the box."""
    key = id(chain)
    if key not in _SAMPLES:
        pts = []
        for (_, _, length) in chain:
            m = _mesh(length)
            pts.append(np.vstack([m.vertices, trimesh.sample.sample_surface_even(m, 3000, seed=1)[0]]))
        _SAMPLES[key] = pts
    best = np.inf
    for (R, p), P in zip(frames(chain, q), _SAMPLES[key]):
        W = P @ R.T + p
        best = min(best, float(np.min(box_point_distance(W, BOX["center"], BOX["half_extents"], np.eye(3)))))
    return best
