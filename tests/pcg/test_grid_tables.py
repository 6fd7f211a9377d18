"""pcg.grid's pair tables decide every box as the straightforward per-box formulas do.

enumerate_boxes judges a box from tables over pairs of cells (a pair's margin and its two limbs'
corner distances depend on those two cells only). Here the boxes it returns are compared, field
by field and in order, with the direct computation: every product of candidate cells of every
set, the sets' own corner test of their two pairs, then pair_margins and box_reach_radius on
each box. The inputs are the ones the automatic mode really enumerates (every grid level of a
plan, refined cells and start footholds included) on shipped examples and random corridors.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest
from support import request_to_input
from tunnels import corridor, example, winding_centre

import pcg.auto
import pcg.grid as grid
from pcg.constraints import (
    EQUILIBRIUM_MARGIN,
    PAIR_LIMBS,
    REACH_MARGIN,
    REACH_NEVER,
    REACH_OPEN,
    REACH_SURE,
    _corner_distances,
    box_reach_radius,
    cell_constraints,
    corner_distances_of_points,
    limb_corner_points,
    pair_margin_values,
    pair_margins,
    reach_bound,
)
from pcg.pipeline import plan

FIELDS = ("index", "lower", "upper", "liftable", "wall")


def random_corridor(seed: int) -> dict:
    rng = np.random.default_rng(seed)
    while True:
        k = int(rng.integers(2, 5))
        lengths = rng.integers(80, 131, k)
        turns = rng.integers(-40, 41, k - 1)
        widths = rng.integers(66, 101, k + 1)
        req = corridor(winding_centre(lengths, turns), widths)
        if req is not None:
            return req


@functools.cache
def levels(name: str) -> list[tuple[tuple, grid.GridBoxes | None]]:
    """(arguments, result) of every enumerate_boxes call of the automatic mode's plan."""
    if name.startswith("random"):
        req = random_corridor(int(name[len("random") :]))
    else:
        req = {**example(name), "cubes_per_cell": "auto"}
    calls = []
    real = pcg.auto.enumerate_boxes

    def record(*args, **keywords):
        boxes = real(*args, **keywords)
        if keywords.get("within") is None:  # a corridor's levels: tests/pcg/test_optimal.py
            calls.append((args[:5], boxes))  # without the plan's clock check
        return boxes

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(pcg.auto, "enumerate_boxes", record)
        plan(request_to_input(req, workers=0))
    assert calls
    return calls


def direct_boxes(tunnel, sets, grids, radius, reach: bool = True) -> dict[str, np.ndarray]:
    """The grid boxes by the per-box formulas: each set's candidate cells (those meeting its
    bounds), every product of them that passes the set's test of its two pairs at the corners,
    the distinct ones per wall triple (in the order the sets first give it a box) sorted, and
    of those the ones where pair_margins and box_reach_radius let two limbs be lifted (without
    ``reach``: pair_margins alone)."""
    margin = EQUILIBRIUM_MARGIN * radius
    groups: dict[tuple[int, int, int], list[np.ndarray]] = {}
    for fset in sets:
        walls = fset.cell.walls
        cand = [
            np.flatnonzero(
                (g.wall == walls[x])
                & (g.upper >= fset.lower[x] - 1e-9)
                & (g.lower <= fset.upper[x] + 1e-9)
            )
            for x, g in enumerate(grids)
        ]
        idx = np.stack(np.meshgrid(*cand, indexing="ij"), axis=-1).reshape(-1, 3)
        lo = np.stack([grids[x].lower[idx[:, x]] for x in range(3)], axis=1)
        hi = np.stack([grids[x].upper[idx[:, x]] for x in range(3)], axis=1)
        inside = np.ones(idx.shape[0], bool)
        for pair in fset.liftable:  # the set's pairs exclude its two liftable limbs
            for row in fset.cell.pairs[pair]:
                l, m = PAIR_LIMBS[pair]
                worst = np.maximum(row[l] * lo[:, l], row[l] * hi[:, l]) + np.maximum(
                    row[m] * lo[:, m], row[m] * hi[:, m]
                )
                inside &= worst + row[3] < -margin
        if inside.any():
            groups.setdefault(walls, []).append(idx[inside])
    out: dict[str, list[np.ndarray]] = {f: [] for f in FIELDS}
    for walls, parts in groups.items():
        idx = np.unique(np.concatenate(parts), axis=0)
        lo = np.stack([grids[x].lower[idx[:, x]] for x in range(3)], axis=1)
        hi = np.stack([grids[x].upper[idx[:, x]] for x in range(3)], axis=1)
        cell = next(s.cell for s in sets if s.cell.walls == walls)
        pairs = pair_margins(cell, lo, hi) < -margin
        within = box_reach_radius(tunnel, walls, lo, hi) <= radius * (1 - REACH_MARGIN)
        lift = pairs & (within[:, None] | (not reach))
        keep = lift.sum(axis=1) >= 2
        for name, value in zip(
            FIELDS, (idx, lo, hi, lift, np.tile(walls, (idx.shape[0], 1))), strict=True
        ):
            out[name].append(value[keep])
    return {f: np.concatenate(v) if v else np.empty((0, 3)) for f, v in out.items()}


