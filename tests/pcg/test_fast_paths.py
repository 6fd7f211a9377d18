"""The speed paths of issue 13 give what the paths they replaced give.

Each fast path keeps its general fallback in the code (a size limit selects it), so both run
here on the same input: grid boxes collected in a dense table vs sorted keys, fibres numbered
through a key table vs np.unique, a box's reach decided from its corners' longest distance vs
the exact enclosing radius, and the largest cube (p = 1) solved by Clarabel directly vs the
compiled cvxpy program.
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


def test_fibre_numbers_from_the_key_table_equal_np_unique(monkeypatch):
    _, _, _, _, boxes = enumerated("cone", 8.0, True)
    members = boxes.liftable[:, 1]
    table = fibres._fibre_ids(boxes, 1, members)
    monkeypatch.setattr(fibres, "DENSE_KEYS_PER_BOX", 0)
    monkeypatch.setattr(fibres, "DENSE_KEYS_MIN", 0)
    np.testing.assert_array_equal(fibres._fibre_ids(boxes, 1, members), table)
    assert table.max() > 100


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
