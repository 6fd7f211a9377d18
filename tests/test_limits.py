"""The request bounds of schemas.limits hold in the CLI and the HTTP API alike: each out-of-bounds
request is refused by ``pcg plan`` (exit 2, one line on stderr naming the field) and by a real
``pcg serve`` (4xx naming the same field), and the budgets both hand the planner are the same.
The deployment limits (walls, body size) are the service's alone: ``pcg plan`` plans what the
service refuses for its size.
"""

from __future__ import annotations

import copy
import importlib.util
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from tunnels import STRAIGHT, STRAIGHT_WALLS

from schemas.limits import (
    DEFAULT_LIMITS,
    MAX_BODY_BYTES,
    MAX_COORDINATE,
    MAX_CUBES_PER_CELL,
    MAX_FRICTION,
    MAX_ROBOT_RADIUS,
    MAX_WALLS,
    PLANNER_LIMITS,
    body_too_large,
    plan_options,
)
from schemas.request import PlanRequest
from service.cli import main
from service.settings import Settings

ROOT = Path(__file__).resolve().parents[1]


def _service_conftest() -> Any:
    # tests/service/conftest.py is not importable by a package name from here.
    spec = importlib.util.spec_from_file_location(
        "service_tests_conftest", ROOT / "tests" / "service" / "conftest.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


Server = _service_conftest().Server


def _changed(**fields: Any) -> dict[str, Any]:
    document = copy.deepcopy(STRAIGHT)
    document.update(fields)
    return document


def _shifted(dx: float) -> dict[str, Any]:
    """STRAIGHT moved dx along x: the same tunnel, far from the origin."""
    walls = [
        {"start": [w["start"][0] + dx, w["start"][1]], "end": [w["end"][0] + dx, w["end"][1]]}
        for w in STRAIGHT_WALLS
    ]
    return _changed(tunnel={"walls": walls})


def _far_wall() -> dict[str, Any]:
    document = copy.deepcopy(STRAIGHT)
    document["tunnel"]["walls"][0]["start"][0] = 1e308
    return document


# (name, request document, the field both must name)
OVER_LIMIT = [
    ("cubes_per_cell", _changed(cubes_per_cell=1_000_000), "cubes_per_cell"),
    ("p_just_over", _changed(cubes_per_cell=MAX_CUBES_PER_CELL + 1), "cubes_per_cell"),
    ("coordinate", _far_wall(), "tunnel.walls[0].start[0]"),
    ("robot_radius", _changed(robot_radius=MAX_ROBOT_RADIUS * 10), "robot_radius"),
    ("friction", _changed(friction=MAX_FRICTION * 10), "friction"),
    ("radius_too_small", _changed(robot_radius=1e-4), "robot_radius"),
    ("far_from_origin", _shifted(0.9 * MAX_COORDINATE), "robot_radius"),
]


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    root = tmp_path_factory.mktemp("limits")
    # Plans nothing: every request is refused before it is queued.
    srv = Server(root / "data", root / "server.log", workers=1)
    srv.start(ready=lambda health: True)
    try:
        yield srv
    finally:
        srv.stop()
        srv.client.close()


def _cli(tmp_path: Path, document: dict[str, Any] | str, capsys: Any) -> tuple[int, str]:
    path = tmp_path / "request.json"
    path.write_text(document if isinstance(document, str) else json.dumps(document))
    code = main(["plan", str(path), "--workers", "1", "-o", str(tmp_path / "plan.json")])
    err = capsys.readouterr().err
    return code, err


def _with_far_walls(walls: int) -> dict[str, Any]:
    """STRAIGHT and short walls far from it and from one another (more than the robot's span
    2R apart) up to ``walls`` walls: over the service's limit, and as quick to plan as
    STRAIGHT, since no wall triple of a posture involves them (benchmarks/long_tunnels.py
    plans a real 600-wall tunnel)."""
    far = [{"start": [1000 + 200 * k, 10], "end": [1000 + 200 * k, 0]} for k in range(walls - 2)]
    return _changed(tunnel={"walls": STRAIGHT_WALLS + far})


def _cli_field(err: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("invalid request: "), err
    return lines[0].removeprefix("invalid request: ").split(": ")[0]


@pytest.mark.parametrize("name, document, field", OVER_LIMIT, ids=[c[0] for c in OVER_LIMIT])
def test_cli_and_http_refuse_with_the_same_field(
    server: Server, tmp_path: Path, capsys: Any, name: str, document: dict[str, Any], field: str
) -> None:
    code, err = _cli(tmp_path, document, capsys)
    assert code == 2, err
    assert _cli_field(err) == field
    resp = server.client.post("/v1/jobs", json=document)
    assert resp.status_code == 422, resp.text
    assert [item["field"] for item in resp.json()["detail"]] == [field]


def _straight_exchanges(tmp_path: Path, capsys: Any) -> int:
    assert _cli(tmp_path, STRAIGHT, capsys)[0] == 0
    return int(json.loads((tmp_path / "plan.json").read_text())["exchanges"])


def test_a_tunnel_over_the_services_wall_limit_plans_from_the_cli(
    server: Server, tmp_path: Path, capsys: Any
) -> None:
    document = _with_far_walls(MAX_WALLS + 44)
    resp = server.client.post("/v1/jobs", json=document)
    assert resp.status_code == 422, resp.text
    assert [item["field"] for item in resp.json()["detail"]] == ["tunnel.walls"]
    assert f"at most {MAX_WALLS} walls" in resp.text
    expected = _straight_exchanges(tmp_path, capsys)
    code, err = _cli(tmp_path, document, capsys)
    assert code == 0, err
    plan = json.loads((tmp_path / "plan.json").read_text())
    assert plan["status"] == "found" and plan["exchanges"] == expected


def test_a_body_over_the_services_limit_plans_from_the_cli(
    server: Server, tmp_path: Path, capsys: Any
) -> None:
    text = json.dumps(STRAIGHT) + " " * MAX_BODY_BYTES
    resp = server.client.post(
        "/v1/jobs", content=text.encode(), headers={"Content-Type": "application/json"}
    )
    assert resp.status_code == 413, resp.text
    assert resp.json()["detail"] == body_too_large(MAX_BODY_BYTES)
    code, err = _cli(tmp_path, text, capsys)
    assert code == 0, err
    assert json.loads((tmp_path / "plan.json").read_text())["status"] == "found"


@pytest.mark.parametrize(
    "document",
    [_changed(friction=MAX_FRICTION), _changed(cubes_per_cell=MAX_CUBES_PER_CELL)],
    ids=["friction", "cubes_per_cell"],
)
def test_the_bounds_themselves_are_accepted(server: Server, document: dict[str, Any]) -> None:
    resp = server.client.post("/v1/jobs", json=document)
    assert resp.status_code == 202, resp.text
    cancel = server.client.post(resp.json()["links"]["cancel"])
    assert cancel.status_code in (200, 409), cancel.text


def test_the_cli_plans_with_the_service_budgets(monkeypatch: pytest.MonkeyPatch) -> None:
    """The budgets the planner gets (states, boxes, sub-cubes, time) are the same for a CLI
    plan and a job of a service with the default settings."""
    for name in [k for k in __import__("os").environ if k.startswith("PCG_")]:
        monkeypatch.delenv(name)
    request = PlanRequest.model_validate(STRAIGHT)
    service = Settings().limits
    assert plan_options(request, PLANNER_LIMITS, 1) == plan_options(request, service, 1)
    assert plan_options(request, DEFAULT_LIMITS, 1) == plan_options(request, service, 1)
    assert service.max_body_bytes == DEFAULT_LIMITS.max_body_bytes == MAX_BODY_BYTES
    assert service.max_walls == DEFAULT_LIMITS.max_walls == MAX_WALLS
    assert PLANNER_LIMITS.max_walls is None and PLANNER_LIMITS.max_body_bytes is None
    assert service.max_cubes_per_cell == PLANNER_LIMITS.max_cubes_per_cell


def test_pcg_plan_with_a_million_cubes_per_cell_exits_at_once(tmp_path: Path) -> None:
    """Issue 12.5: it ran until killed; now it is refused before any planning."""
    path = tmp_path / "huge_p.json"
    path.write_text(json.dumps(_changed(cubes_per_cell=1_000_000)))
    done = subprocess.run(
        [sys.executable, "-m", "service.cli", "plan", str(path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr.startswith("invalid request: cubes_per_cell: at most 64 cubes per cell")
    assert done.stdout == ""


def test_a_budget_the_plan_exceeds_is_named_with_the_flag_that_raises_it(
    tmp_path: Path, capsys: Any
) -> None:
    """ProblemTooLarge names its budget (a PlanOptions field) and ``--budget NAME=N``; the flag
    raises the budget back: the same request is then planned (its p finds no gait: exit 4)."""
    path = tmp_path / "full.json"
    path.write_text(json.dumps(_changed(arrangement="full", cubes_per_cell=3)))
    argv = ["plan", str(path), "--workers", "1", "-o", str(tmp_path / "plan.json")]
    assert main([*argv, "--budget", "max_subcubes=10"]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("planner failed: problem too large: "), err
    assert "over the limit of 10 (max_subcubes)" in err[0]
    assert err[0].endswith("or raise the budget with --budget max_subcubes=N"), err
    assert main([*argv, "--budget", "max_subcubes=1000000"]) == 4
    plan = json.loads((tmp_path / "plan.json").read_text())
    assert plan["status"] == "undecided" and plan["stats"]["subcubes"] > 10


@pytest.mark.parametrize(
    "flag, message",
    [
        ("nope=3", "budget: expected NAME=N with NAME one of max_subcubes, "),
        ("max_states=0", "budget: --budget max_states must be a positive integer, got '0'"),
        ("max_states=many", "budget: --budget max_states must be a positive integer"),
    ],
)
def test_a_bad_budget_flag_exits_2_naming_it(capsys: Any, flag: str, message: str) -> None:
    assert main(["plan", "--example", "straight", "--budget", flag]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(message), err


def test_check_names_the_budget_flag_in_its_error_line(tmp_path: Path, capsys: Any) -> None:
    path = tmp_path / "full.json"
    path.write_text(json.dumps(_changed(arrangement="full", cubes_per_cell=3)))
    assert main(["check", str(path), "--workers", "1", "--budget", "max_subcubes=10"]) == 1
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 1 and out[0].startswith(f"ERROR {path}: planner failed: problem too large")
    assert out[0].endswith("or raise the budget with --budget max_subcubes=N"), out
