"""The failure-tolerant workspace against the closed form of planar chains.

A planar chain of free revolute joints with links a_1..a_k reaches the annulus around its base
with radii max(0, 2 max a - sum a) .. sum a.  With joint j of a planar arm locked at v, the links
j and j+1 fuse into one of length |l_j + l_{j+1} e^{iv}| (joint 0 locked: the first link is fixed
and the annulus of the others is centred at its end).  The failure-tolerant workspace of a start
configuration is the intersection over j of these sets.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftplan import solver
from ftplan.service import operations
from ftplan.service import schemas as S
from ftplan.solver.errors import InvalidInputError
from ftplan.solver.geometry.arm import Obstacles
from ftplan.solver.planning.common import Environment
from ftplan.solver.planning.workspace import failure_tolerant_workspace, grid_points


def annulus(links: list[float]) -> tuple[float, float]:
    return max(0.0, 2 * max(links) - sum(links)), sum(links)


def locked_margin(L: list[float], j: int, v: float, x: np.ndarray) -> float:
    """Signed distance of x inside the locked-joint reachable set (> 0: inside)."""
    if j == 0:
        c = L[0] * np.array([math.cos(v), math.sin(v)])
        lo, hi = annulus(L[1:])
    else:
        fused = abs(L[j - 1] + L[j] * complex(math.cos(v), math.sin(v)))
        c = np.zeros(2)
        lo, hi = annulus(L[: j - 1] + [fused] + L[j + 1 :])
    d = float(np.linalg.norm(x - c))
    return min(d - lo, hi - d)


def ft_margin(L: list[float], q: np.ndarray, x: np.ndarray) -> float:
    """> 0: x is in the failure-tolerant workspace of q by that margin; < 0: outside by it."""
    return min(locked_margin(L, j, float(q[j]), x) for j in range(len(L)))


@pytest.mark.slow
@pytest.mark.parametrize("q0", [np.array([0.3, 1.2, -0.8]), np.array([-2.0, 0.4, 2.5])])
def test_planar3_matches_the_closed_form(q0):
    L = [100.0, 100.0, 100.0]
    arm = solver.preset("planar3-100")
    _, pts = grid_points(arm, [(-290.0, 290.0), (-290.0, 290.0)], [25, 25])
    w = failure_tolerant_workspace(arm, pts, Environment(arm, Obstacles.empty(2)), start_configuration=q0)
    assert w.method == "crossings"
    compared = 0
    for k, x in enumerate(pts):
        m = ft_margin(L, q0, x)
        if abs(m) < 4.0 or np.linalg.norm(x) > 296:
            continue  # within a manifold step of a boundary, or of the outer reach
        assert bool(w.tolerant[k]) == (m > 0), (x, m)
        for j in range(3):
            mj = locked_margin(L, j, float(q0[j]), x)
            if abs(mj) >= 4.0:
                assert bool(w.per_joint[k, j]) == (mj > 0), (x, j, mj)
        compared += 1
    assert compared > 400 and 20 < int(w.tolerant.sum()) < len(pts) - 100


@pytest.mark.slow
def test_planar4_locked_ik_matches_the_closed_form():
    L = [100.0, 100.0, 100.0, 100.0]
    arm = solver.planar_robot(L)
    q0 = np.array([0.3, 1.2, -0.8, 0.5])
    _, pts = grid_points(arm, [(-380.0, 380.0), (-380.0, 380.0)], [13, 13])
    w = failure_tolerant_workspace(arm, pts, Environment(arm, Obstacles.empty(2)), start_configuration=q0, seeds=16)
    assert w.method == "locked_ik" and w.necessary is None
    compared = 0
    for k, x in enumerate(pts):
        m = ft_margin(L, q0, x)
        if abs(m) < 5.0 or np.linalg.norm(x) > 395:
            continue
        assert bool(w.tolerant[k]) == (m > 0), (x, m)
        compared += 1
    assert compared > 100 and int(w.tolerant.sum()) > 5


def test_an_obstacle_over_the_only_locked_configurations_removes_the_point():
    arm = solver.preset("planar3-100")
    q0 = np.array([0.0, 0.0, 0.0])
    x = np.array([[250.0, 0.0]])
    free = failure_tolerant_workspace(arm, x, Environment(arm, Obstacles.empty(2)), start_configuration=q0)
    assert free.tolerant[0]
    # with joint 0 locked at 0 the arm reaches (250, 0) only with its elbow near (100, 0) .. (150, +-66):
    # a disc at the tool point itself blocks every configuration reaching it
    blocked = failure_tolerant_workspace(
        arm, x, Environment(arm, Obstacles(np.array([[250.0, 0.0]]), np.array([3.0]))), start_configuration=np.array([0.0, 0.0, 2.0])
    )
    assert blocked.reachable[0] and not blocked.tolerant[0] and not blocked.per_joint[0].any()


@pytest.mark.slow
def test_a_start_point_is_the_union_over_its_manifold():
    L = [100.0, 100.0, 100.0]
    arm = solver.preset("planar3-100")
    xs = np.array([150.0, 0.0])
    # the start manifold in closed form: the tool link's angle phi, the wrist at xs - l3 e(phi), two elbows
    Q = []
    for phi in np.linspace(-math.pi, math.pi, 721):
        wr = xs - L[2] * np.array([math.cos(phi), math.sin(phi)])
        c2 = (wr @ wr - L[0] ** 2 - L[1] ** 2) / (2 * L[0] * L[1])
        if abs(c2) > 1:
            continue
        for s in (1, -1):
            t2 = s * math.acos(c2)
            t1 = math.atan2(wr[1], wr[0]) - math.atan2(L[1] * math.sin(t2), L[0] + L[1] * math.cos(t2))
            Q.append(np.array([t1, t2, phi - t1 - t2]))
    _, pts = grid_points(arm, [(-280.0, 280.0), (-280.0, 280.0)], [11, 11])
    w = failure_tolerant_workspace(arm, pts, Environment(arm, Obstacles.empty(2)), start=xs)
    for k, x in enumerate(pts):
        m = max(ft_margin(L, q, x) for q in Q)
        if abs(m) < 4.0 or np.linalg.norm(x) > 296:
            continue
        assert bool(w.tolerant[k]) == (m > 0), (x, m)


def test_caps_and_the_operation():
    arm = solver.preset("planar3-100")
    with pytest.raises(InvalidInputError, match="at most"):
        grid_points(arm, [(-1.0, 1.0), (-1.0, 1.0)], [60, 60])
    req = S.FTWorkspaceRequest.model_validate(
        {"robot": {"preset": "planar3-100"}, "start_configuration": [0.3, 1.2, -0.8],
         "x_range": [-290, 290], "y_range": [-290, 290], "nx": 5, "ny": 4}
    )
    resp = operations.failure_tolerant_workspace_op(req)
    assert len(resp.tolerant) == 1 and len(resp.tolerant[0]) == 4 and len(resp.tolerant[0][0]) == 5  # [iz][iy][ix]
    q0 = np.array([0.3, 1.2, -0.8])
    for iy, y in enumerate(resp.y):
        for ix, xv in enumerate(resp.x):
            m = ft_margin([100.0] * 3, q0, np.array([xv, y]))
            if abs(m) > 4 and math.hypot(xv, y) < 296:
                assert resp.tolerant[0][iy][ix] == (m > 0)
    too_big = S.FTWorkspaceRequest.model_validate(
        {"robot": {"preset": "planar3-100"}, "start": [150, 0], "x_range": [-1, 1], "y_range": [-1, 1], "nx": 100, "ny": 100}
    )
    with pytest.raises(InvalidInputError, match="at most 2500"):
        operations.failure_tolerant_workspace_op(too_big)


@pytest.mark.slow
def test_http_endpoint_figure_cli_and_cap():
    from fastapi.testclient import TestClient

    import ftplan.service.cli.main as cli
    from ftplan.service.app import create_app
    from ftplan.service.settings import Settings

    body = {"robot": {"preset": "planar3-100"}, "start_configuration": [0.3, 1.2, -0.8], "x_range": [-290, 290],
            "y_range": [-290, 290], "nx": 6, "ny": 5}
    with TestClient(create_app(Settings(workers=1, warm_workers=False))) as client:
        r = client.post("/v1/failure-tolerant-workspace", json=body)
        assert r.status_code == 200, r.text
        assert r.json()["method"] == "crossings" and len(r.json()["tolerant"][0]) == 5
        png = client.post("/v1/failure-tolerant-workspace", json=body, headers={"Accept": "image/png"})
        assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
        big = client.post("/v1/failure-tolerant-workspace", json=body | {"nx": 60, "ny": 60})
        assert big.status_code == 422 and "at most 2500" in big.json()["detail"]
    import json

    out, failure = cli.run_request("failure-tolerant-workspace", json.dumps(body).encode())
    assert failure is None and json.loads(out or "{}")["tolerant"] == r.json()["tolerant"]
