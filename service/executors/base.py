"""The executor interface the scheduler drives, and the messages it exchanges with it.

An :class:`Executor` runs :class:`Task` s outside the server's event loop and reports back
:data:`Event` s from :meth:`Executor.poll`: :class:`TaskStarted`, :class:`TaskProgress`, then
exactly one :class:`TaskDone` (with its :class:`JobSummary`) or :class:`TaskFailed` per attempt.
:class:`service.executors.local.SpawnPool` implements it with local worker processes,
:class:`service.executors.dask_cluster.DaskExecutor` on a Dask cluster.

An executor is driven from one thread (the scheduler's); only :meth:`Executor.wake` and
:meth:`Executor.workers` may be called from other threads. Every message is a frozen dataclass
of plain values, so it pickles over a worker's pipe unchanged.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Literal

from schemas.result import PlanResult

PlanningMode = Literal["automatic", "literal"]
ResultStatus = Literal["found", "no_path", "undecided"]


@dataclass(frozen=True)
class Task:
    """One attempt at one job: the request JSON text and the directory for its files."""

    job_id: str
    attempt: int
    request: str
    job_dir: str


@dataclass(frozen=True)
class JobSummary:
    """What the store records of a planned attempt (the plan itself is in the job's files)."""

    result_status: ResultStatus
    exchanges: int | None
    archive_error: str | None  # why the job has no archive (None: it has one)
    seconds: float  # the whole attempt, archive included
    planning_seconds: float  # the plan alone
    mode: PlanningMode

    @classmethod
    def of(
        cls,
        result: PlanResult,
        archive_error: str | None,
        seconds: float,
        planning_seconds: float,
    ) -> JobSummary:
        return cls(
            result_status=result.status,
            exchanges=result.exchanges,
            archive_error=archive_error,
            seconds=round(seconds, 3),
            planning_seconds=round(planning_seconds, 3),
            # ``cubes_per_cell: "auto"`` or the paper's p, for the metrics.
            mode="automatic" if result.stats.mode == "auto" else "literal",
        )


@dataclass(frozen=True)
class TaskStarted:
    """The task runs on ``worker`` (pid@host, or a Dask worker's address). On a cluster a
    second one for the same attempt means the cluster runs it again (its worker was lost)."""

    job_id: str
    attempt: int
    worker: str


@dataclass(frozen=True)
class TaskProgress:
    job_id: str
    attempt: int
    stage: str
    fraction: float


@dataclass(frozen=True)
class TaskDone:
    """The task wrote its plan (and its archive, unless ``summary.archive_error`` says why not)."""

    job_id: str
    attempt: int
    summary: JobSummary


@dataclass(frozen=True)
class TaskFailed:
    """The task raised (``crashed`` False) or its worker process died (``crashed`` True)."""

    job_id: str
    attempt: int
    error: str
    crashed: bool = False


Event = TaskStarted | TaskProgress | TaskDone | TaskFailed


@dataclass(frozen=True)
class WorkerInfo:
    pid: int | None
    alive: bool
    job_id: str | None
    started_at: float
    address: str | None = None  # a Dask worker's address (None for a local process)
    ready_at: float | None = None  # when it reported ready (None while it starts)


class Executor(ABC):
    """Runs tasks; reports their progress and outcome as events from :meth:`poll`."""

    @abstractmethod
    def start(self) -> None:
        """Start the workers (call from the thread that will drive the executor)."""

    @abstractmethod
    def free_slots(self) -> int:
        """How many tasks can be submitted now and start at once (on workers ready for them)."""

    @abstractmethod
    def submit(self, task: Task) -> None:
        """Start ``task`` on a free worker (only when :meth:`free_slots` > 0)."""

    @abstractmethod
    def cancel(self, job_id: str) -> bool:
        """Stop the task of ``job_id`` if it runs; no further events come for it."""

    @abstractmethod
    def poll(self, timeout: float) -> list[Event]:
        """Wait up to ``timeout`` seconds for events (returns early on :meth:`wake`)."""

    @abstractmethod
    def wake(self) -> None:
        """Interrupt a :meth:`poll` in progress (thread-safe)."""

    @abstractmethod
    def workers(self) -> list[WorkerInfo]:
        """A snapshot of the workers (thread-safe)."""

    @abstractmethod
    def shutdown(self, timeout: float) -> list[Task]:
        """Stop every worker within about ``timeout`` seconds; returns the interrupted tasks."""

    def restarts(self) -> int:
        """Workers replaced since :meth:`start` (died, or stopped to end a task) (thread-safe)."""
        return 0
