"""Bodies of the HTTP service other than jobs: errors, health, workers."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class ErrorResponse(BaseModel):
    """Every 4xx answer except 422: ``{"detail": "what went wrong"}``."""

    model_config = ConfigDict(extra="forbid")

    detail: str


class FieldErrorItem(BaseModel):
    """One invalid field: ``field`` is a dotted path such as ``tunnel.walls[2].start[0]``."""

    model_config = ConfigDict(extra="forbid")

    loc: list[str | int] = Field(description="Location: body, query, path or header, then keys.")
    field: str = Field(description="The field as a dotted path with [index] for list items.")
    msg: str = Field(description="Why the value is invalid.")
    type: str = Field(description="Machine-readable error type.")


class ValidationErrorResponse(BaseModel):
    """422: the request is invalid; one item per invalid field."""

    model_config = ConfigDict(extra="forbid")

    detail: list[FieldErrorItem]


class WorkerCounts(BaseModel):
    model_config = ConfigDict(extra="forbid")

    total: int = Field(ge=0)
    alive: int = Field(ge=0)
    busy: int = Field(ge=0)


class DiskSpace(BaseModel):
    """Free space of the data directory against the floor below which jobs are refused (507)."""

    model_config = ConfigDict(extra="forbid")

    free_bytes: int = Field(ge=0)
    min_free_bytes: int = Field(ge=0, description="PCG_MIN_FREE_BYTES (0 = no floor).")


class Health(BaseModel):
    """Liveness: ``ok`` when the scheduler runs, at least one worker is alive and the data
    directory has at least ``min_free_bytes`` free; otherwise ``degraded``, with ``reason``."""

    model_config = ConfigDict(extra="forbid")

    status: Literal["ok", "degraded"]
    workers: WorkerCounts
    queued: int = Field(ge=0)
    running: int = Field(ge=0)
    reason: str | None = Field(default=None, description="Why the status is degraded.")
    disk: DiskSpace | None = Field(default=None, description="Free space of the data dir.")


class WorkerStatus(BaseModel):
    model_config = ConfigDict(extra="forbid")

    pid: int | None = Field(description="OS process id (null while being replaced).")
    alive: bool
    job_id: str | None = Field(description="The job it is running, if any.")
    started_at: float = Field(description="Unix time the process was started.")
    address: str | None = Field(
        default=None, description="The Dask worker's address (cluster executor only)."
    )


class WorkerList(BaseModel):
    """The worker processes of the pool."""

    model_config = ConfigDict(extra="forbid")

    workers: list[WorkerStatus]
