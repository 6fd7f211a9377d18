"""The code that runs on Dask workers: one planning job per task, its cells fanned out as tasks.

:class:`service.executors.dask_cluster.DaskExecutor` submits :func:`run_job` under the key
:func:`job_key`. The job task

- reports ``start``, ``progress`` and ``end`` as structured events on :data:`TOPIC`
  (``Worker.log_event``; the API server subscribes to the topic and reads them as
  :class:`JobEvent`);
- secedes from the worker's thread pool at once (``distributed.secede``) and submits the cells of
  the tunnel as ``solve_cells`` tasks, which hold the worker threads. A job is a coordinator plus
  its serial stages: if it held a thread, the cells of other jobs sent to its worker would wait
  behind its search (seconds), while the cluster's other threads sit idle;
- stops when the server sets the job's cancel :class:`distributed.Event`, or when the scheduler
  releases the task (its future cancelled, or the API server gone): :class:`CancelWatch`;
- returns :class:`JobPlanned` (the plan result, the MCAP archive bytes and the job's summary),
  :class:`JobFailed` or :class:`JobCanceled`, so a worker never needs the server's data
  directory: the server writes the files.

Run workers with one thread each (``dask worker --nthreads 1``; more processes with
``--nworkers``): the planner's compiled cube programs are per process and not thread-safe, so a
lock lets one ``solve_cells`` at a time run per process.
"""

from __future__ import annotations

import ctypes
import logging
import os
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

from dask.typing import Key
from distributed import Client, Event, KilledWorker, Worker, get_client, get_worker, secede, wait

from pcg.errors import Cancelled
from pcg.model import PlanOutput
from service.datadir import ARCHIVE_FILE
from service.executors.base import JobSummary
from service.executors.worker import (
    WorkerConfig,
    describe_failure,
    load_problem,
    write_job_archive,
)

if TYPE_CHECKING:  # pcg.pipeline pulls in the solvers: imported where a job runs
    from pcg.fanout import ChunkResult
    from pcg.pipeline import Mapper

log = logging.getLogger(__name__)

TOPIC = "pcg-jobs"
_WAIT_STEP = 0.25  # seconds between cancel checks while the cells are solved elsewhere
# One cube program solve at a time per worker process (see the module docstring).
_SOLVER_LOCK = threading.Lock()


@dataclass(frozen=True)
class JobPlanned:
    """The job planned: its plan result (JSON), its archive (None: ``summary.archive_error``)."""

    result: dict[str, Any]
    archive: bytes | None
    summary: JobSummary


@dataclass(frozen=True)
class JobFailed:
    error: str


@dataclass(frozen=True)
class JobCanceled:
    """The job stopped at the server's request (or nobody wanted its result any more)."""


JobOutcome = JobPlanned | JobFailed | JobCanceled


@dataclass(frozen=True)
class JobEvent:
    """A job task's ``start``, ``progress`` or ``end`` on :data:`TOPIC`, as the server reads it.
    ``Worker.log_event`` carries plain data through the Dask scheduler, so :func:`run_job` sends
    a dict (its ``emit``) and the server reads it back with :meth:`read`."""

    kind: str
    job_id: str
    attempt: int
    worker: str  # start: the worker's address
    stage: str  # progress
    fraction: float

    @classmethod
    def read(cls, msg: dict[str, Any]) -> JobEvent:
        return cls(
            kind=str(msg.get("kind")),
            job_id=str(msg.get("job_id")),
            attempt=int(msg.get("attempt", -1)),
            worker=str(msg.get("worker")),
            stage=str(msg.get("stage")),
            fraction=float(msg.get("fraction", 0)),
        )


def job_key(job_id: str, attempt: int) -> str:
    return f"pcg-job-{job_id}-{attempt}"


def cancel_event_name(job_id: str, attempt: int) -> str:
    return f"pcg-cancel-{job_id}-{attempt}"


def run_job(job_id: str, attempt: int, request_json: str, config: WorkerConfig) -> JobOutcome:
    """Plan one request on this worker."""
    from pcg.pipeline import plan
    from schemas.convert import output_to_result

    worker, client = get_worker(), get_client()

    def emit(kind: str, **fields: Any) -> None:
        worker.log_event(TOPIC, {"kind": kind, "job_id": job_id, "attempt": attempt, **fields})

    emit("start", worker=worker.address, pid=os.getpid())
    key = worker.get_current_task()
    secede()
    event = Event(cancel_event_name(job_id, attempt), client=client)
    watch = CancelWatch(event, lambda: _released(worker, key))
    last_time, last_stage = 0.0, ""

    def progress(stage: str, fraction: float) -> None:
        nonlocal last_time, last_stage
        watch.check()
        now = time.monotonic()
        if stage != last_stage or now - last_time >= config.progress_interval:
            last_time, last_stage = now, stage
            emit("progress", stage=stage, fraction=float(fraction))

    started = time.monotonic()
    try:
        with watch:
            request, problem = load_problem(request_json, config)
            threads = _cluster_threads(client)
            mapper: Mapper = _solve_here
            if threads > 1:
                problem = replace(problem, options=replace(problem.options, workers=threads))
                mapper = _fanout(client, watch)
            output = plan(problem, progress, mapper)
        plan_result = output_to_result(output)
        result = plan_result.model_dump(mode="json")
        planned = time.monotonic() - started
        emit("progress", stage="archive", fraction=1.0)
        archive, archive_error = _archive_bytes(request, output, result, job_id, attempt, planned)
    except Cancelled:
        return JobCanceled()
    except KilledWorker as exc:
        return JobFailed(f"Dask workers kept dying while solving cells ({exc})")
    except Exception as exc:
        return JobFailed(describe_failure(exc, job_id))
    finally:
        emit("end", canceled=watch.cancelled)
    summary = JobSummary.of(plan_result, archive_error, time.monotonic() - started, planned)
    return JobPlanned(result, archive, summary)


