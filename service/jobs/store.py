"""The job store: one SQLite database (WAL) under the data directory.

The database is the queue: a job is committed as ``queued`` before ``POST /v1/jobs`` answers, the
scheduler claims the oldest queued job, and on start-up every ``running`` job (whose server died)
goes back to ``queued``. Every update made on behalf of a worker names the attempt it belongs to,
so a late message from a stopped attempt cannot overwrite a newer state.

One connection guarded by a lock serves every thread; each statement is a short transaction.

Attempts: every run of a job on a worker is a row of ``attempts`` (worker, times, outcome,
error), opened when the scheduler claims the job and closed in the same transaction as the job's
change of state. Its ``job_id`` references ``jobs (id) ON DELETE CASCADE`` (foreign keys are on
for the writer connection), so deleting a job's row deletes its attempts.
"""

from __future__ import annotations

import fcntl
import os
import sqlite3
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, TypeVar

from schemas.jobs import AttemptOutcome, JobStatus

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

# Design margins (``/v1/margins``): a margin's probes are ordinary jobs of the jobs table; the
# probe rows say which value each job plans, so a restarted server resumes from them.
_MARGIN_SCHEMA = """
CREATE TABLE IF NOT EXISTS margins (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    status TEXT NOT NULL,
    request TEXT NOT NULL,
    low REAL NOT NULL,
    high REAL NOT NULL,
    precision REAL NOT NULL,
    levels INTEGER NOT NULL,
    parallel INTEGER NOT NULL,
    created_at REAL NOT NULL,
    started_at REAL,
    finished_at REAL,
    error TEXT,
    report TEXT,
    request_hash TEXT,
    idempotency_key TEXT
);
CREATE INDEX IF NOT EXISTS margins_by_status ON margins (status, seq);
CREATE TABLE IF NOT EXISTS margin_probes (
    margin_id TEXT NOT NULL,
    value REAL NOT NULL,
    round INTEGER NOT NULL,
    job_id TEXT,
    refused TEXT,
    PRIMARY KEY (margin_id, value)
);
"""

_MARGIN_COLUMNS = (
    "seq, id, status, request, low, high, precision, levels, parallel, created_at, started_at, "
    "finished_at, error, report, request_hash, idempotency_key"
)
# Columns added after the margins table first shipped: a store created before gets them at
# start-up. The key's uniqueness is an index, as ALTER TABLE cannot add a UNIQUE column.
_MARGIN_ADDED_COLUMNS = {"request_hash": "TEXT", "idempotency_key": "TEXT"}
_MARGIN_KEY_INDEX = "CREATE UNIQUE INDEX IF NOT EXISTS margins_by_key ON margins (idempotency_key)"

