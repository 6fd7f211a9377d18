"""The rows the job store hands out, its errors, and how a row becomes a record."""

from __future__ import annotations

from dataclasses import dataclass

from schemas.jobs import AttemptOutcome, JobStatus


def _sql_list(statuses: list[JobStatus]) -> str:
    return ", ".join(f"'{status.value}'" for status in statuses)


FINISHED_SQL = _sql_list([status for status in JobStatus if status.finished])
"""``JobStatus.finished`` as an SQL IN-list: ``'succeeded', 'failed', 'canceled'``."""
ACTIVE_SQL = _sql_list([status for status in JobStatus if not status.finished])
"""The states before a final one as an SQL IN-list: ``'queued', 'running'``."""

JOB_COLUMNS = (
    "seq, id, status, request, request_hash, idempotency_key, created_at, started_at, "
    "finished_at, stage, fraction, error, result_status, exchanges, attempts, crashes, "
    "archive_error"
)
MARGIN_COLUMNS = (
    "seq, id, status, request, low, high, precision, levels, parallel, created_at, started_at, "
    "finished_at, error, report, request_hash, idempotency_key"
)


@dataclass(frozen=True)
class AttemptRecord:
    """One row of the attempts table; times are Unix seconds."""

    job_id: str
    attempt: int
    worker: str | None
    started_at: float
    finished_at: float | None
    outcome: AttemptOutcome | None
    error: str | None


@dataclass(frozen=True)
class AttemptEnded:
    """Runs of jobs that ended in one committed transaction with one outcome (what the server's
    counters count); ``mode`` and ``planning_seconds`` of a succeeded attempt."""

    outcome: AttemptOutcome
    count: int
    mode: str | None = None
    planning_seconds: float | None = None


@dataclass(frozen=True)
class PlanningTimes:
    """Planning seconds of the succeeded attempts of one mode, as a cumulative histogram."""

    buckets: list[tuple[float, int]]  # (upper bound, attempts that took at most that)
    count: int
    total: float


@dataclass(frozen=True)
class JobRecord:
    """One row of the jobs table; times are Unix seconds."""

    seq: int
    id: str
    status: JobStatus
    request: str
    request_hash: str
    idempotency_key: str | None
    created_at: float
    started_at: float | None
    finished_at: float | None
    stage: str
    fraction: float
    error: str | None
    result_status: str | None
    exchanges: int | None
    attempts: int
    crashes: int
    archive_error: str | None


@dataclass(frozen=True)
class MarginRecord:
    """One row of the margins table: the range and precision as resolved at submission, the
    probes planned per round (``parallel``); ``report`` is the MarginReport JSON once done."""

    seq: int
    id: str
    status: JobStatus
    request: str
    low: float
    high: float
    precision: float
    levels: int
    parallel: int
    created_at: float
    started_at: float | None
    finished_at: float | None
    error: str | None
    report: str | None
    request_hash: str | None
    idempotency_key: str | None


@dataclass(frozen=True)
class ProbeRecord:
    """One probe of a margin: the value, the round that asked for it and its plan job (None
    until the job is created), or why the probe's request was refused without a job (its
    start or target posture is infeasible at this value)."""

    value: float
    round: int
    job_id: str | None
    refused: str | None


class QueueFull(Exception):
    """The number of queued jobs reached the configured maximum."""


class IdempotencyConflict(Exception):
    """An Idempotency-Key was reused with a different request body."""


class DataDirInUse(RuntimeError):
    """Another server process already serves this data directory."""


def job_record(row: tuple[object, ...]) -> JobRecord:
    values = list(row)
    values[2] = JobStatus(str(values[2]))
    return JobRecord(*values)  # type: ignore[arg-type]  # columns match the fields in order


def margin_record(row: tuple[object, ...]) -> MarginRecord:
    values = list(row)
    values[2] = JobStatus(str(values[2]))
    return MarginRecord(*values)  # type: ignore[arg-type]  # columns match the fields in order


def attempt_record(row: tuple[object, ...]) -> AttemptRecord:
    job_id, attempt, worker, started, finished, outcome, error = row
    return AttemptRecord(
        str(job_id),
        int(str(attempt)),
        None if worker is None else str(worker),
        float(str(started)),
        None if finished is None else float(str(finished)),
        None if outcome is None else AttemptOutcome(str(outcome)),
        None if error is None else str(error),
    )


def probe_record(row: tuple[object, ...]) -> ProbeRecord:
    value, round_, job_id, refused = row
    return ProbeRecord(
        float(str(value)),
        int(str(round_)),
        None if job_id is None else str(job_id),
        None if refused is None else str(refused),
    )
