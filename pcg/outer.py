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
from .grid import GridBoxes
from .tunnel import Tunnel, segment_distances

CHECKER_SLACK = 1e-9  # the model's equilibrium slack and reach tolerance, times R
_ROW_PAIRS = list(itertools.combinations(range(4), 2))
_ROW_TRIPLES = list(itertools.combinations(range(4), 3))
_BOX_CHUNK = 2_000_000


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


def cover_cells(tunnel: Tunnel, counts: np.ndarray, start: np.ndarray, start_walls) -> CoverCells:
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


def _pair_slack(tunnel: Tunnel, mu: float, wi: int, wj: int, ui, vi) -> np.ndarray:
    """Best common slack of the four friction inequalities over cell rectangles.

    ui (N, 2) local [lo, hi] positions on wall ``wi`` of limb l, vi (N, 2) on wall ``wj`` of
    limb m. Returns (N,) max over the rectangle of min_k -g_k.d / |g_k| (plane units): the pair
    can be braced somewhere in the rectangle with slack > x iff the value is > x.
    """
    t_i, n_i = tunnel.tangent[wi], tunnel.normal[wi]
    t_j, n_j = tunnel.tangent[wj], tunnel.normal[wj]
    g = np.array([t_i - mu * n_i, -t_i - mu * n_i, t_j + mu * n_j, -t_j + mu * n_j])
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    # g_k.d = alpha_k u + beta_k v + gamma_k with d = (P_j + v t_j) - (P_i + u t_i).
    alpha, beta = -(g @ t_i), g @ t_j
    gamma = g @ (tunnel.start[wj] - tunnel.start[wi])
    u0, u1, v0, v1 = ui[:, 0:1], ui[:, 1:2], vi[:, 0:1], vi[:, 1:2]
    cu = [u0, u1, u0, u1]
    cv = [v0, v0, v1, v1]
    with np.errstate(divide="ignore", invalid="ignore"):
        for k, m in _ROW_PAIRS:
            da, db, dg = alpha[k] - alpha[m], beta[k] - beta[m], gamma[k] - gamma[m]
            for u in (u0, u1):
                cu.append(u)
                cv.append(-(dg + da * u) / db)
            for v in (v0, v1):
                cu.append(-(dg + db * v) / da)
                cv.append(v)
        for k, m, q in _ROW_TRIPLES:
            a = np.array(
                [[alpha[k] - alpha[m], beta[k] - beta[m]], [alpha[k] - alpha[q], beta[k] - beta[q]]]
            )
            rhs = -np.array([gamma[k] - gamma[m], gamma[k] - gamma[q]])
            det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
            x = (rhs[0] * a[1, 1] - rhs[1] * a[0, 1]) / det
            y = (a[0, 0] * rhs[1] - a[1, 0] * rhs[0]) / det
            cu.append(np.broadcast_to(x, u0.shape))
            cv.append(np.broadcast_to(y, v0.shape))
    u = np.clip(np.nan_to_num(np.concatenate(cu, axis=1), nan=0.0), u0, u1)
    v = np.clip(np.nan_to_num(np.concatenate(cv, axis=1), nan=0.0), v0, v1)
    values = alpha[:, None, None] * u + beta[:, None, None] * v + gamma[:, None, None]
    return (-values.max(axis=0)).max(axis=1)


def _slack_threshold(mu: float, radius: float) -> float:
    """Slack a pair must exceed: a tenth of the model's 1e-9 R in units of the normalised rows
    (the checker's mu d.n - |d.t| > 1e-9 R is g.d < -1e-9 R / sqrt(1 + mu^2) per row)."""
    return 0.1 * CHECKER_SLACK * radius / float(np.sqrt(1.0 + mu * mu))


def pair_possible(
    tunnel: Tunnel, mu: float, radius: float, cells: CoverCells, left, right
) -> np.ndarray:
    """(P,) bool: cells ``left[i]`` and ``right[i]`` may hold a braced limb pair: different
    walls, within 2R of each other, and a positive best slack over their rectangle."""
    left, right = np.asarray(left, np.int64), np.asarray(right, np.int64)
    ok = np.zeros(left.shape[0], bool)
    wl, wr = cells.wall[left], cells.wall[right]
    swap = wl > wr  # the test is symmetric: put the lower wall first
    lo_c, hi_c = np.where(swap, right, left), np.where(swap, left, right)
    wi_all, wj_all = np.minimum(wl, wr), np.maximum(wl, wr)
    local_lo = cells.lower - tunnel.offset[cells.wall]
    local_hi = cells.upper - tunnel.offset[cells.wall]
    mid = (
        tunnel.start[cells.wall]
        + (0.5 * (local_lo + local_hi))[:, None] * tunnel.tangent[cells.wall]
    )
    half = 0.5 * (local_hi - local_lo)
    gap = np.linalg.norm(mid[lo_c] - mid[hi_c], axis=-1) - half[lo_c] - half[hi_c]
    candidate = (wi_all != wj_all) & (gap <= 2.0 * radius * (1 + CHECKER_SLACK))
    keys = wi_all * tunnel.n_walls + wj_all
    threshold = _slack_threshold(mu, radius)
    for key in np.unique(keys[candidate]):
        rows = np.flatnonzero(candidate & (keys == key))
        wi, wj = divmod(int(key), tunnel.n_walls)
        ci, cj = lo_c[rows], hi_c[rows]
        ui = np.stack([local_lo[ci], local_hi[ci]], axis=1)
        vi = np.stack([local_lo[cj], local_hi[cj]], axis=1)
        ok[rows] = _pair_slack(tunnel, mu, wi, wj, ui, vi) > threshold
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


