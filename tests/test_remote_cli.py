"""``pcg check --server`` and ``pcg plan --server`` against a real ``pcg serve`` on 127.0.0.1:
the same lines, exit codes and JUnit verdicts as the local commands, through a server SIGKILL and
restart, and through a full queue (429 with Retry-After).

One server for the module (one worker, a queue of one, Retry-After 1 s, an API token), so the
queue fills as soon as two designs wait.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from plan_checker import assert_valid_plan  # noqa: E402
from tunnels import GAP, STRAIGHT  # noqa: E402

from service.cli import main  # noqa: E402
from service.cli.check import design_files  # noqa: E402
from service.client import PlanningClient, ServiceError  # noqa: E402

_spec = importlib.util.spec_from_file_location(
    "service_conftest", ROOT / "tests/service/conftest.py"
)
assert _spec is not None and _spec.loader is not None
service_conftest = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(service_conftest)
Server = service_conftest.Server
wait_until = service_conftest.wait_until

pytestmark = pytest.mark.timeout(300)

TOKEN_ENV = "PCG_TEST_REMOTE_TOKEN"
TOKEN = "remote-cli-secret"
SECONDS = re.compile(r", \d+\.\d\d s$")

GOOD = {**STRAIGHT, "cubes_per_cell": 10}
"""Plans in about a second: a gait of the paper's p = 10 cubes, with a lower bound."""
NO_PATH = {**GAP, "cubes_per_cell": 10}
"""Two corridors side by side: proven impassable."""
INVALID = {**STRAIGHT, "start": [250, 260, 270]}
"""All three feet on one wall: refused by the planner's checks (the server's precheck)."""


# The local commands the remote ones must match, run in one process of their own while the
# server starts (both mostly import and compile the planner: on two cores, side by side).
REFERENCE = """
import contextlib, io, json, sys
from service.cli import main
runs = {}
for name, argv in json.loads(sys.argv[1]).items():
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    runs[name] = [code, out.getvalue(), err.getvalue()]
print(json.dumps(runs))
"""


