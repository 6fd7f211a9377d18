"""``GET /v1/workers``: the worker processes (pid, job; address on a Dask cluster)."""

from __future__ import annotations

from fastapi import APIRouter

from schemas.http import WorkerList, WorkerStatus
from service.api.deps import SchedulerDep

router = APIRouter(prefix="/v1/workers", tags=["workers"])


@router.get("", summary="List the worker processes")
def list_workers(scheduler: SchedulerDep) -> WorkerList:
    return WorkerList(
        workers=[
            WorkerStatus(
                pid=w.pid,
                alive=w.alive,
                job_id=w.job_id,
                started_at=w.started_at,
                address=w.address,
            )
            for w in scheduler.executor.workers()
        ]
    )
