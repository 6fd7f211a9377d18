"""The local executor (service.executors.local.SpawnPool), driven directly from this thread."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from conftest import quick_request, slow_request

from schemas.convert import RequestLimits
from service.datadir import PLAN_FILE
from service.executors.base import Event, Task, TaskDone, TaskFailed, TaskProgress
from service.executors.local import SpawnPool
from service.executors.worker import WorkerConfig

pytestmark = pytest.mark.timeout(300)

START_UP = 120.0
"""Generous bound on a spawned worker's start-up (2-4 s here, more on a loaded machine)."""


@pytest.fixture
def pool() -> Iterator[SpawnPool]:
    pool = SpawnPool(1, WorkerConfig(RequestLimits()), cancel_grace=0.2)
    pool.start()
    yield pool
    pool.shutdown(5.0)


def _task(tmp_path: Path, job_id: str, request: dict[str, object]) -> Task:
    return Task(job_id, 1, json.dumps(request), str(tmp_path / job_id))


def _drive(pool: SpawnPool, until: Callable[[list[Event]], bool], timeout: float) -> list[Event]:
    """Poll ``pool`` until ``until(events so far)``; fails after ``timeout`` seconds."""
    events: list[Event] = []
    deadline = time.monotonic() + timeout
    while not until(events):
        assert time.monotonic() < deadline, f"still waiting after {timeout} s: {events}"
        events += pool.poll(0.1)
    return events


def test_a_starting_worker_gets_no_task(pool: SpawnPool, tmp_path: Path) -> None:
    # Spawned, but still importing the planner: a task handed over now would spend the
    # worker's start-up out of its time limit.
    assert pool.free_slots() == 0
    with pytest.raises(RuntimeError, match="no free worker"):
        pool.submit(_task(tmp_path, "early", quick_request()))
    _drive(pool, lambda _: pool.free_slots() == 1, START_UP)

    slow = _task(tmp_path, "slow", slow_request())
    pool.submit(slow)
    assert pool.free_slots() == 0
    _drive(pool, lambda ev: any(isinstance(e, TaskProgress) for e in ev), 60.0)
    (busy,) = pool.workers()
    assert busy.job_id == "slow" and busy.alive

    # Stopped (a cancel or a time limit): its replacement must start before it takes a task.
    assert pool.cancel("slow")
    (fresh,) = pool.workers()
    assert fresh.pid != busy.pid and fresh.job_id is None
    assert pool.free_slots() == 0
    with pytest.raises(RuntimeError, match="no free worker"):
        pool.submit(_task(tmp_path, "too-soon", quick_request()))
    _drive(pool, lambda _: pool.free_slots() == 1, START_UP)

    pool.submit(_task(tmp_path, "quick", quick_request()))
    events = _drive(pool, lambda ev: any(isinstance(e, TaskDone | TaskFailed) for e in ev), 60.0)
    (done,) = [e for e in events if isinstance(e, TaskDone | TaskFailed)]
    assert isinstance(done, TaskDone) and done.job_id == "quick", done
    assert done.summary.result_status == "found"
    # The summary the store records says what the plan file says.
    plan = json.loads((tmp_path / "quick" / PLAN_FILE).read_text())
    assert plan["exchanges"] is not None and done.summary.exchanges == plan["exchanges"]
    assert done.summary.mode == ("automatic" if plan["stats"]["mode"] == "auto" else "literal")
    assert done.summary.archive_error is None
    assert 0 < done.summary.planning_seconds <= done.summary.seconds
    assert not (tmp_path / "slow" / PLAN_FILE).exists()
