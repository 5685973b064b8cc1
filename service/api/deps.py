"""Dependencies of the routes: the job store, the bearer token, the solver process pool."""

from __future__ import annotations

import asyncio
import secrets
from collections.abc import Callable
from typing import Annotated, Any, TypeVar

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.exceptions import HTTPException

from service.jobs.store import JobStore
from service.settings import Settings

T = TypeVar("T")

#: The bearer token's scheme (RFC 6750; its name case-insensitive, RFC 7235), for every /v1
#: route when the service has a token.
BEARER = HTTPBearer(
    auto_error=False,
    description="`Authorization: Bearer <token>`, when the service sets DVATUNE_API_TOKEN.",
)


def settings_of(request: Request) -> Settings:
    """The settings of the app serving `request`."""
    cfg: Settings = request.app.state.settings
    return cfg


def store_of(request: Request) -> JobStore:
    """The job store of the app serving `request`."""
    store: JobStore = request.app.state.store
    return store


Config = Annotated[Settings, Depends(settings_of)]
Store = Annotated[JobStore, Depends(store_of)]


async def authorised(
    cfg: Config, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(BEARER)]
) -> None:
    """Refuse (401) a request without the service's bearer token, when it has one."""
    if cfg.api_token is None:
        return
    given = "" if credentials is None else credentials.credentials
    if not secrets.compare_digest(given.encode(), cfg.api_token.encode()):
        raise HTTPException(401, "a valid `Authorization: Bearer` token is needed")


async def in_pool(request: Request, fn: Callable[..., T], *args: Any) -> T:
    """`fn(*args)` in the app's solver process pool: CPU-bound work never runs on the loop."""
    loop = asyncio.get_running_loop()
    return await loop.run_in_executor(request.app.state.pool, fn, *args)
