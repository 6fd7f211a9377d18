"""Unit tests of the outer cover's pieces (pcg.outer, pcg.certify); the soundness of its bounds
and proofs against every mode and the brute-force reference is tests/pcg/test_certify.py.

The fast pieces (the pair test over many wall pairs at once, the refined level built from
distinct parent pairs, the cover's own breadth-first search) are held against the
straightforward formulas they replace: one wall pair at a time, every child of every parent
tested on its own, and pcg.fibres.search_fibres."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from support import run
from tunnels import corridor, example, winding_centre

from pcg.certify import CoverProblem, build_level, search_both_ways
from pcg.fibres import search_fibres
from pcg.grid import GridBoxes
from pcg.outer import (
    CHILD_BITS,
    _reach_ok,
    _slack_threshold,
    cell_counts,
    cover_cells,
    pair_possible,
    pair_slack,
    refined_boxes,
)
from pcg.tunnel import build_tunnel
from pcg.validate import validate
from schemas.convert import request_to_input
from schemas.request import PlanRequest


def _slack(tunnel, mu, wi, wj, ui, vi):
    n = ui.shape[0]
    return pair_slack(tunnel, mu, np.full(n, wi), np.full(n, wj), ui, vi)


def reference_pair_slack(tunnel, mu: float, wi: int, wj: int, ui, vi) -> np.ndarray:
    """The pair test's LP by vertex enumeration for one wall pair, as pcg.outer had it."""
    t_i, n_i = tunnel.tangent[wi], tunnel.normal[wi]
    t_j, n_j = tunnel.tangent[wj], tunnel.normal[wj]
    g = np.array([t_i - mu * n_i, -t_i - mu * n_i, t_j + mu * n_j, -t_j + mu * n_j])
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    alpha, beta = -(g @ t_i), g @ t_j
    gamma = g @ (tunnel.start[wj] - tunnel.start[wi])
    u0, u1, v0, v1 = ui[:, 0:1], ui[:, 1:2], vi[:, 0:1], vi[:, 1:2]
    cu, cv = [u0, u1, u0, u1], [v0, v0, v1, v1]
    with np.errstate(divide="ignore", invalid="ignore"):
        for k, m in itertools.combinations(range(4), 2):
            da, db, dg = alpha[k] - alpha[m], beta[k] - beta[m], gamma[k] - gamma[m]
            for u in (u0, u1):
                cu.append(u)
                cv.append(-(dg + da * u) / db)
            for v in (v0, v1):
                cu.append(-(dg + db * v) / da)
                cv.append(v)
        for k, m, q in itertools.combinations(range(4), 3):
            a = np.array(
                [[alpha[k] - alpha[m], beta[k] - beta[m]], [alpha[k] - alpha[q], beta[k] - beta[q]]]
            )
            rhs = -np.array([gamma[k] - gamma[m], gamma[k] - gamma[q]])
            det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
            cu.append(np.broadcast_to((rhs[0] * a[1, 1] - rhs[1] * a[0, 1]) / det, u0.shape))
            cv.append(np.broadcast_to((a[0, 0] * rhs[1] - a[1, 0] * rhs[0]) / det, v0.shape))
    u = np.clip(np.nan_to_num(np.concatenate(cu, axis=1), nan=0.0), u0, u1)
    v = np.clip(np.nan_to_num(np.concatenate(cv, axis=1), nan=0.0), v0, v1)
    values = alpha[:, None, None] * u + beta[:, None, None] * v + gamma[:, None, None]
    return (-values.max(axis=0)).max(axis=1)


def cover_problem(req: dict) -> CoverProblem:
    problem = request_to_input(PlanRequest.model_validate(req), workers=1)
    tunnel, ends = validate(problem)
    return CoverProblem.of(tunnel, ends, problem)


def test_two_feet_on_one_wall_and_a_closed_vertex_are_never_braced():
    # Walls 1 -> 2 meet at a right-angle vertex: there d = 0, which every friction inequality
    # satisfies with equality; the exact pair test must decide from the directions d can take
    # (the sector between the walls), which meet both cones only for mu > tan 45 deg = 1.
    tunnel = build_tunnel(np.array([[[0, 100], [0, 0]], [[0, 0], [100, 0]]], float))
    near_vertex = (np.array([[90.0, 100.0]]), np.array([[0.0, 10.0]]))  # both touch (0, 0)
    assert _slack(tunnel, 0.5, 0, 1, *near_vertex)[0] <= 1e-12
    assert _slack(tunnel, 2.0, 0, 1, *near_vertex)[0] > 1e-3
    # Away from the vertex with mu = 0.5 the pair is still not braced (d along 45 degrees).
    assert _slack(tunnel, 0.5, 0, 1, np.array([[50.0, 60.0]]), np.array([[40.0, 50.0]]))[0] <= 1e-12
    # The start footholds become point cells after every wall's regular cells.
    cells = cover_cells(tunnel, cell_counts(tunnel, 25.0), np.array([10.0, 20.0, 150.0]), [0, 0, 1])
    assert cells.regular[:-3].all() and not cells.regular[-3:].any()
    assert np.all(cells.upper[:-3] - cells.lower[:-3] <= 25.0 + 1e-9)


