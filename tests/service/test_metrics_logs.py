"""Monitoring: ``GET /metrics`` in the Prometheus text format and JSON log lines.

One server (``PCG_LOG_FORMAT=json``, one worker, a token) runs a literal and an automatic job and
has a running job canceled (its worker is replaced). The scrape, parsed with
``prometheus_client.parser``, must count exactly those; every line the server and its worker
logged must be a JSON object, and every line about a job must carry that job's id.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import httpx
import pytest
from conftest import Server, quick_request, slow_request, wait_until
from prometheus_client.parser import text_string_to_metric_families
from tunnels import straight_request

pytestmark = pytest.mark.timeout(300)

LOADED = 120.0
TOKEN = "metrics-token"


def scrape(server: Server) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    """Every sample of ``/metrics`` as {(name, sorted labels): value}."""
    resp = server.client.get("/metrics")
    assert resp.status_code == 200, resp.text
    assert resp.headers["content-type"].startswith("text/plain"), resp.headers
    return {
        (s.name, tuple(sorted(s.labels.items()))): s.value
        for family in text_string_to_metric_families(resp.text)
        for s in family.samples
    }


def test_metrics_count_the_jobs_and_every_log_line_is_json(tmp_path: Path) -> None:
    server = Server(
        tmp_path / "data",
        tmp_path / "server.log",
        workers=1,
        log_format="json",
        api_token=TOKEN,
        shutdown_timeout=1,  # a worker still starting need not be waited for
    ).start()
    try:
        assert httpx.get(f"{server.url}/metrics").status_code == 401  # the token is needed
        literal = server.submit(quick_request(10))
        automatic = server.submit(straight_request(200, certify="off"))
        for job in (literal, automatic):
            assert server.wait(job["id"], timeout=LOADED)["status"] == "succeeded"
        slow = server.submit(slow_request())
        server.wait(slow["id"], lambda j: j["progress"]["stage"] not in ("queued", "starting"))
        assert server.client.post(f"/v1/jobs/{slow['id']}/cancel").status_code == 200
        wait_until(lambda: scrape(server)[("pcg_worker_restarts_total", ())] == 1, LOADED)
        metrics = scrape(server)
    finally:
        server.stop()
        server.client.close()

    def jobs(state: str) -> float:
        return metrics[("pcg_jobs", (("state", state),))]

    assert (jobs("succeeded"), jobs("canceled"), jobs("queued"), jobs("failed")) == (2, 1, 0, 0)
    assert metrics[("pcg_queue_depth", ())] == 0
    outcomes = {
        labels[0][1]: value
        for (name, labels), value in metrics.items()
        if name == "pcg_job_attempts_total"
    }
    assert outcomes["succeeded"] == 2 and outcomes["canceled"] == 1, outcomes
    assert sum(outcomes.values()) == 3, outcomes
    for mode in ("literal", "automatic"):
        assert metrics[("pcg_planning_seconds_count", (("mode", mode),))] == 1, mode
        assert metrics[("pcg_planning_seconds_sum", (("mode", mode),))] > 0, mode
        inf = (("le", "+Inf"), ("mode", mode))
        assert metrics[("pcg_planning_seconds_bucket", inf)] == 1, mode
    assert metrics[("pcg_data_dir_free_bytes", ())] > 0

    lines = [json.loads(line) for line in server.log_path.read_text().splitlines() if line]
    for entry in lines:
        assert {"time", "level", "logger", "message"} <= entry.keys(), entry
    ids = {literal["id"], automatic["id"], slow["id"]}
    for entry in lines:
        named = [i for i in ids if i in entry["message"]]
        if named:
            assert entry.get("job_id") == named[0], entry
    about = {i: [e for e in lines if e.get("job_id") == i] for i in ids}
    for job_id, entries in about.items():
        # Its POST (the id is only in the Location header), its status polls, the scheduler.
        assert any(_access(e, 'POST /v1/jobs HTTP/1.1" 202') for e in entries), job_id
        assert any(_access(e, f"GET /v1/jobs/{job_id} ") for e in entries), job_id
        assert any(e["logger"] == "service.jobs.scheduler" for e in entries), job_id
    print(f"\n{len(lines)} JSON log lines, {sum(map(len, about.values()))} about the 3 jobs")


def _access(entry: dict[str, Any], text: str) -> bool:
    return entry["logger"] == "uvicorn.access" and text in entry["message"]
