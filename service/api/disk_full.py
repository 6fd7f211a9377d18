"""507 Insufficient Storage: the free-space floor of ``POST /v1/jobs``, and full disks anywhere.

A request that writes (the job store's insert, the SVG cached on first request) and hits ENOSPC
or SQLite's "database or disk is full" answers 507 with ``Retry-After`` and the contract's
error body, never a 500: the client may retry once space is freed (e.g. by the retention sweep).
"""

from __future__ import annotations

import logging
import sqlite3
from typing import Any

from fastapi import FastAPI, HTTPException, Request
from fastapi.responses import JSONResponse

from schemas.http import ErrorResponse
from service.datadir import free_space, is_disk_full
from service.settings import Settings

log = logging.getLogger(__name__)

INSUFFICIENT_STORAGE = 507
RESPONSES: dict[int | str, dict[str, Any]] = {
    INSUFFICIENT_STORAGE: {
        "model": ErrorResponse,
        "description": "The data directory is (nearly) full; retry later.",
        "headers": {"Retry-After": {"description": "Seconds.", "schema": {"type": "integer"}}},
    }
}


def ensure_free_space(settings: Settings) -> None:
    """507 when the data directory has less than ``min_free_bytes`` free."""
    space = free_space(settings.data_dir, settings.min_free_bytes)
    if space.low:
        raise HTTPException(
            status_code=INSUFFICIENT_STORAGE,
            detail=f"not accepting jobs: {space.reason(settings.data_dir)}; retry later",
            headers={"Retry-After": str(settings.retry_after)},
        )


def install_disk_full_handlers(app: FastAPI) -> None:
    """Answer ENOSPC and SQLite's disk-full errors with 507; any other such error stays a 500."""
    app.add_exception_handler(OSError, _on_storage_error)
    app.add_exception_handler(sqlite3.Error, _on_storage_error)


async def _on_storage_error(request: Request, exc: Exception) -> JSONResponse:
    if not is_disk_full(exc):
        log.exception("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
        return JSONResponse(status_code=500, content={"detail": "internal error"})
    settings: Settings = request.app.state.settings
    log.warning("disk full on %s %s: %s", request.method, request.url.path, exc)
    return JSONResponse(
        status_code=INSUFFICIENT_STORAGE,
        content={"detail": f"the data directory is full ({exc}); retry later"},
        headers={"Retry-After": str(settings.retry_after)},
    )
