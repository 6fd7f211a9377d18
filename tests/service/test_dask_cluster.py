"""``pcg serve --executor tcp://...`` on a real Dask cluster.

Twenty jobs, cancel, the time limit, a worker killed mid-job, the server killed mid-job, a
cluster that starts late and a scheduler that dies. The module starts a ``dask scheduler`` and
two ``dask worker`` processes (``--nthreads 1``) on 127.0.0.1 with free ports, and a ``pcg
serve`` against them: one for the module where the default settings do, else one per test.
All three command lines are read from ``docker/compose.yaml`` with this machine's hosts and
ports put in, so the tests run exactly what the containers run.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import ROOT, Server, example, free_port, quick_request, slow_request, wait_until
from distributed import Client, Event
from plan_checker import assert_valid_plan

from service.executors.dask_job import TOPIC

pytestmark = pytest.mark.timeout(600)

LOADED = 120.0
"""Generous bound on what takes seconds alone (a job, a worker's start-up, a cancel)."""

COMPOSE = ROOT / "docker" / "compose.yaml"
BIN = Path(sys.executable).parent
MCAP_MAGIC = b"\x89MCAP0\r\n"
GATE = "test-gate"


def compose_command(service: str, values: dict[str, str]) -> list[str]:
    """The command of ``service`` in docker/compose.yaml, program from this venv, and every
    argument found in ``values`` replaced (hosts, ports, paths)."""
    command = yaml.safe_load(COMPOSE.read_text())["services"][service]["command"]
    return [str(BIN / command[0])] + [values.get(arg, arg) for arg in command[1:]]


class DaskCluster:
    """A scheduler and workers as subprocesses, each in its own session (killed as a group)."""

    def __init__(self, log_dir: Path) -> None:
        self.port = free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.log_dir = log_dir
        self.procs: list[subprocess.Popen[bytes]] = []
        self.env = {k: v for k, v in os.environ.items() if not k.startswith(("PCG_", "DASK_"))}
        self.env["PYTHONPATH"] = str(ROOT)
        self.client: Client | None = None
        self.scheduler: subprocess.Popen[bytes] | None = None

    def _spawn(self, name: str, cmd: list[str]) -> subprocess.Popen[bytes]:
        with open(self.log_dir / f"{name}.log", "ab") as log:
            proc = subprocess.Popen(
                cmd, cwd=ROOT, env=self.env, stdout=log, stderr=log, start_new_session=True
            )
        self.procs.append(proc)
        return proc

    def start(self, workers: int, timeout: float = 60.0) -> DaskCluster:
        values = {"0.0.0.0": "127.0.0.1", "8786": str(self.port), ":8787": "127.0.0.1:0"}
        self.scheduler = scheduler = self._spawn("scheduler", compose_command("scheduler", values))
        deadline = time.monotonic() + timeout
        while True:
            if scheduler.poll() is not None:
                raise RuntimeError(f"dask scheduler exited:\n{self.logs()}")
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=1.0).close()
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"no scheduler in {timeout} s:\n{self.logs()}") from None
                time.sleep(0.1)
        for _ in range(workers):
            self.add_worker()
        self.client = Client(self.address, timeout=timeout, set_as_default=False)
        self.wait_for_workers(workers, deadline - time.monotonic())
        return self

    def add_worker(self) -> None:
        values = {"tcp://scheduler:8786": self.address, ":8789": "127.0.0.1:0"}
        self._spawn(f"worker{len(self.procs)}", compose_command("worker", values))

    def wait_for_workers(self, n: int, timeout: float = 60.0) -> None:
        assert self.client is not None
        deadline = time.monotonic() + timeout
        while len(self.client.nthreads()) != n:
            if time.monotonic() > deadline:
                raise AssertionError(f"{self.client.nthreads()} is not {n} workers:\n{self.logs()}")
            time.sleep(0.2)

    def kill_scheduler(self) -> None:
        """SIGKILL the scheduler (its workers close by themselves)."""
        _signal_group(self.scheduler, signal.SIGKILL)
        self.scheduler.wait(10)
        if self.client is not None:
            self.client.close(timeout=2)
            self.client = None

    def idle(self) -> bool:
        """No task is waiting at the scheduler, and no worker thread still runs one (the
        scheduler forgets a cancelled task at once; its worker runs it until it returns)."""
        assert self.client is not None
        # A lambda travels by value (this test module is not importable on the workers).
        running = self.client.run(lambda dask_worker: list(dask_worker.active_threads.values()))
        return not any(self.client.processing().values()) and not any(running.values())

    def service_objects(self) -> list[str]:
        """Names of the Events and Variables of the service (``pcg-...``) the scheduler holds."""

        def names(dask_scheduler: Any) -> list[str]:  # nested: travels by value
            extensions = dask_scheduler.extensions
            held = list(extensions["events"]._events) + list(extensions["variables"].variables)
            return [str(name) for name in held]

        assert self.client is not None
        return [n for n in self.client.run_on_scheduler(names) if n.startswith("pcg-")]

    def task_keys(self, prefix: str) -> list[str]:
        """The keys of the tasks the scheduler holds that start with ``prefix``."""

        def keys(dask_scheduler: Any) -> list[str]:
            return [str(key) for key in dask_scheduler.tasks]

        assert self.client is not None
        return [k for k in self.client.run_on_scheduler(keys) if k.startswith(prefix)]

    def hold_threads(self) -> list[Any]:
        """Occupy every worker thread with a task of this client that waits for
        :meth:`release_threads` (at most a minute); returns its futures."""
        assert self.client is not None
        threads = sum(self.client.nthreads().values())
        futures = [
            self.client.submit(lambda: Event(GATE).wait(60), key=f"test-hold-{i}", pure=False)
            for i in range(threads)
        ]

        def busy() -> bool:
            assert self.client is not None
            running = self.client.run(lambda dask_worker: len(dask_worker.active_threads))
            return all(n >= 1 for n in running.values())

        wait_until(busy, LOADED, "every worker thread held")
        return futures

    def release_threads(self, futures: list[Any]) -> None:
        assert self.client is not None
        gate = Event(GATE, client=self.client)
        gate.set()
        self.client.gather(futures)
        self.client.cancel(futures)
        gate.clear()  # deletes it: nobody waits any more

    def logs(self) -> str:
        return "\n".join(
            f"--- {p.name}\n{p.read_text(errors='replace')[-3000:]}"
            for p in sorted(self.log_dir.glob("*.log"))
        )

    def stop(self) -> None:
        if self.client is not None:
            self.client.close(timeout=5)
        for proc in reversed(self.procs):
            _signal_group(proc, signal.SIGTERM)
        for proc in reversed(self.procs):
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                _signal_group(proc, signal.SIGKILL)
                proc.wait(5)
            _signal_group(proc, signal.SIGKILL)  # a worker process its nanny left behind


