"""The outer cover: boxes that MAY hold a feasible posture, for lower bounds and proofs of no path.

The planner's boxes lie inside the feasible postures F, so a gait found in them is real, but
"none found" proves nothing. This module covers F from outside: every wall is cut into cells of
at most ``h``, and a box (one cell per limb) is kept unless a sound test shows it holds no
feasible posture. The same moves are searched (lifting limb a moves along axis a between boxes
that share the other two cells, allowed when those two limbs may be braced there), so:

- every real gait maps to a path of the cover with no more moves (each posture to the box of
  its cells), hence the fewest moves from S to T in the cover is a lower bound on every gait;
- if S and T are disconnected in the cover, no gait exists.

The model bounded is the checker's: a posture is feasible when its footholds fit in a disc of
radius R (1 + 1e-9) and two distinct limb pairs are in strict equilibrium with a slack of
1e-9 R in the cone form mu d.n - |d.t| (every planner mode keeps more than that).

Tests, all sound (they never drop a box holding a feasible posture):
- pair (two cells): exact. d = x_m - x_l is affine in the two wall positions, the friction
  conditions are four linear inequalities in d, and the best common slack over the cell
  rectangle is a two-variable LP solved by enumerating its candidate vertices. So d = 0 (two
  cells meeting at a wall vertex) is decided by the directions d takes there, and two feet on
  one wall are never braced. Cells further apart than 2R are never paired.
- reach (three cells): the smallest enclosing radius is 1-Lipschitz in the footholds, so the
  radius of the cell centres minus the largest half cell length must not exceed R.
The start footholds are extra point cells, as in the planner's grid: a limb that has not moved
stays exactly at its start foothold and is never placed back into a point cell.

A finer level doubles every wall's cells, so each cell splits into two children, and is built
from the boxes of the level before that can lie on a short enough gait (pcg.certify): each
such box's 8 children are tested, instead of every triple of cells.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .constraints import radius_squared
from .runs import run_products
from .tunnel import Tunnel, segment_distances

CHECKER_SLACK = 1e-9  # the model's equilibrium slack and reach tolerance, times R
_ROW_PAIRS = list(itertools.combinations(range(4), 2))
_ROW_TRIPLES = list(itertools.combinations(range(4), 3))
_BOX_CHUNK = 500_000
BOX_INDEX = np.int32  # cell indices of the cover's boxes (a level has far fewer cells)
_PAIR_CHUNK = 16_384  # pair tests at a time (4 MB per array of their 32 candidates)


@dataclass(frozen=True)
class CoverCells:
    """Cells of the cover: regular cells of every wall, then one point cell per limb (its
    start foothold). lower/upper : (C,) global s; wall : (C,) 0-based; regular : (C,) bool."""

    lower: np.ndarray
    upper: np.ndarray
    wall: np.ndarray
    regular: np.ndarray

    @property
    def point_cell(self) -> np.ndarray:
        """(3,) index of each limb's point cell."""
        return np.arange(self.lower.shape[0] - 3, self.lower.shape[0])


def cell_counts(tunnel: Tunnel, h: float) -> np.ndarray:
    """(n_walls,) cells per wall for cells of at most ``h``."""
    return np.maximum(1, np.ceil(tunnel.length / h - 1e-9)).astype(np.int64)


def cover_cells(
    tunnel: Tunnel, counts: np.ndarray, start: np.ndarray, start_walls: np.ndarray
) -> CoverCells:
    """``counts[w]`` equal cells on every wall w, plus the three start point cells."""
    lows, highs, walls = [], [], []
    for w in range(tunnel.n_walls):
        n = int(counts[w])
        edges = tunnel.offset[w] + np.linspace(0.0, float(tunnel.length[w]), n + 1)
        lows.append(edges[:-1])
        highs.append(edges[1:])
        walls.append(np.full(n, w))
    lower = np.concatenate(lows + [np.asarray(start, float)])
    upper = np.concatenate(highs + [np.asarray(start, float)])
    wall = np.concatenate(walls + [np.asarray(start_walls, int)])
    regular = np.ones(lower.shape[0], bool)
    regular[-3:] = False
    return CoverCells(lower, upper, wall, regular)


