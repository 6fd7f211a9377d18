"""The speed paths of issue 13 give what the paths they replaced give.

Each fast path keeps its general fallback in the code (a size limit selects it), so both run
here on the same input: grid boxes collected in a dense table vs sorted keys, fibre tables
built by sorting packed (key, box) pairs vs a stable argsort (both against np.unique), a box's
reach decided from its corners' longest distance vs the exact enclosing radius, and the
largest cube (p = 1) solved by Clarabel directly vs the compiled cvxpy program.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_grid import enumerated
from tunnels import R

import pcg.fibres as fibres
import pcg.grid as grid
from pcg.constraints import box_reach_radius, boxes_within_reach
from pcg.cubes import _solve_compiled, solve_cubes_checked


def test_dense_and_sorted_box_collection_agree(monkeypatch):
    _, tunnel, sets, grids, dense = enumerated("cone", 8.0, True)
    monkeypatch.setattr(grid, "DENSE_TABLE_LIMIT", 0)  # every wall triple by sorting keys
    sorted_ = grid.enumerate_boxes(tunnel, sets, grids, R, 10**7)
    assert sorted_ is not None and dense.index.shape[0] > 10_000
    for name in ("index", "lower", "upper", "liftable", "wall"):
        np.testing.assert_array_equal(getattr(sorted_, name), getattr(dense, name), name)


@pytest.mark.parametrize("packed", [True, False])
def test_fibre_tables_equal_the_np_unique_numbering(monkeypatch, packed):
    # Sorted (key, box) pairs packed in one int64, or (PACKED_BITS 0) a stable argsort.
    if not packed:
        monkeypatch.setattr(fibres, "PACKED_BITS", 0)
    rng = np.random.default_rng(5)
    m = 3000
    index = rng.integers(0, 9, (m, 3)).astype(np.int32)
    liftable = rng.random((m, 3)) < 0.7
    liftable[:, 2] = False  # an axis without fibres
    member = rng.random((m, 3)) < 0.6
    for given in (member, None):
        tables = fibres.fibre_tables(index, liftable, given)
        for a, table in enumerate(tables):
            others = [x for x in range(3) if x != a]
            lift = np.flatnonzero(liftable[:, a])
            keys, ids = np.unique(index[lift][:, others], axis=0, return_inverse=True)
            of = np.full(m, len(keys))
            of[lift] = ids
            assert table.of.dtype == table.boxes.dtype == np.int32
            np.testing.assert_array_equal(table.of, of)
            assert table.count == len(keys) == table.start.shape[0] - 1
            inside = np.ones(m, bool) if given is None else given[:, a]
            for f in range(len(keys)):
                boxes = lift[ids == f]  # in box order
                lo, cut, hi = table.start[f], table.cut[f], table.start[f + 1]
                np.testing.assert_array_equal(table.boxes[lo:cut], boxes[inside[boxes]])
                np.testing.assert_array_equal(table.boxes[cut:hi], boxes[~inside[boxes]])
        assert tables[0].count > 50 and tables[2].count == 0


def test_reach_shortcut_decides_as_the_exact_radius():
    _, tunnel, sets, _, _ = enumerated("cone", 8.0, True)
    rng = np.random.default_rng(3)
    checked = 0
    some = sets[:: max(1, len(sets) // 12)]
    for fset in some:
        lo = fset.lower + rng.random((4000, 3)) * (fset.upper - fset.lower)
        hi = lo + rng.random((4000, 3)) * 0.3 * (fset.upper - lo)
        radius = box_reach_radius(tunnel, fset.cell.walls, lo, hi)
        # Limits spread around the radii, so all three outcomes of the shortcut occur.
        for limit in np.quantile(radius, [0.05, 0.5, 0.95]):
            fast = boxes_within_reach(tunnel, fset.cell.walls, lo, hi, float(limit))
            np.testing.assert_array_equal(fast, radius <= limit)
            checked += 1
    assert len(some) >= 5 and checked == 3 * len(some)


@pytest.mark.parametrize("name", ["cone", "bend"])
def test_largest_cube_by_clarabel_matches_the_cvxpy_program(monkeypatch, name):
    _, tunnel, sets, _, _ = enumerated(name, 8.0, False)
    compared = 0
    for fset in sets[:: max(1, len(sets) // 8)]:
        lo, hi, failed = solve_cubes_checked(tunnel, fset, R, 1)
        with monkeypatch.context() as patch:
            patch.setattr(
                "pcg.cubes._largest_cube",
                lambda data, max_iter: _solve_compiled(data, 1, max_iter),
            )
            lo_cvx, hi_cvx, failed_cvx = solve_cubes_checked(tunnel, fset, R, 1)
        assert not failed and not failed_cvx and len(lo) == len(lo_cvx)
        if len(lo):
            # The sides of the largest cube are unique (log-concave objective); its position
            # need not be.
            np.testing.assert_allclose(hi - lo, hi_cvx - lo_cvx, atol=2e-4 * R)
            compared += 1
    assert compared >= 3
