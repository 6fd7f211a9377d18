"""The application factory: ``create_app(settings)`` wires store, executor, scheduler, retention
sweeper, margin coordinator and routers; the app's lifespan starts and stops them.

Nothing else happens here; ``pcg serve`` (:mod:`service.cli`) runs the app with uvicorn.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import Depends, FastAPI

import pcg
from schemas.http import ErrorResponse, ValidationErrorResponse
from schemas.limits import TIME_BUDGET_SHARE
from service.api.auth import BearerTokenGuard
from service.api.deps import require_token
from service.api.disk_full import install_disk_full_handlers
from service.api.docs import install_docs
from service.api.errors import install_error_handlers
from service.api.head import HeadAsGet
from service.api.limits import BodySizeLimit
from service.api.routers import health, jobs, margins, metrics, views, workers
from service.datadir import JOBS_DIR
from service.executors.base import Executor
from service.executors.local import SpawnPool
from service.executors.worker import WorkerConfig
from service.jobs.margins import MarginCoordinator
from service.jobs.opening import open_data_dir
from service.jobs.retention import Policy, Sweeper, tidy_at_startup
from service.jobs.scheduler import Scheduler
from service.jobs.store import JobStore
from service.logs import JobLogContext
from service.settings import Settings

log = logging.getLogger(__name__)

DESCRIPTION = """Plans foothold sequences for 3-limb spider robots in planar tunnels (PCG).

Submit a plan request to `POST /v1/jobs`, follow `GET /v1/jobs/{id}` until it has finished, then
fetch `GET /v1/jobs/{id}/plan` and `GET /v1/jobs/{id}/archive.mcap`."""
OPENAPI_URL = "/openapi.json"


def create_app(settings: Settings | None = None, opened_store: JobStore | None = None) -> FastAPI:
    """Build the service; the executor and scheduler start with the app's lifespan.

    ``opened_store`` is the data dir's store when the caller opened it already (``pcg serve``
    does, to report an unusable data dir in one line); otherwise the lifespan opens it.
    """
    settings = settings or Settings()
    secured = settings.token is not None

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        data_dir = settings.data_dir.resolve()
        store = opened_store or open_data_dir(data_dir)
        # No worker runs yet: whatever a crash left half-written goes now.
        jobs_dir = data_dir / JOBS_DIR
        if removed := tidy_at_startup(store, jobs_dir):
            log.info("removed %d partial file(s) or folder(s) of unfinished writes", removed)
        sweeper = Sweeper(
            store,
            jobs_dir,
            Policy(settings.retention_max_age, settings.retention_max_bytes),
            settings.retention_interval,
        )
        scheduler = Scheduler(
            store,
            _executor(settings),
            jobs_dir,
            job_timeout=settings.job_timeout,
            worker_retries=settings.worker_retries,
            shutdown_timeout=settings.shutdown_timeout,
        )
        coordinator = MarginCoordinator(
            store, jobs_dir, settings.limits, settings.max_queue, scheduler.notify
        )
        app.state.settings, app.state.store, app.state.scheduler = settings, store, scheduler
        app.state.margins = coordinator
        # Before the scheduler runs: its recovery of a previous run's attempts is counted too.
        app.state.metrics = metrics.ServiceMetrics(store, scheduler, data_dir)
        scheduler.start()
        sweeper.start()
        coordinator.start()
        where = settings.executor if settings.uses_dask else f"{settings.workers} local workers"
        log.info("PCG service ready: jobs run on %s, data in %s", where, data_dir)
        try:
            yield
        finally:
            coordinator.stop()  # it submits jobs: before the scheduler stops
            sweeper.stop()
            scheduler.stop()
            store.close()

    app = FastAPI(
        title="PCG planning service",
        version=pcg.__version__,
        description=DESCRIPTION,
        lifespan=lifespan,
        openapi_url=OPENAPI_URL,
        docs_url=None,  # install_docs serves it without a CDN
        redoc_url=None,
    )
    app.state.settings = settings
    install_error_handlers(app)
    install_disk_full_handlers(app)
    # The last added is the outermost: HEAD is routed as GET, then the token is checked, then
    # the body size, all before any route reads the request.
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    if settings.token is not None:
        app.add_middleware(BearerTokenGuard, token=settings.token)
    app.add_middleware(HeadAsGet)
    app.add_middleware(JobLogContext)  # outermost: its job id reaches uvicorn's access line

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
    app.include_router(margins.router, dependencies=guard, responses={**denied, **invalid})
    app.include_router(metrics.router, dependencies=guard, responses=denied)
    install_docs(app, OPENAPI_URL)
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


CERTIFY_SHARE_OF_TIMEOUT = TIME_BUDGET_SHARE  # one definition, shared with the CLI


def _worker_config(settings: Settings) -> WorkerConfig:
    return WorkerConfig(
        limits=settings.limits,
        progress_interval=settings.progress_interval,
        memory_mb=settings.worker_memory_mb,
        log_level=settings.log_level,
        log_format=settings.log_format,
        # Certification stops refining in time for the plan to finish within the job's limit.
        time_budget=CERTIFY_SHARE_OF_TIMEOUT * settings.job_timeout,
    )
