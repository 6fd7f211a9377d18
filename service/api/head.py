"""ASGI middleware that answers ``HEAD`` on every GET endpoint, app-wide.

FastAPI registers a route for exactly the methods it is declared with, so ``HEAD`` on a GET
route would be a 405. Here a ``HEAD`` request is routed as ``GET`` and its answer goes out with
the same status and headers (``Content-Length`` included) but without the body (RFC 9110 9.3.2).

A file response (the archive, plans, the docs' assets) is not read for a ``HEAD``: the request
is offered the ASGI ``http.response.pathsend`` extension, so Starlette's ``FileResponse`` sends
its headers (from ``os.stat``) and then the file's path instead of its content, and that path
message goes out as an empty body. A ``HEAD``'s ``Range`` header is dropped: range handling
is defined for GET only, and a server must ignore it for other methods (RFC 9110 14.2), so the
answer is the whole representation's headers (200, its full ``Content-Length``) and no range
of the file is read.
"""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

PATHSEND = "http.response.pathsend"


class HeadAsGet:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] != "HEAD":
            await self.app(scope, receive, send)
            return

        async def send_without_body(message: Message) -> None:
            if message["type"] == PATHSEND:
                message = {"type": "http.response.body", "body": b"", "more_body": False}
            elif message["type"] == "http.response.body":
                message = {**message, "body": b""}
            await send(message)

        extensions = {**(scope.get("extensions") or {}), PATHSEND: {}}
        headers = [(name, value) for name, value in scope["headers"] if name.lower() != b"range"]
        # A copy: the server keeps its own scope, still HEAD, and sends no body either.
        await self.app(
            {**scope, "method": "GET", "extensions": extensions, "headers": headers},
            receive,
            send_without_body,
        )
