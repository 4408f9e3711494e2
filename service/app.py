"""The HTTP API (FastAPI), version 1.

``create_app(settings)`` builds the app: health routes, one router per resource under ``/v1``,
RFC 9457 problem+json for every error (mapped from the solver's exception tree in one place:
:data:`PROBLEMS`), a body-size cap, optional bearer-token authentication, Prometheus metrics,
JSON logs with a request id, and a pool of solver worker processes with per-request budgets.
"""

from __future__ import annotations

import asyncio
import json
import logging
import secrets
import sys
import time
import uuid
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, FastAPI, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from prometheus_client import CONTENT_TYPE_LATEST, CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from pydantic import BaseModel
from starlette.exceptions import HTTPException as StarletteHTTPException

from . import figures, operations
from . import schemas as S
from .pool import PoolSaturated, PoolTimeout, WorkerDied, WorkerPool
from .settings import Settings

PROBLEM_BASE = "https://ftplan.dev/problems/"
PROBLEM_JSON = "application/problem+json"

#: solver error code -> (HTTP status, title)
PROBLEMS: dict[str, tuple[int, str]] = {
    "invalid-input": (422, "Invalid input"),
    "invalid-robot": (422, "Invalid robot"),
    "unreachable-target": (422, "Unreachable target"),
    "not-guaranteed": (409, "Plan not guaranteed"),
    "solver-failed": (422, "Solver failed"),
    "time-budget-exceeded": (504, "Time budget exceeded"),
    "internal": (500, "Internal error"),
}

log = logging.getLogger("ftplan")

TimeLimit = Annotated[float | None, Query(gt=0, le=3600, description="time budget for this request, seconds")]
View = Annotated[Literal["workspace", "joint_space"], Query(description="figure drawn for Accept: image/svg+xml or image/png")]
IMAGE_CONTENT: dict[str, Any] = {
    "description": "JSON, or the figure when the request's Accept header asks for image/svg+xml or image/png",
    "content": {"image/svg+xml": {"schema": {"type": "string"}}, "image/png": {"schema": {"type": "string", "format": "binary"}}},
}


class Problem(BaseModel):
    """RFC 9457 problem details."""

    type: str
    title: str
    status: int
    detail: str
    instance: str | None = None
    request_id: str | None = None
    errors: list[dict[str, Any]] | None = None
    data: dict[str, Any] | None = None


class ApiError(Exception):
    def __init__(self, status: int, code: str, title: str, detail: str, headers: dict | None = None, **extra: Any):
        self.status, self.code, self.title, self.detail = status, code, title, detail
        self.headers = headers or {}
        self.extra = extra


def problem_response(request: Request, status: int, code: str, title: str, detail: str, headers: dict | None = None, **extra):
    body = {
        "type": PROBLEM_BASE + code,
        "title": title,
        "status": status,
        "detail": detail,
        "instance": request.url.path,
        "request_id": getattr(request.state, "request_id", None),
    }
    body.update({k: v for k, v in extra.items() if v is not None})
    return JSONResponse(body, status_code=status, media_type=PROBLEM_JSON, headers=headers)


ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    code: {"model": Problem, "content": {PROBLEM_JSON: {}}, "description": desc}
    for code, desc in {
        400: "The body could not be parsed",
        401: "Missing or invalid bearer token",
        409: "The plan is not guaranteed (no recovery exists to ask for)",
        413: "Request body too large",
        422: "Invalid request, robot or target",
        503: "Server saturated: retry later",
        504: "Time budget exceeded",
    }.items()
}


class _JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        out = {"time": round(record.created, 3), "level": record.levelname, "message": record.getMessage()}
        out.update(getattr(record, "fields", {}))
        return json.dumps(out)


def _setup_logging(level: str) -> None:
    if not any(isinstance(h.formatter, _JsonFormatter) for h in log.handlers):
        h = logging.StreamHandler(sys.stderr)
        h.setFormatter(_JsonFormatter())
        log.addHandler(h)
        log.propagate = False
    log.setLevel(level.upper())


