"""Tests of the test oracles themselves (plan_checker, reference_planner), on hand-checked cases.

Straight tunnel: wall 1 runs (-40, 300) -> (-40, 0), so s in [0, 300] is the point (-40, 300 - s)
with inward normal +x; wall 2 runs (40, 0) -> (40, 300), s in [300, 600] is (40, s - 300) with
inward normal -x. For a limb on each wall, both friction conditions read |dy| < mu * 80 = 40.
"""

from __future__ import annotations

import collections
import copy
import math

import numpy as np
import pytest
from plan_checker import (
    assert_valid_plan,
    check_plan,
    enclosing_radius,
    is_gait_feasible,
    is_reachable,
    pair_in_equilibrium,
    points_of,
    posture_pairs,
)
from reference_planner import path_to_plan, reference_exchanges, reference_search

MU, R = 0.5, 60.0
STRAIGHT_WALLS = [{"start": [-40, 300], "end": [-40, 0]}, {"start": [40, 0], "end": [40, 300]}]
WIDE_WALLS = [{"start": [-50, 300], "end": [-50, 0]}, {"start": [50, 0], "end": [50, 300]}]


def request(walls, start, target) -> dict:
    return {
        "tunnel": {"walls": walls},
        "friction": MU,
        "robot_radius": R,
        "start": start,
        "target": target,
    }


STRAIGHT = request(STRAIGHT_WALLS, [280, 310, 330], [30, 560, 580])


def step(footholds, points, walls, moved, segments) -> dict:
    return {
        "footholds": footholds,
        "points": points,
        "walls": walls,
        "moved_limb": moved,
        "segments": segments,
    }


# Hand-checked 3-exchange gait, start (-40,20 | 40,10 40,30) -> target (-40,20 | 40,30 40,50).
# Step 1 lifts limb 2 (braced by 1-3: dy 10), places it anywhere in y 35..45; step 2 lifts limb 3
# (braced by 1-2: dy 15..25) to its target y 50; step 3 lifts limb 2 (1-3: dy 30) to target y 30.
# Worst reach: (-40,20), (40,35), (40,50) is obtuse, radius 85.4 / 2 < 60.
THREE_STEP_REQUEST = request(STRAIGHT_WALLS, [280, 310, 330], [280, 330, 350])
THREE_STEP_PLAN = {
    "status": "found",
    "exchanges": 3,
    "steps": [
        step(
            [280, 310, 330],
            [[-40, 20], [40, 10], [40, 30]],
            [1, 2, 2],
            None,
            [[280, 280], [310, 310], [330, 330]],
        ),
        step(
            [280, 340, 330],
            [[-40, 20], [40, 40], [40, 30]],
            [1, 2, 2],
            2,
            [[280, 280], [335, 345], [330, 330]],
        ),
        step(
            [280, 340, 350],
            [[-40, 20], [40, 40], [40, 50]],
            [1, 2, 2],
            3,
            [[280, 280], [335, 345], [350, 350]],
        ),
        step(
            [280, 330, 350],
            [[-40, 20], [40, 30], [40, 50]],
            [1, 2, 2],
            2,
            [[280, 280], [330, 330], [350, 350]],
        ),
    ],
}


def has(violations, *words) -> bool:
    return any(all(w in v for w in words) for v in violations)


# ------------------------------------------------------------------------------------ geometry


def test_points_follow_the_walls():
    pts = points_of(STRAIGHT, [280, 310, 330])
    np.testing.assert_allclose(pts, [[-40, 20], [40, 10], [40, 30]])
    # s = 300 is shared: the later wall by convention, wall 1 when the step says so.
    np.testing.assert_allclose(points_of(STRAIGHT, 300), [40, 0])
    np.testing.assert_allclose(points_of(STRAIGHT, 300, walls=1), [-40, 0])
    np.testing.assert_allclose(points_of(STRAIGHT, 600), [40, 300])


def test_pair_on_parallel_walls_in_equilibrium():
    # (-40, 20) and (40, 10): d = (80, -10), |d.t| = 10 < 0.5 * 80 on both walls.
    assert pair_in_equilibrium(STRAIGHT, 280, 310)
    assert pair_in_equilibrium(STRAIGHT, 310, 280)


