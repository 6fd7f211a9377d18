"""Closing the gap (pcg/gap.py, pcg/corridor.py): can a claim of optimality lie?

A result with ``certificate.optimal`` true claims that no gait of the model has fewer
exchanges than the one returned. The brute-force reference (tests/reference_planner.py, a
breadth-first search over a grid of the exact feasible set, its gait passed by the checker)
finds real gaits, so wherever a result says optimal its exchanges must not exceed the
reference's fewest: on random corridors and on the examples. Every plan here is passed by
the independent checker, certificate included.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from support import moved_segment_widths
from test_certify import assert_claims_hold, plan_and_check, reference_gait, request_to_input
from test_properties import PROFILE, corridor_requests
from tunnels import example, with_mode

import pcg.pipeline
from pcg.corridor import Corridor
from pcg.gap import GapOutcome
from pcg.grid import enumerate_boxes
from pcg.pipeline import plan

# Coarse reference grids that still find gaits (tests/pcg/test_certify.py's spacings).
EXAMPLE_SPACING = {"straight": 4.0, "bend": 4.0}
RANDOM_SPACING = 5.0


def assert_optimal_claim_holds(
    label: str, req: dict, spacing: float, modes: tuple[str, ...] = ("optimal", "bound")
) -> None:
    """Plan ``req`` with each certify mode: every optimal claim has at most the reference's
    exchanges, and every bound at most any checked gait."""
    reference = reference_gait(req, spacing)
    for certify in modes:
        out, _ = plan_and_check(with_mode(req, "auto", certify=certify))
        context = f"{out.status} {out.exchanges} {out.certificate}, reference {reference}"
        best = min((x for x in (out.exchanges, reference) if x is not None), default=None)
        assert_claims_hold(f"{label} {certify}", out, best, context)
        if out.certificate is not None and out.certificate.optimal and reference is not None:
            assert out.exchanges <= reference, (
                f"{label} {certify}: {context}: 'optimal' but the reference is shorter"
            )


def test_optimal_claims_on_the_examples_never_beat_the_reference():
    for name, spacing in EXAMPLE_SPACING.items():
        assert_optimal_claim_holds(name, example(name), spacing)


@settings(PROFILE, max_examples=3)
@given(corridor_requests())
def test_optimal_claims_on_random_corridors_never_beat_the_reference(req):
    assert_optimal_claim_holds("corridor", req, RANDOM_SPACING, ("optimal",))


def test_the_paper_example_is_proven_optimal_at_17():
    out, _ = plan_and_check(with_mode(example("paper"), "auto", certify="optimal"))
    assert out.status == "found" and out.exchanges == 17
    assert out.certificate is not None and out.certificate.optimal
    assert out.certificate.lower_bound == 17
    assert out.stats.detail["gap"]["stopped"] == "optimal"


def test_the_bend_gives_13_and_the_straight_example_stays_10():
    bend, _ = plan_and_check(with_mode(example("bend"), "auto"))
    assert bend.exchanges == 13 and bend.certificate is not None and bend.certificate.optimal
    straight, _ = plan_and_check(with_mode(example("straight"), "auto"))
    assert straight.exchanges == 10 and straight.certificate is not None
    assert straight.certificate.optimal


def test_a_gait_closer_to_its_bound_says_why_refinement_stopped():
    out, _ = plan_and_check(with_mode(example("paper"), "auto"))
    gap = out.stats.detail["gap"]
    assert gap["stopped"] in {"optimal", "box_budget", "time_budget", "no_new_boxes", "max_rounds"}
    assert out.certificate is not None
    assert out.certificate.optimal == (gap["stopped"] == "optimal")
    for round_ in gap["rounds"]:
        assert round_["corridor_boxes"] > 0 and round_["cell"] > 0


def test_a_corridor_keeps_exactly_the_grid_boxes_inside_its_cover_boxes():
    """The corridor's enumeration (its cells per set, its dense table per wall triple) keeps
    the boxes of the same grid enumerated without it whose cover box is in the corridor:
    no more, and none fewer (a box dropped there could be one a shorter gait needs)."""
    captured = {}

    def spy(run, cover, next_cover_level, budget, clock):
        captured["run"], captured["cover"] = run, cover
        return GapOutcome(run.chosen, cover, "not refined")

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(pcg.pipeline, "close_gap", spy)
        plan(request_to_input(with_mode(example("paper"), "auto"), workers=0))
    run, cover = captured["run"], captured["cover"]
    corridor = Corridor.of(cover.levels[-1], run.chosen.exchanges)
    cell = cover.levels[-1].resolution / 2
    floor = run.chosen.floor
    inner = corridor.inner_grid(cell, run.levels.needs(8 * cell, floor), floor)
    sets = [run.levels.sets[i] for i in run.levels.usable]
    radius = float(run.levels.problem.robot_radius)
    every = enumerate_boxes(run.levels.tunnel, sets, inner.grids, radius, 10**8)
    kept = enumerate_boxes(run.levels.tunnel, sets, inner.grids, radius, 10**8, within=inner)
    assert every is not None and kept is not None
    inside = np.zeros(every.index.shape[0], bool)
    for triple in {tuple(w) for w in every.wall.tolist()}:
        rows = np.flatnonzero((every.wall == np.array(triple)).all(axis=1))
        inside[rows] = inner.boxes(triple, every.index[rows])
    assert 0 < kept.index.shape[0] < every.index.shape[0]
    want = {tuple(r) for r in every.index[inside].tolist()}
    assert {tuple(r) for r in kept.index.tolist()} == want


@pytest.mark.parametrize("fraction", [0.01, 0.013])
def test_the_shorter_gait_says_whether_it_meets_the_tolerance(fraction):
    """The returned gait's tolerance claim holds against its own segments (the result as the
    checker reads it), whether the corridor's gait meets the tolerance (0.01 R on the paper
    example) or no gait of the planner's does (0.013 R: its narrowest set is 0.0129 R wide):
    the shortest gait is returned either way, and the result says which."""
    req = {**with_mode(example("paper"), "auto"), "min_segment_fraction": fraction}
    out, result = plan_and_check(req)
    radius = float(req["robot_radius"])
    detail = out.stats.detail
    narrowest = min(moved_segment_widths(result))
    assert out.exchanges == 17 and out.certificate is not None and out.certificate.optimal
    assert narrowest >= detail["narrowest_segment"] * (1 - 1e-9)
    assert detail["tolerance_met"] == (narrowest >= fraction * radius * (1 - 1e-6))
    assert "shorter_gait_below_tolerance" not in detail["gap"]


def test_the_corridor_rounds_keep_the_boxes_alive_within_max_grid_boxes():
    """A round's boxes and the levels still held (the planner's chosen level, kept for the
    output) stay within max_grid_boxes, the planner's bound on memory: at 1 million, the
    paper example's first round (about 0.8 million boxes beside the planner's 0.4 million)
    is refused, and the plan keeps the planner's gait with a valid bound."""
    limit = 1_000_000
    problem = request_to_input(with_mode(example("paper"), "auto"), workers=0)
    options = dataclasses.replace(problem.options, max_grid_boxes=limit)
    out = plan(dataclasses.replace(problem, options=options))
    levels = out.stats.detail["grid_levels"]
    held = next(lv["boxes"] for lv in levels if lv["exchanges"] == out.exchanges)
    gap = out.stats.detail["gap"]
    assert gap["stopped"] == "box_budget"
    assert gap["rounds"][-1]["boxes"] is None
    for round_ in gap["rounds"]:
        assert round_["boxes"] is None or round_["boxes"] + held <= limit
    assert out.status == "found" and out.certificate is not None
    assert out.certificate.lower_bound <= out.exchanges