def _wall_pair_rows(
    tunnel: Tunnel, mu: float, wi: np.ndarray, wj: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The four friction rows of limb pairs on walls (wi[k], wj[k]), as affine functions of
    the two local positions: g_r.d = alpha[k, r] u + beta[k, r] v + gamma[k, r] (K, 4) each,
    with d = (P_j + v t_j) - (P_i + u t_i) and g_r normalised."""
    t_i, n_i = tunnel.tangent[wi], tunnel.normal[wi]
    t_j, n_j = tunnel.tangent[wj], tunnel.normal[wj]
    g = np.stack([t_i - mu * n_i, -t_i - mu * n_i, t_j + mu * n_j, -t_j + mu * n_j], axis=1)
    g /= np.linalg.norm(g, axis=2, keepdims=True)
    offset = tunnel.start[wj] - tunnel.start[wi]
    alpha = -(g[..., 0] * t_i[:, None, 0] + g[..., 1] * t_i[:, None, 1])
    beta = g[..., 0] * t_j[:, None, 0] + g[..., 1] * t_j[:, None, 1]
    gamma = g[..., 0] * offset[:, None, 0] + g[..., 1] * offset[:, None, 1]
    return alpha, beta, gamma


def pair_slack(
    tunnel: Tunnel, mu: float, wi: np.ndarray, wj: np.ndarray, ui: np.ndarray, vi: np.ndarray
) -> np.ndarray:
    """Best common slack of the four friction inequalities over cell rectangles.

    wi, wj (N,) the walls of limbs l and m; ui (N, 2) local [lo, hi] positions of l on wall
    wi, vi (N, 2) of m on wj. Returns (N,) max over the rectangle of min_r -g_r.d / |g_r|
    (plane units): the pair can be braced somewhere in the rectangle with slack > x iff the
    value is > x.

    The maximum of a minimum of four affine functions over a rectangle (a two-variable LP) is
    at a vertex of the LP: a corner, a point of an edge where two rows are equal, or a point
    where three rows are equal. Every candidate is clipped into the rectangle (a clipped or
    undefined candidate is still a point of it, so the maximum over candidates never exceeds
    the true one, and it includes every defined vertex). Rows are handled in chunks of
    _PAIR_CHUNK, each row with its own walls' coefficients.
    """
    wi, wj = np.asarray(wi, np.int64), np.asarray(wj, np.int64)
    out = np.empty(wi.shape[0])
    for c in range(0, wi.shape[0], _PAIR_CHUNK):
        part = slice(c, c + _PAIR_CHUNK)
        alpha, beta, gamma = _wall_pair_rows(tunnel, mu, wi[part], wj[part])
        out[part] = _rectangle_slack(alpha, beta, gamma, ui[part], vi[part])
    return out


def _rectangle_slack(
    alpha: np.ndarray, beta: np.ndarray, gamma: np.ndarray, ui: np.ndarray, vi: np.ndarray
) -> np.ndarray:
    """pair_slack of rows with coefficients alpha, beta, gamma (N, 4) and rectangles (N, 2)."""
    u0, u1, v0, v1 = ui[:, 0:1], ui[:, 1:2], vi[:, 0:1], vi[:, 1:2]
    cu = [u0, u1, u0, u1]
    cv = [v0, v0, v1, v1]
    with np.errstate(divide="ignore", invalid="ignore"):
        for k, m in _ROW_PAIRS:
            da = (alpha[:, k] - alpha[:, m])[:, None]
            db = (beta[:, k] - beta[:, m])[:, None]
            dg = (gamma[:, k] - gamma[:, m])[:, None]
            for u in (u0, u1):
                cu.append(u)
                cv.append(-(dg + da * u) / db)
            for v in (v0, v1):
                cu.append(-(dg + db * v) / da)
                cv.append(v)
        for k, m, q in _ROW_TRIPLES:
            a00, a01 = alpha[:, k] - alpha[:, m], beta[:, k] - beta[:, m]
            a10, a11 = alpha[:, k] - alpha[:, q], beta[:, k] - beta[:, q]
            r0, r1 = -(gamma[:, k] - gamma[:, m]), -(gamma[:, k] - gamma[:, q])
            det = a00 * a11 - a01 * a10
            cu.append(((r0 * a11 - r1 * a01) / det)[:, None])
            cv.append(((a00 * r1 - a10 * r0) / det)[:, None])
    u = np.clip(np.nan_to_num(np.concatenate(cu, axis=1), nan=0.0), u0, u1)
    v = np.clip(np.nan_to_num(np.concatenate(cv, axis=1), nan=0.0), v0, v1)
    worst = alpha[:, 0:1] * u + beta[:, 0:1] * v + gamma[:, 0:1]
    for r in range(1, 4):
        np.maximum(
            worst, alpha[:, r : r + 1] * u + beta[:, r : r + 1] * v + gamma[:, r : r + 1], out=worst
        )
    return -worst.min(axis=1)


def _slack_threshold(mu: float, radius: float) -> float:
    """Slack a pair must exceed: a tenth of the model's 1e-9 R in units of the normalised rows
    (the checker's mu d.n - |d.t| > 1e-9 R is g.d < -1e-9 R / sqrt(1 + mu^2) per row)."""
    return 0.1 * CHECKER_SLACK * radius / float(np.sqrt(1.0 + mu * mu))


def pair_possible(
    tunnel: Tunnel,
    mu: float,
    radius: float,
    cells: CoverCells,
    left: np.ndarray,
    right: np.ndarray,
) -> np.ndarray:
    """(P,) bool: cells ``left[i]`` and ``right[i]`` may hold a braced limb pair: different
    walls, within 2R of each other, and a positive best slack over their rectangle. Symmetric
    in the two cells (the lower wall is put first)."""
    left, right = np.asarray(left, np.int64), np.asarray(right, np.int64)
    ok = np.zeros(left.shape[0], bool)
    wl, wr = cells.wall[left], cells.wall[right]
    swap = wl > wr
    lo_c, hi_c = np.where(swap, right, left), np.where(swap, left, right)
    wi, wj = np.minimum(wl, wr), np.maximum(wl, wr)
    local_lo = cells.lower - tunnel.offset[cells.wall]
    local_hi = cells.upper - tunnel.offset[cells.wall]
    mid = (
        tunnel.start[cells.wall]
        + (0.5 * (local_lo + local_hi))[:, None] * tunnel.tangent[cells.wall]
    )
    half = 0.5 * (local_hi - local_lo)
    gap = np.linalg.norm(mid[lo_c] - mid[hi_c], axis=-1) - half[lo_c] - half[hi_c]
    rows = np.flatnonzero((wi != wj) & (gap <= 2.0 * radius * (1 + CHECKER_SLACK)))
    ci, cj = lo_c[rows], hi_c[rows]
    ui = np.stack([local_lo[ci], local_hi[ci]], axis=1)
    vi = np.stack([local_lo[cj], local_hi[cj]], axis=1)
    slack = pair_slack(tunnel, mu, wi[rows], wj[rows], ui, vi)
    ok[rows] = slack > _slack_threshold(mu, radius)
    return ok


def pair_relation(tunnel: Tunnel, mu: float, radius: float, cells: CoverCells) -> np.ndarray:
    """(P, 2) every cell pair (on different walls) that may be braced."""
    near = segment_distances(tunnel) <= 2.0 * radius * (1 + CHECKER_SLACK)
    by_wall = [np.flatnonzero(cells.wall == w) for w in range(tunnel.n_walls)]
    left, right = [], []
    for wi in range(tunnel.n_walls):
        for wj in range(wi + 1, tunnel.n_walls):
            if near[wi, wj] and by_wall[wi].size and by_wall[wj].size:
                left.append(np.repeat(by_wall[wi], by_wall[wj].size))
                right.append(np.tile(by_wall[wj], by_wall[wi].size))
    if not left:
        return np.empty((0, 2), np.int64)
    pairs = np.stack([np.concatenate(left), np.concatenate(right)], axis=1)
    return pairs[pair_possible(tunnel, mu, radius, cells, pairs[:, 0], pairs[:, 1])]


def _csr(pairs: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    both = np.concatenate([pairs, pairs[:, ::-1]])
    order = np.lexsort((both[:, 1], both[:, 0]))
    both = both[order]
    indptr = np.searchsorted(both[:, 0], np.arange(n + 1))
    return indptr, both[:, 1]


def _cell_centres(tunnel: Tunnel, cells: CoverCells) -> tuple[np.ndarray, np.ndarray]:
    """Planar centres (C, 2) and half lengths (C,) of the cells."""
    local = 0.5 * (cells.lower + cells.upper) - tunnel.offset[cells.wall]
    mid = tunnel.start[cells.wall] + local[:, None] * tunnel.tangent[cells.wall]
    return mid, 0.5 * (cells.upper - cells.lower)


def _centre_radius(p: np.ndarray) -> np.ndarray:
    """(K,) smallest enclosing radius of three points p (K, 3, 2): the boxes' cell centres."""
    a2, b2, c2 = (
        np.einsum("ij,ij->i", d, d)
        for d in (p[:, 1] - p[:, 2], p[:, 0] - p[:, 2], p[:, 0] - p[:, 1])
    )
    return np.sqrt(np.maximum(radius_squared(a2, b2, c2), 0.0))


def _reach_limit(radius: float) -> float:
    return radius * (1 + CHECKER_SLACK) + 1e-12 * radius


def _reach_ok(tunnel: Tunnel, cells: CoverCells, radius: float, idx: np.ndarray) -> np.ndarray:
    """(M,) bool: the three cells may hold footholds within reach (1-Lipschitz radius test),
    computed in chunks of _BOX_CHUNK boxes."""
    mid, half = _cell_centres(tunnel, cells)
    limit = _reach_limit(radius)
    ok = np.empty(idx.shape[0], bool)
    for c in range(0, idx.shape[0], _BOX_CHUNK):
        chunk = idx[c : c + _BOX_CHUNK]
        ok[c : c + _BOX_CHUNK] = _centre_radius(mid[chunk]) - half[chunk].max(axis=1) <= limit
    return ok


def count_boxes(indptr: np.ndarray) -> int:
    """Upper bound on the boxes the cover enumerates (before the reach test)."""
    degree = np.diff(indptr)
    return int(3 * np.sum(degree.astype(np.int64) ** 2))


@dataclass
class CoverBoxes:
    """The boxes of one cover level: cell indices (M, 3) int32 into its CoverCells, and
    liftable (M, 3) bool: limb a may be lifted (the other two cells may be braced). Their
    intervals and walls are the cells' (``cells.lower[index]``), not stored per box."""

    index: np.ndarray
    liftable: np.ndarray


def enumerate_cover(
    tunnel: Tunnel,
    cells: CoverCells,
    radius: float,
    indptr: np.ndarray,
    neighbours: np.ndarray,
) -> CoverBoxes:
    """Every box (one cell per limb) with two pairs that may be braced and possible reach."""
    n = cells.lower.shape[0]
    points = cells.point_cell
    axis_ok = np.tile(cells.regular[:, None], (1, 3))
    axis_ok[points, np.arange(3)] = True  # limb a may use its own point cell
    owner = np.repeat(np.arange(n), np.diff(indptr))
    # Each axis's neighbours of every cell, those allowed on that axis: a CSR each.
    allowed = []
    for a in range(3):
        keep = axis_ok[neighbours, a]
        allowed.append((np.searchsorted(owner[keep], np.arange(n + 1)), neighbours[keep]))
    parts = []
    for o in range(3):
        a, b = [x for x in range(3) if x != o]
        (ptr_a, nb_a), (ptr_b, nb_b) = allowed[a], allowed[b]
        centre = np.flatnonzero(axis_ok[:, o])
        # Centre c's boxes: every allowed neighbour on a (slow) with every one on b (fast).
        c_of, cell_a, cell_b = run_products(ptr_a, nb_a, ptr_b, nb_b, centre)
        idx = np.empty((c_of.shape[0], 3), dtype=np.int64)
        idx[:, o] = centre[c_of]
        idx[:, a] = cell_a
        idx[:, b] = cell_b
        parts.append(idx)
    idx = np.concatenate(parts)
    if not idx.shape[0]:
        return CoverBoxes(np.empty((0, 3), BOX_INDEX), np.empty((0, 3), bool))
    keys = (idx[:, 0] * n + idx[:, 1]) * n + idx[:, 2]
    _, first = np.unique(keys, return_index=True)
    idx = idx[np.sort(first)]
    idx = idx[_reach_ok(tunnel, cells, radius, idx)]
    pair_keys = np.sort(neighbours.astype(np.int64) + n * np.repeat(np.arange(n), np.diff(indptr)))
    liftable = np.empty(idx.shape, bool)
    for x in range(3):
        l, m = [y for y in range(3) if y != x]
        key = idx[:, l] * n + idx[:, m]
        if not pair_keys.size:
            liftable[:, x] = False
            continue
        pos = np.minimum(np.searchsorted(pair_keys, key), pair_keys.size - 1)
        liftable[:, x] = pair_keys[pos] == key
    return CoverBoxes(idx.astype(BOX_INDEX), liftable)


CHILD_BITS = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], np.int64)
# Column of the pair (bit of the lower cell, bit of the higher cell) in a 4-child pair table.
_QUAD = np.array([[0, 0], [0, 1], [1, 0], [1, 1]])


def refined_boxes(
    tunnel: Tunnel,
    mu: float,
    radius: float,
    cells: CoverCells,
    parents: np.ndarray,
    coarse_regular: int,
) -> CoverBoxes:
    """The boxes of the next level inside ``parents`` (K, 3), boxes of the level before (with
    ``coarse_regular`` regular cells): each regular cell has become the two fine cells 2c and
    2c + 1, a point cell stays a point cell; the 8 children of every parent are tested.

    Children of distinct parents are distinct, so no deduplication is needed. The pair test is
    symmetric in its two cells, so it is made once per distinct unordered pair of parent cells
    (over all three limb pairs) and its 4 children. The reach test is skipped for children of
    a parent whose cell centres lie within R of a common point: a child's centres are at most
    its largest half cell length H from its parent's (each child cell is half its parent), so
    its centre radius is at most the parent's plus H, and the child test r - H <= R (1 + 1e-9)
    holds with a margin of 1e-9 R, far above rounding; every other child is tested as before.
    """
    g = np.int64(coarse_regular)
    parent = np.asarray(parents, np.int64)
    regular = parent < g  # (K, 3)
    # The child of bit 0 (bit 1: the next cell, if regular).
    first_child = np.where(regular, 2 * parent, parent + g).astype(BOX_INDEX)
    # (K, 8) children; a point cell has one child, so its bit-1 copies are dropped.
    valid = ~((~regular)[:, None, :] & (CHILD_BITS[None] == 1)).any(axis=2)
    n_coarse = g + 3
    sides = [[y for y in range(3) if y != x] for x in range(3)]
    low = np.concatenate([np.minimum(parent[:, l], parent[:, m]) for l, m in sides])
    high = np.concatenate([np.maximum(parent[:, l], parent[:, m]) for l, m in sides])
    keys, inverse = np.unique(low * n_coarse + high, return_inverse=True)
    inverse = inverse.ravel().reshape(3, -1)
    del low, high
    pl, pm = keys // n_coarse, keys % n_coarse

    def child(c: np.ndarray, bit: np.ndarray) -> np.ndarray:
        return np.where(c < g, 2 * c + bit, c + g)

    fl, fm = child(pl[:, None], _QUAD[None, :, 0]), child(pm[:, None], _QUAD[None, :, 1])
    ok = pair_possible(tunnel, mu, radius, cells, fl.ravel(), fm.ravel()).reshape(-1, 4)
    del keys, pl, pm, fl, fm
    liftable = np.empty(valid.shape + (3,), bool)
    for x, (l, m) in enumerate(sides):
        flipped = (parent[:, l] > parent[:, m])[:, None]
        bl, bm = CHILD_BITS[None, :, l], CHILD_BITS[None, :, m]
        column = np.where(flipped, 2 * bm + bl, 2 * bl + bm)  # (K, 8)
        liftable[:, :, x] = ok[inverse[x][:, None], column]
    braced = liftable[..., 0] & (liftable[..., 1] | liftable[..., 2])
    braced |= liftable[..., 1] & liftable[..., 2]  # at least two braced pairs
    kept = np.flatnonzero(valid & braced)  # parent * 8 + child
    del valid, braced
    liftable = liftable.reshape(-1, 3)[kept]
    rows, which = kept >> 3, kept & 7
    del kept
    idx = np.empty((rows.shape[0], 3), BOX_INDEX)
    for a in range(3):
        idx[:, a] = first_child[rows, a] + CHILD_BITS[which, a]
    del which
    mid, _ = _cell_centres(tunnel, cells)
    sure = np.empty(parent.shape[0], bool)
    for c in range(0, parent.shape[0], _BOX_CHUNK):
        one, two = first_child[c : c + _BOX_CHUNK], regular[c : c + _BOX_CHUNK]
        sure[c : c + _BOX_CHUNK] = _centre_radius(0.5 * (mid[one] + mid[one + two])) <= radius
    test = np.flatnonzero(~sure[rows])
    reach = _reach_ok(tunnel, cells, radius, idx[test])
    if reach.all():
        return CoverBoxes(idx, liftable)
    keep = np.ones(idx.shape[0], bool)
    keep[test[~reach]] = False
    return CoverBoxes(idx[keep], liftable[keep])
