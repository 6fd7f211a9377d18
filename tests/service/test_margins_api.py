"""``/v1/margins`` on a real ``pcg serve``: probes are plan jobs, the report agrees with their
plans, bad input is a 422 naming the field, cancel stops the probes, a restart resumes.

The tunnel is a short opening cone: an entry 40 wide, both walls tilted by 30 degrees over a
length of 50, an exit 97.7 wide. A braced pair across the cone needs mu > tan 30 = 0.577, so
the planner proves no path at mu 0.4 and 0.525 and finds a 6-exchange gait at 0.7. Probes just
above the threshold are slow (long gaits), so the margins here probe away from it.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pytest
from conftest import FINISHED, Server, wait_until
from plan_checker import assert_valid_plan

pytestmark = pytest.mark.timeout(600)

LOADED = 120.0
"""Generous bound on what takes seconds alone (a worker's start-up, a few small plans)."""
TOKEN = "margin-test-token"

CONE = {
    "tunnel": {
        "walls": [
            {"start": [20.0, 0.0], "end": [20.0, 20.0]},
            {"start": [20.0, 20.0], "end": [48.868, 70.0]},
            {"start": [48.868, 70.0], "end": [48.868, 90.0]},
            {"start": [-48.868, 90.0], "end": [-48.868, 70.0]},
            {"start": [-48.868, 70.0], "end": [-20.0, 20.0]},
            {"start": [-20.0, 20.0], "end": [-20.0, 0.0]},
        ]
    },
    "friction": 0.7,
    "robot_radius": 60.0,
    "start": [192.47, 1.0, 3.0],
    "target": [98.74, 94.74, 96.74],
}

MARGIN = {"request": CONE, "vary": "friction", "range": [0.4, 0.7], "precision": 0.25, "levels": 2}
"""Round 0 probes 0.4 (a proof) and 0.7 (a gait) side by side, round 1 bisects at 0.525 (a
proof; on the grid of precision / 4), and 0.525-0.7 is within the precision."""


@pytest.fixture(scope="module")
def servers(tmp_path_factory: pytest.TempPathFactory) -> Iterator[list[Server]]:
    """The module's servers, the current one last: two workers, a token, a walls limit of 8.
    The restart test kills it and serves its data dir again with a new one."""
    root = tmp_path_factory.mktemp("margins")
    started = [Server(root / "data", root / "server.log", api_token=TOKEN, max_walls=8).start()]
    yield started
    for srv in started:
        try:
            srv.stop()
        finally:
            srv.client.close()


@pytest.fixture
def server(servers: list[Server]) -> Server:
    return servers[-1]


def submit(server: Server, body: dict[str, Any]) -> dict[str, Any]:
    resp = server.client.post("/v1/margins", json=body)
    assert resp.status_code == 202, resp.text
    margin: dict[str, Any] = resp.json()
    assert resp.headers["location"] == f"/v1/margins/{margin['id']}"
    return margin


def margin_of(server: Server, margin_id: str) -> dict[str, Any]:
    resp = server.client.get(f"/v1/margins/{margin_id}")
    assert resp.status_code == 200, resp.text
    margin: dict[str, Any] = resp.json()
    return margin


def wait_margin(server: Server, margin_id: str, until: Any = None) -> dict[str, Any]:
    until = until or (lambda m: m["status"] in FINISHED)
    return wait_until(
        lambda: (m := margin_of(server, margin_id)) and until(m) and m,
        2 * LOADED,
        f"margin {margin_id}:\n{server.log()}",
        interval=0.1,
    )


def outcome(report: dict[str, Any]) -> dict[str, Any]:
    """What must not depend on timing: the probes' answers, ranges, thresholds and message."""
    probes = [(p["value"], p["status"], p["exchanges"], p["lower_bound"]) for p in report["probes"]]
    return {k: report[k] for k in ("ranges", "thresholds", "message")} | {"probes": probes}


def test_report_agrees_with_the_probes_plans(server: Server) -> None:
    started = time.monotonic()
    margin = submit(server, MARGIN)
    assert margin["status"] == "queued" and margin["parallel"] == 2
    assert margin["range"] == [0.4, 0.7] and margin["precision"] == 0.25
    done = wait_margin(server, margin["id"])
    print(f"\nmargin: {len(done['probes'])} probes, {time.monotonic() - started:.1f} s")
    assert done["status"] == "succeeded", done
    report = done["report"]

    values = [p["value"] for p in report["probes"]]
    assert values == sorted(values) == [p["value"] for p in sorted(done["probes"], key=_value)]
    states = {p["value"]: p for p in done["probes"]}
    for probe in report["probes"]:
        state = states[probe["value"]]
        assert probe["job_id"] == state["job_id"] and state["job_status"] == "succeeded"
        assert state["answer"] == probe["status"]
        job = server.job(probe["job_id"])  # an ordinary plan job
        assert job["result"]["status"] == probe["status"]
        plan = server.client.get(state["links"]["plan"]).json()
        assert plan["status"] == probe["status"] and plan["exchanges"] == probe["exchanges"]
        probe_request = {**CONE, "friction": probe["value"]}
        if probe["status"] == "found":
            assert_valid_plan(probe_request, plan)
            assert plan["certificate"]["lower_bound"] == probe["lower_bound"]
        elif probe["status"] == "no_path":
            assert plan["proof"]["kind"] == "disconnected"
            assert probe["reached_walls"] == plan["proof"]["reached_walls"]
        archive = server.client.get(state["links"]["archive"])
        assert archive.status_code == 200 and archive.content.startswith(b"\x89MCAP")

    by_value = {p["value"]: p["status"] for p in report["probes"]}
    assert by_value == {0.4: "no_path", 0.525: "no_path", 0.7: "found"}
    assert [p["round"] for p in done["probes"]] == [0, 0, 1]
    assert report["thresholds"] == [[0.525, 0.7]]
    ranges = report["ranges"]
    assert ranges[0]["low"] == 0.4 and ranges[-1]["high"] == 0.7
    assert all(a["high"] == b["low"] for a, b in zip(ranges, ranges[1:], strict=False))
    named = {"found": "traversable", "no_path": "impassable"}
    for probe in report["probes"]:  # no range contradicts a probe's certified answer
        for r in ranges:
            if r["low"] <= probe["value"] <= r["high"]:
                assert r["status"] in ("undecided", named[probe["status"]]), (probe, r)
    assert server.client.post(f"/v1/margins/{margin['id']}/cancel").status_code == 409
    plot = server.client.get(done["links"]["plot"])
    assert plot.status_code == 200 and plot.headers["content-type"].startswith("image/svg+xml")
    assert "<svg" in plot.text and 'id="exchanges"' in plot.text


def _value(probe: dict[str, Any]) -> float:
    return float(probe["value"])


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"range": [0.8, 0.5]}, "range"),
        ({"range": [0.5, 0.5]}, "range"),
        ({"range": [-0.1, 0.5]}, "range"),
        ({"precision": 0.0}, "precision"),
        ({"precision": 0.5}, "precision"),  # wider than the range
        ({"vary": "walls"}, "vary"),
        ({"levels": 1}, "levels"),
        ({"request": {**CONE, "friction": -1}}, "request.friction"),
        ({"request": {**CONE, "start": [192.47, 1.0, 150.0]}}, "request.start"),
        ({"request": {**CONE, "tunnel": {"walls": CONE["tunnel"]["walls"] * 2}}}, "request.tunnel"),
    ],
)
def test_bad_margin_requests_are_422_naming_the_field(
    server: Server, change: dict[str, Any], field: str
) -> None:
    resp = server.client.post("/v1/margins", json={**MARGIN, **change})
    assert resp.status_code == 422, resp.text
    fields = [item["field"] for item in resp.json()["detail"]]
    assert any(f == field or f.startswith(f"{field}.") for f in fields), (fields, field)


