"""Jobs of the HTTP service: one planning request, its state, progress and summary."""

from __future__ import annotations

from datetime import datetime
from enum import StrEnum
from typing import Literal
from uuid import UUID

from pydantic import BaseModel, ConfigDict, Field


class JobStatus(StrEnum):
    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    failed = "failed"
    canceled = "canceled"

    @property
    def finished(self) -> bool:
        return self in (JobStatus.succeeded, JobStatus.failed, JobStatus.canceled)


class Progress(BaseModel):
    """The pipeline's current stage and the fraction of the whole run done, in [0, 1]."""

    model_config = ConfigDict(extra="forbid")

    stage: str = Field(examples=["cubes"])
    fraction: float = Field(ge=0.0, le=1.0)


class AttemptOutcome(StrEnum):
    """How one attempt at a job ended."""

    succeeded = "succeeded"
    failed = "failed"  # the planner raised (bad input found late, solver failure, ...)
    crashed = "crashed"  # the worker process died (or the cluster's workers kept dying)
    lost = "lost"  # a Dask worker was lost; the cluster ran the attempt again on another one
    canceled = "canceled"
    timed_out = "timed_out"  # stopped at the job's time limit
    requeued = "requeued"  # the server stopped or restarted while it ran: it runs again


class Attempt(BaseModel):
    """One run of a job on one worker; ``outcome`` is null while it runs."""

    model_config = ConfigDict(extra="forbid")

    attempt: int = Field(ge=1, description="The job's attempt number (as in the archive).")
    worker: str | None = Field(
        description="pid@host of a local worker, or the Dask worker's address; null until known.",
        examples=["4242@planner-1", "tcp://10.0.0.7:40123"],
    )
    started_at: datetime
    finished_at: datetime | None
    outcome: AttemptOutcome | None
    error: str | None = Field(description="Why it did not succeed.")


class JobResult(BaseModel):
    """Summary of a succeeded job; the whole plan is at ``/v1/jobs/{id}/plan``."""

    model_config = ConfigDict(extra="forbid")

    status: Literal["found", "no_path", "undecided"]
    exchanges: int | None = Field(ge=0)


class JobLinks(BaseModel):
    """Where a job's resources are; ``svg`` (its plan picture) and ``view`` (the HTML page) once
    it has succeeded, null before (and for a job that did not succeed)."""

    model_config = ConfigDict(extra="forbid")

    self: str
    plan: str
    archive: str
    cancel: str
    svg: str | None = None
    view: str | None = None


class Job(BaseModel):
    """A planning job. ``result`` is set once it succeeded (a search with no path succeeds)."""

    model_config = ConfigDict(extra="forbid")

    id: UUID
    status: JobStatus
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    progress: Progress
    error: str | None = Field(description="Why the job failed or was canceled.")
    result: JobResult | None
    attempts: int = Field(ge=0, description="How many times a worker started this job.")
    links: JobLinks
    attempt_log: list[Attempt] = Field(
        default_factory=list,
        description="Every run of the job, oldest first: worker, times, outcome, error. A rerun "
        "on the cluster after a lost worker is a second entry with the same attempt number.",
    )


class JobList(BaseModel):
    """A page of jobs, newest first; pass ``next_cursor`` as ``cursor`` for the next page."""

    model_config = ConfigDict(extra="forbid")

    jobs: list[Job]
    next_cursor: str | None = Field(description="Cursor of the next page; null on the last one.")
