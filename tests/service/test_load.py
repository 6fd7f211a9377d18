"""50 concurrent submissions all complete while status requests stay answered."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from conftest import FINISHED, quick_request, slow_request

pytestmark = pytest.mark.timeout(600)

N_JOBS = 50
ALL_DONE = 400.0  # seconds for 50 quick jobs on 2 workers (about 20 s alone; generous)
TYPICAL_LATENCY = 1.0  # seconds, for 95% of the status requests: the event loop never plans
WORST_LATENCY = 5.0  # seconds: a loaded machine may stall a few requests, never many


def test_fifty_concurrent_submissions(server_factory):
    server = server_factory(workers=2)
    request = quick_request()
    started = time.monotonic()

    def submit(_: int) -> str:
        with httpx.Client(base_url=server.url, timeout=30.0) as client:
            resp = client.post("/v1/jobs", json=request)
            assert resp.status_code == 202, resp.text
            job_id: str = resp.json()["id"]
            return job_id

    with ThreadPoolExecutor(max_workers=N_JOBS) as pool:
        ids = list(pool.map(submit, range(N_JOBS)))
    submitted = time.monotonic() - started
    assert len(set(ids)) == N_JOBS

    latencies: list[float] = []
    stop = threading.Event()

    def probe() -> None:
        with httpx.Client(base_url=server.url, timeout=30.0) as client:
            while not stop.is_set():
                t0 = time.monotonic()
                assert client.get(f"/v1/jobs/{ids[-1]}").status_code == 200
                assert client.get("/healthz").status_code == 200
                latencies.append(time.monotonic() - t0)
                time.sleep(0.02)

    prober = threading.Thread(target=probe, daemon=True)
    prober.start()
    deadline = time.monotonic() + ALL_DONE
    try:
        while True:
            page = server.client.get("/v1/jobs", params={"limit": 100}).json()["jobs"]
            done = [j for j in page if j["status"] in FINISHED]
            if len(done) == N_JOBS:
                break
            assert time.monotonic() < deadline, f"{len(done)}/{N_JOBS} done:\n{server.log()}"
            time.sleep(0.25)
    finally:
        stop.set()
        prober.join(15)
    elapsed = time.monotonic() - started
    assert all(j["status"] == "succeeded" for j in page), [j for j in page if j["error"]]
    ordered = sorted(latencies)
    worst, typical = ordered[-1], ordered[int(0.95 * (len(ordered) - 1))]
    print(
        f"\nload: {N_JOBS} jobs submitted in {submitted:.2f} s, all done in {elapsed:.1f} s; "
        f"status+health latency max {worst * 1000:.0f} ms, 95% {typical * 1000:.0f} ms, "
        f"median {ordered[len(ordered) // 2] * 1000:.0f} ms over {len(ordered)}"
    )
    assert len(ordered) >= 10, "the prober hardly ran"
    assert typical < TYPICAL_LATENCY and worst < WORST_LATENCY


def test_queue_depth_limit_answers_429(server_factory):
    server = server_factory(workers=1, max_queue=3, retry_after=7)
    # Slow jobs: the one running cannot finish, nor the queue drain, while it is filled.
    first = server.submit(slow_request())
    server.wait(first["id"], lambda j: j["status"] == "running", timeout=120)
    codes = []
    for _ in range(6):
        resp = server.client.post("/v1/jobs", json=slow_request())
        codes.append(resp.status_code)
        if resp.status_code == 429:
            assert resp.headers["retry-after"] == "7"
            assert "queue is full" in resp.json()["detail"]
    assert codes == [202] * 3 + [429] * 3  # running jobs do not count against the queue
