"""Attempts: every run of a job on a worker is a row of ``attempts`` (worker, times, outcome,
error), opened when the scheduler claims the job and closed in the same transaction as the job's
change of state. Its ``job_id`` references ``jobs (id) ON DELETE CASCADE`` (foreign keys are on
for the writer connection), so deleting a job's row deletes its attempts."""

from __future__ import annotations

import sqlite3
import time

from schemas.jobs import AttemptOutcome
from service.jobs.sqlite.database import Database
from service.jobs.sqlite.records import AttemptRecord, attempt_record


class AttemptQueries(Database):
    """The attempts table: which worker runs an attempt, and how each run ended."""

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
            self._ended(outcome, close_runs(db, job_id, attempt, outcome, error))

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
        for row in rows:
            record = attempt_record(row)
            found[record.job_id].append(record)
        return found


def close_runs(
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
