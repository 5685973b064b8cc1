"""``/v1/optimize``: a short, synchronous optimisation (longer ones are jobs)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.exceptions import RequestValidationError

from optim.problem import DesignProblem, DesignResult
from service.api.deps import Config, in_pool
from service.api.errors import errors

router = APIRouter(tags=["optimiser"])


def optimize(problem: DesignProblem) -> DesignResult:
    """`optim.optimize`, in the pool's process."""
    from optim import optimize

    return optimize(problem)


@router.post("/optimize", operation_id="optimize", responses=errors(413, 422, 503))
async def optimize_endpoint(request: Request, cfg: Config, body: DesignProblem) -> DesignResult:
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
    return await in_pool(request, optimize, body)
