"""The dvatune HTTP API (FastAPI). ``uvicorn service.app:app`` serves it.

Solver and optimiser work runs in a process pool, never on the event loop. Every error is an
RFC 9457 problem document (``application/problem+json``); a 422 lists every bad field.
"""

from __future__ import annotations

import asyncio
import gc
import logging
import re
import secrets
from collections.abc import AsyncIterator, Awaitable, Callable
from concurrent.futures import ProcessPoolExecutor
from contextlib import asynccontextmanager
from datetime import datetime
from typing import Annotated, Any, TypeVar

from fastapi import APIRouter, Depends, FastAPI, Header, Query, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from fastapi_offline import FastAPIOffline
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from optim import DesignProblem, DesignResult, optimize
from optim.errors import OptimError
from service.errors import FieldError
from service.settings import Settings
from service.store import (
    MAX_PAGE,
    IdempotencyConflict,
    InvalidQueryError,
    Job,
    JobState,
    JobStore,
)
from service.worker import Workers, settle
from solver import Scenario, SimulationResult, simulate
from solver.errors import SolverError
from solver.models import MAX_SAMPLES

PROBLEM = "application/problem+json"
log = logging.getLogger("dvatune.service")
T = TypeVar("T")


class Problem(BaseModel):
    """An RFC 9457 problem document."""

    type: str = Field("about:blank", description="URI identifying the problem type.")
    title: str
    status: int
    detail: str
    instance: str = Field(description="The request path.")
    errors: list[dict[str, Any]] | None = Field(
        None, description="For 422: every bad field as {loc, msg}."
    )


class Health(BaseModel):
    """Liveness."""

    status: str = "ok"


class JobProgress(BaseModel):
    """How far a job has come."""

    evaluations: int = Field(description="Design evaluations so far.")
    best: float | None = Field(description="Best objective found so far, its unit.")


class JobView(BaseModel):
    """A job as the API shows it."""

    id: str
    state: JobState
    progress: JobProgress
    result: DesignResult | None = Field(description="When succeeded.")
    error: str | None = Field(description="When failed.")
    created_at: datetime
    updated_at: datetime

    @staticmethod
    def of(job: Job) -> JobView:
        """The view of a store snapshot."""
        return JobView(
            id=job.id,
            state=job.state,
            progress=JobProgress(evaluations=job.evaluations, best=job.best),
            result=None if job.result is None else DesignResult.model_validate(job.result),
            error=job.error,
            created_at=job.created_at,
            updated_at=job.updated_at,
        )


class JobPage(BaseModel):
    """A page of jobs in submission order."""

    jobs: list[JobView]
    next_cursor: str | None = Field(description="Pass as `cursor` for the next page.")


def problem(
    request: Request, status: int, title: str, detail: str, errors: list[FieldError] | None = None
) -> JSONResponse:
    """A problem+json response."""
    body = Problem(
        title=title, status=status, detail=detail, instance=request.url.path, errors=errors
    )
    return JSONResponse(body.model_dump(exclude_none=True), status_code=status, media_type=PROBLEM)


