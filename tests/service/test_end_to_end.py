"""Submit an example, follow its progress, fetch the plan and check it independently."""

from __future__ import annotations

import pytest
from conftest import FINISHED, example, quick_request
from plan_checker import assert_valid_plan

from schemas.jobs import Job
from schemas.result import PlanResult

pytestmark = pytest.mark.timeout(120)

MCAP_MAGIC = b"\x89MCAP0\r\n"


def test_submit_poll_and_fetch_plan(server_factory):
    server = server_factory()
    request = example("straight")
    job = server.submit(request)
    Job.model_validate(job)
    assert job["status"] == "queued" and job["progress"]["stage"] == "queued"

    stages = set()

    def done(j):
        if j["status"] == "running":
            stages.add(j["progress"]["stage"])
        return j["status"] in FINISHED

    job = server.wait(job["id"], done, timeout=90, interval=0.05)
    assert job["status"] == "succeeded", job
    assert job["attempts"] == 1 and job["error"] is None
    assert stages - {"starting"}, "no progress stage was visible while the job ran"
    assert job["progress"] == {"stage": "done", "fraction": 1.0}

    resp = server.client.get(job["links"]["plan"])
    assert resp.status_code == 200
    assert resp.headers["content-type"].startswith("application/json")
    plan = resp.json()
    PlanResult.model_validate(plan)
    assert plan["status"] == "found"
    assert job["result"] == {"status": "found", "exchanges": plan["exchanges"]}
    assert_valid_plan(request, plan)

    archive = server.client.get(job["links"]["archive"])
    assert archive.status_code == 200, archive.text
    assert archive.content.startswith(MCAP_MAGIC)

    svg = server.client.get(f"/v1/jobs/{job['id']}/plan.svg")
    assert svg.status_code == 200 and svg.headers["content-type"].startswith("image/svg+xml")
    assert "<svg" in svg.text
    page = server.client.get(f"/v1/jobs/{job['id']}/view")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    # The picture is inline (a saved page is whole), not linked.
    assert job["id"] in page.text and "<svg" in page.text and 'src="plan.svg"' not in page.text

    listed = server.client.get("/v1/jobs").json()
    assert [j["id"] for j in listed["jobs"]] == [job["id"]]


def test_idempotency_key_returns_the_same_job(server_factory):
    server = server_factory(workers=1)
    request = quick_request()
    first = server.submit(request, **{"Idempotency-Key": "retry-42"})
    again = server.submit(request, **{"Idempotency-Key": "retry-42"})
    assert again["id"] == first["id"]
    other = server.submit(request, **{"Idempotency-Key": "retry-43"})
    assert other["id"] != first["id"]
    clash = server.client.post(
        "/v1/jobs", json={**request, "friction": 0.6}, headers={"Idempotency-Key": "retry-42"}
    )
    assert clash.status_code == 422
    assert clash.json()["detail"][0]["field"] == "Idempotency-Key"
    assert len(server.client.get("/v1/jobs").json()["jobs"]) == 2


def test_list_is_newest_first_with_a_cursor(server_factory):
    server = server_factory(workers=1)
    ids = [server.submit(quick_request())["id"] for _ in range(5)]
    seen, cursor = [], None
    while True:
        params = {"limit": 2, **({"cursor": cursor} if cursor else {})}
        page = server.client.get("/v1/jobs", params=params).json()
        seen += [j["id"] for j in page["jobs"]]
        cursor = page["next_cursor"]
        if cursor is None:
            break
    assert seen == ids[::-1]
    bad = server.client.get("/v1/jobs", params={"cursor": "not-a-cursor"})
    assert bad.status_code == 422 and bad.json()["detail"][0]["field"] == "cursor"
    assert server.client.get("/v1/jobs/00000000-0000-4000-8000-000000000000").status_code == 404
