"""pcg.grid: the automatic mode's aligned grid (wall_edges, axis_grids, enumerate_boxes).

Every box the grid keeps is checked against the independent oracle (tests/plan_checker.py) at
its corners and at random interior points; conversely every product of cells that the oracle
finds clearly feasible (it stays feasible when grown by GROW on every side) must be kept. Cell
edges are checked against the refinement requirements they were given.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np
import plan_checker as oracle
import pytest
from support import sets_and_cubes
from tunnels import (
    CONE_CENTRE,
    CONE_WIDTHS,
    SMALL_BEND_CENTRE,
    SMALL_BEND_WIDTHS,
    STRAIGHT,
    R,
    corridor,
    request,
)

from pcg.grid import axis_grids, enumerate_boxes, wall_edges

GROW = 1e-3 * R  # "clearly feasible": the box grown by this much is still feasible
# 100 wide with mu = 1: pairs brace across up to 100 of height, so reach (R = 60) binds.
WIDE = request(
    [{"start": [-50, 300], "end": [-50, 0]}, {"start": [50, 0], "end": [50, 300]}],
    [280, 310, 330],
    [30, 560, 580],
    mu=1.0,
)
CORNERS = np.array(list(itertools.product((0, 1), repeat=3)))  # (8, 3): 0 = lower, 1 = upper


# ------------------------------------------------------------------------------ wall_edges


@pytest.mark.parametrize(
    "length, h, cells", [(300.0, 10.0, 30), (300.0, 7.0, 43), (0.3, 0.1, 3), (5.0, 10.0, 1)]
)
def test_wall_edges_without_requirements_are_the_fewest_equal_cells_of_at_most_h(length, h, cells):
    edges = wall_edges(length, h, [])
    assert edges[0] == 0.0 and edges[-1] == pytest.approx(length, abs=1e-12)
    widths = np.diff(edges)
    assert widths.size == cells
    np.testing.assert_allclose(widths, length / cells, rtol=1e-9)
    assert widths.max() <= h * (1 + 1e-9)


def dyadic_parent(edges: np.ndarray, base: np.ndarray, i: int) -> tuple[float, float] | None:
    """The cell that cell i of ``edges`` was halved from (None for a cell of ``base``)."""
    lo, hi = edges[i], edges[i + 1]
    k = np.searchsorted(base, lo, side="right") - 1
    b_lo, b_hi = base[k], base[k + 1]
    if np.isclose(lo, b_lo, atol=1e-9) and np.isclose(hi, b_hi, atol=1e-9):
        return None
    width = hi - lo
    pos = int(round((lo - b_lo) / width))
    p_lo = b_lo + (pos // 2) * 2 * width
    return p_lo, p_lo + 2 * width


@pytest.mark.parametrize(
    "needs",
    [
        [(40.0, 55.0, 1.0)],
        [(0.0, 3.0, 0.4), (120.0, 121.0, 2.5)],
        [(10.0, 200.0, 6.0), (90.0, 95.0, 0.3)],  # overlapping: the finer one wins
        [(299.5, 300.0, 0.05)],  # at the wall's end
    ],
)
def test_wall_edges_refine_exactly_where_required(needs):
    length, h = 300.0, 20.0
    base = wall_edges(length, h, [])
    edges = wall_edges(length, h, needs)
    assert edges[0] == 0.0 and edges[-1] == pytest.approx(length, abs=1e-12)
    assert np.all(np.diff(edges) > 0)
    assert set(base.tolist()) <= set(edges.tolist())  # only ever splits
    for i in range(edges.size - 1):
        lo, hi = edges[i], edges[i + 1]
        # Every cell overlapping a requirement's span is at most its size.
        for n_lo, n_hi, size in needs:
            if lo < n_hi and hi > n_lo:
                assert hi - lo <= size * (1 + 1e-9), (lo, hi, (n_lo, n_hi, size))
        # And no cell was split without a reason: the cell it was halved from overlapped a
        # requirement finer than itself.
        parent = dyadic_parent(edges, base, i)
        if parent is not None:
            p_lo, p_hi = parent
            assert any(
                p_lo < n_hi and p_hi > n_lo and size < p_hi - p_lo for n_lo, n_hi, size in needs
            ), (lo, hi, parent)
    # Far from every requirement the wall keeps its coarse cells.
    assert np.diff(edges).max() == pytest.approx(np.diff(base).max())


# ------------------------------------------------------------------------------ axis_grids


@functools.cache
def problem(name: str):
    req = {
        "straight": STRAIGHT,
        "wide": WIDE,
        "cone": corridor(CONE_CENTRE, CONE_WIDTHS),
        "bend": corridor(SMALL_BEND_CENTRE, SMALL_BEND_WIDTHS),
    }[name]
    tunnel, sets, _ = sets_and_cubes(req, 1)
    start = np.asarray(req["start"], float)
    start_walls = oracle.wall_of(req, start) - 1
    return req, tunnel, sets, start, start_walls


def test_axis_grids_tile_every_wall_and_end_with_the_limbs_start_foothold():
    req, tunnel, _, start, start_walls = problem("bend")
    geometry = oracle.wall_geometry(req)
    grids = axis_grids(tunnel, 13.0, start, start_walls)
    assert len(grids) == 3
    for a, grid in enumerate(grids):
        p = grid.point_index
        assert p == grid.lower.size - 1
        assert grid.lower[p] == grid.upper[p] == start[a] and grid.wall[p] == start_walls[a]
        # All but the last cell are the same on every axis.
        np.testing.assert_array_equal(grid.lower[:p], grids[0].lower[:p])
        np.testing.assert_array_equal(grid.upper[:p], grids[0].upper[:p])
        for w in range(geometry.n):
            cells = np.flatnonzero(grid.wall[:p] == w)
            w_lo, w_hi = geometry.interval(w)
            lo, hi = grid.lower[cells], grid.upper[cells]
            assert lo[0] == pytest.approx(w_lo, abs=1e-9)
            assert hi[-1] == pytest.approx(w_hi, abs=1e-9)
            np.testing.assert_allclose(lo[1:], hi[:-1], atol=1e-9)  # contiguous
            assert np.all(hi - lo > 0) and np.all(hi - lo <= 13.0 * (1 + 1e-9))


def test_axis_grids_read_requirements_in_global_s_on_their_wall():
    req, tunnel, _, start, start_walls = problem("straight")
    # Wall 2 (0-based 1) covers s in [300, 600]: fine cells over s in [350, 360] only.
    grids = axis_grids(tunnel, 10.0, start, start_walls, needs={1: [(350.0, 360.0, 1.0)]})
    grid = grids[0]
    cells = np.arange(grid.point_index)
    lo, hi, wall = grid.lower[cells], grid.upper[cells], grid.wall[cells]
    fine = (lo < 360.0) & (hi > 350.0)
    assert np.all(wall[fine] == 1) and fine.sum() >= 10
    assert np.all(hi[fine] - lo[fine] <= 1.0 + 1e-9)
    # Wall 1 (s in [0, 300], where the same local span [50, 60] lies) stays coarse.
    assert np.allclose(hi[wall == 0] - lo[wall == 0], 10.0)
    assert np.allclose(hi[~fine & (wall == 1)] - lo[~fine & (wall == 1)], 10.0)


# ------------------------------------------------------------------------- enumerate_boxes


def oracle_liftable(req: dict, lo: np.ndarray, hi: np.ndarray, walls0: np.ndarray) -> np.ndarray:
    """(N, 3) by the oracle: limb a may be lifted over the whole box (the pair without a is in
    equilibrium and the footholds are reachable at all 8 corners; the pair rows are linear and
    reach is convex, so the corners decide)."""
    ends = np.stack([lo, hi], axis=-1)  # (N, 3, 2)
    corners = np.stack([ends[:, x, CORNERS[:, x]] for x in range(3)], axis=-1)  # (N, 8, 3)
    walls = np.broadcast_to((walls0 + 1)[:, None, :], corners.shape)
    pairs = oracle.posture_pairs(req, corners, walls).all(axis=1)  # (N, 3 pairs)
    reach = oracle.is_reachable(req, corners, walls).all(axis=1)
    return pairs[:, list(oracle.PAIR_EXCLUDING)] & reach[:, None]


def braced_products(req: dict, grids, n_walls: int, grow: float) -> np.ndarray:
    """(N, 3) cell indices of every product of three cells on one wall triple in which at least
    two limb pairs are in equilibrium (by the oracle) over the box grown by ``grow``: a cheap
    necessary condition of clear feasibility, each pair judged on its own 2-D cell product."""
    out = []
    for walls in itertools.product(range(n_walls), repeat=3):
        if len(set(walls)) == 1:
            continue
        cells = [np.flatnonzero(grids[x].wall == walls[x]) for x in range(3)]
        braced = {}
        for l, m in oracle.PAIRS:
            ok = np.ones((cells[l].size, cells[m].size), bool)
            for end_l, end_m in itertools.product((0, 1), repeat=2):
                s_l = (grids[l].lower, grids[l].upper)[end_l][cells[l]] + (2 * end_l - 1) * grow
                s_m = (grids[m].lower, grids[m].upper)[end_m][cells[m]] + (2 * end_m - 1) * grow
                ok &= oracle.pair_in_equilibrium(
                    req, s_l[:, None], s_m[None, :], walls[l] + 1, walls[m] + 1
                )
            braced[l, m] = ok
        b01, b02, b12 = braced[0, 1][:, :, None], braced[0, 2][:, None], braced[1, 2][None]
        i, j, k = np.nonzero((b01 & b02) | (b01 & b12) | (b02 & b12))
        out.append(np.stack([cells[0][i], cells[1][j], cells[2][k]], axis=1))
    return np.concatenate(out)


@functools.cache
def enumerated(name: str, h: float, refined: bool):
    req, tunnel, sets, start, start_walls = problem(name)
    needs = None
    if refined:
        # Fine cells over the first half of every wall (s measured on each wall).
        needs = {
            w: [(tunnel.offset[w], tunnel.offset[w] + 0.5 * tunnel.length[w], h / 4)]
            for w in range(tunnel.n_walls)
        }
    grids = axis_grids(tunnel, h, start, start_walls, needs)
    boxes = enumerate_boxes(tunnel, sets, grids, R, 10**7)
    return req, tunnel, sets, grids, boxes


CASES = [
    ("straight", 15.0, False),
    ("wide", 15.0, False),
    ("cone", 8.0, False),
    ("bend", 16.0, True),
]


def test_reach_decides_some_boxes_of_the_wide_tunnel():
    # Not vacuous: there, boxes with two braced pairs exist that the oracle finds out of reach.
    req, tunnel, _, grids, boxes = enumerated("wide", 15.0, False)
    every = braced_products(req, grids, tunnel.n_walls, 0.0)
    lo = np.stack([grids[x].lower[every[:, x]] for x in range(3)], axis=1)
    hi = np.stack([grids[x].upper[every[:, x]] for x in range(3)], axis=1)
    walls = np.stack([grids[x].wall[every[:, x]] for x in range(3)], axis=1)
    ends = np.stack([lo, hi], axis=-1)
    corners = np.stack([ends[:, x, CORNERS[:, x]] for x in range(3)], axis=-1)
    reach = oracle.is_reachable(req, corners, np.broadcast_to((walls + 1)[:, None], corners.shape))
    assert (~reach.all(axis=1)).sum() > 100


@pytest.mark.parametrize("name, h, refined", CASES)
def test_enumerated_boxes_are_grid_boxes_on_their_cells_walls(name, h, refined):
    _, _, _, grids, boxes = enumerated(name, h, refined)
    m = boxes.index.shape[0]
    assert m > 100
    assert np.unique(boxes.index, axis=0).shape[0] == m  # each box once
    for x in range(3):
        np.testing.assert_array_equal(boxes.lower[:, x], grids[x].lower[boxes.index[:, x]])
        np.testing.assert_array_equal(boxes.upper[:, x], grids[x].upper[boxes.index[:, x]])
        np.testing.assert_array_equal(boxes.wall[:, x], grids[x].wall[boxes.index[:, x]])


@pytest.mark.parametrize("name, h, refined", CASES)
def test_every_enumerated_box_is_feasible_by_the_oracle(name, h, refined):
    req, _, _, _, boxes = enumerated(name, h, refined)
    independent = oracle_liftable(req, boxes.lower, boxes.upper, boxes.wall)
    # Liftable limbs claimed by the grid hold over the whole box for the oracle.
    bad = boxes.liftable & ~independent
    assert not bad.any(), np.argwhere(bad)[:5]
    assert np.all(boxes.liftable.sum(axis=1) >= 2)
    # Interior points too (not relying on the corner argument): gait-feasible, with the
    # claimed pairs in equilibrium.
    rng = np.random.default_rng(7)
    u = rng.random((boxes.lower.shape[0], 4, 3))
    pts = boxes.lower[:, None] + u * (boxes.upper - boxes.lower)[:, None]
    walls = np.broadcast_to((boxes.wall + 1)[:, None, :], pts.shape)
    assert oracle.is_gait_feasible(req, pts, walls).all()
    pairs = oracle.posture_pairs(req, pts, walls)[..., list(oracle.PAIR_EXCLUDING)]
    assert np.all(pairs | ~boxes.liftable[:, None, :])


@pytest.mark.parametrize("name, h, refined", CASES)
def test_every_clearly_feasible_box_is_enumerated(name, h, refined):
    req, tunnel, _, grids, boxes = enumerated(name, h, refined)
    every = braced_products(req, grids, tunnel.n_walls, GROW)
    lo = np.stack([grids[x].lower[every[:, x]] for x in range(3)], axis=1)
    hi = np.stack([grids[x].upper[every[:, x]] for x in range(3)], axis=1)
    walls = np.stack([grids[x].wall[every[:, x]] for x in range(3)], axis=1)
    clear = oracle_liftable(req, lo - GROW, hi + GROW, walls)
    wanted = clear.sum(axis=1) >= 2
    assert wanted.sum() > 100
    found = {tuple(row): k for k, row in enumerate(boxes.index.tolist())}
    missing = [tuple(row) for row in every[wanted].tolist() if tuple(row) not in found]
    assert not missing, f"{len(missing)} clearly feasible boxes missing, e.g. {missing[:3]}"
    # Their clearly liftable limbs are marked liftable.
    rows = np.array([found[tuple(row)] for row in every[wanted].tolist()])
    assert np.all(boxes.liftable[rows] | ~clear[wanted])


def test_boxes_holding_the_start_foothold_cells_are_enumerated():
    # The start's degenerate cells form boxes too: the start posture itself is one.
    _, _, _, grids, boxes = enumerated("straight", 15.0, False)
    point = np.array([g.point_index for g in grids])
    is_start = np.all(boxes.index == point, axis=1)
    assert is_start.sum() == 1
    np.testing.assert_array_equal(boxes.lower[is_start][0], STRAIGHT["start"])
    # Limbs 2 and 3 (on wall 2, braced by limb 1) can be lifted; limb 1 cannot.
    np.testing.assert_array_equal(boxes.liftable[is_start][0], [False, True, True])


def test_enumerate_boxes_refuses_past_max_boxes():
    req, tunnel, sets, grids, boxes = enumerated("cone", 8.0, False)
    m = boxes.index.shape[0]
    again = enumerate_boxes(tunnel, sets, grids, R, m)
    assert again is not None and again.index.shape[0] == m
    assert enumerate_boxes(tunnel, sets, grids, R, m - 1) is None


def test_no_sets_give_no_boxes():
    _, tunnel, _, grids, _ = enumerated("cone", 8.0, False)
    boxes = enumerate_boxes(tunnel, [], grids, R, 100)
    assert boxes is not None and boxes.index.shape == (0, 3) and boxes.liftable.shape == (0, 3)
