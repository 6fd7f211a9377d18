"""A job accepted is never lost: SIGKILL the server mid-run, restart it, every job finishes."""

from __future__ import annotations

import os
import time

import pytest
from conftest import quick_request, wait_until
from plan_checker import assert_valid_plan
from tunnels import straight_request

pytestmark = pytest.mark.timeout(600)

LOADED = 120.0
"""Generous bound on what takes seconds alone (a worker's start-up, one job)."""


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    try:  # a zombie waiting for its reaper counts as gone
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(") ")[-1].startswith("Z")
    except OSError:
        return True


def test_sigkill_mid_run_then_restart_finishes_every_job(server_factory, tmp_path):
    data_dir = tmp_path / "data"
    server = server_factory(data_dir=data_dir)
    requests = [
        straight_request(1500),
        straight_request(1500),
        quick_request(),
        quick_request(),
        straight_request(300),
    ]
    jobs = [server.submit(r) for r in requests]
    # Kill once the first job is planning (its worker reported a stage): it takes seconds.
    server.wait(
        jobs[0]["id"],
        lambda j: j["status"] == "running" and j["progress"]["stage"] != "starting",
        timeout=LOADED,
    )
    pids = [w["pid"] for w in server.workers()]
    states = {j["id"]: server.job(j["id"])["status"] for j in jobs}
    assert states[jobs[0]["id"]] == "running" and "queued" in states.values(), states

    server.kill()
    wait_until(lambda: all(_gone(p) for p in pids), 60.0, "workers outlived the killed server")

    restarted = time.monotonic()
    again = server_factory(data_dir=data_dir)
    finished = [again.wait(j["id"], timeout=2 * LOADED) for j in jobs]
    elapsed = time.monotonic() - restarted
    print(f"\nrestart: {len(jobs)} jobs finished {elapsed:.1f} s after the restart")
    for job, request in zip(finished, requests, strict=True):
        assert job["status"] == "succeeded", job
        plan = again.client.get(f"/v1/jobs/{job['id']}/plan").json()
        assert_valid_plan(request, plan)
    # The first job was running when the server died: requeued at the restart, run again.
    assert finished[0]["attempts"] == 2, finished[0]


def test_one_server_per_data_dir(server_factory, tmp_path):
    server_factory(data_dir=tmp_path / "data", workers=1)
    second = server_factory(data_dir=tmp_path / "data", workers=1, start=False)
    with pytest.raises(RuntimeError, match="another pcg server"):
        second.start(timeout=30)