def test_token_and_body_size_as_for_jobs(server: Server) -> None:
    bare = server.client.post("/v1/margins", json=MARGIN, headers={"Authorization": "Bearer wrong"})
    assert bare.status_code == 401
    huge = {**MARGIN, "request": {**CONE, "pad": "x" * 2_000_000}}
    assert server.client.post("/v1/margins", json=huge).status_code == 413
    text = server.client.post("/v1/margins", content=b"{}", headers={"Content-Type": "text/plain"})
    assert text.status_code == 415
    missing = "00000000-0000-4000-8000-000000000000"
    assert server.client.get(f"/v1/margins/{missing}").status_code == 404
    assert server.client.post(f"/v1/margins/{missing}/cancel").status_code == 404


def test_a_start_infeasible_at_a_value_is_no_path_without_a_job(server: Server) -> None:
    # The start's pairs need mu > 0.05 or so: below, the probes are refused, as in pcg margin.
    margin = submit(server, {**MARGIN, "range": [0.02, 0.05], "precision": 0.03, "levels": 2})
    done = wait_margin(server, margin["id"])
    assert done["status"] == "succeeded", done
    for state in done["probes"]:
        assert state["job_id"] is None and state["links"] is None and state["answer"] == "no_path"
        assert state["reason"].startswith("start: not a gait-feasible posture"), state
    report = done["report"]
    assert all(p["refused"] and p["job_id"] is None for p in report["probes"])
    assert report["ranges"] == [{"low": 0.02, "high": 0.05, "status": "impassable"}]


