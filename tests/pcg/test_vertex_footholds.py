"""Footholds exactly on a vertex shared by two walls (docs/contract.md, "Footholds on a vertex").

A foothold is an s on a wall: at a vertex the same s on the other wall is another foothold,
braced by the other wall's friction cone. The start's and target's feet are on the walls named
in ``start_walls`` / ``target_walls``, by default the later of the two walls; a foot keeps its
wall while it stays, and the target's feet are reached on the target's walls. The independent
checker judges every plan by that rule, and the certificates must hold against every gait of
the same model: random corridors (tests/tunnels.py ``vertex_corridor``) with a start foot and
two target feet exactly on joined vertices, concave and convex, planned with every foot on
its default wall and again with the vertex feet on the other wall.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from plan_checker import check_plan
from reference_planner import path_to_plan, reference_search
from support import request_to_input
from test_certify import RANDOM_SPACING, assert_sound, plan_and_check, plans_of
from tunnels import (
    STRAIGHT,
    joined_vertices,
    vertex_corridor,
    vertex_walls,
    without_vertex_info,
)

from pcg.errors import InfeasiblePosture, InvalidRequest
from pcg.validate import validate

SEEDS = (3, 6, 7)
"""Corridors of 6 and 4 walls; seed 6's start and target share a foot on a vertex."""
MODES = (("auto", ()), (5, ()))


def vertex_request(seed: int, on_earlier: bool) -> dict:
    full = vertex_corridor(seed)
    assert full is not None, f"seed {seed} has vertex postures"
    return without_vertex_info(full, **vertex_walls(full, on_earlier))


def test_the_corridors_put_feet_on_concave_and_convex_vertices():
    kinds: dict[str, set[bool]] = {"start": set(), "target": set()}
    for seed in SEEDS:
        req = vertex_corridor(seed)
        concave = {i + 1: c for i, _, c in joined_vertices(req["tunnel"]["walls"])}
        offsets = np.concatenate(
            [
                [0.0],
                np.cumsum(
                    [np.hypot(*np.subtract(w["end"], w["start"])) for w in req["tunnel"]["walls"]]
                ),
            ]
        )
        for name, feet in req["_vertex_limbs"].items():
            for limb, before, after in feet:
                assert req[name][limb] == offsets[before], "exactly on the vertex"
                assert after == before + 1
                kinds[name].add(concave[before])
    assert kinds == {"start": {True, False}, "target": {True, False}}


@pytest.mark.parametrize("on_earlier", [False, True], ids=["later_wall", "earlier_wall"])
@pytest.mark.parametrize("seed", SEEDS)
def test_plans_with_feet_on_vertices_pass_the_checker_and_bounds_hold(seed, on_earlier):
    req = vertex_request(seed, on_earlier)
    # Every mode's plan and the reference's gait pass the checker; no bound exceeds any.
    best = assert_sound(req, RANDOM_SPACING, MODES, f"seed {seed}")
    assert best is not None, "the reference finds a gait"
    for label, out in plans_of(req, MODES):
        if out.status == "found":
            assert out.steps[0].walls == tuple(req["start_walls"]), label
            assert out.steps[-1].walls == tuple(req["target_walls"]), label


@pytest.mark.parametrize("on_earlier", [False, True], ids=["later_wall", "earlier_wall"])
def test_the_full_arrangement_counts_what_the_implicit_search_counts(on_earlier):
    # The small bend (4 walls) with p = 1 is the full arrangement's size: its S and T joins
    # take the feet on their walls, as the implicit search does, and count the same.
    full = vertex_corridor(2, small_bend=True)
    req = without_vertex_info(full, **vertex_walls(full, on_earlier))
    modes = (("auto", ()), (1, ()), (1, (("arrangement", "full"),)))
    assert assert_sound(req, RANDOM_SPACING, modes) is not None
    counts = {label: out.exchanges for label, out in plans_of(req, modes)}
    assert counts["1"] == counts["1/full"] is not None, counts


@pytest.mark.parametrize(
    ("seed", "small_bend", "modes"),
    [
        (6, False, (("auto", ()), (5, ()))),
        (2, True, (("auto", ()), (5, ()), (1, (("arrangement", "full"),)))),
    ],
)
def test_moving_a_vertex_foot_to_its_other_wall_is_an_exchange(seed, small_bend, modes):
    # The target is the start with its vertex foot on the other wall: the same s, so not
    # "already there"; lifting that foot and placing it back on the other wall is one exchange.
    full = vertex_corridor(seed, small_bend=small_bend)
    req = without_vertex_info(
        full,
        target=list(full["start"]),
        start_walls=vertex_walls(full, False)["start_walls"],
        target_walls=vertex_walls(full, True)["start_walls"],
    )
    assert req["start_walls"] != req["target_walls"]
    assert assert_sound(req, RANDOM_SPACING, modes) == 1
    for label, out in plans_of(req, modes):
        assert out.status == "found" and out.exchanges == 1, label
        assert out.certificate.lower_bound == 1 and out.certificate.optimal, label


