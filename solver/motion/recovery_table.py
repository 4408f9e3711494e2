"""A guaranteed plan's recovery table: what :mod:`ftplan.solver.motion.onboard` needs to compute any
recovery on the robot, without the planner.

The table holds the failure surface as the planner proved it (the fan's vertices ``(K, T, n)``, the
nominal path's index, each node's hyperplane label), the goal's task parameter, the arm's kinematic
chain as steps (fixed transforms and revolute axes, the tool point, the task), the joint limits,
the recovery's step and the Newton correction's tolerances.  :func:`recovery_table` gives it as
JSON-ready data (``format: ftplan-recovery-table/1``), :func:`table_bytes` as a compressed ``.npz``
(numpy's own format: ``numpy.load`` reads it), :func:`read_table` reads either back.

Surface plans only: a complete plan (the grid method) recovers through its grid, a repositioned plan
through its self-motion first; their tables are refused with the reason.
"""

from __future__ import annotations

import io
import json
import math
from typing import Any

import numpy as np

from ftplan.solver.errors import InvalidInputError
from ftplan.solver.kinematics.model import kinematics
from ftplan.solver.manifolds.projection import task_tolerance
from ftplan.solver.motion import onboard
from ftplan.solver.planning.types import STATUS_GUARANTEED, Plan
from ftplan.solver.robots import DHRobot, PlanarRobot, Robot
from ftplan.solver.robots.tasks import POLE_OFFSET, POLE_ZONE
from ftplan.solver.robots.urdf import URDFRobot
from ftplan.solver.units import DEG

FORMAT = "ftplan-recovery-table/1"
_Z = [0.0, 0.0, 1.0]


def _fixed(R: np.ndarray, p) -> dict[str, Any]:
    return {"kind": "fixed", "R": np.asarray(R, float).reshape(9).tolist(), "p": np.asarray(p, float).reshape(3).tolist()}


def _joint(axis, offset: float = 0.0) -> dict[str, Any]:
    return {"kind": "joint", "axis": np.asarray(axis, float).tolist(), "offset": float(offset)}


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def chain_steps(robot: Robot) -> list[dict[str, Any]]:
    """The robot's chain as :class:`~ftplan.solver.motion.onboard.Chain` steps (planar arms: turns
    about z in the plane z = 0)."""
    if isinstance(robot, URDFRobot):
        steps = []
        for j in robot.joints:
            steps.append(_fixed(j.origin[:3, :3], j.origin[:3, 3]))
            if j.axis is not None:
                steps.append(_joint(j.axis))
        return steps
    if isinstance(robot, DHRobot):
        steps = []
        for lk in robot.links:
            if robot.convention == "standard":  # Rz(theta + offset) Tz(d) Tx(a) Rx(alpha)
                steps += [_joint(_Z, lk.offset), _fixed(_rx(lk.alpha), [lk.a, 0.0, lk.d])]
            else:  # Rx(alpha) Tx(a) Rz(theta + offset) Tz(d)
                steps += [_fixed(_rx(lk.alpha), [lk.a, 0.0, 0.0]), _joint(_Z, lk.offset), _fixed(np.eye(3), [0.0, 0.0, lk.d])]
        return steps
    if isinstance(robot, PlanarRobot):
        steps = []
        for length in robot.link_lengths:
            steps += [_joint(_Z), _fixed(np.eye(3), [length, 0.0, 0.0])]
        return steps
    raise InvalidInputError(f"no recovery table for a robot of kind {robot.kind!r}")


def chain_table(robot: Robot) -> dict[str, Any]:
    """The ``chain`` entry of a table: :func:`chain_steps`, the tool point, the task and its constants."""
    tool = [float(v) for v in robot.tool] if isinstance(robot, URDFRobot | DHRobot) else [0.0, 0.0, 0.0]
    return {"steps": chain_steps(robot), "tool": tool, "task": robot.task, "dim": robot.dim, "pole_zone": POLE_ZONE, "pole_offset": POLE_OFFSET}


def recovery_table(plan: Plan) -> dict[str, Any]:
    """The recovery table of a guaranteed surface plan (module docstring); InvalidInputError for
    another plan."""
    if plan.status != STATUS_GUARANTEED or plan.surface is None:
        why = "it is not guaranteed" if plan.status != STATUS_GUARANTEED else "it has no failure surface (complete method)"
        raise InvalidInputError(f"a recovery table is made from a guaranteed surface plan; this plan has none: {why}")
    if plan.reposition is not None and plan.reposition.applied:
        raise InvalidInputError("a recovery table is not made for a repositioned plan (its recoveries start on the self-motion)")
    robot, surf = plan.robot, plan.surface
    kin = kinematics(robot)
    return {
        "format": FORMAT,
        "robot": robot.name,
        "joint_names": list(robot.joint_names) or [f"joint{j}" for j in range(robot.n)],
        "chain": chain_table(robot),
        "vertices": np.asarray(surf.vertices, float).tolist(),
        "crossing": np.asarray(surf.crossing, int).tolist(),
        "nominal": int(surf.nominal),
        "trivial": bool(surf.trivial),
        "xp": np.asarray(kin.target_param(plan.goal), float).tolist(),
        "lower": np.asarray(robot.lower, float).tolist(),
        "upper": np.asarray(robot.upper, float).tolist(),
        "continuous": np.asarray(robot.continuous, bool).tolist(),
        "step": float(plan.options.step_deg * DEG),
        "newton_tolerance": 1e-3 * task_tolerance(robot),
        "accept_error": 1e-6 * robot.reach,
    }


def table_bytes(table: dict[str, Any]) -> bytes:
    """The table as a compressed ``.npz``: its arrays as arrays, the rest as one JSON string."""
    arrays = {k: np.asarray(table[k]) for k in ("vertices", "crossing", "xp", "lower", "upper", "continuous")}
    rest = {k: v for k, v in table.items() if k not in arrays}
    buf = io.BytesIO()
    np.savez_compressed(buf, meta=np.array(json.dumps(rest)), **arrays)  # type: ignore[arg-type]
    return buf.getvalue()


def read_table(data: bytes | str | dict[str, Any]) -> dict[str, Any]:
    """A table from its ``.npz`` bytes, its JSON text or its mapping, ready for
    :func:`ftplan.solver.motion.onboard.recover`."""
    if isinstance(data, bytes):
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            table = json.loads(str(z["meta"]))
            table.update({k: z[k] for k in z.files if k != "meta"})
    elif isinstance(data, str):
        table = json.loads(data)
    else:
        table = dict(data)
    return onboard.load(table)
