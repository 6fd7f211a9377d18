"""Step 1.2 (pcg.cubes): maximal cubes inside each convex set, checked by independent means.

- Inside: every corner and random interior points of every cube satisfy the set's two
  equilibria and the reach, by the oracle (tests/plan_checker.py), on the walls of the request.
- Separated: the cubes of a set come in order along one axis the set lets move.
- Maximal: the volume objective equals the optimum of the same program written here from the
  wall geometry (its own friction rows, corners and disc centres, no scaling), and growing a
  single cube leaves the set.
"""

from __future__ import annotations

import functools

import cvxpy as cp
import numpy as np
import plan_checker as oracle
import pytest
from support import sets_and_cubes
from tunnels import R, example

from pcg.cubes import solve_cubes

NAMES = ("straight", "paper", "bend")
CORNERS = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])


@functools.cache
def solved(name: str, p: int):
    return sets_and_cubes(example(name), p)


def corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(k, 8, 3) corners of boxes lo/hi (k, 3)."""
    return np.where(CORNERS[None] == 1, hi[:, None], lo[:, None])


def volume(lo: np.ndarray, hi: np.ndarray) -> float:
    """The paper's normalised volume: the sum of the cubes' geometric means of sides."""
    return float(np.cbrt(np.prod(hi - lo, axis=1)).sum())


def holds(req: dict, walls0, orientation: int, points: np.ndarray) -> np.ndarray:
    """(N,) by the oracle: points (N, 3) on walls0 satisfy the set of ``orientation`` (both
    pairs with the orientation limb in equilibrium, footholds reachable)."""
    walls = np.broadcast_to(np.array(walls0) + 1, points.shape)
    pairs = oracle.posture_pairs(req, points, walls)
    ok = oracle.is_reachable(req, points, walls)
    for limb in range(3):
        if limb != orientation:
            ok &= pairs[:, oracle.PAIR_EXCLUDING[limb]]
    return ok


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("p", [1, 5])
def test_every_cube_lies_inside_its_set(name, p):
    req = example(name)
    geometry = oracle.wall_geometry(req)
    _, sets, cubes = solved(name, p)
    rng = np.random.default_rng(p)
    total = 0
    for fset, (lo, hi) in zip(sets, cubes, strict=True):
        assert lo.shape == hi.shape and lo.shape[0] <= p
        total += lo.shape[0]
        if not lo.size:
            continue
        walls = fset.cell.walls
        for x in range(3):
            w_lo, w_hi = geometry.interval(walls[x])
            assert np.all(lo[:, x] >= w_lo - 1e-9) and np.all(hi[:, x] <= w_hi + 1e-9)
        interior = lo + rng.random((20, *lo.shape)) * (hi - lo)
        inside = np.concatenate([corners(lo, hi).reshape(-1, 3), interior.reshape(-1, 3)])
        assert holds(req, walls, fset.orientation, inside).all(), (walls, fset.orientation)
    assert total > 0


def separated_axes(lo: np.ndarray, hi: np.ndarray, tol: float) -> list[int]:
    """Axes along which each cube's lower face is at or above the previous one's upper face."""
    return [x for x in range(3) if np.all(lo[1:, x] >= hi[:-1, x] - tol)]


@pytest.mark.parametrize("name", NAMES)
def test_cubes_of_one_set_come_in_order_along_a_liftable_axis(name):
    _, sets, cubes = solved(name, 5)
    separated = 0
    for fset, (lo, hi) in zip(sets, cubes, strict=True):
        if lo.shape[0] < 2:
            continue
        axes = separated_axes(lo, hi, 1e-6 * R)
        assert set(axes) - {fset.orientation}, (fset.cell.walls, fset.orientation, lo, hi)
        separated += 1
    assert separated > 0


# ------------------------------------------------------------------------------- maximality


def friction_rows(req: dict, walls0, limb_l: int, limb_m: int) -> list[np.ndarray]:
    """Rows r (4,) over (s_0, s_1, s_2, 1) with r . (s, 1) < 0 iff limbs l, m are braced:
    d = x_m - x_l inside both friction cones, from the request's walls."""
    g = oracle.wall_geometry(req)
    wl, wm = walls0[limb_l], walls0[limb_m]
    base = {w: g.starts[w] - g.offsets[w] * g.tangents[w] for w in (wl, wm)}
    rows = []
    # d = base_m + s_m t_m - base_l - s_l t_l; each cone: |d.t| < mu d.n (n inward).
    for sign_d, w in ((1.0, wl), (-1.0, wm)):
        t, n = g.tangents[w], g.normals[w]
        for sign_t in (1.0, -1.0):
            u = sign_d * (sign_t * t - g.mu * n)  # u . d < 0
            r = np.zeros(4)
            r[limb_m] += u @ g.tangents[wm]
            r[limb_l] -= u @ g.tangents[wl]
            r[3] = u @ (base[wm] - base[wl])
            rows.append(r)
    return rows