def test_sigkill_mid_margin_then_restart_gives_the_same_report(
    servers: list[Server],
) -> None:
    """Kills the module's server, then serves its data dir with a new one (the current one).

    A cheap margin below the threshold (three proofs, two side by side and one queued), run
    once uninterrupted for reference, then again with the server killed after its first answer.
    """
    server = servers[-1]
    cheap = {**MARGIN, "range": [0.4, 0.55], "precision": 0.1, "levels": 3}
    reference = wait_margin(server, submit(server, cheap)["id"])
    assert reference["status"] == "succeeded", reference
    assert [p["status"] for p in reference["report"]["probes"]] == ["no_path"] * 3
    begun = time.monotonic()
    margin = submit(server, cheap)
    wait_margin(
        server,
        margin["id"],
        lambda m: (
            any(p["answer"] for p in m["probes"])
            and any(p["job_status"] in ("queued", "running") for p in m["probes"])
        ),
    )
    server.kill()
    killed, killed_at = time.monotonic(), datetime.now(UTC)
    again = Server(server.data_dir, server.log_path, **server.settings).start()
    servers.append(again)
    restarted = time.monotonic()
    done = wait_margin(again, margin["id"])
    print(
        f"\nrestart: killed {killed - begun:.1f} s after the POST, up again in"
        f" {restarted - killed:.1f} s, finished {time.monotonic() - restarted:.1f} s later"
    )
    assert done["status"] == "succeeded", done
    assert outcome(done["report"]) == outcome(reference["report"])
    jobs = [again.job(p["job_id"]) for p in done["probes"]]
    assert all(j["status"] == "succeeded" for j in jobs), jobs
    # The restarted server planned what the killed one had not: resumed, not redone or lost.
    assert any(datetime.fromisoformat(j["finished_at"]) > killed_at for j in jobs), jobs
    assert any(datetime.fromisoformat(j["finished_at"]) < killed_at for j in jobs), jobs
    assert len({p["job_id"] for p in done["probes"]}) == 3  # one job per value, no duplicate


def test_cancel_stops_the_margin_and_its_probe_jobs(server: Server) -> None:
    # Last in the module: the canceled probes' workers are stopped and respawned, which would
    # slow a later test down. Just above the threshold gaits are long, so the probes still run.
    margin = submit(server, {**MARGIN, "range": [0.6, 0.64], "precision": 0.01, "levels": 2})
    running = wait_margin(
        server, margin["id"], lambda m: any(p["job_status"] == "running" for p in m["probes"])
    )
    resp = server.client.post(f"/v1/margins/{margin['id']}/cancel")
    assert resp.status_code == 200 and resp.json()["status"] == "canceled"
    asked = time.monotonic()
    # The probes as the cancel found them: between the snapshot above and the cancel the
    # coordinator may have attached the round's other probe job.
    at_cancel = resp.json()["probes"]
    job_ids = [p["job_id"] for p in at_cancel if p["job_id"]]
    assert set(p["job_id"] for p in running["probes"] if p["job_id"]) <= set(job_ids)
    for job_id in job_ids:  # canceled in the margin's own transaction
        job = server.job(job_id)
        assert job["status"] == "canceled" and job["error"] == "canceled with its margin", job
    wait_until(
        lambda: server.client.get("/healthz").json()["workers"]["busy"] == 0,
        LOADED,
        "the canceled probes' workers to be free",
    )
    print(f"\ncancel: the probes' workers were free {time.monotonic() - asked:.2f} s after")
    time.sleep(0.5)  # a coordinator tick or two: no new round for a canceled margin
    after = margin_of(server, margin["id"])
    assert after["status"] == "canceled" and after["report"] is None
    # No new round; a job the coordinator created just before the cancel and attached just
    # after it is canceled by the coordinator itself.
    assert max(p["round"] for p in after["probes"]) == max(p["round"] for p in at_cancel)
    late = [p["job_id"] for p in after["probes"] if p["job_id"] and p["job_id"] not in job_ids]
    assert [p["job_id"] for p in after["probes"] if p["job_id"] in job_ids] == job_ids
    for job_id in late:
        assert server.job(job_id)["status"] == "canceled", server.job(job_id)
    again = server.client.post(f"/v1/margins/{margin['id']}/cancel")
    assert again.status_code == 200 and again.json()["status"] == "canceled"
    assert server.client.get(after["links"]["plot"]).status_code == 409


