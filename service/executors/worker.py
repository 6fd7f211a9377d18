"""The code that runs inside a worker process: plan one request, write its files, report.

A worker is a long-lived ``spawn`` process started by :class:`service.executors.local.SpawnPool`.
Over its pipe it says :class:`WorkerReady` once, then receives a :class:`~.base.Task` at a time
(or :class:`StopWorker`) and answers with :class:`~.base.TaskProgress` messages, then exactly one
:class:`~.base.TaskDone` or :class:`~.base.TaskFailed` per task. The plan result goes to
``<job_dir>/plan.json`` and the MCAP archive to ``<job_dir>/archive.mcap``
(:mod:`service.datadir`), both written atomically (temporary file, then rename), so a killed
worker never leaves half a file under the final name (:mod:`service.atomic`).
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import logging
import os
import resource
import signal
import sys
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from pcg.model import PlanInput, PlanOutput
from schemas.convert import RequestLimits
from service.atomic import job_folder, write_json_atomic
from service.datadir import ARCHIVE_FILE, PLAN_FILE, discard_job_files
from service.executors.base import JobSummary, Task, TaskDone, TaskFailed, TaskProgress
from service.logs import LogFormat, configure_logging, job_context

log = logging.getLogger(__name__)

_PR_SET_PDEATHSIG = 1


@dataclass(frozen=True)
class WorkerReady:
    """The worker's imports are done: it takes tasks from now on."""

    pid: int


@dataclass(frozen=True)
class StopWorker:
    """Leave at once (sent to an idle worker at shutdown)."""


FromWorker = WorkerReady | TaskProgress | TaskDone | TaskFailed
ToWorker = Task | StopWorker


@dataclass(frozen=True)
class WorkerConfig:
    """What a worker needs to know about the deployment (picklable)."""

    limits: RequestLimits
    progress_interval: float = 0.2
    memory_mb: int | None = None
    log_level: str = "INFO"
    log_format: LogFormat = "text"
    time_budget: float | None = None  # seconds a plan may take (certification stops before)


def worker_main(conn: Connection, parent_pid: int, config: WorkerConfig) -> None:
    """Entry point of a worker process: serve tasks until told to stop or the parent is gone."""
    _die_with_parent(parent_pid)
    # Ctrl-C reaches the whole process group; the server decides what happens to running jobs.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    configure_logging(config.log_level, config.log_format, text_prefix=f"worker[{os.getpid()}] ")
    if config.memory_mb is not None:
        limit = config.memory_mb * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    warm_up()

    conn.send(WorkerReady(os.getpid()))
    while True:
        try:
            msg: ToWorker = conn.recv()
        except (EOFError, OSError):
            return
        if isinstance(msg, StopWorker):
            logging.shutdown()
            os._exit(0)  # nothing to clean up; skips seconds of interpreter teardown
        with job_context(msg.job_id):
            reply = run_task(conn, parent_pid, config, msg)
        conn.send(reply)


def warm_up() -> None:
    """Import what every task needs before the worker says it is ready, so the first job pays
    no more than the others: the planner and its solvers (HiGHS, Clarabel; no scipy: pcg.conic
    builds Clarabel's matrices itself), the request and result models, the archive writer
    (mcap, protobuf)."""
    import clarabel  # type: ignore[import-untyped]  # noqa: F401
    import highspy  # noqa: F401

    import pcg.conic  # noqa: F401
    import pcg.pipeline  # noqa: F401
    import schemas.convert  # noqa: F401
    import schemas.request  # noqa: F401

    try:
        import service.archive.writer  # noqa: F401
    except ImportError:
        pass  # reported on each job's archive_error


