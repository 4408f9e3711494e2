"""The Panda from its ready pose: a pose goal 0.15 m further out loses the elbow (0-based joint 3).

Independent check (Craig's modified DH of the Panda, written here): the shoulder S (origin of
frame 2, (0, 0, 0.333)) and the wrist point W (origin of frame 5) are at a distance that depends on
theta_3 alone; for a flange pose F, W lies on the circle F * (-0.088 cos t, 0.088 sin t, -0.107),
t = theta_6 within its limits.  When the elbow's |S W| at the start value is outside the range of
|S W| over that circle, no configuration with the elbow locked reaches the pose.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftplan import solver
from ftplan.solver.geometry.arm import Obstacles
from ftplan.solver.geometry.work_cells import generate_cell
from ftplan.solver.planning import PlanOptions, plan

#: (a, alpha, d) per link, Craig's convention: T_i = RotX(alpha) TransX(a) RotZ(theta_i) TransZ(d)
DH = [(0, 0, 0.333), (0, -math.pi / 2, 0), (0, math.pi / 2, 0.316), (0.0825, math.pi / 2, 0), (-0.0825, -math.pi / 2, 0.384),
      (0, math.pi / 2, 0), (0.088, math.pi / 2, 0)]
READY = np.array([0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4])


def _link(a: float, alpha: float, d: float, theta: float) -> np.ndarray:
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa], [st * sa, ct * sa, ca, d * ca], [0, 0, 0, 1.0]])


def frames(q: np.ndarray) -> list[np.ndarray]:
    T = np.eye(4)
    out = []
    for (a, alpha, d), th in zip(DH, q):
        T = T @ _link(a, alpha, d, th)
        out.append(T)
    flange = T @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.107], [0, 0, 0, 1.0]])
    return out + [flange]


def test_the_elbow_is_named_for_a_goal_beyond_its_shoulder_wrist_distance():
    robot = solver.preset("panda")
    kin = solver.kinematics(robot)
    x0 = kin.task_vector(READY[None])[0]
    F = frames(READY)[-1]
    np.testing.assert_allclose(F[:3, 3], x0[:3], atol=1e-9)  # the DH written here is the preset's arm
    goal = x0.copy()
    goal[0] += 0.15
    F[:3, 3] += np.array([0.15, 0.0, 0.0])
    S = np.array([0.0, 0.0, 0.333])
    elbow = float(np.linalg.norm(frames(READY)[4][:3, 3] - S))  # |S W| with theta_3 at its ready value
    t = np.linspace(-2.8973, 2.8973, 2001)
    W = (F @ np.stack([-0.088 * np.cos(t), 0.088 * np.sin(t), np.full_like(t, -0.107), np.ones_like(t)]))[:3].T
    reach = np.linalg.norm(W - S, axis=1)
    assert elbow < reach.min() - 0.01  # the goal's wrist is farther than the locked elbow allows
    p = plan(robot, None, goal, Obstacles.empty(3), PlanOptions(method="surface", time_limit_s=60), start_configuration=READY)
    assert p.status == "necessary_condition_failed"
    d = p.diagnosis
    assert d is not None and d.step == "necessary"
    failed = {f.joint: f for f in d.failed_joints}
    assert 3 in failed and failed[3].reason == "unreachable"
    assert abs(failed[3].locked_value_rad - READY[3]) < 1e-12
    assert "joint 3 locked at -2.35619 rad" in p.reason


@pytest.mark.parametrize("kind", ["table", "shelf"])
def test_the_elbow_is_named_in_generated_cells(kind):
    """The same physics from a generated cell's start joint state (the ready pose perturbed), among
    the cell's boxes and cylinders: the goal 0.15 m further out than the start pose."""
    robot = solver.preset("panda")
    cell = generate_cell(robot, kind, seed=0, goals=1)
    q0 = cell.start_configuration
    F = frames(q0)[-1]
    goal = solver.kinematics(robot).task_vector(q0[None])[0]
    goal[0] += 0.15
    F[:3, 3] += np.array([0.15, 0.0, 0.0])
    S = np.array([0.0, 0.0, 0.333])
    elbow = float(np.linalg.norm(frames(q0)[4][:3, 3] - S))
    t = np.linspace(-2.8973, 2.8973, 2001)
    W = (F @ np.stack([-0.088 * np.cos(t), 0.088 * np.sin(t), np.full_like(t, -0.107), np.ones_like(t)]))[:3].T
    reach = np.linalg.norm(W - S, axis=1)
    assert not (reach.min() - 1e-3 <= elbow <= reach.max() + 1e-3)  # independently: the locked elbow loses the goal
    p = plan(robot, None, goal, cell.scene, PlanOptions(method="surface", time_limit_s=60), start_configuration=q0)
    assert p.status == "necessary_condition_failed"
    failed = {f.joint: f for f in p.diagnosis.failed_joints}
    assert 3 in failed and failed[3].reason == "unreachable"
    assert failed[3].locked_value_rad == q0[3]
    assert f"joint 3 locked at {q0[3]:.6g} rad" in p.reason
