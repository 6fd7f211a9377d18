"""Full disks, unusable data dirs and retention, on real filesystems that really fill up.

Each server's data dir lives on its own small tmpfs (mounted here, so the tests need root; they
skip otherwise), and "full" is a ballast file written until ENOSPC: deterministic, whatever the
rest of the machine's disk does.
"""

from __future__ import annotations

import contextlib
import errno
import os
import signal
import subprocess
import sys
import uuid
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta
from pathlib import Path

import httpx
import pytest
from conftest import FINISHED, ROOT, Server, quick_request, slow_request, wait_until
from test_margins_api import MARGIN

from service.jobs.opening import DataDirUnusable, open_data_dir

pytestmark = pytest.mark.timeout(300)

LOADED = 120.0  # generous bound for what takes seconds alone (start-up, one quick job)
MiB = 1024 * 1024


# --- real small filesystems ---------------------------------------------------------------


@contextlib.contextmanager
def tmpfs(path: Path, size: str, readonly: bool = False) -> Iterator[Path]:
    """A tmpfs of ``size`` mounted at ``path`` (skips the test where mounting is not allowed)."""
    path.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    options = f"size={size}" + (",ro" if readonly else "")
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def free_bytes(path: Path) -> int:
    stat = os.statvfs(path)
    return stat.f_bavail * stat.f_frsize


def fill(directory: Path, leave: int = 0) -> Path:
    """Write a ballast file in ``directory`` until its filesystem has at most ``leave`` bytes
    free (0: until even one more byte fails with ENOSPC)."""
    ballast = directory / f"ballast-{uuid.uuid4().hex}"
    fd = os.open(ballast, os.O_WRONLY | os.O_CREAT)
    try:
        chunk = 1 * MiB
        while chunk >= 1:
            room = free_bytes(directory) - leave
            if leave and room <= 0:
                break
            try:
                os.write(fd, b"\0" * (min(chunk, room) if leave else chunk))
            except OSError as exc:
                assert exc.errno == errno.ENOSPC, exc
                chunk //= 16
    finally:
        os.close(fd)
    return ballast


def partial_files(directory: Path) -> list[Path]:
    return sorted(p for p in directory.rglob("*") if p.name.endswith(".tmp"))