@pytest.mark.parametrize("mu", [0.3, 0.5, 1.2])
def test_the_pair_test_over_many_wall_pairs_is_the_one_wall_pair_formula(mu):
    # Random rectangles on every pair of the paper example's walls (some points, some touching
    # a wall's ends): the same best slack and the same decision as one wall pair at a time.
    tunnel = cover_problem(example("paper")).tunnel
    rng = np.random.default_rng(7)
    n = 6000
    wi, wj = rng.integers(0, tunnel.n_walls, (2, n))
    ends = []
    for w in (wi, wj):
        x = rng.uniform(-0.2, 1.2, (n, 2)) * tunnel.length[w, None]
        x = np.sort(np.clip(x, 0.0, tunnel.length[w, None]), axis=1)
        x[::7, 1] = x[::7, 0]  # point cells
        ends.append(x)
    ui, vi = ends
    fast = pair_slack(tunnel, mu, wi, wj, ui, vi)
    slow = np.empty(n)
    for a, b in {(int(a), int(b)) for a, b in zip(wi, wj, strict=True)}:
        rows = np.flatnonzero((wi == a) & (wj == b))
        slow[rows] = reference_pair_slack(tunnel, mu, a, b, ui[rows], vi[rows])
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-9)
    threshold = _slack_threshold(mu, 60.0)
    assert np.array_equal(fast > threshold, slow > threshold)
    assert 0.05 < np.mean(fast > threshold) < 0.95  # both decisions are exercised


WIDE = corridor(winding_centre([300], []), [100, 100])  # R = 60: some triples are out of reach


def test_level_0_is_every_triple_of_cells_tested_on_its_own():
    problem = cover_problem(WIDE)
    level0 = build_level(problem, None, None, 10**7)
    cells = level0.cells
    n = cells.lower.shape[0]
    allowed = [
        np.flatnonzero(cells.regular | (np.arange(n) == cells.point_cell[a])) for a in range(3)
    ]
    index = np.stack(np.meshgrid(*allowed, indexing="ij"), axis=-1).reshape(-1, 3)
    liftable = np.stack(
        [
            pair_possible(
                problem.tunnel, problem.mu, problem.radius, cells, index[:, l], index[:, m]
            )
            for l, m in ((1, 2), (0, 2), (0, 1))
        ],
        axis=1,
    )
    index, liftable = index[liftable.sum(axis=1) >= 2], liftable[liftable.sum(axis=1) >= 2]
    reach = _reach_ok(problem.tunnel, cells, problem.radius, index)
    assert 0 < reach.mean() < 1
    expected = {tuple(b): tuple(f) for b, f in zip(index[reach], liftable[reach], strict=True)}
    got = {tuple(b): tuple(f) for b, f in zip(level0.grid.index, level0.grid.liftable, strict=True)}
    assert len(got) == level0.boxes > 1000 and got == expected


def brute_force_children(problem: CoverProblem, cells, parents, coarse_regular: int):
    """Every child of every parent tested on its own: index (M, 3) and liftable (M, 3), and
    how many children the reach test dropped."""
    g = coarse_regular
    children = []
    for parent in parents:
        for bits in CHILD_BITS:
            if not any(c >= g and b for c, b in zip(parent, bits, strict=True)):
                children.append(np.where(parent < g, 2 * parent + bits, parent + g))
    index = np.array(children)  # a point cell has one child
    liftable = np.stack(
        [
            pair_possible(
                problem.tunnel, problem.mu, problem.radius, cells, index[:, l], index[:, m]
            )
            for l, m in ((1, 2), (0, 2), (0, 1))
        ],
        axis=1,
    )
    braced = liftable.sum(axis=1) >= 2
    index, liftable = index[braced], liftable[braced]
    reach = _reach_ok(problem.tunnel, cells, problem.radius, index)
    return index[reach], liftable[reach], int((~reach).sum())


def test_the_refined_level_is_every_child_tested_on_its_own():
    problem = cover_problem(WIDE)
    level0 = build_level(problem, None, None, 10**7)
    parents = level0.grid.index
    counts = level0.counts * 2
    cells = cover_cells(problem.tunnel, counts, problem.start, problem.start_walls)
    g = int(level0.counts.sum())
    fast = refined_boxes(problem.tunnel, problem.mu, problem.radius, cells, parents, g)
    index, liftable, out_of_reach = brute_force_children(problem, cells, parents, g)
    assert len(index) > 500 and out_of_reach > 0
    assert np.array_equal(fast.index, index) and np.array_equal(fast.liftable, liftable)


def test_the_cover_search_gives_the_fibre_search_distances():
    problem = cover_problem(example("paper"))
    level = build_level(problem, build_level(problem, None, 19, 10**7), 19, 10**7)
    boxes, cells = level.grid, level.cells
    bound, from_start, to_target = search_both_ways(
        boxes, cells, problem.target, problem.target_walls
    )
    grid = GridBoxes(
        boxes.index,
        cells.lower[boxes.index],
        cells.upper[boxes.index],
        boxes.liftable,
        cells.wall[boxes.index],
    )
    never = np.zeros(boxes.liftable.shape, bool)
    is_start = np.flatnonzero(np.all(boxes.index == cells.point_cell[None], axis=1))
    forward = search_fibres(grid, is_start, never, boxes.liftable & cells.regular[boxes.index])
    tol = 1e-9 * (1.0 + np.abs(problem.target))
    inside = (grid.lower - tol <= problem.target) & (problem.target <= grid.upper + tol)
    backward = search_fibres(grid, np.flatnonzero(inside.all(axis=1)), never, boxes.liftable)
    assert np.array_equal(from_start, forward.depth) and np.array_equal(to_target, backward.depth)
    assert bound == level.lower_bound == 15
    assert (from_start >= 0).mean() > 0.5 and (to_target >= 0).mean() > 0.5


def test_a_time_budget_stops_the_refinement_with_a_valid_bound():
    # "optimal" would refine the paper example's cover to millions of boxes; one second of
    # budget past planning must stop it, keeping the best bound proven so far.
    out, _ = run(example("paper"), certify="optimal", time_budget=1.0)
    assert out.status == "found" and not out.certificate.optimal
    assert out.stats.detail["cover_stopped"] == "time_budget"
    assert 0 < out.certificate.lower_bound < out.exchanges
