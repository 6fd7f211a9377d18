"""``GET /v1/margins``, ``Idempotency-Key`` on ``POST /v1/margins`` and the retention of
margins, on one real ``pcg serve`` (one worker).

Most margins here are refused at every probe (the start posture is infeasible below mu 0.05,
as in test_margins_api): they succeed at once without a plan job. The retention test plans
two cheap proofs (the cone below its threshold) and keeps one slow margin running while
``pcg gc`` sweeps beside the server.
"""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import FINISHED, ROOT, Server, wait_until
from test_margins_api import CONE, MARGIN

pytestmark = pytest.mark.timeout(300)

LOADED = 120.0
REFUSED = {**MARGIN, "range": [0.02, 0.05], "precision": 0.03, "levels": 2}
"""Both probes refused (no job): the margin succeeds within a coordinator tick."""
PROOFS = {**MARGIN, "range": [0.4, 0.55], "precision": 0.15, "levels": 2}
"""Two proofs of no path (0.4 and 0.55), each a small plan job."""
SLOW = {**MARGIN, "range": [0.6, 0.64], "precision": 0.01, "levels": 2}
"""Just above the threshold: long gaits, the probe jobs run for a while."""


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    root = tmp_path_factory.mktemp("margins-list")
    srv = Server(root / "data", root / "server.log", workers=1, min_free_bytes=0).start()
    yield srv
    try:
        srv.stop()
    finally:
        srv.client.close()


def submit(server: Server, body: dict[str, Any], **headers: str) -> dict[str, Any]:
    resp = server.client.post("/v1/margins", json=body, headers=headers)
    assert resp.status_code == 202, resp.text
    margin: dict[str, Any] = resp.json()
    assert resp.headers["location"] == f"/v1/margins/{margin['id']}"
    return margin


def wait_margin(server: Server, margin_id: str, until: Any = None) -> dict[str, Any]:
    until = until or (lambda m: m["status"] in FINISHED)

    def current() -> dict[str, Any] | None:
        margin: dict[str, Any] = server.client.get(f"/v1/margins/{margin_id}").json()
        return margin if until(margin) else None

    result: dict[str, Any] = wait_until(current, LOADED, f"margin {margin_id}:\n{server.log()}")
    return result


def listing(server: Server, **params: Any) -> dict[str, Any]:
    resp = server.client.get("/v1/margins", params=params)
    assert resp.status_code == 200, resp.text
    page: dict[str, Any] = resp.json()
    return page


def ids(page: dict[str, Any]) -> list[str]:
    return [m["id"] for m in page["margins"]]


def test_list_newest_first_in_pages_and_by_status(server: Server) -> None:
    done = [submit(server, REFUSED)["id"] for _ in range(3)]
    for margin_id in done:
        assert wait_margin(server, margin_id)["status"] == "succeeded"
    canceled = submit(server, SLOW)["id"]
    resp = server.client.post(f"/v1/margins/{canceled}/cancel")
    assert resp.status_code == 200 and resp.json()["status"] == "canceled"
    newest_first = [canceled, *reversed(done)]

    whole = listing(server)
    assert ids(whole) == newest_first and whole["next_cursor"] is None
    assert whole["margins"][1] == server.client.get(f"/v1/margins/{done[-1]}").json()

    first = listing(server, limit=3)
    assert ids(first) == newest_first[:3] and first["next_cursor"]
    second = listing(server, limit=3, cursor=first["next_cursor"])
    assert ids(second) == newest_first[3:] and second["next_cursor"] is None

    assert ids(listing(server, status="succeeded")) == list(reversed(done))
    assert ids(listing(server, status="canceled")) == [canceled]
    assert ids(listing(server, status="running")) == []
    by_status = listing(server, status="succeeded", limit=2)
    rest = listing(server, status="succeeded", limit=2, cursor=by_status["next_cursor"])
    assert ids(by_status) + ids(rest) == list(reversed(done)) and rest["next_cursor"] is None


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"limit": 0}, "limit"),
        ({"limit": 1001}, "limit"),
        ({"limit": "ten"}, "limit"),
        ({"cursor": "bm90LWEtY3Vyc29y"}, "cursor"),  # "not-a-cursor"
        ({"cursor": "!!"}, "cursor"),
        ({"cursor": "x" * 65}, "cursor"),
        ({"status": "done"}, "status"),
    ],
)
def test_bad_list_parameters_are_422_naming_them(
    server: Server, params: dict[str, Any], field: str
) -> None:
    resp = server.client.get("/v1/margins", params=params)
    assert resp.status_code == 422, resp.text
    assert [item["field"] for item in resp.json()["detail"]] == [field]
    jobs = server.client.get("/v1/jobs", params=params)  # the same answer as for jobs
    assert (
        jobs.status_code == 422
        and jobs.json()["detail"][0]["msg"] == (resp.json()["detail"][0]["msg"])
    )


