"""``GET /v1/robots``: the presets."""

from __future__ import annotations

from fastapi import APIRouter

from ... import operations
from ... import schemas as S

router = APIRouter(tags=["robots"])


@router.get("/robots", operation_id="list_robots", response_model=S.RobotsResponse, summary="The robot presets")
@router.head("/robots", include_in_schema=False)
async def list_robots() -> S.RobotsResponse:
    return operations.robots()