def create_app(settings: Settings | None = None, pool: WorkerPool | None = None) -> FastAPI:
    """The ftplan API.  ``pool`` may be given (tests); otherwise one is started with the app."""
    settings = settings or Settings()
    _setup_logging(settings.log_level)
    own_pool = pool is None
    pool = pool or WorkerPool(settings.workers, settings.max_queue, warm=settings.warm_workers)
    registry = CollectorRegistry()
    m_requests = Counter("ftplan_requests_total", "HTTP requests", ["route", "status"], registry=registry)
    m_latency = Histogram("ftplan_request_seconds", "HTTP request latency", ["route"], registry=registry)
    m_busy = Gauge("ftplan_workers_busy", "solver workers busy", registry=registry)
    m_replaced = Gauge("ftplan_workers_replaced", "solver workers replaced after a timeout or crash", registry=registry)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if own_pool or pool._idle is None:
            await pool.start()
        yield
        if own_pool:
            await pool.stop()

    app = FastAPI(
        title="ftplan",
        version="1.0.0",
        description=(
            "Failure-tolerant motion planning for kinematically redundant arms: joint constraints for "
            "critical tasks (000) and guaranteed failure-tolerant paths among obstacles (002). "
            "Angles are radians; errors are RFC 9457 application/problem+json."
        ),
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.pool = pool

    # ------------------------------------------------------------------ middleware
    @app.middleware("http")
    async def guard(request: Request, call_next):
        rid = request.headers.get("x-request-id") or uuid.uuid4().hex
        request.state.request_id = rid
        t0 = time.perf_counter()
        length = request.headers.get("content-length")
        if length is not None:
            try:
                too_big = int(length) > settings.max_body_bytes
            except ValueError:
                return problem_response(request, 400, "bad-request", "Bad request", "invalid Content-Length header")
            if too_big:
                resp = problem_response(
                    request, 413, "body-too-large", "Request body too large",
                    f"the body has {length} bytes; the limit is {settings.max_body_bytes}",
                )
                resp.headers["x-request-id"] = rid
                return resp
        response = await call_next(request)
        route = request.scope.get("route")
        name = getattr(route, "path", "unmatched")
        dt = time.perf_counter() - t0
        m_requests.labels(name, str(response.status_code)).inc()
        m_latency.labels(name).observe(dt)
        response.headers["x-request-id"] = rid
        log.info(
            "request",
            extra={"fields": {"request_id": rid, "method": request.method, "path": request.url.path,
                              "status": response.status_code, "ms": round(dt * 1e3, 2)}},
        )
        return response

    # ------------------------------------------------------------------ errors, one place
    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError):
        return problem_response(request, exc.status, exc.code, exc.title, exc.detail, exc.headers, **exc.extra)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        errors = [
            {"loc": [str(p) for p in e.get("loc", ())], "msg": str(e.get("msg")), "type": str(e.get("type"))}
            for e in exc.errors()[:20]
        ]
        first = errors[0] if errors else {"loc": [], "msg": "invalid request"}
        detail = f"{'.'.join(first['loc'])}: {first['msg']}"
        return problem_response(request, 422, "invalid-request", "Invalid request", detail, errors=errors)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        return problem_response(
            request, exc.status_code, f"http-{exc.status_code}", str(exc.detail), str(exc.detail), getattr(exc, "headers", None)
        )

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception):
        log.error("unhandled", extra={"fields": {"error": repr(exc)}})
        return problem_response(request, 500, "internal", "Internal error", f"{type(exc).__name__}")

    # ------------------------------------------------------------------ auth
    async def require_key(request: Request) -> None:
        keys = settings.keys
        if not keys:
            return
        auth = request.headers.get("authorization", "")
        scheme, _, token = auth.partition(" ")
        if scheme.lower() != "bearer" or not any(secrets.compare_digest(token.strip(), k) for k in keys):
            raise ApiError(401, "unauthorized", "Unauthorized", "a valid bearer token is required", {"WWW-Authenticate": "Bearer"})

    # ------------------------------------------------------------------ solver calls
    async def solve(operation: str, req: BaseModel, time_limit_s: float | None) -> str:
        budget = _budget(req, time_limit_s)
        try:
            reply = await pool.run(operation, req.model_dump_json(), budget)
        except PoolSaturated:
            raise ApiError(503, "saturated", "Server saturated", "every solver worker is busy; retry later",
                           {"Retry-After": "1"}) from None
        except PoolTimeout:
            raise ApiError(504, "time-budget-exceeded", "Time budget exceeded",
                           f"the request ran past its time budget of {budget:g} s; its worker was replaced") from None
        except WorkerDied:
            raise ApiError(500, "worker-died", "Worker died", "the solver process died while handling the request; "
                           "it was replaced") from None
        finally:
            m_busy.set(pool.busy)
            m_replaced.set(pool.replaced)
        if reply[0] == "ok":
            return reply[1]
        _, code, message, data = reply
        status, title = PROBLEMS.get(code, (500, "Internal error"))
        if code == "internal":
            log.error("solver bug", extra={"fields": {"error": message}})
            message = "the solver failed unexpectedly; the error was logged"
            data = None
        raise ApiError(status, code, title, message, data=data or None)

    def _budget(req: BaseModel, time_limit_s: float | None) -> float:
        opts = getattr(req, "options", None)
        if time_limit_s is None and opts is not None and "time_limit_s" in opts.model_fields_set:
            time_limit_s = opts.time_limit_s
        budget = settings.default_time_limit_s if time_limit_s is None else time_limit_s
        if budget > settings.max_time_limit_s:
            raise ApiError(422, "invalid-input", "Invalid input",
                           f"time_limit_s = {budget:g} exceeds the server maximum of {settings.max_time_limit_s:g} s")
        return budget

    def json_response(text: str) -> Response:
        return Response(content=text, media_type="application/json")

    def wants_image(request: Request) -> str | None:
        """The image media type the client prefers over JSON, if any (Accept negotiation)."""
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

    async def maybe_figure(request: Request, text: str, render) -> Response:
        media = wants_image(request)
        if media is None:
            return json_response(text)
        loop = asyncio.get_running_loop()
        try:
            data = await loop.run_in_executor(None, render, json.loads(text), figures.MEDIA[media])
        except figures.FigureUnavailable as exc:
            raise ApiError(422, "invalid-input", "Invalid input", f"no figure for this request: {exc}") from None
        return Response(content=data, media_type=media)

    # ------------------------------------------------------------------ routes
    health = APIRouter(tags=["health"])

    @health.get("/livez", operation_id="livez", summary="The process is up")
    async def livez() -> dict:
        return {"status": "ok"}

    @health.get("/readyz", operation_id="readyz", summary="CasADi functions built and workers alive",
                responses={503: ERROR_RESPONSES[503]})
    async def readyz(request: Request):
        if not pool.alive:
            return problem_response(request, 503, "not-ready", "Not ready", "the solver workers are not ready",
                                    {"Retry-After": "1"})
        return {"status": "ready", "workers": pool.size}

    @health.get("/metrics", include_in_schema=False)
    async def metrics() -> Response:
        m_busy.set(pool.busy)
        m_replaced.set(pool.replaced)
        return Response(generate_latest(registry), media_type=CONTENT_TYPE_LATEST)

    v1 = APIRouter(prefix="/v1", dependencies=[Depends(require_key)],
                   responses={k: ERROR_RESPONSES[k] for k in (400, 401, 413)})

    robots = APIRouter(tags=["robots"])

    @robots.get("/robots", operation_id="list_robots", response_model=S.RobotsResponse, summary="The robot presets")
    async def list_robots() -> S.RobotsResponse:
        return operations.robots()

    analysis = APIRouter(tags=["analysis"], responses={k: ERROR_RESPONSES[k] for k in (422, 503, 504)})

    @analysis.post("/failure-tolerance", operation_id="compute_failure_tolerance", response_model=S.FailureToleranceResponse,
                   summary="k_fm and the per-joint values (000, eq. 5)")
    async def failure_tolerance(req: S.FailureToleranceRequest, time_limit_s: TimeLimit = None):
        return json_response(await solve("failure-tolerance", req, time_limit_s))

    @analysis.post("/self-motion", operation_id="compute_self_motion", response_model=S.SelfMotionResponse,
                   summary="Self-motion manifold components and their bounding boxes",
                   responses={200: IMAGE_CONTENT})
    async def self_motion(req: S.SelfMotionRequest, request: Request, time_limit_s: TimeLimit = None):
        text = await solve("self-motion", req, time_limit_s)
        return await maybe_figure(request, text, figures.self_motion)

    @analysis.post("/workspace-map", operation_id="compute_workspace_map", response_model=S.WorkspaceMapResponse,
                   summary="Best k_fm and bounding-box size over a grid of task positions",
                   responses={200: IMAGE_CONTENT})
    async def workspace_map(req: S.WorkspaceMapRequest, request: Request, time_limit_s: TimeLimit = None):
        text = await solve("workspace-map", req, time_limit_s)
        return await maybe_figure(request, text, figures.workspace_map)

    @analysis.post("/joint-constraints", operation_id="compute_joint_constraints", response_model=S.JointConstraintsResponse,
                   summary="Joint constraints for critical task points (000, Sec. III)")
    async def joint_constraints(req: S.JointConstraintsRequest, time_limit_s: TimeLimit = None):
        return json_response(await solve("joint-constraints", req, time_limit_s))

    plans = APIRouter(tags=["plans"], responses={k: ERROR_RESPONSES[k] for k in (422, 503, 504)})

    @plans.post("/plans", operation_id="create_plan", response_model=S.PlanResponse,
                summary="A guaranteed failure-tolerant path, or why there is none (002)",
                responses={200: IMAGE_CONTENT})
    async def create_plan(req: S.PlanRequest, request: Request, time_limit_s: TimeLimit = None, view: View = "workspace"):
        if wants_image(request) and view == "joint_space" and not req.options.include_surface:
            req = req.model_copy(update={"options": req.options.model_copy(update={"include_surface": True})})
        text = await solve("plan", req, time_limit_s)

        def render(resp: dict, fmt: str) -> bytes:
            if view == "joint_space":
                return figures.plan_joint_space(resp, None, fmt)
            robot = operations.build_robot(req.robot)
            if robot.kind != "planar":
                raise figures.FigureUnavailable("the workspace view is drawn for planar arms; use view=joint_space")
            return figures.plan_workspace(robot.link_lengths, [o.model_dump() for o in req.obstacles], req.start, req.goal, resp, fmt)

        return await maybe_figure(request, text, render)

    @plans.post("/plans/recovery", operation_id="create_recovery", response_model=S.RecoveryResponse,
                summary="The recovery path after a locked-joint failure on the nominal path",
                responses={409: ERROR_RESPONSES[409]})
    async def create_recovery(req: S.RecoveryRequest, time_limit_s: TimeLimit = None):
        return json_response(await solve("recovery", req, time_limit_s))

    if "trajectory" in operations.OPERATIONS:
        trajectories = APIRouter(tags=["trajectories"], responses={k: ERROR_RESPONSES[k] for k in (422, 503, 504)})

        @trajectories.post("/trajectories", operation_id="create_trajectory", response_model=S.TrajectoryResponse,
                           summary="Null-space QP trajectory inside the joint constraints, with optional failure")
        async def create_trajectory(req: S.TrajectoryRequest, time_limit_s: TimeLimit = None):
            return json_response(await solve("trajectory", req, time_limit_s))

        v1.include_router(trajectories)

    static = Path(__file__).resolve().parent / "static"
    app.mount("/static", StaticFiles(directory=static), name="static")

    @app.get("/", include_in_schema=False)
    async def viewer() -> FileResponse:
        return FileResponse(static / "index.html", media_type="text/html")

    v1.include_router(robots)
    v1.include_router(analysis)
    v1.include_router(plans)
    app.include_router(health)
    app.include_router(v1)
    return app


def openapi_spec() -> dict:
    """The OpenAPI document of the app (no workers started)."""
    app = create_app(Settings(warm_workers=False), pool=WorkerPool(1, warm=False))
    return app.openapi()
