"""Contact c-space constraints: 2-limb equilibrium half-planes and 3-limb reachability.

Limbs are 0, 1, 2. Pairs are indexed by the limb they EXCLUDE: pair 0 = limbs (1, 2),
pair 1 = limbs (0, 2), pair 2 = limbs (0, 1). So the pair left bracing when limb a is lifted is
pair a, and a box lets limb a be lifted (or placed) iff it is reachable and pair a is in
equilibrium over the whole box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .tunnel import Tunnel, wall_triple

PAIR_LIMBS = ((1, 2), (0, 2), (0, 1))
CORNER_SIGNS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)

# Friction inequalities hold strictly; boxes keep this much clearance (times the planning radius
# pcg.validate.planning_radius, R capped at the tunnel diagonal, in s) from the
# boundary so that floating-point evaluation of a corner never lands on it.
EQUILIBRIUM_MARGIN = 1e-6
REACH_MARGIN = 1e-9


def pair_rows(tunnel: Tunnel, wall_l: int, wall_m: int, mu: float) -> np.ndarray:
    """Equilibrium of a limb on ``wall_l`` at s_l with a limb on ``wall_m`` at s_m.

    Returns a (4, 3) array of rows [c_l, c_m, c0] with unit (c_l, c_m): the pair is in strict
    equilibrium iff c_l s_l + c_m s_m + c0 < 0 for all four rows. Two limbs on one wall are never
    in equilibrium; then the rows are infeasible ([0, 0, 1]).
    """
    if wall_l == wall_m:
        return np.tile([0.0, 0.0, 1.0], (4, 1))
    t_i, n_i = tunnel.tangent[wall_l], tunnel.normal[wall_l]
    t_j, n_j = tunnel.tangent[wall_m], tunnel.normal[wall_m]
    # x(s) = p + s t on each wall; d = x_m - x_l must lie inside both (open) friction cones.
    p_i = tunnel.start[wall_l] - tunnel.offset[wall_l] * t_i
    p_j = tunnel.start[wall_m] - tunnel.offset[wall_m] * t_j
    gs = np.array([t_i - mu * n_i, -t_i - mu * n_i, -(t_j - mu * n_j), -(-t_j - mu * n_j)])
    rows = np.stack([-(gs @ t_i), gs @ t_j, gs @ (p_j - p_i)], axis=1)
    return rows / np.linalg.norm(rows[:, :2], axis=1, keepdims=True)


@dataclass(frozen=True)
class CellConstraints:
    """All linear constraints of one cell I_w0 x I_w1 x I_w2 (limb l on wall walls[l]).

    pairs : (3, 4, 4) rows [c0, c1, c2, const] of each pair (indexed by excluded limb) in
    global s; a pair on a single wall has infeasible rows. lower, upper : (3,) cell bounds.
    """

    walls: tuple[int, int, int]
    pairs: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def pair_possible(self, pair: int) -> bool:
        l, m = PAIR_LIMBS[pair]
        return self.walls[l] != self.walls[m]

    def set_rows(self, orientation: int) -> np.ndarray:
        """(8, 4) rows of the convex set whose unliftable limb is ``orientation``."""
        others = [a for a in range(3) if a != orientation]
        return np.concatenate([self.pairs[others[0]], self.pairs[others[1]]])


def cell_constraints(
    tunnel: Tunnel, walls: tuple[int, int, int], mu: float, memo: dict | None = None
) -> CellConstraints:
    """The cell's constraints; ``memo`` (a dict kept by the caller for one tunnel and mu)
    saves recomputing the rows of a wall pair that many cells share."""
    pairs = np.zeros((3, 4, 4))
    for pair, (l, m) in enumerate(PAIR_LIMBS):
        key = (walls[l], walls[m])
        rows = None if memo is None else memo.get(key)
        if rows is None:
            rows = pair_rows(tunnel, walls[l], walls[m], mu)
            if memo is not None:
                memo[key] = rows
        pairs[pair, :, l] = rows[:, 0]
        pairs[pair, :, m] = rows[:, 1]
        pairs[pair, :, 3] = rows[:, 2]
    lower = tunnel.offset[list(walls)].astype(float)
    upper = lower + tunnel.length[list(walls)]
    return CellConstraints(wall_triple(walls), pairs, lower, upper)


def enclosing_radius(points: np.ndarray) -> np.ndarray:
    """Radius of the smallest circle enclosing three points; points (..., 3, 2) -> (...)."""
    p0, p1, p2 = points[..., 0, :], points[..., 1, :], points[..., 2, :]
    a2 = np.sum((p1 - p2) ** 2, axis=-1)
    b2 = np.sum((p0 - p2) ** 2, axis=-1)
    c2 = np.sum((p0 - p1) ** 2, axis=-1)
    return np.sqrt(radius_squared(a2, b2, c2))


def enclosing_centre(points: np.ndarray) -> np.ndarray:
    """Centre of the smallest enclosing circle of three points; (..., 3, 2) -> (..., 2)."""
    p = points
    sides = np.stack(
        [
            np.sum((p[..., 1, :] - p[..., 2, :]) ** 2, -1),
            np.sum((p[..., 0, :] - p[..., 2, :]) ** 2, -1),
            np.sum((p[..., 0, :] - p[..., 1, :]) ** 2, -1),
        ],
        axis=-1,
    )
    longest = np.argmax(sides, axis=-1)
    obtuse = 2.0 * np.max(sides, -1) >= np.sum(sides, -1)
    ends = np.array([[1, 2], [0, 2], [0, 1]])[longest]
    mid = 0.5 * (
        np.take_along_axis(p, ends[..., :1, None], -2)[..., 0, :]
        + np.take_along_axis(p, ends[..., 1:, None], -2)[..., 0, :]
    )
    a, b, c = p[..., 0, :], p[..., 1, :], p[..., 2, :]
    d = 2.0 * (
        a[..., 0] * (b[..., 1] - c[..., 1])
        + b[..., 0] * (c[..., 1] - a[..., 1])
        + c[..., 0] * (a[..., 1] - b[..., 1])
    )
    na, nb, nc = np.sum(a * a, -1), np.sum(b * b, -1), np.sum(c * c, -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = (
            na * (b[..., 1] - c[..., 1])
            + nb * (c[..., 1] - a[..., 1])
            + nc * (a[..., 1] - b[..., 1])
        ) / d
        uy = (
            na * (c[..., 0] - b[..., 0])
            + nb * (a[..., 0] - c[..., 0])
            + nc * (b[..., 0] - a[..., 0])
        ) / d
    return np.where(obtuse[..., None], mid, np.stack([ux, uy], -1))


def limb_points(tunnel: Tunnel, s: np.ndarray, walls: tuple[int, int, int]) -> np.ndarray:
    """Planar footholds of postures s (..., 3) with limb l on wall walls[l] -> (..., 3, 2)."""
    w = np.asarray(walls)
    local = s - tunnel.offset[w]
    return tunnel.start[w] + local[..., None] * tunnel.tangent[w]


def pair_margins(cell: CellConstraints, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Worst-corner value of every pair's rows over boxes lower/upper (N, 3) -> (N, 3 pairs).

    A pair is in strict equilibrium over the whole box iff its value is < 0.
    """
    centre = 0.5 * (lower + upper)
    half = 0.5 * (upper - lower)
    coef = cell.pairs[..., :3]  # (3, 4, 3)
    worst = (
        np.einsum("nk,prk->npr", centre, coef)
        + np.einsum("nk,prk->npr", half, np.abs(coef))
        + cell.pairs[None, :, :, 3]
    )
    # Elementwise maxima: a reduction over an axis of 4 is several times slower (same values).
    return np.maximum(
        np.maximum(worst[..., 0], worst[..., 1]), np.maximum(worst[..., 2], worst[..., 3])
    )


