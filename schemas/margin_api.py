"""Design margins over HTTP: the ``/v1/margins`` view of a margin and its probes.

The request body is :class:`schemas.margin.MarginRequest` and the finished answer a
:class:`schemas.margin.MarginReport`, the same documents as ``pcg margin``'s; this module only
adds the service's state around them (status, times, the probes' plan jobs and links).
"""

from __future__ import annotations

from datetime import datetime
from uuid import UUID

from pydantic import BaseModel, ConfigDict, Field

from schemas.jobs import JobStatus
from schemas.margin import MarginParameter, MarginReport, ProbeStatus

_STRICT = ConfigDict(extra="forbid")


class MarginProbeLinks(BaseModel):
    """The probe's plan job and its plan and archive (409 until the job has succeeded)."""

    model_config = _STRICT

    job: str
    plan: str
    archive: str


class MarginProbeState(BaseModel):
    """One probe so far: a value, the plan job planning it and, once that job finished, the
    certified answer."""

    model_config = _STRICT

    value: float = Field(description="The value of the varied request field.")
    round: int = Field(ge=0, description="The bisection round that asked for it (0: levels).")
    job_id: UUID | None = Field(
        description="The probe's plan job (an ordinary job of /v1/jobs); null while the job "
        "is not created yet (a full queue), or when the request was refused."
    )
    job_status: JobStatus | None = Field(description="The plan job's status.")
    answer: ProbeStatus | None = Field(
        description="found, no_path or undecided once the job has finished; a job that failed "
        "or was canceled makes the value undecided, a refused request no_path."
    )
    exchanges: int | None = Field(description="The gait's exchanges (answer found).")
    reason: str | None = Field(
        description="Why the answer is undecided without a planning answer (the job's "
        "error), or why the request was refused (its infeasible start or target)."
    )
    links: MarginProbeLinks | None = Field(description="Null when no job was created.")


class MarginLinks(BaseModel):
    model_config = _STRICT

    self: str
    cancel: str
    plot: str


class Margin(BaseModel):
    """A design margin: how far one request field can vary before the design breaks.

    ``report`` is set once the margin has succeeded; ``probes`` lists every probe so far.
    """

    model_config = _STRICT

    id: UUID
    status: JobStatus
    vary: MarginParameter
    range: tuple[float, float] = Field(description="[low, high] probed (the default resolved).")
    precision: float = Field(gt=0, description="Bracket width (the default resolved).")
    levels: int = Field(ge=2)
    parallel: int = Field(
        ge=1, description="Probes planned side by side per round (the service's workers)."
    )
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    error: str | None = Field(description="Why the margin failed or was canceled.")
    probes: list[MarginProbeState] = Field(description="In the order they were asked for.")
    report: MarginReport | None = Field(description="The finished margin's report.")
    links: MarginLinks


class MarginList(BaseModel):
    """A page of margins, newest first; pass ``next_cursor`` as ``cursor`` for the next page
    (as :class:`schemas.jobs.JobList`)."""

    model_config = _STRICT

    margins: list[Margin]
    next_cursor: str | None = Field(description="Cursor of the next page; null on the last one.")
