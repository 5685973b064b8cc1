"""Every error as an RFC 9457 problem document (``application/problem+json``).

`install` sets the app's handlers: a request that fails validation is a 422 listing every
bad field; the solver's, the optimisers' and the store's own refusals are 422s naming the
field their message starts with; HTTP errors keep their status (405 with `Allow`, 401 with
`WWW-Authenticate`); anything else is a 500 whose trace goes to the log, not to the client.
"""

from __future__ import annotations

import logging
import re
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException

from optim.errors import OptimError
from service import fields
from service.api.schemas import Problem
from service.fields import FieldError
from service.jobs.store import InvalidQueryError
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
    500: "Unexpected server error (no internals disclosed).",
}
TITLES = {
    401: "Unauthorized",
    404: "Not Found",
    405: "Method Not Allowed",
    409: "Conflict",
    413: "Payload Too Large",
    422: "Unprocessable Content",
    500: "Internal Server Error",
}
#: The errors a client's input causes, their message starting with the field, in backticks.
REFUSALS = (SolverError, OptimError, InvalidQueryError)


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
    if exc.status_code == 400:  # FastAPI: a body it cannot even decode (not UTF-8)
        msg = "the request body is not JSON text in UTF-8"
        return unprocessable(request, [{"loc": ["body"], "msg": msg}])
    response = problem(request, exc.status_code, str(exc.detail))
    response.headers.update(exc.headers or {})  # 405: Allow
    if exc.status_code == 401:
        response.headers["WWW-Authenticate"] = "Bearer"
    return response


async def _refused(request: Request, exc: Exception) -> JSONResponse:
    msg = str(exc)
    named = re.match(r"`(\w+)`", msg)
    if named is None:
        loc: list[str | int] = ["body"]
    else:
        where = "query" if named.group(1) in request.query_params else "body"
        loc = [where, named.group(1)]
    return unprocessable(request, [{"loc": loc, "msg": msg}])


async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
    # the server's log has the trace; the client, no internals
    log.error("%s %s failed", request.method, request.url.path, exc_info=exc)
    return problem(request, 500, "an unexpected error occurred")


def install(app: FastAPI) -> None:
    """Set the app's exception handlers (see the module)."""
    app.add_exception_handler(RequestValidationError, _invalid)
    app.add_exception_handler(HTTPException, _http)
    for refusal in REFUSALS:
        app.add_exception_handler(refusal, _refused)
    app.add_exception_handler(Exception, _unexpected)
