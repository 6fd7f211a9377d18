"""The job record's ``attempt_log`` on the local pool: every run with its worker, times, outcome.

One server for the module (two workers). A worker SIGKILLed mid-job leaves a ``crashed`` run
and a ``succeeded`` rerun on another worker; a cancel closes its run as ``canceled``; a server
stopped mid-job leaves ``requeued``, and the next server runs it again. Then the store's own
rules: a second start of one attempt (a Dask rerun) closes the first run as ``lost``, deleting a
job deletes its attempts, a restart closes running attempts as ``requeued``.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import sqlite3
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path
from typing import Any

import pytest
from conftest import Server, quick_request, slow_request
from tunnels import straight_request

from schemas.jobs import AttemptOutcome
from service.jobs.store import JobStore

pytestmark = pytest.mark.timeout(300)

LOADED = 120.0
HOST = socket.gethostname()


def medium_request() -> dict[str, Any]:
    """Plans for a few seconds (mostly certification, with progress), long enough to be killed
    mid-job."""
    return straight_request(3000, cubes_per_cell=10)


def planning(job: dict[str, Any]) -> bool:
    return job["status"] == "running" and job["progress"]["stage"] not in ("queued", "starting")


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    tmp = tmp_path_factory.mktemp("attempts")
    # A short shutdown: a replacement worker still starting need not be waited for.
    server = Server(tmp / "data", tmp / "server.log", workers=2, shutdown_timeout=1).start()
    try:
        yield server
    finally:
        server.stop()
        server.client.close()


def assert_times(run: dict[str, Any]) -> None:
    assert run["finished_at"] is not None, run
    assert datetime.fromisoformat(run["started_at"]) <= datetime.fromisoformat(run["finished_at"])


def test_a_killed_worker_leaves_a_crashed_run_and_a_rerun(server: Server) -> None:
    job = server.submit(medium_request())
    assert job["attempt_log"] == []
    server.wait(job["id"], planning, timeout=LOADED, interval=0.02)
    pid = server.worker_of(job["id"], timeout=LOADED)
    running = server.job(job["id"])["attempt_log"]
    assert [(r["attempt"], r["worker"], r["outcome"]) for r in running] == [
        (1, f"{pid}@{HOST}", None)
    ]
    os.kill(pid, signal.SIGKILL)

    done = server.wait(job["id"], timeout=LOADED)
    assert done["status"] == "succeeded" and done["attempts"] == 2, done
    crashed, rerun = done["attempt_log"]
    assert crashed["attempt"] == 1 and crashed["worker"] == f"{pid}@{HOST}", crashed
    assert crashed["outcome"] == "crashed", crashed
    assert f"worker process {pid} died" in crashed["error"] and "SIGKILL" in crashed["error"]
    assert rerun["attempt"] == 2 and rerun["outcome"] == "succeeded" and rerun["error"] is None
    assert rerun["worker"].endswith(f"@{HOST}") and rerun["worker"] != crashed["worker"]
    for run in (crashed, rerun):
        assert_times(run)
    assert crashed["finished_at"] <= rerun["started_at"]
    # The list shows the same log.
    (listed,) = [j for j in server.client.get("/v1/jobs").json()["jobs"] if j["id"] == job["id"]]
    assert listed["attempt_log"] == done["attempt_log"]


def test_a_cancel_closes_the_run_as_canceled(server: Server) -> None:
    job = server.submit(slow_request())
    server.wait(job["id"], planning, timeout=LOADED)
    canceled = server.client.post(f"/v1/jobs/{job['id']}/cancel").json()
    (run,) = canceled["attempt_log"]
    assert run["outcome"] == "canceled" and run["error"] == "canceled on request", run
    assert_times(run)
    # Canceled at once: if no worker took it yet it has no run, else one canceled run.
    early = server.submit(quick_request())
    server.client.post(f"/v1/jobs/{early['id']}/cancel")
    early = server.job(early["id"])
    assert len(early["attempt_log"]) == early["attempts"] <= 1, early
    assert all(r["outcome"] == "canceled" for r in early["attempt_log"]), early


def test_a_server_stopped_mid_job_leaves_a_requeued_run(server: Server) -> None:
    # Last in the module: it stops the module's server and starts another on its data dir.
    job = server.submit(slow_request())
    server.wait(job["id"], planning, timeout=LOADED)
    # What a worker stopped while writing its archive leaves (the soak benchmark caught one).
    job_dir = server.data_dir / "jobs" / job["id"]
    job_dir.mkdir(parents=True, exist_ok=True)
    (job_dir / ".archive.mcap.1.1.tmp").write_bytes(b"\x89MCAP0\r\n")
    server.stop()
    assert not job_dir.exists() or not any(job_dir.iterdir()), list(job_dir.iterdir())
    log_path = server.log_path.with_name("again.log")
    again = Server(server.data_dir, log_path, workers=1, shutdown_timeout=1).start()
    try:
        rerun = again.wait(job["id"], lambda j: j["attempts"] == 2 and planning(j), timeout=LOADED)
        again.client.post(f"/v1/jobs/{job['id']}/cancel")
        log = again.job(job["id"])["attempt_log"]
    finally:
        again.stop()
        again.client.close()
    assert rerun["status"] == "running", rerun
    stopped, canceled = log
    assert stopped["attempt"] == 1 and stopped["outcome"] == "requeued", stopped
    assert stopped["error"] == "the server shut down while it ran", stopped
    assert canceled["attempt"] == 2 and canceled["outcome"] == "canceled", canceled
    for run in log:
        assert_times(run)


# --- the store's attempts table, directly (no server) -------------------------------------


@pytest.fixture
def store(tmp_path: Path) -> Iterator[JobStore]:
    store = JobStore(tmp_path / "jobs.sqlite3")
    yield store
    store.close()


def _claimed(store: JobStore) -> str:
    job, _ = store.create(json.dumps(quick_request()), "hash", None, max_queue=10)
    claimed = store.claim_next()
    assert claimed is not None and claimed.id == job.id
    return job.id


def test_a_second_start_of_an_attempt_is_a_rerun_after_a_lost_worker(store: JobStore) -> None:
    job_id = _claimed(store)
    assert store.attempt_started(job_id, 1, "tcp://10.0.0.1:4000") is False
    assert store.attempt_started(job_id, 1, "tcp://10.0.0.2:4000") is True
    assert store.succeed(job_id, 1, "found", 3, mode="literal", planning_seconds=0.7)
    lost, rerun = store.attempts([job_id])[job_id]
    assert (lost.attempt, lost.worker, lost.outcome) == (1, "tcp://10.0.0.1:4000", "lost")
    assert lost.error is not None and "tcp://10.0.0.2:4000" in lost.error
    assert (rerun.attempt, rerun.worker, rerun.outcome) == (1, "tcp://10.0.0.2:4000", "succeeded")
    assert store.attempt_started(job_id, 1, "tcp://10.0.0.3:4000") is False  # it has ended
    outcomes = store.attempt_outcomes()
    assert outcomes["lost"] == 1 and outcomes["succeeded"] == 1 and outcomes["running"] == 0
    (times,) = store.planning_times((0.5, 1.0)).items()
    assert times[0] == "literal" and times[1].buckets == [(0.5, 0), (1.0, 1)]
    assert (times[1].count, times[1].total) == (1, 0.7)


def test_deleting_a_job_deletes_its_attempts(store: JobStore, tmp_path: Path) -> None:
    job_id = _claimed(store)
    store.fail(job_id, 1, "time limit exceeded", outcome=AttemptOutcome.timed_out)
    (run,) = store.attempts([job_id])[job_id]
    assert run.outcome == "timed_out" and run.error == "time limit exceeded"
    assert store.delete_finished(job_id)
    with sqlite3.connect(tmp_path / "jobs.sqlite3") as db:
        assert db.execute("SELECT COUNT(*) FROM attempts").fetchone() == (0,)


def test_a_restart_closes_the_running_attempts_as_requeued(store: JobStore) -> None:
    job_id = _claimed(store)
    assert store.recover() == 1
    (run,) = store.attempts([job_id])[job_id]
    assert run.outcome == "requeued" and run.error == "the server stopped while it ran"
    again = store.claim_next()
    assert again is not None and again.attempts == 2
    assert [r.outcome for r in store.attempts([job_id])[job_id]] == ["requeued", None]