def pair_margin_values(
    rows_l: np.ndarray,
    rows_m: np.ndarray,
    const: np.ndarray,
    lower_l: np.ndarray,
    upper_l: np.ndarray,
    lower_m: np.ndarray,
    upper_m: np.ndarray,
) -> np.ndarray:
    """pair_margins' value of one pair (limbs l < m) from the intervals of its two limbs only:
    rows_l, rows_m, const (4, N) are its rows' coefficients on limb l, on limb m and constant,
    lower_l/upper_l, lower_m/upper_m (N,) the limbs' intervals -> (N,).

    A pair's rows have a zero coefficient on the excluded limb, so the value depends on the two
    intervals only. The arithmetic is pair_margins' term for term (centre terms summed in axis
    order, the excluded axis adding an exact 0; then the half-width terms; then the constant;
    the maximum over rows is exact in any order), so it is the very float pair_margins gives
    for any box with these two intervals (tests/pcg/test_grid_tables.py checks it)."""
    centre_l, half_l = 0.5 * (lower_l + upper_l), 0.5 * (upper_l - lower_l)
    centre_m, half_m = 0.5 * (lower_m + upper_m), 0.5 * (upper_m - lower_m)
    # The arguments may also broadcast (limb l's intervals down, limb m's across: a table).
    worst = np.full(np.broadcast_shapes(np.shape(centre_l), np.shape(centre_m)), -np.inf)
    for r in range(4):
        value = (rows_l[r] * centre_l + rows_m[r] * centre_m) + (
            half_l * np.abs(rows_l[r]) + half_m * np.abs(rows_m[r])
        )
        np.maximum(worst, value + const[r], out=worst)
    return worst