def test_a_crash_between_a_probe_job_and_its_row_finds_the_same_job(tmp_path: Path) -> None:
    """The store and coordinator alone (no server): a probe job created but not yet recorded
    on its probe row (the server died in between) is found again by its idempotency key, not
    planned twice; a full queue leaves a probe waiting until there is room."""
    from schemas.limits import DEFAULT_LIMITS
    from service.jobs.margins import MarginCoordinator
    from service.jobs.store import JobStore

    db = tmp_path / "jobs.sqlite3"
    store = JobStore(db)
    record = store.submit_margin(json.dumps(MARGIN), 0.4, 0.7, 0.25, 2, 2)[0]
    coordinator = MarginCoordinator(store, tmp_path / "jobs", DEFAULT_LIMITS, 1, lambda: None)
    coordinator.advance_all()
    probes = store.margin_probes(record.id)
    assert [(p.value, p.round) for p in probes] == [(0.4, 0), (0.7, 0)]
    assert probes[0].job_id is not None and probes[1].job_id is None  # max_queue 1: it waits
    assert store.claim_next() is not None  # the first probe's job starts: room in the queue
    coordinator.advance_all()
    probes = store.margin_probes(record.id)
    assert all(p.job_id for p in probes)
    store.close()

    with sqlite3.connect(db) as raw:  # as if the row's update had not been committed
        raw.execute("UPDATE margin_probes SET job_id = NULL WHERE value = 0.7")
    store = JobStore(db)
    MarginCoordinator(store, tmp_path / "jobs", DEFAULT_LIMITS, 10, lambda: None).advance_all()
    again = store.margin_probes(record.id)
    assert [p.job_id for p in again] == [p.job_id for p in probes]
    assert sum(store.counts().values()) == 2  # no second job for 0.7
    store.close()


def test_a_failed_probe_job_makes_its_value_undecided_with_the_reason(tmp_path: Path) -> None:
    """The store and coordinator alone: probe jobs that fail (here their time limit, as the
    scheduler records it) are not planning answers; the report says undecided and why."""
    from schemas.limits import DEFAULT_LIMITS
    from service.jobs.margins import MarginCoordinator
    from service.jobs.store import JobStore

    store = JobStore(tmp_path / "jobs.sqlite3")
    record = store.submit_margin(json.dumps(MARGIN), 0.4, 0.7, 0.25, 2, 2)[0]
    coordinator = MarginCoordinator(store, tmp_path / "jobs", DEFAULT_LIMITS, 10, lambda: None)
    coordinator.advance_all()
    while (job := store.claim_next()) is not None:
        store.fail(job.id, job.attempts, "time limit exceeded")
    coordinator.advance_all()
    margin = store.get_margin(record.id)
    assert margin is not None and margin.status == "succeeded" and margin.report
    report = json.loads(margin.report)
    assert [p["status"] for p in report["probes"]] == ["undecided", "undecided"]
    reasons = {p["undecided_reason"] for p in report["probes"]}
    assert reasons == {"the probe's plan job failed: time limit exceeded"}
    assert report["ranges"] == [{"low": 0.4, "high": 0.7, "status": "undecided"}]
    store.close()


def test_a_margin_failing_internally_cancels_its_probe_jobs(tmp_path: Path) -> None:
    """The store and coordinator alone: a margin whose coordination fails (here its stored
    request no longer parses) is failed with the reason, and its queued and running probe
    jobs are canceled with it, the scheduler told, rather than left to plan for nothing."""
    from schemas.limits import DEFAULT_LIMITS
    from service.jobs.margins import MarginCoordinator
    from service.jobs.store import JobStore

    db = tmp_path / "jobs.sqlite3"
    store = JobStore(db)
    record = store.submit_margin(json.dumps(MARGIN), 0.4, 0.7, 0.25, 2, 2)[0]
    told: list[bool] = []
    coordinator = MarginCoordinator(
        store, tmp_path / "jobs", DEFAULT_LIMITS, 10, lambda: told.append(True)
    )
    coordinator.advance_all()
    running = store.claim_next()  # one probe job starts, the other stays queued
    assert running is not None
    job_ids = [p.job_id for p in store.margin_probes(record.id)]
    assert all(job_ids)
    with sqlite3.connect(db) as raw:
        raw.execute("UPDATE margins SET request = '{' WHERE id = ?", (record.id,))
    told.clear()
    coordinator.advance_all()
    margin = store.get_margin(record.id)
    assert margin is not None and margin.status == "failed"
    assert margin.error is not None and margin.error.startswith("internal error: ")
    for job_id in job_ids:
        job = store.get(job_id)
        assert job is not None and job.status == "canceled", job
        assert job.error == "canceled: its margin failed"
    assert told
    store.close()