def _reach_ok(tunnel: Tunnel, cells: CoverCells, radius: float, idx: np.ndarray) -> np.ndarray:
    """(M,) bool: the three cells may hold footholds within reach (1-Lipschitz radius test),
    computed in chunks of _BOX_CHUNK boxes."""
    local = 0.5 * (cells.lower + cells.upper) - tunnel.offset[cells.wall]
    mid = tunnel.start[cells.wall] + local[:, None] * tunnel.tangent[cells.wall]
    half = 0.5 * (cells.upper - cells.lower)
    limit = radius * (1 + CHECKER_SLACK) + 1e-12 * radius
    ok = np.empty(idx.shape[0], bool)
    for c in range(0, idx.shape[0], _BOX_CHUNK):
        chunk = idx[c : c + _BOX_CHUNK]
        p = mid[chunk]  # (K, 3, 2)
        a2, b2, c2 = (
            np.einsum("ij,ij->i", d, d)
            for d in (p[:, 1] - p[:, 2], p[:, 0] - p[:, 2], p[:, 0] - p[:, 1])
        )
        r = np.sqrt(np.maximum(radius_squared(a2, b2, c2), 0.0))
        ok[c : c + _BOX_CHUNK] = r - half[chunk].max(axis=1) <= limit
    return ok


def count_boxes(indptr: np.ndarray) -> int:
    """Upper bound on the boxes the cover enumerates (before the reach test)."""
    degree = np.diff(indptr)
    return int(3 * np.sum(degree.astype(np.int64) ** 2))


def enumerate_cover(
    tunnel: Tunnel, cells: CoverCells, radius: float, indptr, neighbours
) -> GridBoxes:
    """Every box (one cell per limb) with two pairs that may be braced and possible reach."""
    n = cells.lower.shape[0]
    points = cells.point_cell
    axis_ok = np.tile(cells.regular[:, None], (1, 3))
    axis_ok[points, np.arange(3)] = True  # limb a may use its own point cell
    parts = []
    for o in range(3):
        a, b = [x for x in range(3) if x != o]
        centre = np.flatnonzero(axis_ok[:, o])
        for c in centre:
            nb = neighbours[indptr[c] : indptr[c + 1]]
            na, nb_ = nb[axis_ok[nb, a]], nb[axis_ok[nb, b]]
            if not na.size or not nb_.size:
                continue
            idx = np.empty((na.size * nb_.size, 3), dtype=np.int64)
            idx[:, o] = c
            idx[:, a] = np.repeat(na, nb_.size)
            idx[:, b] = np.tile(nb_, na.size)
            parts.append(idx)
    if not parts:
        empty = np.empty((0, 3))
        return GridBoxes(
            empty.astype(np.int64), empty, empty, empty.astype(bool), empty.astype(int)
        )
    idx = np.concatenate(parts)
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
    lower = cells.lower[idx]
    upper = cells.upper[idx]
    return GridBoxes(idx, lower, upper, liftable, cells.wall[idx])


CHILD_BITS = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], np.int64)


def refined_boxes(
    tunnel: Tunnel,
    mu: float,
    radius: float,
    cells: CoverCells,
    parents: np.ndarray,
    coarse_regular: int,
) -> GridBoxes:
    """The boxes of the next level inside ``parents`` (K, 3), boxes of the level before (with
    ``coarse_regular`` regular cells): each regular cell has become the two fine cells 2c and
    2c + 1, a point cell stays a point cell; the 8 children of every parent are tested.

    Children of distinct parents are distinct, so no deduplication is needed; each pair test
    is made once per distinct pair of parent cells and its (up to) 4 children."""
    g = np.int64(coarse_regular)
    parent = np.asarray(parents, np.int64)

    def child(c: np.ndarray, bit: np.ndarray) -> np.ndarray:
        return np.where(c < g, 2 * c + bit, 2 * g + (c - g))

    # (K, 8) children; a point cell has one child, so its bit-1 copies are dropped.
    bits = CHILD_BITS[None]  # (1, 8, 3)
    point = parent >= g  # (K, 3)
    valid = ~(point[:, None, :] & (bits == 1)).any(axis=2)
    liftable = np.empty(valid.shape + (3,), bool)
    n_coarse = np.int64(g + 3)
    for x in range(3):
        l, m = [y for y in range(3) if y != x]
        keys, inverse = np.unique(parent[:, l] * n_coarse + parent[:, m], return_inverse=True)
        pl, pm = keys // n_coarse, keys % n_coarse
        quad = np.array([[0, 0], [0, 1], [1, 0], [1, 1]])
        fl = child(pl[:, None], quad[None, :, 0])
        fm = child(pm[:, None], quad[None, :, 1])
        ok = pair_possible(tunnel, mu, radius, cells, fl.ravel(), fm.ravel()).reshape(-1, 4)
        column = 2 * CHILD_BITS[:, l] + CHILD_BITS[:, m]  # (8,)
        liftable[:, :, x] = ok[inverse.ravel()[:, None], column[None, :]]
    keep = valid & (liftable.sum(axis=2) >= 2)
    rows, which = np.nonzero(keep)
    idx = child(parent[rows], CHILD_BITS[which])
    liftable = liftable[rows, which]
    reach = _reach_ok(tunnel, cells, radius, idx)
    idx, liftable = idx[reach], liftable[reach]
    return GridBoxes(idx, cells.lower[idx], cells.upper[idx], liftable, cells.wall[idx])
