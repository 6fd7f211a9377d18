"""Jobs that finish while the disk is full: a real ``pcg serve`` (2 workers) whose data dir is a
real 64 MiB tmpfs, filled to the last byte by a ballast file while two jobs plan.

Every job must reach a final state within seconds of its worker finishing (never at the time
limit), with the disk's error where its result could not be stored; a queued job waits; once the
ballast is gone, the same server runs jobs again. The test prints its timeline (``pytest -s``).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from conftest import FINISHED, Server, quick_request, wait_until
from test_disk_and_retention import fill, free_bytes, partial_files, tmpfs

from service.datadir import RESERVE_BYTES, RESERVE_FILE, SpaceReserve
from service.jobs.scheduler import TIME_LIMIT_ERROR

pytestmark = pytest.mark.timeout(300)

LOADED = 120.0  # generous bound for a server's start-up on a loaded machine
SETTLED = 5.0  # a job's end is stored within this of its worker finishing
JOB_TIMEOUT = 120  # the time limit no job may wait for


def test_the_reserve_takes_its_bytes_gives_them_back_in_steps_and_refills(
    tmp_path: Path,
) -> None:
    with tmpfs(tmp_path / "disk", "4m") as disk:
        reserve = SpaceReserve(disk / RESERVE_FILE, size=1024 * 1024, step=256 * 1024)
        before = free_bytes(disk)
        assert reserve.refill() and reserve.held() == reserve.size
        assert before - free_bytes(disk) >= reserve.size  # allocated, not a sparse file
        ballast = fill(disk)
        assert free_bytes(disk) == 0
        assert reserve.give_back() and reserve.held() == 3 * reserve.step
        assert free_bytes(disk) >= reserve.step  # the step is free for the store's write
        for left in (2, 1, 0):
            assert reserve.give_back() and reserve.held() == left * reserve.step
        assert not reserve.give_back()  # nothing left to give
        more = fill(disk)  # what was given back is taken by others
        assert not reserve.refill()  # no room: False, not an exception
        assert not SpaceReserve(disk / "another").refill()  # not even for a new file
        ballast.unlink()
        more.unlink()
        assert reserve.refill() and reserve.held() == reserve.size


def _planning(job: dict) -> bool:
    return job["status"] == "running" and job["progress"]["stage"] not in ("queued", "starting")


def test_jobs_that_finish_on_a_full_disk_end_at_once_and_the_server_recovers(
    tmp_path: Path,
) -> None:
    with tmpfs(tmp_path / "disk", "64m") as disk:
        server = Server(
            disk / "data",
            tmp_path / "server.log",
            workers=2,
            min_free_bytes=0,
            job_timeout=JOB_TIMEOUT,
        )
        try:
            server.start(timeout=LOADED)
            _fill_while_two_jobs_plan(server)
        finally:
            server.stop()
            server.client.close()


def _fill_while_two_jobs_plan(server: Server) -> None:
    t0 = time.monotonic()
    timeline: list[str] = []

    def note(what: str) -> None:
        timeline.append(f"{time.monotonic() - t0:6.2f} s  {what}")

    # Straight tunnel, p = 40: about 3 s of planning alone, long enough to fill the disk in.
    running = [server.submit(quick_request(40))["id"] for _ in range(2)]
    queued = server.submit(quick_request())["id"]
    for job_id in running:
        server.wait(job_id, _planning, timeout=LOADED)
    note(f"jobs {running[0][:8]} and {running[1][:8]} planning, {queued[:8]} queued")
    ballast = fill(server.data_dir)
    note(f"disk filled ({ballast.stat().st_size} bytes of ballast)")

    worker_done: dict[str, float] = {}
    final: dict[str, float] = {}
    jobs: dict[str, dict] = {}
    deadline = time.monotonic() + LOADED
    while len(final) < len(running) and time.monotonic() < deadline:
        if len(worker_done) == len(running):  # no need to wait longer than this for the ends
            deadline = min(deadline, max(worker_done.values()) + SETTLED)
        busy = {w["job_id"] for w in server.workers()}
        for job_id in running:
            if job_id not in busy and job_id not in worker_done:
                worker_done[job_id] = time.monotonic()
                note(f"worker of {job_id[:8]} done")
            job = server.job(job_id)
            if job["status"] in FINISHED and job_id not in final:
                final[job_id], jobs[job_id] = time.monotonic(), job
                # Its end is stored after its worker is done: since the last look at workers.
                worker_done.setdefault(job_id, final[job_id])
                note(f"{job_id[:8]} {job['status']}: {job['error']}")
        time.sleep(0.1)
    report = "\n".join(timeline)
    assert len(final) == len(running), f"jobs still running:\n{report}\n{server.log()}"
    for job_id, job in jobs.items():
        assert final[job_id] - worker_done[job_id] < SETTLED, f"{job_id}:\n{report}"
        assert job["status"] == "failed" and job["error"] != TIME_LIMIT_ERROR, job
        assert job["error"].startswith("could not store the result: "), job
        assert "No space left on device" in job["error"] or "disk is full" in job["error"], job
        folder = server.data_dir / "jobs" / job_id
        assert not folder.exists() or list(folder.iterdir()) == []
    assert partial_files(server.data_dir) == []
    health = server.client.get("/healthz").json()
    assert (health["running"], health["workers"]["busy"]) == (0, 0), health
    assert server.job(queued)["status"] == "queued"  # not started only to fail

    ballast.unlink()
    note("ballast removed")
    job = server.wait(queued, timeout=LOADED)
    note(f"queued job {queued[:8]} {job['status']}")
    assert job["status"] == "succeeded", job
    new = server.submit(quick_request())["id"]
    job = server.wait(new, timeout=LOADED)
    note(f"new job {new[:8]} {job['status']}")
    assert job["status"] == "succeeded", job
    assert server.client.get(f"/v1/jobs/{new}/plan").status_code == 200
    reserve = server.data_dir / RESERVE_FILE
    wait_until(lambda: reserve.stat().st_size == RESERVE_BYTES, 10.0, "the reserve refilled")

    log = server.log_path.read_text(errors="replace")
    assert "scheduler tick failed" not in log
    # Each kind of write that failed is logged once, not at every tick.
    kinds = [line for line in log.splitlines() if "could not store a job's" in line]
    assert len(kinds) == len(set(line.split("could not store")[1] for line in kinds)), kinds
    print("\n" + "\n".join(timeline))
