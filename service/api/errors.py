"""Error answers of the HTTP service: always JSON ``{"detail": ...}``, never a 500 for input.

422 answers list the invalid fields as :class:`schemas.http.FieldErrorItem` (pydantic errors
and the planner's :class:`pcg.errors.InvalidRequest` alike), without echoing the input back.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match, Mount

from pcg.errors import InvalidRequest
from schemas.errors import clean_loc, format_loc, parse_field

log = logging.getLogger(__name__)

_SOURCES = ("body", "query", "path", "header", "cookie")
_FASTAPI_BODY_ERROR = "There was an error parsing the body"


def validation_items(errors: Sequence[Any]) -> list[dict[str, Any]]:
    """FastAPI/pydantic error dicts as FieldErrorItem dicts."""
    items = []
    for err in errors:
        loc = clean_loc(err.get("loc", ()))
        kind = str(err.get("type", "value_error"))
        msg = str(err.get("msg", "invalid value"))
        ctx = err.get("ctx") or {}
        if kind == "json_invalid":
            loc = ["body"]
            msg = f"malformed JSON: {ctx.get('error', msg)}"
            if len(err.get("loc", ())) > 1:
                msg += f" (at character {err['loc'][1]})"
        field = format_loc(loc[1:]) if loc and loc[0] in _SOURCES else format_loc(loc)
        items.append({"loc": loc, "field": field or "body", "msg": msg, "type": kind})
    return items


def invalid_request_items(exc: InvalidRequest) -> list[dict[str, Any]]:
    loc: list[str | int] = ["body", *parse_field(exc.field)]
    kind = "infeasible_posture" if type(exc).__name__ == "InfeasiblePosture" else "invalid_request"
    return [{"loc": loc, "field": exc.field, "msg": exc.reason, "type": kind}]


async def _on_validation(request: Request, exc: Exception) -> JSONResponse:
    errors = exc.errors() if isinstance(exc, RequestValidationError) else []
    return JSONResponse(status_code=422, content={"detail": validation_items(errors)})


async def _on_invalid_request(request: Request, exc: Exception) -> JSONResponse:
    items = invalid_request_items(exc) if isinstance(exc, InvalidRequest) else []
    return JSONResponse(status_code=422, content={"detail": items})


async def _on_http(request: Request, exc: Exception) -> JSONResponse:
    if not isinstance(exc, StarletteHTTPException):
        return JSONResponse(status_code=500, content={"detail": "internal error"})
    detail = exc.detail if isinstance(exc.detail, (str, list, dict)) else str(exc.detail)
    if exc.status_code == 400 and detail == _FASTAPI_BODY_ERROR:
        detail = "the body could not be parsed: it must be JSON text in UTF-8"
    headers = dict(exc.headers or {})
    if exc.status_code == 405:
        # Starlette names only the first route that matched the path; list every method.
        headers["Allow"] = _allowed_methods(request, headers.get("Allow", ""))
    return JSONResponse(status_code=exc.status_code, content={"detail": detail}, headers=headers)


_PROBED_METHODS = ("DELETE", "GET", "OPTIONS", "PATCH", "POST", "PUT", "TRACE")


def _allowed_methods(request: Request, fallback: str) -> str:
    """Every method a route of the app answers on the request's path, found by matching the
    path with each method as the router does: HEAD with GET (:class:`service.api.head.HeadAsGet`),
    and GET for mounted static files (which answer no other method)."""
    methods: set[str] = set()
    for method in _PROBED_METHODS:
        probe = {
            "type": "http",
            "method": method,
            "path": request.scope["path"],
            "root_path": request.scope.get("root_path", ""),
            "headers": [],
            "query_string": b"",
        }
        for route in request.app.router.routes:
            if route.matches(probe)[0] == Match.FULL:
                methods.add("GET" if isinstance(route, Mount) else method)
                break
    if "GET" in methods:
        methods.add("HEAD")
    return ", ".join(sorted(methods)) if methods else fallback


async def _on_unexpected(request: Request, exc: Exception) -> JSONResponse:
    log.exception("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    return JSONResponse(status_code=500, content={"detail": "internal error"})


def install_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(RequestValidationError, _on_validation)
    app.add_exception_handler(InvalidRequest, _on_invalid_request)
    app.add_exception_handler(StarletteHTTPException, _on_http)
    app.add_exception_handler(Exception, _on_unexpected)
