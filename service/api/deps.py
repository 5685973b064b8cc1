"""Dependencies of the routes: the job store, the bearer token, the solver process pool."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from functools import partial
from typing import Annotated, Any, TypeVar

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from service.api.pool import SolverPool
from service.api.tenants import Tenant
from service.jobs.store import JobStore, StoreStalledError
from service.settings import Settings

T = TypeVar("T")

#: The bearer token's scheme (RFC 6750; its name case-insensitive, RFC 7235), for every /v1
#: route when the service has a token.
BEARER = HTTPBearer(
    auto_error=False,
    description="`Authorization: Bearer <token>`, when the service sets DVATUNE_API_TOKEN or "
    "DVATUNE_API_TOKENS; the token names the tenant whose jobs the request sees.",
)


def settings_of(request: Request) -> Settings:
    """The settings of the app serving `request`."""
    cfg: Settings = request.app.state.settings
    return cfg


def store_of(request: Request) -> JobStore:
    """The job store of the app serving `request`."""
    store: JobStore = request.app.state.store
    return store


def tenant_of(request: Request) -> Tenant:
    """The tenant of `request`'s bearer token (`service.api.limits.BearerGate`)."""
    tenant: Tenant = request.state.tenant
    return tenant


Config = Annotated[Settings, Depends(settings_of)]
Store = Annotated[JobStore, Depends(store_of)]
Caller = Annotated[Tenant, Depends(tenant_of)]


async def authorised(
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(BEARER)],
) -> None:
    """Declare the bearer scheme of every /v1 route in the OpenAPI document. The check itself
    is `service.api.limits.BearerGate`'s, made before anything reads the body."""


async def store_call(
    threads: ThreadPoolExecutor, timeout: float, fn: Callable[..., T], *args: Any, **kwargs: Any
) -> T:
    """`fn(*args, **kwargs)`, a job store call, on the store's `threads`, within `timeout` s:
    a store that accepts but never answers raises `StoreStalledError` (a TimeoutError; a 503
    over HTTP), it does not hang its caller. The abandoned thread is freed when the database
    answers or the kernel drops the connection (`service.jobs.store`); the store's connection
    pool bounds how many such threads there can be."""
    call = asyncio.get_running_loop().run_in_executor(threads, partial(fn, *args, **kwargs))
    try:
        return await asyncio.wait_for(call, timeout)
    except TimeoutError:
        raise StoreStalledError(f"no answer from the job store within {timeout} s") from None


async def in_store(request: Request, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """`store_call` on the app's store threads, within `Settings.store_timeout` s."""
    threads: ThreadPoolExecutor = request.app.state.store_threads
    timeout = settings_of(request).store_timeout
    return await store_call(threads, timeout, fn, *args, **kwargs)


async def in_pool(request: Request, within: float, fn: Callable[..., T], *args: Any) -> T:
    """`fn(*args)` in the app's solver process pool (`service.api.pool.SolverPool`): CPU-bound
    work never runs on the loop. A full pool, or a process that dies twice, answers 503 with
    ``Retry-After``; a call not ended within `within` s (its wait included) is stopped and
    answered 504; one whose client closes its connection is stopped."""
    pool: SolverPool = request.app.state.pool
    return await pool.run(fn, *args, within=within, gone=lambda: _gone(request))


async def _gone(request: Request) -> None:
    """Return once the client of `request` (its body read) has closed its connection."""
    while (await request.receive())["type"] != "http.disconnect":
        pass