def _signal_group(proc: subprocess.Popen[bytes], sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)
    except ProcessLookupError:
        pass


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[DaskCluster]:
    started = time.monotonic()
    cluster = DaskCluster(tmp_path_factory.mktemp("dask"))
    try:
        cluster.start(workers=2)
        print(f"\ndask cluster: scheduler and 2 workers up in {time.monotonic() - started:.1f} s")
        yield cluster
    finally:
        cluster.stop()


def start_server(
    server_factory: Any, cluster: DaskCluster, tmp_path: Path, wait: bool = True, **settings: Any
) -> Any:
    # ``workers`` only tells the harness how many workers to wait for; the cluster has them.
    server = server_factory(start=False, data_dir=tmp_path / "data", workers=2, **settings)
    server.command = api_command(server, cluster)
    return server.start(timeout=90, ready=None if wait else lambda health: True)


def api_command(server: Server, cluster: DaskCluster) -> list[str]:
    values = {
        "0.0.0.0": "127.0.0.1",
        "8000": str(server.port),
        "/data": str(server.data_dir),
        "tcp://scheduler:8786": cluster.address,
    }
    return compose_command("api", values)


@pytest.fixture(scope="module")
def shared_server(
    cluster: DaskCluster, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Server]:
    """One server with the default settings for the tests that need nothing else (a server
    start is seconds of the module's time)."""
    tmp = tmp_path_factory.mktemp("api")
    server = Server(tmp / "data", tmp / "server.log", workers=2)
    server.command = api_command(server, cluster)
    try:
        yield server.start(timeout=90)
    finally:
        server.stop()
        server.client.close()