def test_pair_just_outside_the_friction_cone():
    # Limb on wall 1 at y = 20; partner at y = 20 + dy on wall 2 (s = 320 + dy).
    assert pair_in_equilibrium(STRAIGHT, 280, 320 + 39.999)
    assert not pair_in_equilibrium(STRAIGHT, 280, 320 + 40.001)
    assert not pair_in_equilibrium(STRAIGHT, 280, 320 + 40.0)  # strict: the cone's edge fails
    assert not pair_in_equilibrium(STRAIGHT, 280, 320 - 40.001)
    got = pair_in_equilibrium(STRAIGHT, np.full(3, 280.0), [330.0, 359.999, 360.001])
    assert got.tolist() == [True, True, False]


def test_two_limbs_on_one_wall_never_in_equilibrium():
    sticky = dict(STRAIGHT, friction=100.0)
    assert not pair_in_equilibrium(sticky, 310, 330)
    assert not pair_in_equilibrium(sticky, 10, 200)
    assert posture_pairs(STRAIGHT, [280, 310, 330]).tolist() == [True, True, False]


def test_enclosing_radius_exact_cases():
    side = 10.0
    pts = np.array(
        [
            [[0, 0], [side, 0], [side / 2, side * math.sqrt(3) / 2]],  # equilateral: a / sqrt 3
            [[0, 0], [6, 0], [0, 8]],  # right: half the hypotenuse
            [[0, 0], [10, 0], [5, 1]],  # obtuse: half the longest side
            [[0, 0], [3, 0], [7, 0]],  # collinear
            [[1, 1], [1, 1], [1, 1]],  # coincident
            [[-40, 20], [40, 10], [40, 30]],  # acute isosceles: a^2 / (2h) = 6500 / 160
        ]
    )
    want = [side / math.sqrt(3), 5.0, 5.0, 3.5, 0.0, 6500 / 160]
    np.testing.assert_allclose(enclosing_radius(pts), want, rtol=1e-12, atol=1e-12)
    assert enclosing_radius(pts.reshape(2, 3, 3, 2)).shape == (2, 3)


@pytest.mark.parametrize("radius, reachable", [(60.001, False), (59.999, True)])
def test_triple_just_beyond_reach(radius, reachable):
    # Wide tunnel (x = +-50): limb 1 at (-50, 100), limbs 2, 3 at (50, 100 -+ dy). Acute isosceles
    # with height 100: radius (100^2 + dy^2) / 200; |dy| < 50 keeps pairs (1,2), (1,3) braced.
    dy = math.sqrt(200 * radius - 100**2)
    req = request(WIDE_WALLS, [200, 400 - dy, 400 + dy], [200, 400 - dy, 400 + dy])
    footholds = req["start"]
    np.testing.assert_allclose(enclosing_radius(points_of(req, footholds)), radius, rtol=1e-12)
    assert posture_pairs(req, footholds).tolist() == [True, True, False]
    assert bool(is_reachable(req, footholds)) is reachable
    assert bool(is_gait_feasible(req, footholds)) is reachable


# ------------------------------------------------------------------------------------- checker


def test_checker_accepts_hand_built_plans():
    assert check_plan(THREE_STEP_REQUEST, THREE_STEP_PLAN) == []
    assert_valid_plan(THREE_STEP_REQUEST, THREE_STEP_PLAN, min_segment=10.0)
    one = {
        "status": "found",
        "exchanges": 1,
        "steps": [
            THREE_STEP_PLAN["steps"][0],
            step(
                [280, 310, 340],
                [[-40, 20], [40, 10], [40, 40]],
                [1, 2, 2],
                3,
                [[280, 280], [310, 310], [340, 340]],
            ),
        ],
    }
    assert check_plan(request(STRAIGHT_WALLS, [280, 310, 330], [280, 310, 340]), one) == []


def test_checker_min_segment():
    assert has(
        check_plan(THREE_STEP_REQUEST, THREE_STEP_PLAN, min_segment=10.5), "limb 2", "min_segment"
    )


def mutated(edit):
    plan = copy.deepcopy(THREE_STEP_PLAN)
    edit(plan["steps"])
    return plan


