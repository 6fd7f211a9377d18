"""``/v1/margins``: design margins, run as ordinary plan jobs (one per probe) in the job queue.

``POST /v1/margins`` checks the margin request (its base plan request as ``POST /v1/jobs``
would: schema, deployment limits, the precheck), commits the margin and answers 202; the
:class:`~service.jobs.margins.MarginCoordinator` (started by the app factory) submits
its probes round by round and builds the report.
"""

from __future__ import annotations

import hashlib
import json
from datetime import UTC, datetime
from typing import Annotated, Any
from uuid import UUID

from fastapi import APIRouter, Depends, HTTPException, Query, Request, Response

from pcg.errors import InvalidRequest
from pcg.validate import validate
from schemas.convert import request_to_input
from schemas.http import ErrorResponse, ValidationErrorResponse
from schemas.jobs import JobStatus
from schemas.margin import MarginReport, MarginRequest, Probe
from schemas.margin_api import (
    Margin,
    MarginLinks,
    MarginList,
    MarginProbeLinks,
    MarginProbeState,
)
from service.api import disk_full
from service.api.deps import SchedulerDep, SettingsDep, StoreDep, require_json_body

# The jobs' header rules, cursors and 422 items, so that both resources answer alike.
from service.api.params import (
    MARGINS_CURSOR,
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
from service.jobs.margins import MarginCoordinator, ProbeAnswer, probe_answer
from service.jobs.store import IdempotencyConflict, JobStore, MarginRecord, QueueFull
from service.settings import Settings

router = APIRouter(prefix="/v1/margins", tags=["margins"])


def _coordinator(request: Request) -> MarginCoordinator:
    coordinator: MarginCoordinator = request.app.state.margins
    return coordinator


CoordinatorDep = Annotated[MarginCoordinator, Depends(_coordinator)]

Responses = dict[int | str, dict[str, Any]]
_NOT_FOUND: Responses = {404: {"model": ErrorResponse, "description": "No margin with this id."}}


@router.post(
    "",
    status_code=202,
    summary="Submit a design margin",
    response_description="The margin, queued; its URL is in the Location header.",
    dependencies=[Depends(require_json_body)],
    responses={
        202: {
            "headers": {
                "Location": {"description": "/v1/margins/{id}", "schema": {"type": "string"}}
            }
        },
        400: {"model": ErrorResponse, "description": "Unreadable body (not UTF-8 text)."},
        413: {"model": ErrorResponse, "description": "Body over the size limit."},
        415: {"model": ErrorResponse, "description": "The body is not sent as application/json."},
        422: {
            "model": ValidationErrorResponse,
            "description": "Invalid margin request, or an Idempotency-Key used for another one.",
        },
        429: {
            "model": ErrorResponse,
            "description": "The job queue is full.",
            "headers": {"Retry-After": {"description": "Seconds.", "schema": {"type": "integer"}}},
        },
        **disk_full.RESPONSES,
    },
)
def submit_margin(
    margin_request: MarginRequest,
    response: Response,
    store: StoreDep,
    scheduler: SchedulerDep,
    settings: SettingsDep,
    coordinator: CoordinatorDep,
    idempotency_key: IdempotencyKey = None,
) -> Margin:
    try:
        problem = request_to_input(margin_request.request, settings.limits)
        if settings.precheck:
            validate(problem)
    except InvalidRequest as exc:
        # The base request is a field of the body: name it as such (request.start, ...).
        raise type(exc)(f"request.{exc.field}", exc.reason) from None
    # As for jobs: the key's request is the whole document, defaults filled in.
    canonical = json.dumps(margin_request.model_dump(mode="json"), sort_keys=True)
    digest = hashlib.sha256(canonical.encode()).hexdigest()
    disk_full.ensure_free_space(settings)  # 507 below the free-space floor
    low, high = margin_request.resolved_range()
    try:
        record, created = store.submit_margin(
            json.dumps(margin_request.model_dump(mode="json", exclude_unset=True)),
            low,
            high,
            margin_request.resolved_precision(),
            margin_request.levels,
            _parallel(settings, scheduler),
            digest,
            idempotency_key,
            settings.max_queue,
        )
    except QueueFull:
        raise queue_full(settings) from None
    except IdempotencyConflict:
        raise key_reused() from None
    if created:
        coordinator.notify()
    response.headers["Location"] = f"/v1/margins/{record.id}"
    return margin_view(store, record)


@router.get(
    "",
    summary="List margins, newest first",
    responses={422: {"model": ValidationErrorResponse, "description": "Invalid query."}},
)
def list_margins(
    store: StoreDep,
    settings: SettingsDep,
    limit: PageLimit = None,
    cursor: PageCursor = None,
    status: Annotated[JobStatus | None, Query(description="Only margins in this state.")] = None,
) -> MarginList:
    records, next_cursor = list_page(
        lambda n, before: store.margin_page(n, before, status),
        limit or settings.page_size,
        cursor,
        MARGINS_CURSOR,
    )
    return MarginList(margins=[margin_view(store, r) for r in records], next_cursor=next_cursor)


@router.get("/{margin_id}", summary="A margin's state, probes and report", responses=_NOT_FOUND)
def get_margin(margin_id: ResourceId, store: StoreDep) -> Margin:
    return margin_view(store, _find(store, margin_id))


@router.post(
    "/{margin_id}/cancel",
    summary="Cancel a margin and its queued or running probe jobs",
    responses={
        **_NOT_FOUND,
        409: {"model": ErrorResponse, "description": "The margin had already finished."},
    },
)
def cancel_margin(margin_id: ResourceId, store: StoreDep, scheduler: SchedulerDep) -> Margin:
    key = canonical_id(margin_id)
    record, before = store.cancel_margin(key) if key else (None, None)
    if record is None:
        raise not_found("margin", margin_id)
    if before in (JobStatus.succeeded, JobStatus.failed):
        raise HTTPException(status_code=409, detail=f"the margin has already {before.value}")
    scheduler.notify()  # the workers of its running probe jobs are stopped within a tick
    return margin_view(store, record)


@router.get(
    "/{margin_id}/plot.svg",
    summary="Exchanges and bound against the varied parameter, ranges shaded",
    response_model=None,
    response_class=Response,  # media types are documented per status code
    responses={
        200: {"content": {"image/svg+xml": {"schema": {"type": "string"}}}, "description": "SVG."},
        **_NOT_FOUND,
        409: {"model": ErrorResponse, "description": "The margin has not succeeded (yet)."},
    },
)
def get_plot(margin_id: ResourceId, store: StoreDep) -> Response:
    """Drawn from the stored report on every request (a small picture; no file to keep)."""
    from service.archive.margin_plot import render_margin_svg

    record = _find(store, margin_id)
    if record.status != JobStatus.succeeded or record.report is None:
        raise HTTPException(status_code=409, detail=_not_ready(record))
    svg = render_margin_svg(json.loads(record.report))
    return Response(svg, media_type="image/svg+xml")


# --- helpers ------------------------------------------------------------------------------


def margin_view(store: JobStore, record: MarginRecord) -> Margin:
    """The API view of a stored margin and its probes so far."""
    spec = MarginRequest.model_validate_json(record.request)
    base = f"/v1/margins/{record.id}"
    report = None
    if record.status == JobStatus.succeeded and record.report is not None:
        report = MarginReport.model_validate_json(record.report)
    reported = {p.value: p for p in report.probes} if report else {}
    probes = []
    for probe in store.margin_probes(record.id):
        answer = probe_answer(store, probe)
        job = answer.job
        gone = probe.job_id is not None and job is None
        if gone and probe.value in reported:
            # Retention deleted the finished margin's probe job before the margin itself
            # (a job's age counts from its own finish): the report still has its answer.
            answer = ProbeAnswer(reported[probe.value].status, _SWEPT, None)
        links = None
        if probe.job_id is not None:
            job_url = f"/v1/jobs/{probe.job_id}"
            links = MarginProbeLinks(
                job=job_url, plan=f"{job_url}/plan", archive=f"{job_url}/archive.mcap"
            )
        probes.append(
            MarginProbeState(
                value=probe.value,
                round=probe.round,
                job_id=UUID(probe.job_id) if probe.job_id else None,
                job_status=job.status if job else None,
                answer=answer.answer,
                exchanges=_exchanges(answer, reported.get(probe.value)),
                reason=answer.reason,
                links=links,
            )
        )
    return Margin(
        id=UUID(record.id),
        status=record.status,
        vary=spec.vary,
        range=(record.low, record.high),
        precision=record.precision,
        levels=record.levels,
        parallel=record.parallel,
        created_at=_time(record.created_at),
        started_at=_time(record.started_at) if record.started_at else None,
        finished_at=_time(record.finished_at) if record.finished_at else None,
        error=record.error,
        probes=probes,
        report=report,
        links=MarginLinks(self=base, cancel=f"{base}/cancel", plot=f"{base}/plot.svg"),
    )


_SWEPT = "the probe's plan job was deleted by retention; the answer is the report's"


def _exchanges(answer: ProbeAnswer, reported: Probe | None) -> int | None:
    if answer.answer != "found":
        return None
    if answer.job is not None:
        return answer.job.exchanges
    return reported.exchanges if reported is not None else None


def _parallel(settings: Settings, scheduler: SchedulerDep) -> int:
    """Probes per round: the local pool's size, or the Dask cluster's workers right now."""
    if not settings.uses_dask:
        return settings.workers
    return max(1, sum(1 for w in scheduler.executor.workers() if w.alive))


def _find(store: JobStore, margin_id: str) -> MarginRecord:
    key = canonical_id(margin_id)
    record = store.get_margin(key) if key else None
    if record is None:
        raise not_found("margin", margin_id)
    return record


def _not_ready(record: MarginRecord) -> str:
    if not record.status.finished:
        return f"the margin is {record.status.value}; its plot is available once it has succeeded"
    reason = f": {record.error}" if record.error else ""
    return f"the margin {record.status.value}{reason}; it has no plot"


def _time(seconds: float) -> datetime:
    return datetime.fromtimestamp(seconds, tz=UTC)
