"""One real server (JSON logs, one worker) runs two jobs, then ``pcg gc`` deletes them while it
runs:

- an unknown job id, malformed or not, is a 404 on every job endpoint, and so is a margin's;
- a succeeded job's ``links`` name its picture and view page (both answer), a queued job's
  do not; the view page embeds its picture (no URL of the picture left in it);
- ``/metrics`` is the 0.0.4 text format with ``pcg_build_info``; its counters count since the
  server started and no counter is lower after ``pcg gc`` deleted the jobs (the stored totals,
  gauges, are);
- JSON access lines carry method, path, status and duration_ms as fields, and the job id
  where the path names a job (never a margin's id).
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import ROOT, Server, quick_request
from prometheus_client.parser import text_string_to_metric_families

pytestmark = pytest.mark.timeout(300)

LOADED = 120.0
Samples = dict[tuple[str, tuple[tuple[str, str], ...]], float]


def scrape(server: Server) -> tuple[Samples, dict[str, str], str]:
    """The samples of ``/metrics`` as {(name, sorted labels): value}, each family's type, and
    the content type."""
    resp = server.client.get("/metrics")
    assert resp.status_code == 200, resp.text
    families = list(text_string_to_metric_families(resp.text))
    samples = {
        (s.name, tuple(sorted(s.labels.items()))): s.value for f in families for s in f.samples
    }
    return samples, {f.name: f.type for f in families}, resp.headers["content-type"]


def counters(samples: Samples, types: dict[str, str]) -> Samples:
    """The samples of counter families (a histogram's buckets, count and sum are counters)."""
    kinds = {"counter", "histogram"}
    return {
        key: value
        for key, value in samples.items()
        if any(key[0].startswith(name) and types[name] in kinds for name in types)
        and not key[0].endswith("_created")
    }


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    root = tmp_path_factory.mktemp("ids")
    srv = Server(root / "data", root / "server.log", workers=1, log_format="json")
    srv.start()
    yield srv
    srv.stop()
    srv.client.close()


@pytest.fixture(scope="module")
def done(server: Server) -> list[str]:
    jobs = [server.submit(quick_request(10)), server.submit(quick_request(8))]
    for job in jobs:
        assert server.wait(job["id"], timeout=LOADED)["status"] == "succeeded"
    return [job["id"] for job in jobs]


# A fixed id that no job has (uuid4 ids are random): test ids must be the same in every
# process that collects them (pytest-xdist).
MISSING = "9de8e4f8-cee7-491a-9e45-5ee5138050f0"
JOB_PATHS = ["", "/plan", "/archive.mcap", "/plan.svg", "/view"]


@pytest.mark.parametrize("job_id", ["nope", MISSING, MISSING.upper(), "1" * 300])
def test_an_unknown_job_or_margin_is_a_404_on_every_endpoint(server: Server, job_id: str) -> None:
    for path in JOB_PATHS:
        resp = server.client.get(f"/v1/jobs/{job_id}{path}")
        assert resp.status_code == 404, (path, resp.text)
        assert resp.json()["detail"] == f"no job with id {job_id[:100]}"
    assert server.client.post(f"/v1/jobs/{job_id}/cancel").status_code == 404
    for path in ["", "/plot.svg"]:
        resp = server.client.get(f"/v1/margins/{job_id}{path}")
        assert resp.status_code == 404, (path, resp.text)
        assert resp.json()["detail"] == f"no margin with id {job_id[:100]}"
    assert server.client.post(f"/v1/margins/{job_id}/cancel").status_code == 404


def test_a_job_id_in_another_spelling_is_the_same_job(server: Server, done: list[str]) -> None:
    for spelling in (done[0].upper(), done[0].replace("-", "")):
        resp = server.client.get(f"/v1/jobs/{spelling}")
        assert resp.status_code == 200 and resp.json()["id"] == done[0], resp.text


def test_links_name_the_picture_and_the_view_once_succeeded(
    server: Server, done: list[str]
) -> None:
    job = server.client.get(f"/v1/jobs/{done[0]}").json()
    base = f"/v1/jobs/{done[0]}"
    assert job["links"]["svg"] == f"{base}/plan.svg" and job["links"]["view"] == f"{base}/view"
    picture = server.client.get(job["links"]["svg"])
    assert picture.status_code == 200 and picture.headers["content-type"] == "image/svg+xml"
    page = server.client.get(job["links"]["view"])
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    # The picture itself is in the page, and nothing points at it.
    assert "<svg" in page.text and "plan.svg" not in page.text
    assert 'id="plan-img"' not in page.text
    listed = server.client.get("/v1/jobs").json()["jobs"]
    assert all(j["links"]["svg"] == f"/v1/jobs/{j['id']}/plan.svg" for j in listed)


def test_a_job_not_succeeded_has_no_picture_links(tmp_path: Path) -> None:
    from service.api.routers.jobs import job_view
    from service.jobs.store import JobStore

    store = JobStore(tmp_path / "jobs.sqlite3")
    try:
        record, _ = store.create(json.dumps(quick_request()), "h", None, max_queue=10)
        links = job_view(record).links
        assert links.svg is None and links.view is None and links.plan.endswith("/plan")
    finally:
        store.close()


def test_counters_only_go_up_when_pcg_gc_deletes_the_jobs(server: Server, done: list[str]) -> None:
    before, types, content_type = scrape(server)
    assert content_type == "text/plain; version=0.0.4; charset=utf-8"
    assert types["pcg_job_attempts"] == "counter" and types["pcg_stored_attempts"] == "gauge"
    assert before[("pcg_job_attempts_total", (("outcome", "succeeded"),))] >= 2
    assert before[("pcg_stored_attempts", (("outcome", "succeeded"),))] >= 2
    build = [k for k in before if k[0] == "pcg_build_info"]
    assert len(build) == 1 and dict(build[0][1])["version"] and before[build[0]] == 1
    gc = subprocess.run(
        [sys.executable, "-m", "service.cli", "gc", "--data-dir", str(server.data_dir)]
        + ["--max-bytes", "1"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert gc.returncode == 0, gc.stderr
    assert f"deleted job {done[0]}" in gc.stdout, gc.stdout
    assert server.client.get(f"/v1/jobs/{done[0]}").status_code == 404
    after, _, _ = scrape(server)
    lower = {k: (v, after.get(k)) for k, v in counters(before, types).items() if after[k] < v}
    assert not lower, lower
    assert after[("pcg_job_attempts_total", (("outcome", "succeeded"),))] >= 2
    assert after[("pcg_stored_attempts", (("outcome", "succeeded"),))] == 0  # a gauge: deleted
    assert after[("pcg_jobs", (("state", "succeeded"),))] == 0


def test_json_access_lines_carry_their_fields(server: Server, done: list[str]) -> None:
    server.client.get(f"/v1/margins/{MISSING}")
    lines = [json.loads(line) for line in server.log_path.read_text().splitlines() if line]
    access = [e for e in lines if e["logger"] == "uvicorn.access"]
    assert access
    for entry in access:
        assert {"method", "path", "status", "duration_ms"} <= entry.keys(), entry
        assert isinstance(entry["status"], int) and entry["duration_ms"] >= 0, entry
        assert "?" not in entry["path"]
    polls = [e for e in access if e["path"] == f"/v1/jobs/{done[0]}" and e["method"] == "GET"]
    assert polls and all(e["status"] in (200, 404) and e["job_id"] == done[0] for e in polls)
    posts = [e for e in access if e["method"] == "POST" and e["path"] == "/v1/jobs"]
    assert {e["job_id"] for e in posts} >= set(done) and all(e["status"] == 202 for e in posts)
    margin = [e for e in access if e["path"] == f"/v1/margins/{MISSING}"]
    assert margin and all(e["status"] == 404 and "job_id" not in e for e in margin), margin
