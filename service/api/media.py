"""Content negotiation: JSON, or a figure (SVG/PNG) when the ``Accept`` header prefers one."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable
from typing import Any

from fastapi import Request
from fastapi.responses import Response

from .. import figures

#: OpenAPI content of a 200 that may be a figure
IMAGE_CONTENT: dict[str, Any] = {
    "description": "JSON, or the figure when the request's Accept header asks for image/svg+xml or image/png",
    "content": {"image/svg+xml": {"schema": {"type": "string"}}, "image/png": {"schema": {"type": "string", "format": "binary"}}},
}


def json_response(text: str) -> Response:
    return Response(content=text, media_type="application/json")


def wants_image(request: Request) -> str | None:
    """The image media type the client prefers over JSON, if any (``Accept`` with q-values;
    JSON wins ties and is the default)."""
    best, best_q = None, 0.0
    for part in request.headers.get("accept", "").split(","):
        media, _, params = part.strip().partition(";")
        q = 1.0
        for prm in params.split(";"):
            k, _, v = prm.strip().partition("=")
            if k == "q":
                try:
                    q = float(v)
                except ValueError:
                    q = 0.0
        media = media.strip().lower()
        if media in ("application/json", "application/*", "*/*") and q >= best_q and best is None:
            return None
        if media in figures.MEDIA and q > best_q:
            best, best_q = media, q
    return best


async def figure_response(media: str, draw: Callable[[dict, str], bytes], text: str) -> Response:
    """Draw ``draw(response_dict, fmt)`` in a thread (matplotlib's object API is thread-safe)."""
    loop = asyncio.get_running_loop()
    data = await loop.run_in_executor(None, draw, json.loads(text), figures.MEDIA[media])
    return Response(content=data, media_type=media)


async def json_or_figure(request: Request, text: str, draw: Callable[[dict, str], bytes]) -> Response:
    media = wants_image(request)
    return json_response(text) if media is None else await figure_response(media, draw, text)
