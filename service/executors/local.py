"""The local executor: :class:`SpawnPool` runs tasks on worker processes of this machine.

It implements :class:`service.executors.base.Executor` with long-lived worker processes started
with the ``spawn`` method, one task at a time each, talking over a pipe (the messages of
:mod:`service.executors.worker`). A worker that dies (killed, out of memory, a crashing solver)
costs only its own task: the pool reports that task as crashed and starts a replacement.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import socket
import threading
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess

from service.executors.base import (
    Event,
    Executor,
    Task,
    TaskFailed,
    TaskProgress,
    TaskStarted,
    WorkerInfo,
)
from service.executors.worker import FromWorker, StopWorker, WorkerConfig, WorkerReady, worker_main

log = logging.getLogger(__name__)


@dataclass
class _Slot:
    process: BaseProcess | None = None
    conn: Connection | None = None
    task: Task | None = None
    ready: bool = False
    started_at: float = 0.0
    ready_at: float | None = None
    failures: int = 0  # consecutive deaths before ready: backs off a broken environment
    not_before: float = 0.0


class SpawnPool(Executor):
    """``size`` supervised spawn worker processes running :func:`.worker.worker_main`."""

    def __init__(self, size: int, config: WorkerConfig, cancel_grace: float = 0.5) -> None:
        self._ctx = multiprocessing.get_context("spawn")
        self._config = config
        self._grace = cancel_grace
        self._slots = [_Slot() for _ in range(size)]
        self._info_lock = threading.Lock()
        self._info: list[WorkerInfo] = []
        self._closed = False
        self._started: list[Event] = []  # TaskStarted of the tasks submitted since the last poll
        self._spawned = 0
        self._host = socket.gethostname()
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)

    # --- lifecycle ------------------------------------------------------------------------

    def start(self) -> None:
        for slot in self._slots:
            self._spawn(slot)
        self._publish()

    def _spawn(self, slot: _Slot) -> None:
        parent_conn, child_conn = self._ctx.Pipe(duplex=True)
        process = self._ctx.Process(
            target=worker_main,
            args=(child_conn, os.getpid(), self._config),
            name="pcg-worker",
            daemon=True,
        )
        process.start()
        child_conn.close()
        slot.process, slot.conn, slot.task, slot.ready = process, parent_conn, None, False
        slot.started_at, slot.ready_at = time.time(), None
        with self._info_lock:
            self._spawned += 1
        log.info("started worker pid %s", process.pid)

    def _stop_process(self, slot: _Slot, grace: float) -> None:
        process = slot.process
        if process is None:
            return
        if process.is_alive():
            process.terminate()
            process.join(grace)
            if process.is_alive():
                process.kill()
        process.join(5.0)
        if slot.conn is not None:
            slot.conn.close()
        slot.process, slot.conn, slot.ready = None, None, False

    def shutdown(self, timeout: float) -> list[Task]:
        interrupted = [s.task for s in self._slots if s.task is not None]
        # Ask idle workers to leave and stop busy ones at the same time, then wait for all.
        for slot in self._slots:
            if slot.process is None:
                continue
            if slot.task is None and slot.conn is not None:
                try:
                    slot.conn.send(StopWorker())
                except OSError:
                    slot.process.terminate()
            else:
                slot.process.terminate()
        deadline = time.monotonic() + timeout
        for slot in self._slots:
            if slot.process is not None:
                slot.process.join(max(0.0, deadline - time.monotonic()))
        for slot in self._slots:
            self._stop_process(slot, grace=0.0)
            slot.task = None
        self._publish()
        with self._info_lock:
            self._closed = True
            os.close(self._wake_r)
            os.close(self._wake_w)
        return interrupted

    # --- tasks ----------------------------------------------------------------------------

    def free_slots(self) -> int:
        return sum(1 for s in self._slots if _idle(s))

    def submit(self, task: Task) -> None:
        # Only a worker that said "ready" gets a task: one still starting (2-3 s of imports,
        # e.g. the replacement of a worker stopped at a time limit) would spend the start-up
        # out of the task's time limit, which the scheduler counts from here.
        for slot in self._slots:
            if _idle(slot) and slot.conn is not None:
                slot.task = task
                pid = slot.process.pid if slot.process else None
                self._started.append(TaskStarted(task.job_id, task.attempt, f"{pid}@{self._host}"))
                try:
                    slot.conn.send(task)
                except OSError as exc:
                    # The worker just died; its sentinel reports the task as crashed.
                    log.warning("could not hand job %s to worker: %s", task.job_id, exc)
                self._publish()
                return
        raise RuntimeError("no free worker")

    def cancel(self, job_id: str) -> bool:
        for slot in self._slots:
            if slot.task is not None and slot.task.job_id == job_id:
                log.info(
                    "stopping worker pid %s (job %s)", slot.process and slot.process.pid, job_id
                )
                slot.task = None
                self._stop_process(slot, self._grace)
                self._spawn(slot)
                self._publish()
                return True
        return False

    def wake(self) -> None:
        with self._info_lock:
            if self._closed:
                return
            try:
                os.write(self._wake_w, b"\0")
            except BlockingIOError:
                pass  # a wake-up is already pending

    def workers(self) -> list[WorkerInfo]:
        with self._info_lock:
            return list(self._info)

    def restarts(self) -> int:
        with self._info_lock:
            return max(0, self._spawned - len(self._slots))

    def _publish(self) -> None:
        info = [
            WorkerInfo(
                pid=s.process.pid if s.process else None,
                alive=bool(s.process and s.process.is_alive()),
                job_id=s.task.job_id if s.task else None,
                started_at=s.started_at,
                ready_at=s.ready_at,
            )
            for s in self._slots
        ]
        with self._info_lock:
            self._info = info

    # --- events ---------------------------------------------------------------------------

    def poll(self, timeout: float) -> list[Event]:
        self._respawn_due()
        waitables: list[Connection | int] = [self._wake_r]
        for slot in self._slots:
            if slot.process is not None and slot.conn is not None:
                waitables += [slot.conn, slot.process.sentinel]
        ready = set(wait(waitables, 0.0 if self._started else timeout))
        if self._wake_r in ready:
            try:
                while os.read(self._wake_r, 4096):
                    pass
            except BlockingIOError:
                pass
        events, self._started = self._started, []
        for slot in self._slots:
            if slot.process is None or slot.conn is None:
                continue
            if slot.conn in ready or slot.process.sentinel in ready:
                self._drain(slot, events)
            if slot.process.sentinel in ready:
                self._died(slot, events)
        if events:
            self._publish()
        return events

    def _drain(self, slot: _Slot, events: list[Event]) -> None:
        conn = slot.conn
        if conn is None:
            return
        try:
            while conn.poll():
                self._handle(slot, conn.recv(), events)
        except (EOFError, OSError):
            pass  # the worker is gone; its sentinel reports it

    def _handle(self, slot: _Slot, msg: FromWorker, events: list[Event]) -> None:
        if isinstance(msg, WorkerReady):
            slot.ready, slot.failures, slot.ready_at = True, 0, time.time()
            return
        task = slot.task
        if task is None or task.job_id != msg.job_id or task.attempt != msg.attempt:
            return  # a message from a task this pool has already given up on
        if not isinstance(msg, TaskProgress):
            slot.task = None  # done or failed: the worker is free again
        events.append(msg)

    def _died(self, slot: _Slot, events: list[Event]) -> None:
        if slot.process is None:
            return
        slot.process.join(1.0)
        code = slot.process.exitcode
        pid = slot.process.pid
        reason = _describe_exit(code)
        job_id = slot.task.job_id if slot.task else None
        log.warning("worker pid %s died (%s)", pid, reason, extra={"job_id": job_id})
        if slot.task is not None:
            events.append(
                TaskFailed(
                    slot.task.job_id,
                    slot.task.attempt,
                    f"worker process {pid} died while planning ({reason})",
                    crashed=True,
                )
            )
            slot.task = None
        # A worker that exits with an error before it is ready (e.g. an import failing) points
        # at a broken environment: back off instead of restarting it in a tight loop.
        if not slot.ready and code is not None and code > 0:
            slot.failures += 1
        if slot.conn is not None:
            slot.conn.close()
        slot.process, slot.conn = None, None
        slot.not_before = time.monotonic() + min(30.0, 0.5 * (2 ** min(slot.failures, 6) - 1))
        self._respawn_due()

    def _respawn_due(self) -> None:
        now = time.monotonic()
        for slot in self._slots:
            if slot.process is None and slot.not_before <= now:
                self._spawn(slot)
                self._publish()


def _idle(slot: _Slot) -> bool:
    """The slot's worker has started (its imports done) and runs no task."""
    return slot.process is not None and slot.ready and slot.task is None


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "still running"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        hint = " - out of memory or killed" if -code == signal.SIGKILL else ""
        return f"killed by {name}{hint}"
    return f"exit code {code}"
