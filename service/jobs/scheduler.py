"""The scheduler: one thread that moves jobs from the store to an executor and back.

It claims queued jobs while the executor has free workers, applies the executor's events to the
store (progress, success, failure, worker crash with retry), enforces each attempt's wall-clock
limit and stops the workers of jobs canceled through the API. At shutdown the running jobs are
put back in the queue, so that they run again when the server starts next.

Store writes can fail (a full disk): the scheduler's own bookkeeping never depends on them. A job
leaves ``_running`` when its worker is done (or stopped), whether or not the store could record
it; what could not be stored waits in ``_pending`` and is written again at the next tick, in
order per job, until it is. So the jobs the store marks running are those of ``_running`` (busy
workers) and those whose end is pending; any other is requeued by the next sweep.

When a write finds the disk full the scheduler holds back what can wait (claiming queued jobs,
recording progress) and gives the writes that end jobs room from the store's reserve
(:mod:`service.jobs.store_writes`). A job whose success cannot be recorded even then fails with
the disk's error and keeps no file. Once there is room again, it carries on.
"""

from __future__ import annotations

import functools
import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from schemas.jobs import AttemptOutcome, JobStatus
from service.datadir import is_disk_full, tidy_job_dir
from service.executors.base import (
    Event,
    Executor,
    Task,
    TaskDone,
    TaskFailed,
    TaskProgress,
    TaskStarted,
)
from service.jobs.store import JobStore
from service.jobs.store_writes import StoreWrites
from service.logs import job_context

log = logging.getLogger(__name__)

TIME_LIMIT_ERROR = "time limit exceeded"
ORPHAN_ERROR = "no worker ran it (the scheduler lost track of it); requeued"
RECONCILE_SECONDS = 5.0


@dataclass
class _Running:
    attempt: int
    deadline: float


@dataclass(frozen=True)
class _Ended:
    """An attempt the scheduler ended itself: at its time limit, because the store no longer
    marks it running (canceled), or because no worker ran it (an orphan, requeued)."""

    job_id: str
    attempt: int
    why: Literal["time limit", "stop", "orphan"]
    error: str


Pending = Event | _Ended


