"""pcg.gait: a box path realised as steps with contact-independent segments.

A hand-made path on the straight tunnel, whose steps are worked out below, and paths of the
literal search (pcg.search) on the packaged straight example. Every gait goes through the
independent checker (tests/plan_checker.py).
"""

from __future__ import annotations

import functools

import numpy as np
import plan_checker as oracle
import pytest
from support import assert_checked, sets_and_cubes, steps_to_result, tunnel_of
from tunnels import STRAIGHT, STRAIGHT_WALLS, R, request, with_mode

from pcg.cubes import cubes_as_boxes
from pcg.gait import make_step, realise
from pcg.search import BoxPath, search_boxes

# Straight tunnel (tests/tunnels.py): s on wall 1 is the point (-40, 300 - s), on wall 2
# (40, s - 300); a limb on each wall is braced iff their heights differ by less than 40.
# Limb 1 stays at height 20 on wall 1; limbs 2 and 3 climb wall 2.
HAND = request(STRAIGHT_WALLS, [280, 310, 330], [280, 335, 355])
HAND_WALLS = [(0, 1, 1), (0, 1, 1)]
HAND_PATH = BoxPath(
    # State 0: limb 3 placed in [345, 355]; state 1: limb 2 placed in [330, 340], which cuts
    # limb 3's interval down to [345, 350].
    lower=np.array([[280.0, 310.0, 345.0], [280.0, 330.0, 345.0]]),
    upper=np.array([[280.0, 310.0, 355.0], [280.0, 340.0, 350.0]]),
    point=np.array([[True, True, False], [True, False, False]]),
    box=np.array([0, 1]),
    limb=np.array([2, 1, 2]),  # limb 3 enters state 0, limb 2 state 1, limb 3 enters T
)
HAND_SEGMENTS = [
    [[280, 280], [310, 310], [330, 330]],  # S
    [[280, 280], [310, 310], [345, 350]],  # limb 3's stay: states 0 and 1, so [345, 350]
    [[280, 280], [335, 335], [345, 350]],  # limb 2's last move: exactly its target
    [[280, 280], [335, 335], [355, 355]],  # T
]


def realise_hand():
    start, target = np.array(HAND["start"]), np.array(HAND["target"])
    return realise(HAND_PATH, start, target, HAND_WALLS, (0, 1, 1), (0, 1, 1), tunnel_of(HAND))


def test_hand_made_path_gives_the_worked_out_steps():
    steps = realise_hand()
    assert len(steps) == 4
    np.testing.assert_allclose([s.segments for s in steps], HAND_SEGMENTS)
    assert [s.moved_limb for s in steps] == [None, 3, 2, 3]
    assert all(s.walls == (1, 2, 2) for s in steps)
    np.testing.assert_allclose(
        [s.footholds for s in steps],
        [[280, 310, 330], [280, 310, 347.5], [280, 335, 347.5], [280, 335, 355]],
    )
    assert_checked(HAND, steps_to_result(steps))


def test_step_points_are_the_footholds_on_their_walls():
    steps = realise_hand()
    for step in steps:
        expected = oracle.points_of(HAND, step.footholds, np.array(step.walls))
        np.testing.assert_allclose(step.points, expected, atol=1e-9)
    # Height on wall 2 is s - 300; on wall 1 it is 300 - s.
    np.testing.assert_allclose(steps[1].points, [[-40, 20], [40, 10], [40, 47.5]])


def test_make_step_places_footholds_at_segment_midpoints_on_the_given_walls():
    # s = 300 is the end of wall 1 and the start of wall 2: the walls decide the points.
    tunnel = tunnel_of(HAND)
    segments = np.array([[290.0, 300.0], [300.0, 300.0], [300.0, 320.0]])
    step = make_step(tunnel, segments, (0, 0, 1), moved=1)
    np.testing.assert_allclose(step.footholds, [295, 300, 310])
    np.testing.assert_allclose(step.points, [[-40, 5], [-40, 0], [40, 10]], atol=1e-9)
    assert step.walls == (1, 1, 2) and step.moved_limb == 2
    segments[0, 0] = 0.0  # the step keeps its own copy
    assert step.segments[0, 0] == 290.0