#: What each error status means, as the OpenAPI document says it.
ERROR_TEXT = {
    401: "Missing or wrong bearer token (when the service has one).",
    404: "No job with this id.",
    409: "Idempotency key reused with another body.",
    413: "Request body too large.",
    422: "Invalid request: `errors` names every bad field as {loc, msg}.",
    500: "Unexpected server error (no internals disclosed).",
}


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The error responses a route can return: problem+json documents of `Problem`."""
    ref = {"$ref": f"#/components/schemas/{Problem.__name__}"}
    return {c: {"description": ERROR_TEXT[c], "content": {PROBLEM: {"schema": ref}}} for c in codes}


def document(app: FastAPI) -> dict[str, Any]:
    """The app's OpenAPI document as it should read: the `Problem` schema among the
    components, and no error response but those each route declares (FastAPI adds a 422 of
    its own shape to every route with parameters; ours are problem+json)."""
    if app.openapi_schema is not None:
        return app.openapi_schema
    spec = get_openapi(
        title=app.title,
        version=app.version,
        summary=app.summary,
        routes=app.routes,
    )
    auto = {"$ref": "#/components/schemas/HTTPValidationError"}
    for ops in spec["paths"].values():
        for op in ops.values():
            op["responses"] = {
                code: r
                for code, r in op["responses"].items()
                if r.get("content", {}).get("application/json", {}).get("schema") != auto
            }
    schemas = spec.setdefault("components", {}).setdefault("schemas", {})
    for unused in ("HTTPValidationError", "ValidationError"):
        schemas.pop(unused, None)
    schemas[Problem.__name__] = Problem.model_json_schema(
        ref_template="#/components/schemas/{model}"
    )
    app.openapi_schema = spec
    return spec


class BodyLimit:
    """ASGI middleware: reject request bodies above `limit` bytes with a 413 problem."""

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app, self.limit = app, limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.limit:
            await self._reject(scope, receive, send)
            return
        seen = 0

        async def counting() -> Message:
            nonlocal seen
            msg = await receive()
            seen += len(msg.get("body", b""))
            if seen > self.limit:
                raise _TooLarge
            return msg

        try:
            await self.app(scope, counting, send)
        except _TooLarge:
            await self._reject(scope, receive, send)

    async def _reject(self, scope: Scope, receive: Receive, send: Send) -> None:
        response = problem(
            Request(scope, receive),
            413,
            "Payload Too Large",
            f"request bodies are limited to {self.limit} bytes",
        )
        await response(scope, receive, send)


class _TooLarge(Exception):  # noqa: N818 (a signal inside the middleware)
    pass


def store_of(request: Request) -> JobStore:
    """The job store of the app serving `request`."""
    store: JobStore = request.app.state.store
    return store


Store = Annotated[JobStore, Depends(store_of)]


def _found(job: Job | None, job_id: str) -> JobView:
    """The view of `job`, or a 404 problem when there is none."""
    if job is None:
        raise StarletteHTTPException(404, f"no job {job_id!r}")
    return JobView.of(job)


def simulate_json(scenario: Scenario, samples: int, time_limit: float) -> bytes:
    """`solver.simulate` with its result as JSON, made in the pool's process.

    The result crosses back as bytes, not as a model to pickle and to serialise again in the
    event loop's process.
    """
    return simulate(scenario, samples=samples, time_limit=time_limit).model_dump_json().encode()


def unprocessable(request: Request, found: list[FieldError]) -> JSONResponse:
    """A 422 problem whose `errors` lists every bad field, its detail saying them in a line."""
    detail = "; ".join(".".join(map(str, e["loc"])) + ": " + e["msg"] for e in found)
    return problem(request, 422, "Unprocessable Content", detail, found)


def _field_error(err: Any, body: bytes) -> FieldError:
    """One of FastAPI's validation errors as ``{loc, msg}``; a body that is not JSON says
    where, by line and column, as a JSON parser does."""
    if err.get("type") == "json_invalid" and len(err["loc"]) == 2:
        pos = int(err["loc"][1])
        line = body.count(b"\n", 0, pos) + 1
        column = pos - (body.rfind(b"\n", 0, pos) + 1) + 1
        why = (err.get("ctx") or {}).get("error", "not valid JSON")
        return {"loc": ["body"], "msg": f"invalid JSON: {why}: line {line} column {column}"}
    return {"loc": list(err["loc"]), "msg": str(err["msg"]).removeprefix("Value error, ")}


#: The bearer token's scheme (RFC 6750; its name case-insensitive, RFC 7235), for every /v1
#: route when the service has a token.
BEARER = HTTPBearer(
    auto_error=False,
    description="`Authorization: Bearer <token>`, when the service sets DVATUNE_API_TOKEN.",
)
#: The 202 of a submitted job points to it.
LOCATION: dict[int | str, dict[str, Any]] = {
    202: {
        "description": "Queued (or the job of the same idempotency key and body).",
        "headers": {
            "Location": {
                "description": "The job's URL, `/v1/jobs/{id}`.",
                "schema": {"type": "string"},
            }
        },
    }
}


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the API with `settings` (default: from the environment)."""
    cfg = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        store = JobStore(cfg.database_url)
        store.recover(cfg.job_lease)  # jobs of dead workers run again, now and every sweep
        gc.collect()
        gc.freeze()  # see `settle`: no full collection walks the start-up objects again
        workers = Workers(cfg.database_url, cfg.job_workers, cfg.job_lease)
        workers.start()

        async def sweep() -> None:
            while True:
                await asyncio.sleep(cfg.job_lease / 2)
                try:
                    await asyncio.to_thread(store.recover, cfg.job_lease)
                except Exception:  # the store may be briefly away: sweep again next time
                    log.exception("recovering expired jobs failed")

        sweeper = asyncio.create_task(sweep())
        app.state.store = store
        try:
            with ProcessPoolExecutor(max_workers=cfg.workers, initializer=settle) as pool:
                app.state.pool = pool
                yield
        finally:
            sweeper.cancel()
            workers.shutdown()
            store.close()

    # Swagger UI and ReDoc from the installed package: /docs works offline
    app = FastAPIOffline(
        title="dvatune",
        version="1",
        summary="Tune vibration absorbers on beams crossed by moving loads.",
        lifespan=lifespan,
        favicon_url=None,
    )
    app.openapi = lambda: document(app)  # type: ignore[method-assign]
    app.add_middleware(BodyLimit, limit=cfg.max_body_bytes)

    async def authorised(
        credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(BEARER)],
    ) -> None:
        if cfg.api_token is None:
            return
        given = "" if credentials is None else credentials.credentials
        if not secrets.compare_digest(given.encode(), cfg.api_token.encode()):
            raise StarletteHTTPException(401, "a valid `Authorization: Bearer` token is needed")

    async def run(request: Request, fn: Callable[..., T], *args: Any) -> T:
        loop = asyncio.get_running_loop()
        fut: Awaitable[T] = loop.run_in_executor(request.app.state.pool, fn, *args)
        return await fut

    v1 = APIRouter(prefix="/v1", dependencies=[Depends(authorised)], responses=errors(401, 500))

    @app.get("/health", operation_id="health", tags=["service"])
    async def health() -> Health:
        """Liveness: answers at once, whatever the workers are doing."""
        return Health()

    @v1.post(
        "/simulate",
        operation_id="simulate",
        tags=["solver"],
        response_model=SimulationResult,
        responses=errors(413, 422),
    )
    async def simulate_endpoint(
        request: Request,
        scenario: Scenario,
        samples: Annotated[
            int, Query(ge=0, le=MAX_SAMPLES, description="Evenly spaced series samples.")
        ] = 0,
    ) -> Response:
        """Simulate a scenario: peaks (value, time) of every quantity, histories if asked."""
        body = await run(request, simulate_json, scenario, samples, cfg.max_simulate_time)
        return Response(body, media_type="application/json")

    @v1.post("/optimize", operation_id="optimize", tags=["optimiser"], responses=errors(413, 422))
    async def optimize_endpoint(request: Request, body: DesignProblem) -> DesignResult:
        """Tune the absorber synchronously; `time_limit` (s) is capped, longer runs are jobs."""
        if body.time_limit > cfg.max_sync_time_limit:
            raise RequestValidationError(
                [
                    {
                        "loc": ("body", "time_limit"),
                        "msg": f"at most {cfg.max_sync_time_limit} s on /v1/optimize; "
                        "submit longer optimisations to POST /v1/jobs",
                        "type": "value_error",
                    }
                ]
            )
        return await run(request, optimize, body)

    @v1.post(
        "/jobs",
        operation_id="submit_job",
        tags=["jobs"],
        status_code=202,
        responses={**LOCATION, **errors(409, 413, 422)},
    )
    def submit_job(
        body: DesignProblem,
        store: Store,
        response: Response,
        idempotency_key: Annotated[
            str | None,
            Header(max_length=200, description="Same key and body: the same job is returned."),
        ] = None,
    ) -> JobView:
        """Queue an optimisation; `Location` points to the job."""
        try:
            job = store.submit(body.model_dump(mode="json"), idempotency_key)
        except IdempotencyConflict as exc:
            raise StarletteHTTPException(409, str(exc)) from exc
        response.headers["Location"] = f"/v1/jobs/{job.id}"
        return JobView.of(job)

    @v1.get("/jobs/{job_id}", operation_id="get_job", tags=["jobs"], responses=errors(404))
    def get_job(job_id: str, store: Store) -> JobView:
        """A job: state, progress (evaluations, best objective), result or error."""
        return _found(store.get(job_id), job_id)

    @v1.delete("/jobs/{job_id}", operation_id="cancel_job", tags=["jobs"], responses=errors(404))
    def cancel_job(job_id: str, store: Store) -> JobView:
        """Cancel a queued or running job; a finished job is left as it is."""
        return _found(store.cancel(job_id), job_id)

    @v1.get("/jobs", operation_id="list_jobs", tags=["jobs"], responses=errors(422))
    def list_jobs(
        store: Store,
        state: JobState | None = None,
        limit: Annotated[int, Query(ge=1, le=MAX_PAGE)] = 50,
        cursor: str | None = None,
    ) -> JobPage:
        """Jobs in submission order, optionally of one state, a page at a time."""
        jobs, nxt = store.list_jobs(state, limit, cursor)
        return JobPage(jobs=[JobView.of(j) for j in jobs], next_cursor=nxt)

    app.include_router(v1)

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        body = await request.body()
        found = [_field_error(e, body) for e in exc.errors()]
        return unprocessable(request, found)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code == 400:  # FastAPI: a body it cannot even decode (not UTF-8)
            msg = "the request body is not JSON text in UTF-8"
            return problem(
                request,
                422,
                "Unprocessable Content",
                f"body: {msg}",
                [{"loc": ["body"], "msg": msg}],
            )
        title = {
            401: "Unauthorized",
            404: "Not Found",
            405: "Method Not Allowed",
            409: "Conflict",
        }.get(exc.status_code, "Error")
        response = problem(request, exc.status_code, title, str(exc.detail))
        response.headers.update(exc.headers or {})  # 405: Allow
        if exc.status_code == 401:
            response.headers["WWW-Authenticate"] = "Bearer"
        return response

    async def refused(request: Request, exc: Exception) -> JSONResponse:
        # the solver, the optimisers and the store refuse input with their own errors, whose
        # message starts with the argument it names, in backticks; any other exception is
        # a fault of ours (`unexpected`)
        msg = str(exc)
        named = re.match(r"`(\w+)`", msg)
        if named is None:
            loc: list[str | int] = ["body"]
        else:
            where = "query" if named.group(1) in request.query_params else "body"
            loc = [where, named.group(1)]
        return unprocessable(request, [{"loc": loc, "msg": msg}])

    for refusal in (SolverError, OptimError, InvalidQueryError):
        app.add_exception_handler(refusal, refused)

    @app.exception_handler(Exception)
    async def unexpected(request: Request, exc: Exception) -> JSONResponse:
        log.error(
            "%s %s failed", request.method, request.url.path, exc_info=exc
        )  # the server's log has the trace; the client, no internals
        return problem(request, 500, "Internal Server Error", "an unexpected error occurred")

    return app


app = create_app()
