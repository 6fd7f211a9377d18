"""A real ``pcg serve`` subprocess per test, on 127.0.0.1 at a free port, with its own data dir.

Every wait is bounded; a test that fails prints the server's log.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from schemas.jobs import JobStatus

ROOT = Path(__file__).resolve().parents[2]
for entry in (ROOT, ROOT / "tests"):
    if str(entry) not in sys.path:
        sys.path.insert(0, str(entry))

FINISHED = {status.value for status in JobStatus if status.finished}


def wait_until(
    condition: Callable[[], Any], timeout: float, what: str = "", interval: float = 0.05
) -> Any:
    """Poll ``condition()`` until it is truthy and return its value; fail after ``timeout``
    seconds. Tests wait on what must happen, with a deadline generous enough for a loaded
    machine, instead of sleeping a fixed time."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"still waiting after {timeout} s: {what or condition}")
        time.sleep(interval)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


class Server:
    """One ``python -m service.cli serve`` process; ``settings`` become PCG_* variables.

    Set :attr:`command` before :meth:`start` to run another command line instead (e.g. the
    ``pcg serve ...`` of ``docker/compose.yaml``); it must listen on :attr:`port`.
    """

    def __init__(self, data_dir: Path, log_path: Path, **settings: Any) -> None:
        self.data_dir = data_dir
        self.log_path = log_path
        self.settings = {"workers": 2, **settings}
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc: subprocess.Popen[bytes] | None = None
        self.command: list[str] | None = None
        token = self.settings.get("api_token")
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.client = httpx.Client(base_url=self.url, timeout=30.0, headers=headers)

    def start(
        self, timeout: float = 60.0, ready: Callable[[dict[str, Any]], bool] | None = None
    ) -> Server:
        """Start and wait until ``ready(health)`` (default: all ``workers`` are alive)."""
        ready = ready or (lambda health: health["workers"]["alive"] == self.settings["workers"])
        env = {k: v for k, v in os.environ.items() if not k.startswith("PCG_")}
        env.update({f"PCG_{k.upper()}": str(v) for k, v in self.settings.items()})
        env["PYTHONPATH"] = str(ROOT)
        cmd = self.command or [
            sys.executable,
            "-m",
            "service.cli",
            "serve",
            "--host",
            "127.0.0.1",
            "--port",
            str(self.port),
            "--data-dir",
            str(self.data_dir),
        ]
        log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=log)
        log.close()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}:\n{self.log()}")
            try:
                if ready(httpx.get(f"{self.url}/healthz", timeout=1.0).json()):
                    return self
            except (httpx.HTTPError, ValueError, KeyError):
                pass
            time.sleep(0.1)
        raise RuntimeError(f"server did not become healthy in {timeout} s:\n{self.log()}")

    @property
    def pid(self) -> int:
        assert self.proc is not None
        return self.proc.pid

    def kill(self) -> None:
        """SIGKILL the server (no shutdown code runs)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(10)

    def stop(self, timeout: float = 15.0) -> float:
        """SIGTERM and wait; returns the seconds the shutdown took (SIGKILL after timeout)."""
        if self.proc is None or self.proc.poll() is not None:
            return 0.0
        started = time.monotonic()
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(10)
            raise AssertionError(f"shutdown hung for {timeout} s:\n{self.log()}") from None
        return time.monotonic() - started

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")[-8000:]
        except OSError:
            return ""

    # --- API helpers ----------------------------------------------------------------------

    def submit(self, request: dict[str, Any], **headers: str) -> dict[str, Any]:
        resp = self.client.post("/v1/jobs", json=request, headers=headers)
        assert resp.status_code == 202, resp.text
        assert resp.headers["location"] == f"/v1/jobs/{resp.json()['id']}"
        job: dict[str, Any] = resp.json()
        return job

    def job(self, job_id: str) -> dict[str, Any]:
        resp = self.client.get(f"/v1/jobs/{job_id}")
        assert resp.status_code == 200, resp.text
        job: dict[str, Any] = resp.json()
        return job

    def wait(
        self,
        job_id: str,
        until: Callable[[dict[str, Any]], bool] = lambda j: j["status"] in FINISHED,
        timeout: float = 60.0,
        interval: float = 0.1,
    ) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        while True:
            job = self.job(job_id)
            if until(job):
                return job
            if time.monotonic() > deadline:
                raise AssertionError(f"job {job_id} still {job} after {timeout} s:\n{self.log()}")
            time.sleep(interval)

    def workers(self) -> list[dict[str, Any]]:
        resp = self.client.get("/v1/workers")
        assert resp.status_code == 200, resp.text
        workers: list[dict[str, Any]] = resp.json()["workers"]
        return workers

    def worker_of(self, job_id: str, timeout: float = 10.0) -> int:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for w in self.workers():
                if w["job_id"] == job_id and w["alive"] and w["pid"]:
                    return int(w["pid"])
            time.sleep(0.05)
        raise AssertionError(f"no worker runs job {job_id}")


@pytest.fixture
def server_factory(tmp_path: Path) -> Iterator[Callable[..., Server]]:
    """``server_factory(data_dir=None, **settings)`` starts a server; all are stopped after."""
    servers: list[Server] = []

    def make(data_dir: Path | None = None, start: bool = True, **settings: Any) -> Server:
        server = Server(
            data_dir or tmp_path / "data", tmp_path / f"server{len(servers)}.log", **settings
        )
        servers.append(server)
        return server.start() if start else server

    yield make
    for server in servers:
        try:
            server.stop()
        finally:
            server.client.close()


# --- requests ---------------------------------------------------------------------------------


def example(name: str) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((ROOT / "pcg" / "examples" / f"{name}.json").read_text())
    return data


def quick_request(cubes_per_cell: int | str = 10) -> dict[str, Any]:
    """The straight example with a small fixed p: plans in well under a second."""
    return {**example("straight"), "cubes_per_cell": cubes_per_cell}


def slow_request() -> dict[str, Any]:
    """A request that keeps a worker busy for about ten seconds (several on a two-worker Dask
    cluster): the 60-wall winding tunnel with p = 30 cubes per set, 288 cube programs of
    about 25 ms each and a search of a few seconds."""
    request = example("winding60")
    request["cubes_per_cell"] = 30
    return request
