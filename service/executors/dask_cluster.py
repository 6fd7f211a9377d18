"""The Dask-cluster executor: the :class:`~service.executors.base.Executor` interface on a cluster.

``pcg serve --executor tcp://HOST:8786`` keeps the job store and the job files on the API
server and runs each attempt as one task, :func:`service.executors.dask_job.run_job`, whose
cells fan out over every worker. The task returns the plan result, the archive bytes and the
job's summary (:class:`~service.executors.dask_job.JobPlanned`); this module writes the files.
Progress arrives as structured events (``Client.subscribe_topic``); a cancel sets the attempt's
:class:`distributed.Event`, which the task watches, and cancels its future.

Nothing of a job stays on the scheduler once it has ended: the only shared object is the cancel
Event, set only for a task that has started (one that has not is stopped by cancelling its
future, which its watch also notices) and deleted (``Event.clear``, which drops an Event nobody
waits on) when the task reports its end, or when it does not within ``drain_timeout``.

Failures:
- a worker lost mid-job: the Dask scheduler runs the task again on another worker (its
  ``distributed.scheduler.allowed-failures``, 3 by default); past that the task ends with
  ``KilledWorker``, reported as a crash, which the service retries ``worker_retries`` times;
- the scheduler lost: the client's futures are cancelled; the attempts are reported as crashed
  and the client reconnects in the background (no free slots meanwhile, so jobs stay queued);
- every network call is bounded: connects by ``connect_timeout``, result transfers by
  ``result_timeout``; they run on a control thread, which the scheduler thread waits for only
  at start (at most ``START_WAIT``) and at shutdown (at most its timeout).

At most one attempt runs per worker thread of the cluster; a canceled attempt that had started
keeps its slot until the task reports its end (or ``drain_timeout`` passes).
"""

from __future__ import annotations

import logging
import os
import queue
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import wait as wait_all
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from distributed import Client, Event, Future, KilledWorker

from service.atomic import job_folder, write_bytes_atomic, write_json_atomic
from service.datadir import ARCHIVE_FILE, PLAN_FILE, discard_job_files
from service.executors.base import Event as TaskEvent
from service.executors.base import (
    Executor,
    Task,
    TaskDone,
    TaskFailed,
    TaskProgress,
    TaskStarted,
    WorkerInfo,
)
from service.executors.dask_job import (
    TOPIC,
    JobEvent,
    JobFailed,
    JobOutcome,
    JobPlanned,
    cancel_event_name,
    job_key,
    run_job,
)
from service.executors.worker import WorkerConfig, storage_failure

log = logging.getLogger(__name__)

REFRESH_INTERVAL = 1.0  # seconds between looks at the cluster's workers
RECONNECT_WAIT = 2.0  # seconds between connection attempts (each one up to connect_timeout)
START_WAIT = 3.0  # seconds the server's start waits for the first connection
_LIVE = {"running", "connecting"}


@dataclass
class _Run:
    task: Task
    key: str
    future: Future[JobOutcome] | None
    worker: str | None = None  # the worker running it (from its start event)
    fetching: bool = False


@dataclass
class _Worker:
    nthreads: int
    pid: int | None
    first_seen: float


# What the control thread and Dask's threads tell the scheduler thread, through the inbox.


@dataclass(frozen=True)
class _Connected:
    client: Client


@dataclass(frozen=True)
class _ConnectFailed:
    error: str


@dataclass(frozen=True)
class _FutureDone:
    """The future of the task ``key`` ended in some way (done, error, cancelled)."""

    key: str


@dataclass(frozen=True)
class _Outcome:
    """How the attempt of the task ``key`` ended."""

    key: str
    event: TaskDone | TaskFailed


@dataclass(frozen=True)
class _WorkersSeen:
    cluster: dict[str, _Worker]


_Inbox = _Connected | _ConnectFailed | JobEvent | _FutureDone | _Outcome | _WorkersSeen


