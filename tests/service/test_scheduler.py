"""The scheduler (service.jobs.scheduler.Scheduler) with a real job store and a real local
executor (a SpawnPool of worker processes) in this process, no HTTP server."""

from __future__ import annotations

import json
import logging
import os
import signal
import sqlite3
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from conftest import quick_request, slow_request, wait_until

from schemas.convert import RequestLimits
from schemas.jobs import AttemptOutcome, JobStatus
from service.datadir import ARCHIVE_FILE, PLAN_FILE, RESERVE_BYTES, RESERVE_FILE
from service.executors.base import Executor
from service.executors.local import SpawnPool
from service.executors.worker import WorkerConfig
from service.jobs.scheduler import ORPHAN_ERROR, RECONCILE_SECONDS, TIME_LIMIT_ERROR, Scheduler
from service.jobs.store import JobRecord, JobStore

pytestmark = pytest.mark.timeout(400)

START_UP = 120.0
"""Generous bound on a worker's start-up and a quick job (seconds of imports when loaded)."""


@dataclass
class Rig:
    store: JobStore
    scheduler: Scheduler
    jobs_dir: Path

    def submit(self, request: dict[str, Any]) -> str:
        text = json.dumps(request)
        job, _ = self.store.create(text, str(hash(text)), None, max_queue=100)
        self.scheduler.notify()
        return job.id

    def job(self, job_id: str) -> JobRecord:
        job = self.store.get(job_id)
        assert job is not None
        return job

    def wait(self, job_id: str, until: Callable[[JobRecord], bool], timeout: float) -> JobRecord:
        return wait_until(
            lambda: (job := self.job(job_id)) and until(job) and job,
            timeout,
            f"job {job_id} ({self.job(job_id)})",
        )

    def finished(self, job_id: str, timeout: float = START_UP) -> JobRecord:
        return self.wait(job_id, lambda j: j.status.finished, timeout)

    def worker_of(self, job_id: str) -> int:
        """The pid of the worker running ``job_id`` (waits for the job to reach one)."""
        return int(
            wait_until(
                lambda: next(
                    (w.pid for w in self.scheduler.executor.workers() if w.job_id == job_id),
                    None,
                ),
                START_UP,
                f"a worker for job {job_id}",
            )
        )


@pytest.fixture
def make_rig(tmp_path: Path) -> Iterator[Callable[..., Rig]]:
    """``make_rig(workers=1, job_timeout=300.0, worker_retries=1, store=None)``: a scheduler
    on the store of ``tmp_path`` (or ``store``, at ``tmp_path / "jobs.sqlite3"``), started by
    the test; stopped after the test."""
    rigs: list[Rig] = []

    def make(
        workers: int = 1,
        job_timeout: float = 300.0,
        worker_retries: int = 1,
        store: JobStore | None = None,
    ) -> Rig:
        store = store or (rigs[0].store if rigs else JobStore(tmp_path / "jobs.sqlite3"))
        pool = SpawnPool(workers, WorkerConfig(RequestLimits()), cancel_grace=0.2)
        scheduler = Scheduler(store, pool, tmp_path / "jobs", job_timeout, worker_retries)
        rig = Rig(store, scheduler, tmp_path / "jobs")
        rigs.append(rig)
        return rig

    yield make
    for rig in reversed(rigs):
        if rig.scheduler.alive():
            rig.scheduler.stop()
    if rigs:
        rigs[0].store.close()


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return not fh.read().split(") ")[-1].startswith("Z")
    except OSError:
        return False