# One row per run of a job on a worker; outcome is NULL while it runs. A Dask rerun of the same
# attempt after a lost worker is a new row with the same attempt number.
_ATTEMPT_SCHEMA = """
CREATE TABLE IF NOT EXISTS attempts (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    attempt INTEGER NOT NULL,
    worker TEXT,
    started_at REAL NOT NULL,
    finished_at REAL,
    outcome TEXT,
    error TEXT,
    mode TEXT,
    planning_seconds REAL
);
CREATE INDEX IF NOT EXISTS attempts_by_job ON attempts (job_id, seq);
CREATE INDEX IF NOT EXISTS attempts_by_outcome ON attempts (outcome);
"""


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
            self._lockfile = os.open(
                path.with_name(path.name + ".lock"), os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW
            )
            try:
                fcntl.flock(self._lockfile, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(self._lockfile)
                raise DataDirInUse(f"another pcg server is using {path.parent}") from None
        # One writer connection and one reader: in WAL mode readers never wait for a commit
        # (and its fsync), so status requests stay fast while workers report progress.
        self._lock = threading.Lock()
        self._pending_ends: list[AttemptEnded] = []
        self._attempt_listeners: list[Callable[[AttemptEnded], None]] = []
        self._db = _connect(path)
        self._db.execute("PRAGMA journal_mode=WAL")
        # NORMAL survives a killed server (the WAL is in the OS's hands); commits that accept
        # or cancel a job switch to FULL so that they also survive a power loss.
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.executescript(_SCHEMA)
        self._db.execute("PRAGMA foreign_keys=ON")
        self._db.executescript(_ATTEMPT_SCHEMA)
        self._db.executescript(_MARGIN_SCHEMA)
        _add_margin_columns(self._db)
        self._read_lock = threading.Lock()
        self._reader = _connect(path)

    def close(self) -> None:
        with self._lock, self._read_lock:
            self._reader.close()
            self._db.close()
        if self._lockfile is not None:
            os.close(self._lockfile)  # releases the flock

    def on_attempt_end(self, listener: Callable[[AttemptEnded], None]) -> None:
        """Call ``listener`` for the runs ended by each transaction of this store, once it has
        committed (in the thread that ended them; never for a transaction rolled back)."""
        self._attempt_listeners.append(listener)

    def _ended(
        self,
        outcome: AttemptOutcome,
        count: int,
        mode: str | None = None,
        planning_seconds: float | None = None,
    ) -> None:
        if count > 0:
            self._pending_ends.append(AttemptEnded(outcome, count, mode, planning_seconds))

    @contextmanager
    def _tx(self, durable: bool = False) -> Iterator[sqlite3.Connection]:
        with self._lock:
            if durable:
                self._db.execute("PRAGMA synchronous=FULL")
            try:
                self._db.execute("BEGIN IMMEDIATE")
                try:
                    yield self._db
                    self._db.execute("COMMIT")
                except BaseException:
                    # SQLite may have rolled back already (a full disk); a COMMIT that failed
                    # leaves the transaction open, and every later BEGIN would fail.
                    if self._db.in_transaction:
                        self._db.execute("ROLLBACK")
                    self._pending_ends.clear()
                    raise
            finally:
                if durable:
                    self._db.execute("PRAGMA synchronous=NORMAL")
            ended, self._pending_ends = self._pending_ends, []
        for event in ended:  # committed: tell the listeners (the metrics), outside the lock
            for listener in self._attempt_listeners:
                listener(event)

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
            first = _replayed(
                db, f"SELECT {_COLUMNS} FROM jobs", _record, idempotency_key, request_hash
            )
            if first is not None:
                return first, False
            _check_queue(db, max_queue)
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
        return [_record(r) for r in self._page("jobs", _COLUMNS, limit, before_seq, status)]

    def _page(
        self,
        table: str,
        columns: str,
        limit: int,
        before_seq: int | None,
        status: JobStatus | None,
    ) -> list[tuple[object, ...]]:
        """Rows of ``table`` (jobs or margins) newest first: a page of a list endpoint."""
        where: list[str] = []
        args: list[object] = []
        if before_seq is not None:
            where.append("seq < ?")
            args.append(before_seq)
        if status is not None:
            where.append("status = ?")
            args.append(status.value)
        clause = f"WHERE {' AND '.join(where)}" if where else ""
        return self._read(
            f"SELECT {columns} FROM {table} {clause} ORDER BY seq DESC LIMIT ?", (*args, limit)
        )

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
                self._ended(
                    AttemptOutcome.canceled,
                    _end_attempt(db, job_id, None, AttemptOutcome.canceled, "canceled on request"),
                )
            row = db.execute(f"SELECT {_COLUMNS} FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return _record(row), before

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
                f" RETURNING {_COLUMNS}",
                (time.time(),),
            ).fetchone()
            if row is not None:
                job = _record(row)
                db.execute(
                    "INSERT INTO attempts (job_id, attempt, started_at) VALUES (?, ?, ?)",
                    (job.id, job.attempts, job.started_at),
                )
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
                n = _end_attempt(db, job_id, attempt, AttemptOutcome.succeeded, None)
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
                self._ended(ended, _end_attempt(db, job_id, attempt, ended, error))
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
                n = _end_attempt(db, job_id, attempt, AttemptOutcome.crashed, error)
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
                n = _end_attempt(db, job_id, attempt, AttemptOutcome.requeued, reason)
                self._ended(AttemptOutcome.requeued, n)
            return cur.rowcount == 1

    # --- attempts -------------------------------------------------------------------------

    def attempt_started(self, job_id: str, attempt: int, worker: str) -> bool:
        """Record the worker of a running attempt. A second start of the same attempt (Dask ran
        it again after losing its worker) closes the first run as ``lost`` and opens a new
        row; returns whether it was such a rerun."""
        with self._tx() as db:
            row = db.execute(
                "SELECT seq, worker FROM attempts WHERE job_id = ? AND attempt = ?"
                " AND outcome IS NULL ORDER BY seq DESC LIMIT 1",
                (job_id, attempt),
            ).fetchone()
            if row is None:
                return False  # the attempt has ended already
            seq, previous = row
            if previous is None:
                db.execute("UPDATE attempts SET worker = ? WHERE seq = ?", (worker, seq))
                return False
            now = time.time()
            self._ended(AttemptOutcome.lost, 1)
            db.execute(
                "UPDATE attempts SET outcome = ?, finished_at = ?, error = ? WHERE seq = ?",
                (
                    AttemptOutcome.lost.value,
                    now,
                    f"worker {previous} was lost; the cluster ran the attempt again on {worker}",
                    seq,
                ),
            )
            db.execute(
                "INSERT INTO attempts (job_id, attempt, worker, started_at) VALUES (?, ?, ?, ?)",
                (job_id, attempt, worker, now),
            )
            return True

    def end_attempt(
        self, job_id: str, attempt: int, outcome: AttemptOutcome, error: str | None
    ) -> None:
        """Close the attempt's open run, if any (e.g. when its job was ended elsewhere)."""
        with self._tx() as db:
            self._ended(outcome, _end_attempt(db, job_id, attempt, outcome, error))

    def attempts(self, job_ids: list[str]) -> dict[str, list[AttemptRecord]]:
        """The attempts of each of ``job_ids`` (at most a page of them), oldest first."""
        found: dict[str, list[AttemptRecord]] = {job_id: [] for job_id in job_ids}
        if not job_ids:
            return found
        marks = ", ".join("?" * len(job_ids))
        rows = self._read(
            "SELECT job_id, attempt, worker, started_at, finished_at, outcome, error"
            f" FROM attempts WHERE job_id IN ({marks}) ORDER BY seq",
            tuple(job_ids),
        )
        for job_id, attempt, worker, started, finished, outcome, error in rows:
            found[str(job_id)].append(
                AttemptRecord(
                    str(job_id),
                    int(str(attempt)),
                    None if worker is None else str(worker),
                    float(str(started)),
                    None if finished is None else float(str(finished)),
                    None if outcome is None else AttemptOutcome(str(outcome)),
                    None if error is None else str(error),
                )
            )
        return found

    def attempt_outcomes(self) -> dict[str, int]:
        """How many stored attempts ended with each outcome (``running`` for open ones)."""
        rows = self._read("SELECT outcome, COUNT(*) FROM attempts GROUP BY outcome")
        counts = {o.value: 0 for o in AttemptOutcome} | {"running": 0}
        for outcome, n in rows:
            counts["running" if outcome is None else str(outcome)] = int(str(n))
        return counts

    def planning_times(self, bounds: tuple[float, ...]) -> dict[str, PlanningTimes]:
        """Planning seconds of the succeeded attempts by mode, counted at each upper bound."""
        below = ", ".join(f"SUM(planning_seconds <= {float(b)!r})" for b in bounds)
        rows = self._read(
            f"SELECT mode, COUNT(*), SUM(planning_seconds), {below} FROM attempts"
            " WHERE outcome = 'succeeded' AND planning_seconds IS NOT NULL GROUP BY mode"
        )
        times: dict[str, PlanningTimes] = {}
        for mode, count, total, *counts in rows:
            times["unknown" if mode is None else str(mode)] = PlanningTimes(
                [(b, int(str(c))) for b, c in zip(bounds, counts, strict=True)],
                int(str(count)),
                float(str(total)),
            )
        return times

    # --- design margins -------------------------------------------------------------------

    def submit_margin(
        self,
        request: str,
        low: float,
        high: float,
        precision: float,
        levels: int,
        parallel: int,
        request_hash: str | None = None,
        idempotency_key: str | None = None,
        max_queue: int | None = None,
    ) -> tuple[MarginRecord, bool]:
        """Insert a queued margin (no probes yet: the coordinator asks for the first round),
        with the key rules of :meth:`create`; returns (margin, created). A key already used for
        the same request returns that margin and False, for another request raises
        IdempotencyConflict; QueueFull if ``max_queue`` jobs are already queued (checked after
        the key, so a replay is answered even then)."""
        margin_id = str(uuid.uuid4())
        with self._tx(durable=True) as db:
            first = _replayed(
                db,
                f"SELECT {_MARGIN_COLUMNS} FROM margins",
                _margin_record,
                idempotency_key,
                request_hash,
            )
            if first is not None:
                return first, False
            if max_queue is not None:
                _check_queue(db, max_queue)
            row = db.execute(
                "INSERT INTO margins (id, status, request, low, high, precision, levels, parallel,"
                " created_at, request_hash, idempotency_key)"
                " VALUES (?, 'queued', ?, ?, ?, ?, ?, ?, ?, ?, ?)"
                f" RETURNING {_MARGIN_COLUMNS}",
                (
                    margin_id,
                    request,
                    low,
                    high,
                    precision,
                    levels,
                    parallel,
                    time.time(),
                    request_hash,
                    idempotency_key,
                ),
            ).fetchone()
        return _margin_record(row), True

    def get_margin(self, margin_id: str) -> MarginRecord | None:
        rows = self._read(f"SELECT {_MARGIN_COLUMNS} FROM margins WHERE id = ?", (margin_id,))
        return _margin_record(rows[0]) if rows else None

    def margin_page(
        self, limit: int, before_seq: int | None = None, status: JobStatus | None = None
    ) -> list[MarginRecord]:
        """Up to ``limit`` margins newest first, optionally only those older than
        ``before_seq`` (as :meth:`page` for jobs)."""
        rows = self._page("margins", _MARGIN_COLUMNS, limit, before_seq, status)
        return [_margin_record(r) for r in rows]

    def active_margins(self) -> list[MarginRecord]:
        """Queued and running margins, oldest first."""
        rows = self._read(
            f"SELECT {_MARGIN_COLUMNS} FROM margins WHERE status IN ('queued', 'running')"
            " ORDER BY seq"
        )
        return [_margin_record(r) for r in rows]

    def margin_probes(self, margin_id: str) -> list[ProbeRecord]:
        """The margin's probes in the order they were asked for (round, then value)."""
        rows = self._read(
            "SELECT value, round, job_id, refused FROM margin_probes WHERE margin_id = ?"
            " ORDER BY round, value",
            (margin_id,),
        )
        return [
            ProbeRecord(
                float(str(v)),
                int(str(r)),
                None if j is None else str(j),
                None if x is None else str(x),
            )
            for v, r, j, x in rows
        ]

    def add_margin_probes(self, margin_id: str, round_: int, values: list[float]) -> bool:
        """Record the values of a new round (not yet jobs); False if the margin has finished."""
        with self._tx(durable=True) as db:
            row = db.execute("SELECT status FROM margins WHERE id = ?", (margin_id,)).fetchone()
            if row is None or JobStatus(row[0]).finished:
                return False
            db.executemany(
                "INSERT OR IGNORE INTO margin_probes (margin_id, value, round) VALUES (?, ?, ?)",
                [(margin_id, value, round_) for value in values],
            )
        return True

    def attach_probe_job(self, margin_id: str, value: float, job_id: str) -> None:
        with self._tx() as db:
            db.execute(
                "UPDATE margin_probes SET job_id = ? WHERE margin_id = ? AND value = ?",
                (job_id, margin_id, value),
            )

    def refuse_probe(self, margin_id: str, value: float, reason: str) -> None:
        with self._tx() as db:
            db.execute(
                "UPDATE margin_probes SET refused = ? WHERE margin_id = ? AND value = ?",
                (reason, margin_id, value),
            )

    def start_margin(self, margin_id: str) -> None:
        with self._tx() as db:
            db.execute(
                "UPDATE margins SET status = 'running', started_at = ?"
                " WHERE id = ? AND status = 'queued'",
                (time.time(), margin_id),
            )

    def finish_margin(
        self, margin_id: str, status: JobStatus, report: str | None, error: str | None
    ) -> bool:
        """Mark an active margin succeeded (with its report) or failed (with the error). A
        failed margin's queued or running probe jobs are canceled in the same transaction:
        their answers would serve nothing (a succeeded one has none left)."""
        with self._tx(durable=True) as db:
            now = time.time()
            cur = db.execute(
                "UPDATE margins SET status = ?, finished_at = ?, report = ?, error = ?"
                " WHERE id = ? AND status IN ('queued', 'running')",
                (status.value, now, report, error, margin_id),
            )
            if cur.rowcount == 1 and status == JobStatus.failed:
                _cancel_probe_jobs(db, margin_id, now, "canceled: its margin failed")
            return cur.rowcount == 1

    def cancel_margin(self, margin_id: str) -> tuple[MarginRecord | None, JobStatus | None]:
        """Cancel an active margin and its queued or running probe jobs in one transaction;
        returns (margin after, status before)."""
        with self._tx(durable=True) as db:
            row = db.execute(
                f"SELECT {_MARGIN_COLUMNS} FROM margins WHERE id = ?", (margin_id,)
            ).fetchone()
            if row is None:
                return None, None
            before = _margin_record(row).status
            if not before.finished:
                now = time.time()
                db.execute(
                    "UPDATE margins SET status = 'canceled', finished_at = ?, error = ?"
                    " WHERE id = ?",
                    (now, "canceled on request", margin_id),
                )
                _cancel_probe_jobs(db, margin_id, now, "canceled with its margin")
            row = db.execute(
                f"SELECT {_MARGIN_COLUMNS} FROM margins WHERE id = ?", (margin_id,)
            ).fetchone()
        return _margin_record(row), before

    # --- retention (service.jobs.retention) -----------------------------------------------

    def finished_jobs(self) -> list[tuple[str, float]]:
        """(id, finished_at) of every succeeded, failed or canceled job that no active margin
        still reads (a probe's answer), oldest finish first."""
        rows = self._read(
            "SELECT id, COALESCE(finished_at, created_at) AS t FROM jobs"
            f" WHERE status IN ('succeeded', 'failed', 'canceled') AND {_NOT_A_LIVE_PROBE}"
            " ORDER BY t, seq"
        )
        return [(str(i), float(str(t))) for i, t in rows]

    def job_ids(self) -> set[str]:
        return set(self.job_statuses())

    def job_statuses(self) -> dict[str, JobStatus]:
        return {str(i): JobStatus(str(s)) for i, s in self._read("SELECT id, status FROM jobs")}

    def delete_finished(self, job_id: str) -> bool:
        """Delete a finished job's row (never a queued or running one); whether it was deleted."""
        with self._tx(durable=True) as db:
            cur = db.execute(
                "DELETE FROM jobs WHERE id = ? AND status IN ('succeeded', 'failed', 'canceled')"
                f" AND {_NOT_A_LIVE_PROBE}",
                (job_id,),
            )
            return cur.rowcount == 1

    def finished_margins(self) -> list[tuple[str, float]]:
        """(id, finished_at) of every succeeded, failed or canceled margin, oldest first."""
        rows = self._read(
            "SELECT id, COALESCE(finished_at, created_at) AS t FROM margins"
            " WHERE status IN ('succeeded', 'failed', 'canceled') ORDER BY t, seq"
        )
        return [(str(i), float(str(t))) for i, t in rows]

    def delete_finished_margin(self, margin_id: str) -> bool:
        """Delete a finished margin's row and its probe rows (never an active margin's); its
        probe jobs are ordinary jobs, deleted by their own retention. Whether it was deleted."""
        with self._tx(durable=True) as db:
            cur = db.execute(
                "DELETE FROM margins WHERE id = ?"
                " AND status IN ('succeeded', 'failed', 'canceled')",
                (margin_id,),
            )
            if cur.rowcount != 1:
                return False
            db.execute("DELETE FROM margin_probes WHERE margin_id = ?", (margin_id,))
            return True


def _add_margin_columns(db: sqlite3.Connection) -> None:
    have = {str(row[1]) for row in db.execute("PRAGMA table_info(margins)")}
    for name, kind in _MARGIN_ADDED_COLUMNS.items():
        if name not in have:
            db.execute(f"ALTER TABLE margins ADD COLUMN {name} {kind}")
    db.execute(_MARGIN_KEY_INDEX)


# Retention keeps the probe jobs of margins still in progress: their coordinator reads them.
_NOT_A_LIVE_PROBE = (
    "id NOT IN (SELECT p.job_id FROM margin_probes p JOIN margins m ON m.id = p.margin_id"
    " WHERE m.status IN ('queued', 'running') AND p.job_id IS NOT NULL)"
)


def _end_attempt(
    db: sqlite3.Connection,
    job_id: str,
    attempt: int | None,
    outcome: AttemptOutcome,
    error: str | None,
) -> int:
    """Close the open run of ``attempt`` (of any attempt with None) of ``job_id``; returns
    how many runs it closed."""
    cur = db.execute(
        "UPDATE attempts SET outcome = ?, finished_at = ?, error = ? WHERE job_id = ?"
        " AND outcome IS NULL AND (? IS NULL OR attempt = ?)",
        (outcome.value, time.time(), error, job_id, attempt, attempt),
    )
    return cur.rowcount


def _connect(path: Path) -> sqlite3.Connection:
    return sqlite3.connect(path, timeout=30.0, isolation_level=None, check_same_thread=False)


class _Keyed(Protocol):
    @property
    def request_hash(self) -> str | None: ...


Keyed = TypeVar("Keyed", bound=_Keyed)


def _replayed(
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


def _check_queue(db: sqlite3.Connection, max_queue: int) -> None:
    """QueueFull when ``max_queue`` jobs are already queued."""
    (queued,) = db.execute("SELECT COUNT(*) FROM jobs WHERE status = 'queued'").fetchone()
    if queued >= max_queue:
        raise QueueFull(queued)


def _record(row: tuple[object, ...]) -> JobRecord:
    values = list(row)
    values[2] = JobStatus(str(values[2]))
    return JobRecord(*values)  # type: ignore[arg-type]  # columns match the fields in order


def _margin_record(row: tuple[object, ...]) -> MarginRecord:
    values = list(row)
    values[2] = JobStatus(str(values[2]))
    return MarginRecord(*values)  # type: ignore[arg-type]  # columns match the fields in order


def _cancel_probe_jobs(db: sqlite3.Connection, margin_id: str, now: float, reason: str) -> None:
    """Cancel a margin's queued or running probe jobs (the scheduler stops the workers of the
    running ones within a tick)."""
    db.execute(
        "UPDATE jobs SET status = 'canceled', finished_at = ?, error = ?, stage = 'canceled'"
        " WHERE status IN ('queued', 'running') AND id IN"
        " (SELECT job_id FROM margin_probes WHERE margin_id = ?)",
        (now, reason, margin_id),
    )
