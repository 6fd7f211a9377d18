"""ASGI middleware that answers ``HEAD`` on every GET endpoint, app-wide.

FastAPI registers a route for exactly the methods it is declared with, so ``HEAD`` on a GET
route would be a 405. Here a ``HEAD`` request is routed as ``GET`` and its answer goes out with
the same status and headers (``Content-Length`` included) but without the body (RFC 9110 9.3.2).
"""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send


class HeadAsGet:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] != "HEAD":
            await self.app(scope, receive, send)
            return

        async def send_without_body(message: Message) -> None:
            if message["type"] == "http.response.body":
                message = {**message, "body": b""}
            await send(message)

        # A copy: the server keeps its own scope, still HEAD, and sends no body either.
        await self.app({**scope, "method": "GET"}, receive, send_without_body)