def test_checker_rejects_two_limbs_moved_in_one_step():
    def edit(steps):
        steps[1]["footholds"][2] = 332
        steps[1]["points"][2] = [40, 32]
        steps[1]["segments"][2] = [332, 332]

    assert has(check_plan(THREE_STEP_REQUEST, mutated(edit)), "step 1", "exactly one foothold")


def test_checker_rejects_wrong_moved_limb():
    def edit(steps):
        steps[1]["moved_limb"] = 3

    assert has(check_plan(THREE_STEP_REQUEST, mutated(edit)), "step 1", "moved_limb is 3")


def test_checker_rejects_step_out_of_reach():
    # Wide tunnel: (-50,100 | 50,55 50,110) has radius 55.1; moving limb 3 to (50,145) keeps both
    # pairs braced (dy 45 < 50) but the radius becomes (100^2 + 45^2) / 200 = 60.125 > 60.
    req = request(WIDE_WALLS, [200, 355, 410], [200, 355, 445])
    plan = {
        "status": "found",
        "exchanges": 1,
        "steps": [
            step(
                [200, 355, 410],
                [[-50, 100], [50, 55], [50, 110]],
                [1, 2, 2],
                None,
                [[200, 200], [355, 355], [410, 410]],
            ),
            step(
                [200, 355, 445],
                [[-50, 100], [50, 55], [50, 145]],
                [1, 2, 2],
                3,
                [[200, 200], [355, 355], [445, 445]],
            ),
        ],
    }
    v = check_plan(req, plan)
    assert has(v, "step 1", "out of reach")
    assert not has(v, "step 0")


def test_checker_rejects_infeasible_box_corner():
    # Limb 2 tolerance y 35..65: at y = 65 the pair (1,2) has dy = 45 > 40, yet it must brace
    # limb 3's lift after step 1.
    def edit(steps):
        steps[1]["segments"][1] = [335, 365]
        steps[2]["segments"][1] = [335, 365]

    v = check_plan(THREE_STEP_REQUEST, mutated(edit))
    assert has(v, "step 1", "box corner", "365", "pair (1,2)")
    assert not has(v, "step 1", "box corner [280.0, 335.0")


def test_checker_rejects_unbraced_lift():
    # Lifting limb 1 leaves limbs 2 and 3 on the same wall: never braced.
    req = request(STRAIGHT_WALLS, [280, 310, 330], [270, 310, 330])
    plan = {
        "status": "found",
        "exchanges": 1,
        "steps": [
            THREE_STEP_PLAN["steps"][0],
            step(
                [270, 310, 330],
                [[-40, 30], [40, 10], [40, 30]],
                [1, 2, 2],
                1,
                [[270, 270], [310, 310], [330, 330]],
            ),
        ],
    }
    assert has(check_plan(req, plan), "lifting limb 1", "unbraced")


def test_checker_rejects_wrong_start_and_bad_fields():
    req = dict(THREE_STEP_REQUEST, start=[280, 310, 331])
    assert has(check_plan(req, THREE_STEP_PLAN), "request start")
    plan = copy.deepcopy(THREE_STEP_PLAN)
    plan["exchanges"] = 4
    plan["steps"][2]["points"][2] = [40, 51]
    v = check_plan(THREE_STEP_REQUEST, plan)
    assert has(v, "exchanges") and has(v, "step 2", "points")
    with pytest.raises(AssertionError, match="violation"):
        assert_valid_plan(THREE_STEP_REQUEST, plan)


def test_checker_no_path():
    proof = {"kind": "disconnected", "resolution": 15.0, "boxes": 10, "reached_walls": [1]}
    no_path = {"status": "no_path", "steps": [], "diagnosis": {"x": 1}, "proof": proof}
    assert check_plan(STRAIGHT, no_path) == []
    # A "no" without a proof is a violation; "undecided" must say why.
    assert has(check_plan(STRAIGHT, {**no_path, "proof": None}), "proof")
    undecided = {"status": "undecided", "steps": [], "diagnosis": {"x": 1}}
    assert has(check_plan(STRAIGHT, undecided), "undecided")
    reason = {"reason": "time_budget", "lower_bound": 3, "message": "m"}
    assert check_plan(STRAIGHT, {**undecided, "undecided": reason}) == []
    assert has(
        check_plan(
            STRAIGHT, {"status": "no_path", "steps": THREE_STEP_PLAN["steps"], "diagnosis": {}}
        ),
        "empty",
    )
    assert has(check_plan(STRAIGHT, {"status": "no_path", "steps": []}), "diagnosis")


