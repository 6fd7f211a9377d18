"""The job store: one SQLite database (WAL) under the data directory.

The database is the queue: a job is committed as ``queued`` before ``POST /v1/jobs`` answers, the
scheduler claims the oldest queued job, and on start-up every ``running`` job (whose server died)
goes back to ``queued``. Every update made on behalf of a worker names the attempt it belongs to,
so a late message from a stopped attempt cannot overwrite a newer state.

One connection guarded by a lock serves every thread; each statement is a short transaction.
"""

from __future__ import annotations

import fcntl
import os
import sqlite3
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from schemas.jobs import JobStatus

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    status TEXT NOT NULL,
    request TEXT NOT NULL,
    request_hash TEXT NOT NULL,
    idempotency_key TEXT UNIQUE,
    created_at REAL NOT NULL,
    started_at REAL,
    finished_at REAL,
    stage TEXT NOT NULL DEFAULT 'queued',
    fraction REAL NOT NULL DEFAULT 0,
    error TEXT,
    result_status TEXT,
    exchanges INTEGER,
    attempts INTEGER NOT NULL DEFAULT 0,
    crashes INTEGER NOT NULL DEFAULT 0,
    archive_error TEXT
);
CREATE INDEX IF NOT EXISTS jobs_by_status ON jobs (status, seq);
"""

_COLUMNS = (
    "seq, id, status, request, request_hash, idempotency_key, created_at, started_at, "
    "finished_at, stage, fraction, error, result_status, exchanges, attempts, crashes, "
    "archive_error"
)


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


class QueueFull(Exception):
    """The number of queued jobs reached the configured maximum."""


class IdempotencyConflict(Exception):
    """An Idempotency-Key was reused with a different request body."""


class DataDirInUse(RuntimeError):
    """Another server process already serves this data directory."""


class JobStore:
    """Thread-safe access to the jobs table of ``<data_dir>/jobs.sqlite3``.

    One server per data directory: the store holds an exclusive ``flock`` on ``<db>.lock``
    (released by the kernel when the process dies, even by SIGKILL), because the scheduler
    treats every ``running`` row as its own.
    """

    def __init__(self, path: Path, exclusive: bool = True) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        # ``exclusive=False`` (``pcg gc`` beside a running server) skips the lock: it only
        # deletes finished jobs, which the server never touches again.
        self._lockfile: int | None = None
        if exclusive:
            self._lockfile = os.open(path.with_name(path.name + ".lock"), os.O_RDWR | os.O_CREAT)
            try:
                fcntl.flock(self._lockfile, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(self._lockfile)
                raise DataDirInUse(f"another pcg server is using {path.parent}") from None
        # One writer connection and one reader: in WAL mode readers never wait for a commit
        # (and its fsync), so status requests stay fast while workers report progress.
        self._lock = threading.Lock()
        self._db = _connect(path)
        self._db.execute("PRAGMA journal_mode=WAL")
        # NORMAL survives a killed server (the WAL is in the OS's hands); commits that accept
        # or cancel a job switch to FULL so that they also survive a power loss.
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.executescript(_SCHEMA)
        self._read_lock = threading.Lock()
        self._reader = _connect(path)

    def close(self) -> None:
        with self._lock, self._read_lock:
            self._reader.close()
            self._db.close()
        if self._lockfile is not None:
            os.close(self._lockfile)  # releases the flock

    @contextmanager
    def _tx(self, durable: bool = False) -> Iterator[sqlite3.Connection]:
        with self._lock:
            if durable:
                self._db.execute("PRAGMA synchronous=FULL")
            try:
                self._db.execute("BEGIN IMMEDIATE")
                try:
                    yield self._db
                except BaseException:
                    self._db.execute("ROLLBACK")
                    raise
                self._db.execute("COMMIT")
            finally:
                if durable:
                    self._db.execute("PRAGMA synchronous=NORMAL")

    def _read(self, sql: str, args: tuple[object, ...] = ()) -> list[tuple[object, ...]]:
        with self._read_lock:
            rows: list[tuple[object, ...]] = self._reader.execute(sql, args).fetchall()
        return rows

    def _one(self, sql: str, args: tuple[object, ...] = ()) -> JobRecord | None:
        rows = self._read(sql, args)
        return _record(rows[0]) if rows else None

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
            if idempotency_key is not None:
                row = db.execute(
                    f"SELECT {_COLUMNS} FROM jobs WHERE idempotency_key = ?", (idempotency_key,)
                ).fetchone()
                if row:
                    job = _record(row)
                    if job.request_hash != request_hash:
                        raise IdempotencyConflict(idempotency_key)
                    return job, False
            (queued,) = db.execute("SELECT COUNT(*) FROM jobs WHERE status = 'queued'").fetchone()
            if queued >= max_queue:
                raise QueueFull(queued)
            job_id = str(uuid.uuid4())
            db.execute(
                "INSERT INTO jobs (id, status, request, request_hash, idempotency_key, created_at)"
                " VALUES (?, 'queued', ?, ?, ?, ?)",
                (job_id, request, request_hash, idempotency_key, time.time()),
            )
            row = db.execute(f"SELECT {_COLUMNS} FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return _record(row), True

    def get(self, job_id: str) -> JobRecord | None:
        return self._one(f"SELECT {_COLUMNS} FROM jobs WHERE id = ?", (job_id,))

    def page(
        self, limit: int, before_seq: int | None = None, status: JobStatus | None = None
    ) -> list[JobRecord]:
        """Up to ``limit`` jobs newest first, optionally only those older than ``before_seq``."""
        where: list[str] = []
        args: list[object] = []
        if before_seq is not None:
            where.append("seq < ?")
            args.append(before_seq)
        if status is not None:
            where.append("status = ?")
            args.append(status.value)
        clause = f"WHERE {' AND '.join(where)}" if where else ""
        rows = self._read(
            f"SELECT {_COLUMNS} FROM jobs {clause} ORDER BY seq DESC LIMIT ?", (*args, limit)
        )
        return [_record(r) for r in rows]

    def counts(self) -> dict[str, int]:
        rows = self._read("SELECT status, COUNT(*) FROM jobs GROUP BY status")
        return {s.value: 0 for s in JobStatus} | {str(k): int(str(v)) for k, v in rows}

    def cancel(self, job_id: str) -> tuple[JobRecord | None, JobStatus | None]:
        """Mark a queued or running job canceled; returns (job after, status before)."""
        with self._tx(durable=True) as db:
            row = db.execute(f"SELECT {_COLUMNS} FROM jobs WHERE id = ?", (job_id,)).fetchone()
            if row is None:
                return None, None
            before = _record(row).status
            if not before.finished:
                db.execute(
                    "UPDATE jobs SET status = 'canceled', finished_at = ?, error = ?,"
                    " stage = 'canceled' WHERE id = ?",
                    (time.time(), "canceled on request", job_id),
                )
            row = db.execute(f"SELECT {_COLUMNS} FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return _record(row), before

    # --- scheduler ------------------------------------------------------------------------

    def recover(self) -> int:
        """Put every ``running`` job back in the queue (its server died); returns how many."""
        with self._tx() as db:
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
                f" RETURNING {_COLUMNS}",
                (time.time(),),
            ).fetchone()
        return _record(row) if row else None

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
    ) -> bool:
        with self._tx() as db:
            cur = db.execute(
                "UPDATE jobs SET status = 'succeeded', finished_at = ?, stage = 'done',"
                " fraction = 1, result_status = ?, exchanges = ?, error = NULL,"
                " archive_error = ? WHERE id = ? AND attempts = ? AND status = 'running'",
                (time.time(), result_status, exchanges, archive_error, job_id, attempt),
            )
            return cur.rowcount == 1

    def fail(self, job_id: str, attempt: int, error: str, crashed: bool = False) -> bool:
        with self._tx() as db:
            cur = db.execute(
                "UPDATE jobs SET status = 'failed', finished_at = ?, stage = 'failed', error = ?,"
                " crashes = crashes + ? WHERE id = ? AND attempts = ? AND status = 'running'",
                (time.time(), error, int(crashed), job_id, attempt),
            )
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
            return cur.rowcount == 1

    def requeue(self, job_id: str, attempt: int) -> bool:
        """Return a running job to the queue without blame (e.g. at shutdown)."""
        with self._tx() as db:
            cur = db.execute(
                "UPDATE jobs SET status = 'queued', started_at = NULL, stage = 'queued',"
                " fraction = 0 WHERE id = ? AND attempts = ? AND status = 'running'",
                (job_id, attempt),
            )
            return cur.rowcount == 1

    # --- retention (service.jobs.retention) -----------------------------------------------

    def finished_jobs(self) -> list[tuple[str, float]]:
        """(id, finished_at) of every succeeded, failed or canceled job, oldest finish first."""
        rows = self._read(
            "SELECT id, COALESCE(finished_at, created_at) AS t FROM jobs"
            " WHERE status IN ('succeeded', 'failed', 'canceled') ORDER BY t, seq"
        )
        return [(str(i), float(str(t))) for i, t in rows]

    def job_ids(self) -> set[str]:
        return {str(i) for (i,) in self._read("SELECT id FROM jobs")}

    def delete_finished(self, job_id: str) -> bool:
        """Delete a finished job's row (never a queued or running one); whether it was deleted."""
        with self._tx(durable=True) as db:
            cur = db.execute(
                "DELETE FROM jobs WHERE id = ? AND status IN ('succeeded', 'failed', 'canceled')",
                (job_id,),
            )
            return cur.rowcount == 1


def _connect(path: Path) -> sqlite3.Connection:
    return sqlite3.connect(path, timeout=30.0, isolation_level=None, check_same_thread=False)


def _record(row: tuple[object, ...]) -> JobRecord:
    values = list(row)
    values[2] = JobStatus(str(values[2]))
    return JobRecord(*values)  # type: ignore[arg-type]  # columns match the fields in order
