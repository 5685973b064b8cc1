"""``/livez`` (is the process up) and ``/health`` (can it serve: readiness)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

from service.api.deps import store_call
from service.api.pool import SolverPool
from service.api.schemas import Health
from service.jobs.store import JobStore
from service.jobs.workers import Workers

router = APIRouter(tags=["service"])

#: Seconds the store has to answer a readiness check.
STORE_TIMEOUT = 2.0


@router.get("/livez", operation_id="livez")
async def livez() -> Health:
    """Liveness: answers at once, whatever the workers and the store are doing."""
    return Health()


@router.get(
    "/health",
    operation_id="health",
    responses={503: {"model": Health, "description": "Not ready: `checks` says which part."}},
)
async def health(request: Request) -> JSONResponse:
    """Readiness: the store answers within a timeout, the solver pool can take work, and every
    job worker is alive (a dead one is restarted at once). 503 with `checks` otherwise."""
    state = request.app.state
    store: JobStore = state.store
    pool: SolverPool = state.pool
    workers: Workers = state.workers
    checks = {"store": "ok", "solver_pool": "ok", "job_workers": "ok"}
    try:
        await store_call(state.store_threads, STORE_TIMEOUT, store.ping)
    except TimeoutError:
        checks["store"] = f"no answer within {STORE_TIMEOUT} s"
    except Exception as exc:  # any failure to reach it is the answer
        checks["store"] = f"unreachable ({type(exc).__name__})"
    if not pool.healthy():
        checks["solver_pool"] = "a solver process died; the pool is replaced within 2 s"
    restarted = workers.revive()
    if restarted:
        checks["job_workers"] = f"{restarted} dead job worker(s) restarted"
    ready = all(v == "ok" for v in checks.values())
    body = Health(status="ok" if ready else "unavailable", checks=checks)
    return JSONResponse(body.model_dump(), status_code=200 if ready else 503)