def test_a_cursor_of_the_jobs_list_is_not_a_margins_cursor(server: Server) -> None:
    """Each list refuses the other's cursor (422 naming it) rather than paging from it."""
    for _ in range(2):
        submit(server, REFUSED)
    margins_cursor = listing(server, limit=1)["next_cursor"]
    jobs = server.client.get("/v1/jobs", params={"limit": 1}).json()
    assert margins_cursor and jobs["next_cursor"]
    for path, cursor in (("/v1/margins", jobs["next_cursor"]), ("/v1/jobs", margins_cursor)):
        resp = server.client.get(path, params={"cursor": cursor})
        assert resp.status_code == 422, (path, resp.text)
        assert [item["field"] for item in resp.json()["detail"]] == ["cursor"]


def test_idempotency_key_as_for_jobs(server: Server) -> None:
    key = f"margin-key-{time.monotonic_ns()}"
    first = submit(server, REFUSED, **{"Idempotency-Key": key})
    # The same request again, its keys in another order: the same margin, not a new one.
    reordered = dict(reversed(list(REFUSED.items())))
    again = submit(server, reordered, **{"Idempotency-Key": key})
    spelled = {**REFUSED, "request": {**CONE, "arrangement": "lazy"}}  # a default written out
    assert submit(server, spelled, **{"Idempotency-Key": key})["id"] == first["id"]
    assert again["id"] == first["id"]
    listed = [m["id"] for m in listing(server, limit=1000)["margins"]]
    assert listed.count(first["id"]) == 1

    other = server.client.post(
        "/v1/margins", json={**REFUSED, "levels": 3}, headers={"Idempotency-Key": key}
    )
    jobs = server.client.post(
        "/v1/jobs", json={**CONE, "friction": 0.4}, headers={"Idempotency-Key": key}
    )
    assert jobs.status_code == 202  # keys of margins and of jobs are separate
    other_job = server.client.post("/v1/jobs", json=CONE, headers={"Idempotency-Key": key})
    assert other.status_code == other_job.status_code == 422, other.text
    assert other.json()["detail"] == other_job.json()["detail"]
    assert other.json()["detail"][0]["field"] == "Idempotency-Key"
    assert "different request" in other.json()["detail"][0]["msg"]
    server.wait(jobs.json()["id"])

    for bad in ("", "x" * 201, "with space"):
        resp = server.client.post("/v1/margins", json=REFUSED, headers={"Idempotency-Key": bad})
        as_jobs = server.client.post("/v1/jobs", json=CONE, headers={"Idempotency-Key": bad})
        assert resp.status_code == as_jobs.status_code == 422, (bad, resp.text)
        assert resp.json()["detail"] == as_jobs.json()["detail"]
        assert resp.json()["detail"][0]["field"] == "Idempotency-Key"
    fresh = submit(server, REFUSED)  # without a key, every POST is a new margin
    assert fresh["id"] != first["id"]


