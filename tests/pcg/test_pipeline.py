"""The facade pcg.pipeline.plan: the output's structure, progress and cancellation, trivial
requests, and the no_path diagnosis. Every plan goes through the independent checker."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from support import assert_checked, output_to_result, plan_checked, request_to_input
from tunnels import GAP, STRAIGHT, STRAIGHT_WALLS, R, request, with_mode

from pcg.errors import Cancelled
from pcg.pipeline import plan

MODES = ["auto", 10]  # p = 5 loses the straight example's gait (docs/algorithm.md)


@pytest.mark.parametrize("mode", MODES)
def test_output_structure(mode):
    out, result = plan_checked(with_mode(STRAIGHT, mode))
    assert out.status == "found"
    assert out.exchanges == len(out.steps) - 1 == result["exchanges"]
    for k, step in enumerate(out.steps):
        assert np.shape(step.footholds) == (3,) and np.shape(step.points) == (3, 2)
        assert np.shape(step.segments) == (3, 2)
        assert len(step.walls) == 3 and all(w in (1, 2) for w in step.walls)
        assert (step.moved_limb is None) == (k == 0)
        assert k == 0 or step.moved_limb in (1, 2, 3)
    np.testing.assert_allclose(out.steps[0].footholds, STRAIGHT["start"])
    np.testing.assert_allclose(out.steps[-1].footholds, STRAIGHT["target"])
    stats = out.stats
    assert stats.mode == str(mode)
    assert stats.cells > 0 and stats.convex_sets >= stats.cells and stats.cubes > 0
    assert stats.subcubes > 0 and stats.graph_nodes > 0
    assert stats.seconds["total"] > 0 and all(v >= 0 for v in stats.seconds.values())
    for record in out.sets:
        assert record.A.shape == (8, 3) and record.b.shape == (8,)
        assert record.orientation in (0, 1, 2) and len(record.walls) == 3
    assert out.cubes is not None and len(out.cubes) == stats.cubes


def test_plans_are_deterministic():
    first, _ = plan_checked(STRAIGHT)
    second, _ = plan_checked(STRAIGHT)
    assert first.exchanges == second.exchanges
    for a, b in zip(first.steps, second.steps, strict=True):
        np.testing.assert_array_equal(a.segments, b.segments)
        assert a.walls == b.walls and a.moved_limb == b.moved_limb


def test_a_mapper_runs_the_cell_work_units():
    calls = []

    def mapper(fn, args_list):
        calls.append(len(args_list))
        return list(itertools.starmap(fn, args_list))

    problem = request_to_input(with_mode(STRAIGHT, 5), workers=2)
    mapped = plan(problem, mapper=mapper)
    assert_checked(STRAIGHT, output_to_result(mapped))
    assert calls and calls[0] >= 1
    assert mapped.exchanges == plan_checked(with_mode(STRAIGHT, 5))[0].exchanges


@pytest.mark.parametrize("mode", ["auto", 5])
def test_progress_is_reported_and_can_cancel(mode):
    seen = []
    out = plan(
        request_to_input(with_mode(STRAIGHT, mode)), progress=lambda s, f: seen.append((s, f))
    )
    assert_checked(STRAIGHT, output_to_result(out))
    assert seen[0][0] == "cells" and seen[-1] == ("done", 1.0)
    assert all(0.0 <= f <= 1.0 for _, f in seen)
    assert {"cells", "search"} <= {s for s, _ in seen}

    def cancel(stage, fraction):
        if stage == "search":
            raise Cancelled("stop")

    with pytest.raises(Cancelled):
        plan(request_to_input(with_mode(STRAIGHT, mode)), progress=cancel)


@pytest.mark.parametrize("mode, arrangement", [("auto", "lazy"), (5, "lazy"), (5, "full")])
def test_start_equal_to_target_needs_no_exchange(mode, arrangement):
    # Contract: steps[0] is the start and the last step the target; exchanges = steps - 1.
    # With start == target the gait is the single start posture (the reference says 0).
    req = with_mode(
        request(STRAIGHT_WALLS, [280, 310, 330], [280, 310, 330]), mode, arrangement=arrangement
    )
    out, _ = plan_checked(req)
    assert out.status == "found"
    assert out.exchanges == 0 and len(out.steps) == 1


def test_a_one_limb_move_is_one_exchange():
    req = request(STRAIGHT_WALLS, [280, 310, 330], [280, 310, 340])
    out, result = plan_checked(req, min_segment=0.0)
    assert out.exchanges == 1 and result["steps"][1]["moved_limb"] == 3


# ------------------------------------------------------------------------- no_path diagnosis


@pytest.mark.parametrize("mode", ["auto", 5])
def test_no_path_across_a_gap_names_the_never_reached_walls(mode):
    out, result = plan_checked(with_mode(GAP, mode))
    assert out.status == "no_path" and out.steps == [] and out.exchanges is None
    assert result["steps"] == [] and result["proof"]["kind"] == "disconnected"
    assert result["proof"]["reached_walls"] == [1, 2]
    d = out.diagnosis
    assert d.reached_walls == [1, 2]
    assert d.never_reached_walls == [3, 4]
    assert d.target_walls_not_reached == [3, 4]
    assert "never walls [3, 4]" in d.message
    assert d.closest_distance > 0 and len(d.closest_posture) == 3


def test_no_path_in_auto_mode_is_final():
    out, _ = plan_checked(GAP)
    assert out.diagnosis.finer_may_help is False


def test_literal_without_a_gait_is_undecided_and_suggests_the_automatic_mode():
    # p = 5 loses connectivity on the straight example although a gait exists (docs/algorithm.md):
    # the outer cover connects start and target, so this is no proof of "no path".
    out, _ = plan_checked(with_mode(STRAIGHT, 5))
    assert out.status == "undecided" and out.proof is None
    assert out.undecided.reason == "cubes" and "auto" in out.undecided.message
    assert out.undecided.lower_bound is not None and out.undecided.lower_bound <= 10
    d = out.diagnosis
    assert d.finer_may_help is True
    assert "auto" in d.message
    assert set(d.reached_walls) | set(d.never_reached_walls) == {1, 2}


def test_auto_mode_keeps_the_requested_tolerance():
    out, result = plan_checked(STRAIGHT, min_segment=0.01 * R)
    assert out.stats.detail["tolerance_met"] is True
    assert out.stats.detail["narrowest_segment"] >= 0.01 * R * (1 - 1e-6)
    wider = with_mode(STRAIGHT, "auto", min_segment_fraction=0.05)
    plan_checked(wider, min_segment=0.05 * R)


def test_without_a_mapper_everything_runs_in_this_process():
    # pcg starts no processes: forking is the caller's choice (service.local_fanout).
    out = plan(request_to_input(with_mode(STRAIGHT, 5), workers=2))
    assert out.stats.detail["workers"] == 1 and out.stats.detail["work_units"] == 1
