"""``/v1/jobs``: submit plan requests, follow them, fetch plans and archives, cancel.

Submission validates the request (schema, deployment limits and, when ``PCG_PRECHECK`` is on,
the planner's own cheap input checks: geometry, start and target feasibility), commits the job
to the store and answers 202 at once; the scheduler runs it in a worker process.
"""

from __future__ import annotations

import hashlib
import json
from datetime import UTC, datetime
from typing import Annotated, Any, Literal, cast
from uuid import UUID

from fastapi import APIRouter, Depends, HTTPException, Query, Response
from fastapi.responses import FileResponse

from pcg.validate import validate
from schemas.convert import request_to_input
from schemas.http import ErrorResponse, ValidationErrorResponse
from schemas.jobs import Attempt, Job, JobLinks, JobList, JobResult, JobStatus, Progress
from schemas.request import PlanRequest
from schemas.result import PlanResult
from service.api import disk_full
from service.api.deps import SchedulerDep, SettingsDep, StoreDep, require_json_body
from service.api.params import (
    JOBS_CURSOR,
    IdempotencyKey,
    PageCursor,
    PageLimit,
    ResourceId,
    canonical_id,
    key_reused,
    list_page,
    not_found,
    queue_full,
)
from service.datadir import ARCHIVE_FILE, PLAN_FILE
from service.jobs.store import AttemptRecord, IdempotencyConflict, JobRecord, QueueFull

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])

Responses = dict[int | str, dict[str, Any]]

_NOT_FOUND: Responses = {404: {"model": ErrorResponse, "description": "No job with this id."}}
_INVALID: Responses = {422: {"model": ValidationErrorResponse, "description": "Invalid request."}}
_NOT_READY: Responses = {
    409: {"model": ErrorResponse, "description": "The job has not succeeded (yet)."}
}


@router.post(
    "",
    status_code=202,
    summary="Submit a plan request",
    response_description="The job, queued; its URL is in the Location header.",
    dependencies=[Depends(require_json_body)],
    responses={
        202: {
            "headers": {"Location": {"description": "/v1/jobs/{id}", "schema": {"type": "string"}}}
        },
        400: {"model": ErrorResponse, "description": "Unreadable body (not UTF-8 text)."},
        413: {"model": ErrorResponse, "description": "Body over the size limit."},
        415: {"model": ErrorResponse, "description": "The body is not sent as application/json."},
        **_INVALID,
        429: {
            "model": ErrorResponse,
            "description": "The queue is full.",
            "headers": {"Retry-After": {"description": "Seconds.", "schema": {"type": "integer"}}},
        },
        **disk_full.RESPONSES,
    },
)
def submit_job(
    plan_request: PlanRequest,
    response: Response,
    store: StoreDep,
    scheduler: SchedulerDep,
    settings: SettingsDep,
    idempotency_key: IdempotencyKey = None,
) -> Job:
    # Raises InvalidRequest (422) for requests over the limits or, with the precheck, for a bad
    # geometry or an infeasible start/target: all cheap (closed-form, no solver), no side effects.
    problem = request_to_input(plan_request, settings.limits)
    if settings.precheck:
        validate(problem)
    document = plan_request.model_dump(mode="json", exclude_unset=True)
    canonical = json.dumps(plan_request.model_dump(mode="json"), sort_keys=True)
    digest = hashlib.sha256(canonical.encode()).hexdigest()
    disk_full.ensure_free_space(settings)  # 507 below the free-space floor
    try:
        record, created = store.create(
            json.dumps(document), digest, idempotency_key, settings.max_queue
        )
    except QueueFull:
        raise queue_full(settings) from None
    except IdempotencyConflict:
        raise key_reused() from None
    if created:
        scheduler.notify()
    response.headers["Location"] = f"/v1/jobs/{record.id}"
    return job_view(record)


@router.get("", summary="List jobs, newest first", responses=_INVALID)
def list_jobs(
    store: StoreDep,
    settings: SettingsDep,
    limit: PageLimit = None,
    cursor: PageCursor = None,
    status: Annotated[JobStatus | None, Query(description="Only jobs in this state.")] = None,
) -> JobList:
    records, next_cursor = list_page(
        lambda n, before: store.page(n, before, status),
        limit or settings.page_size,
        cursor,
        JOBS_CURSOR,
    )
    attempts = store.attempts([r.id for r in records])
    return JobList(jobs=[job_view(r, attempts[r.id]) for r in records], next_cursor=next_cursor)


@router.get("/{job_id}", summary="A job's state and progress", responses=_NOT_FOUND)
def get_job(job_id: ResourceId, store: StoreDep) -> Job:
    record = _find(store, job_id)
    return job_view(record, store.attempts([record.id])[record.id])


