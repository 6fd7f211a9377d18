"""Soak benchmark: many mixed jobs on a real ``pcg serve`` while workers and the server are
killed, jobs are cancelled and the data dir's disk is filled to the service's floor once.

    .venv/bin/python benchmarks/soak.py                       # 300 jobs over ~10 min, 2 workers
    .venv/bin/python benchmarks/soak.py --jobs 30 --duration 60 --kill-every 10 --cancels 3

Faults, all real: a worker process SIGKILLed every ``--kill-every`` seconds, the server SIGKILLed
once (half-way) and started again on the same data dir, ``--cancels`` cancels of accepted jobs,
and once (at a third of the run) the data dir's filesystem filled below ``PCG_MIN_FREE_BYTES``:
the server is started with that floor just under the free space it saw, and a ballast file
(``posix_fallocate``) takes the rest, so new jobs must get 507 with Retry-After and
``/healthz`` must say ``degraded`` until the ballast goes.

At the end every accepted job must have finished: succeeded (its plan passes the independent
checker ``tests/plan_checker.py``, its archive is a whole MCAP file), failed with a reason, or
canceled because the soak asked. Then it checks that no process of the run is left (every
process carries ``PCG_SOAK_RUN=<id>`` in its environment) and that no partial file (``*.tmp``)
is left in the data dir, and prints the counts. ``tests/service/test_soak.py`` runs a
shortened version (about 60 s) in the suite.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import httpx

from schemas.jobs import JobStatus

ROOT = Path(__file__).resolve().parent.parent
FINISHED = {status.value for status in JobStatus if status.finished}
MCAP_MAGIC = b"\x89MCAP0\r\n"
# The floor sits this far below the free space seen at start: room for the run's own job files
# and for whatever else writes to the disk meanwhile. With less free space than twice this, the
# disk phase is skipped (it would fill a nearly full disk for real).
BALLAST_MARGIN = 2**30


@dataclass(frozen=True)
class SoakConfig:
    jobs: int = 300
    duration: float = 600.0
    workers: int = 2
    kill_every: float = 30.0
    cancels: int = 20
    restart: bool = True
    fill_disk: bool = True
    finish_timeout: float = 3600.0
    stall_timeout: float = 240.0
    seed: int = 1
    data_dir: Path | None = None


@dataclass
class SoakReport:
    accepted: int = 0
    succeeded: int = 0
    failed: int = 0
    canceled: int = 0
    lost: int = 0
    invalid: int = 0
    cancels_asked: int = 0
    unasked_cancels: int = 0
    failed_without_reason: int = 0
    worker_kills: int = 0
    server_restarts: int = 0
    disk_full_refusals: int = 0
    disk_full_retry_after: bool = False
    healthz_degraded_seen: bool = False
    queue_full_refusals: int = 0
    attempts_recorded: int = 0
    orphan_processes: int = 0
    partial_files: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return not (
            self.lost
            or self.invalid
            or self.unasked_cancels
            or self.failed_without_reason
            or self.orphan_processes
            or self.partial_files
            or self.problems
        )


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _requests(count: int, rng: random.Random) -> list[dict[str, Any]]:
    """A mix of quick corridors of random length, the paper's tunnel, the bend, and a design
    that is impassable by construction (two corridors 200 apart)."""
    tunnels = _from_tests("tunnels")
    mix: list[dict[str, Any]] = []
    for _ in range(count):
        kind = rng.random()
        if kind < 0.55:
            length = rng.choice(range(300, 420, 20))
            mix.append(tunnels.straight_request(length))
        elif kind < 0.7:
            mix.append(tunnels.example("paper"))
        elif kind < 0.85:
            mix.append(tunnels.example("bend"))
        else:
            mix.append(json.loads(json.dumps(tunnels.GAP)))
    return mix


class Soak:
    def __init__(self, config: SoakConfig) -> None:
        self.config = config
        self.rng = random.Random(config.seed)
        self.run_id = uuid.uuid4().hex
        self.tmp = Path(tempfile.mkdtemp(prefix="pcg-soak-"))
        self.data_dir = config.data_dir or self.tmp / "data"
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.port = _free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.client = httpx.Client(base_url=self.url, timeout=10.0)
        self.report = SoakReport()
        free = shutil.disk_usage(self.data_dir).free
        self.fill_disk = config.fill_disk and free > 2 * BALLAST_MARGIN
        self.floor = free - BALLAST_MARGIN if self.fill_disk else 0
        self.proc: subprocess.Popen[bytes] | None = None
        self.accepted: dict[str, dict[str, Any]] = {}
        self.cancel_asked: set[str] = set()
        self.lock = threading.Lock()
        self.stop_faults = threading.Event()
        self.disk_full = threading.Event()

    # --- the server -----------------------------------------------------------------------

    def start_server(self) -> None:
        env = {k: v for k, v in os.environ.items() if not k.startswith("PCG_")}
        env.update(
            PYTHONPATH=str(ROOT),
            PCG_SOAK_RUN=self.run_id,
            PCG_WORKERS=str(self.config.workers),
            PCG_MIN_FREE_BYTES=str(self.floor),
            PCG_JOB_TIMEOUT="120",
        )
        log = open(self.tmp / "server.log", "ab")
        cmd = [sys.executable, "-m", "service.cli", "serve", "--host", "127.0.0.1"]
        cmd += ["--port", str(self.port), "--data-dir", str(self.data_dir)]
        self.proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=log)
        log.close()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}: {self.log()}")
            try:
                health = self.client.get("/healthz", timeout=1.0).json()
                if health["workers"]["alive"] == self.config.workers:
                    return
            except (httpx.HTTPError, ValueError, KeyError):
                pass
            time.sleep(0.1)
        raise RuntimeError(f"server did not become healthy: {self.log()}")

    def kill_server(self) -> None:
        assert self.proc is not None
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(10)

    def stop_server(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(60)
            except subprocess.TimeoutExpired:
                self.report.problems.append("the server did not stop within 60 s of SIGTERM")
                self.proc.kill()
                self.proc.wait(10)

    def log(self) -> str:
        return (self.tmp / "server.log").read_text(errors="replace")[-4000:]

    def _get(self, path: str) -> httpx.Response | None:
        try:
            return self.client.get(path)
        except httpx.HTTPError:
            return None

    # --- load -----------------------------------------------------------------------------

    def submit_all(self, requests: list[dict[str, Any]]) -> None:
        started = time.monotonic()
        for i, request in enumerate(requests):
            due = started + self.config.duration * i / max(1, len(requests))
            time.sleep(max(0.0, due - time.monotonic()))
            self._submit(request, f"soak-{self.run_id}-{i}")

    def _submit(self, request: dict[str, Any], key: str) -> None:
        """Submit until accepted: a refused (429/503/507) or unanswered submit is retried with
        the same idempotency key, so a server restart never makes two jobs of one request."""
        deadline = time.monotonic() + self.config.duration + 120
        while time.monotonic() < deadline:
            try:
                resp = self.client.post("/v1/jobs", json=request, headers={"Idempotency-Key": key})
            except httpx.HTTPError:
                time.sleep(0.5)
                continue
            if resp.status_code in (200, 202):
                with self.lock:
                    self.accepted[resp.json()["id"]] = request
                return
            if resp.status_code == 507:
                self.report.disk_full_refusals += 1
                self.report.disk_full_retry_after |= "retry-after" in resp.headers
            elif resp.status_code == 429:
                self.report.queue_full_refusals += 1
            elif resp.status_code != 503:
                self.report.problems.append(f"submit answered {resp.status_code}: {resp.text}")
                return
            time.sleep(min(float(resp.headers.get("retry-after", 1)), 2.0))
        self.report.problems.append(f"request {key} was never accepted")

    # --- faults ---------------------------------------------------------------------------

    def faults(self) -> None:
        started = time.monotonic()
        next_kill = started + self.config.kill_every
        restart_at = started + self.config.duration / 2 if self.config.restart else float("inf")
        fill_at = started + self.config.duration / 3 if self.fill_disk else float("inf")
        cancel_times = sorted(
            started + self.rng.uniform(0.1, 0.9) * self.config.duration
            for _ in range(self.config.cancels)
        )
        while not self.stop_faults.wait(0.2):
            now = time.monotonic()
            if now >= next_kill:
                next_kill = now + self.config.kill_every
                self._kill_a_worker()
            if now >= restart_at:
                restart_at = float("inf")
                self.kill_server()
                self.start_server()
                self.report.server_restarts += 1
            if now >= fill_at:
                fill_at = float("inf")
                self._fill_disk_once()
            while cancel_times and now >= cancel_times[0]:
                cancel_times.pop(0)
                self._cancel_one()

    def _kill_a_worker(self) -> None:
        resp = self._get("/v1/workers")
        if resp is None or resp.status_code != 200:
            return
        busy = [w for w in resp.json()["workers"] if w.get("alive") and w.get("pid")]
        busy.sort(key=lambda w: w.get("job_id") is None)  # prefer a worker with a job
        if busy:
            try:
                os.kill(int(busy[0]["pid"]), signal.SIGKILL)
                self.report.worker_kills += 1
            except ProcessLookupError:
                pass

    def _cancel_one(self) -> None:
        with self.lock:
            candidates = sorted(set(self.accepted) - self.cancel_asked)
        if not candidates:
            return
        job_id = self.rng.choice(candidates[-10:])  # recent ones: more likely still unfinished
        with self.lock:
            self.cancel_asked.add(job_id)
        try:
            self.client.post(f"/v1/jobs/{job_id}/cancel")
        except httpx.HTTPError:
            pass
        self.report.cancels_asked += 1

    def _fill_disk_once(self) -> None:
        """Take the free space below the floor with a ballast file for a few seconds, while
        submits go on; check /healthz says degraded; then free it."""
        ballast = self.data_dir.parent / f"ballast-{self.run_id}"
        free = shutil.disk_usage(self.data_dir).free
        size = free - self.floor + 64 * 2**20
        with open(ballast, "wb") as f:
            os.posix_fallocate(f.fileno(), 0, size)
        try:
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:
                resp = self._get("/healthz")
                if resp is not None and resp.json().get("status") == "degraded":
                    self.report.healthz_degraded_seen = True
                    break
                time.sleep(0.2)
            probe = _from_tests("tunnels").straight_request(300)
            try:
                resp = self.client.post("/v1/jobs", json=probe)
                if resp.status_code == 507:
                    self.report.disk_full_refusals += 1
                    self.report.disk_full_retry_after |= "retry-after" in resp.headers
                elif resp.status_code in (200, 202):
                    self.report.problems.append("a job was accepted below the free-space floor")
                    with self.lock:
                        self.accepted[resp.json()["id"]] = probe
            except httpx.HTTPError:
                pass
            time.sleep(3.0)
        finally:
            ballast.unlink()

    # --- the end --------------------------------------------------------------------------

    def wait_finished(self) -> dict[str, dict[str, Any]]:
        """Wait while jobs keep finishing: a job counts as lost only if nothing finished for
        ``stall_timeout`` seconds (or ``finish_timeout`` passed), so a slow, loaded machine
        makes a long run, not a false loss."""
        deadline = time.monotonic() + self.config.finish_timeout
        stalled_at = time.monotonic() + self.config.stall_timeout
        jobs: dict[str, dict[str, Any]] = {}
        while True:
            for job_id in sorted(set(self.accepted) - {j for j, v in jobs.items() if _done(v)}):
                resp = self._get(f"/v1/jobs/{job_id}")
                if resp is not None and resp.status_code == 200:
                    jobs[job_id] = resp.json()
                    if _done(jobs[job_id]):
                        stalled_at = time.monotonic() + self.config.stall_timeout
            now = time.monotonic()
            if all(_done(jobs.get(j)) for j in self.accepted) or now > min(deadline, stalled_at):
                return jobs
            time.sleep(0.5)

    def verify(self, jobs: dict[str, dict[str, Any]]) -> None:
        check_plan = _from_tests("plan_checker").check_plan

        r = self.report
        r.accepted = len(self.accepted)
        for job_id, request in self.accepted.items():
            job = jobs.get(job_id)
            if not _done(job):
                r.lost += 1
                continue
            assert job is not None
            r.attempts_recorded += len(job.get("attempt_log") or [])
            status = job["status"]
            if status == "canceled":
                r.canceled += 1
                r.unasked_cancels += job_id not in self.cancel_asked
            elif status == "failed":
                r.failed += 1
                r.failed_without_reason += not job.get("error")
            else:
                r.succeeded += 1
                problems = self._check_succeeded(job_id, request, check_plan)
                if problems:
                    r.invalid += 1
                    r.problems.append(f"job {job_id}: {problems[:3]}")

    def _check_succeeded(self, job_id: str, request: dict[str, Any], check_plan: Any) -> list[str]:
        """The plan passes the checker and the archive is a whole MCAP file (or the job says
        why it has none)."""
        links = self._get(f"/v1/jobs/{job_id}")
        if links is None or links.status_code != 200:
            return ["the job's record could not be read"]
        plan = self._get(links.json()["links"]["plan"])
        if plan is None or plan.status_code != 200:
            return [f"plan download answered {plan and plan.status_code}"]
        problems: list[str] = check_plan(request, plan.json())
        archive = self._get(links.json()["links"]["archive"])
        if archive is None or archive.status_code != 200:
            problems.append(f"archive download answered {archive and archive.status_code}")
        elif not (archive.content.startswith(MCAP_MAGIC) and archive.content.endswith(MCAP_MAGIC)):
            problems.append("the archive is not a whole MCAP file")
        return problems

    def leftovers(self) -> None:
        """After the server stopped: processes of this run and partial files."""
        marker = f"PCG_SOAK_RUN={self.run_id}".encode()
        deadline = time.monotonic() + 15.0
        while True:
            orphans = [pid for pid in _pids() if pid != os.getpid() and marker in _environ(pid)]
            if not orphans or time.monotonic() > deadline:
                break
            time.sleep(0.5)
        self.report.orphan_processes = len(orphans)
        for pid in orphans:
            os.kill(pid, signal.SIGKILL)
        self.report.partial_files = sorted(
            str(p.relative_to(self.data_dir)) for p in self.data_dir.rglob("*.tmp")
        )

    def run(self) -> SoakReport:
        started = time.monotonic()
        requests = _requests(self.config.jobs, self.rng)
        self.start_server()
        faults = threading.Thread(target=self.faults, name="soak-faults", daemon=True)
        faults.start()
        try:
            self.submit_all(requests)
            self.stop_faults.set()
            faults.join(60)
            jobs = self.wait_finished()
            self.verify(jobs)
        finally:
            self.stop_faults.set()
            self.stop_server()
            self.client.close()
        self.leftovers()
        self.report.seconds = time.monotonic() - started
        if self.report.ok and self.config.data_dir is None:
            shutil.rmtree(self.tmp, ignore_errors=True)
        return self.report


def _from_tests(module: str) -> Any:
    """A module of tests/: the shared tunnels and the independent plan checker."""
    for entry in (str(ROOT), str(ROOT / "tests")):
        if entry not in sys.path:
            sys.path.insert(0, entry)
    return importlib.import_module(module)


def _done(job: dict[str, Any] | None) -> bool:
    return job is not None and job["status"] in FINISHED


def _pids() -> list[int]:
    return [int(p.name) for p in Path("/proc").iterdir() if p.name.isdigit()]


def _environ(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/environ").read_bytes()
    except OSError:
        return b""


def print_report(report: SoakReport, config: SoakConfig) -> None:
    print(
        f"soak: {config.jobs} jobs over {config.duration:.0f} s on {config.workers} workers, "
        f"a worker SIGKILLed every {config.kill_every:.0f} s"
    )
    rows = [
        ("jobs accepted", report.accepted),
        ("finished: succeeded", report.succeeded),
        ("finished: failed with a reason", report.failed - report.failed_without_reason),
        ("finished: canceled as asked", report.canceled - report.unasked_cancels),
        ("lost (accepted, never finished)", report.lost),
        ("invalid plans (checker) or archives", report.invalid),
        ("cancels asked", report.cancels_asked),
        ("worker SIGKILLs survived", report.worker_kills),
        ("server SIGKILL + restarts", report.server_restarts),
        ("disk-full refusals (507)", report.disk_full_refusals),
        ("  with Retry-After", report.disk_full_retry_after),
        ("  /healthz said degraded", report.healthz_degraded_seen),
        ("queue-full refusals (429)", report.queue_full_refusals),
        ("attempts in the job records", report.attempts_recorded),
        ("orphan processes", report.orphan_processes),
        ("partial files", len(report.partial_files)),
        ("seconds", f"{report.seconds:.0f}"),
    ]
    for label, value in rows:
        print(f"  {label:<38} {value}")
    for problem in report.problems[:20]:
        print(f"  problem: {problem}")
    print("OK" if report.ok else "FAILED")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=300)
    parser.add_argument("--duration", type=float, default=600.0, help="seconds of submitting")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--kill-every", type=float, default=30.0)
    parser.add_argument("--cancels", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--no-restart", action="store_true", help="skip the server SIGKILL")
    parser.add_argument("--no-disk-fill", action="store_true", help="skip the disk-full phase")
    parser.add_argument("--json", metavar="FILE", help="also write the counts as JSON")
    args = parser.parse_args(argv)
    config = SoakConfig(
        jobs=args.jobs,
        duration=args.duration,
        workers=args.workers,
        kill_every=args.kill_every,
        cancels=args.cancels,
        seed=args.seed,
        restart=not args.no_restart,
        fill_disk=not args.no_disk_fill,
    )
    report = Soak(config).run()
    print_report(report, config)
    if args.json:
        Path(args.json).write_text(json.dumps(asdict(report), indent=1) + "\n")
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