def radius_squared(a2: np.ndarray, b2: np.ndarray, c2: np.ndarray) -> np.ndarray:
    """Squared smallest-enclosing-circle radius of a triangle from its squared sides."""
    longest = np.maximum(np.maximum(a2, b2), c2)
    total = a2 + b2 + c2
    area16 = 2.0 * (a2 * b2 + b2 * c2 + c2 * a2) - (a2 * a2 + b2 * b2 + c2 * c2)
    with np.errstate(divide="ignore", invalid="ignore"):
        circum = a2 * b2 * c2 / area16
    # Obtuse, right or degenerate: the longest side is a diameter.
    return np.where(2.0 * longest >= total, 0.25 * longest, circum)


def limb_corner_points(
    tunnel: Tunnel, walls: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Planar x and y (N, 2) of the lower and upper end points of N intervals, interval i on
    wall walls[i]."""
    local = np.stack([lower, upper], axis=-1) - tunnel.offset[walls][:, None]
    start, tangent = tunnel.start[walls], tunnel.tangent[walls]
    x = start[:, None, 0] + local * tangent[:, None, 0]
    y = start[:, None, 1] + local * tangent[:, None, 1]
    return x, y


def corner_distances_of_points(
    points_l: tuple[np.ndarray, np.ndarray], points_m: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """Squared distances (N, 2, 2) between the end points (limb_corner_points, (N, 2) each)
    of limb l and of limb m."""
    (xl, yl), (xm, ym) = points_l, points_m
    dx = xl[:, :, None] - xm[:, None, :]
    dy = yl[:, :, None] - ym[:, None, :]
    return dx * dx + dy * dy


def _corner_distances(
    tunnel: Tunnel, walls: tuple[int, int, int], lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Squared distances (N, 2, 2) between the two corner points (lower, upper end) of limbs
    0-1, 0-2 and 1-2 of each box."""
    n = lower.shape[0]
    points = [
        limb_corner_points(tunnel, np.full(n, walls[x]), lower[:, x], upper[:, x]) for x in range(3)
    ]
    return (
        corner_distances_of_points(points[0], points[1]),
        corner_distances_of_points(points[0], points[2]),
        corner_distances_of_points(points[1], points[2]),
    )


def worst_radius_squared(d01: np.ndarray, d02: np.ndarray, d12: np.ndarray) -> np.ndarray:
    worst = np.zeros(d01.shape[0])
    for i in (0, 1):
        for j in (0, 1):
            for k in (0, 1):
                r2 = radius_squared(d12[:, j, k], d02[:, i, k], d01[:, i, j])
                worst = np.maximum(worst, r2)
    return worst


def box_reach_radius(
    tunnel: Tunnel, walls: tuple[int, int, int], lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """Largest enclosing radius over the 8 corners of each box (N, 3) -> (N,).

    Reachability of a box is convex in s, so its corners decide it. Each limb has two corner
    points per box; the radius needs only the squared distances between them.
    """
    return np.sqrt(worst_radius_squared(*_corner_distances(tunnel, walls, lower, upper)))


# What a box's longest corner distance d says of its reach (reach_bound).
REACH_SURE, REACH_OPEN, REACH_NEVER = 0, 1, 2


def reach_bound(longest2: np.ndarray, limit: float) -> np.ndarray:
    """(N,) uint8 from squared longest corner distances: REACH_SURE where every corner
    triangle's enclosing radius is <= limit (it is at most d / sqrt(3)), REACH_NEVER where some
    is > limit (the longest side's triangle has radius >= d / 2), REACH_OPEN between. The
    bounds keep a relative 1e-12 of slack so rounding never decides a box the exact radius
    would decide otherwise.

    d is a maximum over the pairs of limbs, so the bound of a box is the largest of its pairs'
    bounds (what the grid's pair tables use)."""
    limit2 = limit * limit
    bound = np.full(np.shape(longest2), REACH_OPEN, np.uint8)
    bound[longest2 <= 3.0 * limit2 * (1 - 1e-12)] = REACH_SURE
    bound[longest2 > 4.0 * limit2 * (1 + 1e-12)] = REACH_NEVER
    return bound


def boxes_within_reach(
    tunnel: Tunnel,
    walls: tuple[int, int, int],
    lower: np.ndarray,
    upper: np.ndarray,
    limit: float,
) -> np.ndarray:
    """(N,) bool: box_reach_radius(...) <= limit, computing the exact radius only where the
    corners' longest distance d leaves it open (a triangle's enclosing radius lies in
    [d / 2, d / sqrt(3)])."""
    d01, d02, d12 = _corner_distances(tunnel, walls, lower, upper)
    longest = d01[:, 0, 0].copy()
    for d in (d01, d02, d12):
        for i in (0, 1):
            for j in (0, 1):
                np.maximum(longest, d[:, i, j], out=longest)
    bound = reach_bound(longest, limit)
    ok = bound == REACH_SURE
    open_ = bound == REACH_OPEN
    if open_.any():
        exact = np.sqrt(worst_radius_squared(d01[open_], d02[open_], d12[open_])) <= limit
        ok[open_] = exact
    return ok


def box_liftable(
    tunnel: Tunnel, cell: CellConstraints, radius: float, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """(N, 3) bool: limb a may be lifted from / placed into every posture of each box."""
    margin = EQUILIBRIUM_MARGIN * radius
    pairs_ok = pair_margins(cell, lower, upper) < -margin
    reach_ok = boxes_within_reach(tunnel, cell.walls, lower, upper, radius * (1 - REACH_MARGIN))
    return pairs_ok & reach_ok[:, None]


def posture_pairs(
    tunnel: Tunnel, s: np.ndarray, walls: tuple[int, int, int], mu: float, radius: float
) -> np.ndarray:
    """(3,) bool: which pairs (by excluded limb) of one posture are in strict equilibrium."""
    cell = cell_constraints(tunnel, walls, mu)
    point = np.asarray(s, float)[None]
    return pair_margins(cell, point, point)[0] < -EQUILIBRIUM_MARGIN * radius
