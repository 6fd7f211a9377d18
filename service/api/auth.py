"""The bearer token (``PCG_API_TOKEN``), checked before anything else reads the request.

:class:`BearerTokenGuard` runs outside routing and body parsing, so a request without the token
gets its 401 before its body, query or path is looked at: a malformed body or an unknown path
tells an anonymous client nothing. Only ``/healthz`` is open.
"""

from __future__ import annotations

import hmac

from starlette.datastructures import Headers
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Receive, Scope, Send

OPEN_PATHS = frozenset({"/healthz"})
DENIED = "missing or invalid bearer token"


def token_matches(authorization: str | None, token: str) -> bool:
    """Whether an ``Authorization`` header value is ``Bearer <token>`` (in constant time)."""
    scheme, _, given = (authorization or "").partition(" ")
    if scheme.lower() != "bearer":
        given = ""
    return hmac.compare_digest(given.encode(), token.encode())


def denied_response() -> JSONResponse:
    return JSONResponse(
        status_code=401, content={"detail": DENIED}, headers={"WWW-Authenticate": "Bearer"}
    )


class BearerTokenGuard:
    def __init__(self, app: ASGIApp, token: str) -> None:
        self.app = app
        self.token = token

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["path"] in OPEN_PATHS:
            await self.app(scope, receive, send)
            return
        if token_matches(Headers(scope=scope).get("authorization"), self.token):
            await self.app(scope, receive, send)
            return
        await denied_response()(scope, receive, send)
