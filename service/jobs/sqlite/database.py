"""The job store's database: the tables and their migrations, the data directory's lock, the
writer and reader connections, and the transaction every write goes through.

One server per data directory: the store holds an exclusive ``flock`` on ``<db>.lock``
(released by the kernel when the process dies, even by SIGKILL), because the scheduler treats
every ``running`` row as its own.
"""

from __future__ import annotations

import fcntl
import os
import sqlite3
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from schemas.jobs import AttemptOutcome, JobStatus
from service.jobs.sqlite.records import AttemptEnded, DataDirInUse

_JOB_SCHEMA = """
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


class Database:
    """The connections to ``<data_dir>/jobs.sqlite3`` that every part of the store shares."""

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
        self._db.executescript(_JOB_SCHEMA)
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


def _add_margin_columns(db: sqlite3.Connection) -> None:
    have = {str(row[1]) for row in db.execute("PRAGMA table_info(margins)")}
    for name, kind in _MARGIN_ADDED_COLUMNS.items():
        if name not in have:
            db.execute(f"ALTER TABLE margins ADD COLUMN {name} {kind}")
    db.execute(_MARGIN_KEY_INDEX)


def _connect(path: Path) -> sqlite3.Connection:
    return sqlite3.connect(path, timeout=30.0, isolation_level=None, check_same_thread=False)