def wait_idle(cluster: DaskCluster, since: float, server: Any, limit: float = LOADED) -> float:
    """Seconds from ``since`` until no task is left on the cluster (fails after ``limit``)."""
    while not cluster.idle():
        assert time.monotonic() - since < limit, f"the cluster is still busy:\n{server.log()}"
        time.sleep(0.05)
    return time.monotonic() - since


def job_ends(cluster: DaskCluster, job_id: str) -> list[dict[str, Any]]:
    """The ``end`` events the job's tasks logged on the cluster (one per attempt run)."""
    assert cluster.client is not None
    events = cluster.client.get_events(TOPIC)
    return [m for _, m in events if m["job_id"] == job_id and m["kind"] == "end"]


def assert_stopped_early(cluster: DaskCluster, job_id: str) -> None:
    """The job's task ended because it was stopped, not because it planned to its end."""
    (end,) = wait_until(lambda: job_ends(cluster, job_id), LOADED, f"the end of job {job_id}")
    assert end["canceled"] is True, end


def cheap_requests(n: int) -> list[dict[str, Any]]:
    """Straight-tunnel variants (p = 5 finds no path, p = 10 and auto do) and the bend."""
    variants = [quick_request(5), quick_request(10), quick_request("auto")]
    variants.append({**example("bend"), "cubes_per_cell": 10})
    return [variants[i % len(variants)] for i in range(n)]


def test_twenty_jobs_complete_on_the_cluster(cluster, shared_server):
    server = shared_server
    workers = server.workers()
    assert len(workers) == 2 and all(w["address"].startswith("tcp://") for w in workers)
    requests = cheap_requests(20)
    started = time.monotonic()
    jobs = [server.submit(r) for r in requests]
    results = {"found": 0, "no_path": 0, "undecided": 0}
    for job, request in zip(jobs, requests, strict=True):
        done = server.wait(job["id"], timeout=120, interval=0.2)
        assert done["status"] == "succeeded", done
        assert done["attempts"] == 1 and done["progress"] == {"stage": "done", "fraction": 1.0}
        plan = server.client.get(f"/v1/jobs/{job['id']}/plan").json()
        assert_valid_plan(request, plan)
        assert done["result"] == {"status": plan["status"], "exchanges": plan["exchanges"]}
        # The cells were solved as separate tasks (one chunk per triple at most here).
        assert plan["stats"]["detail"]["work_units"] > 1
        results[plan["status"]] += 1
    elapsed = time.monotonic() - started
    print(f"\n20 jobs on the cluster in {elapsed:.1f} s: {results}")
    # p = 5 loses the straight tunnel's gait, and the outer cover proves nothing: undecided.
    assert results == {"found": 15, "no_path": 0, "undecided": 5}
    archive = server.client.get(f"/v1/jobs/{jobs[-1]['id']}/archive.mcap")
    assert archive.status_code == 200 and archive.content.startswith(MCAP_MAGIC)
    # The server wrote every file; the workers only returned them.
    assert (server.data_dir / "jobs" / jobs[0]["id"] / "plan.json").is_file()
    health = server.client.get("/healthz").json()
    assert health["status"] == "ok" and health["workers"]["alive"] == 2


def _cancel_at(server, cluster: DaskCluster, stage: str) -> float:
    """Submit the slow request, cancel it once it reports ``stage``; returns the seconds the
    cluster took to have no task left (the job's and its cell chunks)."""
    job = server.submit(slow_request())
    seen: set[str] = set()

    def reached(j: dict[str, Any]) -> bool:
        seen.add(j["progress"]["stage"])
        return j["status"] != "queued" and j["progress"]["stage"] == stage

    server.wait(job["id"], reached, timeout=LOADED, interval=0.05)
    server.worker_of(job["id"], timeout=LOADED)
    assert not cluster.idle()
    asked = time.monotonic()
    resp = server.client.post(f"/v1/jobs/{job['id']}/cancel")
    assert resp.status_code == 200 and resp.json()["status"] == "canceled"
    stopped = wait_idle(cluster, asked, server)
    assert_stopped_early(cluster, job["id"])
    job = server.job(job["id"])
    assert job["status"] == "canceled" and job["result"] is None, job
    assert server.client.get(f"/v1/jobs/{job['id']}/plan").status_code == 409
    return stopped