def test_jobs_run_to_success_and_write_their_files(make_rig: Callable[..., Rig]) -> None:
    rig = make_rig(workers=2)
    early = rig.submit(quick_request())  # queued before the scheduler starts
    rig.scheduler.start()
    assert rig.scheduler.alive()
    later = [rig.submit(quick_request(p)) for p in (8, 12)]
    for job_id in (early, *later):
        job = rig.finished(job_id)
        assert job.status == JobStatus.succeeded, job
        assert job.attempts == 1 and job.error is None and job.archive_error is None
        assert (job.result_status, job.stage, job.fraction) == ("found", "done", 1.0)
        plan = json.loads((rig.jobs_dir / job_id / PLAN_FILE).read_text())
        assert plan["status"] == "found" and plan["exchanges"] == job.exchanges
        assert (rig.jobs_dir / job_id / ARCHIVE_FILE).stat().st_size > 0
    assert all(w.job_id is None and w.alive for w in rig.scheduler.executor.workers())


def test_the_time_limit_fails_a_job_and_the_next_gets_all_of_its_own(
    make_rig: Callable[..., Rig],
) -> None:
    # Between both jobs: the slow one plans for about 10 s alone, the quick one in under
    # 1 s (3 s failed the quick one on a machine loaded 7 deep on 2 cores).
    limit = 5.0
    rig = make_rig(workers=1, job_timeout=limit)
    rig.scheduler.start()
    slow = rig.submit(slow_request())
    # Without the certificate: the quick job must stay far below the limit on a loaded machine.
    quick = rig.submit({**quick_request(), "certify": "off"})
    job = rig.finished(slow)
    assert job.status == JobStatus.failed and job.error == TIME_LIMIT_ERROR, job
    assert job.started_at is not None and job.finished_at is not None
    # The clock starts when a ready worker takes the job: the limit is all planning time.
    assert limit <= job.finished_at - job.started_at < limit + 30.0
    assert not (rig.jobs_dir / slow / PLAN_FILE).exists()
    # The quick job goes to the replacement worker only once it has started, so its 3 s are
    # its own (with the start-up counted it failed at the limit on a loaded machine).
    job = rig.finished(quick)
    assert job.status == JobStatus.succeeded, job
    (replacement,) = rig.scheduler.executor.workers()
    assert job.started_at is not None and replacement.ready_at is not None
    assert replacement.started_at < replacement.ready_at <= job.started_at


def test_a_canceled_job_loses_its_worker(make_rig: Callable[..., Rig]) -> None:
    rig = make_rig(workers=1)
    rig.scheduler.start()
    slow = rig.submit(slow_request())
    pid = rig.worker_of(slow)
    rig.wait(slow, lambda j: j.stage not in ("queued", "starting"), START_UP)
    canceled, before = rig.store.cancel(slow)
    assert before == JobStatus.running and canceled is not None
    rig.scheduler.notify()
    wait_until(lambda: not _alive(pid), 30.0, f"worker {pid} to stop")
    assert rig.job(slow).status == JobStatus.canceled
    after = rig.submit(quick_request())
    assert rig.finished(after).status == JobStatus.succeeded
    assert rig.job(slow).status == JobStatus.canceled  # nothing came back from its worker
    assert not (rig.jobs_dir / slow / PLAN_FILE).exists()


def test_a_crashed_worker_is_retried_then_the_job_fails(make_rig: Callable[..., Rig]) -> None:
    rig = make_rig(workers=1, worker_retries=1)
    rig.scheduler.start()
    slow = rig.submit(slow_request())
    first = rig.worker_of(slow)
    os.kill(first, signal.SIGKILL)
    job = rig.wait(slow, lambda j: j.attempts == 2 and j.status == JobStatus.running, START_UP)
    assert f"worker process {first} died" in (job.error or "") and "retrying" in job.error
    assert job.crashes == 1
    second = rig.worker_of(slow)
    assert second != first
    os.kill(second, signal.SIGKILL)
    job = rig.finished(slow)
    assert job.status == JobStatus.failed and job.crashes == 2, job
    assert f"worker process {second} died" in (job.error or "") and "SIGKILL" in job.error
    assert "the worker died 2 times, giving up" in job.error
    after = rig.submit(quick_request())
    assert rig.finished(after).status == JobStatus.succeeded


