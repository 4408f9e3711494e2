"""``GET /v1/robots``: the presets."""

from __future__ import annotations

from fastapi import APIRouter

from ... import operations
from ... import schemas as S
from ..deps import SolverDep
from ..media import json_response
from ..problems import responses

router = APIRouter(tags=["robots"])


@router.get("/robots", operation_id="list_robots", response_model=S.RobotsResponse, summary="The robot presets")
@router.head("/robots", include_in_schema=False)
async def list_robots() -> S.RobotsResponse:
    return operations.robots()


@router.post("/robots/srdf", operation_id="default_srdf", response_model=S.SrdfResponse, responses=responses(422, 503, 504),
             summary="The self-collision defaults of a URDF robot as an SRDF (as the MoveIt Setup Assistant would write them)")
async def default_srdf(req: S.SrdfRequest, solver: SolverDep):
    return json_response(await solver.run("srdf", req))