def run_task(
    conn: Connection, parent_pid: int, config: WorkerConfig, task: Task
) -> TaskDone | TaskFailed:
    """Plan one request; returns the message that ends the task for the server."""
    from pcg.pipeline import plan
    from schemas.convert import output_to_result

    job_id, attempt, job_dir = task.job_id, task.attempt, Path(task.job_dir)

    last_time, last_stage = 0.0, ""

    def progress(stage: str, fraction: float) -> None:
        if os.getppid() != parent_pid:
            os._exit(1)  # the server is gone; nobody wants this result
        nonlocal last_time, last_stage
        now = time.monotonic()
        if stage != last_stage or now - last_time >= config.progress_interval:
            last_time, last_stage = now, stage
            conn.send(TaskProgress(job_id, attempt, stage, float(fraction)))

    started = time.monotonic()
    try:
        request, problem = load_problem(task.request, config)
        output = plan(problem, progress)
        plan_result = output_to_result(output)
        result = plan_result.model_dump(mode="json")
        job_folder(job_dir)
        write_json_atomic(job_dir / PLAN_FILE, result)
        seconds = time.monotonic() - started
        conn.send(TaskProgress(job_id, attempt, "archive", 1.0))
        archive_error = write_job_archive(
            job_dir / ARCHIVE_FILE, request, output, result, job_id, attempt, seconds
        )
    except OSError as exc:
        # Only the writes raise OSError (planning does no I/O). A job whose files could not be
        # stored fails, and keeps none of them: no plan without its archive, no partial file.
        discard_job_files(job_dir)
        return TaskFailed(job_id, attempt, storage_failure(exc))
    except Exception as exc:
        return TaskFailed(job_id, attempt, describe_failure(exc, job_id))
    summary = JobSummary.of(plan_result, archive_error, time.monotonic() - started, seconds)
    return TaskDone(job_id, attempt, summary)


def load_problem(request_json: str, config: WorkerConfig) -> tuple[dict[str, Any], PlanInput]:
    """The request document and its validated planner input (raises on invalid input)."""
    from schemas.convert import request_to_input
    from schemas.request import PlanRequest

    request = json.loads(request_json)
    problem = request_to_input(PlanRequest.model_validate(request), config.limits)
    if config.time_budget is not None:
        options = dataclasses.replace(problem.options, time_budget=config.time_budget)
        problem = dataclasses.replace(problem, options=options)
    return request, problem


def storage_failure(exc: OSError) -> str:
    """The job's error when its files could not be written (e.g. the disk is full)."""
    return f"could not store the result: {exc.strerror or exc} (errno {exc.errno})"


def describe_failure(exc: Exception, job_id: str) -> str:
    """The job's error for an exception raised while planning; unexpected ones are logged."""
    from service.failures import failure_message

    message = failure_message(exc)
    if message is not None:
        return message
    if isinstance(exc, MemoryError):
        return "out of memory (the worker's memory limit)"
    # A bug: report it on the job, keep the worker serving.
    log.error("job %s failed unexpectedly", job_id, exc_info=exc)
    return f"internal error: {type(exc).__name__}: {exc}"


def write_job_archive(
    path: Path,
    request: dict[str, Any],
    output: PlanOutput,
    result: dict[str, Any],
    job_id: str,
    attempt: int,
    seconds: float,
    written_by: str = "pcg service worker",
) -> str | None:
    """Write the MCAP archive; returns None or why there is none (the plan stands anyway)."""
    try:
        from service.archive.writer import write_archive
    except ImportError as exc:
        return f"the archive writer is not installed ({exc})"
    metadata = {
        "job_id": job_id,
        "attempt": str(attempt),
        "planning_seconds": f"{seconds:.3f}",
        "written_by": written_by,
    }
    try:
        write_archive(path, request, output, result, metadata)
    except OSError:
        raise  # the disk, not the archive: the caller cannot store the job's files
    except MemoryError:
        return "out of memory while writing the archive"
    except Exception as exc:
        log.exception("archive of job %s failed", job_id)
        return f"archive writer failed: {type(exc).__name__}: {exc}"
    return None


def _die_with_parent(parent_pid: int) -> None:
    """Ask Linux to SIGKILL this process when the server dies (e.g. SIGKILL of the server)."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            log.warning("prctl(PR_SET_PDEATHSIG) unavailable; relying on parent checks")
    if os.getppid() != parent_pid:
        os._exit(1)  # the parent died before the request above took effect