class DaskExecutor(Executor):
    """Runs tasks on the Dask cluster whose scheduler listens at ``address``."""

    def __init__(
        self,
        address: str,
        config: WorkerConfig,
        connect_timeout: float = 10.0,
        result_timeout: float = 60.0,
        drain_timeout: float = 30.0,
    ) -> None:
        self._address = address
        self._config = config
        self._connect_timeout = connect_timeout
        self._result_timeout = result_timeout
        self._drain_timeout = drain_timeout
        self._inbox: queue.Queue[_Inbox | None] = queue.Queue()  # None: a wake-up
        self._control = ThreadPoolExecutor(1, thread_name_prefix="pcg-dask-control")
        self._client: Client | None = None
        self._connecting = False
        self._next_connect = 0.0
        self._refreshing = False
        self._last_refresh = 0.0
        self._runs: dict[str, _Run] = {}  # job id -> the attempt running on the cluster
        self._draining: dict[str, float] = {}  # key of a canceled task -> give up waiting at
        self._cancel_events: dict[str, str] = {}  # key of a canceled task -> its Event's name
        self._cluster: dict[str, _Worker] = {}
        self._info_lock = threading.Lock()
        self._info: list[WorkerInfo] = []
        self._workers_gone = 0
        self._closed = False

    # --- lifecycle ------------------------------------------------------------------------

    def start(self) -> None:
        # Connect in the background; wait a little, so that a running cluster is in use when
        # the server says it is ready, but start anyway when the cluster is not up (yet).
        self._connecting = True
        attempt = self._control.submit(self._connect)
        wait_all([attempt], timeout=min(START_WAIT, self._connect_timeout))
        while not self._inbox.empty():
            self._take(self._inbox.get_nowait(), [])
        if self._client is not None:
            self._refresh(self._client)

    def _connect(self) -> None:
        """Control thread: connect and subscribe; the result goes to the inbox."""
        try:
            client = Client(
                self._address,
                timeout=self._connect_timeout,
                set_as_default=False,
                name="pcg-api",
            )
            client.subscribe_topic(TOPIC, self._on_cluster_event)
        except Exception as exc:
            self._inbox.put(_ConnectFailed(f"{type(exc).__name__}: {exc}"))
        else:
            self._inbox.put(_Connected(client))

    def _on_cluster_event(self, event: tuple[float, dict[str, Any]]) -> None:
        self._inbox.put(JobEvent.read(event[1]))

    def shutdown(self, timeout: float) -> list[Task]:
        interrupted = [run.task for run in self._runs.values()]
        client = self._client
        pending = []
        if client is not None:
            # Stop the running tasks (they would finish for nobody), then leave the cluster.
            pending = [
                self._control.submit(self._stop_remote, client, r, r.worker is not None)
                for r in self._runs.values()
            ]
            pending.append(self._control.submit(client.close, timeout=max(0.5, timeout / 2)))
        self._runs.clear()
        wait_all(pending, timeout=timeout)
        self._control.shutdown(wait=False, cancel_futures=True)
        with self._info_lock:
            self._closed = True
            self._info = []
        return interrupted

    # --- tasks ----------------------------------------------------------------------------

    def free_slots(self) -> int:
        if self._client is None or self._client.status != "running":
            return 0
        threads = sum(w.nthreads for w in self._cluster.values())
        return max(0, threads - len(self._runs) - len(self._draining))

    def submit(self, task: Task) -> None:
        # No worker restrictions: Dask spreads the job tasks well enough, and a task restricted to
        # a worker that died while no other was up would never run (Dask does not re-check the
        # restrictions of unrunnable tasks when a worker arrives).
        key = job_key(task.job_id, task.attempt)
        run = self._runs[task.job_id] = _Run(task, key, None)
        client = self._client
        try:
            if client is None:
                raise RuntimeError("not connected")
            run.future = client.submit(
                run_job, task.job_id, task.attempt, task.request, self._config, key=key, pure=False
            )
        except Exception as exc:
            lost = client is None or client.status != "running"  # a crash, retried; else a bug
            error = f"could not submit to the Dask scheduler: {exc}"
            self._inbox.put(_Outcome(key, TaskFailed(task.job_id, task.attempt, error, lost)))
            return
        # Called on a Dask thread when the task ends in any way (done, error, cancelled).
        run.future.add_done_callback(lambda _, key=key: self._inbox.put(_FutureDone(key)))
        self._publish()

    def cancel(self, job_id: str) -> bool:
        run = self._runs.pop(job_id, None)
        if run is None:
            return False
        log.info("canceling %s on the cluster (worker %s)", run.key, run.worker or "none yet")
        started = run.worker is not None
        if started:
            self._draining[run.key] = time.monotonic() + self._drain_timeout
            self._cancel_events[run.key] = cancel_event_name(run.task.job_id, run.task.attempt)
        if self._client is not None and run.future is not None:
            self._control.submit(self._stop_remote, self._client, run, started)
        self._publish()
        return True

    @staticmethod
    def _stop_remote(client: Client, run: _Run, started: bool) -> None:
        """Control thread: tell a started task to stop (its Event), and forget its future.

        A task not started yet gets no Event (nothing would delete it if it never starts):
        cancelling its future is enough, and if it is starting right now its watch sees it
        released."""
        try:
            if started:
                Event(cancel_event_name(run.task.job_id, run.task.attempt), client=client).set()
            if run.future is not None:
                run.future.cancel()
        except Exception as exc:
            log.warning("could not cancel %s on the cluster: %s", run.key, exc)

    def _forget_event(self, key: str) -> None:
        """Delete the cancel Event of ``key`` on the scheduler (after the task has ended). Runs
        on the control thread after the ``set`` of the same Event, which it queued earlier."""
        name, client = self._cancel_events.pop(key, None), self._client
        if name is not None and client is not None:
            self._control.submit(self._clear_remote, client, name)

    @staticmethod
    def _clear_remote(client: Client, name: str) -> None:
        try:
            Event(name, client=client).clear()
        except Exception as exc:
            log.warning("could not delete the Dask Event %s: %s", name, exc)

    def wake(self) -> None:
        self._inbox.put(None)

    def workers(self) -> list[WorkerInfo]:
        with self._info_lock:
            return list(self._info)

    def restarts(self) -> int:
        """Workers that left the cluster while this server was connected (lost or retired)."""
        with self._info_lock:
            return self._workers_gone

    def _publish(self) -> None:
        jobs = {run.worker: run.task.job_id for run in self._runs.values() if run.worker}
        info = [
            WorkerInfo(w.pid, True, jobs.get(a), w.first_seen, address=a)
            for a, w in sorted(self._cluster.items())
        ]
        with self._info_lock:
            if not self._closed:
                self._info = info

    # --- events ---------------------------------------------------------------------------

    def poll(self, timeout: float) -> list[TaskEvent]:
        events: list[TaskEvent] = []
        self._maintain(events)
        try:
            self._take(self._inbox.get(timeout=max(0.0, timeout)), events)
            while not self._inbox.empty():
                self._take(self._inbox.get_nowait(), events)
        except queue.Empty:
            pass
        return events

    def _take(self, item: _Inbox | None, events: list[TaskEvent]) -> None:
        if isinstance(item, JobEvent):
            self._cluster_event(item, events)
        elif isinstance(item, _FutureDone):
            run = self._run_of(item.key)
            if run is not None and not run.fetching:
                run.fetching = True
                self._control.submit(self._fetch, run)
        elif isinstance(item, _Outcome):
            run = self._run_of(item.key)
            if run is not None:
                del self._runs[run.task.job_id]
                events.append(item.event)
                self._publish()
        elif isinstance(item, _WorkersSeen):
            self._refreshing = False
            gone = self._cluster.keys() - item.cluster.keys()
            if gone:
                log.info("Dask worker(s) left the cluster: %s", ", ".join(sorted(gone)))
                with self._info_lock:
                    self._workers_gone += len(gone)
            self._cluster = item.cluster
            self._publish()
        elif isinstance(item, _Connected):
            self._connecting, self._client = False, item.client
            self._cluster = {}  # until the next refresh: no slots on a cluster we have not seen
            log.info("connected to the Dask scheduler at %s", self._address)
        elif isinstance(item, _ConnectFailed):
            self._connecting = False
            self._next_connect = time.monotonic() + RECONNECT_WAIT
            log.warning("cannot reach the Dask scheduler at %s (%s)", self._address, item.error)

    def _run_of(self, key: str) -> _Run | None:
        for run in self._runs.values():
            if run.key == key:
                return run
        return None

    def _cluster_event(self, event: JobEvent, events: list[TaskEvent]) -> None:
        job_id, attempt = event.job_id, event.attempt
        key = job_key(job_id, attempt)
        if event.kind == "end" and self._draining.pop(key, None) is not None:
            log.info("%s stopped on the cluster", key)
            self._forget_event(key)
            return
        run = self._runs.get(job_id)
        if run is None or run.key != key:
            return
        if event.kind == "start":
            if run.worker is not None:
                log.warning(
                    "job %s attempt %d: worker %s was lost; the cluster runs it again on %s",
                    job_id,
                    attempt,
                    run.worker,
                    event.worker,
                )
            run.worker = event.worker
            events.append(TaskStarted(job_id, attempt, run.worker))
            self._publish()
        elif event.kind == "progress":
            events.append(TaskProgress(job_id, attempt, event.stage, event.fraction))

    def _fetch(self, run: _Run) -> None:
        """Control thread: turn a finished future into a TaskDone / TaskFailed event."""
        task, future = run.task, run.future
        if future is None:  # _FutureDone comes only from a submitted future
            return
        event: TaskDone | TaskFailed
        try:
            if future.status == "finished":
                event = self._outcome(task, future.result(timeout=self._result_timeout))
            elif future.status == "error":
                exc = future.exception(timeout=self._result_timeout)
                if isinstance(exc, KilledWorker):
                    error = f"the Dask workers running it died ({exc})"
                    event = TaskFailed(task.job_id, task.attempt, error, crashed=True)
                else:
                    error = f"internal error on the cluster: {type(exc).__name__}: {exc}"
                    event = TaskFailed(task.job_id, task.attempt, error)
            else:  # cancelled by the cluster (we forget the runs we cancel), lost
                error = f"the Dask cluster dropped the task ({future.status}; scheduler lost?)"
                event = TaskFailed(task.job_id, task.attempt, error, crashed=True)
        except Exception as exc:
            error = f"could not fetch the result from the cluster: {type(exc).__name__}: {exc}"
            event = TaskFailed(task.job_id, task.attempt, error, crashed=True)
        finally:
            future.release()
        self._inbox.put(_Outcome(run.key, event))

    def _outcome(self, task: Task, out: JobOutcome) -> TaskDone | TaskFailed:
        if isinstance(out, JobFailed):
            return TaskFailed(task.job_id, task.attempt, out.error)
        if not isinstance(out, JobPlanned):  # it stopped without our asking: as if its worker died
            error = "the task was stopped on the cluster"
            return TaskFailed(task.job_id, task.attempt, error, crashed=True)
        job_dir = Path(task.job_dir)
        try:
            job_folder(job_dir)
            write_json_atomic(job_dir / PLAN_FILE, out.result)
            if out.archive is not None:
                write_bytes_atomic(job_dir / ARCHIVE_FILE, out.archive)
        except OSError as exc:
            discard_job_files(job_dir)  # no plan without its archive, no partial file
            return TaskFailed(task.job_id, task.attempt, storage_failure(exc))
        return TaskDone(task.job_id, task.attempt, out.summary)

    # --- housekeeping (scheduler thread) --------------------------------------------------

    def _maintain(self, events: list[TaskEvent]) -> None:
        now = time.monotonic()
        for key, until in list(self._draining.items()):
            if now >= until:
                log.warning("%s did not report its end in %.0f s", key, self._drain_timeout)
                del self._draining[key]
                self._forget_event(key)
        client = self._client
        if client is not None and client.status not in _LIVE:
            log.warning("the Dask client is %s; reconnecting", client.status)
            for run in self._runs.values():
                error = "lost the connection to the Dask scheduler while planning"
                events.append(TaskFailed(run.task.job_id, run.task.attempt, error, crashed=True))
            self._runs.clear()
            self._draining.clear()
            self._cancel_events.clear()  # a new scheduler holds none of them
            self._client, self._cluster = None, {}
            self._control.submit(client.close, timeout=1.0)  # errors stay in the future
            self._publish()
        if self._client is None:
            if not self._connecting and now >= self._next_connect:
                self._connecting = True
                self._control.submit(self._connect)
            return
        if not self._refreshing and now - self._last_refresh >= REFRESH_INTERVAL:
            self._refreshing, self._last_refresh = True, now
            self._control.submit(self._refresh, self._client)

    def _refresh(self, client: Client) -> None:
        """Control thread: the cluster's workers, their threads and process ids."""
        cluster = dict(self._cluster)
        try:
            nthreads = client.nthreads()
            new = [a for a in nthreads if a not in cluster]
            pids = client.run(os.getpid, workers=new, on_error="return") if new else {}
            now = time.time()
            for a in new:
                pid = pids.get(a)
                cluster[a] = _Worker(0, pid if isinstance(pid, int) else None, now)
            cluster = {a: replace(cluster[a], nthreads=int(n)) for a, n in nthreads.items()}
            # Subscriptions do not survive a reconnect of the client; renewing is idempotent.
            client.subscribe_topic(TOPIC, self._on_cluster_event)
        except Exception as exc:
            log.warning("could not list the Dask workers: %s", exc)
        self._inbox.put(_WorkersSeen(cluster))
