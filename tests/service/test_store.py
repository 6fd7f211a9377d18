"""The SQLite job store (service.jobs.store.JobStore): the queue, attempts, and one server per
data directory. Every test uses a real database in a temporary directory."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from schemas.jobs import JobStatus
from service.jobs.store import DataDirInUse, IdempotencyConflict, JobRecord, JobStore, QueueFull

MAX_QUEUE = 100


@pytest.fixture
def db_path(tmp_path: Path) -> Path:
    return tmp_path / "data" / "jobs.sqlite3"


@pytest.fixture
def store(db_path: Path) -> Iterator[JobStore]:
    store = JobStore(db_path)
    yield store
    store.close()


def _create(store: JobStore, name: str = "a", key: str | None = None) -> str:
    job, created = store.create(f'{{"name": "{name}"}}', f"hash-{name}", key, MAX_QUEUE)
    assert created
    return job.id


def _job(store: JobStore, job_id: str) -> JobRecord:
    job = store.get(job_id)
    assert job is not None, job_id
    return job


def test_a_new_job_is_queued(store: JobStore) -> None:
    job, created = store.create('{"x": 1}', "h", None, MAX_QUEUE)
    assert created and job.status == JobStatus.queued
    assert job.request == '{"x": 1}' and job.attempts == 0 and job.crashes == 0
    assert job.started_at is None and job.finished_at is None and job.created_at > 0
    assert store.get(job.id) == job
    assert store.get("no-such-job") is None


def test_an_idempotency_key_returns_the_same_job_or_conflicts(store: JobStore) -> None:
    first, created = store.create('{"x": 1}', "h1", "key", MAX_QUEUE)
    again, created_again = store.create('{"x": 1}', "h1", "key", MAX_QUEUE)
    assert created and not created_again and again.id == first.id
    with pytest.raises(IdempotencyConflict):
        store.create('{"x": 2}', "h2", "key", MAX_QUEUE)
    assert store.counts()["queued"] == 1


def test_a_full_queue_refuses_new_jobs(store: JobStore) -> None:
    ids = [_create(store, str(i)) for i in range(3)]
    with pytest.raises(QueueFull):
        store.create("{}", "h", None, 3)
    assert store.claim_next() is not None  # running jobs do not count against the queue
    job, created = store.create("{}", "h", None, 3)
    assert created and len({*ids, job.id}) == 4


def test_jobs_are_claimed_oldest_first_each_claim_a_new_attempt(store: JobStore) -> None:
    ids = [_create(store, str(i)) for i in range(3)]
    claimed = [store.claim_next() for _ in ids]
    assert [j.id for j in claimed if j is not None] == ids
    for job in claimed:
        assert job is not None and job.status == JobStatus.running
        assert job.attempts == 1 and job.stage == "starting" and job.started_at is not None
    assert store.claim_next() is None
    assert sorted(store.running()) == sorted((i, 1) for i in ids)


def test_progress_is_clamped_and_only_for_the_running_attempt(store: JobStore) -> None:
    job_id = _create(store)
    store.set_progress(job_id, 0, "cells", 0.5)  # not running yet: ignored
    assert _job(store, job_id).stage == "queued"
    store.claim_next()
    store.set_progress(job_id, 1, "cubes", 1.7)
    assert (_job(store, job_id).stage, _job(store, job_id).fraction) == ("cubes", 1.0)
    store.set_progress(job_id, 1, "graph", -0.3)
    assert _job(store, job_id).fraction == 0.0
    store.set_progress(job_id, 2, "search", 0.9)  # another attempt's message: ignored
    assert _job(store, job_id).stage == "graph"


def test_success_and_failure_belong_to_the_running_attempt(store: JobStore) -> None:
    done, failed = _create(store, "done"), _create(store, "failed")
    store.claim_next(), store.claim_next()
    assert not store.succeed(done, 2, "found", 4)  # a stale attempt cannot finish the job
    assert store.succeed(done, 1, "found", 4, archive_error="disk full")
    job = store.get(done)
    assert job is not None and job.status == JobStatus.succeeded
    assert (job.result_status, job.exchanges, job.archive_error) == ("found", 4, "disk full")
    assert (job.stage, job.fraction, job.error) == ("done", 1.0, None)
    assert job.finished_at is not None and job.finished_at >= (job.started_at or 0)
    assert not store.succeed(done, 1, "found", 4)  # once finished, it stays finished
    assert not store.fail(done, 1, "late")

    assert store.fail(failed, 1, "time limit exceeded", crashed=True)
    job = store.get(failed)
    assert job is not None and job.status == JobStatus.failed
    assert (job.error, job.crashes, job.stage) == ("time limit exceeded", 1, "failed")


def test_a_retried_job_keeps_its_place_and_counts_the_crash(store: JobStore) -> None:
    first, second = _create(store, "first"), _create(store, "second")
    claimed = store.claim_next()
    assert claimed is not None and claimed.id == first
    assert not store.retry(first, 2, "worker died")
    assert store.retry(first, 1, "worker died; retrying")
    job = store.get(first)
    assert job is not None and job.status == JobStatus.queued and job.started_at is None
    assert (job.crashes, job.error, job.attempts) == (1, "worker died; retrying", 1)
    again = store.claim_next()
    assert again is not None and again.id == first and again.attempts == 2  # before `second`
    assert not store.succeed(first, 1, "found", 1)  # the crashed attempt's late message
    last = store.claim_next()
    assert last is not None and last.id == second


def test_requeue_puts_a_running_job_back_without_blame(store: JobStore) -> None:
    job_id = _create(store)
    store.claim_next()
    assert store.requeue(job_id, 1)
    job = store.get(job_id)
    assert job is not None and job.status == JobStatus.queued and job.crashes == 0
    assert not store.requeue(job_id, 1)  # no longer running


def test_cancel_stops_queued_and_running_jobs_but_not_finished_ones(store: JobStore) -> None:
    queued, running, done = _create(store, "q"), _create(store, "r"), _create(store, "d")
    store.claim_next()  # q
    store.claim_next()  # r
    store.claim_next()  # d
    store.succeed(done, 1, "found", 3)
    store.requeue(queued, 1)

    job, before = store.cancel(queued)
    assert before == JobStatus.queued and job is not None and job.status == JobStatus.canceled
    assert job.error == "canceled on request" and job.finished_at is not None
    job, before = store.cancel(running)
    assert before == JobStatus.running and job is not None and job.status == JobStatus.canceled
    assert not store.succeed(running, 1, "found", 2)  # the worker's late result is dropped
    job, before = store.cancel(done)
    assert before == JobStatus.succeeded and job is not None and job.status == before
    assert store.cancel("no-such-job") == (None, None)
    assert store.claim_next() is None


def test_recover_requeues_the_jobs_of_a_dead_server(db_path: Path) -> None:
    store = JobStore(db_path)
    ids = [_create(store, str(i)) for i in range(3)]
    store.claim_next(), store.claim_next()
    store.set_progress(ids[0], 1, "cubes", 0.5)
    store.close()  # as if the server died: the rows say "running"

    store = JobStore(db_path)
    try:
        assert store.recover() == 2
        assert store.running() == []
        for job_id in ids:
            job = store.get(job_id)
            assert job is not None and job.status == JobStatus.queued
            assert (job.stage, job.fraction, job.started_at) == ("queued", 0.0, None)
        assert [_job(store, i).attempts for i in ids] == [1, 1, 0]
        assert store.recover() == 0
    finally:
        store.close()


def test_pages_are_newest_first_with_a_cursor_and_a_status_filter(store: JobStore) -> None:
    ids = [_create(store, str(i)) for i in range(5)]
    store.claim_next()  # ids[0] runs
    first = store.page(2)
    assert [j.id for j in first] == [ids[4], ids[3]]
    second = store.page(2, before_seq=first[-1].seq)
    assert [j.id for j in second] == [ids[2], ids[1]]
    assert [j.id for j in store.page(2, before_seq=second[-1].seq)] == [ids[0]]
    assert [j.id for j in store.page(10, status=JobStatus.running)] == [ids[0]]
    assert [j.id for j in store.page(2, status=JobStatus.queued)] == [ids[4], ids[3]]
    counts = store.counts()
    assert counts == {s.value: 0 for s in JobStatus} | {"queued": 4, "running": 1}


def test_one_store_per_data_directory(db_path: Path) -> None:
    store = JobStore(db_path)
    job_id = _create(store)
    with pytest.raises(DataDirInUse, match="another pcg server"):
        JobStore(db_path)
    store.close()
    again = JobStore(db_path)  # the lock goes with the store; the jobs stay
    try:
        assert _job(again, job_id).status == JobStatus.queued
    finally:
        again.close()


def test_concurrent_writers_and_readers(store: JobStore) -> None:
    created: list[str] = []
    errors: list[BaseException] = []
    lock = threading.Lock()

    def submit(n: int) -> None:
        try:
            for i in range(20):
                job_id = _create(store, f"{n}-{i}")
                assert store.get(job_id) is not None  # committed before create returns
                with lock:
                    created.append(job_id)
        except BaseException as exc:  # reported below, from the test's thread
            errors.append(exc)

    threads = [threading.Thread(target=submit, args=(n,)) for n in range(4)]
    for t in threads:
        t.start()
    claimed = []
    while any(t.is_alive() for t in threads) or store.counts()["queued"]:
        job = store.claim_next()
        if job is not None:
            claimed.append(job.id)
    for t in threads:
        t.join()
    assert not errors, errors
    assert len(created) == 80 and sorted(claimed) == sorted(created)
