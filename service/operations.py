"""One function per operation: request model -> solver call with plain arrays -> response model.

The command line and the HTTP app both call these, so they cannot drift apart.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

import solver
from solver.errors import InvalidInputError

from . import schemas as S


def build_robot(spec: S.PresetRobot | S.PlanarRobot | S.DHRobot) -> solver.Robot:
    """The solver's robot from its API description (raises InvalidRobotError)."""
    if isinstance(spec, S.PresetRobot):
        return solver.preset(spec.preset)
    if isinstance(spec, S.PlanarRobot):
        return solver.planar_robot(
            spec.link_lengths, joint_limits=spec.joint_limits, task=spec.task, link_radii=spec.link_radii
        )
    links = [solver.DHLink(lk.a, lk.alpha, lk.d, lk.offset) for lk in spec.links]
    return solver.dh_robot(
        links,
        convention=spec.convention,
        tool=spec.tool,
        joint_limits=spec.joint_limits,
        task=spec.task,
        link_radii=spec.link_radii,
    )


def _rows(a: np.ndarray) -> list[list[float]]:
    return np.asarray(a, dtype=float).tolist()


def _opt(v: float) -> float | None:
    return None if not math.isfinite(v) else float(v)


def _check_target(robot: solver.Robot, target: list[float], what: str = "target") -> np.ndarray:
    if len(target) != robot.m:
        raise InvalidInputError(f"{what} has {len(target)} values but this robot's {robot.task} task has m = {robot.m}")
    return np.asarray(target, dtype=float)


def self_motion(req: S.SelfMotionRequest) -> S.SelfMotionResponse:
    robot = build_robot(req.robot)
    sm = solver.self_motion(robot, _check_target(robot, req.target), step_deg=req.step_deg)
    boxes = solver.manifold_boxes(robot, sm, refine=req.refine_bounds)
    comps = [
        S.ComponentOut(
            closed=c.closed,
            dimension=c.dimension,
            length_deg=c.length_deg,
            samples=_rows(c.samples),
            bounds=_rows(b.bounds),
            max_error=c.max_error,
        )
        for c, b in zip(sm.components, boxes)
    ]
    total = sm.timing_ms + sum(b.timing_ms for b in boxes)
    return S.SelfMotionResponse(components=comps, total_length_deg=sm.total_length_deg, timing_ms=total)


def failure_tolerance(req: S.FailureToleranceRequest) -> S.FailureToleranceResponse:
    robot = build_robot(req.robot)
    bad = [k for k, q in enumerate(req.configurations) if len(q) != robot.n]
    if bad:
        raise InvalidInputError(f"configurations {bad[:5]} do not have n = {robot.n} joint values")
    ft = solver.failure_tolerance(robot, np.asarray(req.configurations, dtype=float))
    return S.FailureToleranceResponse(
        k_fm=ft.k_fm.tolist(),
        per_joint=_rows(ft.per_joint),
        worst_joint=ft.worst_joint.astype(int).tolist(),
        timing_ms=ft.timing_ms,
    )


def joint_constraints(req: S.JointConstraintsRequest) -> S.JointConstraintsResponse:
    robot = build_robot(req.robot)
    pts = np.array([_check_target(robot, p, f"task point {k}") for k, p in enumerate(req.task_points)])
    jc = solver.joint_constraints(robot, pts, step_deg=req.step_deg)
    per_point = [
        S.PointOut(
            bounds=_rows(a.bounds),
            coverage=[[list(p) for p in pieces] for pieces in a.coverage],
            components=[_rows(b.bounds) for b in a.boxes],
            k_fm_max=a.k_fm_max,
            k_fm_min=a.k_fm_min,
        )
        for a in jc.per_point
    ]
    return S.JointConstraintsResponse(
        per_point=per_point,
        constraints=None if jc.constraints is None else _rows(jc.constraints),
        feasible=jc.feasible,
        witnesses=[None if w is None else w.tolist() for w in jc.witnesses],
        margins=jc.margins,
        unreachable=jc.unreachable,
        ranking=jc.ranking,
        reason=jc.reason,
        timing_ms=jc.timing_ms,
    )


def workspace_map(req: S.WorkspaceMapRequest) -> S.WorkspaceMapResponse:
    robot = build_robot(req.robot)
    wm = solver.workspace_map(
        robot,
        (req.x_range[0], req.x_range[1]),
        (req.y_range[0], req.y_range[1]),
        req.nx,
        req.ny,
        step_deg=req.step_deg,
        refine=req.refine_bounds,
    )
    return S.WorkspaceMapResponse(
        x=wm.xs.tolist(),
        y=wm.ys.tolist(),
        best_k_fm=[[_opt(v) for v in row] for row in wm.best_k_fm],
        box_size=[[_opt(v) for v in row] for row in wm.box_size],
        timing_ms=wm.timing_ms,
    )


def robots() -> S.RobotsResponse:
    return S.RobotsResponse(
        robots=[
            S.RobotInfo(name=name, description=solver.PRESET_NOTES[name], parameters=solver.preset(name).describe())
            for name in sorted(solver.PRESETS)
        ]
    )


#: operation name -> (request model, handler)
OPERATIONS: dict[str, tuple[type, Callable]] = {
    "self-motion": (S.SelfMotionRequest, self_motion),
    "failure-tolerance": (S.FailureToleranceRequest, failure_tolerance),
    "joint-constraints": (S.JointConstraintsRequest, joint_constraints),
    "workspace-map": (S.WorkspaceMapRequest, workspace_map),
}
