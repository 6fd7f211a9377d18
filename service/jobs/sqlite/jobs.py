"""The jobs table is the queue: a job is committed as ``queued`` before ``POST /v1/jobs``
answers, the scheduler claims the oldest queued job, and on start-up every ``running`` job (whose
server died) goes back to ``queued``. Every update made on behalf of a worker names the attempt it
belongs to, so a late message from a stopped attempt cannot overwrite a newer state."""

from __future__ import annotations

import sqlite3
import time
import uuid
from collections.abc import Callable
from typing import Protocol, TypeVar

from schemas.jobs import AttemptOutcome, JobStatus
from service.jobs.sqlite.attempts import close_runs
from service.jobs.sqlite.database import Database
from service.jobs.sqlite.records import (
    JOB_COLUMNS,
    IdempotencyConflict,
    JobRecord,
    QueueFull,
    job_record,
)


class JobQueries(Database):
    """Jobs as requests (create, read, cancel) and as the scheduler moves them between states."""

    def _one(self, sql: str, args: tuple[object, ...] = ()) -> JobRecord | None:
        rows = self._read(sql, args)
        return job_record(rows[0]) if rows else None

    # --- requests -------------------------------------------------------------------------

    def create(
        self, request: str, request_hash: str, idempotency_key: str | None, max_queue: int
    ) -> tuple[JobRecord, bool]:
        """Insert a queued job; returns (job, created).

        With an ``idempotency_key`` already used for the same request, returns that job and
        False. Raises IdempotencyConflict if the key was used for another request, QueueFull if
        ``max_queue`` jobs are already queued.
        """
        with self._tx(durable=True) as db:
            first = replayed(
                db, f"SELECT {JOB_COLUMNS} FROM jobs", job_record, idempotency_key, request_hash
            )
            if first is not None:
                return first, False
            check_queue(db, max_queue)
            job_id = str(uuid.uuid4())
            db.execute(
                "INSERT INTO jobs (id, status, request, request_hash, idempotency_key, created_at)"
                " VALUES (?, 'queued', ?, ?, ?, ?)",
                (job_id, request, request_hash, idempotency_key, time.time()),
            )
            row = db.execute(f"SELECT {JOB_COLUMNS} FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return job_record(row), True

    def get(self, job_id: str) -> JobRecord | None:
        return self._one(f"SELECT {JOB_COLUMNS} FROM jobs WHERE id = ?", (job_id,))

    def page(
        self, limit: int, before_seq: int | None = None, status: JobStatus | None = None
    ) -> list[JobRecord]:
        """Up to ``limit`` jobs newest first, optionally only those older than ``before_seq``."""
        return [job_record(r) for r in self._page("jobs", JOB_COLUMNS, limit, before_seq, status)]

    def cancel(self, job_id: str) -> tuple[JobRecord | None, JobStatus | None]:
        """Mark a queued or running job canceled; returns (job after, status before)."""
        with self._tx(durable=True) as db:
            row = db.execute(f"SELECT {JOB_COLUMNS} FROM jobs WHERE id = ?", (job_id,)).fetchone()
            if row is None:
                return None, None
            before = job_record(row).status
            if not before.finished:
                db.execute(
                    "UPDATE jobs SET status = 'canceled', finished_at = ?, error = ?,"
                    " stage = 'canceled' WHERE id = ?",
                    (time.time(), "canceled on request", job_id),
                )
                self._ended(
                    AttemptOutcome.canceled,
                    close_runs(db, job_id, None, AttemptOutcome.canceled, "canceled on request"),
                )
            row = db.execute(f"SELECT {JOB_COLUMNS} FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return job_record(row), before

    # --- scheduler ------------------------------------------------------------------------

    def recover(self) -> int:
        """Put every ``running`` job back in the queue (its server died); returns how many."""
        with self._tx() as db:
            ended = db.execute(
                "UPDATE attempts SET outcome = ?, finished_at = ?, error = ? WHERE outcome IS NULL"
                " AND job_id IN (SELECT id FROM jobs WHERE status = 'running')",
                (AttemptOutcome.requeued.value, time.time(), "the server stopped while it ran"),
            )
            self._ended(AttemptOutcome.requeued, ended.rowcount)
            cur = db.execute(
                "UPDATE jobs SET status = 'queued', started_at = NULL, stage = 'queued',"
                " fraction = 0 WHERE status = 'running'"
            )
            return cur.rowcount

    def running(self) -> list[tuple[str, int]]:
        """(id, attempt) of every job marked running."""
        rows = self._read("SELECT id, attempts FROM jobs WHERE status = 'running'")
        return [(str(i), int(str(a))) for i, a in rows]

    def claim_next(self) -> JobRecord | None:
        """Mark the oldest queued job running (a new attempt) and return it."""
        with self._tx() as db:
            row = db.execute(
                "UPDATE jobs SET status = 'running', started_at = ?, attempts = attempts + 1,"
                " stage = 'starting', fraction = 0 WHERE seq = (SELECT seq FROM jobs"
                " WHERE status = 'queued' ORDER BY seq LIMIT 1)"
                f" RETURNING {JOB_COLUMNS}",
                (time.time(),),
            ).fetchone()
            if row is not None:
                job = job_record(row)
                db.execute(
                    "INSERT INTO attempts (job_id, attempt, started_at) VALUES (?, ?, ?)",
                    (job.id, job.attempts, job.started_at),
                )
        return job_record(row) if row else None

    def set_progress(self, job_id: str, attempt: int, stage: str, fraction: float) -> None:
        with self._tx() as db:
            db.execute(
                "UPDATE jobs SET stage = ?, fraction = ? WHERE id = ? AND attempts = ?"
                " AND status = 'running'",
                (stage, min(1.0, max(0.0, fraction)), job_id, attempt),
            )

    def succeed(
        self,
        job_id: str,
        attempt: int,
        result_status: str,
        exchanges: int | None,
        archive_error: str | None = None,
        mode: str | None = None,
        planning_seconds: float | None = None,
    ) -> bool:
        """Mark the attempt succeeded; ``mode`` and ``planning_seconds`` go to its attempt row."""
        with self._tx() as db:
            cur = db.execute(
                "UPDATE jobs SET status = 'succeeded', finished_at = ?, stage = 'done',"
                " fraction = 1, result_status = ?, exchanges = ?, error = NULL,"
                " archive_error = ? WHERE id = ? AND attempts = ? AND status = 'running'",
                (time.time(), result_status, exchanges, archive_error, job_id, attempt),
            )
            if cur.rowcount == 1:
                n = close_runs(db, job_id, attempt, AttemptOutcome.succeeded, None)
                self._ended(AttemptOutcome.succeeded, n, mode, planning_seconds)
                db.execute(
                    "UPDATE attempts SET mode = ?, planning_seconds = ? WHERE seq = (SELECT"
                    " MAX(seq) FROM attempts WHERE job_id = ? AND attempt = ?)",
                    (mode, planning_seconds, job_id, attempt),
                )
            return cur.rowcount == 1

    def fail(
        self,
        job_id: str,
        attempt: int,
        error: str,
        crashed: bool = False,
        outcome: AttemptOutcome | None = None,
    ) -> bool:
        """Mark the attempt failed; its attempt row's outcome is ``outcome`` (default: crashed
        or failed)."""
        with self._tx() as db:
            cur = db.execute(
                "UPDATE jobs SET status = 'failed', finished_at = ?, stage = 'failed', error = ?,"
                " crashes = crashes + ? WHERE id = ? AND attempts = ? AND status = 'running'",
                (time.time(), error, int(crashed), job_id, attempt),
            )
            if cur.rowcount == 1:
                default = AttemptOutcome.crashed if crashed else AttemptOutcome.failed
                ended = outcome or default
                self._ended(ended, close_runs(db, job_id, attempt, ended, error))
            return cur.rowcount == 1

    def retry(self, job_id: str, attempt: int, error: str) -> bool:
        """Requeue a running job whose worker died (it keeps its place in the queue)."""
        with self._tx() as db:
            cur = db.execute(
                "UPDATE jobs SET status = 'queued', started_at = NULL, stage = 'queued',"
                " fraction = 0, error = ?, crashes = crashes + 1"
                " WHERE id = ? AND attempts = ? AND status = 'running'",
                (error, job_id, attempt),
            )
            if cur.rowcount == 1:
                n = close_runs(db, job_id, attempt, AttemptOutcome.crashed, error)
                self._ended(AttemptOutcome.crashed, n)
            return cur.rowcount == 1

    def requeue(
        self, job_id: str, attempt: int, reason: str = "the server stopped while it ran"
    ) -> bool:
        """Return a running job to the queue without blame (e.g. at shutdown)."""
        with self._tx() as db:
            cur = db.execute(
                "UPDATE jobs SET status = 'queued', started_at = NULL, stage = 'queued',"
                " fraction = 0 WHERE id = ? AND attempts = ? AND status = 'running'",
                (job_id, attempt),
            )
            if cur.rowcount == 1:
                n = close_runs(db, job_id, attempt, AttemptOutcome.requeued, reason)
                self._ended(AttemptOutcome.requeued, n)
            return cur.rowcount == 1


class _Keyed(Protocol):
    @property
    def request_hash(self) -> str | None: ...


Keyed = TypeVar("Keyed", bound=_Keyed)


def replayed(
    db: sqlite3.Connection,
    select: str,
    record_of: Callable[[tuple[object, ...]], Keyed],
    idempotency_key: str | None,
    request_hash: str | None,
) -> Keyed | None:
    """The job or margin an Idempotency-Key was first used for (``select``: its table's
    SELECT ... FROM), None for no key or a new one; IdempotencyConflict when the key was used
    for another request."""
    if idempotency_key is None:
        return None
    row = db.execute(f"{select} WHERE idempotency_key = ?", (idempotency_key,)).fetchone()
    if row is None:
        return None
    first = record_of(row)
    if first.request_hash != request_hash:
        raise IdempotencyConflict(idempotency_key)
    return first


def check_queue(db: sqlite3.Connection, max_queue: int) -> None:
    """QueueFull when ``max_queue`` jobs are already queued."""
    (queued,) = db.execute("SELECT COUNT(*) FROM jobs WHERE status = 'queued'").fetchone()
    if queued >= max_queue:
        raise QueueFull(queued)
