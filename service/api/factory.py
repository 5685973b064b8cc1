"""`create_app`: the dvatune HTTP API built from its routers, dependencies and handlers."""

from __future__ import annotations

import asyncio
import gc
import tempfile
from collections.abc import AsyncIterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import asynccontextmanager

from fastapi import APIRouter, Depends, FastAPI
from fastapi_offline import FastAPIOffline

from service.api import errors
from service.api.deps import authorised, store_call
from service.api.docs import document
from service.api.limits import BearerGate, BodyLimit
from service.api.pool import SolverPool
from service.api.routes import health, jobs, optimiser, solver
from service.jobs.store import JobStore
from service.jobs.workers import Workers
from service.settings import Settings

#: Seconds between two looks at the job workers (a dead one is restarted).
SUPERVISE = 2.0


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    """The store, its sweeper (jobs of dead workers run again), the workers and the pool."""
    cfg: Settings = app.state.settings
    store = app.state.store = JobStore(cfg.database_url)
    threads = app.state.store_threads = ThreadPoolExecutor(64, thread_name_prefix="dvatune-store")
    store.recover(cfg.job_lease)
    gc.collect()
    gc.freeze()  # see `settle`: no full collection walks the start-up objects again
    workers = app.state.workers = Workers(cfg.database_url, cfg.job_workers, cfg.job_lease)
    workers.start()

    async def sweep() -> None:
        while True:
            await asyncio.sleep(min(SUPERVISE, cfg.job_lease / 2))
            if workers.revive():
                errors.log.warning("restarted dead job workers")
            if pool.revive():
                errors.log.warning("replaced the solver pool: a solver process died idle")
            try:
                await store_call(threads, cfg.store_timeout, store.recover, cfg.job_lease)
            except Exception:  # the store may be away or stalled: sweep again next time
                errors.log.exception("recovering expired jobs failed")

    pool = app.state.pool = SolverPool(cfg.workers, cfg.max_pending)
    sweeper = asyncio.create_task(sweep())
    spool = tempfile.TemporaryDirectory(prefix="dvatune-series-")  # streamed CSV files
    app.state.spool = spool.name
    try:
        yield
    finally:
        sweeper.cancel()
        spool.cleanup()
        threads.shutdown(wait=False, cancel_futures=True)
        pool.shutdown()
        workers.shutdown()
        store.close()


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the API with `settings` (default: from the environment)."""
    app = FastAPIOffline(  # Swagger UI and ReDoc from the installed package: works offline
        title="dvatune",
        version="1",
        summary="Tune vibration absorbers on beams crossed by moving loads.",
        lifespan=_lifespan,
        favicon_url=None,
    )
    app.state.settings = settings or Settings()
    app.openapi = lambda: document(app)  # type: ignore[method-assign]
    app.add_middleware(BodyLimit, limit=app.state.settings.max_body_bytes)
    cfg = app.state.settings
    app.add_middleware(BearerGate, tokens=cfg.tokens(), open_tenant=cfg.open_tenant())  # first
    errors.install(app)
    v1 = APIRouter(
        prefix="/v1", dependencies=[Depends(authorised)], responses=errors.errors(401, 500)
    )
    for router in (solver.router, optimiser.router, jobs.router):
        v1.include_router(router)
    app.include_router(health.router)
    app.include_router(v1)
    return app
