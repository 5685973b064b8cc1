"""``/v1/simulate``: the solver's front door over HTTP."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request, Response
from fastapi.exceptions import RequestValidationError

from service.api.deps import Config, in_pool
from service.api.errors import errors
from solver.models import MAX_SAMPLES, QUANTITIES, Scenario, SimulationResult

router = APIRouter(tags=["solver"])


def simulate_json(scenario: Scenario, samples: int, time_limit: float) -> bytes:
    """`solver.simulate` with its result as JSON, made in the pool's process.

    The result crosses back as bytes, not as a model to pickle and to serialise again in the
    event loop's process.
    """
    from solver import simulate

    return simulate(scenario, samples=samples, time_limit=time_limit).model_dump_json().encode()


@router.post(
    "/simulate",
    operation_id="simulate",
    response_model=SimulationResult,
    responses=errors(413, 422, 503, 504),
)
async def simulate_endpoint(
    request: Request,
    cfg: Config,
    scenario: Scenario,
    samples: Annotated[
        int, Query(ge=0, le=MAX_SAMPLES, description="Evenly spaced series samples.")
    ] = 0,
) -> Response:
    """Simulate a scenario: peaks (value, time) of every quantity, histories if asked."""
    per_sample = 2 + len(QUANTITIES) * len(scenario.subsystems)
    if samples * per_sample > cfg.max_series_values:
        raise RequestValidationError(
            [
                {
                    "loc": ("query", "samples"),
                    "msg": f"at most {cfg.max_series_values // per_sample} samples for "
                    f"{len(scenario.subsystems)} subsystem(s): the series are capped at "
                    f"{cfg.max_series_values} values",
                    "type": "value_error",
                }
            ]
        )
    within = cfg.max_simulate_time + cfg.sync_grace
    body = await in_pool(request, within, simulate_json, scenario, samples, cfg.max_simulate_time)
    return Response(body, media_type="application/json")
