"""Step 1.1 (pcg.cells): candidate wall triples and the non-empty gait-feasible convex sets."""

from __future__ import annotations

import itertools

import numpy as np
import plan_checker as oracle
import pytest
from support import plan_checked, sets_and_cubes, tunnel_of
from tunnels import GAP, STRAIGHT, R, example, request, with_mode

from pcg.cells import candidate_triples, set_bounds
from pcg.constraints import box_liftable, cell_constraints, pair_margins
from pcg.cubes import separation_axis, solve_cubes

# One limb on the left wall (0), two on the right (1), and vice versa: the lone limb cannot be
# lifted (lifting it breaks both equilibria).
STRAIGHT_SETS = {
    ((0, 1, 1), 0),
    ((1, 0, 1), 1),
    ((1, 1, 0), 2),
    ((1, 0, 0), 0),
    ((0, 1, 0), 1),
    ((0, 0, 1), 2),
}


def segment_distance(p0, p1, q0, q1) -> float:
    """Distance between two planar segments that do not cross (endpoint to segment)."""

    def point_segment(x, a, b):
        t = np.clip(np.dot(x - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        return float(np.linalg.norm(a + t * (b - a) - x))

    return min(
        point_segment(p0, q0, q1),
        point_segment(p1, q0, q1),
        point_segment(q0, p0, p1),
        point_segment(q1, p0, p1),
    )


def test_candidate_triples_never_mix_walls_beyond_the_robots_span():
    # Walls 1, 2 and walls 3, 4 are 80 apart; walls 2 and 3 are 200 > 2R = 120 apart.
    triples = candidate_triples(tunnel_of(GAP), R)
    assert sorted(triples) == [(0, 0, 1), (0, 1, 1), (2, 2, 3), (2, 3, 3)]


@pytest.mark.parametrize("radius, expected", [(64.0, []), (66.0, [(0, 0, 1), (0, 1, 1)])])
def test_candidate_triples_at_the_span_limit(radius, expected):
    # Walls 130 apart: out of a 2R = 128 span, within 2R = 132.
    walls = [{"start": [-65, 300], "end": [-65, 0]}, {"start": [65, 0], "end": [65, 300]}]
    tunnel = tunnel_of(request(walls, [0, 0, 0], [0, 0, 0]))
    assert sorted(candidate_triples(tunnel, radius)) == expected


@pytest.mark.parametrize("name", ["paper", "bend"])
def test_candidate_triples_are_the_pairwise_near_triples(name):
    req = example(name)
    tunnel = tunnel_of(req)
    n = tunnel.n_walls
    near = np.array(
        [
            [
                segment_distance(tunnel.start[i], tunnel.end[i], tunnel.start[j], tunnel.end[j])
                <= 2 * R
                for j in range(n)
            ]
            for i in range(n)
        ]
    )
    expected = {
        t
        for t in itertools.combinations_with_replacement(range(n), 3)
        if len(set(t)) > 1 and all(near[a, b] for a, b in itertools.combinations(t, 2))
    }
    got = candidate_triples(tunnel, R)
    assert len(got) == len(set(got))
    assert set(got) == expected
    assert len(expected) < len(list(itertools.combinations_with_replacement(range(n), 3)))


def test_straight_tunnel_has_six_sets_one_per_cell():
    _, sets, cubes = sets_and_cubes(STRAIGHT, 1)
    assert {(s.cell.walls, s.orientation) for s in sets} == STRAIGHT_SETS
    assert len(sets) == 6
    assert all(len(lo) == 1 for lo, _ in cubes)
    # Every set is one canonical set (sorted walls) with its axes permuted.
    assert len({s.canonical for s in sets}) == 2


def test_straight_tunnel_sets_through_the_facade():
    out, _ = plan_checked(with_mode(STRAIGHT, 5))
    assert {(r.walls, r.orientation) for r in out.sets} == STRAIGHT_SETS
    assert out.stats.cells == 6 and out.stats.convex_sets == 6


@pytest.mark.parametrize("name", ["straight", "paper"])
def test_set_bounds_enclose_every_posture_of_the_set(name):
    req = example(name)
    _, sets, _ = sets_and_cubes(req, 1)
    rng = np.random.default_rng(2)
    inside = 0
    for fset in sets:
        cell = fset.cell
        s = rng.uniform(cell.lower, cell.upper, size=(3000, 3))
        walls = np.broadcast_to(np.array(cell.walls) + 1, s.shape)
        pairs = oracle.posture_pairs(req, s, walls)  # (1,2), (1,3), (2,3)
        o = fset.orientation
        braced = np.all([pairs[:, oracle.PAIR_EXCLUDING[a]] for a in fset.liftable], axis=0)
        member = braced & oracle.is_reachable(req, s, walls)
        inside += int(member.sum())
        assert np.all(s[member] >= fset.lower - 1e-9), (cell.walls, o)
        assert np.all(s[member] <= fset.upper + 1e-9), (cell.walls, o)
    assert inside > 100


@pytest.mark.parametrize("name", ["straight", "paper"])
def test_permuted_sets_are_the_canonical_sets_with_axes_permuted(name):
    req = example(name)
    tunnel, sets, cubes = sets_and_cubes(req, 3)
    canonical = {s.canonical: i for i, s in enumerate(sets) if s.perm == (0, 1, 2)}
    rng = np.random.default_rng(5)
    permuted = [i for i, s in enumerate(sets) if s.perm != (0, 1, 2)]
    assert permuted
    for i in permuted:
        fset = sets[i]
        base = sets[canonical[fset.canonical]]
        perm = list(fset.perm)
        assert fset.cell.walls == tuple(base.cell.walls[p] for p in perm)
        assert perm[fset.orientation] == base.orientation
        np.testing.assert_allclose(fset.lower, base.lower[perm])
        np.testing.assert_allclose(fset.upper, base.upper[perm])
        # Same constraints: pair margins (by excluded limb) agree at permuted points.
        y = rng.uniform(base.cell.lower, base.cell.upper, size=(50, 3))
        x = y[:, perm]
        np.testing.assert_allclose(
            pair_margins(fset.cell, x, x), pair_margins(base.cell, y, y)[:, perm], atol=1e-9
        )
        # Solving the permuted set directly gives cubes as good as the permuted canonical ones.
        lo, hi = solve_cubes(tunnel, fset, R, 3)
        c_lo, c_hi = cubes[canonical[fset.canonical]]
        p_lo, p_hi = c_lo[:, perm], c_hi[:, perm]
        np.testing.assert_allclose(cubes[i][0], p_lo)  # what the pipeline uses for this set
        np.testing.assert_allclose(cubes[i][1], p_hi)
        volume = np.cbrt(np.prod(hi - lo, axis=1)).sum()
        assert volume == pytest.approx(np.cbrt(np.prod(p_hi - p_lo, axis=1)).sum(), rel=1e-5)
        ok = box_liftable(tunnel, fset.cell, R, p_lo, p_hi)
        assert ok[:, list(fset.liftable)].all()
        if name == "paper" and perm[separation_axis(fset)] == separation_axis(base):
            # A unique optimum (the straight tunnel's slabs let cubes slide): the same cubes.
            sep = separation_axis(fset)
            key = np.argsort(lo[:, sep] + hi[:, sep])
            p_key = np.argsort(p_lo[:, sep] + p_hi[:, sep])
            np.testing.assert_allclose(lo[key], p_lo[p_key], atol=0.05)
            np.testing.assert_allclose(hi[key], p_hi[p_key], atol=0.05)


def test_paper_example_cell_counts():
    # Six walls; a cell repeats a wall when two limbs are braced by the third.
    _, sets, _ = sets_and_cubes(example("paper"), 1)
    cells = {s.cell.walls for s in sets}
    assert len(cells) >= 30
    for walls in cells:
        # Sets of one cell exist only when the braced pairs span two walls.
        assert len(set(walls)) >= 2


@pytest.mark.parametrize("name", ["paper", "bend"])
def test_set_bounds_with_the_polygon_memo_are_the_bounds_without(name):
    """The memo of first-pair polygons (shared by one tunnel's cells) changes no set: every
    candidate triple, in every orientation and in every limb order, gives the very same arrays
    (or the same None) with and without it."""
    req = example(name)
    tunnel = tunnel_of(req)
    mu = req["friction"]
    rows: dict = {}
    polygons: dict = {}
    found = looked = 0
    for triple in candidate_triples(tunnel, R):
        for walls in set(itertools.permutations(triple)):
            cell = cell_constraints(tunnel, walls, mu, rows)
            for orientation in range(3):
                looked += 1
                plain = set_bounds(tunnel, cell, orientation, R)
                memo = set_bounds(tunnel, cell, orientation, R, polygons)
                assert (plain is None) == (memo is None), (walls, orientation)
                if plain is not None and memo is not None:
                    found += 1
                    np.testing.assert_array_equal(plain[0], memo[0])
                    np.testing.assert_array_equal(plain[1], memo[1])
    assert found > 10
    assert len(polygons) < looked / 4  # the cells share far fewer polygons than they are


def six_fresh_lps(a_ub, b_ub, lower, upper):
    """The bounding box of {a_ub (s, z) <= b_ub, lower <= s <= upper} the plain way: each of
    the six objectives on a model of its own (no warm start, nothing skipped), or None."""
    from highspy._core import HighsModelStatus, _Highs

    n_rows, n_cols = a_ub.shape
    found = np.empty((2, 3))
    for axis, (side, sign) in itertools.product(range(3), enumerate((1.0, -1.0))):
        highs = _Highs()
        highs.setOptionValue("output_flag", False)
        inf = highs.getInfinity()
        free = np.full(n_cols - 3, inf)
        highs.addVars(n_cols, np.concatenate([lower, -free]), np.concatenate([upper, free]))
        starts = np.arange(0, a_ub.size, n_cols, dtype=np.int32)
        columns = np.tile(np.arange(n_cols, dtype=np.int32), n_rows)
        highs.addRows(n_rows, np.full(n_rows, -inf), b_ub, a_ub.size, starts, columns, a_ub.ravel())
        cost = np.zeros(n_cols)
        cost[axis] = sign
        highs.changeColsCost(n_cols, columns[:n_cols], cost)
        highs.run()
        if highs.getModelStatus() != HighsModelStatus.kOptimal:
            return None
        found[side, axis] = highs.getSolution().col_value[axis]
    return np.maximum(lower, found[0]), np.minimum(upper, found[1])


@pytest.mark.parametrize("name", ["paper", "bend"])
def test_lp_box_skipping_reached_bounds_is_the_six_lps(name):
    """_lp_box (one reused model, objectives skipped once an optimum lies on their bound)
    clamps to the box of six separate LPs, to the LPs' tolerance, with the same emptiness: on
    every sorted candidate triple and orientation, with the walls' whole lengths and with
    random sub-boxes of them (some empty)."""
    from pcg.cells import _lp_box, _set_lp

    req = example(name)
    tunnel = tunnel_of(req)
    rng = np.random.default_rng(7)
    compared = empty = 0
    for triple in candidate_triples(tunnel, R):
        cell = cell_constraints(tunnel, triple, req["friction"], {})
        for orientation in range(3):
            a_ub, b_ub = _set_lp(tunnel, cell, orientation, R)
            lo, hi = cell.lower.astype(float), cell.upper.astype(float)
            cut = np.sort(rng.uniform(lo, hi, size=(2, 3)), axis=0)
            for lower, upper in ((lo, hi), (cut[0], cut[1])):
                expected = six_fresh_lps(a_ub, b_ub, lower, upper)
                box = _lp_box(a_ub, b_ub, lower, upper)
                assert (box is None) == (expected is None), (triple, orientation)
                if box is None or expected is None:
                    empty += 1
                    continue
                compared += 1
                clamped = np.maximum(lower, box[0]), np.minimum(upper, box[1])
                np.testing.assert_allclose(clamped[0], expected[0], rtol=0, atol=1e-7)
                np.testing.assert_allclose(clamped[1], expected[1], rtol=0, atol=1e-7)
    assert compared > 10 and empty > 5