class Scheduler:
    """Drives ``executor`` from a background thread; see the module docstring.

    ``jobs_dir`` is the data dir's ``jobs`` folder; the store's reserve is the data dir's
    ``jobs.sqlite3.reserve``.
    """

    def __init__(
        self,
        store: JobStore,
        executor: Executor,
        jobs_dir: Path,
        job_timeout: float,
        worker_retries: int,
        shutdown_timeout: float = 5.0,
    ) -> None:
        self._store = store
        self._executor = executor
        self._jobs_dir = jobs_dir
        self._timeout = job_timeout
        self._retries = worker_retries
        self._shutdown_timeout = shutdown_timeout
        self._running: dict[str, _Running] = {}
        self._pending: list[Pending] = []
        self._writes = StoreWrites(jobs_dir.parent)
        self._stop = threading.Event()
        self._started = threading.Event()
        self._thread = threading.Thread(target=self._run, name="pcg-scheduler", daemon=True)
        self._last_check = 0.0
        self._last_reconcile = time.monotonic()

    @property
    def executor(self) -> Executor:
        return self._executor

    def job_dir(self, job_id: str) -> Path:
        return self._jobs_dir / job_id

    def start(self) -> None:
        recovered = self._store.recover()
        if recovered:
            log.info("requeued %d job(s) that were running when the server stopped", recovered)
        self._writes.start()
        self._thread.start()
        self._started.wait(30.0)

    def notify(self) -> None:
        """Something changed in the store (a new job, a cancel): look now, not at the next tick."""
        self._executor.wake()

    def stop(self) -> None:
        self._stop.set()
        self._executor.wake()
        self._thread.join(self._shutdown_timeout + 10.0)

    def alive(self) -> bool:
        return self._thread.is_alive()

    # --- the loop -------------------------------------------------------------------------

    def _run(self) -> None:
        # Workers are started from this thread: Linux ties PR_SET_PDEATHSIG to the thread that
        # created the child, and this one lives as long as the pool.
        self._executor.start()
        self._started.set()
        try:
            while not self._stop.is_set():
                try:
                    self._tick()
                except Exception:  # keep scheduling; a bug here must not stop the service
                    log.exception("scheduler tick failed")
                    time.sleep(0.5)
        finally:
            self._shutdown()

    def _tick(self) -> None:
        self._writes.check_room()
        self._check_running()
        self._reconcile()
        self._dispatch()
        now = time.monotonic()
        next_deadline = min((r.deadline for r in self._running.values()), default=now + 0.25)
        timeout = max(0.0, min(0.25, next_deadline - now))
        self._receive(self._executor.poll(timeout))
        self._check_deadlines()
        self._store_pending()

    def _dispatch(self) -> None:
        if self._writes.full:
            return  # a job claimed now would only fail to store its files
        while self._executor.free_slots() > 0 and not self._stop.is_set():
            job, failure = self._writes.write("claim", self._store.claim_next)
            if failure is not None:
                return  # the queued job stays queued; the next tick tries again
            if job is None:
                return
            task = Task(job.id, job.attempts, job.request, str(self.job_dir(job.id)))
            self._executor.submit(task)
            self._running[job.id] = _Running(job.attempts, time.monotonic() + self._timeout)
            log.info("job %s attempt %d started", job.id, job.attempts)

    def _receive(self, events: list[Event]) -> None:
        """Book the executor's events (a finished task's job is no longer running on a worker,
        stored or not) and queue them for the store."""
        for event in events:
            run = self._running.get(event.job_id)
            if run is None or run.attempt != event.attempt:
                continue  # from an attempt this scheduler has stopped already
            if isinstance(event, TaskDone | TaskFailed):
                del self._running[event.job_id]
            self._pending.append(event)

    def _check_deadlines(self) -> None:
        now = time.monotonic()
        for job_id, run in list(self._running.items()):
            if now >= run.deadline:
                self._executor.cancel(job_id)
                del self._running[job_id]
                self._pending.append(_Ended(job_id, run.attempt, "time limit", TIME_LIMIT_ERROR))

    def _check_running(self) -> None:
        """Stop the workers of running jobs that are no longer running in the store (canceled)."""
        now = time.monotonic()
        if now - self._last_check < 0.1:
            return
        self._last_check = now
        for job_id, run in list(self._running.items()):
            job = self._store.get(job_id)
            if job is None or job.status != JobStatus.running or job.attempts != run.attempt:
                self._executor.cancel(job_id)
                del self._running[job_id]
                # The store closes the attempt when it cancels the job; whatever else ended it
                # (another writer of the jobs table), its run ends here.
                error = job.error if job else "the job was deleted"
                self._pending.append(_Ended(job_id, run.attempt, "stop", error or "stopped"))
                log.info("job %s stopped (%s)", job_id, job.status if job else "gone")

    def _reconcile(self) -> None:
        """Requeue jobs marked running that no worker runs and whose end is not pending."""
        now = time.monotonic()
        if now - self._last_reconcile < RECONCILE_SECONDS:
            return
        self._last_reconcile = now
        ending = {p.job_id for p in self._pending if _ends(p)}
        for job_id, attempt in self._store.running():
            if job_id not in self._running and job_id not in ending:
                self._pending.append(_Ended(job_id, attempt, "orphan", ORPHAN_ERROR))

    def _tidy(self, job_id: str, keep_results: bool) -> None:
        """An attempt ended (its worker stopped): no partial file stays in the job's folder, and
        no result unless the job succeeded (:func:`service.datadir.tidy_job_dir`)."""
        tidy_job_dir(self.job_dir(job_id), keep_results)

    def _shutdown(self) -> None:
        self._store_pending()  # what still fails is requeued by the next start (recover)
        interrupted = self._executor.shutdown(self._shutdown_timeout)
        for task in interrupted:
            why = "the server shut down while it ran"
            requeue = functools.partial(self._store.requeue, task.job_id, task.attempt, why)
            self._writes.write("requeue", requeue)
            # It runs again from the start: a half-written archive must not wait for that.
            self._tidy(task.job_id, keep_results=False)
        if interrupted:
            log.info("requeued %d running job(s) for the next start", len(interrupted))
        self._running.clear()

    # --- storing events -------------------------------------------------------------------

    def _store_pending(self) -> None:
        """Write what is pending, in order per job: an event kept for the next tick keeps the
        later events of its job with it (a start before the end), except progress, which
        nothing waits for. Progress of a job no longer running is dropped, and so is progress
        a newer one replaces; while the disk is full progress is not written at all."""
        kept: list[Pending] = []
        waiting: set[str] = set()
        for item in self._current(self._pending):
            if item.job_id in waiting or (self._writes.full and isinstance(item, TaskProgress)):
                left: Pending | None = item
            else:
                with job_context(item.job_id):
                    left = self._store_one(item)
            if left is not None:
                kept.append(left)
                if not isinstance(left, TaskProgress):
                    waiting.add(left.job_id)
        self._pending = kept

    def _current(self, items: list[Pending]) -> list[Pending]:
        """``items`` without progress that no longer says anything: of an attempt that is not
        running, or followed by newer progress of the same job."""
        newer: set[str] = set()
        current: list[Pending] = []
        for item in reversed(items):
            if isinstance(item, TaskProgress):
                run = self._running.get(item.job_id)
                if item.job_id in newer or run is None or run.attempt != item.attempt:
                    continue
                newer.add(item.job_id)
            current.append(item)
        return current[::-1]

    def _store_one(self, item: Pending) -> Pending | None:
        """Store one item; returns None, or what to keep for the next tick. On a full disk the
        reserve is given back a step at a time for every write but progress; a success that
        still cannot be recorded becomes the failure of its job (without its files)."""
        while True:
            _, failure = self._writes.write(_kind(item), functools.partial(self._apply, item))
            if failure is None:
                return None
            if not is_disk_full(failure) or isinstance(item, TaskProgress):
                return item
            if self._writes.give_back_reserve():
                continue
            if not isinstance(item, TaskDone):
                return item
            item = self._unstorable(item, failure)

    def _unstorable(self, event: TaskDone, failure: Exception) -> TaskFailed:
        """The worker stored the job's files but the store cannot record its success: the job
        fails with the disk's error, and its files go (which also frees their room)."""
        self._tidy(event.job_id, keep_results=False)
        error = f"could not store the result: {failure}"
        log.warning("job %s: its success cannot be recorded (%s); it fails", event.job_id, failure)
        return TaskFailed(event.job_id, event.attempt, error)

    def _apply(self, item: Pending) -> None:
        if isinstance(item, TaskProgress):
            self._store.set_progress(item.job_id, item.attempt, item.stage, item.fraction)
        elif isinstance(item, TaskStarted):
            if self._store.attempt_started(item.job_id, item.attempt, item.worker):
                log.warning(
                    "job %s attempt %d runs again on %s (its worker was lost)",
                    item.job_id,
                    item.attempt,
                    item.worker,
                )
        elif isinstance(item, TaskDone):
            s = item.summary
            stands = self._store.succeed(
                item.job_id,
                item.attempt,
                s.result_status,
                s.exchanges,
                s.archive_error,
                mode=s.mode,
                planning_seconds=s.planning_seconds,
            )
            if stands:
                log.info("job %s succeeded (%s)", item.job_id, s.result_status)
            # Not when the job was canceled (or deleted) before its success could be stored.
            self._tidy(item.job_id, keep_results=stands)
        elif isinstance(item, TaskFailed) and item.crashed:
            # A killed worker may have left a plan and half an archive; the next attempt starts
            # clean. Files go before the write: their room may be what the write needs.
            self._tidy(item.job_id, keep_results=False)
            self._crashed(item)
        elif isinstance(item, TaskFailed):
            self._tidy(item.job_id, keep_results=False)
            self._store.fail(item.job_id, item.attempt, item.error)
            log.info("job %s failed: %s", item.job_id, item.error)
        else:
            self._ended(item)

    def _crashed(self, event: TaskFailed) -> None:
        job = self._store.get(event.job_id)
        crashes = (job.crashes if job else 0) + 1
        if crashes <= self._retries:
            self._store.retry(event.job_id, event.attempt, f"{event.error}; retrying")
            log.warning("job %s: %s; retrying", event.job_id, event.error)
        else:
            tries = "once" if crashes == 1 else f"{crashes} times"
            error = f"{event.error}; the worker died {tries}, giving up"
            self._store.fail(event.job_id, event.attempt, error, crashed=True)
            log.warning("job %s failed: %s", event.job_id, error)

    def _ended(self, item: _Ended) -> None:
        if item.why == "orphan":
            if self._store.requeue(item.job_id, item.attempt, item.error):
                log.warning("job %s was marked running without a worker; requeued", item.job_id)
            return
        self._tidy(item.job_id, keep_results=False)
        if item.why == "time limit":
            timed_out = AttemptOutcome.timed_out
            self._store.fail(item.job_id, item.attempt, item.error, outcome=timed_out)
            log.info("job %s: %s", item.job_id, item.error)
        else:
            self._store.end_attempt(item.job_id, item.attempt, AttemptOutcome.canceled, item.error)


def _ends(item: Pending) -> bool:
    """Whether ``item`` ends its job's attempt (once stored, the store no longer runs it)."""
    return not isinstance(item, TaskProgress | TaskStarted)


def _kind(item: Pending) -> str:
    """The kind of write of ``item``, as the log names it."""
    if isinstance(item, TaskProgress):
        return "progress"
    if isinstance(item, TaskStarted):
        return "start"
    if isinstance(item, TaskDone):
        return "success"
    if isinstance(item, TaskFailed):
        return "crash" if item.crashed else "failure"
    return item.why
