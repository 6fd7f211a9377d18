"""``GET /healthz``: liveness for load balancers and orchestrators (never needs a token)."""

from __future__ import annotations

from fastapi import APIRouter

from schemas.http import Health, WorkerCounts
from service.api.deps import SchedulerDep, StoreDep

router = APIRouter(tags=["health"])


@router.get("/healthz", summary="Liveness and queue depth")
def healthz(store: StoreDep, scheduler: SchedulerDep) -> Health:
    workers = scheduler.executor.workers()
    counts = store.counts()
    alive = sum(1 for w in workers if w.alive)
    ok = scheduler.alive() and alive > 0
    return Health(
        status="ok" if ok else "degraded",
        workers=WorkerCounts(
            total=len(workers), alive=alive, busy=sum(1 for w in workers if w.job_id)
        ),
        queued=counts["queued"],
        running=counts["running"],
    )
