"""The job store opens the database a data directory already has: the tables as the store wrote
them when it was split into service.jobs.sqlite (commit 348ceb2), filled with raw SQL, are read,
recovered, claimed and cleaned up by today's store, which adds nothing to them."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from schemas.jobs import AttemptOutcome, JobStatus
from service.jobs.store import JobStore

# The on-disk format as written before the split; a change to the store's schema that an
# existing data dir cannot take fails here.
WRITTEN_BEFORE = """
CREATE TABLE jobs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT NOT NULL UNIQUE, status TEXT NOT NULL,
    request TEXT NOT NULL, request_hash TEXT NOT NULL, idempotency_key TEXT UNIQUE,
    created_at REAL NOT NULL, started_at REAL, finished_at REAL,
    stage TEXT NOT NULL DEFAULT 'queued', fraction REAL NOT NULL DEFAULT 0, error TEXT,
    result_status TEXT, exchanges INTEGER, attempts INTEGER NOT NULL DEFAULT 0,
    crashes INTEGER NOT NULL DEFAULT 0, archive_error TEXT
);
CREATE INDEX jobs_by_status ON jobs (status, seq);
CREATE TABLE attempts (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE, attempt INTEGER NOT NULL,
    worker TEXT, started_at REAL NOT NULL, finished_at REAL, outcome TEXT, error TEXT,
    mode TEXT, planning_seconds REAL
);
CREATE INDEX attempts_by_job ON attempts (job_id, seq);
CREATE INDEX attempts_by_outcome ON attempts (outcome);
CREATE TABLE margins (
    seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT NOT NULL UNIQUE, status TEXT NOT NULL,
    request TEXT NOT NULL, low REAL NOT NULL, high REAL NOT NULL, precision REAL NOT NULL,
    levels INTEGER NOT NULL, parallel INTEGER NOT NULL, created_at REAL NOT NULL,
    started_at REAL, finished_at REAL, error TEXT, report TEXT, request_hash TEXT,
    idempotency_key TEXT
);
CREATE INDEX margins_by_status ON margins (status, seq);
CREATE TABLE margin_probes (
    margin_id TEXT NOT NULL, value REAL NOT NULL, round INTEGER NOT NULL, job_id TEXT,
    refused TEXT, PRIMARY KEY (margin_id, value)
);
CREATE UNIQUE INDEX margins_by_key ON margins (idempotency_key);
"""

ROWS = """
INSERT INTO jobs (id, status, request, request_hash, created_at, finished_at, stage, fraction,
                  result_status, exchanges, attempts)
    VALUES ('done', 'succeeded', '{}', 'h1', 10, 20, 'done', 1, 'found', 7, 1);
INSERT INTO jobs (id, status, request, request_hash, created_at, started_at, stage, fraction,
                  attempts)
    VALUES ('busy', 'running', '{}', 'h2', 11, 12, 'cubes', 0.5, 1);
INSERT INTO jobs (id, status, request, request_hash, idempotency_key, created_at)
    VALUES ('waiting', 'queued', '{}', 'h3', 'key-3', 13);
INSERT INTO jobs (id, status, request, request_hash, created_at, finished_at, stage, attempts)
    VALUES ('probe', 'failed', '{}', 'h4', 14, 15, 'failed', 1);
INSERT INTO attempts (job_id, attempt, worker, started_at, finished_at, outcome, mode,
                      planning_seconds)
    VALUES ('done', 1, '1@a', 10, 20, 'succeeded', 'auto', 2.5);
INSERT INTO attempts (job_id, attempt, worker, started_at) VALUES ('busy', 1, '2@a', 12);
INSERT INTO margins (id, status, request, low, high, precision, levels, parallel, created_at,
                     started_at)
    VALUES ('margin', 'running', '{}', 0.4, 0.7, 0.25, 2, 2, 14, 14);
INSERT INTO margin_probes (margin_id, value, round, job_id) VALUES ('margin', 0.4, 0, 'probe');
INSERT INTO margin_probes (margin_id, value, round, refused)
    VALUES ('margin', 0.7, 0, 'infeasible start');
"""


def _objects(path: Path) -> list[tuple[str, str, str]]:
    with sqlite3.connect(path) as db:
        return sorted(db.execute("SELECT type, name, sql FROM sqlite_master").fetchall())


def test_a_database_written_before_the_split_opens_and_works(tmp_path: Path) -> None:
    path = tmp_path / "jobs.sqlite3"
    with sqlite3.connect(path) as db:
        db.executescript(WRITTEN_BEFORE + ROWS)
    before = _objects(path)

    store = JobStore(path)
    assert _objects(path) == before  # no table, column or index added
    assert store.counts() == {"queued": 1, "running": 1, "succeeded": 1, "failed": 1, "canceled": 0}
    done = store.get("done")
    assert done is not None and done.status == JobStatus.succeeded and done.exchanges == 7
    assert store.planning_times((1.0, 5.0))["auto"].buckets == [(1.0, 0), (5.0, 1)]

    assert store.recover() == 1  # the dead server's running job goes back to the queue
    (busy_run,) = store.attempts(["busy"])["busy"]
    assert busy_run.outcome == AttemptOutcome.requeued and busy_run.worker == "2@a"
    assert [j.id for j in store.page(10, status=JobStatus.queued)] == ["waiting", "busy"]
    again, created = store.create("{}", "h3", "key-3", 10)
    assert not created and again.id == "waiting"
    claimed = store.claim_next()
    assert claimed is not None and claimed.id == "busy" and claimed.attempts == 2

    (margin,) = store.active_margins()
    assert margin.id == "margin" and margin.status == JobStatus.running
    probes = store.margin_probes("margin")
    assert [(p.value, p.job_id, p.refused) for p in probes] == [
        (0.4, "probe", None),
        (0.7, None, "infeasible start"),
    ]
    # The running margin still reads its failed probe job: retention keeps it.
    assert [job_id for job_id, _ in store.finished_jobs()] == ["done"]
    assert store.delete_finished("done") and store.attempts(["done"]) == {"done": []}
    assert not store.delete_finished("probe")
    assert store.finish_margin("margin", JobStatus.succeeded, "{}", None)
    assert [margin_id for margin_id, _ in store.finished_margins()] == ["margin"]
    assert store.delete_finished_margin("margin") and store.margin_probes("margin") == []
    assert store.delete_finished("probe")
    store.close()
