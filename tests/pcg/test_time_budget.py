"""The automatic mode keeps ``time_budget``: a grid level (or a finer-tolerance retry) likely to
run past it is not started, so a plan out of time ends "undecided" with reason "time_budget",
or with the gait found so far, instead of running on until the job is killed.

The paper example with a footpad tolerance of 0.3 R needs the whole refinement: without a
budget it enumerates four grid levels in a finer-tolerance retry (about 3 s here); its first
level alone takes a few hundredths of a second.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from support import assert_checked, planning_before_auto, request_to_input, run
from tunnels import GAP, example

from pcg import auto
from pcg.gridclock import GridClock
from service.cli import main

# A level checks the budget as it goes (and is abandoned past it); what may run past it is a
# chunk of a level's work and the certification's cheapest level: far less than this.
SLACK_SECONDS = 1.0

NEEDS_REFINEMENT = {**example("paper"), "cubes_per_cell": "auto", "min_segment_fraction": 0.3}


@pytest.mark.parametrize("budget", [0.05, 0.5])
def test_a_plan_out_of_time_stops_refining_and_says_so(budget: float) -> None:
    output, result = run(NEEDS_REFINEMENT, time_budget=budget)
    assert output.stats.seconds["total"] <= budget + SLACK_SECONDS
    assert output.stats.detail["grid_stopped"] == "time_budget"
    if result["status"] == "found":  # the coarse gait found before the time ran out
        assert_checked(NEEDS_REFINEMENT, result)
        assert result["certificate"] is not None
    else:
        assert result["status"] == "undecided"
        assert result["undecided"]["reason"] == "time_budget"
        assert "time budget of" in result["undecided"]["message"]


def test_a_budget_spent_before_the_grid_still_gives_the_covers_proof() -> None:
    output, result = run(GAP, time_budget=0.0)
    assert output.stats.detail["grid_stopped"] == "time_budget"
    assert output.stats.detail["grid_levels"] == []  # no level started
    assert result["status"] == "no_path"
    assert result["proof"]["kind"] == "disconnected"


def test_a_generous_budget_changes_nothing() -> None:
    output, result = run(NEEDS_REFINEMENT, time_budget=600.0)
    reference_output, reference = run(NEEDS_REFINEMENT)
    assert reference["status"] == "found"
    assert output.stats.detail["grid_stopped"] is None
    assert reference_output.stats.detail["grid_stopped"] is None
    assert output.stats.detail["grid_levels"] == reference_output.stats.detail["grid_levels"]
    assert result["steps"] == reference["steps"]
    assert result["certificate"] == reference["certificate"]


def test_pcg_plan_takes_a_time_budget(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    request, plan = tmp_path / "request.json", tmp_path / "plan.json"
    request.write_text(json.dumps(NEEDS_REFINEMENT), encoding="utf-8")
    args = ["plan", str(request), "--workers", "1", "-q", "-o", str(plan)]
    code = main([*args, "--time-budget", "0.05"])
    result = json.loads(plan.read_text(encoding="utf-8"))
    assert result["stats"]["detail"]["grid_stopped"] == "time_budget"
    if result["status"] == "undecided":
        assert code == 4
        assert "undecided (time budget)" in capsys.readouterr().err
    else:
        assert (code, result["status"]) == (0, "found")
    for bad in ("abc", "0", "-1", "inf"):
        assert main([*args, "--time-budget", bad]) == 2
        err = capsys.readouterr().err
        assert err.startswith("time_budget: --time-budget ") and err.count("\n") == 1


def test_a_level_running_when_the_time_runs_out_is_abandoned() -> None:
    """The automatic mode on winding60 (its first grid level takes about half a second) with a
    deadline 0.1 s after it starts: the level checks the clock as it goes and is abandoned,
    listed as such, instead of being finished."""
    problem, planning = planning_before_auto(
        request_to_input({**example("winding60"), "cubes_per_cell": "auto"})
    )
    started = time.perf_counter()
    clock = GridClock(started + 0.1)
    found = auto.plan_auto(planning, problem, clock=clock)
    assert time.perf_counter() - started <= 0.1 + SLACK_SECONDS / 2
    assert found.path is None and clock.stopped
    assert planning.stats.detail["grid_levels"][-1]["stopped"] == "time_budget"
