"""The scheduler: one thread that moves jobs from the store to an executor and back.

It claims queued jobs while the executor has free workers, applies the executor's events to the
store (progress, success, failure, worker crash with retry), enforces each attempt's wall-clock
limit and stops the workers of jobs canceled through the API. At shutdown the running jobs are
put back in the queue, so that they run again when the server starts next.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from schemas.jobs import AttemptOutcome, JobStatus
from service.datadir import tidy_job_dir
from service.executors.local import (
    Event,
    Executor,
    Task,
    TaskDone,
    TaskFailed,
    TaskProgress,
    TaskStarted,
)
from service.jobs.store import JobStore
from service.logs import job_context

log = logging.getLogger(__name__)

TIME_LIMIT_ERROR = "time limit exceeded"


@dataclass
class _Running:
    attempt: int
    deadline: float


class Scheduler:
    """Drives ``executor`` from a background thread; see the module docstring."""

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
        self._check_running()
        self._reconcile()
        self._dispatch()
        now = time.monotonic()
        next_deadline = min((r.deadline for r in self._running.values()), default=now + 0.25)
        timeout = max(0.0, min(0.25, next_deadline - now))
        for event in self._executor.poll(timeout):
            with job_context(event.job_id):
                self._apply(event)
        self._check_deadlines()

    def _dispatch(self) -> None:
        while self._executor.free_slots() > 0 and not self._stop.is_set():
            job = self._store.claim_next()
            if job is None:
                return
            task = Task(job.id, job.attempts, job.request, str(self.job_dir(job.id)))
            self._executor.submit(task)
            self._running[job.id] = _Running(job.attempts, time.monotonic() + self._timeout)
            log.info("job %s attempt %d started", job.id, job.attempts)

    def _apply(self, event: Event) -> None:
        run = self._running.get(event.job_id)
        if run is None or run.attempt != event.attempt:
            return
        if isinstance(event, TaskProgress):
            self._store.set_progress(event.job_id, event.attempt, event.stage, event.fraction)
            return
        if isinstance(event, TaskStarted):
            if self._store.attempt_started(event.job_id, event.attempt, event.worker):
                log.warning(
                    "job %s attempt %d runs again on %s (its worker was lost)",
                    event.job_id,
                    event.attempt,
                    event.worker,
                )
            return
        del self._running[event.job_id]
        if isinstance(event, TaskDone):
            s = event.summary
            self._store.succeed(
                event.job_id,
                event.attempt,
                str(s["result_status"]),
                None if s.get("exchanges") is None else int(s["exchanges"]),
                s.get("archive_error"),
                mode=s.get("mode"),
                planning_seconds=s.get("planning_seconds"),
            )
            log.info("job %s succeeded (%s)", event.job_id, s.get("result_status"))
            self._tidy(event.job_id, keep_results=True)
        elif isinstance(event, TaskFailed) and event.crashed:
            self._crashed(event)
        elif isinstance(event, TaskFailed):
            self._store.fail(event.job_id, event.attempt, event.error)
            log.info("job %s failed: %s", event.job_id, event.error)
            self._tidy(event.job_id, keep_results=False)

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
        # A killed worker may have left a plan and half an archive; the next attempt starts clean.
        self._tidy(event.job_id, keep_results=False)

    def _check_deadlines(self) -> None:
        now = time.monotonic()
        for job_id, run in list(self._running.items()):
            if now >= run.deadline:
                self._executor.cancel(job_id)
                del self._running[job_id]
                self._store.fail(
                    job_id, run.attempt, TIME_LIMIT_ERROR, outcome=AttemptOutcome.timed_out
                )
                log.info("job %s: %s", job_id, TIME_LIMIT_ERROR)
                self._tidy(job_id, keep_results=False)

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
                self._store.end_attempt(job_id, run.attempt, AttemptOutcome.canceled, error)
                log.info("job %s stopped (%s)", job_id, job.status if job else "gone")
                self._tidy(job_id, keep_results=False)

    def _tidy(self, job_id: str, keep_results: bool) -> None:
        """An attempt ended (its worker stopped): no partial file stays in the job's folder, and
        no result unless the job succeeded (:func:`service.datadir.tidy_job_dir`)."""
        tidy_job_dir(self.job_dir(job_id), keep_results)

    def _reconcile(self) -> None:
        """Requeue jobs marked running that no worker runs (e.g. after a failed tick)."""
        now = time.monotonic()
        if now - self._last_reconcile < 5.0:
            return
        self._last_reconcile = now
        for job_id, attempt in self._store.running():
            orphan = "no worker ran it (the scheduler lost track of it); requeued"
            if job_id not in self._running and self._store.requeue(job_id, attempt, orphan):
                log.warning("job %s was marked running without a worker; requeued", job_id)

    def _shutdown(self) -> None:
        interrupted = self._executor.shutdown(self._shutdown_timeout)
        for task in interrupted:
            self._store.requeue(task.job_id, task.attempt, "the server shut down while it ran")
            # It runs again from the start: a half-written archive must not wait for that.
            self._tidy(task.job_id, keep_results=False)
        if interrupted:
            log.info("requeued %d running job(s) for the next start", len(interrupted))
        self._running.clear()
