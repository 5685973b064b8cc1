"""``/v1/jobs``: optimisations queued in the job store and run by its workers."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Header, Query, Response
from starlette.exceptions import HTTPException

from optim.problem import DesignProblem
from service.api.deps import Store
from service.api.errors import errors
from service.api.schemas import JobPage, JobView
from service.jobs.state import JobState
from service.jobs.store import MAX_PAGE, IdempotencyConflict, Job

router = APIRouter(prefix="/jobs", tags=["jobs"])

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


@router.post(
    "",
    operation_id="submit_job",
    status_code=202,
    responses={**LOCATION, **errors(409, 413, 422, 503)},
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
        raise HTTPException(409, str(exc)) from exc
    response.headers["Location"] = f"/v1/jobs/{job.id}"
    return JobView.of(job)


@router.get("/{job_id}", operation_id="get_job", responses=errors(404, 503))
def get_job(job_id: str, store: Store) -> JobView:
    """A job: state, progress (evaluations, best objective), result or error."""
    return _found(store.get(job_id), job_id)


@router.delete("/{job_id}", operation_id="cancel_job", responses=errors(404, 503))
def cancel_job(job_id: str, store: Store) -> JobView:
    """Cancel a queued or running job; a finished job is left as it is."""
    return _found(store.cancel(job_id), job_id)


@router.get("", operation_id="list_jobs", responses=errors(422, 503))
def list_jobs(
    store: Store,
    state: JobState | None = None,
    limit: Annotated[int, Query(ge=1, le=MAX_PAGE)] = 50,
    cursor: str | None = None,
) -> JobPage:
    """Jobs in submission order, optionally of one state, a page at a time."""
    jobs, nxt = store.list_jobs(state, limit, cursor)
    return JobPage(jobs=[JobView.of(j) for j in jobs], next_cursor=nxt)