def _gc(server: Server, *args: str) -> str:
    cmd = [sys.executable, "-m", "service.cli", "gc", "--data-dir", str(server.data_dir), *args]
    proc = subprocess.run(
        cmd, cwd=ROOT, capture_output=True, text=True, timeout=60, env=_env(), check=False
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PCG_")}
    return {**env, "PYTHONPATH": str(ROOT)}


def test_retention_sweeps_finished_margins_and_never_an_active_ones_probes(
    server: Server,
) -> None:
    """The last of the server's tests (it deletes the others' margins)."""
    proofs = wait_margin(server, submit(server, PROOFS)["id"])
    assert proofs["status"] == "succeeded", proofs
    probe_jobs = [p["job_id"] for p in proofs["probes"]]
    assert len(probe_jobs) == 2 and all(probe_jobs)
    assert [p["answer"] for p in proofs["probes"]] == ["no_path", "no_path"]
    active = submit(server, SLOW)
    running = wait_margin(
        server, active["id"], lambda m: any(p["job_status"] == "running" for p in m["probes"])
    )

    # A size cap takes every finished job folder, the probes of the finished margin too, but
    # not the margin itself (no folder) and not the probes of the running margin.
    out = _gc(server, "--older-than", "0", "--max-bytes", "1")
    for job_id in probe_jobs:
        assert (
            f"deleted job {job_id}" in out
            and server.client.get(f"/v1/jobs/{job_id}").status_code == 404
        )
    kept = server.client.get(f"/v1/margins/{proofs['id']}").json()
    assert kept["report"] == proofs["report"]
    assert [p["answer"] for p in kept["probes"]] == ["no_path", "no_path"]  # from the report
    assert all(p["job_status"] is None and "retention" in p["reason"] for p in kept["probes"])

    time.sleep(0.3)  # every finished margin is now older than 0.2 s
    out = _gc(server, "--older-than", "0.2s")
    assert f"deleted margin {proofs['id']}: finished" in out, out
    assert server.client.get(f"/v1/margins/{proofs['id']}").status_code == 404
    assert server.client.get(f"/v1/margins/{proofs['id']}/plot.svg").status_code == 404
    assert server.client.post(f"/v1/margins/{proofs['id']}/cancel").status_code == 404
    assert ids(listing(server)) == [active["id"]]  # the earlier tests' margins went too
    still = server.client.get(f"/v1/margins/{active['id']}").json()
    assert still["status"] in ("queued", "running")
    for probe in running["probes"]:
        if probe["job_id"]:
            assert server.client.get(f"/v1/jobs/{probe['job_id']}").status_code == 200

    resp = server.client.post(f"/v1/margins/{active['id']}/cancel")
    assert resp.status_code == 200 and resp.json()["status"] == "canceled"


def test_a_store_from_before_margin_keys_gets_them_and_a_replay_beats_a_full_queue(
    tmp_path: Path,
) -> None:
    """The store alone: a margins table created without the key columns (a data dir of the
    previous release) gains them at start-up, and the key rules hold on it, a replay being
    answered even when the queue is full, as for jobs."""
    from service.jobs.store import IdempotencyConflict, JobStore, QueueFull

    db = tmp_path / "jobs.sqlite3"
    with sqlite3.connect(db) as raw:  # the margins table as it first shipped
        raw.execute(
            "CREATE TABLE margins (seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT NOT NULL"
            " UNIQUE, status TEXT NOT NULL, request TEXT NOT NULL, low REAL NOT NULL, high REAL"
            " NOT NULL, precision REAL NOT NULL, levels INTEGER NOT NULL, parallel INTEGER NOT"
            " NULL, created_at REAL NOT NULL, started_at REAL, finished_at REAL, error TEXT,"
            " report TEXT)"
        )
        raw.execute(
            "INSERT INTO margins (id, status, request, low, high, precision, levels, parallel,"
            " created_at) VALUES ('old', 'succeeded', '{}', 0.1, 0.9, 0.1, 3, 1, 0)"
        )
    store = JobStore(db)
    try:
        old = store.get_margin("old")
        assert old is not None and old.idempotency_key is None
        margin, created = store.submit_margin("{}", 0.1, 0.9, 0.1, 3, 1, "h1", "k", 10)
        assert created
        again, created = store.submit_margin("{}", 0.1, 0.9, 0.1, 3, 1, "h1", "k", 0)
        assert again.id == margin.id and not created  # max_queue 0: full, yet answered
        with pytest.raises(IdempotencyConflict):
            store.submit_margin("{}", 0.1, 0.9, 0.1, 3, 1, "h2", "k", 10)
        with pytest.raises(QueueFull):
            store.submit_margin("{}", 0.1, 0.9, 0.1, 3, 1, "h1", "other", 0)
        assert [m.id for m in store.margin_page(10)] == [margin.id, "old"]
    finally:
        store.close()
