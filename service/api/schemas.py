"""The HTTP API's own schemas (the solver's and optimisers' models are the rest): what the
Python client imports, without the app, the solver's kernels or the job store."""

from __future__ import annotations

from datetime import datetime
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel, Field

from optim.problem import DesignResult
from service.jobs.state import JobState

if TYPE_CHECKING:
    from service.jobs.store import Job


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
    """Liveness (`/livez`), or readiness (`/health`): ``ok``, or ``unavailable`` and why."""

    status: str = "ok"
    checks: dict[str, str] | None = Field(
        None, description="Readiness: per part (store, solver_pool, job_workers) ok or why not."
    )


class JobProgress(BaseModel):
    """How far a job has come."""

    evaluations: int = Field(description="Design evaluations so far.")
    best: float | None = Field(description="Best objective found so far, its unit.")


class JobView(BaseModel):
    """A job as the API shows it."""

    id: str
    state: JobState
    progress: JobProgress
    result: DesignResult | None = Field(
        description="When succeeded, or cancelled while running: the best design found."
    )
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