# --- servers --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def floor_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """One worker (no retry after a crash); its data dir on a 24 MiB tmpfs with a 4 MiB
    free-space floor. A partial file of a crashed write is planted before it starts (its
    start-up must remove it)."""
    base = tmp_path_factory.mktemp("floor")
    with tmpfs(base / "disk", "24m") as disk:
        planted = disk / "data" / "jobs" / str(uuid.uuid4()) / ".archive.mcap.1.2.tmp"
        planted.parent.mkdir(parents=True)
        planted.write_bytes(b"half an archive")
        server = Server(
            disk / "data",
            base / "server.log",
            workers=1,
            min_free_bytes=4 * MiB,
            retry_after=7,
            worker_retries=0,
        )
        try:
            server.start(timeout=LOADED)
            server.planted = planted
            yield server
        finally:
            server.stop()
            server.client.close()


@pytest.fixture(scope="module")
def full_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """One worker, no floor; the job store on an 8 MiB tmpfs and the job folders on a 64 KiB
    one: a plan (about 10 KB) fits there, its archive (about 75 KB) does not."""
    base = tmp_path_factory.mktemp("full")
    with tmpfs(base / "disk", "8m") as disk:
        with tmpfs(disk / "data" / "jobs", "64k"):
            server = Server(disk / "data", base / "server.log", workers=1, min_free_bytes=0)
            try:
                server.start(timeout=LOADED)
                yield server
            finally:
                server.stop()
                server.client.close()


def _succeeded(server: Server) -> dict:
    job = server.submit(quick_request())
    return server.wait(job["id"], timeout=LOADED)


# --- the free-space floor -------------------------------------------------------------------


def test_startup_removes_partial_files(floor_server: Server) -> None:
    assert not floor_server.planted.exists()
    assert partial_files(floor_server.data_dir) == []


def test_below_the_floor_jobs_are_refused_with_507_and_health_is_degraded(
    floor_server: Server,
) -> None:
    health = floor_server.client.get("/healthz").json()
    assert health["status"] == "ok" and health["reason"] is None
    assert health["disk"]["min_free_bytes"] == 4 * MiB
    assert health["disk"]["free_bytes"] > 4 * MiB

    ballast = fill(floor_server.data_dir, leave=3 * MiB)
    try:
        health = floor_server.client.get("/healthz").json()
        assert health["status"] == "degraded"
        assert "low disk space" in health["reason"] and "min_free_bytes" in health["reason"]
        assert health["disk"]["free_bytes"] < 4 * MiB
        resp = floor_server.client.post("/v1/jobs", json=quick_request())
        assert resp.status_code == 507, resp.text
        assert resp.headers["retry-after"] == "7"
        detail = resp.json()["detail"]
        assert f"{health['disk']['free_bytes']} bytes free" in detail
        assert f"{4 * MiB} needed (min_free_bytes)" in detail
        assert floor_server.client.get("/v1/jobs").status_code == 200  # reads still work
    finally:
        ballast.unlink()

    assert floor_server.client.get("/healthz").json()["status"] == "ok"
    job = _succeeded(floor_server)
    assert job["status"] == "succeeded", job


def test_a_full_disk_answers_507_for_the_first_picture_and_leaves_no_partial_file(
    floor_server: Server,
) -> None:
    job = _succeeded(floor_server)
    assert job["status"] == "succeeded", job
    ballast = fill(floor_server.data_dir)
    try:
        resp = floor_server.client.get(f"/v1/jobs/{job['id']}/plan.svg")
        assert resp.status_code == 507, resp.text
        assert resp.headers["retry-after"] == "7"
        assert "full" in resp.json()["detail"]
        assert partial_files(floor_server.data_dir) == []
        assert floor_server.client.post("/v1/jobs", json=quick_request()).status_code == 507
    finally:
        ballast.unlink()
    resp = floor_server.client.get(f"/v1/jobs/{job['id']}/plan.svg")
    assert resp.status_code == 200 and resp.text.rstrip().endswith("</svg>")


def test_pcg_gc_beside_the_running_server(floor_server: Server) -> None:
    old = _succeeded(floor_server)
    busy = floor_server.submit(slow_request())
    floor_server.wait(busy["id"], lambda j: j["status"] == "running", timeout=LOADED)
    finished = datetime.fromisoformat(old["finished_at"])
    wait_until(lambda: datetime.now(UTC) - finished > timedelta(seconds=1), 5.0, "1 s of age")
    try:
        done = _gc(floor_server.data_dir, "--older-than", "0.5s")
        assert done.returncode == 0, done.stderr
        assert f"deleted job {old['id']}: finished" in done.stdout
        assert busy["id"] not in done.stdout
        assert floor_server.client.get(f"/v1/jobs/{old['id']}").status_code == 404
        listed = [j["id"] for j in floor_server.client.get("/v1/jobs?limit=1000").json()["jobs"]]
        assert old["id"] not in listed and busy["id"] in listed
        assert not (floor_server.data_dir / "jobs" / old["id"]).exists()
        assert floor_server.job(busy["id"])["status"] == "running"
    finally:
        floor_server.client.post(f"/v1/jobs/{busy['id']}/cancel")


# --- writes that fail -----------------------------------------------------------------------


def test_a_full_job_store_answers_507_not_500(full_server: Server) -> None:
    ballast = fill(full_server.data_dir)
    try:
        resp = full_server.client.post("/v1/jobs", json=quick_request())
        assert resp.status_code == 507, resp.text
        assert "database or disk is full" in resp.json()["detail"]
        assert resp.headers["retry-after"] == "5"
    finally:
        ballast.unlink()
    job = full_server.submit(quick_request())  # and the store still works afterwards
    assert full_server.job(job["id"])["status"] in ("queued", "running", "failed")


def test_a_job_whose_archive_cannot_be_stored_fails_and_keeps_no_file(
    full_server: Server,
) -> None:
    job = full_server.submit(quick_request())
    job = full_server.wait(job["id"], timeout=LOADED)
    assert job["status"] == "failed", job
    assert job["error"].startswith("could not store the result: No space left on device")
    folder = full_server.data_dir / "jobs" / job["id"]
    assert not folder.exists() or list(folder.iterdir()) == []
    assert partial_files(full_server.data_dir) == []
    assert full_server.client.get(f"/v1/jobs/{job['id']}/plan").status_code == 409


# --- data dirs that cannot be used ----------------------------------------------------------


def _serve(data_dir: Path) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PCG_")}
    env["PYTHONPATH"] = str(ROOT)
    cmd = [sys.executable, "-m", "service.cli", "serve", "--port", "0", "--workers", "1"]
    return subprocess.run(
        [*cmd, "--data-dir", str(data_dir)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=LOADED,
    )


def _gc(data_dir: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "service.cli", "gc", "--data-dir", str(data_dir), *args]
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=LOADED)


def test_serve_on_a_data_dir_in_use_exits_2_with_one_line(floor_server: Server) -> None:
    done = _serve(floor_server.data_dir)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1, done.stderr
    assert str(floor_server.data_dir) in done.stderr
    assert "another pcg server is using it" in done.stderr
    assert floor_server.client.get("/healthz").status_code == 200


def test_serve_on_a_read_only_data_dir_exits_2_with_one_line(tmp_path: Path) -> None:
    with tmpfs(tmp_path / "ro", "1m", readonly=True) as ro:
        done = _serve(ro / "data")
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.strip() == f"pcg serve: data dir {ro / 'data'}: read-only file system"


# --- the retention sweep of the server ------------------------------------------------------


def test_the_sweep_deletes_finished_jobs_and_never_queued_or_running_ones(
    server_factory, tmp_path: Path
) -> None:
    # A finished job goes a second after it finished; a queued or running one has not finished.
    server = server_factory(
        workers=1, retention_max_age="1s", retention_interval=0.2, min_free_bytes=0
    )
    running = server.submit(slow_request())
    server.wait(running["id"], lambda j: j["status"] == "running", timeout=LOADED)
    queued = server.submit(quick_request())
    canceled = server.submit(quick_request())
    assert server.client.post(f"/v1/jobs/{canceled['id']}/cancel").status_code == 200
    # The canceled job goes at the next sweep; the running and the queued one are still there.
    wait_until(
        lambda: server.client.get(f"/v1/jobs/{canceled['id']}").status_code == 404,
        LOADED,
        "the canceled job swept",
    )
    assert server.job(running["id"])["status"] == "running"
    assert server.job(queued["id"])["status"] == "queued"
    listed = {j["id"] for j in server.client.get("/v1/jobs").json()["jobs"]}
    assert listed == {running["id"], queued["id"]}

    server.client.post(f"/v1/jobs/{running['id']}/cancel")
    for job in (running, queued):  # the queued job runs, succeeds, and goes too
        wait_until(
            lambda job=job: server.client.get(f"/v1/jobs/{job['id']}").status_code == 404,
            LOADED,
            f"job {job['id']} swept",
        )
    assert server.client.get("/v1/jobs").json()["jobs"] == []
    assert list((server.data_dir / "jobs").iterdir()) == []
    assert "retention: deleted" in server.log()


def test_the_sweep_deletes_a_finished_margin_a_second_after_it_finished(
    server_factory, tmp_path: Path
) -> None:
    server = server_factory(
        workers=1, retention_max_age="1s", retention_interval=0.2, min_free_bytes=0
    )
    # Both probes refused (the start is infeasible at either value): no job, done at once.
    refused = {**MARGIN, "range": [0.02, 0.05], "precision": 0.03, "levels": 2}
    resp = server.client.post("/v1/margins", json=refused)
    assert resp.status_code == 202, resp.text
    margin = resp.json()
    wait_until(
        lambda: server.client.get(f"/v1/margins/{margin['id']}").json()["status"] == "succeeded",
        LOADED,
        "the margin to succeed",
    )
    wait_until(
        lambda: server.client.get(f"/v1/margins/{margin['id']}").status_code == 404,
        LOADED,
        "the finished margin swept",
    )
    assert server.client.get("/v1/margins").json()["margins"] == []
    assert "retention: deleted 0 job(s), 1 margin(s)" in server.log()


def test_healthz_needs_no_disk_write(floor_server: Server) -> None:
    ballast = fill(floor_server.data_dir)
    try:
        resp = httpx.get(f"{floor_server.url}/healthz", timeout=10.0)
        assert resp.status_code == 200 and resp.json()["status"] == "degraded"
    finally:
        ballast.unlink()


def test_a_job_whose_worker_dies_while_writing_keeps_no_file(floor_server: Server) -> None:
    """SIGKILL the worker once it reports the archive stage (its plan is written, the archive
    is being written): the job fails and its folder holds neither the plan nor a partial
    archive. A job that slipped through to success first is tried again (at most 3 times)."""
    for _ in range(3):
        job = floor_server.submit(quick_request())
        pid = floor_server.worker_of(job["id"], timeout=LOADED)
        floor_server.wait(
            job["id"],
            lambda j: j["progress"]["stage"] == "archive" or j["status"] in FINISHED,
            timeout=LOADED,
            interval=0.005,
        )
        os.kill(pid, signal.SIGKILL)
        job = floor_server.wait(job["id"], timeout=LOADED)
        if job["status"] == "failed":
            break
    assert job["status"] == "failed", job
    assert "died" in job["error"] and "giving up" in job["error"], job
    folder = floor_server.data_dir / "jobs" / job["id"]
    assert not folder.exists() or list(folder.iterdir()) == []
    assert partial_files(floor_server.data_dir) == []


def test_a_file_where_the_data_dir_should_be_is_named(tmp_path: Path) -> None:
    (tmp_path / "data").write_text("not a folder")
    with pytest.raises(DataDirUnusable, match=r"data dir .*/data: not a directory$"):
        open_data_dir(tmp_path / "data")
