"""``/v1/jobs``: optimisations queued in the job store and run by its workers."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Header, Query, Request, Response
from fastapi.exceptions import RequestValidationError
from starlette.exceptions import HTTPException

from optim.problem import DesignProblem
from service.api.deps import Caller, Store, in_store
from service.api.errors import errors
from service.api.schemas import JobPage, JobView
from service.api.tenants import Tenant
from service.jobs.state import JobState
from service.jobs.store import MAX_PAGE, IdempotencyConflict, Job, QuotaExceeded

router = APIRouter(prefix="/jobs", tags=["jobs"])

#: Seconds a tenant whose queue is full is told to wait (``Retry-After``).
QUEUE_RETRY_AFTER = 30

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


def _found(job: Job | None, job_id: str) -> JobView:
    """The view of `job`, or a 404 problem when there is none."""
    if job is None:
        raise HTTPException(404, f"no job {job_id!r}")
    return JobView.of(job)


def _within_limits(body: DesignProblem, tenant: Tenant) -> None:
    """A 422 naming each budget of `body` over `tenant`'s limit."""
    over = []
    if tenant.max_job_time_limit is not None and body.time_limit > tenant.max_job_time_limit:
        over.append(
            ("time_limit", f"at most {tenant.max_job_time_limit:g} s", "max_job_time_limit")
        )
    cap = tenant.max_job_evaluations
    if cap is not None and body.max_evaluations is not None and body.max_evaluations > cap:
        over.append(("max_evaluations", f"at most {cap}", "max_job_evaluations"))
    if over:
        raise RequestValidationError(
            [
                {
                    "loc": ("body", field),
                    "msg": f"{limit} for tenant {tenant.name!r} (its `{name}`)",
                    "type": "value_error",
                }
                for field, limit, name in over
            ]
        )


@router.post(
    "",
    operation_id="submit_job",
    status_code=202,
    responses={**LOCATION, **errors(409, 413, 422, 429, 503)},
)
async def submit_job(
    request: Request,
    body: DesignProblem,
    store: Store,
    tenant: Caller,
    response: Response,
    idempotency_key: Annotated[
        str | None,
        Header(max_length=200, description="Same key and body: the same job is returned."),
    ] = None,
) -> JobView:
    """Queue an optimisation; `Location` points to the job. The tenant's limits apply: a
    `time_limit` or `max_evaluations` over them is a 422, a full queue a 429."""
    _within_limits(body, tenant)
    try:
        job = await in_store(
            request,
            store.submit,
            body.model_dump(mode="json"),
            idempotency_key,
            tenant=tenant.name,
            max_unfinished=tenant.max_queued_jobs,
        )
    except IdempotencyConflict as exc:
        raise HTTPException(409, str(exc)) from exc
    except QuotaExceeded as exc:
        raise HTTPException(429, str(exc), headers={"Retry-After": str(QUEUE_RETRY_AFTER)}) from exc
    response.headers["Location"] = f"/v1/jobs/{job.id}"
    return JobView.of(job)


@router.get("/{job_id}", operation_id="get_job", responses=errors(404, 503))
async def get_job(request: Request, job_id: str, store: Store, tenant: Caller) -> JobView:
    """A job of the caller's tenant: state, progress (evaluations, best objective), result
    or error."""
    return _found(await in_store(request, store.get, job_id, tenant=tenant.name), job_id)


@router.delete("/{job_id}", operation_id="cancel_job", responses=errors(404, 503))
async def cancel_job(request: Request, job_id: str, store: Store, tenant: Caller) -> JobView:
    """Cancel a queued or running job of the caller's tenant; a finished job is left as it
    is."""
    return _found(await in_store(request, store.cancel, job_id, tenant=tenant.name), job_id)


@router.get("", operation_id="list_jobs", responses=errors(422, 503))
async def list_jobs(
    request: Request,
    store: Store,
    tenant: Caller,
    state: JobState | None = None,
    limit: Annotated[int, Query(ge=1, le=MAX_PAGE)] = 50,
    cursor: str | None = None,
) -> JobPage:
    """The caller's tenant's jobs in submission order, optionally of one state, a page at a
    time."""

    def page() -> JobPage:  # the views too off the event loop: up to MAX_PAGE results
        jobs, nxt = store.list_jobs(state, limit, cursor, tenant=tenant.name)
        return JobPage(jobs=[JobView.of(j) for j in jobs], next_cursor=nxt)

    return await in_store(request, page)
