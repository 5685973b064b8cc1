"""``/v1/optimize``: a short, synchronous optimisation (longer ones are jobs)."""

from __future__ import annotations

import time

from fastapi import APIRouter, Request
from fastapi.exceptions import RequestValidationError

from optim.problem import DesignProblem, DesignResult
from service.api.deps import Config, in_pool
from service.api.errors import errors
from service.api.pool import leave_if_asked

router = APIRouter(tags=["optimiser"])

#: The least `time_limit` (s) a call that waited for a solver process keeps.
MIN_TIME_LIMIT = 0.05


def optimize(problem: DesignProblem, ends: float) -> DesignResult:
    """`optim.optimize`, in the pool's process, its `time_limit` cut to end by `ends` (s of
    ``time.time``: the request's arrival plus its own `time_limit`), whatever it waited;
    stopped at its next evaluation when the pool asks (`service.api.pool.stoppable`)."""
    from optim import optimize

    left = max(ends - time.time(), MIN_TIME_LIMIT)
    if left < problem.time_limit:
        problem = problem.model_copy(update={"time_limit": left})
    return optimize(problem, progress=leave_if_asked)


@router.post("/optimize", operation_id="optimize", responses=errors(413, 422, 503, 504))
async def optimize_endpoint(request: Request, cfg: Config, body: DesignProblem) -> DesignResult:
    """Tune the absorber synchronously; `time_limit` (s) is capped, longer runs are jobs.

    The answer comes within `time_limit` plus the service's `sync_grace` (its wait for a
    solver process included), or the call is stopped with a 504."""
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
    ends = time.time() + body.time_limit
    return await in_pool(request, body.time_limit + cfg.sync_grace, optimize, body, ends)
