"""Request limits applied before any route: the bearer token, then the body's size.

Both act before the app reads the body: a client without the token never has its body read,
and a body over the limit, declared or chunked, is a 413 however it is sent.
"""

from __future__ import annotations

from starlette.requests import Request
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api.errors import problem
from service.api.tenants import Tenant, digest


class BearerGate:
    """ASGI middleware: refuse (401) a request to a protected path prefix without a known
    bearer token, before anything reads its body; a request let through carries its tenant
    (`service.api.tenants.Tenant`) as ``request.state.tenant``.

    `tokens` maps each token's sha256 digest to its tenant; None: an open service, every
    request the `open_tenant`'s. `service.api.deps.authorised` documents the same check in
    the OpenAPI document.
    """

    def __init__(
        self,
        app: ASGIApp,
        tokens: dict[str, Tenant] | None,
        open_tenant: Tenant,
        prefix: str = "/v1",
    ) -> None:
        self.app, self.tokens, self.open_tenant, self.prefix = app, tokens, open_tenant, prefix

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not _under(scope, self.prefix):
            await self.app(scope, receive, send)
            return
        tenant = self.open_tenant if self.tokens is None else self._tenant(scope)
        if tenant is not None:
            scope.setdefault("state", {})["tenant"] = tenant
            await self.app(scope, receive, send)
            return
        response = problem(Request(scope), 401, "a valid `Authorization: Bearer` token is needed")
        response.headers["WWW-Authenticate"] = "Bearer"
        await response(scope, receive, send)

    def _tenant(self, scope: Scope) -> Tenant | None:
        """The tenant of the request's bearer token (the scheme's name case-insensitive, RFC
        7235), or None. Only digests are compared: no token is held in clear."""
        assert self.tokens is not None
        header = dict(scope["headers"]).get(b"authorization", b"").decode("latin-1")
        scheme, _, given = header.partition(" ")
        if scheme.lower() != "bearer":
            return None
        return self.tokens.get(digest(given.strip()))


def _under(scope: Scope, prefix: str) -> bool:
    path: str = scope.get("path", "")
    return path == prefix or path.startswith(prefix + "/")


class BodyLimit:
    """ASGI middleware: reject request bodies above `limit` bytes with a 413 problem.

    The body is read here, up to the limit, and handed to the app whole: a chunked body
    over it is a 413 too (the app's own reading would turn the interruption into a 400).
    """

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app, self.limit = app, limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.limit:
            await self._reject(scope, receive, send)
            return
        messages: list[Message] = []
        seen = 0
        while True:
            msg = await receive()
            messages.append(msg)
            if msg["type"] != "http.request":
                break
            seen += len(msg.get("body", b""))
            if seen > self.limit:
                await self._reject(scope, receive, send)
                return
            if not msg.get("more_body", False):
                break

        async def replay() -> Message:
            return messages.pop(0) if messages else await receive()

        await self.app(scope, replay, send)

    async def _reject(self, scope: Scope, receive: Receive, send: Send) -> None:
        response = problem(
            Request(scope, receive), 413, f"request bodies are limited to {self.limit} bytes"
        )
        await response(scope, receive, send)
