"""The README's main command, ``./run-example``, exactly as a user runs it: it must plan through
the service, write its four files and exit 0 (its server's exit on SIGTERM must not leak into
the script's status)."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pytest
from plan_checker import assert_valid_plan

from schemas.examples import load_example

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.timeout(300)


def test_run_example_plans_through_the_service_and_exits_0():
    run = subprocess.run(
        ["./run-example", "straight"], cwd=ROOT, capture_output=True, text=True, timeout=240
    )
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert "wrote out/straight.plan.json" in run.stdout
    out = ROOT / "out"
    plan = json.loads((out / "straight.plan.json").read_text(encoding="utf-8"))
    assert plan["status"] == "found"
    assert_valid_plan(load_example("straight"), plan)
    for name in ("straight.svg", "straight.html", "straight.mcap"):
        assert (out / name).stat().st_size > 0
    # The saved page works as saved: it embeds its picture and loads nothing.
    page = (out / "straight.html").read_text()
    assert "<svg" in page and not re.findall(r'\s(?:src|href)="(?!#)[^"]+"', page)
