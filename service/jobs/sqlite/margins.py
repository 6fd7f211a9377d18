"""Design margins (``/v1/margins``) and their probes: a margin's probes are ordinary jobs of the
jobs table; the probe rows say which value each job plans, so a restarted server resumes from
them."""

from __future__ import annotations

import sqlite3
import time
import uuid

from schemas.jobs import JobStatus
from service.jobs.sqlite.database import Database
from service.jobs.sqlite.jobs import check_queue, replayed
from service.jobs.sqlite.records import (
    ACTIVE_SQL,
    MARGIN_COLUMNS,
    MarginRecord,
    ProbeRecord,
    margin_record,
    probe_record,
)


class MarginQueries(Database):
    """The margins and margin_probes tables."""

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
        with the key rules of :meth:`~service.jobs.sqlite.jobs.JobQueries.create`; returns
        (margin, created). A key already used for the same request returns that margin and
        False, for another request raises IdempotencyConflict; QueueFull if ``max_queue`` jobs
        are already queued (checked after the key, so a replay is answered even then)."""
        margin_id = str(uuid.uuid4())
        with self._tx(durable=True) as db:
            first = replayed(
                db,
                f"SELECT {MARGIN_COLUMNS} FROM margins",
                margin_record,
                idempotency_key,
                request_hash,
            )
            if first is not None:
                return first, False
            if max_queue is not None:
                check_queue(db, max_queue)
            row = db.execute(
                "INSERT INTO margins (id, status, request, low, high, precision, levels, parallel,"
                " created_at, request_hash, idempotency_key)"
                " VALUES (?, 'queued', ?, ?, ?, ?, ?, ?, ?, ?, ?)"
                f" RETURNING {MARGIN_COLUMNS}",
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
        return margin_record(row), True

    def get_margin(self, margin_id: str) -> MarginRecord | None:
        rows = self._read(f"SELECT {MARGIN_COLUMNS} FROM margins WHERE id = ?", (margin_id,))
        return margin_record(rows[0]) if rows else None

    def margin_page(
        self, limit: int, before_seq: int | None = None, status: JobStatus | None = None
    ) -> list[MarginRecord]:
        """Up to ``limit`` margins newest first, optionally only those older than
        ``before_seq`` (as :meth:`~service.jobs.sqlite.jobs.JobQueries.page` for jobs)."""
        rows = self._page("margins", MARGIN_COLUMNS, limit, before_seq, status)
        return [margin_record(r) for r in rows]

    def active_margins(self) -> list[MarginRecord]:
        """Queued and running margins, oldest first."""
        rows = self._read(
            f"SELECT {MARGIN_COLUMNS} FROM margins WHERE status IN ({ACTIVE_SQL}) ORDER BY seq"
        )
        return [margin_record(r) for r in rows]

    def margin_probes(self, margin_id: str) -> list[ProbeRecord]:
        """The margin's probes in the order they were asked for (round, then value)."""
        rows = self._read(
            "SELECT value, round, job_id, refused FROM margin_probes WHERE margin_id = ?"
            " ORDER BY round, value",
            (margin_id,),
        )
        return [probe_record(row) for row in rows]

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
                f" WHERE id = ? AND status IN ({ACTIVE_SQL})",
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
                f"SELECT {MARGIN_COLUMNS} FROM margins WHERE id = ?", (margin_id,)
            ).fetchone()
            if row is None:
                return None, None
            before = margin_record(row).status
            if not before.finished:
                now = time.time()
                db.execute(
                    "UPDATE margins SET status = 'canceled', finished_at = ?, error = ?"
                    " WHERE id = ?",
                    (now, "canceled on request", margin_id),
                )
                _cancel_probe_jobs(db, margin_id, now, "canceled with its margin")
            row = db.execute(
                f"SELECT {MARGIN_COLUMNS} FROM margins WHERE id = ?", (margin_id,)
            ).fetchone()
        return margin_record(row), before


def _cancel_probe_jobs(db: sqlite3.Connection, margin_id: str, now: float, reason: str) -> None:
    """Cancel a margin's queued or running probe jobs (the scheduler stops the workers of the
    running ones within a tick)."""
    db.execute(
        "UPDATE jobs SET status = 'canceled', finished_at = ?, error = ?, stage = 'canceled'"
        f" WHERE status IN ({ACTIVE_SQL}) AND id IN"
        " (SELECT job_id FROM margin_probes WHERE margin_id = ?)",
        (now, reason, margin_id),
    )
