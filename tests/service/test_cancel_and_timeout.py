"""Cancel a queued job (at once) and a running one (its worker stopped at once); time limits."""

from __future__ import annotations

import time
from datetime import datetime

import pytest
from conftest import quick_request, slow_request, wait_until

pytestmark = pytest.mark.timeout(600)

LOADED = 120.0
"""Generous bound on what takes seconds alone (a worker's start-up, a quick job)."""
STOP_BOUND = 5.0
"""Seconds within which a canceled job's worker must be gone. The contract says about 0.5 s
(a 0.5 s grace, then SIGKILL); the rest is room for a loaded machine."""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return not fh.read().split(") ")[-1].startswith("Z")
    except OSError:
        return False


def _planning(job):
    """The job runs and its worker has begun planning (it reported a stage of its own)."""
    return job["status"] == "running" and job["progress"]["stage"] not in ("queued", "starting")


def _seconds(job, start: str, end: str) -> float:
    return (datetime.fromisoformat(job[end]) - datetime.fromisoformat(job[start])).total_seconds()


def test_cancel_queued_and_running_jobs(server_factory):
    server = server_factory(workers=1)
    running = server.submit(slow_request())
    queued = server.submit(quick_request())
    server.wait(running["id"], _planning, timeout=LOADED)

    resp = server.client.post(f"/v1/jobs/{queued['id']}/cancel")
    assert resp.status_code == 200 and resp.json()["status"] == "canceled"

    pid = server.worker_of(running["id"])
    asked = time.monotonic()
    resp = server.client.post(f"/v1/jobs/{running['id']}/cancel")
    assert resp.status_code == 200 and resp.json()["status"] == "canceled"
    wait_until(lambda: not _alive(pid), LOADED, f"the canceled job's worker {pid} to stop")
    stopped = time.monotonic() - asked
    print(f"\ncancel: running job's worker stopped {stopped:.2f} s after the request")
    assert stopped < STOP_BOUND

    for job_id in (running["id"], queued["id"]):
        job = server.job(job_id)
        assert job["status"] == "canceled" and job["result"] is None
        assert job["error"] == "canceled on request"
        assert server.client.get(f"/v1/jobs/{job_id}/plan").status_code == 409
    assert server.client.post(f"/v1/jobs/{queued['id']}/cancel").status_code == 200

    done = server.submit(quick_request())
    assert server.wait(done["id"], timeout=LOADED)["status"] == "succeeded"
    assert server.client.post(f"/v1/jobs/{done['id']}/cancel").status_code == 409
    missing = "00000000-0000-4000-8000-000000000000"
    assert server.client.post(f"/v1/jobs/{missing}/cancel").status_code == 404


def test_time_limit_fails_the_job(server_factory):
    # Between both jobs: the slow one plans for about 10 s alone, the quick one in under
    # 1 s (3 s failed the quick one on a machine loaded 7 deep on 2 cores).
    limit = 5.0
    server = server_factory(workers=1, job_timeout=limit)
    slow = server.submit(slow_request())
    # Without the certificate: the quick job must stay far below the limit on a loaded machine.
    after = server.submit({**quick_request(), "certify": "off"})
    # Behind the slow job on the one worker, the quick one is still queued: no plan yet.
    resp = server.client.get(f"/v1/jobs/{after['id']}/plan")
    assert resp.status_code == 409
    assert resp.json()["detail"] == "the job is queued; its plan is available once it has succeeded"
    job = server.wait(slow["id"], timeout=LOADED)
    assert job["status"] == "failed" and job["error"] == "time limit exceeded", job
    # The limit counts from the job's start on a ready worker; it is stopped soon after.
    ran = _seconds(job, "started_at", "finished_at")
    assert limit <= ran < limit + STOP_BOUND, ran
    resp = server.client.get(f"/v1/jobs/{slow['id']}/plan")
    assert resp.status_code == 409 and "time limit exceeded" in resp.json()["detail"]
    # Queued behind it, the quick job waits for the replacement worker to be ready: the
    # replacement's start-up (seconds) is not taken out of its own limit.
    assert server.wait(after["id"], timeout=LOADED)["status"] == "succeeded"


def test_shutdown_with_a_running_job_is_quick_and_keeps_the_job(server_factory, tmp_path):
    server = server_factory(workers=1)
    busy = server.submit(slow_request())
    server.wait(busy["id"], _planning, timeout=LOADED)
    seconds = server.stop()
    print(f"\nshutdown: {seconds:.2f} s with a job running")
    assert seconds < 10.0  # the scheduler's 5 s shutdown timeout, and room for a loaded machine
    again = server_factory(data_dir=server.data_dir)
    job = again.wait(busy["id"], lambda j: j["status"] == "running", timeout=LOADED)
    assert job["attempts"] == 2  # requeued at shutdown, started again
