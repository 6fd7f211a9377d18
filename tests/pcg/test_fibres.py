"""pcg.fibres: breadth-first search over grid boxes one fibre at a time, and its path.

The boxes are built by hand (only their cell indices and limb flags matter to the search), and
the answers come from a plain breadth-first search over explicit edges written here: lifting
limb a from box X (a liftable in X) reaches every box Y with X's other two cells in which a may
be placed.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from pcg.fibres import fibre_path, search_fibres
from pcg.grid import GridBoxes


def grid_boxes(index, liftable) -> GridBoxes:
    """Boxes with the given cells and liftable limbs (intervals and walls do not matter)."""
    index = np.asarray(index, dtype=np.int64)
    zeros = np.zeros(index.shape)
    return GridBoxes(index, zeros, zeros + 1.0, np.asarray(liftable), zeros.astype(int))


def reference_depths(index, liftable, placeable, start: int) -> np.ndarray:
    """Exchanges from ``start`` to every box by an explicit-edge BFS (-1: unreachable)."""
    index = np.asarray(index)
    m = index.shape[0]
    depth = np.full(m, -1)
    depth[start] = 0
    queue = deque([start])
    while queue:
        x = queue.popleft()
        for a in range(3):
            if not liftable[x, a]:
                continue
            others = [b for b in range(3) if b != a]
            for y in range(m):
                same_line = np.array_equal(index[y, others], index[x, others])
                if same_line and placeable[y, a] and depth[y] < 0:
                    depth[y] = depth[x] + 1
                    queue.append(y)
    return depth


def assert_valid_route(index, liftable, placeable, goal_ok, start, search) -> list[int]:
    """The route of ``fibre_path`` is a real route; returns its boxes (start first)."""
    chain, limbs = fibre_path(search)
    boxes = [start] + chain
    assert len(limbs) == len(chain) + 1
    for x, y, a in zip(boxes[:-1], boxes[1:], limbs[:-1], strict=True):
        others = [b for b in range(3) if b != a]
        assert np.array_equal(index[x, others], index[y, others]), (x, y, a)
        assert liftable[x, a] and placeable[y, a], (x, y, a)
    assert goal_ok[boxes[-1], limbs[-1]]
    assert boxes[-1] == search.goal_box and limbs[-1] == search.goal_limb
    assert len(chain) == search.depth[search.goal_box]
    return boxes


# A hand-made instance: S = box 0 can lift limbs 2, 3 (0-based 1, 2) but not limb 1.
HAND_INDEX = [
    (0, 0, 0),  # 0: S
    (0, 3, 0),  # 1: on S's fibre along axis 1
    (2, 3, 0),  # 2: on box 1's fibre along axis 0
    (2, 3, 4),  # 3: on box 2's fibre along axis 2; T is entered from here by moving limb 0
    (0, 0, 5),  # 4: on S's fibre along axis 2, a dead end
    (2, 0, 0),  # 5: on S's fibre along axis 0, but S cannot lift limb 0
    (0, 7, 0),  # 6: on S's fibre along axis 1, but limb 1 cannot be placed into it
    (0, 9, 0),  # 7: on S's fibre along axis 1, far along it (a long stride)
]
HAND_LIFT = np.array(
    [
        [False, True, True],
        [True, True, False],
        [True, False, True],
        [True, True, True],
        [False, False, True],
        [True, True, True],
        [True, True, True],
        [False, True, False],
    ]
)
HAND_PLACE = HAND_LIFT.copy()
HAND_PLACE[6, 1] = False


def test_hand_made_instance_finds_the_three_move_route():
    index = np.array(HAND_INDEX)
    goal_ok = np.zeros_like(HAND_LIFT)
    goal_ok[3, 0] = True
    search = search_fibres(grid_boxes(index, HAND_LIFT), 0, goal_ok, HAND_PLACE)
    assert (search.goal_box, search.goal_limb) == (3, 0)
    assert fibre_path(search) == ([1, 2, 3], [1, 0, 2, 0])
    assert_valid_route(index, HAND_LIFT, HAND_PLACE, goal_ok, 0, search)


def test_hand_made_instance_depths_without_a_goal():
    index = np.array(HAND_INDEX)
    search = search_fibres(grid_boxes(index, HAND_LIFT), 0, np.zeros_like(HAND_LIFT), HAND_PLACE)
    assert search.goal_box == -1
    # Boxes 1, 7 (both ends of S's line along axis 1) and 4 are one exchange away; 5 and 6
    # are on S's lines but cannot be entered from S.
    np.testing.assert_array_equal(search.depth, [0, 1, 2, 3, 1, -1, -1, 1])
    assert search.parent[0] == -1
    assert search.parent[2] == 1 and search.limb[2] == 0
    assert search.parent[3] == 2 and search.limb[3] == 2
    assert search.parent[7] == 0 and search.limb[7] == 1


def test_a_goal_at_the_start_box_takes_one_exchange():
    index = np.array(HAND_INDEX)
    goal_ok = np.zeros_like(HAND_LIFT)
    goal_ok[0, 2] = True
    goal_ok[3, 0] = True  # further away: not chosen
    search = search_fibres(grid_boxes(index, HAND_LIFT), 0, goal_ok, HAND_PLACE)
    assert (search.goal_box, search.goal_limb) == (0, 2)
    assert fibre_path(search) == ([], [2])


def test_an_unreachable_goal_is_reported():
    index = np.array(HAND_INDEX)
    goal_ok = np.zeros_like(HAND_LIFT)
    goal_ok[5, 1] = True
    search = search_fibres(grid_boxes(index, HAND_LIFT), 0, goal_ok, HAND_PLACE)
    assert search.goal_box == -1 and search.goal_limb == -1


def random_instance(seed: int, size: int = 4, count: int = 30, p_lift: float = 0.6):
    rng = np.random.default_rng(seed)
    cells = np.array(np.meshgrid(*[np.arange(size)] * 3, indexing="ij")).reshape(3, -1).T
    index = cells[rng.choice(cells.shape[0], size=count, replace=False)]
    liftable = rng.random((count, 3)) < p_lift
    liftable[0] = True  # box 0 is the start: let it move
    placeable = liftable & (rng.random((count, 3)) < 0.8)
    return index, liftable, placeable


@pytest.mark.parametrize("seed", range(40))
def test_depths_match_an_explicit_breadth_first_search(seed):
    index, liftable, placeable = random_instance(seed)
    search = search_fibres(grid_boxes(index, liftable), 0, np.zeros_like(liftable), placeable)
    expected = reference_depths(index, liftable, placeable, 0)
    np.testing.assert_array_equal(search.depth, expected)
    # Each reached box was entered from a box one exchange closer, along the recorded limb.
    for y in np.flatnonzero(expected > 0):
        x, a = search.parent[y], search.limb[y]
        assert expected[x] == expected[y] - 1
        others = [b for b in range(3) if b != a]
        assert np.array_equal(index[x, others], index[y, others])
        assert liftable[x, a] and placeable[y, a]
    # Every line a reached box can lift along is expanded, and only those.
    lines = {
        (a, *index[x, [b for b in range(3) if b != a]].tolist())
        for x in np.flatnonzero(expected >= 0)
        for a in range(3)
        if liftable[x, a]
    }
    assert search.fibres == len(lines)


@pytest.mark.parametrize("seed", range(40))
def test_the_goal_is_entered_after_the_fewest_exchanges(seed):
    index, liftable, placeable = random_instance(seed, p_lift=0.7)
    rng = np.random.default_rng(1000 + seed)
    goal_ok = liftable & (rng.random(liftable.shape) < 0.1)
    goal_ok[0] = False
    search = search_fibres(grid_boxes(index, liftable), 0, goal_ok, placeable)
    depth = reference_depths(index, liftable, placeable, 0)
    candidates = depth[goal_ok.any(axis=1) & (depth >= 0)]
    if not candidates.size:
        assert search.goal_box == -1
        return
    assert search.goal_box >= 0
    assert search.depth[search.goal_box] == candidates.min()
    assert_valid_route(index, liftable, placeable, goal_ok, 0, search)


def test_random_instances_have_long_routes_and_unreachable_goals():
    # The sweeps above are not vacuous.
    deepest, unreachable = 0, 0
    for seed in range(40):
        index, liftable, placeable = random_instance(seed)
        depth = reference_depths(index, liftable, placeable, 0)
        deepest = max(deepest, depth.max())
        unreachable += (depth < 0).any()
    assert deepest >= 4 and unreachable >= 10


def reference_search(index, liftable, placeable, goal_ok, start: int):
    """The search's tie-breaking spelled out: level by level, the frontier in box order, axis
    by axis; a fibre's boxes are entered from its first source, T from the first box of the
    frontier that can enter it (its smallest limb)."""
    m = index.shape[0]
    depth, parent, limb = np.full(m, -1), np.full(m, -1), np.full(m, -1)
    depth[start] = 0
    expanded: set[tuple[int, ...]] = set()
    frontier, d = [start], 0
    while frontier:
        for x in frontier:
            if goal_ok[x].any():
                return depth, parent, limb, x, int(np.argmax(goal_ok[x]))
        d += 1
        reached = []
        for a in range(3):
            others = [b for b in range(3) if b != a]
            for x in frontier:
                line = (a, *index[x, others].tolist())
                if not liftable[x, a] or line in expanded:
                    continue
                expanded.add(line)
                for y in range(m):
                    on_line = np.array_equal(index[y, others], index[x, others])
                    if on_line and liftable[y, a] and placeable[y, a] and depth[y] < 0:
                        depth[y], parent[y], limb[y] = d, x, a
                        reached.append(y)
        frontier = sorted(reached)
    return depth, parent, limb, -1, -1


@pytest.mark.parametrize("seed", range(30))
def test_parents_and_goal_follow_the_box_order(seed):
    # The gait depends on which of the equally short routes the search keeps.
    index, liftable, placeable = random_instance(seed, size=3, count=24, p_lift=0.8)
    rng = np.random.default_rng(2000 + seed)
    goal_ok = liftable & (rng.random(liftable.shape) < 0.05)
    goal_ok[0] = False
    search = search_fibres(grid_boxes(index, liftable), 0, goal_ok, placeable)
    depth, parent, limb, goal_box, goal_limb = reference_search(
        index, liftable, placeable, goal_ok, 0
    )
    np.testing.assert_array_equal(search.depth, depth)
    np.testing.assert_array_equal(search.parent, parent)
    np.testing.assert_array_equal(search.limb, limb)
    assert (search.goal_box, search.goal_limb) == (goal_box, goal_limb)