def no_service_objects(cluster: DaskCluster) -> bool:
    return not cluster.service_objects()


def _cancel_before_start(server, cluster: DaskCluster) -> None:
    """Cancel a job whose task the cluster has not started (tasks of another client hold every
    worker thread): nothing of the job may stay on the scheduler, neither the task nor its
    cancel Event."""
    blockers = cluster.hold_threads()
    try:
        job = server.submit(quick_request(10))
        server.wait(job["id"], lambda j: j["status"] == "running", timeout=LOADED)
        prefix = f"pcg-job-{job['id']}"
        assert wait_until(lambda: cluster.task_keys(prefix), LOADED, "the task at the scheduler")
        assert server.client.post(f"/v1/jobs/{job['id']}/cancel").status_code == 200
        wait_until(lambda: not cluster.task_keys(prefix), LOADED, "the task forgotten")
        wait_until(lambda: no_service_objects(cluster), 5.0, "no Event left on the scheduler")
    finally:
        cluster.release_threads(blockers)
    (run,) = server.job(job["id"])["attempt_log"]
    assert run["outcome"] == "canceled" and run["worker"] is None, run
    assert not job_ends(cluster, job["id"])  # it never ran


def test_cancel_on_the_cluster(cluster, shared_server):
    server = shared_server
    started = time.monotonic()
    _cancel_before_start(server, cluster)
    print(f"\ncancel before the start: {time.monotonic() - started:.2f} s")
    # While the cells fan out over the workers, and during the long search (no progress
    # callback for seconds: the task is interrupted between two solver calls).
    # The job task stops at once (its end event says canceled); a cell chunk a worker thread
    # already runs goes on to its end, seconds on a loaded machine: the idle times are
    # printed, not bounded tightly.
    in_cells = _cancel_at(server, cluster, "cells")
    in_search = _cancel_at(server, cluster, "search")
    print(f"\ncancel on the cluster: idle {in_cells:.2f} s (cells), {in_search:.2f} s (search)")
    after = [server.submit(r) for r in cheap_requests(3)]
    for job in after:
        assert server.wait(job["id"], timeout=LOADED)["status"] == "succeeded"
    wait_until(lambda: no_service_objects(cluster), LOADED, "no Event left on the scheduler")


def test_time_limit_stops_the_job_on_the_cluster(cluster, server_factory, tmp_path):
    limit = 3.0
    server = start_server(server_factory, cluster, tmp_path, job_timeout=limit)
    job = server.wait(server.submit(slow_request())["id"], timeout=LOADED)
    assert job["status"] == "failed" and job["error"] == "time limit exceeded", job
    ran = (
        datetime.fromisoformat(job["finished_at"]) - datetime.fromisoformat(job["started_at"])
    ).total_seconds()
    assert limit <= ran < limit + 5.0, ran  # failed at the limit, not when the plan ended
    (run,) = job["attempt_log"]
    assert run["outcome"] == "timed_out" and run["worker"].startswith("tcp://"), run
    wait_idle(cluster, time.monotonic(), server)
    assert_stopped_early(cluster, job["id"])
    wait_until(lambda: no_service_objects(cluster), LOADED, "no Event left on the scheduler")


