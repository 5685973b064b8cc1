"""``/v1/simulate``: the solver's front door over HTTP; ``/v1/simulate/series``: long
histories as CSV, streamed from a file at constant memory however slowly they are read."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from typing import Annotated, BinaryIO

from fastapi import APIRouter, Query, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.responses import StreamingResponse

from service.api.deps import Config, in_pool
from service.api.errors import errors
from solver.models import MAX_SAMPLES, QUANTITIES, Scenario, SimulationResult

router = APIRouter(tags=["solver"])


#: Answers longer than this (bytes) are spooled to a file and streamed from it, so that slow
#: readers of long series do not hold them in the server's memory.
SPOOLED = 1 << 20


def simulate_json(scenario: Scenario, samples: int, time_limit: float, folder: str) -> bytes | str:
    """`solver.simulate` with its result as JSON, made in the pool's process: the bytes, or,
    past `SPOOLED`, the path of a new file in `folder` that holds them.

    The result crosses back as bytes, not as a model to pickle and to serialise again in the
    event loop's process.
    """
    from solver import simulate

    body = simulate(scenario, samples=samples, time_limit=time_limit).model_dump_json().encode()
    if len(body) <= SPOOLED:
        return body
    path, out = _spooled(folder, ".json")
    with out:
        out.write(body)
    return path


def _spooled(folder: str, suffix: str) -> tuple[str, BinaryIO]:
    """A new file in `folder` for an answer to stream (`_file_response`): its path and the
    file, open for writing."""
    fd, path = tempfile.mkstemp(suffix=suffix, dir=folder)
    return path, os.fdopen(fd, "wb")


def series_csv(scenario: Scenario, samples: int, time_limit: float, folder: str) -> str:
    """`solver.simulate`'s histories written as CSV to a new file in `folder`, in the pool's
    process; its path. Columns: ``time`` (s), ``midspan_deflection`` (m), then per subsystem
    ``subsystems[j].<quantity>`` (SI units, `solver.models.SubsystemSeries`) and, with
    several absorbers, each one's past the first ``subsystems[j].absorbers[i].stroke`` (m),
    then per station ``stations[k].deflection`` (m) and ``stations[k].acceleration``
    (m/s^2), then per beam absorber ``beam_absorbers[i].stroke`` (m)."""
    import numpy as np

    from solver import simulate

    series = simulate(scenario, samples=samples, time_limit=time_limit).series
    assert series is not None
    names, columns = ["time", "midspan_deflection"], [series.time, series.midspan_deflection]
    for j, sub in enumerate(series.subsystems):
        for quantity, values in sub:
            if values is not None and quantity != "absorbers":
                names.append(f"subsystems[{j}].{quantity}")
                columns.append(values)
        for i, more in enumerate(sub.absorbers[1:], start=1):  # (the first: absorber_stroke)
            names.append(f"subsystems[{j}].absorbers[{i}].stroke")
            columns.append(more.stroke)
    for k, station in enumerate(series.stations):
        for quantity, values in station:
            names.append(f"stations[{k}].{quantity}")
            columns.append(values)
    for i, tmd in enumerate(series.beam_absorbers):
        names.append(f"beam_absorbers[{i}].stroke")
        columns.append(tmd.stroke)
    path, out = _spooled(folder, ".csv")
    with out:
        np.savetxt(
            out,
            np.column_stack(columns),
            fmt="%.17g",
            delimiter=",",
            header=",".join(names),
            comments="",
        )
    return path


def _file_response(path: str, media_type: str, **headers: str) -> StreamingResponse:
    """The spooled file at `path` streamed, a chunk at a time, with its length; the file is
    removed at once (its space freed once it is read or the client is gone)."""
    f = open(path, "rb")  # closed by `chunks`, once streamed
    size = os.fstat(f.fileno()).st_size
    os.unlink(path)

    def chunks(chunk: int = 1 << 16) -> Iterator[bytes]:
        with f:
            while data := f.read(chunk):
                yield data

    return StreamingResponse(
        chunks(), media_type=media_type, headers={"Content-Length": str(size), **headers}
    )


def _at_most(samples: int, scenario: Scenario, cap: int, hint: str) -> None:
    """A 422 naming `samples` when the series would exceed `cap` values."""
    per_sample = (
        2
        + len(QUANTITIES) * len(scenario.subsystems)
        + sum(len(s.fitted) for s in scenario.subsystems if len(s.fitted) > 1)
        + 2 * len(scenario.stations)
        + len(scenario.beam_absorbers)
    )
    if samples * per_sample > cap:
        raise RequestValidationError(
            [
                {
                    "loc": ("query", "samples"),
                    "msg": f"at most {cap // per_sample} samples for "
                    f"{len(scenario.subsystems)} subsystem(s), {len(scenario.stations)} "
                    f"station(s) and {len(scenario.beam_absorbers)} beam absorber(s): the "
                    "series are capped at "
                    f"{cap} values{hint}",
                    "type": "value_error",
                }
            ]
        )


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
    """Simulate a scenario: peaks (value, time) of every quantity, histories if asked (at
    most `DVATUNE_MAX_SERIES_VALUES`; longer ones from ``POST /v1/simulate/series``)."""
    _at_most(samples, scenario, cfg.max_series_values, "; longer series: POST /v1/simulate/series")
    within = cfg.max_simulate_time + cfg.sync_grace
    folder = request.app.state.spool
    body = await in_pool(
        request, within, simulate_json, scenario, samples, cfg.max_simulate_time, folder
    )
    if isinstance(body, bytes):
        return Response(body, media_type="application/json")
    return _file_response(body, "application/json")


@router.post(
    "/simulate/series",
    operation_id="simulate_series",
    response_class=StreamingResponse,
    responses={
        200: {
            "description": "The histories as CSV: a header row of column names, then one row "
            "per sample.",
            "content": {"text/csv": {"schema": {"type": "string"}}},
        },
        **errors(413, 422, 503, 504),
    },
)
async def simulate_series_endpoint(
    request: Request,
    cfg: Config,
    scenario: Scenario,
    samples: Annotated[
        int, Query(ge=2, le=MAX_SAMPLES, description="Evenly spaced series samples.")
    ],
) -> StreamingResponse:
    """A scenario's histories as CSV (``time``, ``midspan_deflection``, then
    ``subsystems[j].<quantity>``, ``stations[k].<quantity>`` and
    ``beam_absorbers[i].stroke``), streamed: the answer's size does not weigh on the server
    (at most `DVATUNE_MAX_STREAMED_VALUES` values)."""
    _at_most(samples, scenario, cfg.max_streamed_values, "")
    within = cfg.max_simulate_time + cfg.sync_grace
    folder = request.app.state.spool
    path = await in_pool(
        request, within, series_csv, scenario, samples, cfg.max_simulate_time, folder
    )
    disposition = 'attachment; filename="series.csv"'
    return _file_response(path, "text/csv", **{"Content-Disposition": disposition})