def scaled(req: dict, factor: float) -> dict:
    """``req`` with every length times ``factor`` (its vertex s then meet the scaled walls'
    vertices only to within rounding)."""
    walls = [
        {"start": [x * factor for x in w["start"]], "end": [x * factor for x in w["end"]]}
        for w in req["tunnel"]["walls"]
    ]
    return {
        **copy.deepcopy(req),
        "tunnel": {"walls": walls},
        "robot_radius": req["robot_radius"] * factor,
        "start": [s * factor for s in req["start"]],
        "target": [s * factor for s in req["target"]],
    }


@pytest.mark.parametrize("on_earlier", [False, True], ids=["later_wall", "earlier_wall"])
@pytest.mark.parametrize("factor", [1e-3, 1e3])
def test_vertex_feet_on_a_scaled_corridor(factor, on_earlier):
    req = vertex_request(3, on_earlier)
    ref = reference_search(req, RANDOM_SPACING)
    big = scaled(req, factor)
    gait = path_to_plan(big, ref.path * factor, ref.walls)  # the reference's gait, scaled
    assert check_plan(big, gait) == []
    out, result = plan_and_check(big)
    assert out.status == "found" and result["steps"][0]["walls"] == req["start_walls"]
    assert result["steps"][-1]["walls"] == req["target_walls"]
    assert out.certificate.lower_bound <= ref.exchanges


def test_the_default_wall_of_a_vertex_foot_is_the_later_one():
    full = vertex_corridor(3)
    plain = without_vertex_info(full)
    ((limb, _, after),) = full["_vertex_limbs"]["start"]
    _, ends = validate(request_to_input(plain))
    assert ends.start_walls[limb] + 1 == after
    # Within the slack of the vertex (1e-9 of the length scale) is on it: the same wall.
    for nudge in (-1e-12, 1e-12):
        nudged = copy.deepcopy(plain)
        nudged["start"][limb] += nudge * plain["start"][limb]
        _, near = validate(request_to_input(nudged))
        assert near.start_walls[limb] + 1 == after
        # Just before it is moved onto the later wall's start; just after it stays.
        assert near.start[limb] == max(nudged["start"][limb], plain["start"][limb])


def test_the_checker_refuses_a_foot_that_changes_its_wall_in_place():
    req = vertex_request(3, False)
    ref = reference_search(req, RANDOM_SPACING)
    plan = path_to_plan(req, ref.path, ref.walls)
    assert check_plan(req, plan) == []
    feet = vertex_corridor(3)["_vertex_limbs"]
    # A target vertex foot on the other wall in the last step: not the target's wall, and
    # unless it was the limb placed there, a foot that changed its wall without being lifted
    # (what issue 27 saw the planner do).
    for limb, before, _ in feet["target"]:
        wrong = copy.deepcopy(plan)
        wrong["steps"][-1]["walls"][limb] = before
        v = check_plan(req, wrong)
        assert any(f"limb {limb + 1} is on wall {before}, but its target foothold" in x for x in v)
        if wrong["steps"][-1]["moved_limb"] != limb + 1:
            assert any("exactly one foothold must change" in x for x in v), v
    # The start's vertex foot on the other wall at step 0.
    ((limb, before, _),) = feet["start"]
    wrong = copy.deepcopy(plan)
    wrong["steps"][0]["walls"][limb] = before
    v = check_plan(req, wrong)
    assert any(f"limb {limb + 1} is on wall {before}, but its start foothold" in x for x in v)
    if wrong["steps"][1]["moved_limb"] != limb + 1:
        assert any("exactly one foothold must change" in x for x in v), v


# -------------------------------------------------------------------- s at two points


def straight(**change) -> dict:
    return {**copy.deepcopy(STRAIGHT), **change}


def test_an_s_where_two_walls_that_do_not_join_meet_is_refused():
    # s = 300 is the end of wall 1, (-40, 0), and the start of wall 2, (40, 0).
    with pytest.raises(InvalidRequest) as err:
        validate(request_to_input(straight(start=[300, 310, 330])))
    assert err.value.field == "start[0]" and "name the wall in start_walls" in err.value.reason
    with pytest.raises(InvalidRequest) as err:
        validate(request_to_input(straight(target=[30, 300 + 1e-8, 580])))
    assert err.value.field == "target[1]"


def test_start_walls_resolve_an_s_at_two_points():
    _, ends = validate(request_to_input(straight(start=[300, 310, 330], start_walls=[1, 2, 2])))
    assert ends.start_walls.tolist() == [0, 1, 1] and ends.start.tolist() == [300, 310, 330]
    # On wall 2 all three feet are on one wall: not a posture, and said so.
    with pytest.raises(InfeasiblePosture) as err:
        validate(request_to_input(straight(start=[300, 310, 330], start_walls=[2, 2, 2])))
    assert err.value.field == "start"


@pytest.mark.parametrize(
    ("change", "field", "reason"),
    [
        ({"start_walls": [1, 1, 2]}, "start_walls[1]", "wall 1 covers s in [0, 300]"),
        ({"target_walls": [1, 2, 3]}, "target_walls[2]", "the walls are 1..2"),
        ({"target_walls": [2, 2, 2]}, "target_walls[0]", "does not hold target[0] = 30"),
    ],
)
def test_a_named_wall_must_hold_its_s(change, field, reason):
    with pytest.raises(InvalidRequest) as err:
        validate(request_to_input(straight(**change)))
    assert err.value.field == field and reason in err.value.reason
