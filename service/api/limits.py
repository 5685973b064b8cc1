"""Request limits applied before any route: the bearer token, then the body's size.

Both act before the app reads the body: a client without the token never has its body read,
and a body over the limit, declared or chunked, is a 413 however it is sent.
"""

from __future__ import annotations

import secrets

from starlette.requests import Request
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api.errors import problem


class BearerGate:
    """ASGI middleware: refuse (401) a request to a protected path prefix without the
    bearer token, before anything reads its body (`service.api.deps.authorised` documents
    the same check in the OpenAPI document)."""

    def __init__(self, app: ASGIApp, token: str | None, prefix: str = "/v1") -> None:
        self.app, self.token, self.prefix = app, token, prefix

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or self.token is None or not _under(scope, self.prefix):
            await self.app(scope, receive, send)
            return
        header = dict(scope["headers"]).get(b"authorization", b"").decode("latin-1")
        scheme, _, given = header.partition(" ")
        if scheme.lower() == "bearer" and secrets.compare_digest(
            given.strip().encode(), self.token.encode()
        ):
            await self.app(scope, receive, send)
            return
        response = problem(Request(scope), 401, "a valid `Authorization: Bearer` token is needed")
        response.headers["WWW-Authenticate"] = "Bearer"
        await response(scope, receive, send)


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
