"""Ranking candidate goal locations (000, Sec. III) from a start, planar and spatial."""

from __future__ import annotations

import numpy as np
import pytest
from test_ft_workspace import ft_margin

from ftplan import solver
from ftplan.service import operations
from ftplan.service import schemas as S
from ftplan.solver.constraints import preimage_samples
from ftplan.solver.geometry.arm import Obstacles
from ftplan.solver.planning.common import Environment
from ftplan.solver.planning.locations import rank_locations


def test_planar_ranking_puts_the_start_s_failure_tolerant_workspace_first():
    arm = solver.preset("planar3-100")
    q0 = np.array([0.3, 1.2, -0.8])
    cands = np.array([[150.0, 50.0], [-200.0, -150.0], [400.0, 0.0], [20.0, 20.0], [100.0, 180.0]])
    margins = [ft_margin([100.0] * 3, q0, x) if np.linalg.norm(x) < 300 else -100.0 for x in cands]
    assert all(abs(m) > 4 for m in margins)
    ranked = rank_locations(arm, cands, Environment(arm, Obstacles.empty(2)), start_configuration=q0)
    by_index = {r.index: r for r in ranked}
    assert not by_index[2].reachable and ranked[-1].index == 2
    for k, m in enumerate(margins):
        if k != 2:
            assert by_index[k].tolerant == (m > 0)
    flags = [r.tolerant for r in ranked if r.reachable]
    assert flags == sorted(flags, reverse=True)  # tolerant ones first
    inside = [r.best_k_fm for r in ranked if r.reachable and r.tolerant]
    assert inside == sorted(inside, reverse=True)


@pytest.mark.slow
def test_spatial_arm_with_more_than_two_degrees_of_redundancy():
    urdf = (solver.robots.presets.DATA_DIR / "panda" / "panda_collision.urdf").read_text()
    arm = solver.urdf_robot(urdf, "panda_link0", "panda_link8", task="position")
    assert arm.r == 4
    kin = solver.kinematics(arm)
    near = kin.task_vector(np.array([[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]]))[0]
    Q = preimage_samples(arm, near, ik_samples=64)
    assert len(Q) > 5
    np.testing.assert_allclose(kin.task_vector(Q), np.broadcast_to(near, (len(Q), 3)), atol=1e-6)  # every sample reaches it
    ranked = rank_locations(arm, np.array([near, [2.0, 0.0, 0.5]]), Environment(arm, Obstacles.empty(3)), ik_samples=64)
    assert [r.index for r in ranked] == [0, 1] and ranked[0].reachable and not ranked[1].reachable
    assert ranked[0].best_k_fm is not None and ranked[0].best_k_fm >= (ranked[0].worst_k_fm or 0) > 0


def test_the_operation():
    req = S.TaskLocationsRequest.model_validate(
        {"robot": {"preset": "planar3-100"}, "candidates": [[150, 50], [400, 0]], "start_configuration": [0.3, 1.2, -0.8]}
    )
    resp = operations.rank_task_locations_op(req)
    assert [r.index for r in resp.ranking] == [0, 1] and resp.ranking[0].tolerant is True and not resp.ranking[1].reachable
