"""The application factory: ``create_app(settings)`` wires store, executor, scheduler and routers.

Nothing else happens here; ``pcg serve`` (:mod:`service.cli`) runs the app with uvicorn.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import Depends, FastAPI
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse, JSONResponse

import pcg
from schemas.http import ErrorResponse, ValidationErrorResponse
from service.api.deps import require_token
from service.api.errors import install_error_handlers
from service.api.limits import BodySizeLimit
from service.api.routers import health, jobs, views, workers
from service.executors.local import Executor, SpawnPool
from service.executors.worker import WorkerConfig
from service.jobs.scheduler import Scheduler
from service.jobs.store import JobStore
from service.settings import Settings

log = logging.getLogger(__name__)

DESCRIPTION = """Plans foothold sequences for 3-limb spider robots in planar tunnels (PCG).

Submit a plan request to `POST /v1/jobs`, follow `GET /v1/jobs/{id}` until it has finished, then
fetch `GET /v1/jobs/{id}/plan` and `GET /v1/jobs/{id}/archive.mcap`."""


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the service; the executor and scheduler start with the app's lifespan."""
    settings = settings or Settings()
    secured = settings.token is not None

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        data_dir = settings.data_dir.resolve()
        (data_dir / "jobs").mkdir(parents=True, exist_ok=True)
        store = JobStore(data_dir / "jobs.sqlite3")
        scheduler = Scheduler(
            store,
            _executor(settings),
            data_dir / "jobs",
            job_timeout=settings.job_timeout,
            worker_retries=settings.worker_retries,
            shutdown_timeout=settings.shutdown_timeout,
        )
        app.state.settings, app.state.store, app.state.scheduler = settings, store, scheduler
        scheduler.start()
        where = settings.executor if settings.uses_dask else f"{settings.workers} local workers"
        log.info("PCG service ready: jobs run on %s, data in %s", where, data_dir)
        try:
            yield
        finally:
            scheduler.stop()
            store.close()

    app = FastAPI(
        title="PCG planning service",
        version=pcg.__version__,
        description=DESCRIPTION,
        lifespan=lifespan,
        openapi_url=None if secured else "/openapi.json",
        docs_url=None if secured else "/docs",
        redoc_url=None,
    )
    app.state.settings = settings
    install_error_handlers(app)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)

    guard = [Depends(require_token)] if secured else []
    denied: dict[int | str, dict[str, Any]] = (
        {401: {"model": ErrorResponse, "description": "Missing or invalid bearer token."}}
        if secured
        else {}
    )
    invalid: dict[int | str, dict[str, Any]] = {
        422: {"model": ValidationErrorResponse, "description": "Invalid request."}
    }
    app.include_router(health.router)
    app.include_router(jobs.router, dependencies=guard, responses={**denied, **invalid})
    app.include_router(views.router, dependencies=guard, responses={**denied, **invalid})
    app.include_router(workers.router, dependencies=guard, responses=denied)
    if secured:
        _secured_docs(app, guard)
    return app


def _executor(settings: Settings) -> Executor:
    config = _worker_config(settings)
    if settings.uses_dask:
        from service.executors.dask_cluster import DaskExecutor

        return DaskExecutor(
            settings.executor,
            config,
            connect_timeout=settings.dask_connect_timeout,
            result_timeout=settings.dask_result_timeout,
        )
    return SpawnPool(settings.workers, config, settings.cancel_grace)


CERTIFY_SHARE_OF_TIMEOUT = 0.8


def _worker_config(settings: Settings) -> WorkerConfig:
    return WorkerConfig(
        limits=settings.limits,
        progress_interval=settings.progress_interval,
        memory_mb=settings.worker_memory_mb,
        log_level=settings.log_level,
        # Certification stops refining in time for the plan to finish within the job's limit.
        time_budget=CERTIFY_SHARE_OF_TIMEOUT * settings.job_timeout,
    )


def _secured_docs(app: FastAPI, guard: list[Any]) -> None:
    """With a token, the OpenAPI document and the docs page need it too (only /healthz is open)."""

    @app.get("/openapi.json", include_in_schema=False, dependencies=guard)
    def openapi() -> JSONResponse:
        return JSONResponse(app.openapi())

    @app.get("/docs", include_in_schema=False, dependencies=guard)
    def docs() -> HTMLResponse:
        return get_swagger_ui_html(openapi_url="/openapi.json", title=app.title)
