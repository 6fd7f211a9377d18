"""Every limit of schemas.limits holds in the CLI and the HTTP API alike: each over-limit request
is refused by ``pcg plan`` (exit 2, one line on stderr naming the field) and by a real
``pcg serve`` (4xx naming the same field), and the budgets both hand the planner are the same.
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
    ("walls", _changed(tunnel={"walls": STRAIGHT_WALLS * (MAX_WALLS // 2 + 1)}), "tunnel.walls"),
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
    code = main(["plan", str(path), "--workers", "1"])
    err = capsys.readouterr().err
    return code, err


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


def test_a_body_over_the_limit_is_refused_by_both(
    server: Server, tmp_path: Path, capsys: Any
) -> None:
    text = json.dumps(STRAIGHT) + " " * MAX_BODY_BYTES
    code, err = _cli(tmp_path, text, capsys)
    assert code == 2, err
    assert _cli_field(err) == "request"
    assert body_too_large(MAX_BODY_BYTES) in err
    resp = server.client.post(
        "/v1/jobs", content=text.encode(), headers={"Content-Type": "application/json"}
    )
    assert resp.status_code == 413, resp.text
    assert resp.json()["detail"] == body_too_large(MAX_BODY_BYTES)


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
    assert plan_options(request, DEFAULT_LIMITS, 1) == plan_options(request, service, 1)
    assert service.max_body_bytes == DEFAULT_LIMITS.max_body_bytes
    assert service.max_walls == DEFAULT_LIMITS.max_walls
    assert service.max_cubes_per_cell == DEFAULT_LIMITS.max_cubes_per_cell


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
