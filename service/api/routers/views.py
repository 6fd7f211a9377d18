"""Pictures of a succeeded job: ``/v1/jobs/{id}/plan.svg`` and the HTML page ``/v1/jobs/{id}/view``.

The SVG is drawn on first request (in a worker thread, not the event loop) from the stored
request and plan, then kept beside them in the job's directory. The page embeds the picture
(inline SVG), so a saved copy of the page is whole.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from fastapi import APIRouter, HTTPException, Response
from fastapi.responses import FileResponse, HTMLResponse

from schemas.http import ErrorResponse
from schemas.jobs import JobStatus
from service.api.deps import SchedulerDep, StoreDep
from service.api.params import ResourceId, canonical_id, not_found
from service.atomic import job_folder, write_bytes_atomic
from service.datadir import PLAN_FILE
from service.jobs.store import JobRecord

router = APIRouter(prefix="/v1/jobs", tags=["views"])

SVG_FILE = "plan.svg"
_ERRORS: dict[int | str, dict[str, Any]] = {
    404: {"model": ErrorResponse, "description": "No job with this id."},
    409: {"model": ErrorResponse, "description": "The job has not succeeded (yet)."},
}


@router.get(
    "/{job_id}/plan.svg",
    summary="A picture of the plan",
    response_model=None,
    response_class=FileResponse,
    responses={
        200: {"content": {"image/svg+xml": {"schema": {"type": "string"}}}, "description": "SVG."},
        **_ERRORS,
    },
)
def get_plan_svg(job_id: ResourceId, store: StoreDep, scheduler: SchedulerDep) -> FileResponse:
    record, plan_path = _succeeded(store, scheduler, job_id)
    return FileResponse(_drawn(record, plan_path), media_type="image/svg+xml")


def _drawn(record: JobRecord, plan_path: Path) -> Path:
    """The job's ``plan.svg``, drawn and stored the first time it is asked for."""
    svg_path = plan_path.with_name(SVG_FILE)
    if not svg_path.is_file():
        from service.archive.svg import render_plan_svg

        result = json.loads(plan_path.read_text(encoding="utf-8"))
        svg = render_plan_svg(json.loads(record.request), result)
        write_bytes_atomic(job_folder(svg_path.parent) / SVG_FILE, svg.encode("utf-8"))
    return svg_path


@router.get(
    "/{job_id}/view",
    summary="An HTML page showing the plan step by step",
    response_model=None,
    response_class=Response,  # media types are documented per status code
    responses={
        200: {"content": {"text/html": {"schema": {"type": "string"}}}, "description": "HTML."},
        **_ERRORS,
    },
)
def get_view(job_id: ResourceId, store: StoreDep, scheduler: SchedulerDep) -> HTMLResponse:
    from service.archive.view import render_view_html

    record, plan_path = _succeeded(store, scheduler, job_id)
    result = json.loads(plan_path.read_text(encoding="utf-8"))
    svg = _drawn(record, plan_path).read_text(encoding="utf-8")
    return HTMLResponse(render_view_html(record.id, result, svg))


def _succeeded(store: StoreDep, scheduler: SchedulerDep, job_id: str) -> tuple[JobRecord, Path]:
    key = canonical_id(job_id)
    record = store.get(key) if key else None
    if record is None:
        raise not_found("job", job_id)
    path = scheduler.job_dir(record.id) / PLAN_FILE
    if record.status != JobStatus.succeeded or not path.is_file():
        state = record.status.value
        raise HTTPException(status_code=409, detail=f"the job is {state}; no plan to show")
    return record, path