def solve_cells(fn: Callable[..., ChunkResult], *args: Any) -> ChunkResult:
    """One work unit of a job (``pcg.fanout.solve_triples``), one at a time per process."""
    with _SOLVER_LOCK:
        return fn(*args)


def _solve_here(
    fn: Callable[..., ChunkResult], args_list: list[tuple[Any, ...]]
) -> list[ChunkResult]:
    return [solve_cells(fn, *args) for args in args_list]


def _fanout(client: Client, watch: CancelWatch) -> Mapper:
    """A ``mapper`` for :func:`pcg.pipeline.plan` that runs each work unit as a cluster task."""

    def mapper(
        fn: Callable[..., ChunkResult], args_list: list[tuple[Any, ...]]
    ) -> list[ChunkResult]:
        with watch.uninterruptible():
            futures = [client.submit(solve_cells, fn, *args, pure=False) for args in args_list]
            try:
                while True:
                    watch.check()
                    try:
                        wait(futures, timeout=_WAIT_STEP)
                        break
                    except TimeoutError:
                        continue
                return list(client.gather(futures))
            except BaseException:
                client.cancel([f for f in futures if not f.done()])
                raise

    return mapper


def _released(worker: Worker, key: Key) -> bool:
    """Whether the scheduler let go of this task: its future was cancelled, or its client (the
    API server) is gone. The worker keeps running a released task to its end otherwise."""
    try:
        task = worker.state.tasks.get(key)
    except Exception:  # the worker's internals moved: rely on the cancel event alone
        return False
    return task is None or task.state == "cancelled"


def _cluster_threads(client: Client) -> int:
    """Worker threads in the cluster now (1 if the scheduler does not answer)."""
    try:
        return max(1, int(sum(client.nthreads().values())))
    except Exception:  # planning on this worker alone beats failing the job
        log.warning("could not count the cluster's workers; solving cells here", exc_info=True)
        return 1


def _archive_bytes(
    request: dict[str, Any],
    output: PlanOutput,
    result: dict[str, Any],
    job_id: str,
    attempt: int,
    seconds: float,
) -> tuple[bytes | None, str | None]:
    with tempfile.TemporaryDirectory(prefix="pcg-job-") as tmp:
        path = Path(tmp) / ARCHIVE_FILE
        error = write_job_archive(
            path, request, output, result, job_id, attempt, seconds, "pcg dask worker"
        )
        return (None if error else path.read_bytes()), error


class CancelWatch:
    """Stops the job thread soon after the server sets the job's cancel Event (or ``released()``
    says that nobody wants the result any more).

    A daemon thread long-polls the Event. When it is set, :attr:`cancelled` becomes true (the
    progress callback and the fan-out check it) and ``Cancelled`` is raised asynchronously in
    the job thread (``PyThreadState_SetAsyncExc``): the planner calls its progress callback
    seconds apart (the search of the 60-wall example runs for seconds without one), while an
    asynchronous exception lands at the next bytecode, i.e. between two solver calls. It is
    never raised inside Dask client code (:meth:`uninterruptible`) nor after the watched block.
    """

    def __init__(
        self, event: Event, released: Callable[[], bool] = lambda: False, poll: float = 1.0
    ) -> None:
        self._event = event
        self._released = released
        self._poll = poll
        self._lock = threading.Lock()
        self._over = threading.Event()
        self._thread_id = 0
        self._interruptible = True
        self._injected = False
        self.cancelled = False

    def __enter__(self) -> CancelWatch:
        self._thread_id = threading.get_ident()
        threading.Thread(target=self._watch, name="pcg-cancel-watch", daemon=True).start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        with self._lock:
            self._over.set()
            injected = self._injected
        if injected:
            _async_raise(self._thread_id, None)  # drop it if it has not been raised yet
        if self.cancelled and exc_type is None:
            raise Cancelled("canceled")

    def check(self) -> None:
        if self.cancelled:
            raise Cancelled("canceled")

    @contextmanager
    def uninterruptible(self) -> Iterator[None]:
        with self._lock:
            self._interruptible = False
        try:
            yield
        finally:
            with self._lock:
                self._interruptible = True
        self.check()

    def _watch(self) -> None:
        while not self._over.is_set():
            try:
                if not self._event.wait(timeout=self._poll) and not self._released():
                    continue
            except Exception:  # the scheduler is unreachable for now: keep watching
                if not self._released():
                    self._over.wait(self._poll)
                    continue
            with self._lock:
                if self._over.is_set():
                    return
                self.cancelled = True
                if self._interruptible:
                    self._injected = True
                    _async_raise(self._thread_id, Cancelled)
            try:
                self._event.clear()  # seen: the scheduler may forget it
            except Exception:
                pass
            return


def _async_raise(thread_id: int, exc_type: type[BaseException] | None) -> None:
    """Raise ``exc_type`` in the thread ``thread_id`` at its next bytecode (None: clear it)."""
    ctypes.pythonapi.PyThreadState_SetAsyncExc(
        ctypes.c_ulong(thread_id), ctypes.py_object(exc_type) if exc_type else None
    )