# --------------------------------------------------------------------------- reference planner


def naive_exchanges(req, grids):
    """Plain BFS over the full grid (every posture), straight from the definitions."""
    mesh = np.stack(np.meshgrid(*grids, indexing="ij"), -1)
    feasible, pairs = is_gait_feasible(req, mesh), posture_pairs(req, mesh)
    index = [{v: i for i, v in enumerate(g)} for g in grids]
    s = tuple(index[a][v] for a, v in enumerate(req["start"]))
    t = tuple(index[a][v] for a, v in enumerate(req["target"]))
    t_ok = bool(is_reachable(req, req["target"]))
    dist, queue = {s: 0}, collections.deque([s])
    while queue:
        x = queue.popleft()
        if x == t:
            return dist[x]
        for a, pair in ((0, 2), (1, 1), (2, 0)):
            if pairs[x][pair]:
                for v in range(len(grids[a])):
                    y = x[:a] + (v,) + x[a + 1 :]
                    if y not in dist and (feasible[y] or (y == t and t_ok)):
                        dist[y] = dist[x] + 1
                        queue.append(y)
    return None


def test_reference_hand_checked_counts():
    assert reference_exchanges(dict(STRAIGHT, target=STRAIGHT["start"]), 4.0) == 0
    assert reference_exchanges(request(STRAIGHT_WALLS, [280, 310, 330], [280, 310, 340]), 5) == 1
    # Two coordinates differ, and moving limb 3 then limb 2 works (see THREE_STEP_PLAN).
    assert reference_exchanges(THREE_STEP_REQUEST, 5.0) == 2


def test_reference_straight_example_is_finite_and_checks():
    result = reference_search(STRAIGHT, 4.0)
    assert result.exchanges is not None and result.exchanges >= 3  # every limb must move
    assert result.path.shape == (result.exchanges + 1, 3)
    assert_valid_plan(STRAIGHT, path_to_plan(STRAIGHT, result.path, result.walls))


def test_reference_matches_naive_bfs_on_a_coarse_grid():
    # Same grid as the reference at spacing 12 (walls nudged inward by 1e-6 * length).
    base = np.concatenate(
        [np.linspace(0 + 3e-4, 300 - 3e-4, 26), np.linspace(300 + 3e-4, 600 - 3e-4, 26)]
    )
    grids = [
        np.unique(np.concatenate([base, [STRAIGHT["start"][a], STRAIGHT["target"][a]]]))
        for a in range(3)
    ]
    assert reference_exchanges(STRAIGHT, 12.0) == naive_exchanges(STRAIGHT, grids)


GAP_WALLS = STRAIGHT_WALLS + [
    {"start": [-40, 800], "end": [-40, 500]},
    {"start": [40, 500], "end": [40, 800]},
]


def test_reference_unreachable_across_a_gap():
    # Sections y in [0, 300] and [500, 800]: any posture spanning both has two footholds 200 > 2R
    # apart. Target (-40,770 | 40,760 40,780) is gait-feasible but cannot be reached.
    across = request(GAP_WALLS, [280, 310, 330], [630, 1160, 1180])
    assert is_gait_feasible(across, across["target"])
    assert reference_exchanges(across, 4.0) is None
    within = request(GAP_WALLS, [280, 310, 330], [30, 560, 580])
    straight = reference_exchanges(STRAIGHT, 4.0)
    assert straight is not None and reference_exchanges(within, 4.0) == straight


def test_reference_unreachable_when_walls_200_apart():
    walls = [{"start": [-100, 300], "end": [-100, 0]}, {"start": [100, 0], "end": [100, 300]}]
    req = request(walls, [280, 310, 330], [30, 560, 580])
    assert not is_reachable(req, req["start"])
    assert reference_exchanges(req, 4.0) is None
