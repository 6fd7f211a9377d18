"""A dying worker costs only its own job: retried once, then failed; the others finish."""

from __future__ import annotations

import os
import signal
import time

import pytest
from conftest import quick_request, slow_request, wait_until

pytestmark = pytest.mark.timeout(600)

LOADED = 120.0
"""Generous bound on anything that takes seconds alone (a worker's start-up, a quick job)."""


def _planning(job):
    """The job runs and its worker has begun planning (it reported a stage of its own)."""
    return job["status"] == "running" and job["progress"]["stage"] not in ("queued", "starting")


def test_killed_worker_fails_only_its_job(server_factory):
    server = server_factory(workers=2, worker_retries=1)
    slow = server.submit(slow_request())
    others = [server.submit(quick_request()) for _ in range(6)]

    server.wait(slow["id"], _planning, timeout=LOADED)
    first_pid = server.worker_of(slow["id"], timeout=LOADED)
    killed_at = time.monotonic()
    os.kill(first_pid, signal.SIGKILL)

    # Retried: the job runs again (attempt 2) on a replacement worker, and says why.
    job = server.wait(
        slow["id"],
        lambda j: j["attempts"] >= 2 and j["status"] == "running",
        timeout=LOADED,
        interval=0.05,
    )
    print(
        f"\ncrash: job restarted on a new worker {time.monotonic() - killed_at:.2f} s after "
        "the kill"
    )
    assert job["attempts"] == 2, job
    error = job["error"] or ""
    assert f"worker process {first_pid} died" in error and "SIGKILL" in error, job
    assert error.endswith("; retrying"), job
    second_pid = server.worker_of(slow["id"], timeout=LOADED)
    assert second_pid != first_pid
    server.wait(slow["id"], _planning, timeout=LOADED)
    os.kill(second_pid, signal.SIGKILL)

    job = server.wait(slow["id"], timeout=LOADED)
    assert job["status"] == "failed" and job["attempts"] == 2, job
    assert f"worker process {second_pid} died" in job["error"], job["error"]
    assert "SIGKILL" in job["error"] and job["error"].endswith("the worker died 2 times, giving up")

    for other in others:
        done = server.wait(other["id"], timeout=LOADED)
        assert done["status"] == "succeeded" and done["attempts"] == 1, done
    wait_until(
        lambda: server.client.get("/healthz").json()["workers"]["alive"] == 2,
        LOADED,
        "both workers alive again",
    )
    assert server.client.get("/healthz").json()["status"] == "ok"
    pids = {w["pid"] for w in server.workers()}
    assert first_pid not in pids and second_pid not in pids
    after = server.submit(quick_request())
    assert server.wait(after["id"], timeout=LOADED)["status"] == "succeeded"
