"""``pcg gc`` and the retention rules it shares with the server's sweep, on a real job store.

Jobs are made through the store's own API (create, claim, succeed/fail/cancel), their folders
hold real files, and their age is set by moving ``finished_at`` back: what a week-old data
dir looks like.
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import NamedTuple

import pytest

from schemas.jobs import JobStatus
from service.cli import main
from service.jobs.retention import Policy, select
from service.jobs.store import JobStore
from service.settings import Settings
from service.units import parse_duration, parse_size

pytestmark = pytest.mark.timeout(120)

ROOT = Path(__file__).resolve().parents[1]
DAY = 86400.0
F_SETPIPE_SZ = getattr(fcntl, "F_SETPIPE_SZ", 1031)  # Linux


class Data(NamedTuple):
    store: JobStore
    path: Path


def _job(data: Data, outcome: str, age: float = 0.0, size: int = 1000) -> str:
    """A job in state ``outcome`` that finished ``age`` seconds ago, with ``size`` bytes of
    files (none for a queued job; a running job's files are a partial write)."""
    store = data.store
    job, _ = store.create(json.dumps({"n": time.monotonic_ns()}), "h", None, max_queue=10**6)
    if outcome != "queued":
        claimed = store.claim_next()
        assert claimed is not None and claimed.id == job.id
        folder = data.path / "jobs" / job.id
        folder.mkdir(parents=True)
        name = "plan.json" if outcome == "succeeded" else ".archive.mcap.1.1.tmp"
        (folder / name).write_bytes(b"x" * size)
        if outcome == "succeeded":
            store.succeed(job.id, claimed.attempts, "found", 3)
        elif outcome == "failed":
            store.fail(job.id, claimed.attempts, "time limit exceeded")
        elif outcome == "canceled":
            store.cancel(job.id)
    if age:
        _age(data, [job.id], age)
    return job.id


def _age(data: Data, job_ids: list[str], seconds: float) -> None:
    """Move the jobs' times ``seconds`` into the past."""
    with sqlite3.connect(data.path / "jobs.sqlite3") as db:
        db.executemany(
            "UPDATE jobs SET finished_at = finished_at - ?, created_at = created_at - ?"
            " WHERE id = ?",
            [(seconds, seconds, i) for i in job_ids],
        )


@pytest.fixture
def data(tmp_path: Path):
    store = JobStore(tmp_path / "jobs.sqlite3")
    (tmp_path / "jobs").mkdir()
    yield Data(store, tmp_path)
    store.close()


def _ids(data: Data) -> set[str]:
    return data.store.job_ids()


def test_older_than_deletes_old_finished_jobs_and_dry_run_deletes_nothing(data, capsys):
    old_ok = _job(data, "succeeded", age=8 * DAY)
    old_failed = _job(data, "failed", age=9 * DAY)
    old_canceled = _job(data, "canceled", age=10 * DAY)
    recent = _job(data, "succeeded", age=1 * DAY)
    running = _job(data, "running", age=30 * DAY)  # created long ago, still running
    queued = _job(data, "queued", age=30 * DAY)
    orphan = data.path / "jobs" / "left-by-a-crash"
    orphan.mkdir()
    (orphan / "plan.json").write_text("{}")

    assert main(["gc", "--data-dir", str(data.path), "--older-than", "7d", "--dry-run"]) == 0
    out = capsys.readouterr().out
    for job_id in (old_ok, old_failed, old_canceled):
        assert f"would delete job {job_id}: finished " in out
    assert "would delete folder left-by-a-crash: orphan folder" in out
    assert out.splitlines()[-1].startswith("would delete 4 job(s) or folder(s), ")
    for job_id in (recent, running, queued):
        assert job_id not in out
    assert len(_ids(data)) == 6 and orphan.exists()

    assert main(["gc", "--data-dir", str(data.path), "--older-than", "7d"]) == 0
    out = capsys.readouterr().out
    assert f"deleted job {old_ok}: finished 8.0d ago, 1000 bytes" in out
    assert _ids(data) == {recent, running, queued}
    assert sorted(p.name for p in (data.path / "jobs").iterdir()) == sorted([recent, running])
    assert data.store.get(old_ok) is None


def test_max_bytes_deletes_the_oldest_finished_first_and_never_a_running_job(data, capsys):
    oldest = _job(data, "succeeded", age=3 * DAY)
    middle = _job(data, "failed", age=2 * DAY)
    newest = _job(data, "succeeded", age=1 * DAY)
    running = _job(data, "running", size=5000)
    # 8000 bytes in all: the three finished jobs go oldest first, and still 5000 > 2500 stay.
    assert main(["gc", "--data-dir", str(data.path), "--max-bytes", "2500"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[2].rstrip(":") for line in lines[:-1]] == [oldest, middle, newest]
    assert "job folders hold 8000 bytes, more than 2500" in lines[0]
    assert _ids(data) == {running}

    # Only as many as needed: 3 x 1000 bytes against 2.5 K (2560) deletes one.
    kept = [_job(data, "succeeded", age=(3 - i) * DAY) for i in range(3)]
    policy = Policy(max_bytes=2560 + 5000)
    assert [v.job_id for v in select(data.store, data.path / "jobs", policy)] == kept[:1]
    assert main(["gc", "--data-dir", str(data.path), "--max-bytes", "7.5K"]) == 0
    assert _ids(data) == {running, *kept[1:]}


def test_the_environment_gives_the_defaults(data, capsys, monkeypatch):
    old = _job(data, "succeeded", age=2 * DAY)
    monkeypatch.setenv("PCG_RETENTION_MAX_AGE", "36h")
    assert main(["gc", "--data-dir", str(data.path)]) == 0
    assert f"deleted job {old}" in capsys.readouterr().out
    monkeypatch.setenv("PCG_RETENTION_MAX_AGE", "0")
    _job(data, "succeeded", age=20 * DAY)
    assert main(["gc", "--data-dir", str(data.path)]) == 0  # 0 = keep forever
    assert capsys.readouterr().out == "deleted 0 job(s) or folder(s), 0 B\n"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--older-than", "7x"], "pcg gc: not a duration: '7x'"),
        (["--max-bytes", "-1"], "pcg gc: not a size: '-1'"),
    ],
)
def test_bad_options_exit_2_with_one_line(data, capsys, args, message):
    assert main(["gc", "--data-dir", str(data.path), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and err.count("\n") == 1


def test_a_dir_without_a_job_store_exits_2(tmp_path, capsys):
    assert main(["gc", "--data-dir", str(tmp_path / "nowhere")]) == 2
    assert capsys.readouterr().err == (
        f"pcg gc: data dir {tmp_path / 'nowhere'}: no job store (jobs.sqlite3) there\n"
    )


def test_a_gc_killed_mid_sweep_leaves_no_row_without_its_files(data):
    """Rows go (durably) before folders: whenever gc dies, every job the store still names as
    succeeded has its plan, and the next run removes what the killed one left half done."""
    jobs = [_job(data, "succeeded") for _ in range(100)]
    _age(data, jobs, 8 * DAY)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "service.cli", "gc", "--data-dir", str(data.path)]
    cmd += ["--older-than", "7d"]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    # A one-page pipe: gc blocks after about 45 lines until they are read, so the kill after
    # the first line lands mid-sweep, however fast the machine is.
    fcntl.fcntl(proc.stdout.fileno(), F_SETPIPE_SZ, 4096)
    assert proc.stdout.readline().startswith("deleted job ")
    proc.send_signal(signal.SIGKILL)
    proc.wait(30)
    proc.stdout.close()

    left = _ids(data)
    assert 0 < len(left) < len(jobs), "the kill did not land mid-sweep"
    for job_id in left:
        assert (data.path / "jobs" / job_id / "plan.json").is_file(), job_id
    assert main(cmd[3:]) == 0
    assert _ids(data) == set()
    assert list((data.path / "jobs").iterdir()) == []


def test_the_probe_jobs_of_a_margin_in_progress_are_kept(data, capsys):
    probe = _job(data, "succeeded", age=8 * DAY)
    margin = data.store.submit_margin("{}", 0.1, 0.9, 0.1, 3, 1)[0]
    assert data.store.add_margin_probes(margin.id, 0, [0.5])
    data.store.attach_probe_job(margin.id, 0.5, probe)
    assert main(["gc", "--data-dir", str(data.path), "--older-than", "7d"]) == 0
    assert probe not in capsys.readouterr().out and _ids(data) == {probe}

    assert data.store.finish_margin(margin.id, JobStatus.succeeded, "{}", None)
    assert main(["gc", "--data-dir", str(data.path), "--older-than", "7d"]) == 0
    assert f"deleted job {probe}" in capsys.readouterr().out and _ids(data) == set()


@pytest.mark.parametrize(
    ("text", "seconds"), [("90", 90.0), ("15m", 900.0), ("12h", 43200.0), ("7d", 604800.0)]
)
def test_durations(text, seconds):
    assert parse_duration(text) == seconds


@pytest.mark.parametrize(("text", "size"), [("1000", 1000), ("256M", 256 << 20), ("2GiB", 2 << 30)])
def test_sizes_and_the_settings_that_take_them(text, size, monkeypatch):
    assert parse_size(text) == size
    monkeypatch.setenv("PCG_MIN_FREE_BYTES", text)
    assert Settings().min_free_bytes == size