def assert_same_boxes(boxes: grid.GridBoxes, expected: dict[str, np.ndarray]) -> None:
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(boxes, name), expected[name], err_msg=name)


CASES = ["paper", "bend", "random1", "random2"]


@pytest.mark.parametrize("name", CASES)
def test_enumerated_boxes_equal_the_per_box_formulas(name):
    checked = 0
    for (tunnel, sets, grids, radius, _), boxes in levels(name):
        if boxes is None:
            continue
        assert boxes.index.dtype == np.int32 and boxes.wall.dtype == np.int32
        assert boxes.lower.dtype == boxes.upper.dtype == np.float64
        assert_same_boxes(boxes, direct_boxes(tunnel, sets, grids, radius))
        checked += boxes.index.shape[0]
    assert checked > 100_000


@pytest.mark.parametrize("name", ["paper", "random1"])
def test_pair_tables_computed_by_themselves_give_the_per_box_boxes(monkeypatch, name):
    """Every pair table by _broadcast_table (rows' terms against columns'), in blocks of a
    few rows: the per-box formulas' boxes, bit for bit, as the entries computed one by one."""
    monkeypatch.setattr(grid, "BROADCAST_MIN_ENTRIES", 0)
    monkeypatch.setattr(grid, "CHUNK", 997)  # several blocks of rows per table
    checked = 0
    for (tunnel, sets, grids, radius, max_boxes), _ in levels(name):
        boxes = grid.enumerate_boxes(tunnel, sets, grids, radius, max_boxes)
        if boxes is None:
            continue
        assert_same_boxes(boxes, direct_boxes(tunnel, sets, grids, radius))
        checked += boxes.index.shape[0]
    assert checked > 50_000


def test_pair_tables_computed_by_themselves_are_the_entries_computed_one_by_one(monkeypatch):
    """The codes themselves, table by table, bit for bit (reach bounds included, which the
    boxes above only show where they change the outcome)."""
    (tunnel, sets, grids, radius, max_boxes), _ = levels("random1")[0]
    built = []
    real = grid._PairCodes.build

    def keep(codes, check=grid._no_check):
        real(codes, check)
        built.append(codes.tables)

    monkeypatch.setattr(grid._PairCodes, "build", keep)
    for threshold in (10**12, 0):
        monkeypatch.setattr(grid, "BROADCAST_MIN_ENTRIES", threshold)
        grid.enumerate_boxes(tunnel, sets, grids, radius, max_boxes)
    one_by_one, by_themselves = built
    assert one_by_one.keys() == by_themselves.keys() and len(one_by_one) > 10
    for key, (table, r0, c0) in one_by_one.items():
        other, r1, c1 = by_themselves[key]
        assert (r0, c0) == (r1, c1) and other.dtype == table.dtype == np.uint8
        np.testing.assert_array_equal(other, table)


