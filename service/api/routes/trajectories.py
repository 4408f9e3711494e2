"""Null-space QP trajectories inside the joint constraints (000), with an optional locked-joint failure."""

from __future__ import annotations

from fastapi import APIRouter

from ... import schemas as S
from ..deps import SolverDep
from ..media import json_response
from ..problems import responses

router = APIRouter(tags=["trajectories"], responses=responses(422, 503, 504))


@router.post("/trajectories", operation_id="create_trajectory", response_model=S.TrajectoryResponse,
             summary="Null-space QP trajectory inside the joint constraints, with optional failure")
async def create_trajectory(req: S.TrajectoryRequest, solver: SolverDep):
    return json_response(await solver.run("trajectory", req))