def test_killed_worker_does_not_lose_the_job(cluster, shared_server):
    server = shared_server
    request = slow_request()
    job = server.submit(request)
    # Killed once the job plans (it reported a stage past "starting"): mid-job.
    server.wait(
        job["id"],
        lambda j: j["status"] == "running" and j["progress"]["stage"] not in ("queued", "starting"),
        timeout=LOADED,
    )
    pid = server.worker_of(job["id"], timeout=LOADED)
    (address,) = [w["address"] for w in server.workers() if w["pid"] == pid]
    killed = time.monotonic()
    os.kill(pid, signal.SIGKILL)  # the worker process; its nanny starts a replacement
    # The cluster runs the job again on another worker, visible through the API.
    server.wait(
        job["id"],
        lambda j: j["status"] != "running" or _runs_on(server, j, pid),
        timeout=LOADED,
    )
    done = server.wait(job["id"], timeout=2 * LOADED, interval=0.2)
    print(
        f"\nworker pid {pid} killed mid-job: {done['status']} "
        f"{time.monotonic() - killed:.1f} s later (error: {done['error']})"
    )
    if done["status"] == "succeeded":
        assert_valid_plan(request, server.client.get(f"/v1/jobs/{job['id']}/plan").json())
    else:
        assert done["status"] == "failed" and "died" in done["error"], done
    # The job record shows the rerun: the run on the killed worker was lost, the last one ended.
    lost, *_, last = done["attempt_log"]
    assert lost["outcome"] == "lost" and lost["worker"] == address, done["attempt_log"]
    assert lost["attempt"] == 1 and address in lost["error"], lost
    assert last["worker"] != address and last["outcome"] in ("succeeded", "crashed"), last
    assert (last["outcome"] == "succeeded") == (done["status"] == "succeeded"), last
    assert pid not in {w["pid"] for w in server.workers()}
    cluster.wait_for_workers(2, timeout=LOADED)
    later = [server.submit(r) for r in cheap_requests(4)]
    for job in later:
        assert server.wait(job["id"], timeout=LOADED)["status"] == "succeeded"


def _runs_on(server: Any, job: dict[str, Any], old_pid: int) -> bool:
    return any(w["job_id"] == job["id"] and w["pid"] != old_pid for w in server.workers())


def test_killed_server_leaves_no_work_behind(cluster, server_factory, tmp_path):
    server = start_server(server_factory, cluster, tmp_path)
    job = server.submit(slow_request())
    server.wait(job["id"], lambda j: j["progress"]["stage"] == "search", timeout=LOADED)
    assert not cluster.idle()
    killed = time.monotonic()
    server.kill()  # SIGKILL: the scheduler drops its tasks, the job task notices and stops
    print(f"\nserver killed: cluster idle {wait_idle(cluster, killed, server):.2f} s later")
    again = start_server(server_factory, cluster, tmp_path)
    requeued = again.wait(job["id"], lambda j: j["attempts"] == 2 and j["status"] == "running")
    assert requeued["status"] == "running"
    assert again.client.post(f"/v1/jobs/{job['id']}/cancel").status_code == 200
    wait_idle(cluster, time.monotonic(), again)


def test_server_outlives_the_cluster(server_factory, tmp_path):
    """No cluster yet: jobs wait. The scheduler dies mid-job: the job is retried once a
    scheduler is back on that address (Compose restarts the containers; workers exit when
    they lose their scheduler)."""
    late = DaskCluster(tmp_path)
    server = start_server(server_factory, late, tmp_path, wait=False, dask_connect_timeout=2)
    try:
        health = server.client.get("/healthz").json()
        assert health["status"] == "degraded" and health["workers"]["alive"] == 0
        first = server.submit(quick_request(10))
        time.sleep(1.0)
        assert server.job(first["id"])["status"] == "queued"
        late.start(workers=1)
        assert server.wait(first["id"], timeout=60, interval=0.2)["status"] == "succeeded"

        second = server.submit(quick_request("auto"))
        server.wait(second["id"], lambda j: j["status"] == "running", interval=0.02)
        late.kill_scheduler()
        job = server.wait(second["id"], lambda j: j["status"] != "running", timeout=30)
        assert job["status"] == "queued" and "scheduler" in job["error"], job
        late.start(workers=1)
        done = server.wait(second["id"], timeout=60, interval=0.2)
        assert done["status"] == "succeeded" and done["attempts"] == 2, done
    finally:
        server.stop()
        late.stop()


def test_bad_executor_setting_is_refused(tmp_path):
    cmd = [str(BIN / "pcg"), "serve", "--data-dir", str(tmp_path), "--executor", "dask:8786"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 2, proc
    assert "executor" in proc.stderr and "tcp://HOST:8786" in proc.stderr, proc.stderr