def split_sets(sets):
    """Each set as two overlapping halves (along its unliftable limb): wall triples of several
    sets whose boxes overlap, which the grid must merge."""
    out = []
    for fset in sets:
        o = fset.orientation
        cut = fset.lower[o] + np.array([0.4, 0.6]) * (fset.upper[o] - fset.lower[o])
        low_upper, high_lower = fset.upper.copy(), fset.lower.copy()
        low_upper[o], high_lower[o] = cut[1], cut[0]
        out.append(dataclasses.replace(fset, upper=low_upper))
        out.append(dataclasses.replace(fset, lower=high_lower))
    return out


@pytest.mark.parametrize("dense", [True, False])
def test_wall_triples_of_several_sets_give_the_per_box_boxes(monkeypatch, dense):
    (tunnel, sets, grids, radius, max_boxes), _ = levels("bend")[0]
    halves = split_sets(sets)
    expected = direct_boxes(tunnel, halves, grids, radius)
    if not dense:
        monkeypatch.setattr(grid, "DENSE_TABLE_LIMIT", 0)  # merged by sorting keys
        monkeypatch.setattr(grid, "CHUNK", 997)  # tables and exact radii in many pieces
    boxes = grid.enumerate_boxes(tunnel, halves, grids, radius, max_boxes)
    assert boxes is not None and boxes.index.shape[0] > 10_000
    assert_same_boxes(boxes, expected)


@pytest.mark.parametrize("name", ["paper", "random1"])
def test_boxes_listed_set_by_set_equal_the_dense_tables(monkeypatch, name):
    # Past DENSE_TABLE_LIMIT a set's boxes are listed from its two pair tables (every cell of
    # its orientation limb times the cells pairing with it), in memory proportional to them.
    calls = [(args, boxes) for args, boxes in levels(name) if boxes is not None]
    monkeypatch.setattr(grid, "DENSE_TABLE_LIMIT", 0)
    for args, boxes in calls:
        assert_same_boxes(grid.enumerate_boxes(*args), {f: getattr(boxes, f) for f in FIELDS})


def test_a_level_over_the_limit_is_refused_before_its_boxes_are_listed(monkeypatch):
    (tunnel, sets, grids, radius, _), boxes = levels("paper")[0]
    assert boxes is not None
    listed = []
    real = grid._set_keys
    monkeypatch.setattr(grid, "DENSE_TABLE_LIMIT", 0)
    monkeypatch.setattr(grid, "_set_keys", lambda *a: listed.append(1) or real(*a))
    assert grid.enumerate_boxes(tunnel, sets, grids, radius, 10) is None
    assert not listed
    assert grid.enumerate_boxes(tunnel, sets, grids, radius, 10**7) is not None and listed


@pytest.mark.parametrize("name", ["paper", "random1"])
def test_boxes_out_of_a_shorter_reach_are_dropped_as_the_exact_radius_says(name):
    # The sets' bounds keep their boxes within reach, so reach rarely decides at the planning
    # radius; with 0.8 of it, the bound drops many boxes and (random1) the exact radius some
    # that the bound leaves open (keeping those instead fails this test).
    (tunnel, sets, grids, radius, max_boxes), _ = levels(name)[0]
    shorter = 0.8 * radius
    expected = direct_boxes(tunnel, sets, grids, shorter)
    braced = direct_boxes(tunnel, sets, grids, shorter, reach=False)
    assert expected["index"].shape[0] < braced["index"].shape[0] - 500
    assert_same_boxes(grid.enumerate_boxes(tunnel, sets, grids, shorter, max_boxes), expected)


def test_some_boxes_are_left_open_by_the_reach_bound():
    # Not vacuous: the exact radius decides some boxes (the table's bound alone does not).
    (tunnel, _, _, radius, _), boxes = levels("paper")[-1]
    points = [
        limb_corner_points(tunnel, boxes.wall[:, x], boxes.lower[:, x], boxes.upper[:, x])
        for x in range(3)
    ]
    d = [corner_distances_of_points(points[l], points[m]) for l, m in PAIR_LIMBS]
    longest = np.max([x.reshape(-1, 4).max(axis=1) for x in d], axis=0)
    bound = reach_bound(longest, radius * (1 - REACH_MARGIN))
    assert np.count_nonzero(bound == REACH_OPEN) > 100