def test_stop_requeues_the_running_job_and_a_restart_runs_it(
    make_rig: Callable[..., Rig],
) -> None:
    rig = make_rig(workers=1)
    rig.scheduler.start()
    slow = rig.submit(slow_request())
    rig.worker_of(slow)
    pids = [w.pid for w in rig.scheduler.executor.workers()]
    rig.scheduler.stop()
    assert not rig.scheduler.alive()
    assert not any(pid is not None and _alive(pid) for pid in pids)
    job = rig.job(slow)
    assert job.status == JobStatus.queued and job.attempts == 1 and job.crashes == 0

    again = make_rig(workers=1)
    again.scheduler.start()
    again.wait(slow, lambda j: j.status == JobStatus.running and j.attempts == 2, START_UP)


def test_start_requeues_jobs_left_running_by_a_dead_server(make_rig: Callable[..., Rig]) -> None:
    rig = make_rig(workers=1)
    job_id = rig.submit(quick_request())
    claimed = rig.store.claim_next()  # the dead server's attempt: no worker runs it
    assert claimed is not None and claimed.id == job_id
    rig.scheduler.start()
    job = rig.finished(job_id)
    assert job.status == JobStatus.succeeded and job.attempts == 2, job


class FailingOnceStore(JobStore):
    """A real store with three twists: it has no job to claim until ``executor`` has ``jobs``
    workers ready (asked from the scheduler's thread, which claims: one tick claims them all),
    its first
    ``attempt_started`` waits until those jobs have stored their archives (so that the
    scheduler's next poll brings all their ends in one batch), and its first ``succeed``
    raises ``error`` instead of writing."""

    def __init__(self, path: Path, jobs_dir: Path, jobs: int, error: Exception) -> None:
        super().__init__(path)
        self._jobs_dir, self._jobs, self._error = jobs_dir, jobs, error
        self.executor: Executor | None = None
        self._claims_open = False
        self.stalled_until: float | None = None
        self.succeed_calls: list[tuple[str, bool]] = []  # (job id, whether it raised)

    def claim_next(self) -> JobRecord | None:
        if self.executor is not None and self.executor.free_slots() >= self._jobs:
            self._claims_open = True
        return super().claim_next() if self._claims_open else None

    def attempt_started(self, job_id: str, attempt: int, worker: str) -> bool:
        if self.stalled_until is None:
            stored = lambda: len(list(self._jobs_dir.glob(f"*/{ARCHIVE_FILE}")))  # noqa: E731
            wait_until(lambda: stored() == self._jobs, START_UP, "the archives")
            time.sleep(1.0)  # their workers' "done" messages are on the pipes now
            self.stalled_until = time.monotonic()
        return super().attempt_started(job_id, attempt, worker)

    def succeed(self, job_id: str, *args: Any, **kwargs: Any) -> bool:
        fails = not self.succeed_calls
        self.succeed_calls.append((job_id, fails))
        if fails:
            raise self._error
        return super().succeed(job_id, *args, **kwargs)


