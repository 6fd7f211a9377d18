"""``GET /healthz``: liveness for load balancers and orchestrators (never needs a token)."""

from __future__ import annotations

from fastapi import APIRouter

from schemas.http import DiskSpace, Health, WorkerCounts
from service.api.deps import SchedulerDep, SettingsDep, StoreDep
from service.datadir import free_space

router = APIRouter(tags=["health"])


@router.get("/healthz", summary="Liveness, queue depth and free disk space")
def healthz(store: StoreDep, scheduler: SchedulerDep, settings: SettingsDep) -> Health:
    workers = scheduler.executor.workers()
    counts = store.counts()
    alive = sum(1 for w in workers if w.alive)
    space = free_space(settings.data_dir, settings.min_free_bytes)
    reasons = []
    if not scheduler.alive():
        reasons.append("the scheduler has stopped")
    if alive == 0:
        reasons.append("no worker is alive")
    if space.low:
        reasons.append(space.reason(settings.data_dir))
    return Health(
        status="degraded" if reasons else "ok",
        workers=WorkerCounts(
            total=len(workers), alive=alive, busy=sum(1 for w in workers if w.job_id)
        ),
        queued=counts["queued"],
        running=counts["running"],
        reason="; ".join(reasons) or None,
        disk=DiskSpace(free_bytes=space.free_bytes, min_free_bytes=space.min_free_bytes),
    )