def direct_corner_distances(tunnel, walls, lower, upper):
    """The squared distances (N, 2, 2) between the corner points of limbs 0-1, 0-2 and 1-2,
    written out over all three limbs at once (what _corner_distances computed before it was
    built from the per-limb helpers the pair tables use)."""
    w = list(walls)
    local = np.stack([lower, upper], axis=-1) - tunnel.offset[w][None, :, None]
    start, tangent = tunnel.start[w], tunnel.tangent[w]
    px = start[None, :, None, 0] + local * tangent[None, :, None, 0]
    py = start[None, :, None, 1] + local * tangent[None, :, None, 1]

    def sq(l, m):
        dx = px[:, l, :, None] - px[:, m, None, :]
        dy = py[:, l, :, None] - py[:, m, None, :]
        return dx * dx + dy * dy

    return sq(0, 1), sq(0, 2), sq(1, 2)


def random_cells(rng, tunnel, walls, count):
    lower = tunnel.offset[list(walls)] + rng.random((count, 3)) * tunnel.length[list(walls)]
    upper = lower + rng.random((count, 3)) * rng.choice([0.0, 1.0, 30.0], (count, 3))
    return lower, upper


@pytest.mark.parametrize("name", ["paper", "random2"])
def test_pair_values_and_corner_distances_are_the_per_box_floats(name):
    (args, _), *_ = levels(name)
    tunnel, sets, _, radius, _ = args
    rng = np.random.default_rng(5)
    memo: dict = {}
    for fset in sets[:: max(1, len(sets) // 10)]:
        walls = fset.cell.walls
        cell = cell_constraints(tunnel, walls, 0.5 + rng.random(), memo)
        lower, upper = random_cells(rng, tunnel, walls, 2000)
        every = pair_margins(cell, lower, upper)
        points = [
            limb_corner_points(tunnel, np.full(2000, w), lower[:, x], upper[:, x])
            for x, w in enumerate(walls)
        ]
        for pair, (l, m) in enumerate(PAIR_LIMBS):
            rows = cell.pairs[pair]
            value = pair_margin_values(
                rows[:, l, None], rows[:, m, None], rows[:, 3, None],
                lower[:, l], upper[:, l], lower[:, m], upper[:, m],
            )  # fmt: skip
            np.testing.assert_array_equal(value, every[:, pair])
        d01, d02, d12 = direct_corner_distances(tunnel, walls, lower, upper)
        mine = _corner_distances(tunnel, walls, lower, upper)
        for built, direct in zip(mine, (d01, d02, d12), strict=True):
            np.testing.assert_array_equal(built, direct)
        np.testing.assert_array_equal(corner_distances_of_points(points[0], points[1]), d01)
        np.testing.assert_array_equal(corner_distances_of_points(points[0], points[2]), d02)
        np.testing.assert_array_equal(corner_distances_of_points(points[1], points[2]), d12)
        radius_ = box_reach_radius(tunnel, walls, lower, upper)
        longest = np.max([d.reshape(-1, 4).max(axis=1) for d in (d01, d02, d12)], axis=0)
        for limit in np.quantile(radius_, [0.1, 0.5, 0.9]):
            bound = reach_bound(longest, float(limit))
            assert np.all(radius_[bound == REACH_SURE] <= limit)
            assert np.all(radius_[bound == REACH_NEVER] > limit)
    assert radius > 0


@pytest.mark.parametrize("name", ["paper", "random1"])
def test_a_levels_distinct_wall_triples_are_those_of_its_boxes_in_any_order(name):
    """pcg.auto reads a level's wall triples off the runs of its (grouped) boxes; the same set
    as every row's, also with the rows shuffled (more runs)."""
    boxes = next(b for _, b in levels(name) if b is not None)
    every = {tuple(int(w) for w in row) for row in boxes.wall.tolist()}
    assert pcg.auto._distinct_walls(boxes.wall) == every and len(every) > 1
    shuffled = np.random.default_rng(0).permutation(boxes.wall)
    assert pcg.auto._distinct_walls(shuffled) == every
    assert pcg.auto._distinct_walls(boxes.wall[:0]) == set()
