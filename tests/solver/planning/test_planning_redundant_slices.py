"""The planar 4R's locked-joint slices by brute force: an independent flood fill on a grid of the
slice {theta_j = v} (the other three joints, continuous: a periodic grid), with forward kinematics
and segment-to-disc distances written here, against the planner's answers.

Grid argument.  With grid spacing h, every configuration of the slice has a node within h/2 in
each free joint, and moving joint i by d moves every point of the arm by at most
``|d| * 75 * (4 - i)`` (its distance from joint i is at most the links after it), so a node's
clearance and tip differ from the configuration's by at most ``B_j = (h/2) * 75 * sum_{i != j} (4 - i)``.

- Guaranteed plan: the recovery from a failure point is sampled densely; where its clearance
  exceeds ``B_j`` its nearest node is free, where it does not (the grid is too coarse there) the
  dense samples themselves are checked free and bridge the nodes on either side.  The failure
  point's node and the recovery end's node must then lie in one flood-fill component of the free
  nodes (26-neighbourhood, periodic), and that component must hold a node within ``B_j`` of the
  goal.  The scene is chosen so that the slices split into several components.
- ``necessary_condition_failed``: on the slice of the locked joint every node's tip is farther
  than ``B_j`` from the goal, so no configuration of the slice reaches it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from independent import dense
from scipy import ndimage

from ftplan.solver.geometry.arm import Obstacles
from ftplan.solver.planning import PlanOptions, plan, recovery_path
from ftplan.solver.robots import planar_robot

L4 = 75.0
R4 = planar_robot([L4] * 4)
SURFACE = PlanOptions(method="surface")
#: grid nodes per free joint (6 degrees)
N = 60
H = 2 * math.pi / N
#: dense step along a recovery [rad]
FINE = math.radians(0.1)
#: a cluttered scene: discs around the workspace, two of them next to the base (link 1 cannot pass
#: them, so a slice with theta_0 free splits into several components)
CLUTTER = Obstacles(
    np.array([[150.0, 120.0], [-100.0, 150.0], [40.0, -170.0], [-190.0, -60.0], [-50.0, -20.0], [20.0, -55.0]]),
    np.array([25.0, 30.0, 30.0, 30.0, 10.0, 10.0]),
)


def points(theta: np.ndarray) -> np.ndarray:
    """(K, 4) -> (K, 5, 2) base, joints and tip: cumulative angles times the link lengths."""
    phi = np.cumsum(theta, axis=-1)
    steps = L4 * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
    return np.concatenate([np.zeros((len(theta), 1, 2)), np.cumsum(steps, axis=1)], axis=1)


def clearance(theta: np.ndarray, obstacles: Obstacles) -> np.ndarray:
    """(K, 4) -> (K,) least distance of a link segment to a disc centre minus its radius."""
    out = []
    for i in range(0, len(theta), 40000):
        P = points(theta[i : i + 40000])
        a, b = P[:, :-1, None, :], P[:, 1:, None, :]
        c = obstacles.centers[None, None]
        ab = b - a
        u = np.clip(np.sum((c - a) * ab, -1) / np.sum(ab * ab, -1), 0.0, 1.0)
        d = np.linalg.norm(a + u[..., None] * ab - c, axis=-1) - obstacles.radii
        out.append(d.min(axis=(1, 2)))
    return np.concatenate(out)


def bound(j: int) -> float:
    """B_j of the module docstring [workspace units]."""
    return H / 2 * L4 * sum(4 - i for i in range(4) if i != j)


def slice_nodes(j: int, v: float) -> np.ndarray:
    """(N, N, N, 4) grid configurations of the slice theta_j = v, the free joints in order."""
    g = -math.pi + H * np.arange(N)
    grids = np.meshgrid(g, g, g, indexing="ij")
    Q = np.empty((N, N, N, 4))
    Q[..., j] = v
    for axis, i in enumerate(i for i in range(4) if i != j):
        Q[..., i] = grids[axis]
    return Q


def node_of(q: np.ndarray, j: int) -> tuple[int, ...]:
    """The nearest grid node of configuration q in the slice of joint j (angles wrapped)."""
    return tuple(int(round((q[i] + math.pi) / H)) % N for i in range(4) if i != j)


class Components:
    """Flood-fill components of the free nodes, periodic in every axis (labels of
    ``scipy.ndimage.label`` on a grid padded by one wrapped layer, joined by union-find), with
    extra bridges."""

    def __init__(self, free: np.ndarray):
        padded = np.pad(free, 1, mode="wrap")
        lab, count = ndimage.label(padded, structure=np.ones((3, 3, 3)))
        self.parent = list(range(count + 1))
        inner = lab[1:-1, 1:-1, 1:-1]
        # a padding node is the node of the opposite side: join their labels
        idx = np.indices(padded.shape).reshape(3, -1).T
        flat = lab.reshape(-1)
        border = np.any((idx == 0) | (idx == N + 1), axis=1) & (flat > 0)
        for (x, y, z), a in zip(idx[border], flat[border]):
            self.union(int(a), int(inner[(x - 1) % N, (y - 1) % N, (z - 1) % N]))
        self.inner = inner

    def find(self, a: int) -> int:
        while self.parent[a] != a:
            self.parent[a] = self.parent[self.parent[a]]
            a = self.parent[a]
        return a

    def union(self, a: int, b: int) -> None:
        self.parent[self.find(a)] = self.find(b)

    def of(self, node: tuple[int, ...]) -> int:
        return self.find(int(self.inner[node]))

    def roots(self) -> set[int]:
        return {self.find(int(a)) for a in np.unique(self.inner) if a > 0}


@pytest.mark.slow
def test_guaranteed_recoveries_agree_with_a_slice_flood_fill():
    start, goal = np.array([100.0, 100.0]), np.array([150.0, 50.0])
    p = plan(R4, start, goal, CLUTTER, SURFACE)
    assert p.status == "guaranteed", p.reason
    most = 0
    for j, s in [(0, 0.5), (1, 0.3), (2, 0.7), (3, 0.5)]:
        rec = recovery_path(p, j, at=s)
        v = rec.locked_value
        Q = slice_nodes(j, v)
        free = (clearance(Q.reshape(-1, 4), CLUTTER) > 0).reshape(N, N, N)
        comp = Components(free)
        most = max(most, len(comp.roots()))
        path = dense(rec.path, FINE)
        assert np.all(path[:, j] == v)
        c = clearance(path, CLUTTER)
        assert np.all(c > 0), (j, s)  # the explicit dense check (also where the grid is too coarse)
        B = bound(j)
        # walk the recovery: the nodes of well-clear samples are free, and consecutive ones are
        # neighbours (one dense step < H), so the flood fill must have joined them; only a stretch
        # closer than B to an obstacle (checked densely above) bridges the nodes on either side
        assert np.linalg.norm(points(path[-1:])[0, -1] - goal) < 1e-6
        last, prev_ok, bridges = None, False, 0
        for q, cq in zip(path, c):
            ok = bool(cq > B)
            if ok:
                node = node_of(q, j)
                assert free[node], (j, s, node)  # the grid argument, by the test's own kinematics
                if last is not None and not prev_ok:
                    comp.union(comp.of(last), comp.of(node))
                    bridges += 1
                elif last is not None:
                    assert comp.of(last) == comp.of(node), (j, s, last, node)  # the flood fill connects them
                last = node
            prev_ok = ok
        assert last is not None, "the recovery never clears the grid margin: choose a finer grid"
        # the component of the recovery's end reaches the goal region (a free node within B of it)
        tips = points(Q.reshape(-1, 4))[:, -1].reshape(N, N, N, 2)
        near_goal = free & (np.linalg.norm(tips - goal, axis=-1) <= B)
        assert any(comp.of(tuple(n)) == comp.of(last) for n in np.argwhere(near_goal)), (j, s)
    assert most >= 2, "the scene should split a slice into several components"


def test_necessary_condition_failed_has_no_goal_configuration_in_the_slice():
    goal = np.array([0.0, 250.0])
    theta = np.array([-0.5, 0.3, 0.3, 0.3])
    p = plan(R4, None, goal, Obstacles(np.zeros((0, 2)), np.zeros(0)), SURFACE, start_configuration=theta)
    assert p.status == "necessary_condition_failed"
    assert "joint 0" in p.reason
    tips = points(slice_nodes(0, -0.5).reshape(-1, 4))[:, -1]
    assert np.min(np.linalg.norm(tips - goal, axis=1)) > bound(0)
    # and a joint the planner did not name reaches it: joint 3 at 0.3 has goal nodes on its slice
    tips3 = points(slice_nodes(3, 0.3).reshape(-1, 4))[:, -1]
    assert np.min(np.linalg.norm(tips3 - goal, axis=1)) <= bound(3)
