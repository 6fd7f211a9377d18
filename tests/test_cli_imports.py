"""What ``pcg`` loads: each command imports only what it needs, so a future top-level import
of a heavy module (scipy, cvxpy, the fork machinery, ...) cannot silently bring back its cost.
Each test runs the command in a fresh interpreter and lists ``sys.modules`` afterwards."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pcg

ROOT = Path(pcg.__file__).resolve().parents[1]
# Loaded by no command below: scipy (0.12 s: Clarabel takes pcg.conic's own CSC matrices) and
# cvxpy (only the literal cubes_per_cell modes), the client and archive writers.
NEVER = {"scipy", "cvxpy", "networkx", "httpx", "rich", "ezdxf", "mcap", "matplotlib", "fastapi"}


def _loaded(args: list[str], cwd: Path) -> tuple[int, set[str]]:
    code = (
        "import sys\n"
        "from service.cli import main\n"
        "try:\n"
        f"    code = main({args!r})\n"
        "except SystemExit as exc:\n"
        "    code = exc.code\n"
        "print(code, ' '.join(sys.modules), file=sys.stderr)\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    code_text, *modules = run.stderr.strip().splitlines()[-1].split()
    return int(code_text or 0), set(modules)


def _tops(modules: set[str]) -> set[str]:
    return {name.split(".")[0] for name in modules}


def test_help_loads_neither_numpy_nor_the_planner(tmp_path: Path) -> None:
    code, modules = _loaded(["--help"], tmp_path)
    assert code == 0
    assert not (NEVER | {"numpy", "pcg", "highspy", "clarabel", "sqlite3"}) & _tops(modules)
    assert not {"concurrent.futures.process", "importlib.metadata", "xml.etree"} & modules


def test_invalid_request_loads_no_solver(tmp_path: Path) -> None:
    request = tmp_path / "bad.json"
    request.write_text(json.dumps({"tunnel": 3}), encoding="utf-8")
    code, modules = _loaded(["plan", str(request)], tmp_path)
    assert code == 2
    # The schema refuses it before numpy loads (60 ms of the process).
    assert not (NEVER | {"highspy", "clarabel", "numpy"}) & _tops(modules)
    assert not {"pcg.pipeline", "service.local_fanout", "concurrent.futures.process"} & modules


def test_planning_loads_no_scipy_and_no_writer_it_was_not_asked_for(tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    code, modules = _loaded(["plan", "--example", "straight", "-q", "-o", str(out)], tmp_path)
    assert code == 0
    assert json.loads(out.read_text(encoding="utf-8"))["status"] == "found"
    assert {"highspy", "clarabel"} <= _tops(modules)  # it did plan
    assert not NEVER & _tops(modules)
    assert not {"service.archive.writer", "service.archive.svg"} & modules