def independent_optimum(req: dict, fset, p: int, axis: int | None) -> float:
    """The most normalised volume of p boxes inside the set (boxes separated in order along
    ``axis``), written from the geometry: lo/hi variables in global s, friction rows at each
    box's worst corner, each corner reachable with its own disc centre."""
    g = oracle.wall_geometry(req)
    walls = fset.cell.walls
    o = fset.orientation
    lo, hi = cp.Variable((p, 3)), cp.Variable((p, 3))
    cons = [hi >= lo]
    for x in range(3):
        w_lo, w_hi = g.interval(walls[x])
        cons += [lo[:, x] >= w_lo, hi[:, x] <= w_hi]
    for other in (x for x in range(3) if x != o):
        for r in friction_rows(req, walls, o, other):
            worst = sum(r[x] * (hi[:, x] if r[x] > 0 else lo[:, x]) for x in range(3))
            cons.append(worst + r[3] <= 0)
    base = [g.starts[w] - g.offsets[w] * g.tangents[w] for w in walls]
    for corner in CORNERS:
        z = cp.Variable((p, 2))
        for x in range(3):
            s = hi[:, x] if corner[x] else lo[:, x]
            point = (
                np.ones((p, 1)) @ base[x][None]
                + cp.reshape(s, (p, 1), order="C") @ (g.tangents[walls[x]][None])
            )
            cons.append(cp.norm(point - z, 2, axis=1) <= g.R)
    if axis is not None and p > 1:
        cons.append(lo[1:, axis] >= hi[:-1, axis])
    objective = cp.sum(cp.hstack([cp.geo_mean(hi[q] - lo[q]) for q in range(p)]))
    problem = cp.Problem(cp.Maximize(objective), cons)
    problem.solve(solver=cp.CLARABEL)
    assert problem.status == cp.OPTIMAL, problem.status
    return float(problem.value)


def sample_sets(sets, count: int) -> list[int]:
    return np.linspace(0, len(sets) - 1, min(count, len(sets))).round().astype(int).tolist()


@pytest.mark.parametrize("name", ["straight", "paper", "bend"])
def test_a_single_cube_has_the_optimal_volume(name):
    req = example(name)
    _, sets, cubes = solved(name, 1)
    for i in sample_sets(sets, 8):
        lo, hi = cubes[i]
        best = independent_optimum(req, sets[i], 1, None)
        # Never above the optimum (the cube is feasible for the program written here) and
        # within 0.2% of it (the planner keeps small margins for strictness and certification).
        assert volume(lo, hi) <= best * (1 + 1e-4), (i, volume(lo, hi), best)
        assert volume(lo, hi) >= best * 0.998, (i, volume(lo, hi), best)


def test_several_cubes_have_the_optimal_volume_for_their_order():
    # p = 3: the optimum among boxes separated along the axis the planner's cubes come in.
    req = example("paper")
    _, sets, cubes = solved("paper", 3)
    checked = 0
    for i in sample_sets(sets, 8):
        lo, hi = cubes[i]
        if lo.shape[0] < 3:
            continue
        axis = (set(separated_axes(lo, hi, 1e-6 * R)) - {sets[i].orientation}).pop()
        best = independent_optimum(req, sets[i], 3, axis)
        assert best * 0.998 <= volume(lo, hi) <= best * (1 + 1e-4), (i, volume(lo, hi), best)
        checked += 1
    assert checked >= 4


@pytest.mark.parametrize("name", ["straight", "paper"])
def test_growing_a_single_cube_leaves_its_set(name):
    # p = 1: moving any face outwards by 5% of the side (at least R / 100) leaves the set or
    # the cell, by the oracle.
    req = example(name)
    geometry = oracle.wall_geometry(req)
    _, sets, cubes = solved(name, 1)
    checked = 0
    for fset, (lo, hi) in zip(sets, cubes, strict=True):
        if not lo.size:
            continue
        walls = fset.cell.walls
        grow = np.maximum(0.05 * (hi[0] - lo[0]), 0.01 * R)
        for axis in range(3):
            for side in (0, 1):
                g_lo, g_hi = lo.copy(), hi.copy()
                if side == 0:
                    g_lo[0, axis] -= grow[axis]
                else:
                    g_hi[0, axis] += grow[axis]
                w_lo, w_hi = geometry.interval(walls[axis])
                in_cell = g_lo[0, axis] >= w_lo and g_hi[0, axis] <= w_hi
                in_set = holds(req, walls, fset.orientation, corners(g_lo, g_hi)[0]).all()
                assert not (in_cell and in_set), (walls, fset.orientation, axis, side)
                checked += 1
    assert checked > 0


def test_re_solving_one_program_for_different_sets_is_consistent():
    # Solving set A, then B, then A again on the shared program gives A's cubes again.
    tunnel, sets, _ = solved("paper", 3)
    first, second = sets[0], sets[len(sets) // 2]
    lo_a, hi_a = solve_cubes(tunnel, first, R, 3)
    solve_cubes(tunnel, second, R, 3)
    lo_b, hi_b = solve_cubes(tunnel, first, R, 3)
    np.testing.assert_allclose(lo_a, lo_b, atol=1e-4 * R)
    np.testing.assert_allclose(hi_a, hi_b, atol=1e-4 * R)


def test_more_cubes_cover_more_volume():
    # The normalised volume never drops when p grows (p cubes can copy the p - 1 solution).
    for name in ("straight", "paper"):
        _, _, one = solved(name, 1)
        _, _, five = solved(name, 5)
        for (lo1, hi1), (lo5, hi5) in zip(one, five, strict=True):
            assert volume(lo5, hi5) >= volume(lo1, hi1) * (1 - 1e-3)