@pytest.mark.parametrize(
    "error",
    [
        sqlite3.OperationalError("disk I/O error"),
        sqlite3.OperationalError("database or disk is full"),
    ],
    ids=["io-error", "disk-full"],
)
def test_a_write_that_fails_in_the_middle_of_a_batch_loses_no_event(
    make_rig: Callable[..., Rig],
    tmp_path: Path,
    error: Exception,
    caplog: pytest.LogCaptureFixture,
) -> None:
    caplog.set_level(logging.INFO, logger="service.jobs")
    store = FailingOnceStore(tmp_path / "jobs.sqlite3", tmp_path / "jobs", 2, error)
    rig = make_rig(workers=2, store=store)
    first, second = rig.submit(quick_request()), rig.submit(quick_request(8))
    store.executor = rig.scheduler.executor
    rig.scheduler.start()
    wait_until(lambda: store.stalled_until is not None, START_UP, "both archives")
    # Both ends came in one batch and the first success failed to store; neither waits for
    # the time limit (300 s), neither runs again.
    for job_id in (first, second):
        job = rig.finished(job_id, timeout=15.0)
        assert job.status == JobStatus.succeeded and job.attempts == 1, job
        assert (rig.jobs_dir / job_id / PLAN_FILE).exists()
    failed, _ = store.succeed_calls[0]
    other = second if failed == first else first
    if "disk is full" in str(error):
        # Retried at once in a step of the store's reserve; the other job's end follows.
        assert store.succeed_calls == [(failed, True), (failed, False), (other, False)]
    else:
        # Kept for the next tick; the other job's end, later in the batch, is stored first.
        assert store.succeed_calls == [(failed, True), (other, False), (failed, False)]
    assert store.running() == []
    assert all(w.job_id is None for w in rig.scheduler.executor.workers())
    messages = [r.getMessage() for r in caplog.records]
    assert not any("tick failed" in m for m in messages), messages
    assert sum("could not store a job's success" in m for m in messages) == 1, messages
    # The scheduler carries on: after a full disk, once the reserve is whole again.
    later = rig.submit(quick_request())
    assert rig.finished(later, timeout=START_UP).status == JobStatus.succeeded
    assert (tmp_path / RESERVE_FILE).stat().st_size == RESERVE_BYTES


def test_a_job_marked_running_without_a_worker_is_requeued_within_one_sweep(
    make_rig: Callable[..., Rig],
) -> None:
    rig = make_rig(workers=1)
    rig.scheduler.start()
    slow = rig.submit(slow_request())
    rig.worker_of(slow)  # the only worker is busy: nothing else is claimed
    lost = rig.submit(quick_request())
    claimed = rig.store.claim_next()  # marked running, but no worker runs it
    assert claimed is not None and claimed.id == lost
    marked = time.monotonic()
    rig.wait(lost, lambda j: j.status == JobStatus.queued, RECONCILE_SECONDS + 5.0)
    assert time.monotonic() - marked < RECONCILE_SECONDS + 5.0
    (attempt,) = rig.store.attempts([lost])[lost]
    assert (attempt.outcome, attempt.error) == (AttemptOutcome.requeued, ORPHAN_ERROR)
    rig.store.cancel(slow)
    rig.scheduler.notify()
    job = rig.finished(lost)
    assert job.status == JobStatus.succeeded and job.attempts == 2, job


class SuccessNeverFits(JobStore):
    """A real store whose ``succeed`` always finds the disk full (every other write works)."""

    def succeed(self, job_id: str, *args: Any, **kwargs: Any) -> bool:
        raise sqlite3.OperationalError("database or disk is full")


def test_a_success_the_store_cannot_record_fails_the_job_with_the_disks_error(
    make_rig: Callable[..., Rig], tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.INFO, logger="service.jobs")
    rig = make_rig(workers=1, store=SuccessNeverFits(tmp_path / "jobs.sqlite3"))
    rig.scheduler.start()
    job_id = rig.submit(quick_request())
    job = rig.finished(job_id)
    # The whole reserve was given back, step by step, before the job was failed.
    assert job.status == JobStatus.failed, job
    assert job.error == "could not store the result: database or disk is full", job
    assert not (rig.jobs_dir / job_id).exists()  # its plan and archive went
    (attempt,) = rig.store.attempts([job_id])[job_id]
    assert attempt.outcome == AttemptOutcome.failed and attempt.error == job.error
    messages = [r.getMessage() for r in caplog.records]
    assert sum("could not store a job's success" in m for m in messages) == 1, messages
    # There is room in tmp_path: the reserve is refilled and the next job starts.
    reserve = tmp_path / RESERVE_FILE
    wait_until(lambda: reserve.stat().st_size == RESERVE_BYTES, 10.0, "the reserve refilled")
    later = rig.submit(quick_request())
    assert rig.finished(later).status == JobStatus.failed  # its success does not fit either