class Module:
    """The module's server, its three designs and the local commands' runs on them."""

    def __init__(self, base: Path) -> None:
        self.designs = base / "designs"
        self.designs.mkdir()
        self.names = _designs(self.designs)
        self.local_xml = base / "local.xml"
        commands = {
            "check": ["check", "--workers", "1", "--junit", str(self.local_xml), *self.names],
            "plan no path": ["plan", self.names[1], "--workers", "1"],
        }
        self._reference = subprocess.Popen(
            [sys.executable, "-c", REFERENCE, json.dumps(commands)],
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self._runs: dict[str, tuple[int, str, str]] | None = None
        self.server = Server(
            base / "data",
            base / "server.log",
            workers=1,
            max_queue=1,
            retry_after=1,
            api_token=TOKEN,
        )

    def local(self, name: str) -> tuple[int, str, str]:
        """(exit code, stdout, stderr) of the local command ``name``."""
        if self._runs is None:
            out, err = self._reference.communicate(timeout=240)
            assert self._reference.returncode == 0, err
            self._runs = {k: (v[0], v[1], v[2]) for k, v in json.loads(out).items()}
        return self._runs[name]


@pytest.fixture(scope="module")
def module(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Module]:
    state = Module(tmp_path_factory.mktemp("remote"))
    try:
        state.server.start()
        yield state
    finally:
        if state._reference.poll() is None:
            state._reference.kill()
            state._reference.communicate()
        try:
            state.server.stop()
        finally:
            state.server.client.close()


@pytest.fixture(scope="module")
def server(module: Module) -> Any:
    return module.server


@pytest.fixture
def token_env(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(TOKEN_ENV, TOKEN)


def _designs(directory: Path, prefix: str = "") -> list[str]:
    names = []
    for stem, design in (("1-good", GOOD), ("2-no-path", NO_PATH), ("3-invalid", INVALID)):
        path = directory / f"{prefix}{stem}.tunnel.json"
        path.write_text(json.dumps(design))
        names.append(str(path))
    return names


def _lines(out: str) -> list[str]:
    return [SECONDS.sub("", line) for line in out.splitlines()]


def _verdicts(report: Path) -> tuple[dict[str, str], dict[str, tuple[Any, ...]]]:
    """The suite's counts, and per test case: its verdict element, type and message."""
    suite = ET.parse(report).getroot().find("testsuite")
    assert suite is not None
    counts = {k: v for k, v in suite.attrib.items() if k != "time"}
    cases = {}
    for case in suite.iter("testcase"):
        verdict = [(c.tag, c.get("type"), c.get("message"), c.text) for c in case]
        cases[case.get("name", "")] = tuple(verdict)
    return counts, cases


def _jobs(server: Any) -> list[dict[str, Any]]:
    jobs: list[dict[str, Any]] = server.client.get("/v1/jobs", params={"limit": 1000}).json()[
        "jobs"
    ]
    return jobs


def _run_check(server: Any, names: list[str], *extra: str) -> subprocess.Popen[str]:
    env = {**os.environ, TOKEN_ENV: TOKEN, "PYTHONPATH": str(ROOT)}
    command = [sys.executable, "-m", "service.cli", "check", "--server", server.url]
    command += ["--token-env", TOKEN_ENV, *extra, *names]
    return subprocess.Popen(
        command, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def test_remote_check_prints_and_exits_as_the_local_check(
    module, server, tmp_path, capsys, token_env
):
    names, remote_xml = module.names, tmp_path / "remote.xml"
    remote_args = ["--server", server.url, "--token-env", TOKEN_ENV, "--junit", str(remote_xml)]
    assert main(["check", *remote_args, *names]) == 1
    remote = capsys.readouterr()
    local_code, local_out, _ = module.local("check")

    assert local_code == 1
    assert _lines(remote.out) == _lines(local_out)
    assert [line.split()[0] for line in remote.out.splitlines()] == ["PASS", "FAIL", "ERROR"]
    assert "invalid request: start: not a gait-feasible posture" in remote.out
    assert _verdicts(remote_xml) == _verdicts(module.local_xml)
    counts, cases = _verdicts(remote_xml)
    assert counts == {"name": "pcg check", "tests": "3", "failures": "1", "errors": "1"} | {
        "skipped": "0"
    }
    assert [verdict[0][:2] for verdict in cases.values()] == [
        ("system-out", None),
        ("failure", "no_path"),
        ("error", "invalid"),
    ]

    # The same check again (a retried CI job), given the designs' directory: the same jobs
    # answer, nothing is planned again.
    before = {j["id"]: j["attempts"] for j in _jobs(server)}
    assert len(before) == 2  # the invalid design never became a job
    assert main(["check", *remote_args, str(module.designs)]) == 1
    assert _lines(capsys.readouterr().out) == _lines(local_out)
    assert {j["id"]: j["attempts"] for j in _jobs(server)} == before


def test_remote_plan_downloads_plan_archive_and_svg(module, server, tmp_path, capsys, token_env):
    request = tmp_path / "1-good.tunnel.json"
    request.write_text(json.dumps(GOOD))
    out, mcap, svg = tmp_path / "plan.json", tmp_path / "plan.mcap", tmp_path / "plan.svg"
    remote = ["--server", server.url, "--token-env", TOKEN_ENV]
    files = ["-o", str(out), "--mcap", str(mcap), "--svg", str(svg)]
    assert main(["plan", str(request), *remote, *files]) == 0
    assert capsys.readouterr() == ("", "")
    assert_valid_plan(GOOD, json.loads(out.read_text()))
    assert mcap.read_bytes().startswith(b"\x89MCAP0\r\n")
    assert "<svg" in svg.read_text()

    # The design the check planned: its job answers at once.
    assert main(["plan", module.names[1], *remote]) == 3
    remote_run = capsys.readouterr()
    local_code, local_out, local_err = module.local("plan no path")
    assert local_code == 3 and remote_run.err == local_err
    assert remote_run.err.startswith("pcg plan: NOT traversable (proven at cells of ")
    assert json.loads(remote_run.out)["proof"] == json.loads(local_out)["proof"]

    request.write_text(json.dumps(INVALID))
    assert main(["plan", str(request), *remote]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("invalid request: start: "), err


def test_token_comes_from_the_named_variable(server, tmp_path, capsys, monkeypatch):
    (name,) = _designs(tmp_path)[:1]
    monkeypatch.delenv(TOKEN_ENV, raising=False)
    assert main(["check", "--server", server.url, "--token-env", TOKEN_ENV, name]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [f"--token-env {TOKEN_ENV}: the environment variable {TOKEN_ENV} is not set"]
    # Without a token the server answers 401: an ERROR line naming the URL, no retry, and a
    # JUnit error of type "failed" (the design was not planned; it is not invalid).
    report = tmp_path / "report.xml"
    assert main(["check", "--server", server.url, "--junit", str(report), name]) == 1
    captured = capsys.readouterr()
    assert captured.out.startswith(f"ERROR {name}: {server.url}/v1/jobs: 401 ")
    assert TOKEN not in captured.out + captured.err and captured.err == ""
    (verdict,) = _verdicts(report)[1][name]
    assert verdict[:2] == ("error", "failed") and verdict[2].startswith(f"{server.url}/v1/jobs")


def test_check_survives_a_server_sigkill_and_restart(server, tmp_path):
    names = _designs(tmp_path, "restart-")
    before = {j["id"] for j in _jobs(server)}
    check = _run_check(server, names, "--salt", "restart")

    def new_jobs() -> list[dict[str, Any]]:
        return [j for j in _jobs(server) if j["id"] not in before]

    try:
        seen = wait_until(new_jobs, 120.0, "the check's first job", interval=0.02)
        server.kill()
        assert not all(j["status"] in ("succeeded", "failed") for j in seen), seen
        server.start()
        out, err = check.communicate(timeout=180)
    finally:
        if check.poll() is None:
            check.kill()
            check.wait(10)
    assert check.returncode == 1, err
    labels = [(line.split()[0], line.split()[1]) for line in out.splitlines()]
    assert labels == [("PASS", names[0] + ":"), ("FAIL", names[1] + ":"), ("ERROR", names[2] + ":")]
    assert "cannot reach the server" in err  # it saw the outage and retried
    # One job per valid design, each planned to the end (a running one was requeued once).
    jobs = new_jobs()
    assert len(jobs) == 2 and all(j["status"] == "succeeded" for j in jobs), jobs
    assert {j["result"]["status"] for j in jobs} == {"found", "no_path"}


def test_a_full_queue_is_retried_after_retry_after(server, tmp_path):
    # Three valid designs for one worker and a queue of one: while the first plans and the
    # second waits, the third is refused with 429 and Retry-After: 1.
    designs = [GOOD, NO_PATH, {**GOOD, "friction": 0.6}]
    names = []
    for i, design in enumerate(designs):
        path = tmp_path / f"queued-{i}.tunnel.json"
        path.write_text(json.dumps(design))
        names.append(str(path))
    before = {j["id"] for j in _jobs(server)}
    check = _run_check(server, names, "--salt", "queue")
    out, err = check.communicate(timeout=180)
    assert check.returncode == 1, err
    assert [line.split()[0] for line in out.splitlines()] == ["PASS", "FAIL", "PASS"]
    refused = [line for line in err.splitlines() if ": 429 the queue is full" in line]
    assert refused and all(line.endswith("; retrying in 1 s") for line in refused), err

    # The server got the refused design's POST again a Retry-After later, not at once (the
    # others come milliseconds apart).
    jobs = [j for j in _jobs(server) if j["id"] not in before]
    assert len(jobs) == 3, jobs
    created = sorted(datetime.fromisoformat(j["created_at"]).timestamp() for j in jobs)
    gaps = [later - earlier for earlier, later in zip(created, created[1:], strict=False)]
    assert max(gaps) >= 0.95, gaps


def test_client_gives_up_on_an_unreachable_server_with_growing_delays():
    url = f"http://127.0.0.1:{service_conftest.free_port()}"
    delays: list[float] = []
    client = PlanningClient(url, retry_for=1.0, on_retry=lambda u, r, d: delays.append(d))
    with client, pytest.raises(ServiceError) as failure:
        client.job("00000000-0000-0000-0000-000000000000")
    assert failure.value.url == f"{url}/v1/jobs/00000000-0000-0000-0000-000000000000"
    assert "cannot reach the server" in failure.value.reason
    assert failure.value.reason.endswith("gave up after 1 s")
    assert delays[:2] == [0.25, 0.5] and sum(delays) <= 1.0 + 1e-9, delays


def test_client_waits_and_names_the_url_and_reason(server):
    request = {**GOOD, "friction": 0.55}
    with PlanningClient(server.url, TOKEN) as client:
        job = client.submit(request, salt="client")
        assert client.submit(request, salt="client")["id"] == job["id"]  # the same key
        with pytest.raises(ServiceError, match="at the deadline"):
            client.wait(job["id"], deadline=0.0)  # planning takes longer than one request
        assert client.wait(job["id"])["status"] == "succeeded"
        assert_valid_plan(request, client.plan(job["id"]))
        with pytest.raises(ServiceError) as failure:
            client.cancel(job["id"])
        assert failure.value.status == 409
        expected = f"{server.url}/v1/jobs/{job['id']}/cancel: 409 the job has already succeeded"
        assert str(failure.value) == expected
    with PlanningClient(server.url) as anonymous, pytest.raises(ServiceError) as failure:
        anonymous.job(job["id"])
    assert failure.value.status == 401


def test_deadline_gives_up_on_a_job_not_finished(server, tmp_path, capsys, token_env):
    (name,) = _designs(tmp_path, "deadline-")[:1]
    remote = ["--server", server.url, "--token-env", TOKEN_ENV, "--salt", "deadline"]
    assert main(["check", *remote, "--deadline", "0", name]) == 2
    assert capsys.readouterr().err == ("--deadline: must be a positive number of seconds, not 0\n")
    assert main(["check", *remote, "--deadline", "0.001", name]) == 1
    out = capsys.readouterr().out
    assert out.startswith(f"ERROR {name}: {server.url}/v1/jobs/") and "at the deadline" in out


def test_a_directory_stands_for_its_designs(tmp_path, capsys):
    for name in ("sub/b.tunnel.json", "a.tunnel.dxf", "a.tunnel.json", "notes.json", "c.DXF"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text("{}")
    # a.tunnel.json is the sidecar of the drawing a.tunnel.dxf, not a design of its own.
    expected = [str(tmp_path / n) for n in ("a.tunnel.dxf", "c.DXF", "sub/b.tunnel.json")]
    assert design_files([str(tmp_path), "x.json"]) == [*expected, "x.json"]
    (tmp_path / "empty").mkdir()
    assert main(["check", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert err == f"{tmp_path / 'empty'}: no designs (*.tunnel.json, *.dxf) in this directory\n"
