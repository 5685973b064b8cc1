"""Every error as an RFC 9457 problem document (``application/problem+json``).

`install` sets the app's handlers: a request that fails validation is a 422 listing every
bad field; the solver's, the optimisers' and the store's own refusals are 422s naming the
field their message starts with; HTTP errors keep their status (405 with `Allow`, 401 with
`WWW-Authenticate`, 503 with `Retry-After`); a job store that does not answer is a 503 with
`Retry-After`; anything else is a 500 (with ``Connection: close``) whose trace goes to the
log, not to the client.
"""

from __future__ import annotations

import json
import logging
import re
from typing import Any

import sqlalchemy as sa
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException

from optim.errors import OptimError
from service import fields
from service.api.schemas import Problem
from service.fields import FieldError
from service.jobs.store import InvalidQueryError, StoreStalledError
from solver.errors import SolverError

PROBLEM = "application/problem+json"
log = logging.getLogger("dvatune.service")

#: What each error status means, as the OpenAPI document says it.
ERROR_TEXT = {
    401: "Missing or wrong bearer token (when the service has one).",
    404: "No job with this id.",
    409: "Idempotency key reused with another body.",
    413: "Request body too large.",
    422: "Invalid request: `errors` names every bad field as {loc, msg}.",
    429: "The tenant has as many jobs queued or running as it may: retry after `Retry-After` s.",
    500: "Unexpected server error (no internals disclosed).",
    503: "Busy or briefly unable (a full or restarting solver pool): retry after `Retry-After` s.",
    504: "The computation did not end within its time limit plus the grace, and was stopped.",
}
TITLES = {
    401: "Unauthorized",
    404: "Not Found",
    405: "Method Not Allowed",
    409: "Conflict",
    413: "Payload Too Large",
    422: "Unprocessable Content",
    429: "Too Many Requests",
    500: "Internal Server Error",
    503: "Service Unavailable",
    504: "Gateway Timeout",
}
#: The errors a client's input causes, their message starting with the field, in backticks.
REFUSALS = (SolverError, OptimError, InvalidQueryError)
#: The store's errors that mean it is away (unreachable, timed out, no free connection): 503.
STORE_DOWN = (
    sa.exc.OperationalError,
    sa.exc.InterfaceError,
    sa.exc.TimeoutError,
    StoreStalledError,
)
#: Seconds a client is told to wait when the store is away (``Retry-After``).
STORE_RETRY_AFTER = 5


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The error responses a route can return: problem+json documents of `Problem`."""
    ref = {"$ref": f"#/components/schemas/{Problem.__name__}"}
    return {c: {"description": ERROR_TEXT[c], "content": {PROBLEM: {"schema": ref}}} for c in codes}


def problem(
    request: Request, status: int, detail: str, errors: list[FieldError] | None = None
) -> JSONResponse:
    """A problem+json response."""
    body = Problem(
        title=TITLES.get(status, "Error"),
        status=status,
        detail=detail,
        instance=request.url.path,
        errors=errors,
    )
    return JSONResponse(body.model_dump(exclude_none=True), status_code=status, media_type=PROBLEM)


def unprocessable(request: Request, found: list[FieldError]) -> JSONResponse:
    """A 422 problem whose `errors` lists every bad field, its detail saying them in a line."""
    detail = "; ".join(".".join(map(str, e["loc"])) + ": " + e["msg"] for e in found)
    return problem(request, 422, detail, found)


def field_error(err: Any, body: bytes) -> FieldError:
    """One of FastAPI's validation errors as ``{loc, msg}``; a body that is not JSON says
    where, by line and column, as a JSON parser does."""
    if err.get("type") == "json_invalid" and len(err["loc"]) == 2:
        pos = int(err["loc"][1])
        line = body.count(b"\n", 0, pos) + 1
        column = pos - (body.rfind(b"\n", 0, pos) + 1) + 1
        why = (err.get("ctx") or {}).get("error", "not valid JSON")
        return {"loc": ["body"], "msg": f"invalid JSON: {why}: line {line} column {column}"}
    return fields.field_error(err)


async def _invalid(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    body = await request.body()
    return unprocessable(request, [field_error(e, body) for e in exc.errors()])


async def _http(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, HTTPException)
    if exc.status_code == 400:  # FastAPI: a body it cannot even parse
        msg = _unparsable(await request.body())
        return unprocessable(request, [{"loc": ["body"], "msg": msg}])
    response = problem(request, exc.status_code, str(exc.detail))
    response.headers.update(exc.headers or {})  # 405: Allow
    if exc.status_code == 401:
        response.headers["WWW-Authenticate"] = "Bearer"
    return response


def _unparsable(body: bytes) -> str:
    """Why a body FastAPI could not parse is not JSON it can take."""
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError:
        return "the request body is not JSON text in UTF-8"
    try:
        json.loads(text)
    except RecursionError:
        return "the request body nests arrays or objects too deeply"
    except ValueError as exc:
        if "digits" in str(exc):
            return f"the request body holds an integer with too many digits ({exc})"
        return f"invalid JSON: {exc}"
    return "the request body could not be read as JSON"


async def _refused(request: Request, exc: Exception) -> JSONResponse:
    msg = str(exc)
    named = re.match(r"`(\w+)`", msg)
    if named is None:
        loc: list[str | int] = ["body"]
    else:
        where = "query" if named.group(1) in request.query_params else "body"
        loc = [where, named.group(1)]
    return unprocessable(request, [{"loc": loc, "msg": msg}])


async def _store_down(request: Request, exc: Exception) -> JSONResponse:
    log.warning("%s %s: the job store did not answer: %s", request.method, request.url.path, exc)
    response = problem(request, 503, "the job store is not answering; try again shortly")
    response.headers["Retry-After"] = str(STORE_RETRY_AFTER)
    return response


async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
    # the server's log has the trace; the client, no internals
    log.error("%s %s failed", request.method, request.url.path, exc_info=exc)
    response = problem(request, 500, "an unexpected error occurred")
    response.headers["Connection"] = "close"  # whatever broke, the next request starts afresh
    return response


def install(app: FastAPI) -> None:
    """Set the app's exception handlers (see the module)."""
    app.add_exception_handler(RequestValidationError, _invalid)
    app.add_exception_handler(HTTPException, _http)
    for refusal in REFUSALS:
        app.add_exception_handler(refusal, _refused)
    for down in STORE_DOWN:
        app.add_exception_handler(down, _store_down)
    app.add_exception_handler(Exception, _unexpected)