@functools.cache
def literal_path(p: int, start: tuple, target: tuple):
    """The literal search's path over the straight example's p cubes (None when none)."""
    req = request(STRAIGHT_WALLS, start, target, p)
    tunnel, sets, cubes = sets_and_cubes(req, p)
    boxes, _ = cubes_as_boxes(sets, cubes)
    start, target = np.array(start, float), np.array(target, float)
    start_walls, target_walls = oracle.wall_of(req, start) - 1, oracle.wall_of(req, target) - 1
    lift_start = oracle.posture_pairs(req, start, start_walls + 1)[list(oracle.PAIR_EXCLUDING)]
    lift_target = oracle.posture_pairs(req, target, target_walls + 1)[list(oracle.PAIR_EXCLUDING)]
    found = search_boxes(
        boxes,
        start,
        target,
        lift_start,
        lift_target,
        1e-9 * R,
        boxes.walls,
        start_walls,
        target_walls,
    )
    return req, tunnel, boxes, found.path, start_walls, target_walls


LITERAL_CASES = [
    (10, tuple(STRAIGHT["start"]), tuple(STRAIGHT["target"])),
    (5, (280.0, 310.0, 330.0), (270.0, 310.0, 330.0)),
    (5, (280.0, 310.0, 330.0), (280.0, 330.0, 350.0)),
]


@pytest.mark.parametrize("p, start, target", LITERAL_CASES)
def test_steps_of_a_searched_path(p, start, target):
    req, tunnel, boxes, path, start_walls, target_walls = literal_path(p, start, target)
    assert path is not None
    k = path.lower.shape[0]
    state_walls = [tuple(int(w) for w in boxes.walls[b]) for b in path.box]
    steps = realise(
        path,
        np.array(start),
        np.array(target),
        state_walls,
        tuple(start_walls),
        tuple(target_walls),
        tunnel,
    )
    assert len(steps) == k + 2
    assert_checked(with_mode(req, p), steps_to_result(steps))
    limbs = path.limb.tolist()
    for i, step in enumerate(steps[1:], start=1):
        moved = limbs[i - 1]
        assert step.moved_limb == moved + 1
        # One limb per exchange: only the moved limb's foothold and segment change.
        for limb in range(3):
            if limb != moved:
                assert step.footholds[limb] == steps[i - 1].footholds[limb]
                np.testing.assert_array_equal(step.segments[limb], steps[i - 1].segments[limb])
        assert np.all(step.segments[:, 0] <= step.footholds)
        assert np.all(step.footholds <= step.segments[:, 1])
    # A stay's segment lies in every state it spans, and is the cut-down interval of the last.
    for limb in range(3):
        moves = [i for i in range(k + 1) if limbs[i] == limb]
        for first, nxt in zip(moves[:-1], moves[1:], strict=True):
            segment = steps[first + 1].segments[limb]
            for j in range(first, nxt):
                assert path.lower[j, limb] - 1e-12 <= segment[0] <= segment[1]
                assert segment[1] <= path.upper[j, limb] + 1e-12
            np.testing.assert_array_equal(
                segment, [path.lower[nxt - 1, limb], path.upper[nxt - 1, limb]]
            )
        # Unmoved limbs stay on their start foothold; after the last move, on the target.
        before = moves[0] if moves else k + 1
        for i in range(before + 1):
            np.testing.assert_array_equal(steps[i].segments[limb], [start[limb]] * 2)
        if moves:
            for i in range(moves[-1] + 1, k + 2):
                np.testing.assert_array_equal(steps[i].segments[limb], [target[limb]] * 2)