@router.get(
    "/{job_id}/plan",
    summary="The plan result of a succeeded job",
    response_model=None,
    responses={200: {"model": PlanResult, "description": "The plan."}, **_NOT_FOUND, **_NOT_READY},
)
def get_plan(job_id: ResourceId, store: StoreDep, scheduler: SchedulerDep) -> FileResponse:
    record = _find(store, job_id)
    path = scheduler.job_dir(record.id) / PLAN_FILE
    if record.status != JobStatus.succeeded or not path.is_file():
        raise HTTPException(status_code=409, detail=_not_ready(record, "plan"))
    return FileResponse(path, media_type="application/json")


@router.get(
    "/{job_id}/archive.mcap",
    summary="The MCAP archive of a succeeded job",
    response_model=None,
    response_class=FileResponse,
    responses={
        200: {
            "content": {"application/x-mcap": {"schema": {"type": "string", "format": "binary"}}},
            "description": "The MCAP file.",
        },
        **_NOT_FOUND,
        **_NOT_READY,
    },
)
def get_archive(job_id: ResourceId, store: StoreDep, scheduler: SchedulerDep) -> FileResponse:
    record = _find(store, job_id)
    path = scheduler.job_dir(record.id) / ARCHIVE_FILE
    if record.status != JobStatus.succeeded or not path.is_file():
        detail = _not_ready(record, "archive")
        if record.status == JobStatus.succeeded and record.archive_error:
            detail = f"the job succeeded but has no archive: {record.archive_error}"
        raise HTTPException(status_code=409, detail=detail)
    return FileResponse(path, media_type="application/x-mcap", filename=f"{record.id}.mcap")


@router.post(
    "/{job_id}/cancel",
    summary="Cancel a queued or running job",
    responses={
        **_NOT_FOUND,
        409: {"model": ErrorResponse, "description": "The job had already finished."},
    },
)
def cancel_job(job_id: ResourceId, store: StoreDep, scheduler: SchedulerDep) -> Job:
    key = canonical_id(job_id)
    record, before = store.cancel(key) if key else (None, None)
    if record is None:
        raise not_found("job", job_id)
    if before in (JobStatus.succeeded, JobStatus.failed):
        raise HTTPException(status_code=409, detail=f"the job has already {before.value}")
    if before == JobStatus.running:
        scheduler.notify()  # its worker is stopped within a scheduler tick
    return job_view(record, store.attempts([record.id])[record.id])


# --- helpers ------------------------------------------------------------------------------

PLAN_STATUSES = ("found", "no_path", "undecided")


def job_view(record: JobRecord, attempts: list[AttemptRecord] | None = None) -> Job:
    """The API view of a stored job (``attempts``: its attempt log, from the store)."""
    base = f"/v1/jobs/{record.id}"
    result = None
    if record.status == JobStatus.succeeded and record.result_status in PLAN_STATUSES:
        status = cast(Literal["found", "no_path", "undecided"], record.result_status)
        result = JobResult(status=status, exchanges=record.exchanges)
    return Job(
        id=UUID(record.id),
        status=record.status,
        created_at=_time(record.created_at),
        started_at=_time(record.started_at) if record.started_at else None,
        finished_at=_time(record.finished_at) if record.finished_at else None,
        progress=Progress(stage=record.stage, fraction=record.fraction),
        error=record.error if record.status != JobStatus.succeeded else None,
        result=result,
        attempts=record.attempts,
        links=JobLinks(
            self=base,
            plan=f"{base}/plan",
            archive=f"{base}/archive.mcap",
            cancel=f"{base}/cancel",
            svg=f"{base}/plan.svg" if result is not None else None,
            view=f"{base}/view" if result is not None else None,
        ),
        attempt_log=[_attempt_view(a) for a in attempts or []],
    )


def _attempt_view(a: AttemptRecord) -> Attempt:
    return Attempt(
        attempt=a.attempt,
        worker=a.worker,
        started_at=_time(a.started_at),
        finished_at=_time(a.finished_at) if a.finished_at is not None else None,
        outcome=a.outcome,
        error=a.error,
    )


def _find(store: StoreDep, job_id: str) -> JobRecord:
    key = canonical_id(job_id)
    record = store.get(key) if key else None
    if record is None:
        raise not_found("job", job_id)
    return record


def _not_ready(record: JobRecord, what: str) -> str:
    if not record.status.finished:
        return f"the job is {record.status.value}; its {what} is available once it has succeeded"
    if record.status == JobStatus.succeeded:
        return f"the job succeeded but its {what} is not written yet"
    reason = f": {record.error}" if record.error else ""
    return f"the job {record.status.value}{reason}; it has no {what}"


def _time(seconds: float) -> datetime:
    return datetime.fromtimestamp(seconds, tz=UTC)
