"""pcg.diagnosis: what a plan without a gait says about how far the planner got."""

from __future__ import annotations

import numpy as np
from support import request_to_input
from tunnels import GAP, STRAIGHT, with_mode

from pcg.diagnosis import diagnose
from pcg.model import Boxes, Proof, Stats, Undecided
from pcg.tunnel import build_tunnel


def _boxes(lower, upper, walls) -> Boxes:
    lower, upper = np.array(lower, float), np.array(upper, float)
    n = lower.shape[0]
    return Boxes(
        lower, upper, np.zeros(n, int), np.full(n, -1), np.ones((n, 3), bool), np.array(walls)
    )


def _gap_setting():
    problem = request_to_input(GAP)
    tunnel = build_tunnel(problem.walls)
    # Two reached boxes in the left corridor (walls 1, 2) and one never reached on wall 3.
    boxes = _boxes(
        [[270, 300, 320], [290, 500, 520], [700, 900, 920]],
        [[280, 310, 330], [300, 510, 530], [710, 910, 930]],
        [[0, 1, 1], [0, 1, 1], [2, 3, 3]],
    )
    return problem, tunnel, boxes


def test_reached_and_never_reached_walls_and_the_closest_posture():
    problem, tunnel, boxes = _gap_setting()
    d = diagnose(
        tunnel, boxes, boxes.walls, [0, 1], problem.start, problem.target, problem, Stats()
    )
    assert d.reached_walls == [1, 2] and d.never_reached_walls == [3, 4]
    assert d.target_walls_not_reached == [3, 4]
    # In the largest coordinate gap, box 1's centre (295, 505, 525) is nearer the target
    # (880, 910, 930) than box 0's (275, 305, 325): 585 against 605.
    assert d.closest_posture == [295.0, 505.0, 525.0]
    assert d.closest_distance == 585.0
    assert "never walls [3, 4]" in d.message


def test_nothing_reached_reports_the_start():
    problem, tunnel, boxes = _gap_setting()
    d = diagnose(tunnel, boxes, boxes.walls, [], problem.start, problem.target, problem, Stats())
    assert d.closest_posture == problem.start.tolist()
    assert d.reached_walls == sorted({int(w) + 1 for w in tunnel.wall_of(problem.start)})


def test_the_advice_fits_the_answer():
    problem, tunnel, boxes = _gap_setting()
    args = (tunnel, boxes, boxes.walls, [0], problem.start, problem.target)
    proof = Proof("disconnected", 15.0, 99, (1, 2), np.empty((0, 3)), np.empty((0, 3)), None)
    proven = diagnose(*args, problem, Stats(), proof=proof)
    assert proven.finer_may_help is False and "no gait exists" in proven.message
    assert "cubes_per_cell" not in proven.message  # no advice to retry a proven design
    unsure = Undecided("time_budget", 7, "the cover still connects")
    undecided = diagnose(*args, problem, Stats(), undecided=unsure)
    assert undecided.finer_may_help is True and "undecided (time_budget)" in undecided.message
    literal = request_to_input(with_mode(STRAIGHT, 5))
    hint = diagnose(*args, literal, Stats())
    assert 'try cubes_per_cell "auto"' in hint.message and hint.finer_may_help is True
